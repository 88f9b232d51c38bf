"""Time-domain sweeps on dask.distributed: one full FMU run and its Wz per grid point.

:class:`Sweep` is the grid, :func:`run_sweep` runs its points on a Dask client (a worker plugin
ships the FMU and keeps one instance per worker), :class:`PointStore` keeps finished points for
resuming, and :func:`write_outputs` writes the tables, plots and manifest.
"""

from __future__ import annotations

import datetime
import fcntl
import hashlib
import inspect
import itertools
import json
import logging
import math
import os
import re
import shutil
import sys
import tempfile
import threading
import time
import traceback
import uuid
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable, Iterator, Mapping, Sequence

import dask
from distributed import Client, LocalCluster, as_completed, get_worker
from distributed.diagnostics.plugin import WorkerPlugin

from railride import __version__
from railride.carbody import CARBODY_OPTIONS, check_carbody_value
from railride.comfort.analysis import DEFAULT_TOPIC, IndexStream, analyse
from railride.comfort.annotate import RunFeed
from railride.comfort.ride_index import INDICES, METHODS
from railride.errors import UserError
from railride.fmi.build import embedded_hash, ensure_fmu, file_sha256
from railride.files import (atomic_output, check_output_dir, make_dir, pyplot, save_figure,
                            write_csv, write_text)
from railride.fmi.runner import FmuRunner, check_fmu
from railride.fmi.simulate import (
    SimulationConfig,
    check_run,
    check_sample_rate,
    check_speed_kmh,
    log_bytes,
    run_samples,
    simulate,
)
from railride.interrupts import SignalStop
from railride.limits import check_disk_space
from railride.log.writer import RIDE_TOPICS, output_names
from railride_model.parameters import ParameterError
from railride.track import check_spectrum_flags
from railride_model.simulation import MAX_SEED
from railride_model.track import FRA_DEFAULT_CLASS, TRACK_QUALITY_A

#: carbody points evaluated: fields of /carbody/acceleration (the contract's log format)
CARBODY_POINTS = ("centre", "front", "rear")

#: columns of results.csv and results.parquet, in order
RESULT_COLUMNS = ("speed_kmh", "zeta_secondary", "zeta_primary", "bending_frequency_hz", "seed",
                  "track_a", "track_spectrum", "track_class", "point",
                  "index", "method", "wz", "run_time_s")

#: grid coordinates a point may leave to the FMU, read back from the log's "railride.run" record
EFFECTIVE = ("zeta_secondary", "zeta_primary", "bending_frequency_hz")

#: the run settings of ``railride simulate`` and ``railride wz`` when none are given
SIMULATE_DEFAULTS = {f.name: f.default for f in fields(SimulationConfig)}
ANALYSE_DEFAULTS = {name: p.default for name, p in inspect.signature(analyse).parameters.items()}

#: seed of the track realisation when --seeds is not given: the FMU's start value of track.seed
DEFAULT_SEED = 1

STORE_NAME = "points.jsonl"
LOG_FOLDER = "logs"
#: the files a sweep writes into its folder (and plots/, logs/)
OUTPUT_FILES = ("results.csv", "results.parquet", "failures.csv", "manifest.json", STORE_NAME)
#: how long connecting to a scheduler, and waiting for its first worker, may take [s]
CONNECT_TIMEOUT_S = 8.0
#: how often the main thread looks at a sweep's stop event while points run [s]
STOP_POLL_S = 0.05


# -- the grid ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep, as ``railride simulate`` and ``railride wz`` are given it.

    Parameters
    ----------
    speed_kmh
        Vehicle speed [km/h].
    zeta_secondary, zeta_primary
        Damping ratios of eq. (48); ``None`` keeps the FMU's damping constants [-].
    seed
        Seed of the track realisation [-].
    track_a
        ORE B176 track coefficient A of eq. (39), used by the ORE spectrum [m.rad].
    duration_s
        Simulated duration [s].
    sample_rate_hz
        Communication and log rate [Hz].
    method
        Wz method of ``railride wz`` (energy, per-line, paper) [-].
    record_s
        Record length of the spectra [s].
    track_spectrum
        "ore", "fra" or "tbt3352" [-].
    track_class
        FRA track class 1-6 with the fra spectrum, else None [-].
    bending_frequency_hz
        First vertical bending frequency of the free carbody, 0 = rigid; ``None`` keeps the
        FMU's (rigid) [Hz].
    bending_damping_ratio
        Modal damping ratio of the bending mode; ``None`` keeps the FMU's [-].
    damper_series_stiffness_n_m
        Stiffness in series with each bogie's secondary damper, 0 = Kelvin-Voigt; ``None``
        keeps the FMU's [N/m].
    """

    speed_kmh: float
    zeta_secondary: float | None
    zeta_primary: float | None
    seed: int
    track_a: float
    duration_s: float = SIMULATE_DEFAULTS["duration_s"]
    sample_rate_hz: float = SIMULATE_DEFAULTS["sample_rate_hz"]
    method: str = ANALYSE_DEFAULTS["method"]
    record_s: float = ANALYSE_DEFAULTS["record_s"]
    track_spectrum: str = "ore"
    track_class: int | None = None
    bending_frequency_hz: float | None = None
    bending_damping_ratio: float | None = None
    damper_series_stiffness_n_m: float | None = None

    def __post_init__(self):
        # one type per field, so that 160 and 160.0 give the same key
        for name in ("speed_kmh", "track_a", "duration_s", "sample_rate_hz", "record_s"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("zeta_secondary", "zeta_primary", *CARBODY_OPTIONS):
            value = getattr(self, name)
            object.__setattr__(self, name, None if value is None else float(value))
        object.__setattr__(self, "seed", int(self.seed))
        if self.track_class is not None:
            object.__setattr__(self, "track_class", int(self.track_class))

    def key(self, fmu_hash: str) -> str:
        """Resume key: a hash of every field and of the FMU's model hash (24 hex digits).

        The track spectrum fields enter only when they differ from ORE B176, and the carbody
        fields only when they are set, so that the points of sweeps from before they existed keep
        their keys.
        """
        fields_ = asdict(self)
        for name, default in (("track_spectrum", "ore"), ("track_class", None),
                              *((name, None) for name in CARBODY_OPTIONS)):
            if fields_[name] == default:
                del fields_[name]
        text = json.dumps({**fields_, "fmu": fmu_hash}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def simulation(self, out: Path | None) -> SimulationConfig:
        """The ``railride simulate`` configuration of this point, logging to ``out`` (None for
        :func:`~railride.fmi.simulate.run_samples`, which writes no log)."""
        ore = self.track_spectrum == "ore"
        return SimulationConfig(out=out, speed_kmh=self.speed_kmh,
                                duration_s=self.duration_s, sample_rate_hz=self.sample_rate_hz,
                                track_a=self.track_a if ore else None, seed=self.seed,
                                track_spectrum=None if ore else self.track_spectrum,
                                track_class=self.track_class,
                                zeta_secondary=self.zeta_secondary,
                                zeta_primary=self.zeta_primary,
                                **{name: getattr(self, name) for name in CARBODY_OPTIONS})

    @property
    def track(self) -> str:
        """The track in a word: "ore", "fra4", "tbt3352" [-]."""
        return self.track_spectrum + ("" if self.track_class is None else str(self.track_class))

    def label(self) -> str:
        """The point's grid coordinates in one line, with units."""
        def ratio(value):
            return "FMU default" if value is None else f"{value:g}"
        bending = ("" if self.bending_frequency_hz is None
                   else f", bending frequency {self.bending_frequency_hz:g} Hz")
        return (f"speed {self.speed_kmh:g} km/h, zeta_secondary {ratio(self.zeta_secondary)}, "
                f"zeta_primary {ratio(self.zeta_primary)}{bending}, seed {self.seed}"
                + ("" if self.track == "ore" else f", track {self.track}"))

    def log_name(self, key: str) -> str:
        """File name of the point's kept log: readable coordinates and the key."""
        def ratio(value):
            return "fmu" if value is None else f"{value:g}"
        track = "" if self.track == "ore" else f"{self.track}_"
        bending = "" if self.bending_frequency_hz is None else f"_fv{self.bending_frequency_hz:g}"
        return (f"speed{self.speed_kmh:g}_{track}zs{ratio(self.zeta_secondary)}_"
                f"zp{ratio(self.zeta_primary)}{bending}_seed{self.seed}_{key[:10]}.mcap")


