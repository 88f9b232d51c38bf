"""The fmpy master loop: one FMI 2.0 co-simulation instance, run at a fixed step into a sink.

:class:`FmuRunner` instantiates an FMU once through fmpy's :class:`~fmpy.fmi2.FMU2Slave`, with
logging on and a logger callback that keeps the FMU's own messages, and resets it between
runs, so a sweep pays for instantiation once. A run sets the parameters, initialises, then
calls ``fmi2DoStep`` from t_k = k*h (computed from k, never accumulated) followed by one batched
``fmi2GetReal`` of every recorded output, which the FMU writes straight into a row of a block
buffer; those calls are made from C (:mod:`.steps`, a chunk of steps of about a millisecond
per call) where a C compiler is found, else from Python, with the same arguments either way.
Sample k holds the outputs at the communication point t = k*h: sample 0 those after
initialisation, sample k+1 those after step k, so a run of n steps gives n + 1 samples. They
reach the sink a block at a time, ``sink(first_sample, outputs)``, with ``outputs`` a
(samples, outputs) float64 view valid only during the call: one Python call and one
vectorised encode per block instead of per step. A block is handed over when it
is full or when ``max_block_wall_s`` of wall time has passed, so a slow FMU still streams.

A run stops early, after the current step (of the chunk in C: within about a millisecond),
when its ``stop`` event is set (the CLI sets it from SIGINT/SIGTERM); an FMU that returns discard, error or fatal ends it with :class:`FmuError`,
which carries the FMU's log messages, after the samples of the completed steps have reached
the sink.
"""

from __future__ import annotations

import difflib
import math
import shutil
import threading
import time
import zipfile
import zlib
from collections import deque
from ctypes import CDLL, POINTER, byref, c_double, c_int, c_size_t, c_void_p, cast
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from fmpy import calloc, extract, free, read_model_description, sharedLibraryExtension
from fmpy import platform as fmpy_platform
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2True,
    fmi2ValueReference,
    fmi2Warning,
)
from fmpy.logging import addLoggerProxy
from fmpy.model_description import ModelDescription, ModelVariable

from railride.errors import UserError
from railride.fmi.build import file_sha256
from railride.fmi.steps import load as load_steps
from railride.files import check_input_file, quote
from railride_model.parameters import as_typed

#: the call that failed in a chunk of steps in C, by steps.c's code
_STEP_CALLS = {1: "fmi2SetReal", 2: "fmi2DoStep", 3: "fmi2GetReal"}

#: FMI 2.0 status codes, as fmpy and the FMU's logger report them
STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")

Sink = Callable[[int, np.ndarray], None]
ParameterValue = float | int | bool | str


@dataclass(frozen=True)
class LogMessage:
    """One message of the FMU's logger callback."""

    status: int
    category: str
    message: str

    @property
    def label(self) -> str:
        """Status as a word: ok, warning, discard, error, fatal."""
        return STATUS_LABELS[self.status] if 0 <= self.status < len(STATUS_LABELS) else "?"

    def __str__(self) -> str:
        return f"[{self.label}] {self.message}"


class FmuError(RuntimeError):
    """An FMI call returned discard, error or fatal; names the call, status, time and log.

    ``status`` is the FMI status (None for a failed instantiation); ``time_s`` is the last
    communication point reached, where the failing step started [s]; ``steps`` is the number of
    steps completed before it (their samples reached the sink).
    """

    def __init__(self, function: str, status: int | None, time_s: float, steps: int,
                 messages: Sequence[LogMessage]):
        self.function, self.status, self.time_s, self.steps = function, status, time_s, steps
        self.messages = tuple(messages)
        if status is None:  # fmi2Instantiate returns no status, only NULL
            text = f"{function} failed"
        else:
            label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else "illegal"
            text = f"{function} returned {label} at t = {as_typed(time_s)!r} s"
        complaints = [m.message for m in self.messages if m.status >= 1]
        self.brief = text
        if complaints:
            text += ": " + " | ".join(complaints)
            # one line for the terminal: each message's first line (the FMU's traceback, if
            # it sent one, stays in the full text, which the log's railride.stop record keeps)
            self.brief += ": " + " | ".join(
                dict.fromkeys(c.strip().splitlines()[0] for c in complaints if c.strip()))
        super().__init__(text)


