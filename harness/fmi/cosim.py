"""Run an SSP system of FMI 2.0 co-simulation FMUs through fmpy and stream every step into MCAP.

:func:`cosimulate` is the master behind ``railride cosim``. The coupling is libcosim's
fixed-step algorithm (``fixed_step_algorithm.cpp``: every simulator steps from t_k, then the
outputs of every connection are transferred), i.e. Jacobi: the inputs of every component over
step k+1 are the outputs of its sources after step k, whatever the order. Initialisation is
libcosim's too: parameters set after instantiation, ``fmi2EnterInitializationMode``, N rounds
(N the number of components) of reading every connection's source and setting its target,
``fmi2ExitInitializationMode``, and one more transfer; so both masters give the same numbers
(the tests compare them on one SSP). Components are stepped in the SSD's order, which
changes nothing in Jacobi but the order of calls.

The coupling delays every signal by one step: a controller's output computed from the
vehicle's state at t_k reaches the vehicle over [t_{k+1}, t_{k+2}] (see
:mod:`railride_model.skyhook` for its transfer function, which ``railride reference`` uses).

The log has every output of every component at t = t_0 + k h, k = 0 (initialised) .. n. A
component that is the RailVehicle FMU (it has every output of the ride log) is logged under the
topics of ``railride simulate``'s log (:data:`~railride.log.writer.RIDE_TOPICS`), so ``railride
wz`` and the Foxglove layout read it as they read a simulate log; every other component's
outputs go to the topic ``/<component>``, one field per output (its name with dots as
underscores). If several components are vehicles, the first is the ride log's. Metadata:
``railride.run`` (command, the SSP and its SHA-256, step, steps), ``railride.components``
(each component's FMU, GUID and SHA-256), ``railride.parameters`` (every parameter set, by
``component.variable``, with its unit), ``railride.versions``, ``railride.stop`` when the run
ends early; the SSD is attached. The vehicle's /carbody/acceleration gets its comfort channels
as in a simulate log (:class:`railride.comfort.annotate.LiveComfort`).
"""

from __future__ import annotations

import datetime
import math
import shutil
import tempfile
import threading
import time
import zipfile
from contextlib import ExitStack, nullcontext
from ctypes import POINTER, c_double, cast
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from fmpy.fmi2 import fmi2True, fmi2ValueReference

from railride.comfort.annotate import LiveComfort
from railride.errors import UserError
from railride.files import check_output_file, is_write_error
from railride.fmi.runner import FmuError, FmuRunner, LogMessage, format_value, variable_unit
from railride.fmi.simulate import (EXIT_FMU_ERROR, EXIT_INTERRUPTED, EXIT_OK, _versions,
                                   log_bytes)
from railride.fmi.ssp import SspSystem, read_ssp
from railride.interrupts import stop_on_signals
from railride.limits import check_disk_space
from railride.log.writer import (RIDE_TOPICS, LogTap, LogTopic, RideLogWriter, float64_topic,
                                 output_names, ros2_field_name)
from railride_model.interface import simulator_from_values

#: communication step when neither --step-s nor the SSP's osp:FixedStepAlgorithm gives one [s]
DEFAULT_STEP_S = 0.002
#: duration when neither --duration-s nor the SSP's default experiment gives one [s]
DEFAULT_DURATION_S = 300.0
#: samples handed to the log at once, and the most wall time a partial block waits [s]
BLOCK_SAMPLES, MAX_BLOCK_WALL_S = 256, 0.2


@dataclass
class _Member:
    """A component of the running system: its FMU runner and its part of the exchange."""

    name: str
    runner: FmuRunner
    parameters: dict
    outputs: tuple[str, ...]
    #: the outputs' values after the last step, read in one fmi2GetReal
    values: np.ndarray = field(default=None)
    inputs: tuple[str, ...] = ()
    input_values: np.ndarray = field(default=None)


