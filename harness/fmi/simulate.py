"""Run an FMU through fmpy and stream every communication step into an MCAP log.

:func:`simulate` is the harness behind ``railride simulate``, ``demo``, ``validate`` and
``sweep``: it checks a :class:`SimulationConfig` against the FMU before any file exists, runs
the FMU at the fixed step h = 1/fs, writes every step as it completes (topics and metadata:
:mod:`railride.log.writer`) with the comfort channels of /carbody/acceleration computed as it
goes (:class:`railride.comfort.annotate.LiveComfort`, unless ``comfort`` is off) and finishes
the log whatever happens (FMU error, interrupt). :func:`run_samples` runs the same way into a
sink of the caller's instead of a log (a sweep's points whose log is not kept).
"""

from __future__ import annotations

import datetime
import math
import platform
import sys
import threading
import time
import zipfile
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Callable, Iterator, Mapping

import numpy as np

from railride import __version__
from railride.carbody import CARBODY_OPTIONS, check_carbody_value
from railride.comfort.annotate import LiveComfort
from railride.errors import Interrupted, RunError, UserError
from railride.files import check_output_file, is_write_error
from railride.limits import check_disk_space
from railride.fmi.build import ensure_fmu
from railride.fmi.runner import FmuError, FmuRunner, LogMessage, Sink, format_value
from railride.interrupts import stop_on_signals
from railride.track import check_spectrum_flags
from railride.track.profile import INPUT_NAMES, AxleInputs, Profile
from railride.log.writer import RIDE_TOPICS, LogTap, RideLogWriter, output_names
from railride_model.interface import (
    VEHICLE_VARIABLES,
    simulator_from_values,
    spectrum_from_values,
    vehicle_from_values,
)
from railride_model.simulation import MAX_TRACK_A, SPEED_RANGE_KMH
from railride_model.vehicle import VehicleModel
from railride_model.track import SPECTRA, TRACK_QUALITY_A

#: Exit codes of ``railride simulate``
EXIT_OK, EXIT_FMU_ERROR, EXIT_USER_ERROR, EXIT_INTERRUPTED = 0, 1, 2, 130

#: Lowest sample rate: the Wz band reaches 30 Hz [Hz]
MIN_SAMPLE_RATE_HZ = 60.0
#: Highest sample rate [Hz]: log times are integer nanoseconds, so a step of 1 us is timed to
#: 0.05 % (half a nanosecond); shorter steps would give the log a jittering, then a repeating,
#: time base. (1 MHz is also far above anything the model's rates need, see
#: railride_model.vehicle.STIFFNESS_RATES.)
MAX_SAMPLE_RATE_HZ = 1e6

#: Speed when neither --speed-kmh nor --set speed is given [km/h]
DEFAULT_SPEED_KMH = 160.0

#: least disk a logged sample takes, compressed chunks and indexes (measured: 278 B on a
#: 60 s run of the vehicle at 160 km/h), for the free-space check before a run [bytes]
LOG_BYTES_PER_SAMPLE = 200


