"""Benchmark: what the FMU costs from its build to its first step, self-contained and machine-bound.

For each kind (``railride build-fmu`` and ``railride build-fmu --machine-bound``) prints the
build time, the FMU's size, its extraction time (fmpy's ``extract``, as a tool unpacking it
would), the time of ``fmi2Instantiate`` (the runtime process started, Python and the model
imported), of the initialisation, and of a step through one raw ctypes loop with preallocated
arrays: ``fmi2DoStep`` + ``fmi2GetReal`` of every output, alone and with both actuator forces
set to new values every step. Times are medians over ``--runs`` (steps: per step, over
``--steps``). Run: ``python tests/benchmarks/bench_fmu_lifecycle.py [--runs 5] [--steps 50000]``.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railride.fmi.build import build_fmu
from railride.fmi.noop import build_noop_c_fmu

STEP_S = 0.002


def _timed(call):
    start = time.perf_counter()
    result = call()
    return time.perf_counter() - start, result


def _raw(slave, name: str, *argtypes):
    """The FMU's own function, called through ctypes without fmpy's wrapper."""
    function = getattr(slave.dll, name)
    function.argtypes, function.restype = [ctypes.c_void_p, *argtypes], ctypes.c_int
    return function


def _steps(slave, md, n: int, inputs_every_step: bool, t: float) -> tuple[float, float]:
    """(wall time per step of the raw loop [s], the time reached [s])."""
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    forces = [v.valueReference for v in md.modelVariables if v.name.startswith("actuator.force")]
    vr, value = (ctypes.c_uint * len(outputs))(*outputs), (ctypes.c_double * len(outputs))()
    fvr, fvalue = (ctypes.c_uint * 2)(*forces), (ctypes.c_double * 2)()
    pointer, size = ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t
    do_step = _raw(slave, "fmi2DoStep", ctypes.c_double, ctypes.c_double, ctypes.c_int)
    get_real = _raw(slave, "fmi2GetReal", pointer, size, ctypes.POINTER(ctypes.c_double))
    set_real = _raw(slave, "fmi2SetReal", pointer, size, ctypes.POINTER(ctypes.c_double))
    c = slave.component
    start = time.perf_counter()
    if inputs_every_step:
        for k in range(n):
            fvalue[0], fvalue[1] = 10.0 * k, -10.0 * k
            set_real(c, fvr, 2, fvalue)
            do_step(c, t, STEP_S, 1)
            get_real(c, vr, len(outputs), value)
            t += STEP_S
    else:
        for _ in range(n):
            do_step(c, t, STEP_S, 1)
            get_real(c, vr, len(outputs), value)
            t += STEP_S
    return (time.perf_counter() - start) / n, t


def _measure(fmu: Path, folder: Path, runs: int, steps: int) -> dict[str, float]:
    md = read_model_description(str(fmu))
    figures: dict[str, list[float]] = {}
    for r in range(runs):
        seconds, unzipped = _timed(lambda: extract(str(fmu), unzipdir=str(folder / f"x{r}")))
        figures.setdefault("extraction [s]", []).append(seconds)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        seconds, _ = _timed(slave.instantiate)
        figures.setdefault("fmi2Instantiate [s]", []).append(seconds)

        def initialise():
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        seconds, _ = _timed(initialise)
        figures.setdefault("initialisation [s]", []).append(seconds)
        seconds, t = _steps(slave, md, steps, False, 0.0)
        figures.setdefault("step, outputs read [us]", []).append(1e6 * seconds)
        seconds, t = _steps(slave, md, max(steps // 10, 1), True, t)
        figures.setdefault("step, forces set every step [us]", []).append(1e6 * seconds)
        slave.terminate()
        slave.freeInstance()
    return {k: statistics.median(v) for k, v in figures.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="repetitions of each measure")
    parser.add_argument("--steps", type=int, default=50000, help="steps of the timed loop")
    args = parser.parse_args()
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="railride_bench_lifecycle_") as tmp:
        folder = Path(tmp)
        for kind, runtime in (("self-contained", "bundled"), ("machine-bound", "machine"),
                              ("no-op C FMU, the same outputs and inputs", None)):
            if runtime is None:
                md = read_model_description(str(fmu))
                seconds, fmu = _timed(lambda: build_noop_c_fmu(
                    folder / "noop.fmu", [(v.name, v.unit) for v in md.modelVariables
                                          if v.causality == "output"],
                    [(v.name, v.unit) for v in md.modelVariables if v.causality == "input"]))
            else:
                seconds, fmu = _timed(lambda: build_fmu(folder / f"{runtime}.fmu",
                                                        runtime=runtime))
            print(f"{kind}: built in {seconds:.1f} s, {fmu.stat().st_size / 1e6:.2f} MB")
            (folder / str(runtime)).mkdir()
            figures = _measure(fmu, folder / str(runtime), args.runs, args.steps)
            for name, value in figures.items():
                print(f"  {name:<36} {value:10.3f}")
            results[kind] = figures
        noop = results["no-op C FMU, the same outputs and inputs"]
        for kind in ("self-contained", "machine-bound"):
            print(f"{kind} / no-op C: step {results[kind]['step, outputs read [us]'] / noop['step, outputs read [us]']:.2f}x, "
                  f"forces set every step {results[kind]['step, forces set every step [us]'] / noop['step, forces set every step [us]']:.2f}x")


if __name__ == "__main__":
    main()