@dataclass(frozen=True)
class Sweep:
    """A full-factorial grid of runs, with the run settings shared by every point.

    Parameters
    ----------
    speeds_kmh
        Vehicle speeds [km/h].
    zeta_secondary, zeta_primary
        Damping ratios of eq. (48); ``(None,)`` keeps the FMU's damping constants [-].
    seeds
        Seeds of the track realisations [-].
    track_a
        ORE B176 track coefficient A; good track by default [m.rad].
    track_spectra, track_classes
        The track axis: spectra ("ore", "fra", "tbt3352"), and the FRA classes 1-6 that the
        fra spectrum runs with [-].
    duration_s, sample_rate_hz
        Simulated duration [s] and communication rate [Hz] of every run; those of
        ``railride simulate`` by default.
    method, record_s
        Wz method [-] and record length [s]; those of ``railride wz`` by default.
    bending_frequency_hz
        First vertical bending frequencies of the free carbody, a grid axis; ``(None,)`` keeps
        the FMU's rigid carbody [Hz].
    bending_damping_ratio, damper_series_stiffness_n_m
        Modal damping ratio of the bending mode [-] and the stiffness in series with the
        secondary dampers [N/m] of every point; ``None`` keeps the FMU's.

    Settings that would fail every point are refused here (:class:`~railride.errors.UserError`);
    a value that fails one point (a speed, a damping ratio) fails that point only.
    """

    speeds_kmh: Sequence[float]
    zeta_secondary: Sequence[float | None] = (None,)
    zeta_primary: Sequence[float | None] = (None,)
    seeds: Sequence[int] = (DEFAULT_SEED,)
    track_a: float = TRACK_QUALITY_A["good"]
    duration_s: float = SIMULATE_DEFAULTS["duration_s"]
    sample_rate_hz: float = SIMULATE_DEFAULTS["sample_rate_hz"]
    method: str = ANALYSE_DEFAULTS["method"]
    record_s: float = ANALYSE_DEFAULTS["record_s"]
    track_spectra: Sequence[str] = ("ore",)
    track_classes: Sequence[int] = (FRA_DEFAULT_CLASS,)
    bending_frequency_hz: Sequence[float | None] = (None,)
    bending_damping_ratio: float | None = None
    damper_series_stiffness_n_m: float | None = None

    def __post_init__(self):
        for spectrum in self.track_spectra:
            check_spectrum_flags(spectrum, None, False)
        for c in self.track_classes:
            check_spectrum_flags("fra", c, False)
        for name in ("speeds_kmh", "zeta_secondary", "zeta_primary", "seeds", "track_spectra",
                     "track_classes", "bending_frequency_hz"):
            values = tuple(getattr(self, name))
            if not values:
                raise UserError(f"{name} needs at least one value")
            repeated = sorted({v for v in values if values.count(v) > 1}, key=str)
            if repeated:
                raise UserError(f"{name} lists {', '.join(map(str, repeated))} more than once")
            object.__setattr__(self, name, values)
        for seed in self.seeds:
            if isinstance(seed, bool) or not float(seed).is_integer():
                raise UserError(f"seeds must be integers; got {seed}")
            if not 0 <= seed <= MAX_SEED:
                raise UserError(f"seeds must be integers from 0 to {MAX_SEED} (track.seed is an "
                                f"FMI Integer; seeds are never wrapped); got {seed:g}")
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        object.__setattr__(self, "track_classes", tuple(int(c) for c in self.track_classes))
        for speed in self.speeds_kmh:
            check_speed_kmh(speed, "speeds")
        for name in ("zeta_secondary", "zeta_primary"):
            for zeta in getattr(self, name):
                if zeta is not None and not (math.isfinite(zeta) and zeta > 0):
                    raise UserError(f"{name} must be positive and finite [-]; got {zeta:g}")
        for f_v in self.bending_frequency_hz:
            if f_v is not None:
                check_carbody_value("bending_frequency_hz", f_v)
        for name in ("bending_damping_ratio", "damper_series_stiffness_n_m"):
            if getattr(self, name) is not None:
                check_carbody_value(name, getattr(self, name))
        if self.method not in METHODS:
            raise UserError(f"method must be one of {', '.join(METHODS)}; got {self.method!r}")
        fs, duration, record = self.sample_rate_hz, self.duration_s, self.record_s
        check_sample_rate(fs)
        if not (math.isfinite(record) and record > 0):
            raise UserError(f"record length must be positive and finite [s]; got {record:g}")
        if not (math.isfinite(duration) and duration >= record):
            raise UserError(f"duration must hold at least one Wz record of {record:g} s [s]; "
                            f"got {duration:g}")

    def tracks(self) -> list[tuple[str, int | None]]:
        """The track axis: (spectrum, FRA class or None), each FRA class a value of its own."""
        return [(s, c) for s in self.track_spectra
                for c in (self.track_classes if s == "fra" else (None,))]

    def points(self) -> list[SweepPoint]:
        """Every point, speed varying slowest, then the track, and seed fastest."""
        return [SweepPoint(v, zs, zp, seed, self.track_a, self.duration_s,
                           self.sample_rate_hz, self.method, self.record_s, spectrum, c, f_v,
                           self.bending_damping_ratio, self.damper_series_stiffness_n_m)
                for v, (spectrum, c), zs, zp, f_v, seed in itertools.product(
                    self.speeds_kmh, self.tracks(), self.zeta_secondary, self.zeta_primary,
                    self.bending_frequency_hz, self.seeds)]

    def describe(self) -> dict:
        """The grid and settings as JSON-ready values (manifest.json)."""
        quality = {a: q for q, a in TRACK_QUALITY_A.items()}.get(self.track_a, "custom")
        return {"speeds_kmh": list(self.speeds_kmh), "zeta_secondary": list(self.zeta_secondary),
                "zeta_primary": list(self.zeta_primary),
                "bending_frequency_hz": list(self.bending_frequency_hz),
                "bending_damping_ratio": self.bending_damping_ratio,
                "damper_series_stiffness_n_m": self.damper_series_stiffness_n_m,
                "seeds": list(self.seeds),
                "track": quality, "track_a_m_rad": self.track_a,
                "track_spectra": list(self.track_spectra),
                "track_classes": list(self.track_classes), "duration_s": self.duration_s,
                "sample_rate_hz": self.sample_rate_hz, "method": self.method,
                "record_s": self.record_s, "carbody_points": list(CARBODY_POINTS),
                "indices": list(INDICES)}