@dataclass(frozen=True)
class SimulationConfig:
    """What to simulate; ``None`` keeps the FMU's own default.

    Parameters
    ----------
    out
        The MCAP log to write; None for :func:`run_samples`, which writes none.
    fmu
        The FMU; ``None`` for the default one, built when missing or stale.
    speed_kmh
        Vehicle speed; DEFAULT_SPEED_KMH when ``settings`` has no ``speed`` either [km/h].
    duration_s
        Simulated duration; the run takes round(duration * fs) steps [s].
    sample_rate_hz
        Communication (and log) rate fs = 1/h [Hz].
    track
        Track quality, "good" or "poor" (ORE B176 A); good when no A is given otherwise.
    track_a
        ORE B176 track coefficient A, instead of ``track`` [m.rad].
    seed
        Seed of the track realisation.
    track_spectrum
        "ore", "fra" or "tbt3352" (FMU parameter track.spectrum); ORE B176 when not given.
    track_class
        FRA track class 1-6 (FMU parameter track.class), with ``track_spectrum="fra"``.
    track_profile
        A measured or synthetic profile (:class:`railride.track.profile.Profile`) replayed
        through the FMU's external-track inputs (track.external = true) instead of its own
        track; the run ends, at the latest, when the front axle reaches the profile's end.
    zeta_secondary, zeta_primary
        Damping ratios of eq. (48); set by adjusting the damping constants [-].
    bending_frequency_hz
        First vertical bending frequency of the free carbody (FMU parameter
        carbody.bending_frequency); 0 for the rigid carbody [Hz].
    bending_damping_ratio
        Modal damping ratio of the bending mode (carbody.bending_damping_ratio) [-].
    damper_series_stiffness_n_m
        Stiffness in series with each bogie's secondary damper
        (secondary.damper_series_stiffness); 0 for the Kelvin-Voigt damper [N/m].
    settings
        Any FMU parameter by its FMI name -> value (text as on the command line).
    start_time_ns
        Log time of the first sample [ns since the Unix epoch]: 0 keeps log time = simulation
        time; a wall-clock instant makes Foxglove show the run at that date.
    comfort
        Whether the log carries the comfort channels of /carbody/acceleration, computed as
        the run goes (:class:`railride.comfort.annotate.LiveComfort`); ``--no-comfort`` clears
        it.
    """

    out: Path | None
    fmu: Path | None = None
    speed_kmh: float | None = None
    duration_s: float = 300.0
    sample_rate_hz: float = 500.0
    track: str | None = None
    track_a: float | None = None
    seed: int | None = None
    track_spectrum: str | None = None
    track_class: int | None = None
    track_profile: Profile | None = None
    zeta_secondary: float | None = None
    zeta_primary: float | None = None
    bending_frequency_hz: float | None = None
    bending_damping_ratio: float | None = None
    damper_series_stiffness_n_m: float | None = None
    settings: Mapping[str, str] = field(default_factory=dict)
    start_time_ns: int = 0
    comfort: bool = True

    @property
    def n_steps(self) -> int:
        """Communication steps of the run."""
        return round(self.duration_s * self.sample_rate_hz)

    @property
    def step_size_s(self) -> float:
        """Communication step h = 1/fs [s]."""
        return 1.0 / self.sample_rate_hz


@dataclass(frozen=True)
class SimulationOutcome:
    """How a simulation ended and what it wrote.

    ``steps`` are the steps whose samples are in the log (after a write error, those that
    reached the disk; of :func:`run_samples`, those its sink received); ``out`` is the
    configuration's; ``stop_reason`` is None for a complete run; ``error`` is the FMU's error
    and ``write_error`` the log's, when one ended the run.
    """

    out: Path | None
    steps: int
    step_size_s: float
    wall_s: float
    stop_reason: str | None = None
    error: FmuError | None = None
    write_error: str | None = None

    @property
    def exit_code(self) -> int:
        """0 completed, 1 FMU or write error, 130 interrupted."""
        if self.error is not None or self.write_error is not None:
            return EXIT_FMU_ERROR
        return EXIT_INTERRUPTED if self.stop_reason else EXIT_OK

    @property
    def end_time_s(self) -> float:
        """Simulated time the log reaches [s]."""
        return self.steps * self.step_size_s

    def check(self, what: str = "the run") -> "SimulationOutcome":
        """Itself if the run completed; else raises :class:`~railride.errors.RunError` (FMU or
        write error) or :class:`~railride.errors.Interrupted`, saying where the log ends."""
        if self.exit_code == EXIT_OK:
            return self
        where = f"log finished at t = {self.end_time_s:g} s: {self.out}"
        if self.exit_code == EXIT_INTERRUPTED:
            raise Interrupted(f"{self.stop_reason} during {what}; {where}")
        reason = self.error.brief if self.error is not None else self.stop_reason
        raise RunError(f"{what} stopped: {reason}; {where}")


# -- configuration -> FMU parameters ----------------------------------------------------------

