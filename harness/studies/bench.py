"""This machine's performance figures: what ``railride bench`` measures and prints.

:func:`run_bench` measures, each as the min / median / max of repeated runs:

* ``fmu``: the FMU's own cost, steps per second of ``fmi2DoStep`` alone and with one batched
  ``fmi2GetReal`` of every output (preallocated ctypes arrays, as the harness calls them), for
  the RailVehicle FMU as ``railride build-fmu`` builds it, for a no-op pythonfmu FMU with the
  same outputs (pythonfmu's own binary and its default ``get_real``: the floor of a Python
  FMU), and, where both binaries can be built, for each FMU with the other binary;
* the ``railride simulate`` pipeline (FMU -> fmpy -> MCAP, every output logged, the library
  call behind the command on a warm instance) against the *bare fmpy loop* (fmpy's
  ``FMU2Slave.doStep`` and one ``getReal`` of every output per step) over the no-op FMU, and
  the bare loop over the real FMU against the same floor; both ratios are taken within one
  round, the loops of a round run back to back, so that load on a shared machine cancels.
  The pipeline's cost per step is the difference of a long and a short run over the
  difference of their steps; what a run costs besides its steps (checks, metadata, the
  FMU's initialisation) is its fixed cost;
* ``wz``: samples per second that the post-processor (:func:`railride.comfort.analysis.analyse`)
  reads and evaluates, per message encoding (ROS 2 CDR, our log; protobuf; JSON);
* ``paper``: wall time of the frequency-domain paper study
  (:func:`railride.studies.paper.compute_study`);
* ``sweep``: a sweep of full points (without --keep-logs: no log written) on a local Dask
  cluster of one worker and of one worker per core, alternating; the wall time of one point and
  the speed-up;
* ``comfort``: the cost of the comfort channels a run computes as it goes
  (:class:`railride.comfort.annotate.LiveComfort`): ``railride simulate``'s library call with
  and without them (``--no-comfort``), the same run back to back on a warm instance,
  alternating; per step, as a share of the run, and the log's size.

With the machine they ran on (cores, Python, numpy and its BLAS) and the 1-minute load average
before and after each section. The module uses only interfaces that have been stable since the
harness was grouped by concept (and builds its no-op FMU with :mod:`railride.fmi.stub`), so the
same code also measures an older railride installed in another environment
(``tests/benchmarks/bench_before_after.py``).
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import tempfile
import time
import zipfile
from ctypes import c_double
from dataclasses import asdict, dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

#: the sections of :func:`run_bench`, in the order they run
SECTIONS = ("fmu", "wz", "paper", "sweep", "comfort")
#: communication step of the FMU loops and the pipeline: the simulate default, 500 Hz [s]
STEP_S = 1 / 500


@dataclass(frozen=True)
class Settings:
    """How much :func:`run_bench` measures; :data:`FULL` and :data:`QUICK`.

    Parameters
    ----------
    fmu_steps
        Steps per timed FMU loop and of the pipeline's long run [-].
    fmu_rounds
        Rounds of the FMU section; each round times every loop once [-].
    wz_duration_s, wz_foreign_duration_s
        Simulated duration of the CDR log and of the protobuf and JSON logs, whose writers
        are slow [s].
    wz_repeats, paper_repeats
        Timed repetitions of the analysis of each log and of the paper study [-].
    sweep_points, sweep_duration_s, sweep_rounds
        Points per sweep, simulated duration of each at 500 Hz [s], rounds of (1 worker,
        one worker per core) [-].
    comfort_duration_s, comfort_rounds
        Simulated duration of the runs with and without comfort channels at 500 Hz [s], rounds
        of (with, without) [-].
    """

    fmu_steps: int
    fmu_rounds: int
    wz_duration_s: float
    wz_foreign_duration_s: float
    wz_repeats: int
    paper_repeats: int
    sweep_points: int
    sweep_duration_s: float
    sweep_rounds: int
    comfort_duration_s: float = 300.0
    comfort_rounds: int = 3


FULL = Settings(fmu_steps=60_000, fmu_rounds=5, wz_duration_s=600.0, wz_foreign_duration_s=60.0,
                wz_repeats=3, paper_repeats=3, sweep_points=8, sweep_duration_s=300.0,
                sweep_rounds=2)
QUICK = Settings(fmu_steps=20_000, fmu_rounds=3, wz_duration_s=60.0, wz_foreign_duration_s=10.0,
                 wz_repeats=2, paper_repeats=2, sweep_points=4, sweep_duration_s=30.0,
                 sweep_rounds=2, comfort_duration_s=60.0, comfort_rounds=2)


@dataclass
class Figure:
    """One measured quantity: a value per repeated run, in ``unit``."""

    section: str
    key: str
    label: str
    unit: str
    values: list[float]
    note: str = ""

    @property
    def min(self) -> float:
        return min(self.values) if self.values else math.nan

    @property
    def median(self) -> float:
        return statistics.median(self.values) if self.values else math.nan

    @property
    def max(self) -> float:
        return max(self.values) if self.values else math.nan


@dataclass
class BenchReport:
    """What :func:`run_bench` measured, on which machine, under which load."""

    machine: dict
    quick: bool
    figures: list[Figure] = field(default_factory=list)
    load: dict[str, tuple[float, float]] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0

    def figure(self, key: str) -> Figure:
        """The figure with this key."""
        return next(f for f in self.figures if f.key == key)

    def as_json(self) -> dict:
        """The ``--json`` document."""
        return {"machine": self.machine, "quick": self.quick, "wall_s": self.wall_s,
                "load_1min": {k: list(v) for k, v in self.load.items()},
                "skipped": self.skipped,
                "figures": [{**asdict(f), "min": f.min, "median": f.median, "max": f.max}
                            for f in self.figures]}

    def table(self) -> str:
        """The figures as a text table, with the machine and the load of each section."""
        m = self.machine
        lines = [f"railride bench{' --quick' if self.quick else ''}: railride {m['railride']}, "
                 f"{m['cores']} cores ({m['cpu']}), Python {m['python']}, numpy {m['numpy']} "
                 f"({m['blas']}), {self.wall_s:.0f} s"]
        width = max([len(f.label) for f in self.figures] + [20])
        head = f"{'figure':<{width}}  {'min':>10} {'median':>10} {'max':>10}  unit"
        for section in SECTIONS:
            figures = [f for f in self.figures if f.section == section]
            if section in self.skipped:
                lines += ["", f"[{section}] not measured: {self.skipped[section]}"]
            if not figures:
                continue
            before, after = self.load.get(section, (math.nan, math.nan))
            lines += ["", f"[{section}] load {before:.2f} -> {after:.2f}", head]
            for f in figures:
                lines.append(f"{f.label:<{width}}  {_number(f.min):>10} {_number(f.median):>10} "
                             f"{_number(f.max):>10}  {f.unit}{'  ' + f.note if f.note else ''}")
        return "\n".join(lines)


def _number(value: float) -> str:
    if not math.isfinite(value):
        return "n/a"
    if abs(value) >= 1e4:
        return f"{value:,.0f}"
    if abs(value) >= 100:
        return f"{value:.0f}"
    return f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"


# -- machine ----------------------------------------------------------------------------------

def machine_info() -> dict:
    """Cores, CPU model, Python, numpy and its BLAS, and the versions that set the figures."""
    info = {"cores": os.cpu_count(), "cores_usable": len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity") else os.cpu_count(),
            "cpu": _cpu_model(), "python": platform.python_version(),
            "implementation": platform.python_implementation(), "platform": platform.platform(),
            "numpy": np.__version__, "blas": _blas()}
    for package in ("railride", "fmpy", "pythonfmu", "scipy", "mcap", "dask"):
        try:
            info[package] = version(package)
        except PackageNotFoundError:
            info[package] = "not installed"
    return info


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas() -> str:
    try:
        config = np.show_config(mode="dicts")
        blas = config["Build Dependencies"]["blas"]
        return f"{blas.get('name', '?')} {blas.get('version', '')}".strip()
    except Exception:  # noqa: BLE001 - numpy < 1.25 has no dict mode; the figure is informative
        return "unknown BLAS"


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan


# -- the whole bench --------------------------------------------------------------------------

def run_bench(quick: bool = False, sections: Sequence[str] = SECTIONS,
              progress: Callable[[str], None] | None = None,
              settings: Settings | None = None) -> BenchReport:
    """Measure the figures of ``sections`` (see the module docstring) on this machine.

    Parameters
    ----------
    quick
        Fewer and shorter runs (:data:`QUICK` instead of :data:`FULL`): a minute, not several.
    sections
        Any of :data:`SECTIONS`.
    progress
        Called with a short line as each measurement starts.
    settings
        Overrides ``quick`` with explicit sizes.
    """
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown bench sections {unknown}; choose from {SECTIONS}")
    settings = settings or (QUICK if quick else FULL)
    say = progress or (lambda _line: None)
    report = BenchReport(machine_info(), quick)
    started = time.perf_counter()
    measure = {"fmu": _fmu_section, "wz": _wz_section, "paper": _paper_section,
               "sweep": _sweep_section, "comfort": _comfort_section}
    with tempfile.TemporaryDirectory(prefix="railride_bench_") as tmp:
        for section in SECTIONS:
            if section not in sections:
                continue
            before = _load()
            folder = Path(tmp) / section
            folder.mkdir()
            figures, skipped = measure[section](settings, folder, say)
            report.figures += figures
            if skipped:
                report.skipped[section] = skipped
            report.load[section] = (before, _load())
    report.wall_s = time.perf_counter() - started
    return report


# -- FMU steps and the pipeline against the bare fmpy loop -------------------------------------

class _Instance:
    """One fmpy instance of an FMU, re-initialised for every timed loop."""

    def __init__(self, fmu: Path, unzip_dir: Path, name: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu))
        self.outputs = [v for v in md.modelVariables if v.causality == "output"]
        self.refs = [v.valueReference for v in self.outputs]
        self.forces = [v.valueReference for v in md.modelVariables
                       if v.name in ("actuator.force_front", "actuator.force_rear")]
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=unzip_dir),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(loggingOn=False)
        self._fresh = True

    def initialise(self) -> None:
        if not self._fresh:
            self.slave.reset()
        self._fresh = False
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def lean(self, n_steps: int, get_real: bool) -> float:
        """Wall time of n steps called as the harness calls them: preallocated arrays [s]."""
        from fmpy.fmi2 import fmi2True, fmi2ValueReference

        self.initialise()
        slave, component = self.slave, self.slave.component
        do_step, get = slave.fmi2DoStep, slave.fmi2GetReal
        n = len(self.refs)
        refs, values = (fmi2ValueReference * n)(*self.refs), (c_double * n)()
        h = STEP_S
        start = time.perf_counter()
        if get_real:
            for k in range(n_steps):
                do_step(component, k * h, h, fmi2True)
                get(component, refs, n, values)
        else:
            for k in range(n_steps):
                do_step(component, k * h, h, fmi2True)
        return time.perf_counter() - start

    def raw(self, n_steps: int, inputs_every_step: bool) -> float:
        """Wall time of n steps through one raw ctypes loop with preallocated arrays, the FMU's
        own functions without fmpy's wrappers: ``fmi2DoStep`` + ``fmi2GetReal`` of every
        output, and first ``fmi2SetReal`` of both actuator forces to new values if asked [s]."""
        from ctypes import POINTER, c_int, c_size_t, c_uint, c_void_p

        self.initialise()

        def function(name, *argtypes):
            f = getattr(self.slave.dll, name)
            f.argtypes, f.restype = [c_void_p, *argtypes], c_int
            return f
        vrs, values = POINTER(c_uint), POINTER(c_double)
        do_step = function("fmi2DoStep", c_double, c_double, c_int)
        get_real = function("fmi2GetReal", vrs, c_size_t, values)
        set_real = function("fmi2SetReal", vrs, c_size_t, values)
        n, component, h = len(self.refs), self.slave.component, STEP_S
        refs, out = (c_uint * n)(*self.refs), (c_double * n)()
        forces, force = (c_uint * 2)(*self.forces), (c_double * 2)()
        start = time.perf_counter()
        if inputs_every_step:
            for k in range(n_steps):
                force[0], force[1] = 10.0 * k, -10.0 * k
                set_real(component, forces, 2, force)
                do_step(component, k * h, h, 1)
                get_real(component, refs, n, out)
        else:
            for k in range(n_steps):
                do_step(component, k * h, h, 1)
                get_real(component, refs, n, out)
        return time.perf_counter() - start

    def bare(self, n_steps: int) -> float:
        """Wall time of the bare fmpy loop: ``doStep`` + one ``getReal`` of every output [s]."""
        self.initialise()
        slave, refs, h = self.slave, self.refs, STEP_S
        start = time.perf_counter()
        slave.getReal(refs)
        for k in range(n_steps):
            slave.doStep(k * h, h)
            slave.getReal(refs)
        return time.perf_counter() - start

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


#: the FMUs of the fmu section: key -> (label, which loops run on it)
_FMUS = {
    "real": ("RailVehicle FMU", ("dostep", "dostep_getreal", "raw", "raw_inputs", "bare",
                                 "pipeline")),
    "noop_c": ("no-op C FMU", ("raw", "raw_inputs")),
    "noop": ("no-op pythonfmu FMU", ("dostep", "dostep_getreal", "bare", "pipeline")),
    "real_pythonfmu": ("RailVehicle FMU, pythonfmu's binary", ("dostep", "dostep_getreal",
                                                               "bare")),
    "noop_bridge": ("no-op FMU, native bridge", ("dostep", "dostep_getreal")),
}


def _build_fmus(folder: Path, say) -> tuple[dict[str, Path], list[str]]:
    """The FMUs of :data:`_FMUS` that this installation can build, and notes on the others.

    ``real`` is the RailVehicle FMU as ``railride build-fmu`` builds it (the native bridge
    where a C compiler is found); ``noop`` has the same outputs and pythonfmu's own binary
    and ``get_real``, the floor of a Python FMU; the other two tell the binaries apart.
    """
    from fmpy import read_model_description

    from railride.fmi.build import build_fmu
    from railride.fmi.noop import build_noop_c_fmu
    from railride.fmi.stub import build_stub_fmu

    fmus, notes = {"real": build_fmu(folder / "RailVehicle.fmu")}, []
    with zipfile.ZipFile(fmus["real"]) as archive:
        if "resources/bridge.txt" not in archive.namelist():
            notes.append("the RailVehicle FMU has pythonfmu's binary (no native bridge)")
    md = read_model_description(str(fmus["real"]))
    outputs = [(v.name, v.unit or "m") for v in md.modelVariables if v.causality == "output"]
    inputs = [(v.name, v.unit) for v in md.modelVariables
              if v.name in ("actuator.force_front", "actuator.force_rear")]
    fmus["noop_c"] = build_noop_c_fmu(folder / "NoOpC.fmu", outputs, inputs)
    fmus["noop"] = build_stub_fmu(folder / "noop", "noop", native=False, outputs=outputs)
    try:
        fmus["real_pythonfmu"] = build_fmu(folder / "RailVehicle_pythonfmu.fmu", native=False)
        fmus["noop_bridge"] = build_stub_fmu(folder / "noop_bridge", "noop", native=True,
                                             outputs=outputs)
    except (TypeError, RuntimeError) as exc:  # a railride without the bridge, or no compiler
        notes.append(f"one binary only: {exc}")
        say(f"fmu: {notes[-1]}")
    return fmus, notes


def _pipeline(runner, fmu: Path, n_steps: int, out: Path) -> float:
    """Wall time of ``railride simulate``'s library call on a warm runner [s]."""
    from railride.fmi.simulate import SimulationConfig, simulate

    config = SimulationConfig(out=out, fmu=fmu, duration_s=n_steps * STEP_S,
                              sample_rate_hz=1 / STEP_S)
    start = time.perf_counter()
    outcome = simulate(config, runner=runner)
    elapsed = time.perf_counter() - start
    if outcome.exit_code != 0 or outcome.steps != n_steps:
        raise RuntimeError(f"the pipeline run of {fmu.name} ended early: {outcome.stop_reason}")
    return elapsed