@dataclass(frozen=True)
class CosimOutcome:
    """How a co-simulation ended: steps logged, wall time, why it stopped early (or None)."""

    out: Path
    steps: int
    step_size_s: float
    wall_s: float
    stop_reason: str | None = None
    error: str | None = None

    @property
    def exit_code(self) -> int:
        """0 completed, 1 an FMU or write error, 130 interrupted."""
        if self.error is not None:
            return EXIT_FMU_ERROR
        return EXIT_INTERRUPTED if self.stop_reason else EXIT_OK

    @property
    def end_time_s(self) -> float:
        """Simulated time the log reaches, from the start [s]."""
        return self.steps * self.step_size_s


def _fmu_type(variable) -> str:
    return "Integer" if variable.type == "Enumeration" else variable.type


def _check_system(system: SspSystem, members: dict[str, _Member]) -> None:
    """Each connector against its FMU: the variable exists, has the connector's kind and type;
    each connection from an output to an input of the same type, each input fed once."""
    where = str(system.path)
    for component in system.components:
        variables = members[component.name].runner.variables
        for connector in component.connectors.values():
            variable = variables.get(connector.name)
            if variable is None:
                raise UserError(f"{where}: component {component.name!r}: connector "
                                f"{connector.name!r} is no variable of its FMU")
            if connector.type is not None and connector.type != _fmu_type(variable):
                raise UserError(f"{where}: component {component.name!r}: connector "
                                f"{connector.name!r} is declared {connector.type}; the FMU's "
                                f"variable is {variable.type}")
    fed: dict[tuple[str, str], str] = {}
    for c in system.connections:
        source = members[c.start_element].runner.variables[c.start_connector]
        target = members[c.end_element].runner.variables[c.end_connector]
        if source.causality != "output":
            raise UserError(f"{where}: connection {c}: {c.start_element}.{c.start_connector} is "
                            f"an FMU {source.causality}, not an output")
        if target.causality != "input":
            raise UserError(f"{where}: connection {c}: {c.end_element}.{c.end_connector} is an "
                            f"FMU {target.causality}, not an input")
        if _fmu_type(source) != _fmu_type(target):
            raise UserError(f"{where}: connection {c}: type mismatch, {source.type} output to "
                            f"{target.type} input")
        if source.type != "Real":
            raise UserError(f"{where}: connection {c}: railride cosim connects Real variables; "
                            f"this one is {source.type}")
        key = (c.end_element, c.end_connector)
        if key in fed:
            raise UserError(f"{where}: connection {c}: {c.end_element}.{c.end_connector} is "
                            f"already fed by {fed[key]}")
        fed[key] = f"{c.start_element}.{c.start_connector}"


def _parameters(system: SspSystem, members: dict[str, _Member],
                settings: Mapping[str, str]) -> None:
    """The SSP's parameter bindings and the --set values, checked by each FMU's description."""
    for component in system.components:
        runner = members[component.name].runner
        try:
            members[component.name].parameters = runner.check_parameters(
                {name: value for name, (_, value) in component.parameters.items()})
        except UserError as exc:
            raise UserError(f"{system.path}: component {component.name!r}: {exc}") from None
    for key, value in settings.items():
        name, dot, variable = key.partition(".")
        if not dot or name not in members:
            raise UserError(f"--set {key}: expected COMPONENT.VARIABLE with a component of "
                            f"{system.path} ({', '.join(members)})")
        try:
            members[name].parameters.update(members[name].runner.check_parameters({variable: value}))
        except UserError as exc:
            raise UserError(f"--set {key}: {exc}") from None
    for member in members.values():
        if _is_vehicle(member):
            # the vehicle built as its FMU will build it: a bad value refused before the run
            simulator_from_values(member.runner.parameter_values(member.parameters))


def _is_vehicle(member: _Member) -> bool:
    return set(output_names()) <= {n for n, v in member.runner.variables.items()
                                   if v.causality == "output"}


def _topics(members: list[_Member]) -> tuple[tuple[LogTopic, ...], list[tuple[int, int]]]:
    """The log's topics and, per column, (member index, output index)."""
    topics: list[LogTopic] = []
    columns: list[tuple[int, int]] = []
    vehicle = next((i for i, m in enumerate(members) if _is_vehicle(m)), None)
    for i, member in enumerate(members):
        if i == vehicle:
            topics.extend(RIDE_TOPICS)
            columns.extend((i, member.outputs.index(name)) for name in output_names())
            rest = [n for n in member.outputs if n not in output_names()]
        else:
            rest = list(member.outputs)
        if rest:
            variables = member.runner.variables
            topics.append(float64_topic(f"/{member.name}", [
                (ros2_field_name(n), n, variable_unit(variables[n])) for n in rest]))
            columns.extend((i, member.outputs.index(n)) for n in rest)
    return tuple(topics), columns