def log_bytes(duration_s: float, sample_rate_hz: float) -> float:
    """Least disk a log of this length takes [bytes]."""
    return (duration_s * sample_rate_hz + 1) * LOG_BYTES_PER_SAMPLE


def check_speed_kmh(speed_kmh: float, what: str = "speed") -> float:
    """A speed in :data:`~railride_model.simulation.SPEED_RANGE_KMH`, or UserError [km/h]."""
    low, high = SPEED_RANGE_KMH
    if not (math.isfinite(speed_kmh) and low <= speed_kmh <= high):
        raise UserError(f"{what} must be from {low:g} to {high:g} km/h, the speeds the model is "
                        f"meant for [km/h]; got {speed_kmh:g}")
    return float(speed_kmh)


def _inputs(config: SimulationConfig, fmu: Path | None) -> list[tuple[str, Path | None]]:
    """The files a run reads, which its log must not overwrite: the FMU and the profile."""
    profile = config.track_profile
    return [("FMU", fmu), ("--track-profile", None if profile is None else profile.path)]


def check_sample_rate(fs: float, what: str = "sample rate") -> float:
    """``fs`` [Hz] if it is from :data:`MIN_SAMPLE_RATE_HZ` to :data:`MAX_SAMPLE_RATE_HZ`;
    UserError naming ``what`` if not."""
    if not (math.isfinite(fs) and fs >= MIN_SAMPLE_RATE_HZ):
        raise UserError(f"{what} must be >= {MIN_SAMPLE_RATE_HZ:g} Hz to cover the 30 Hz "
                        f"band [Hz]; got {fs:g}")
    if not fs <= MAX_SAMPLE_RATE_HZ:
        raise UserError(f"{what} must be <= {MAX_SAMPLE_RATE_HZ:g} Hz, a step of at least 1 us "
                        f"(log times are integer nanoseconds) [Hz]; got {fs:g}")
    return float(fs)


def check_run(config: SimulationConfig, logged: bool = True) -> None:
    """Refuse what cannot run (UserError); ``logged``: also the log, ``config.out``."""
    fs, duration = check_sample_rate(config.sample_rate_hz), config.duration_s
    if not (math.isfinite(duration) and duration > 0):
        raise UserError(f"duration must be positive and finite [s]; got {duration:g}")
    end_ns = config.start_time_ns + round(duration * 1e9)
    if not 0 <= config.start_time_ns < 2**63:
        raise UserError(f"start time must lie between 1970 and 2262 (log times are int64 ns "
                        f"since the Unix epoch) [ns]; got {config.start_time_ns}")
    if end_ns >= 2**63:
        raise UserError(f"duration must end before 2262 (log times are int64 ns since the Unix "
                        f"epoch; the run starts {config.start_time_ns * 1e-9:.0f} s after 1970) "
                        f"[s]; got {duration:g}")
    if not duration >= config.step_size_s:
        raise UserError(f"duration must last at least one step of {config.step_size_s:g} s [s]; "
                        f"got {duration:g}")
    if logged:
        check_output_file(config.out, "--out", kind="mcap", inputs=_inputs(config, config.fmu))
        check_disk_space(Path(config.out).parent, log_bytes(duration, fs),
                         f"a log of {duration:g} s at {fs:g} Hz",
                         "simulate a shorter duration or write the log elsewhere")
    if config.speed_kmh is not None:
        check_speed_kmh(config.speed_kmh, "--speed-kmh")
    if config.track_a is not None and not (math.isfinite(config.track_a)
                                           and 0 <= config.track_a <= MAX_TRACK_A):
        raise UserError(f"track coefficient A must be from 0 to {MAX_TRACK_A:g} m.rad, about 900 "
                        f"times the paper's poor track [m.rad]; got {config.track_a:g}")
    check_spectrum_flags(config.track_spectrum, config.track_class,
                         config.track is not None or config.track_a is not None)
    if config.track_profile is not None:
        flags = [flag for flag, value in (("--track", config.track), ("--track-a", config.track_a),
                                          ("--seed", config.seed),
                                          ("--track-spectrum", config.track_spectrum),
                                          ("--track-class", config.track_class))
                 if value is not None]
        if flags:
            raise UserError(f"--track-profile replaces the FMU's own track; drop "
                            f"{', '.join(flags)}")