@dataclass(frozen=True)
class RunResult:
    """How a run ended: steps completed (samples = steps + 1), wall time [s]."""

    steps: int
    requested_steps: int
    step_size_s: float
    interrupted: bool
    wall_s: float

    @property
    def samples(self) -> int:
        """Samples handed to the sink: the initial one and one per step."""
        return self.steps + 1

    @property
    def end_time_s(self) -> float:
        """Communication point reached, steps*h [s]."""
        return self.steps * self.step_size_s


#: range of an FMI 2.0 Integer (fmi2Integer is a C int) [-]
FMI2_INTEGER_RANGE = (-2**31, 2**31 - 1)


def check_fmu(fmu_path: str | PathLike) -> ModelDescription:
    """The model description of an FMI 2.0 co-simulation FMU that can run here.

    Checks, before anything is extracted or loaded: the file is a zip archive whose members
    all pass their CRC check, with a modelDescription.xml of an FMI 2.0 co-simulation FMU, a
    binary for this platform and, for a pythonfmu FMU, the slave script its
    ``resources/slavemodule.txt`` names (without it the binary crashes the process). Raises
    :class:`~railride.errors.UserError` naming what is wrong.
    """
    path = Path(fmu_path)
    if not path.is_file():
        if not path.exists():
            check_input_file(path, "FMU")  # says why: missing, under a file, a link loop
        raise UserError(f"FMU {quote(path)} is not a file")
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
            damaged = archive.testzip()
            slave = (archive.read("resources/slavemodule.txt").decode(errors="replace").strip()
                     if "resources/slavemodule.txt" in names else None)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, ValueError, zlib.error) as exc:
        raise UserError(f"FMU {path} is not a readable zip archive ({exc})") from None
    except OSError as exc:
        raise UserError(f"FMU {path} cannot be read: {exc.strerror or exc}") from None
    if damaged is not None:
        raise UserError(f"FMU {path} is damaged: its member {damaged} fails the zip CRC check")
    if "modelDescription.xml" not in names:
        raise UserError(f"FMU {path} has no modelDescription.xml: not an FMU")
    try:
        md = read_model_description(str(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception for a bad XML
        raise UserError(f"FMU {path} has an unreadable modelDescription.xml: "
                        f"{' '.join(str(exc).split())}") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise UserError(f"FMU {path} is not an FMI 2.0 co-simulation FMU (FMI {md.fmiVersion}"
                        f"{'' if md.coSimulation else ', no co-simulation interface'})")
    binary = f"binaries/{fmpy_platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if binary not in names:
        raise UserError(f"FMU {path} has no binary for this platform ({binary} is missing)")
    if slave is not None and f"resources/{slave}.py" not in names \
            and f"resources/{slave}/__init__.py" not in names:
        raise UserError(f"FMU {path} is incomplete: its slave script resources/{slave}.py "
                        f"(named by resources/slavemodule.txt) is missing")
    return md


def variable_unit(variable: ModelVariable) -> str:
    """The unit of a variable, its own or its declared type's; '' when it has none."""
    unit = variable.unit or (variable.declaredType.unit if variable.declaredType else None)
    return unit or ""


def _parse(variable: ModelVariable, value: object) -> ParameterValue:
    """Convert a value (a string from the command line, or typed) to the variable's type."""
    name, unit = variable.name, variable_unit(variable)
    unit_text = f" [{unit}]" if unit else ""
    kind = variable.type
    if kind == "Real":
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise UserError(f"{name} must be a real number{unit_text}; got {value!r}") from None
        if not math.isfinite(number):
            raise UserError(f"{name} must be finite{unit_text}; got {value!r}")
        for bound, holds, word in ((variable.min, lambda b: number >= b, ">="),
                                   (variable.max, lambda b: number <= b, "<=")):
            if bound is not None and not holds(float(bound)):
                raise UserError(f"{name} must be {word} {bound}{unit_text}; got {value!r}")
        return number
    if kind in ("Integer", "Enumeration"):
        try:
            number = int(str(value), 10) if not isinstance(value, int) else value
        except ValueError:
            raise UserError(f"{name} must be an integer; got {value!r}") from None
        for bound, holds, word in ((variable.min, lambda b: number >= b, ">="),
                                   (variable.max, lambda b: number <= b, "<=")):
            if bound is not None and not holds(int(bound)):
                raise UserError(f"{name} must be {word} {bound}; got {value!r}")
        low, high = FMI2_INTEGER_RANGE
        if not low <= number <= high:
            # fmpy would pass it as a C int, silently modulo 2^32
            raise UserError(f"{name} must be an FMI Integer, from {low} to {high}; got {value!r}")
        return int(number)
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text in ("true", "1", "yes", "on"):
            return True
        if text in ("false", "0", "no", "off"):
            return False
        raise UserError(f"{name} must be a boolean (true or false); got {value!r}")
    if kind == "String":
        return str(value)
    raise UserError(f"{name} has type {kind}, which railride cannot set")


def _nearest(name: str, names: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(names), n=3, cutoff=0.6)
    return f"; nearest: {', '.join(close)}" if close else ""


def format_value(variable: ModelVariable, value: ParameterValue) -> str:
    """A parameter value with its unit, e.g. ``'44.44444444444444 m/s'``; reals round-trip."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    else:
        text = repr(value) if isinstance(value, float) else str(value)
    unit = variable_unit(variable)
    return f"{text} {unit}" if unit else text


class FmuRunner:
    """Runs one FMI 2.0 co-simulation FMU at a fixed communication step into a sink.

    Parameters
    ----------
    fmu_path
        The ``.fmu`` file.
    outputs
        Names of the Real variables read each step, in the column order the sink receives.
    instance_name
        FMI instance name, shown in the FMU's log messages.
    on_log
        Called with each :class:`LogMessage` as the FMU logs it (e.g. to print warnings).
    block_samples
        Rows of the block buffer: the most samples handed to the sink in one call.
    max_block_wall_s
        A partly filled block is handed over once this much wall time has passed [s].
    unzip_dir
        Folder to extract the FMU into (the caller's, kept on close); default a temporary
        folder, deleted on close.
    """

    def __init__(self, fmu_path: str | PathLike, outputs: Sequence[str], *,
                 instance_name: str = "railride",
                 on_log: Callable[[LogMessage], None] | None = None,
                 block_samples: int = 256, max_block_wall_s: float = 0.2,
                 unzip_dir: str | PathLike | None = None):
        self.fmu_path = Path(fmu_path)
        self.model_description: ModelDescription = check_fmu(self.fmu_path)
        self.variables: dict[str, ModelVariable] = {
            v.name: v for v in self.model_description.modelVariables}
        self.parameters: dict[str, ModelVariable] = {
            name: v for name, v in self.variables.items() if v.causality == "parameter"}
        self.outputs = tuple(outputs)
        for name in self.outputs:
            variable = self.variables.get(name)
            if variable is None:
                raise UserError(f"the FMU has no variable {name!r}{_nearest(name, self.variables)}")
            if variable.type != "Real":
                raise UserError(f"output {name} must be a Real; the FMU declares {variable.type}")
        self.instance_name = instance_name
        self.on_log = on_log
        self.messages: deque[LogMessage] = deque(maxlen=200)
        self.max_block_wall_s = float(max_block_wall_s)
        n = len(self.outputs)
        self._output_refs = (fmi2ValueReference * n)(
            *(self.variables[name].valueReference for name in self.outputs))
        self._block = np.zeros((int(block_samples), n))
        base = self._block.ctypes.data
        self._rows = [cast(base + i * self._block.strides[0], POINTER(c_double))
                      for i in range(len(self._block))]
        self._owns_unzip_dir = unzip_dir is None
        #: SHA-256 of the FMU file that the runner extracted and runs (hex), for the logs
        self.sha256 = file_sha256(self.fmu_path)
        self._unzip_dir = str(extract(str(self.fmu_path), unzipdir=unzip_dir))
        self._slave: FMU2Slave | None = None
        self._callbacks = self._make_callbacks()
        self._needs_reset = False

    # -- parameters -----------------------------------------------------------------------

    def check_parameters(self, values: Mapping[str, object]) -> dict[str, ParameterValue]:
        """Validate parameter settings against the model description; typed values.

        Raises :class:`~railride.errors.UserError` for an unknown name (naming the nearest
        parameters), a variable that is not a parameter, or a value of the wrong type or out
        of the declared min/max.
        """
        checked = {}
        for name, value in values.items():
            variable = self.parameters.get(name)
            if variable is None:
                other = self.variables.get(name)
                if other is not None:
                    raise UserError(f"{name} is an FMU {other.causality}, not a parameter")
                hint = _nearest(name, self.parameters) or (
                    "; parameters: " + ", ".join(self.parameters))
                raise UserError(f"unknown FMU parameter {name!r}{hint}")
            checked[name] = _parse(variable, value)
        return checked

    def parameter_values(self, overrides: Mapping[str, object] = {}) -> dict[str, ParameterValue]:
        """Every parameter's value for a run with these overrides: start values, then overrides."""
        values = {name: _parse(v, v.start) for name, v in self.parameters.items()
                  if v.start is not None}
        values.update(self.check_parameters(overrides))
        return values

    # -- running --------------------------------------------------------------------------

    def run(self, n_steps: int, step_size_s: float, sink: Sink, *,
            parameters: Mapping[str, object] = {}, stop: threading.Event | None = None,
            progress: Callable[[int], None] | None = None,
            inputs: tuple[Sequence[str], np.ndarray] | None = None) -> RunResult:
        """Simulate ``n_steps`` communication steps of ``step_size_s`` from t = 0.

        Parameters
        ----------
        n_steps
            Communication steps to take.
        step_size_s
            Communication step h [s].
        sink
            ``sink(first_sample, outputs)`` receives samples 0 .. n_steps in order, in blocks;
            ``outputs`` is (samples, len(self.outputs)) in the FMU's units, valid during the
            call; sample k is at t = k*h.
        parameters
            FMU parameter name -> value (typed, or text as on the command line).
        stop
            When set (e.g. from a signal handler), the run ends after the current step.
        progress
            Called with the number of completed steps after each block.
        inputs
            ``(names, values)``: Real inputs set before initialisation (row 0) and before each
            ``fmi2DoStep`` from t_k (row k), ``values`` of shape (n_steps + 1, len(names)) in the
            FMU's units; what the FMU does between communication points is its own hold.

        Returns the :class:`RunResult`; raises :class:`FmuError` when the FMU fails.
        """
        if n_steps < 0 or not step_size_s > 0:
            raise ValueError(f"need n_steps >= 0 and step_size_s > 0; got {n_steps}, {step_size_s}")
        values = self.check_parameters(parameters)
        feed = self._input_feed(inputs, n_steps)
        stop = stop if stop is not None else threading.Event()
        started = time.monotonic()
        self.messages.clear()
        slave = self._prepare(values, n_steps * step_size_s, feed)
        steps = self._loop(slave, n_steps, float(step_size_s), sink, stop, progress, feed)
        self.call(slave.terminate, steps * step_size_s, steps)
        return RunResult(steps=steps, requested_steps=n_steps, step_size_s=float(step_size_s),
                         interrupted=steps < n_steps, wall_s=time.monotonic() - started)

    def _input_feed(self, inputs, n_steps: int):
        """``(refs, n, values, row pointer)`` for :meth:`_loop`, or None; checks the inputs."""
        if inputs is None:
            return None
        names, values = inputs
        for name in names:
            variable = self.variables.get(name)
            if variable is None or variable.causality != "input" or variable.type != "Real":
                raise UserError(f"the FMU has no Real input {name!r}{_nearest(name, self.variables)}")
        values = np.ascontiguousarray(values, dtype=np.float64)
        if values.shape != (n_steps + 1, len(names)):
            raise ValueError(f"inputs must be (n_steps + 1, {len(names)}); got {values.shape}")
        refs = (fmi2ValueReference * len(names))(*(self.variables[n].valueReference for n in names))
        base, stride = values.ctypes.data, values.strides[0]
        return refs, len(names), values, lambda k: cast(base + k * stride, POINTER(c_double))

    def instance(self) -> FMU2Slave:
        """The FMU's instance for a new run: instantiated on first use (logging on, the
        runner's logger), reset before every later run; :class:`FmuError` if it fails."""
        if self._slave is None:
            md = self.model_description
            self._slave = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip_dir,
                                    modelIdentifier=md.coSimulation.modelIdentifier,
                                    instanceName=self.instance_name)
            try:
                self._slave.instantiate(callbacks=self._callbacks, loggingOn=True)
            except Exception:  # fmpy raises a bare Exception when fmi2Instantiate returns NULL
                self._slave = None
                raise FmuError("fmi2Instantiate", None, 0.0, 0, list(self.messages)) from None
        elif self._needs_reset:
            self.call(self._slave.reset, 0.0, 0)
        self._needs_reset = True
        return self._slave

    def set_parameters(self, slave: FMU2Slave, values: Mapping[str, ParameterValue]) -> None:
        """Set checked parameter values (:meth:`check_parameters`) on the instance, by type."""
        by_type: dict[str, tuple[list[int], list]] = {}
        for name, value in values.items():
            variable = self.parameters[name]
            refs, vals = by_type.setdefault(variable.type, ([], []))
            refs.append(variable.valueReference)
            vals.append(value)
        setters = {"Real": slave.setReal, "Integer": slave.setInteger,
                   "Enumeration": slave.setInteger, "Boolean": slave.setBoolean,
                   "String": lambda r, v: slave.setString(r, [s.encode() for s in v])}
        for kind, (refs, vals) in by_type.items():
            self.call(lambda: setters[kind](refs, vals), 0.0, 0)

    def _prepare(self, values: Mapping[str, ParameterValue], stop_time_s: float,
                 feed=None) -> FMU2Slave:
        slave = self.instance()
        self.call(lambda: slave.setupExperiment(startTime=0.0, stopTime=stop_time_s), 0.0, 0)
        self.set_parameters(slave, values)
        self.call(slave.enterInitializationMode, 0.0, 0)
        if feed is not None:
            refs, n, _, row = feed
            self.call(lambda: slave.fmi2SetReal(slave.component, refs, n, row(0)), 0.0, 0)
        self.call(slave.exitInitializationMode, 0.0, 0)
        return slave

    def _loop(self, slave: FMU2Slave, n_steps: int, h: float, sink: Sink,
              stop: threading.Event, progress: Callable[[int], None] | None, feed=None) -> int:
        # the FMU's own functions without fmpy's wrappers, and untyped: ctypes then passes the
        # C values made here as they are, at about half the cost per call of typed functions
        # (fmpy's argtypes convert every argument on every call; measured)
        dll = CDLL(slave.dll._name, handle=slave.dll._handle)
        do_step, get_real, set_real = dll.fmi2DoStep, dll.fmi2GetReal, dll.fmi2SetReal
        for function in (do_step, get_real, set_real):
            function.restype = c_int
        component, step, true = c_void_p(slave.component), c_double(h), c_int(fmi2True)
        in_refs, n_in, in_values, in_row = feed if feed is not None else (None, 0, None, None)
        refs, n_refs = self._output_refs, c_size_t(len(self._output_refs))
        n_in_c = c_size_t(n_in)
        rows, block = self._rows, self._block
        rows_per_block, max_wall = len(rows), self.max_block_wall_s
        is_set, clock = stop.is_set, time.monotonic
        # the steps in C (steps.c), a chunk per call, where a C compiler is found
        c_steps = load_steps()
        if c_steps is not None:
            functions = [cast(f, c_void_p) for f in (do_step, get_real, set_real)]
            inputs = None if in_values is None else in_values.ctypes.data_as(POINTER(c_double))
            failed, failed_status = c_int(0), c_int(0)
        chunk = 1
        k = first = row = 0
        deadline = clock() + max_wall
        try:
            status = get_real(component, refs, n_refs, rows[0])  # the initialised outputs
            if status > fmi2Warning:
                raise FMICallException("fmi2GetReal", status)
            row = 1
            while k < n_steps and not is_set():
                if c_steps is not None:
                    count = min(chunk, n_steps - k, rows_per_block - row)
                    started = clock()
                    done = c_steps(*functions, component, k, count, h, refs, n_refs, rows[row],
                                   in_refs, n_in_c, inputs, byref(failed), byref(failed_status))
                    k += done
                    row += done
                    if failed.value:
                        raise FMICallException(_STEP_CALLS[failed.value], failed_status.value)
                    # chunks of about a millisecond: a stop or a block due by wall time waits
                    # no longer than that
                    chunk = min(2 * chunk, rows_per_block) if clock() - started < 1e-3 \
                        else max(1, chunk // 2)
                else:
                    # the inputs at t_k, held by the FMU over the step from t_k
                    if n_in and (status := set_real(component, in_refs, n_in_c,
                                                    in_row(k))) > fmi2Warning:
                        raise FMICallException("fmi2SetReal", status)
                    if (status := do_step(component, c_double(k * h), step, true)) > fmi2Warning:
                        raise FMICallException("fmi2DoStep", status)
                    if (status := get_real(component, refs, n_refs, rows[row])) > fmi2Warning:
                        raise FMICallException("fmi2GetReal", status)
                    k += 1
                    row += 1
                if row == rows_per_block or clock() >= deadline:
                    sink(first, block[:row])
                    first += row
                    row = 0
                    deadline = clock() + max_wall
                    if progress is not None:
                        progress(k)
        except FMICallException as exc:
            if row:
                sink(first, block[:row])
            if exc.status >= 4:  # fatal: the instance is unusable, even for reset
                self._discard_instance()
            raise FmuError(exc.function, exc.status, k * h, k, list(self.messages)) from None
        if row:
            sink(first, block[:row])
        if progress is not None:
            progress(k)
        return k

    def call(self, function: Callable[[], object], time_s: float, steps: int):
        """Call an fmpy method, turning a failed FMI status into :class:`FmuError` (at
        ``time_s`` [s], after ``steps`` steps); a fatal status discards the instance."""
        try:
            return function()
        except FMICallException as exc:
            if exc.status >= 4:
                self._discard_instance()
            raise FmuError(exc.function, exc.status, time_s, steps, list(self.messages)) from None

    def _discard_instance(self) -> None:
        slave, self._slave = self._slave, None
        if slave is not None and slave.component is not None:
            slave.freeInstance()

    # -- logging and life cycle -------------------------------------------------------------

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def logger(_env, _instance, status, category, message):
            entry = LogMessage(int(status), (category or b"").decode(errors="replace"),
                               (message or b"").decode(errors="replace"))
            self.messages.append(entry)
            if self.on_log is not None:
                self.on_log(entry)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # fmpy's native proxy formats the variadic message before it reaches Python
        addLoggerProxy(byref(callbacks))
        return callbacks

    def close(self) -> None:
        """Free the instance; delete the extracted FMU unless it went to the caller's folder."""
        self._discard_instance()
        if self._owns_unzip_dir:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)

    @property
    def block_samples(self) -> int:
        """The most samples handed to the sink in one call [-]."""
        return len(self._block)

    def __enter__(self) -> "FmuRunner":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class OutputRecorder:
    """A sink that keeps every sample in memory, for short runs and sweeps.

    ``values`` is (n_steps + 1, outputs) [the FMU's units], row k at t = k*h; rows past
    ``samples`` stay NaN.
    """

    def __init__(self, n_steps: int, n_outputs: int):
        self.values = np.full((n_steps + 1, n_outputs), np.nan)
        self.samples = 0

    def __call__(self, first_sample: int, outputs: np.ndarray) -> None:
        self.values[first_sample:first_sample + len(outputs)] = outputs
        self.samples = first_sample + len(outputs)

    @property
    def recorded(self) -> np.ndarray:
        """The rows received so far."""
        return self.values[:self.samples]