#: steps of the pipeline's short run, which gives its fixed cost [-]
_SHORT_RUN = 100


def _fmu_section(settings: Settings, folder: Path, say) -> tuple[list[Figure], str]:
    from railride.fmi.runner import FmuRunner
    from railride.log.writer import output_names

    say("fmu: building the FMUs")
    fmus, notes = _build_fmus(folder, say)
    n = settings.fmu_steps
    times: dict[str, list[float]] = {}
    instances = {k: _Instance(p, folder / f"{k}_unzipped", k) for k, p in fmus.items()}
    runners = {k: FmuRunner(p, output_names()) for k, p in fmus.items()
               if "pipeline" in _FMUS[k][1]}
    try:
        for k, inst in instances.items():  # warm-up: first instantiation, imports, caches
            inst.raw(200, False)
            if k in runners:
                _pipeline(runners[k], fmus[k], 200, folder / "warmup.mcap")
        for r in range(settings.fmu_rounds):
            say(f"fmu: round {r + 1}/{settings.fmu_rounds}")
            # alternate the order, so that a drift in load favours no FMU
            for k in list(fmus) if r % 2 == 0 else list(fmus)[::-1]:
                inst, loops = instances[k], _FMUS[k][1]

                def record(loop, seconds):
                    times.setdefault(f"{k}.{loop}", []).append(seconds)

                if "dostep" in loops:
                    record("dostep", inst.lean(n, False))
                    record("dostep_getreal", inst.lean(n, True))
                if "raw" in loops:
                    record("raw", inst.raw(n, False))
                    record("raw_inputs", inst.raw(n, True))
                if "bare" in loops:
                    record("bare", inst.bare(n))
                if "pipeline" in loops:
                    long = _pipeline(runners[k], fmus[k], n, folder / f"{k}.mcap")
                    short = _pipeline(runners[k], fmus[k], _SHORT_RUN, folder / f"{k}.mcap")
                    per_step = (long - short) / (n - _SHORT_RUN)
                    record("pipeline", per_step * n)
                    record("fixed", short - per_step * _SHORT_RUN)
    finally:
        for runner in runners.values():
            runner.close()
        for inst in instances.values():
            inst.close()
    n_out = len(instances["real"].refs)

    def rate(key):
        return [n / t for t in times[key]]

    def ratio(num, den):
        return [a / b for a, b in zip(times[num], times[den])]

    loop_labels = {"dostep": ("doStep alone", "steps/s"),
                   "dostep_getreal": (f"doStep + getReal({n_out})", "steps/s"),
                   "raw": (f"raw loop, doStep + getReal({n_out})", "steps/s"),
                   "raw_inputs": (f"raw loop, setReal(2) + doStep + getReal({n_out})",
                                  "steps/s"),
                   "bare": ("bare fmpy loop", "steps/s"),
                   "pipeline": ("railride simulate, per step", "steps/s")}
    figures = []
    for k in fmus:
        label, loops = _FMUS[k]
        for loop in loops:
            text, unit = loop_labels[loop]
            figures.append(Figure("fmu", f"fmu.{k}.{loop}", f"{label}: {text}", unit,
                                  rate(f"{k}.{loop}")))
        if "pipeline" in loops:
            figures.append(Figure("fmu", f"fmu.{k}.fixed", f"{label}: railride simulate, "
                                  f"fixed cost", "ms", [1e3 * t for t in times[f"{k}.fixed"]],
                                  "per run, besides its steps"))
    figures += [
        Figure("fmu", "ratio.raw_real_over_raw_noop_c", "raw loop: RailVehicle / no-op C FMU",
               "x", ratio("real.raw", "noop_c.raw"), "target <= 1.5"),
        Figure("fmu", "ratio.raw_inputs_real_over_raw_inputs_noop_c",
               "raw loop, forces set every step: RailVehicle / no-op C FMU", "x",
               ratio("real.raw_inputs", "noop_c.raw_inputs"), "target <= 2"),
        Figure("fmu", "ratio.pipeline_real_over_raw_noop_c",
               "railride simulate per step / raw loop of the no-op C FMU", "x",
               ratio("real.pipeline", "noop_c.raw"), "target <= 3"),
        Figure("fmu", "ratio.pipeline_real_over_bare_noop",
               "pipeline (real FMU) / bare loop (no-op)", "x",
               ratio("real.pipeline", "noop.bare"), "target <= 1.3"),
        Figure("fmu", "ratio.bare_real_over_bare_noop",
               "bare loop (real FMU) / bare loop (no-op)", "x",
               ratio("real.bare", "noop.bare"), "target <= 1.3"),
        Figure("fmu", "ratio.pipeline_noop_over_bare_noop",
               "pipeline (no-op) / bare loop (no-op)", "x",
               ratio("noop.pipeline", "noop.bare"), "the harness alone"),
    ]
    return figures, "; ".join(notes)