def _flag_settings(config: SimulationConfig, parameters: Mapping[str, object]) -> dict[str, object]:
    """FMU parameters set by the dedicated flags, and the job's defaults (160 km/h, good track).

    A flag and a --set of the same parameter clash; a flag for a parameter the FMU lacks is an
    error; a default applies only where the FMU has the parameter and nothing else sets it.
    """
    explicit: dict[str, tuple[str, object]] = {}
    if config.speed_kmh is not None:
        explicit["speed"] = ("--speed-kmh", config.speed_kmh / 3.6)
    if config.track_a is not None:
        explicit["track.A"] = ("--track-a", config.track_a)
    elif config.track is not None:
        explicit["track.A"] = ("--track", TRACK_QUALITY_A[config.track])
    if config.seed is not None:
        explicit["track.seed"] = ("--seed", config.seed)
    if config.track_spectrum is not None:
        explicit["track.spectrum"] = ("--track-spectrum", SPECTRA.index(config.track_spectrum))
    if config.track_class is not None:
        explicit["track.class"] = ("--track-class", config.track_class)
    if config.track_profile is not None:
        explicit["track.external"] = ("--track-profile", True)
    for key, (flag, name, *_) in CARBODY_OPTIONS.items():
        if getattr(config, key) is not None:
            explicit[name] = (flag, check_carbody_value(key, getattr(config, key)))
    values = {}
    for name, (flag, value) in explicit.items():
        if name in config.settings:
            raise UserError(f"{flag} and --set {name} both set {name}; give one")
        if name not in parameters:
            raise UserError(f"{flag} sets the FMU parameter {name}, which this FMU does not have")
        values[name] = value
    for name, value in (("speed", DEFAULT_SPEED_KMH / 3.6), ("track.A", TRACK_QUALITY_A["good"])):
        if name in parameters and name not in values and name not in config.settings:
            values[name] = value
    return values


def _is_rail_vehicle(runner: FmuRunner) -> bool:
    return set(VEHICLE_VARIABLES) <= set(runner.parameters)


def resolve_parameters(config: SimulationConfig, runner: FmuRunner) -> dict[str, object]:
    """The FMU parameter overrides of a configuration, checked; raises UserError/ParameterError.

    For the RailVehicle FMU the whole parameter set is also checked by building the vehicle
    and its track as the FMU will, so that an invalid value is refused before the run.
    """
    overrides = {**_flag_settings(config, runner.parameters), **config.settings}
    values = runner.parameter_values(overrides)
    zetas = {"secondary": config.zeta_secondary, "primary": config.zeta_primary}
    if any(z is not None for z in zetas.values()):
        if not _is_rail_vehicle(runner):
            raise UserError(f"--zeta-* need the vehicle parameters of eq. (48), which "
                            f"{runner.fmu_path} does not have")
        for part, zeta in zetas.items():
            if zeta is not None and f"{part}.damping" in config.settings:
                raise UserError(f"--zeta-{part} and --set {part}.damping both set "
                                f"{part}.damping; give one")
        damped = vehicle_from_values(values).with_damping_ratios(zeta_secondary=config.zeta_secondary,
                                                      zeta_primary=config.zeta_primary)
        for part in zetas:
            if zetas[part] is not None:
                overrides[f"{part}.damping"] = getattr(damped, f"{part}_damping")
        values = runner.parameter_values(overrides)
    if _is_rail_vehicle(runner):
        # build the vehicle and its track exactly as the FMU will: refused here, before the run
        simulator_from_values(values)
    return runner.check_parameters(overrides)


def _check_units(runner: FmuRunner) -> None:
    for topic in RIDE_TOPICS:
        for f in topic.fields:
            declared = runner.variables[f.output].unit
            if declared and declared != f.unit:
                raise UserError(f"FMU output {f.output} is in {declared}; the log records "
                                f"{topic.name}.{f.name} in {f.unit}")