def cosimulate(ssp: str | Path, out: str | Path, *, duration_s: float | None = None,
               step_s: float | None = None, settings: Mapping[str, str] = {},
               stop: threading.Event | None = None, command: str = "",
               on_log: Callable[[str, LogMessage], None] | None = None,
               tap: LogTap | None = None, comfort: bool = True) -> CosimOutcome:
    """Run the SSP's system from its start time for ``duration_s`` at the fixed step
    ``step_s`` [s], every step into the MCAP log ``out``.

    Bad input (the SSP, its FMUs against its connectors, a parameter, the log's path) raises
    UserError before the log exists. Once it exists the log is always finished: an FMU error
    ends the run with a ``railride.stop`` record giving the component, the FMU's messages and
    the time; a set ``stop`` event (SIGINT/SIGTERM when ``stop`` is None) after the current
    step. ``on_log(component, message)`` sees every message of every FMU as it comes; ``tap``
    every channel and message of the log as it is written (``--live``). With ``comfort`` the
    log also carries the comfort channels of the vehicle's /carbody/acceleration, computed as
    the run goes (:class:`~railride.comfort.annotate.LiveComfort`; none without a vehicle
    component).
    """
    started = time.monotonic()
    system = read_ssp(ssp)
    out = Path(out)
    h = DEFAULT_STEP_S if step_s is None and system.step_size_s is None else \
        float(step_s if step_s is not None else system.step_size_s)
    if not (math.isfinite(h) and h > 0):
        raise UserError(f"--step-s must be positive and finite [s]; got {h:g}")
    if duration_s is None:
        duration_s = DEFAULT_DURATION_S if system.stop_time_s is None else \
            system.stop_time_s - system.start_time_s
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise UserError(f"--duration-s must be positive and finite [s]; got {duration_s:g}")
    n_steps = round(duration_s / h)
    if n_steps < 1:
        raise UserError(f"--duration-s must last at least one step of {h:g} s [s]; got "
                        f"{duration_s:g}")
    check_output_file(out, "--out", kind="mcap", inputs=[("SSP", Path(ssp))])
    check_disk_space(out.parent, log_bytes(duration_s, 1 / h), f"a log of {duration_s:g} s at "
                     f"{1 / h:g} Hz", "simulate a shorter duration or write the log elsewhere")
    t0 = system.start_time_s
    with ExitStack() as stack:
        stop = stack.enter_context(stop_on_signals() if stop is None else nullcontext(stop))
        scratch = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="railride_cosim_")))
        members: dict[str, _Member] = {}
        with zipfile.ZipFile(system.path) as archive:
            for index, component in enumerate(system.components):
                fmu = scratch / f"{index}_{Path(component.source).name}"
                with archive.open(component.source) as src, open(fmu, "wb") as dst:
                    shutil.copyfileobj(src, dst)
                try:
                    runner = FmuRunner(fmu, (), instance_name=component.name,
                                       on_log=None if on_log is None else
                                       (lambda m, n=component.name: on_log(n, m)))
                except UserError as exc:
                    raise UserError(f"{system.path}: component {component.name!r}: {exc}") from None
                stack.callback(runner.close)
                outputs = tuple(n for n, v in runner.variables.items()
                                if v.causality == "output" and v.type == "Real")
                members[component.name] = _Member(component.name, runner, {}, outputs)
        _check_system(system, members)
        _parameters(system, members, settings)
        order = list(members.values())
        topics, columns = _topics(order)
        out.parent.mkdir(parents=True, exist_ok=True)
        log = RideLogWriter(out, h, topics=topics, tap=tap)
        channels = LiveComfort.for_log(log, command) if comfort else None
        if channels is not None and tap is not None:
            tap.hold_back(channels.lag_s(BLOCK_SAMPLES))
        master = _Master(system, order, h, t0)
        try:
            log.start()
            _write_metadata(log, system, order, h, n_steps, command)
            try:
                steps, reason = master.run(n_steps, channels or log, columns, stop)
                failure = None
            except _ComponentError as exc:
                failure = exc
                reason = f"component {failure.component!r}: {failure.error}"
            if channels is not None:
                channels.finish(reason)
            if failure is not None:
                log.add_metadata("railride.stop", _stop_record(failure.error.time_s - t0,
                                                               failure.error.steps, reason))
                log.finish()
                brief = f"component {failure.component!r}: {failure.error.brief}"
                return CosimOutcome(out, failure.error.steps, h, time.monotonic() - started,
                                    brief, brief)
            if reason:
                log.add_metadata("railride.stop", _stop_record(steps * h, steps, reason))
            log.finish()
            return CosimOutcome(out, steps, h, time.monotonic() - started, reason)
        except BaseException as exc:
            if isinstance(exc, OSError) and is_write_error(exc) and log.started:
                reason = f"cannot write the log: {exc.strerror or exc}"
                samples = log.finish_after_error("railride.stop", lambda n: _stop_record(
                    max(n - 1, 0) * h, max(n - 1, 0), reason))
                return CosimOutcome(out, max(samples - 1, 0), h, time.monotonic() - started,
                                    reason, reason)
            if log.started and not log.finished:
                n = log.samples_written
                log.add_metadata("railride.stop", _stop_record(
                    max(n - 1, 0) * h, max(n - 1, 0),
                    str(exc) if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"))
                log.finish()
            raise


class _ComponentError(Exception):
    """An FMU error of one component."""

    def __init__(self, component: str, error: FmuError):
        super().__init__(f"{component}: {error}")
        self.component, self.error = component, error


class _Master:
    """The fixed-step Jacobi loop over the members, libcosim's initialisation first."""

    def __init__(self, system: SspSystem, members: list[_Member], h: float, t0: float):
        self.members, self.h, self.t0 = members, h, t0
        index = {m.name: i for i, m in enumerate(members)}
        for m in members:
            m.values = np.zeros(len(m.outputs))
            m.inputs = tuple(c.end_connector for c in system.connections
                             if c.end_element == m.name)
            m.input_values = np.zeros(len(m.inputs))
        # each input's source as (member index, output index), in each member's input order
        self.sources = [[next((index[c.start_element], members[index[c.start_element]].outputs
                               .index(c.start_connector)) for c in system.connections
                              if c.end_element == m.name and c.end_connector == name)
                         for name in m.inputs] for m in members]

    def _refs(self, member: _Member, names) -> object:
        return (fmi2ValueReference * len(names))(
            *(member.runner.variables[n].valueReference for n in names))

    def _guard(self, member: _Member, function, time_s: float, steps: int):
        try:
            return member.runner.call(function, time_s, steps)
        except FmuError as error:
            raise _ComponentError(member.name, error) from None

    def _read(self, steps: int, t: float) -> None:
        for m, slave, refs in zip(self.members, self.slaves, self.out_refs):
            if len(m.outputs):
                ptr = cast(m.values.ctypes.data, POINTER(c_double))
                self._guard(m, lambda: slave.fmi2GetReal(slave.component, refs,
                                                         len(m.outputs), ptr), t, steps)

    def _transfer(self, steps: int, t: float) -> None:
        for m, slave, refs, sources in zip(self.members, self.slaves, self.in_refs, self.sources):
            if not m.inputs:
                continue
            for j, (i, k) in enumerate(sources):
                m.input_values[j] = self.members[i].values[k]
            ptr = cast(m.input_values.ctypes.data, POINTER(c_double))
            self._guard(m, lambda: slave.fmi2SetReal(slave.component, refs, len(m.inputs), ptr),
                        t, steps)

    def run(self, n_steps: int, log, columns, stop: threading.Event):
        """Initialise and step into ``log`` (a :class:`RideLogWriter`, or a sink with its
        ``write_samples``); (steps taken, why the run stopped early or None)."""
        members, h, t0 = self.members, self.h, self.t0
        for m in members:
            m.runner.messages.clear()
        self.slaves = []
        for m in members:
            try:
                self.slaves.append(m.runner.instance())
            except FmuError as error:
                raise _ComponentError(m.name, error) from None
        self.out_refs = [self._refs(m, m.outputs) for m in members]
        self.in_refs = [self._refs(m, m.inputs) for m in members]
        stop_time = t0 + n_steps * h
        for m, slave in zip(members, self.slaves):
            try:
                m.runner.set_parameters(slave, m.parameters)
            except FmuError as error:
                raise _ComponentError(m.name, error) from None
            self._guard(m, lambda: slave.setupExperiment(startTime=t0, stopTime=stop_time), t0, 0)
            self._guard(m, slave.enterInitializationMode, t0, 0)
        for _ in range(len(members)):  # libcosim's rounds that propagate initial values
            self._read(0, t0)
            self._transfer(0, t0)
        for m, slave in zip(members, self.slaves):
            self._guard(m, slave.exitInitializationMode, t0, 0)
        self._read(0, t0)
        self._transfer(0, t0)
        block = np.empty((BLOCK_SAMPLES, len(columns)))
        col_member = np.array([c[0] for c in columns], dtype=int)
        col_output = np.array([c[1] for c in columns], dtype=int)

        def row_into(r: int) -> None:
            for i, m in enumerate(members):
                sel = col_member == i
                block[r, sel] = m.values[col_output[sel]]

        row_into(0)
        rows, first, k = 1, 0, 0
        deadline = time.monotonic() + MAX_BLOCK_WALL_S
        do_steps = [(m, slave, slave.fmi2DoStep) for m, slave in zip(members, self.slaves)]
        try:
            while k < n_steps and not stop.is_set():
                t = t0 + k * h
                for m, slave, do_step in do_steps:
                    self._guard(m, lambda: do_step(slave.component, t, h, fmi2True), t, k)
                k += 1
                self._read(k, t0 + k * h)
                self._transfer(k, t0 + k * h)
                row_into(rows)
                rows += 1
                if rows == BLOCK_SAMPLES or time.monotonic() >= deadline:
                    log.write_samples(first, block[:rows])
                    first, rows = first + rows, 0
                    deadline = time.monotonic() + MAX_BLOCK_WALL_S
        finally:
            if rows:
                log.write_samples(first, block[:rows])
        if k < n_steps:
            return k, getattr(stop, "reason", "interrupted by a stop request")
        for m, slave in zip(members, self.slaves):
            self._guard(m, slave.terminate, t0 + k * h, k)
        return k, None


def _stop_record(time_s: float, steps: int, reason: str) -> dict[str, str]:
    return {"time_s": repr(time_s), "steps": str(steps), "reason": reason}


def _write_metadata(log: RideLogWriter, system: SspSystem, members: list[_Member], h: float,
                    n_steps: int, command: str) -> None:
    log.add_metadata("railride.run", {
        "command": command, "ssp": str(system.path), "ssp_sha256": system.sha256,
        "system": system.name or "", "components": " ".join(m.name for m in members),
        "coupling": "fixed step, Jacobi (libcosim's fixed-step algorithm): the inputs over "
                    "step k+1 are the outputs after step k",
        "start_time_s": repr(system.start_time_s), "step_size_s": repr(h),
        "sample_rate_hz": repr(1 / h), "steps": str(n_steps), "duration_s": repr(n_steps * h),
        "log_time": "k*h [ns] from the system's start time: outputs at t = t0 + k*h, k = 0 "
                    "(initialised) to steps",
        "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    })
    components = {}
    parameters = {}
    for m in members:
        md = m.runner.model_description
        components[m.name] = f"{next(c.source for c in system.components if c.name == m.name)}"
        components[f"{m.name}.guid"] = md.guid
        components[f"{m.name}.sha256"] = m.runner.sha256
        components[f"{m.name}.model_name"] = md.modelName
        for name, value in m.runner.parameter_values(m.parameters).items():
            parameters[f"{m.name}.{name}"] = format_value(m.runner.parameters[name], value)
    log.add_metadata("railride.components", components)
    log.add_metadata("railride.parameters", parameters)
    log.add_metadata("railride.versions", _versions())
    log.add_attachment("SystemStructure.ssd", "application/xml", system.ssd)