# -- wz read rate per encoding ---------------------------------------------------------------

_WZ_FIELDS = ("centre", "front", "rear", "point")


def _accelerations(first: int, n: int, step_s: float) -> np.ndarray:
    """Four broadband accelerations with a 1.2 Hz carbody mode, samples first.. (n, 4) [m/s^2]."""
    rng = np.random.default_rng(first)
    t = (first + np.arange(n)) * step_s
    return 0.05 * rng.standard_normal((n, 4)) + 0.3 * np.sin(2 * np.pi * 1.2 * t)[:, None]


def _write_cdr(path: Path, n: int, step_s: float) -> None:
    """Our log: every output, seven topics, ROS 2 CDR, written as ``railride simulate`` does."""
    from railride.log.writer import RideLogWriter, output_names

    piece = 20_000
    with RideLogWriter(path, step_s) as writer:
        for k in range(0, n, piece):
            m = min(piece, n - k)
            outputs = np.zeros((m, len(output_names())))
            outputs[:, :4] = _accelerations(k, m, step_s)
            writer.write_samples(k, outputs)


def _write_json(path: Path, n: int, step_s: float) -> None:
    import json

    from mcap.writer import Writer

    x = _accelerations(0, n, step_s)
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("Acc", "jsonschema", json.dumps({
            "type": "object",
            "properties": {name: {"type": "number"} for name in _WZ_FIELDS}}).encode())
        channel = writer.register_channel("/carbody/acceleration", "json", schema)
        for k, row in enumerate(x.tolist()):
            ns = round(k * step_s * 1e9)
            writer.add_message(channel, ns, json.dumps(dict(zip(_WZ_FIELDS, row))).encode(), ns)
        writer.finish()