# -- metadata ---------------------------------------------------------------------------------

def _versions() -> dict[str, str]:
    out = {"railride": __version__, "python": platform.python_version(),
           "platform": platform.platform()}
    for package in ("fmpy", "mcap", "numpy", "scipy", "zstandard", "pythonfmu"):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "not installed"
    return out


def _run_metadata(config: SimulationConfig, runner: FmuRunner, values: Mapping[str, object],
                  command: str) -> dict[str, str]:
    run = {
        "command": command,
        "fmu": str(runner.fmu_path),
        "duration_s": repr(config.n_steps * config.step_size_s),
        "sample_rate_hz": repr(float(config.sample_rate_hz)),
        "step_size_s": repr(config.step_size_s),
        "steps": str(config.n_steps),
        "log_time": ("start + k*h [ns]: outputs at the communication point t = k*h, k = 0 "
                     "(initialised) to steps"),
        "log_time_start_ns": str(config.start_time_ns),
        "log_time_start_utc": (datetime.datetime.fromtimestamp(
            config.start_time_ns // 10**9, datetime.timezone.utc).replace(
            microsecond=config.start_time_ns % 10**9 // 1000).isoformat()
            if config.start_time_ns else "none: log time is simulation time"),
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    if "speed" in values:
        run["speed_kmh"] = repr(float(values["speed"]) * 3.6)
    if "track.A" in values:
        quality = {a: q for q, a in TRACK_QUALITY_A.items()}.get(values["track.A"], "custom")
        run["track"] = quality
    if config.track_profile is not None:
        run["track_profile"] = config.track_profile.source
        run["track_profile_spacing_m"] = repr(config.track_profile.spacing_m)
        run["track_profile_length_m"] = repr(config.track_profile.length_m)
    elif _is_rail_vehicle(runner) and not values.get("track.external", False):
        run["track_spectrum"] = spectrum_from_values(values).label
    if _is_rail_vehicle(runner):
        vehicle = vehicle_from_values(values)
        run["zeta_secondary"] = repr(vehicle.zeta_secondary)
        run["zeta_primary"] = repr(vehicle.zeta_primary)
        run["bending_frequency_hz"] = repr(vehicle.carbody_bending_frequency)
        run["bending_damping_ratio"] = repr(vehicle.carbody_bending_damping_ratio)
        run["damper_series_stiffness_n_m"] = repr(vehicle.secondary_damper_series_stiffness)
    if config.settings:
        run["set"] = " ".join(f"{k}={v}" for k, v in config.settings.items())
    return run


# -- the job ----------------------------------------------------------------------------------

def simulate(config: SimulationConfig, *, stop: threading.Event | None = None,
             progress: bool = False, command: str = "",
             on_log: Callable[[LogMessage], None] | None = None,
             runner: FmuRunner | None = None, tap: LogTap | None = None) -> SimulationOutcome:
    """Run the FMU as configured, streaming every step into ``config.out``.

    User errors (bad values, unknown names, an output path that is an input or cannot be
    written) raise before the log is created. Once it exists the log is always finished and
    indexed: an FMU failure, a set ``stop`` event or a write error (full disk) ends the run
    early with a "railride.stop" record that says when and why, and the outcome says which;
    any other exception adds the same record before it propagates.

    Without ``stop``, SIGINT and SIGTERM stop the run after the current step (in the main
    thread; :func:`~railride.interrupts.stop_on_signals`): the FMU's own code is never
    interrupted mid-call.

    ``runner`` is an open :class:`FmuRunner` to run instead of opening ``config.fmu``: a sweep
    instantiates once and resets between points. It must record :func:`output_names`; it is
    left open, and ``on_log`` is then the runner's own.

    ``tap`` sees every channel and message of the log as it is written (``--live``:
    :class:`railride.log.live.LiveServer`).
    """
    started = time.monotonic()
    check_run(config)
    with (stop_on_signals() if stop is None else nullcontext(stop)) as stop:
        with _open_runner(config, runner, on_log) as runner:
            check_output_file(config.out, "--out", kind="mcap",
                              inputs=_inputs(config, runner.fmu_path))
            config, overrides, values, inputs = _prepare(config, runner)
            config.out.parent.mkdir(parents=True, exist_ok=True)
            log = RideLogWriter(config.out, config.step_size_s,
                                start_time_ns=config.start_time_ns, tap=tap)
            comfort = LiveComfort.for_log(log, command) if config.comfort else None
            if comfort is not None and tap is not None:
                tap.hold_back(comfort.lag_s(runner.block_samples))
            try:
                log.start()
                with _progress_bar(progress, config) as advance:
                    _write_metadata(log, config, runner, values, command)
                    result, error, reason = _steps(runner, config, (comfort or log).write_samples,
                                                   overrides, stop, inputs, advance)
                if comfort is not None:
                    comfort.finish(reason)
                if error is not None:
                    log.add_metadata("railride.stop", _stop_record(error.time_s, error.steps,
                                                                   reason))
                elif reason is not None:
                    log.add_metadata("railride.stop", _stop_record(result.end_time_s,
                                                                   result.steps, reason))
                outcome = _outcome(config, started, result, error, reason)
                log.finish()
                return outcome
            except BaseException as exc:
                if isinstance(exc, OSError) and is_write_error(exc) and log.started:
                    reason = f"cannot write the log: {exc.strerror or exc}"
                    h = config.step_size_s
                    samples = log.finish_after_error("railride.stop", lambda n: _stop_record(
                        max(n - 1, 0) * h, max(n - 1, 0), reason))
                    return SimulationOutcome(config.out, max(samples - 1, 0), h,
                                             time.monotonic() - started, reason,
                                             write_error=reason)
                # a bug or an interrupt outside the FMU: the log still says why it ends here
                if log.started and not log.finished:
                    n = log.samples_written
                    log.add_metadata("railride.stop", _stop_record(
                        max(n - 1, 0) * config.step_size_s, max(n - 1, 0),
                        str(exc) if isinstance(exc, KeyboardInterrupt)
                        else f"{type(exc).__name__}: {exc}"))
                    log.finish()
                raise


def run_samples(config: SimulationConfig, sink: Sink, *, stop: threading.Event | None = None,
                command: str = "", runner: FmuRunner | None = None
                ) -> tuple[SimulationOutcome, dict[str, str]]:
    """Run the FMU as :func:`simulate` does, handing every block to ``sink`` instead of a log.

    ``sink(first_sample, outputs)`` receives the runner's blocks, columns in
    :func:`output_names` order (as ``RideLogWriter.write_samples``); no file is written, and
    ``config.out`` (None, or a path) is neither checked nor used. Returns the outcome and
    the "railride.run" record the run's log would carry. User errors raise before the run; an
    FMU error or a stop (``stop``, or SIGINT and SIGTERM without one) ends it early, which the
    outcome says. ``runner`` as for :func:`simulate`.
    """
    started = time.monotonic()
    check_run(config, logged=False)
    with (stop_on_signals() if stop is None else nullcontext(stop)) as stop:
        with _open_runner(config, runner, None) as runner:
            config, overrides, values, inputs = _prepare(config, runner)
            run = _run_metadata(config, runner, values, command)
            result, error, reason = _steps(runner, config, sink, overrides, stop, inputs)
            return _outcome(config, started, result, error, reason), run


def _prepare(config: SimulationConfig, runner: FmuRunner):
    """The configuration (bounded by its profile), the FMU parameter overrides, all the
    parameter values and the profile's inputs (or None) of a run on ``runner``; UserError."""
    _check_units(runner)
    overrides = resolve_parameters(config, runner)
    values = runner.parameter_values(overrides)
    config, inputs = _profile_inputs(config, values)
    return config, overrides, values, inputs


def _steps(runner: FmuRunner, config: SimulationConfig, sink: Sink,
           overrides: Mapping[str, object], stop: threading.Event, inputs,
           progress: Callable[[int], None] | None = None):
    """Run the steps into ``sink``: the RunResult (None after an FMU error), the FmuError (or
    None) and why the run ended early (None: it completed)."""
    try:
        result = runner.run(config.n_steps, config.step_size_s, sink, parameters=overrides,
                            stop=stop, progress=progress, inputs=inputs)
    except FmuError as exc:
        return None, exc, str(exc)
    reason = (getattr(stop, "reason", "interrupted by a stop request") if result.interrupted
              else None)
    return result, None, reason


def _outcome(config: SimulationConfig, started: float, result, error: FmuError | None,
             reason: str | None) -> SimulationOutcome:
    if error is not None:
        return SimulationOutcome(config.out, error.steps, config.step_size_s,
                                 time.monotonic() - started, reason, error)
    return SimulationOutcome(config.out, result.steps, config.step_size_s, result.wall_s, reason)


def _profile_inputs(config: SimulationConfig, values: Mapping[str, object]):
    """The configuration bounded by its profile, and the FMU inputs replaying it (or None)."""
    profile = config.track_profile
    if profile is None:
        return config, None
    model = VehicleModel(vehicle_from_values(values))
    axles = AxleInputs(profile, float(values["speed"]), model.axle_offsets)
    h = config.step_size_s
    available = int(math.floor(axles.max_duration_s / h + 1e-9))
    if available < 1:
        raise UserError(f"{profile.source}: {profile.length_m:g} m of profile hold no step of "
                        f"{h:g} s at {3.6 * float(values['speed']):g} km/h with the vehicle's "
                        f"{axles.ahead_m.max():g} m between its outer axles [m]")
    if available < config.n_steps:
        config = replace(config, duration_s=available * h)
    return config, (INPUT_NAMES, axles.values(np.arange(config.n_steps + 1) * h))


def _stop_record(time_s: float, steps: int, reason: str) -> dict[str, str]:
    return {"time_s": repr(time_s), "steps": str(steps), "reason": reason}


def _write_metadata(log: RideLogWriter, config: SimulationConfig, runner: FmuRunner,
                    values: Mapping[str, object], command: str) -> None:
    """The records at the front of every log: run, parameters, FMU, versions; the FMU's XML."""
    log.add_metadata("railride.run", _run_metadata(config, runner, values, command))
    log.add_metadata("railride.parameters", {
        name: format_value(runner.parameters[name], value) for name, value in values.items()})
    md = runner.model_description
    log.add_metadata("railride.fmu", {
        "guid": md.guid, "sha256": runner.sha256,
        "model_name": md.modelName, "generation_tool": md.generationTool or "",
        "generation_date": md.generationDateAndTime or "",
        "model_identifier": md.coSimulation.modelIdentifier})
    log.add_metadata("railride.versions", _versions())
    with zipfile.ZipFile(runner.fmu_path) as archive:
        log.add_attachment("modelDescription.xml", "application/xml",
                           archive.read("modelDescription.xml"))


@contextmanager
def _open_runner(config: SimulationConfig, runner: FmuRunner | None,
                 on_log: Callable[[LogMessage], None] | None) -> Iterator[FmuRunner]:
    """The caller's runner, left open, or one of config.fmu (the default FMU, built if
    missing or stale) that is closed after the run."""
    if runner is not None:
        if runner.outputs != output_names():
            raise ValueError(f"the runner must record output_names(); it records "
                             f"{runner.outputs}")
        yield runner
        return
    if config.fmu is None:
        fmu = ensure_fmu()
    else:
        fmu = config.fmu
    with FmuRunner(fmu, output_names(), on_log=on_log) as opened:
        yield opened


@contextmanager
def _progress_bar(enabled: bool, config: SimulationConfig) -> Iterator[Callable[[int], None] | None]:
    """A tqdm bar over simulated seconds, with ETA; ``None`` when disabled."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    h = config.step_size_s
    with tqdm(total=config.n_steps * h, unit="s", file=sys.stderr, desc="simulate",
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]") as bar:
        def advance(steps: int) -> None:
            bar.update(steps * h - bar.n)

        yield advance
