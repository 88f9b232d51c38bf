"""Benchmark: the CPU the FMU's runtime process spends per step on the track ahead, and the same
work in this process.

The FMU's library takes the steps in C; its runtime process (a child of this one) hands it a
block of the track's axle signals per ``OP_ENGINE`` and computes the next block while the host
steps (fmu_src/railride_bridge/__init__.py). This prints, for rounds of a raw ctypes loop
(``fmi2DoStep`` + ``fmi2GetReal`` of every output, 500 Hz, the default 160 km/h, after 2000
steps that reach the 1024-step blocks):

- the runtime process's CPU time per step and per 1024-step block, read from the kernel's
  accounting of that process (``/proc/PID/schedstat``, ns; ``/proc/PID/stat`` in clock ticks
  where there is none), and the host loop's wall and CPU time per step;
- the same track work in this process, interleaved with the rounds: the simulator's
  ``engine`` and ``prefetch`` of each 1024-step block, as the runtime calls them, timed by this
  thread's CPU clock (``hot``: block after block; ``after 2 ms asleep``: each block after a
  sleep as long as the host's steps of a block, as the runtime waits on its socket).

CPU time rather than wall time, since the runtime computes while the host steps; on a shared
machine the CPU time of the same work still varies with the load (caches, the hypervisor), so
compare figures of one run. ``--burn`` keeps another core busy with a spinning process during
the rounds (the loaded machine of issue 22). Run:
``python tests/benchmarks/bench_runtime_track.py [--fmu PATH | --machine-bound] [--rounds 5]
[--steps 150000] [--burn]``.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railride.fmi.build import build_fmu

STEP_S = 0.002
BLOCK = 1024
#: steps before the timed ones: the engines double from 32 to 1024 steps
WARM_UP = 2000


def _runtime_pid() -> int:
    """The FMU's runtime process: the child of this process that runs ``*_runtime``."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            program = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid() and program.endswith(b"_runtime"):
            return int(entry)
    raise RuntimeError("found no runtime process of the FMU among this process's children")


def _cpu_s(pid: int) -> float:
    """CPU time of process ``pid`` so far [s]."""
    try:
        return int(Path(f"/proc/{pid}/schedstat").read_text().split()[0]) / 1e9
    except OSError:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class _Fmu:
    def __init__(self, fmu: Path, folder: Path):
        md = read_model_description(str(fmu))
        refs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=folder),
                               modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName="bench")
        self.slave.instantiate(loggingOn=False)
        self.pid = _runtime_pid()
        self.refs, self.out = (ctypes.c_uint * len(refs))(*refs), (ctypes.c_double * len(refs))()
        self.fresh = True

        def raw(name, *argtypes):
            function = getattr(self.slave.dll, name)
            function.argtypes, function.restype = [ctypes.c_void_p, *argtypes], ctypes.c_int
            return function
        self.do_step = raw("fmi2DoStep", ctypes.c_double, ctypes.c_double, ctypes.c_int)
        self.get_real = raw("fmi2GetReal", ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                            ctypes.POINTER(ctypes.c_double))

    def round(self, steps: int) -> tuple[float, float, float]:
        """(runtime CPU, host wall, host CPU) per step of ``steps`` raw steps [s]."""
        s = self.slave
        if not self.fresh:
            s.reset()
        self.fresh = False
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        do_step, get_real, c, refs, out, n = (self.do_step, self.get_real, s.component,
                                              self.refs, self.out, len(self.refs))
        for k in range(WARM_UP):
            do_step(c, k * STEP_S, STEP_S, 1)
            get_real(c, refs, n, out)
        runtime, wall, cpu = _cpu_s(self.pid), time.perf_counter(), time.thread_time()
        for k in range(WARM_UP, WARM_UP + steps):
            do_step(c, k * STEP_S, STEP_S, 1)
            get_real(c, refs, n, out)
        return ((_cpu_s(self.pid) - runtime) / steps, (time.perf_counter() - wall) / steps,
                (time.thread_time() - cpu) / steps)

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def in_process(model: str, blocks: int, asleep_s: float) -> float:
    """CPU time of this thread per step for the engine + prefetch of 1024-step blocks, with
    the model package ``model`` (the FMU's copy) [s]."""
    parameters = importlib.import_module(f"{model}.parameters")
    simulation = importlib.import_module(f"{model}.simulation")
    speed = 160 / 3.6
    sim = simulation.VehicleSimulator(parameters.VehicleParameters(), speed,
                                      track=simulation.make_track(4.032e-7, 1, 1, speed))
    sim.initialise(0.0)
    t, cpu = 0.0, []
    while len(cpu) < blocks:
        if asleep_s:
            time.sleep(asleep_s)
        start = time.thread_time()
        engine = sim.engine(t, STEP_S)
        sim.prefetch()
        spent = time.thread_time() - start
        t = float(engine.ends[-1])
        sim.take_steps(engine.count, t, engine.x, engine.signals[-1])
        if engine.count == BLOCK:
            cpu.append(spent)
    return statistics.median(cpu) / BLOCK


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--fmu", type=Path, help="an FMU built already (default: build one)")
    kind.add_argument("--machine-bound", action="store_true",
                      help="build the machine-bound FMU instead of the self-contained one")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=150_000, help="timed steps per round")
    parser.add_argument("--burn", action="store_true",
                        help="keep another core busy with a spinning process during the rounds")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="railride_bench_track_") as tmp:
        fmu = args.fmu or build_fmu(Path(tmp) / "RailVehicle.fmu",
                                    runtime="machine" if args.machine_bound else "bundled")
        instance = _Fmu(fmu, Path(tmp) / "unzipped")
        # the model as the FMU carries it, under its own name, run by this process's Python
        resources = Path(tmp) / "unzipped" / "resources"
        sys.path.insert(0, str(resources))
        model = next(resources.glob("railride_model_*")).name
        burner = (subprocess.Popen([sys.executable, "-c", "while True: pass"])
                  if args.burn else None)
        rows = []
        try:
            for r in range(args.rounds):
                runtime, wall, host = instance.round(args.steps)
                hot = in_process(model, args.steps // BLOCK, 0.0)
                asleep = in_process(model, args.steps // BLOCK // 2, BLOCK * wall)
                rows.append((runtime, wall, host, hot, asleep))
                print(f"round {r + 1}: runtime {runtime * 1e9:.0f} ns/step CPU "
                      f"({runtime * BLOCK * 1e3:.3f} ms a block); host loop {wall * 1e9:.0f} ns/step "
                      f"wall, {host * 1e9:.0f} CPU; in this process {hot * 1e9:.0f} ns/step hot, "
                      f"{asleep * 1e9:.0f} after {BLOCK * wall * 1e3:.1f} ms asleep; load "
                      f"{os.getloadavg()[0]:.2f}", flush=True)
        finally:
            if burner is not None:
                burner.kill()
                burner.wait()
            instance.close()
    medians = [statistics.median(column) * 1e9 for column in zip(*rows)]
    print(f"median over {args.rounds} rounds{' (another core busy)' if args.burn else ''}: "
          f"runtime {medians[0]:.0f} ns/step CPU, host loop {medians[1]:.0f} ns/step wall; track "
          f"work in this process {medians[3]:.0f} ns/step hot, {medians[4]:.0f} after sleeping; "
          f"runtime / in-process hot {medians[0] / medians[3]:.2f}")


if __name__ == "__main__":
    main()