def _write_protobuf(path: Path, n: int, step_s: float) -> None:
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap_protobuf.writer import Writer

    x = _accelerations(0, n, step_s)
    proto = descriptor_pb2.FileDescriptorProto(name="bench_acc.proto", package="bench",
                                               syntax="proto3")
    message = proto.message_type.add(name="Acc")
    for i, name in enumerate(_WZ_FIELDS, start=1):
        message.field.add(name=name, number=i, type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(proto)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("bench.Acc"))
    with open(path, "wb") as stream, Writer(stream) as writer:
        for k, row in enumerate(x.tolist()):
            ns = round(k * step_s * 1e9)
            writer.write_message("/carbody/acceleration", cls(**dict(zip(_WZ_FIELDS, row))), ns, ns)


def _wz_section(settings: Settings, folder: Path, say) -> tuple[list[Figure], str]:
    from railride.comfort.analysis import analyse

    cases = (("cdr", "wz read rate, ROS 2 CDR (our log, 7 topics)", _write_cdr,
              settings.wz_duration_s),
             ("protobuf", "wz read rate, protobuf (1 topic)", _write_protobuf,
              settings.wz_foreign_duration_s),
             ("json", "wz read rate, JSON (1 topic)", _write_json, settings.wz_foreign_duration_s))
    figures = []
    for key, label, write, duration in cases:
        n = round(duration / STEP_S)
        path = folder / f"{key}.mcap"
        say(f"wz: writing {duration:g} s of {key}")
        write(path, n, STEP_S)
        rates = []
        for r in range(settings.wz_repeats):
            say(f"wz: reading {key}, {r + 1}/{settings.wz_repeats}")
            start = time.perf_counter()
            result = analyse(path)
            elapsed = time.perf_counter() - start
            rates.append(n * len(result.signals) / elapsed)
        figures.append(Figure("wz", f"wz.{key}", label, "samples/s", rates,
                              f"{duration:g} s at {1 / STEP_S:g} Hz, "
                              f"{path.stat().st_size / 1e6:.1f} MB"))
        path.unlink()
    return figures, ""


