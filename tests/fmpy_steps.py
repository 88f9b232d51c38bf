"""Step extracted FMUs with fmpy, interleaved, and record every Real output after each step.

The oracle of tests/test_portable.py, run in the suite's own process and, as a script, in other
Python hosts (the trixie root's python3.13), so it imports nothing but fmpy and numpy.

    python fmpy_steps.py '{"n": 500, "h": 0.002, "import_numpy": true,
                           "instances": [{"dir": "/x/RailVehicle", "start": {"speed": 30.0}}]}'

prints a JSON object: ``rows`` (per instance, n rows of its outputs after each step),
``numpy`` and ``numpy_after`` (version and file of the host's numpy before the first FMU is
loaded and after the last is freed) and ``foreign`` (modules that loading the FMUs added to the
host interpreter under the names railride's FMU gives its model, pythonfmu and its slave).
"""

from __future__ import annotations

import json
import os
import sys

# names under which railride's FMU (and pythonfmu) put the model into an interpreter
FOREIGN = ("railride_fmu_", "railride_model_", "railride_bridge_", "pythonfmu")


def foreign_modules() -> list[str]:
    return sorted(m for m in sys.modules if m.startswith(FOREIGN))


class Stepper:
    """One co-simulation instance of an extracted FMU, initialised with ``start`` values."""

    def __init__(self, unzipped: str, start: dict | None = None, name: str = "car"):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(unzipped)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.refs = [self.vr[n] for n in self.outputs]
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName=name,
                               modelIdentifier=md.coSimulation.modelIdentifier)
        self.slave.instantiate(loggingOn=False)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for key, value in (start or {}).items():
            self.slave.setReal([self.vr[key]], [value])
        self.slave.exitInitializationMode()

    def step(self, k: int, h: float) -> list[float]:
        """fmi2DoStep(k h, h), the time as k h like the C master's, then every Real output."""
        self.slave.doStep(k * h, h)
        return self.slave.getReal(self.refs)

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def run(instances: list[dict], n: int, h: float) -> list[list[list[float]]]:
    """Each instance ({"dir": ..., "start": {...}}) stepped n times, interleaved step by step."""
    steppers = [Stepper(i["dir"], i.get("start"), f"car{j}") for j, i in enumerate(instances)]
    rows = [[] for _ in steppers]
    for k in range(n):
        for stepper, out in zip(steppers, rows):
            out.append(stepper.step(k, h))
    for stepper in steppers:
        stepper.close()
    return rows


def main() -> None:
    spec = json.loads(sys.argv[1])
    report = {}
    if spec.get("import_numpy"):
        import numpy

        report["numpy"] = [numpy.__version__, numpy.__file__]
    report["rows"] = run(spec["instances"], spec["n"], spec["h"])
    numpy = sys.modules.get("numpy")
    report["numpy_after"] = [numpy.__version__, numpy.__file__] if numpy else None
    report["foreign"] = foreign_modules()
    report["python"] = sys.version
    sys.stdout.write(json.dumps(report) + "\n")
    sys.stdout.flush()
    if spec.get("skip_exit_handlers"):
        # pythonfmu's own binary may abort its host at exit (README); the report is out
        os._exit(0)


if __name__ == "__main__":
    main()