def fmu_hash(fmu: Path) -> str:
    """The FMU's model-source hash; for an FMU not built by railride, a hash of the file."""
    embedded = embedded_hash(fmu)
    if embedded is not None:
        return embedded
    return "sha256:" + file_sha256(fmu)[:16]


# -- one point --------------------------------------------------------------------------------

def evaluate_point(point: SweepPoint, key: str, runner: FmuRunner, log: Path | None = None,
                   stop: threading.Event | None = None) -> dict:
    """Run one point on an open FMU and measure its Wz; the point's store record.

    With a ``log`` the run is :func:`~railride.fmi.simulate.simulate` on ``runner`` into it and
    the analysis :func:`~railride.comfort.analysis.analyse` of that log, as a test engineer
    would do them; the log is kept (also when the point fails). Without, no log is written: the
    run's accelerations go block by block into the same analysis
    (:func:`~railride.fmi.simulate.run_samples` into a
    :class:`~railride.comfort.annotate.RunFeed`), which gives the same record to rounding (only
    the block boundaries differ) without writing and reading back the log. Either way with the
    point's method and record length. A failing point does not raise: its record has
    ``status`` "failed" and the ``error``.

    Parameters
    ----------
    point
        What to run.
    key
        The point's resume key (:meth:`SweepPoint.key`).
    runner
        Open FMU instance; reset by the run, left open.
    log
        Where the point's MCAP log goes; None for none.
    stop
        Set, it ends the run after the current step (the point fails, "run stopped"); without
        it SIGINT and SIGTERM do in the main thread (:func:`~railride.fmi.simulate.simulate`).
    """
    started = time.monotonic()
    record = {"key": key, "point": asdict(point), "status": "failed", "error": None, "wz": [],
              "warnings": [], "log": None, "railride": __version__}
    command = f"railride sweep (point {key})"
    try:
        config = point.simulation(log)
        if log is not None:
            outcome = simulate(config, runner=runner, stop=stop, command=command)
            feed = run = None
        else:
            feed = RunFeed(IndexStream(method=point.method, record_s=point.record_s),
                           RIDE_TOPICS, DEFAULT_TOPIC, config.step_size_s)
            outcome, run = run_samples(config, feed.write_samples, runner=runner, stop=stop,
                                       command=command)
        if outcome.error is not None:
            record["error"] = f"FMU error: {outcome.error}"
        elif outcome.stop_reason:
            record["error"] = (f"run stopped at t = {outcome.steps * outcome.step_size_s:g} s: "
                               f"{outcome.stop_reason}")
        else:
            if feed is None:
                analysis = analyse(log, method=point.method, record_s=point.record_s)
                run = analysis.metadata.get("railride.run", {})
            else:
                analysis = feed.analysis()
            by_name = {s["signal"]: s for s in analysis.signals}
            record["wz"] = [{"point": name, "index": index, "method": point.method,
                             "wz": by_name[f"{DEFAULT_TOPIC}.{name}"]["wz"][index]}
                            for name in CARBODY_POINTS for index in INDICES]
            record["warnings"] = analysis.warnings
            record["effective"] = {name: float(run[name]) if name in run else None
                                   for name in EFFECTIVE}
            record["status"] = "ok"
    except (UserError, ParameterError) as exc:
        record["error"] = str(exc)
    except Exception as exc:  # a bug must cost one point, not the sweep; the type says where
        record["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
    finally:
        if log is not None and log.exists():
            record["log"] = str(log)
    record["run_time_s"] = time.monotonic() - started
    return record


# -- Dask -------------------------------------------------------------------------------------

class FmuWorkerPlugin(WorkerPlugin):
    """One FMU instance per Dask worker, for all the points the worker runs.

    The plugin carries the FMU's bytes, so workers need no shared file system to get it. At
    setup each worker writes them into a folder of its own scratch space and opens an
    :class:`~railride.fmi.runner.FmuRunner` extracting there; the runner instantiates on the
    first run and resets between runs (pythonfmu 0.7 loses a reference per fmi2Instantiate,
    which the FMU guards for 100 000 instantiations per process). Teardown frees the instance
    and deletes the folder; a worker that dies leaves it in its scratch space, which Dask purges.
    A lock serialises runs on a worker started with several threads: the FMU holds the GIL
    while it steps, so threads would not run faster anyway. A sweep that is interrupted stops
    its points in flight (:func:`stop_points`): each run polls a stop event of its sweep between
    steps, so the worker is free at once instead of finishing a point nobody will read.
    """

    idempotent = True  # a cluster that already holds this FMU keeps its instances

    def __init__(self, fmu: Path):
        fmu = Path(fmu)
        self.fmu_name = fmu.name
        self.fmu_bytes = fmu.read_bytes()
        self.railride_version = __version__
        self.name = f"railride-fmu-{hashlib.sha256(self.fmu_bytes).hexdigest()[:16]}"

    def setup(self, worker) -> None:
        if self.railride_version != __version__:
            raise UserError(f"worker {worker.address} runs railride {__version__}; the client "
                            f"runs {self.railride_version}")
        self.folder = Path(tempfile.mkdtemp(prefix="railride-", dir=worker.local_directory))
        fmu = self.folder / self.fmu_name
        fmu.write_bytes(self.fmu_bytes)
        self.runner = FmuRunner(fmu, output_names(), instance_name=f"railride-{worker.name}",
                                unzip_dir=self.folder / "fmu")
        self.lock = threading.Lock()
        #: sweep call -> the stop event of its points (set by stop_points)
        self.stops: dict[str, threading.Event] = {}

    def stop_event(self, call: str) -> threading.Event:
        """The stop event of the points of sweep ``call`` on this worker."""
        return self.stops.setdefault(call, threading.Event())

    def teardown(self, worker) -> None:
        runner = getattr(self, "runner", None)
        if runner is not None:
            runner.close()
        folder = getattr(self, "folder", None)
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def run_point(point: SweepPoint, key: str, plugin_name: str, log_dir: str | None,
              call: str = "") -> dict:
    """Dask task: one point on the calling worker's FMU; its store record (never raises).

    ``log_dir`` keeps the log there, DIR/logs of a DIR the workers share with the client (the
    record names it relative to DIR); ``None`` writes none. ``call`` names the sweep, whose
    :func:`stop_points` ends the run after its current step.
    """
    worker = get_worker()
    plugin = worker.plugins.get(plugin_name)
    if getattr(plugin, "runner", None) is None:
        raise RuntimeError(f"the FMU plugin {plugin_name} is not set up on worker "
                           f"{worker.address}")
    log = None if log_dir is None else Path(log_dir) / point.log_name(key)
    with plugin.lock:
        record = evaluate_point(point, key, plugin.runner, log, stop=plugin.stop_event(call))
    if record["log"] is not None:
        record["log"] = f"{LOG_FOLDER}/{log.name}"  # relative to DIR, wherever DIR is mounted
    record["worker"] = worker.address
    return record


def stop_points(plugin_name: str, call: str, dask_worker=None) -> None:
    """Run on each worker (``client.run``): the points of sweep ``call`` stop after their
    current step, and those not yet started fail at once."""
    plugin = dask_worker.plugins.get(plugin_name)
    if plugin is not None:
        plugin.stop_event(call).set()


def register_fmu(client: Client, fmu: Path) -> str:
    """Install the FMU on every worker of ``client``, present and future; the plugin name.

    Raises :class:`~railride.errors.UserError` naming the workers that could not set it up.
    """
    plugin = FmuWorkerPlugin(fmu)
    responses = client.register_plugin(plugin, name=plugin.name) or {}
    failed = {address: response.get("exception_text", "")
              for address, response in responses.items() if response.get("status") != "OK"}
    if failed:
        raise UserError("the FMU could not be set up on " + "; ".join(
            f"worker {address}: {text}" for address, text in sorted(failed.items())))
    return plugin.name


_ADDRESS = re.compile(r"(?:(tcp|tls|ucx)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9._-]*):(\d+)")


def scheduler_address(text: str) -> str:
    """A Dask scheduler address as ``tcp://HOST:PORT`` (or tls://, ucx://); UserError if it is
    not one. ``HOST:PORT`` means tcp."""
    if text.lower().startswith(("http://", "https://")):
        raise UserError(f"--scheduler {text} is a web address (a dashboard's?); a Dask scheduler "
                        f"listens on tcp://HOST:PORT, port 8786 unless it was started otherwise")
    match = _ADDRESS.fullmatch(text.strip())
    if match is None or not 1 <= int(match.group(3)) <= 65535:
        raise UserError(f"--scheduler must be tcp://HOST:PORT (or tls://, ucx://, or HOST:PORT) "
                        f"with a PORT from 1 to 65535; got {text!r}")
    scheme, host, port = match.groups()
    return f"{scheme or 'tcp'}://{host}:{int(port)}"


def probe_scheduler(address: str, timeout_s: float | None = None) -> None:
    """Check that a Dask scheduler answers at ``address`` within ``timeout_s`` (default
    :data:`CONNECT_TIMEOUT_S`); UserError if not.

    dask.distributed's own connection waits for ever on a port where something else listens
    and never answers its handshake; this asks for the identity with a deadline.
    """
    import asyncio

    from distributed.comm import connect

    timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s

    async def identity():
        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except (OSError, asyncio.TimeoutError, TimeoutError) as exc:
        reason = str(exc) or f"something listens there, but nothing answered within {timeout_s:g} s"
        raise UserError(f"no Dask scheduler answers at {address}: {reason}") from None
    except Exception as exc:  # noqa: BLE001 - whatever a foreign server sends back
        raise UserError(f"no Dask scheduler answers at {address}: the reply is not Dask's "
                        f"({type(exc).__name__})") from None
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind != "Scheduler":
        raise UserError(f"{address} is a Dask {kind or 'service'}, not a scheduler"
                        + (f"; its scheduler is {reply['scheduler']}"
                           if isinstance(reply, dict) and reply.get("scheduler") else ""))


def check_workers(workers: int | None) -> int:
    """Worker processes of a local cluster: one per core by default, at most four per core."""
    cores = os.cpu_count() or 1
    n = cores if workers is None else workers
    if not 1 <= n <= 4 * cores:
        raise UserError(f"--workers must be from 1 to {4 * cores} (four per core of this "
                        f"machine); got {n}")
    return n


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, or of a local cluster started for the block.

    The local cluster has ``workers`` processes (default: one per core) of one thread each, and
    Dask's default memory limit, the machine's memory shared equally: a worker that exceeds it
    is restarted by its nanny and its point retried, then recorded as failed. Workers log only
    critical messages (their errors are recorded with the points), and their statistical
    profiler (the dashboard's Profile page) is off: it samples the task thread's stack every
    10 ms, which made a point 15-50 % slower here (a cluster of one's own: set
    ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` where its workers start).

    A scheduler is first asked for its identity with a deadline (:func:`probe_scheduler`), so
    a wrong address fails within seconds with one line.
    """
    if scheduler is not None:
        if workers is not None:
            raise UserError("--workers starts a local cluster; with --scheduler the cluster's own "
                            "workers run the sweep")
        address = scheduler_address(scheduler)
        probe_scheduler(address)
        try:
            with _dask_configuration():
                client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        with client:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except TimeoutError:
                raise UserError(f"the Dask cluster at {address} has no workers (waited "
                                f"{CONNECT_TIMEOUT_S:g} s)") from None
            yield client
        return
    n = check_workers(workers)
    with ExitStack() as stack:
        with _dask_configuration():
            stack.enter_context(dask.config.set({"distributed.worker.profile.enabled": False}))
            # the scheduler's HTTP server starts in any case: a free port, as 8787 may be
            # another's
            cluster = stack.enter_context(LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                silence_logs=logging.CRITICAL))
            client = stack.enter_context(Client(cluster))
        yield client


@contextmanager
def _dask_configuration() -> Iterator[None]:
    """Turn the error of a Dask configuration value Dask cannot parse (a DASK_* variable set
    to garbage: KeyError "Invalid time unit", a worker's nanny that fails to start) into bad
    input naming the variables; with no DASK_* variable set the error is not the user's and
    stays what it is."""
    try:
        yield
    except (KeyError, ValueError, TypeError, RuntimeError) as exc:
        # (RuntimeError: a worker's nanny, which parses its own configuration, failed to start)
        given = ", ".join(f"{k}={v!r}" for k, v in sorted(os.environ.items())
                          if k.startswith("DASK_"))
        if not given:
            raise
        reason = str(exc.args[0] if isinstance(exc, KeyError) and exc.args else exc)
        # its first sentence: Dask goes on to list every unit it knows
        raise UserError(f"Dask cannot start with the configuration of the environment "
                        f"({given}): {reason.split('. ')[0]}") from None


def check_sweep(sweep: Sweep, out_dir: str | Path, *, fmu: str | Path | None = None,
                keep_logs: bool = False) -> Path:
    """Everything that would fail every point, checked before a cluster starts; the FMU.

    The FMU (built first when it is the default one and missing or stale) must be a complete
    FMI 2.0 co-simulation archive with the outputs the log records; ``out_dir`` a folder that
    can be written and holds no input, and the points of an earlier run that can be read; with
    ``keep_logs`` the logs must fit in ``out_dir/logs``; and the points must be runs that
    :func:`~railride.fmi.simulate.check_run` accepts (duration and sample rate).
    """
    out_dir = Path(out_dir)
    check_output_dir(out_dir, "--out", inputs=[("FMU", fmu)], names=OUTPUT_FILES)
    PointStore(out_dir / STORE_NAME).load()  # the points of an earlier run, readable
    fmu = ensure_fmu(fmu)
    md = check_fmu(fmu)
    names = {v.name for v in md.modelVariables}
    missing = [name for name in output_names() if name not in names]
    if missing:
        raise UserError(f"FMU {fmu} lacks the outputs the log records ({', '.join(missing[:4])}"
                        f"{', ...' if len(missing) > 4 else ''}): a sweep runs the RailVehicle "
                        f"interface")
    if keep_logs:
        check_disk_space(out_dir / LOG_FOLDER,
                         log_bytes(sweep.duration_s, sweep.sample_rate_hz) * len(sweep.points()),
                         f"--keep-logs for {len(sweep.points())} runs of {sweep.duration_s:g} s",
                         "keep fewer logs or shorten the runs")
    # the run's own limits, which the sweep's duration and sample rate set for every point
    check_run(sweep.points()[0].simulation(None), logged=False)
    return fmu


# -- the incremental store --------------------------------------------------------------------

class PointStore:
    """``points.jsonl``: one JSON line per finished point, appended as each point finishes.

    Every line is flushed and synced, so a sweep killed at any moment keeps every point that
    finished; a last line cut short by the kill is ignored on reading. The last record of a key
    wins: a failed point that succeeds on a re-run is then finished.
    """

    def __init__(self, path: Path):
        self.path = Path(path)

    def load(self) -> dict[str, dict]:
        """Latest record per key."""
        records: dict[str, dict] = {}
        if not self.path.exists():
            return records
        with open(self.path, "rb") as stream:
            for number, raw in enumerate(stream, 1):
                try:
                    # railride writes ASCII (json.dumps escapes the rest) and a kill cuts a
                    # line short, never into bytes that are not UTF-8: such a file is another's
                    line = raw.decode("utf-8")
                except UnicodeDecodeError as exc:
                    raise UserError(f"{self.path} is not a sweep's record: line {number} holds "
                                    f"the byte 0x{raw[exc.start]:02x}, not text railride "
                                    f"writes; move it away to start afresh") from None
                try:
                    record = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(record, dict) and "key" in record:
                    records[record["key"]] = record
        return records

    @contextmanager
    def appender(self) -> Iterator[Callable[[dict], None]]:
        """A function that appends one record durably, for the duration of the block."""
        with open(self.path, "a+b") as stream:
            stream.seek(0, os.SEEK_END)
            if stream.tell():
                stream.seek(-1, os.SEEK_END)
                if stream.read(1) != b"\n":
                    # a line cut short by a kill must not swallow the next record
                    stream.write(b"\n")

            def append(record: dict) -> None:
                stream.write(json.dumps(record, allow_nan=True).encode() + b"\n")
                stream.flush()
                os.fsync(stream.fileno())

            yield append


@contextmanager
def _exclusive(out_dir: Path) -> Iterator[None]:
    """Hold DIR/.sweep.lock: two sweeps writing one folder would interleave their records."""
    with open(out_dir / ".sweep.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"another sweep is writing {out_dir}") from None
        yield


# -- the sweep --------------------------------------------------------------------------------

@dataclass
class SweepSummary:
    """What a call of :func:`run_sweep` did."""

    out_dir: Path
    points: int
    resumed: int
    ran: int
    failures: list[dict] = field(default_factory=list)
    #: "interrupted by SIGINT" (or SIGTERM) when a signal stopped the runs, else None
    stop_reason: str | None = None
    wall_s: float = 0.0
    runs_wall_s: float = 0.0

    @property
    def interrupted(self) -> bool:
        """Whether a signal stopped the runs."""
        return self.stop_reason is not None

    @property
    def exit_code(self) -> int:
        """0 every point finished, 1 some point failed, 130 interrupted."""
        if self.interrupted:
            return 130
        return 1 if self.failures else 0


def run_sweep(sweep: Sweep, out_dir: str | Path, client: Client, *, fmu: str | Path | None = None,
              keep_logs: bool = False, progress: bool = False,
              on_failure: Callable[[str, str], None] | None = None,
              command: str = "", stop: SignalStop | None = None) -> SweepSummary:
    """Run every point of ``sweep`` not finished before on the workers of ``client``.

    Parameters
    ----------
    sweep
        The grid and run settings.
    out_dir
        Output folder; created. Holds the store, the results and the manifest.
    client
        Client of the Dask cluster that runs the points (:func:`dask_client`).
    fmu
        The FMU; ``None`` for the default one, built when missing or stale.
    keep_logs
        Keep every run's MCAP log in ``out_dir/logs`` (the workers must share that folder).
        A finished point whose log is missing is run again.
    progress
        Show a progress bar over runs, with ETA, on stderr.
    on_failure
        Called for each point that fails with one line and the whole error (an FMU's
        traceback, which the line leaves out).
    command
        The command line, for the manifest.
    stop
        An event that, set (by a signal, :func:`~railride.interrupts.stop_on_signals`), stops
        the runs like an interrupt; without one, SIGINT and SIGTERM raise as usual.

    Returns the :class:`SweepSummary`; the results of every finished point of the grid, this
    call's and earlier ones, are written to ``out_dir`` also when the sweep is interrupted
    (Ctrl-C cancels the runs in flight).
    """
    started = time.monotonic()
    started_utc = _utc_now()
    out_dir = make_dir(out_dir, "--out")
    fmu = ensure_fmu(fmu)
    if not fmu.is_file():
        raise UserError(f"FMU not found: {fmu}")
    model_hash = fmu_hash(fmu)
    points = sweep.points()
    keys = [p.key(model_hash) for p in points]
    log_dir = (out_dir / LOG_FOLDER).resolve() if keep_logs else None
    if log_dir is not None:
        log_dir.mkdir(exist_ok=True)
    with _exclusive(out_dir):
        store = PointStore(out_dir / STORE_NAME)
        before = store.load()
        todo = [(p, k) for p, k in zip(points, keys)
                if not _finished(before.get(k), keep_logs, out_dir)]
        runs_started = time.monotonic()
        failures: list[dict] = []
        ran, stop_reason = 0, None
        if todo:
            with store.appender() as append:
                failures, ran, stop_reason = _run_points(client, fmu, todo, log_dir, append,
                                                         progress, on_failure, stop)
        runs_wall_s = time.monotonic() - runs_started
        records = store.load()
        summary = SweepSummary(out_dir, len(points), len(points) - len(todo), ran, failures,
                               stop_reason, 0.0, runs_wall_s)
        write_outputs(out_dir, sweep, points, keys, records, {
            "command": command, "started_utc": started_utc,
            "fmu": {"path": str(fmu), "model_hash": model_hash,
                    "sha256": file_sha256(fmu)},
            "cluster": {"scheduler": client.scheduler.address,
                        "workers": len(client.nthreads())},
            "this_run": {"resumed": summary.resumed, "ran": summary.ran,
                         "failed": len(failures), "interrupted": summary.interrupted,
                         "runs_wall_s": runs_wall_s,
                         "wall_s": time.monotonic() - started},
        })
    summary.wall_s = time.monotonic() - started
    return summary


def _run_points(client: Client, fmu: Path, todo: Sequence[tuple[SweepPoint, str]],
                log_dir: Path | None, append: Callable[[dict], None], progress: bool,
                on_failure: Callable[[str, str], None] | None, stop: SignalStop | None
                ) -> tuple[list[dict], int, str | None]:
    """Submit the points and store each record as it arrives.

    Returns the failed records, the number of records stored and, when ``stop`` was set (or,
    without one, SIGINT or SIGTERM raised), how ("interrupted by SIGTERM"); the runs in flight
    are then cancelled.
    """
    failures, stored, futures = [], 0, []
    # task names unique to this call: a cluster must not hand back a result it still holds
    # from another sweep of the same point, whose log went elsewhere
    call = uuid.uuid4().hex[:8]
    with _progress(progress, len(todo)) as advance:
        try:
            plugin_name = register_fmu(client, fmu)
            futures = client.map(run_point, [p for p, _ in todo], [k for _, k in todo],
                                 plugin_name=plugin_name,
                                 log_dir=None if log_dir is None else str(log_dir), call=call,
                                 key=[f"railride-sweep-{k}-{call}" for _, k in todo])
            by_key = {f.key: (p, k) for f, (p, k) in zip(futures, todo)}
            pending = as_completed(futures)
            # with a stop event the main thread polls it (a signal only sets it: raised at an
            # arbitrary instruction, an interrupt can land in a callback of Dask's that
            # swallows it, such as its garbage-collection diagnosis); without, SIGINT raises
            while stop is None or not stop.is_set():
                if pending.is_empty():
                    return failures, stored, None
                batch = pending.next_batch(block=stop is None)
                if not batch:
                    time.sleep(STOP_POLL_S)
                for future in batch:
                    point, key = by_key[future.key]
                    record = _collect(future, point, key)
                    future.release()  # the record is stored: nothing stays on the cluster
                    append(record)
                    stored += 1
                    if record["status"] != "ok":
                        failures.append(record)
                        if on_failure is not None:
                            # one line per point; the whole error (an FMU's traceback) is the
                            # record's, in failures.csv
                            first = (record["error"] or "").strip().splitlines()[:1] or [""]
                            on_failure(f"point failed ({point.label()}): {first[0]}",
                                       record["error"])
                    advance()
            reason = stop.reason
        except KeyboardInterrupt as exc:
            reason = str(exc) or "interrupted by SIGINT"
        if futures:
            client.cancel(futures)
            # the points in flight end after their step (their temporary logs removed)
            client.run(stop_points, plugin_name, call, on_error="ignore")
        return failures, stored, reason


def _finished(record: dict | None, keep_logs: bool, out_dir: Path) -> bool:
    if record is None or record.get("status") != "ok":
        return False
    return not keep_logs or (bool(record.get("log")) and (out_dir / record["log"]).exists())


def _collect(future, point: SweepPoint, key: str) -> dict:
    """The record of a completed future; a task that raised or lost its workers is a failure."""
    if future.status == "finished":
        return future.result()
    try:
        exc = future.exception()
    except Exception as lost:  # cancelled or lost with its scheduler
        exc = lost
    return {"key": key, "point": asdict(point), "status": "failed",
            "error": f"{type(exc).__name__}: {exc}", "wz": [], "warnings": [], "log": None,
            "railride": __version__, "run_time_s": None}


@contextmanager
def _progress(enabled: bool, total: int) -> Iterator[Callable[[], None]]:
    """A tqdm bar over runs, with ETA, on stderr; a no-op when disabled."""
    if not enabled:
        yield lambda: None
        return
    from tqdm import tqdm

    with tqdm(total=total, unit="run", desc="sweep", file=sys.stderr) as bar:
        yield lambda: bar.update(1)


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


# -- results ----------------------------------------------------------------------------------

def results_table(points: Sequence[SweepPoint], keys: Sequence[str], records: Mapping[str, dict]):
    """The finished points of a grid as a DataFrame of :data:`RESULT_COLUMNS`, in grid order.

    A damping ratio [-] or bending frequency [Hz] the point did not set is the one the run
    used, from its log.
    """
    import pandas as pd

    rows = []
    for point, key in zip(points, keys):
        record = records.get(key)
        if record is None or record.get("status") != "ok":
            continue
        effective = record.get("effective", {})
        used = {name: getattr(point, name) if getattr(point, name) is not None
                else effective.get(name) for name in EFFECTIVE}
        for item in record["wz"]:
            rows.append({"speed_kmh": point.speed_kmh, **used, "seed": point.seed,
                         "track_a": point.track_a, "track_spectrum": point.track_spectrum,
                         "track_class": point.track_class, "point": item["point"],
                         "index": item["index"], "method": item["method"], "wz": item["wz"],
                         "run_time_s": record["run_time_s"]})
    table = pd.DataFrame(rows, columns=list(RESULT_COLUMNS))
    return table.astype({"speed_kmh": float, "zeta_secondary": float, "zeta_primary": float,
                         "bending_frequency_hz": float, "seed": int, "track_a": float,
                         "track_class": float, "wz": float, "run_time_s": float})


def failures_table(points: Sequence[SweepPoint], keys: Sequence[str],
                   records: Mapping[str, dict]):
    """The failed points of a grid with their errors, in grid order."""
    import pandas as pd

    columns = ["speed_kmh", "zeta_secondary", "zeta_primary", "bending_frequency_hz", "seed",
               "track_a", "track_spectrum", "track_class"]
    rows = [{**{name: getattr(p, name) for name in columns}, "error": records[k]["error"]}
            for p, k in zip(points, keys) if records.get(k, {}).get("status") == "failed"]
    return pd.DataFrame(rows, columns=columns + ["error"])


def write_outputs(out_dir: Path, sweep: Sweep, points: Sequence[SweepPoint],
                  keys: Sequence[str], records: Mapping[str, dict], info: Mapping) -> None:
    """results.csv, results.parquet, failures.csv, plots/ and manifest.json of the grid."""
    table = results_table(points, keys, records)
    failures = failures_table(points, keys, records)
    write_csv(table, out_dir / "results.csv", float_format=None)
    with atomic_output(out_dir / "results.parquet") as temporary:
        table.to_parquet(temporary, index=False)
    write_csv(failures, out_dir / "failures.csv", float_format=None)
    plots = plot_results(table, out_dir / "plots")
    finished = sum(1 for k in keys if records.get(k, {}).get("status") == "ok")
    manifest = {
        **info,
        "railride": __version__,
        "finished_utc": _utc_now(),
        "grid": sweep.describe(),
        "resume_key": "sha256 of the point's parameters and run settings and the FMU's model "
                      "hash; a point whose key finished before is skipped",
        "points": {"total": len(points), "finished": finished, "failed": len(failures),
                   "pending": len(points) - finished - len(failures)},
        "failures": json.loads(failures.to_json(orient="records")),
        "files": {"results_csv": "results.csv", "results_parquet": "results.parquet",
                  "failures_csv": "failures.csv", "store": STORE_NAME,
                  "plots": [str(p.relative_to(out_dir)) for p in plots],
                  "logs": sorted(records[k]["log"] for k in keys
                                 if records.get(k, {}).get("log"))},
    }
    write_text(out_dir / "manifest.json", json.dumps(manifest, indent=2) + "\n")


#: what splits figures or makes a heatmap's rows (a line plot's lines):
#: column -> (axis label, short label, file tag)
_PLOT_AXES = {"track": ("track", "track {}", "{}"),
              "zeta_primary": ("zeta_primary [-]", "zeta_primary {:g}", "zeta-primary-{:g}"),
              "zeta_secondary": ("zeta_secondary [-]", "zeta_s {:.3g}", "zeta-secondary-{:g}"),
              "bending_frequency_hz": ("bending frequency [Hz]", "f_v {:g} Hz",
                                       "bending-{:g}hz")}


def plot_results(table, folder: Path) -> list[Path]:
    """Heatmaps of Wz over speed and secondary damping (or bending frequency), and Wz against
    speed; the files.

    The rows of a heatmap (the lines of a line plot) are the secondary damping ratios, or the
    bending frequencies when the grid has several of those and one secondary damping ratio. One
    figure per index and per value of each other parameter that has several (track, primary
    damping ratio, bending frequency), a panel per carbody point; values are means over the
    seeds, the band of the line plots their range.
    """
    for old in folder.glob("*.png"):  # figures of an earlier grid in this folder
        old.unlink()
    table = table.dropna(subset=["zeta_secondary"])  # a foreign FMU without eq. (48) ratios
    if table.empty:
        return []
    import pandas as pd

    plt = pyplot()
    folder.mkdir(exist_ok=True)
    written = []
    table = table.assign(track=[f"{spectrum}{'' if pd.isna(c) else int(c)}" for spectrum, c
                                in zip(table["track_spectrum"], table["track_class"])])
    table = table.fillna({"bending_frequency_hz": 0.0})   # an FMU without the flexible carbody
    several = {name: table[name].nunique() > 1 for name in _PLOT_AXES}
    rows = ("bending_frequency_hz" if several["bending_frequency_hz"] and not several["zeta_secondary"]
            else "zeta_secondary")
    split = [name for name in _PLOT_AXES if name != rows and several[name]]
    row_label, line_label, _ = _PLOT_AXES[rows]
    for values, part in table.groupby(split + ["index"]):
        values = values if isinstance(values, tuple) else (values,)
        index = values[-1]
        suffix = "".join(f"_{_PLOT_AXES[n][2].format(v)}" for n, v in zip(split, values))
        title = f"Wz {index} ({part['method'].iloc[0]})" + "".join(
            f", {_PLOT_AXES[n][1].format(v)}" for n, v in zip(split, values))
        fig, axes = plt.subplots(1, len(CARBODY_POINTS), figsize=(5 * len(CARBODY_POINTS), 4),
                                 constrained_layout=True, squeeze=False)
        grid = part.pivot_table(values="wz", index=["point", rows], columns="speed_kmh",
                                aggfunc="mean")
        low, high = float(grid.min().min()), float(grid.max().max())
        for ax, name in zip(axes[0], CARBODY_POINTS):
            cells = grid.loc[name]
            image = ax.imshow(cells.to_numpy(), origin="lower", aspect="auto", cmap="viridis",
                              vmin=low, vmax=high)
            ax.set_xticks(range(cells.shape[1]), [f"{v:g}" for v in cells.columns],
                          rotation=90 if cells.shape[1] > 8 else 0)
            ax.set_yticks(range(cells.shape[0]), [f"{v:.3g}" for v in cells.index])
            ax.set(xlabel="speed [km/h]", ylabel=row_label, title=f"{name}")
        fig.colorbar(image, ax=axes[0].tolist(), label=f"Wz {index} [-]")
        fig.suptitle(title)
        written.append(save_figure(fig, folder / f"heatmap_{index}{suffix}.png", dpi=100))
        plt.close(fig)

        fig, axes = plt.subplots(1, len(CARBODY_POINTS), figsize=(5 * len(CARBODY_POINTS), 4),
                                 constrained_layout=True, squeeze=False, sharey=True)
        stats = part.groupby(["point", rows, "speed_kmh"])["wz"].agg(["mean", "min", "max"])
        for ax, name in zip(axes[0], CARBODY_POINTS):
            for value, line in stats.loc[name].groupby(level=rows):
                speeds = line.index.get_level_values("speed_kmh")
                drawn, = ax.plot(speeds, line["mean"], "-o", ms=3, label=line_label.format(value))
                if (line["max"] > line["min"]).any():
                    ax.fill_between(speeds, line["min"], line["max"], color=drawn.get_color(),
                                    alpha=0.2)
            ax.set(xlabel="speed [km/h]", ylabel=f"Wz {index} [-]", title=name)
            ax.grid(alpha=0.3)
        axes[0][-1].legend(fontsize="small")
        fig.suptitle(title + (", mean and range over seeds"
                              if part["seed"].nunique() > 1 else ""))
        written.append(save_figure(fig, folder / f"wz_vs_speed_{index}{suffix}.png", dpi=100))
        plt.close(fig)
    return written


# -- command ----------------------------------------------------------------------------------