# -- the paper study --------------------------------------------------------------------------

def _paper_section(settings: Settings, folder: Path, say) -> tuple[list[Figure], str]:
    from railride.studies.paper import compute_study
    from railride_model.track import TRACK_QUALITY_A

    times = []
    for r in range(settings.paper_repeats):
        say(f"paper: study {r + 1}/{settings.paper_repeats}")
        start = time.perf_counter()
        compute_study(TRACK_QUALITY_A["good"])
        times.append(time.perf_counter() - start)
    return [Figure("paper", "paper.study", "paper study (frequency domain)", "s", times,
                   "every Wz of Figures 4-10, Tables 5-6")], ""


# -- sweep scaling ----------------------------------------------------------------------------

def _cpu_s() -> float:
    """CPU time of the calling process, user and system [s]."""
    times = os.times()
    return times.user + times.system


def _sweep_once(n_workers: int, sweep, fmu: Path, folder: Path) -> dict:
    """One sweep on a fresh local cluster, as ``railride sweep --workers N`` starts it: wall time
    of the runs [s], point times [s]."""
    from railride.studies.sweep import STORE_NAME, PointStore, dask_client, run_sweep

    with dask_client(workers=n_workers) as client:
        cpu_before = client.run(_cpu_s)
        summary = run_sweep(sweep, folder, client, fmu=fmu)
        cpu_after = client.run(_cpu_s)
    if summary.ran != len(sweep.points()) or summary.failures:
        raise RuntimeError(f"the sweep did not run every point: {summary}")
    records = PointStore(folder / STORE_NAME).load().values()
    return {"runs_s": summary.runs_wall_s,
            "point_s": [r["run_time_s"] for r in records],
            "core_share": [(cpu_after[w] - cpu_before[w]) / summary.runs_wall_s
                           for w in cpu_after]}


def _sweep_section(settings: Settings, folder: Path, say) -> tuple[list[Figure], str]:
    from railride.fmi.build import build_fmu
    from railride.studies.sweep import Sweep

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    sweep = Sweep(speeds_kmh=tuple(40.0 + 20.0 * k for k in range(settings.sweep_points)),
                  duration_s=settings.sweep_duration_s, sample_rate_hz=1 / STEP_S)
    fmu = build_fmu(folder / "RailVehicle.fmu")
    counts = (1, cores) if cores > 1 else (1,)
    results: dict[int, list[dict]] = {n: [] for n in counts}
    for r in range(settings.sweep_rounds):
        for n in counts if r % 2 == 0 else counts[::-1]:
            say(f"sweep: round {r + 1}/{settings.sweep_rounds}, {n} worker(s)")
            results[n].append(_sweep_once(n, sweep, fmu, folder / f"round{r}_workers{n}"))
    what = f"{settings.sweep_points} points of {settings.sweep_duration_s:g} s at 500 Hz"
    figures = [Figure("sweep", "sweep.point_s", f"sweep point, {settings.sweep_duration_s:g} s "
                      f"at 500 Hz, 1 worker", "s",
                      [t for r in results[1] for t in r["point_s"]],
                      "the run and its Wz in a worker, no log")]
    for n in counts:
        figures.append(Figure("sweep", f"sweep.wall_{n}", f"sweep wall time, {n} worker(s)", "s",
                              [r["runs_s"] for r in results[n]], what))
        figures.append(Figure("sweep", f"sweep.core_share_{n}",
                              f"core share per worker, {n} worker(s)", "-",
                              [c for r in results[n] for c in r["core_share"]],
                              "CPU time / wall time; below 1 when others use the cores"))
    if len(counts) == 1:
        return figures, "one core: no scaling to measure"
    figures.append(Figure("sweep", "sweep.speedup", f"sweep speed-up 1 -> {cores} workers", "x",
                          [a["runs_s"] / b["runs_s"] for a, b in zip(results[1], results[cores])],
                          "target >= 1.7 on 2 quiet cores"))
    return figures, ""


# -- the comfort channels' cost -----------------------------------------------------------------

def _comfort_section(settings: Settings, folder: Path, say) -> tuple[list[Figure], str]:
    from railride.fmi.build import build_fmu
    from railride.fmi.runner import FmuRunner
    from railride.fmi.simulate import SimulationConfig, simulate
    from railride.log.writer import output_names

    say("comfort: building the FMU")
    fmu = build_fmu(folder / "RailVehicle.fmu")
    n = round(settings.comfort_duration_s / STEP_S)
    wall: dict[bool, list[float]] = {True: [], False: []}
    cpu: dict[bool, list[float]] = {True: [], False: []}
    size: dict[bool, list[float]] = {True: [], False: []}
    with FmuRunner(fmu, output_names()) as runner:
        simulate(SimulationConfig(out=folder / "warmup.mcap", fmu=fmu, duration_s=1.0,
                                  sample_rate_hz=1 / STEP_S), runner=runner)
        for r in range(settings.comfort_rounds):
            for comfort in (True, False) if r % 2 == 0 else (False, True):
                say(f"comfort: round {r + 1}/{settings.comfort_rounds}, "
                    f"{'with' if comfort else 'without'} comfort channels")
                out = folder / f"comfort_{comfort}.mcap"
                config = SimulationConfig(out=out, fmu=fmu, duration_s=n * STEP_S,
                                          sample_rate_hz=1 / STEP_S, comfort=comfort)
                start, start_cpu = time.perf_counter(), time.process_time()
                outcome = simulate(config, runner=runner)
                wall[comfort].append(time.perf_counter() - start)
                cpu[comfort].append(time.process_time() - start_cpu)
                if outcome.exit_code != 0:
                    raise RuntimeError(f"the comfort run ended early: {outcome.stop_reason}")
                size[comfort].append(out.stat().st_size / 1e6)
    what = f"{settings.comfort_duration_s:g} s at 500 Hz, whole run / steps"
    cost = [(a - b) / n * 1e6 for a, b in zip(wall[True], wall[False])]
    return [
        Figure("comfort", "comfort.with", "railride simulate, per step", "us",
               [t / n * 1e6 for t in wall[True]], what),
        Figure("comfort", "comfort.without", "railride simulate --no-comfort, per step", "us",
               [t / n * 1e6 for t in wall[False]], what),
        Figure("comfort", "comfort.cost", "comfort channels, per step", "us", cost,
               "difference within a round"),
        Figure("comfort", "comfort.share", "comfort channels, share of the run", "%",
               [100 * (a - b) / a for a, b in zip(wall[True], wall[False])],
               "difference / run with them"),
        Figure("comfort", "comfort.cpu_cost", "comfort channels, CPU time per step", "us",
               [(a - b) / n * 1e6 for a, b in zip(cpu[True], cpu[False])],
               "this process's CPU time: less sensitive to load than wall time"),
        Figure("comfort", "comfort.log_with", "log size with comfort channels", "MB",
               size[True]),
        Figure("comfort", "comfort.log_without", "log size with --no-comfort", "MB",
               size[False]),
    ], ""
