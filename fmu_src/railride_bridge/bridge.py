"""The Python half of the bridge: one FMI instance of a pythonfmu slave (see __init__.py)."""

from __future__ import annotations

import importlib
import math
import sys
import traceback

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
_INF = math.inf
#: the log category of each status (pythonfmu's default LogCategories)
STATUS_CATEGORIES = ("logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                     "logStatusFatal")

# states of the FMI 2.0 co-simulation state machine
INSTANTIATED, INITIALISING, STEPPING, TERMINATED, FAILED = (
    "instantiated", "initialization mode", "step mode", "terminated", "error")
_SETTABLE = {  # (causality, variability) -> states in which fmi2Set* may change it
    (Fmi2Causality.parameter, Fmi2Variability.fixed): (INSTANTIATED, INITIALISING),
    (Fmi2Causality.parameter, Fmi2Variability.tunable): (INSTANTIATED, INITIALISING, STEPPING),
    (Fmi2Causality.input, None): (INSTANTIATED, INITIALISING, STEPPING),
}
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


class Refused(Exception):
    """A call the FMU refuses; the instance stays as it was."""


def _article(word: str) -> str:
    return f"{'an' if word[0].lower() in 'aeiou' else 'a'} {word}"


def _type_name(variable) -> str:
    return next(name for name, kind in _TYPES.items() if isinstance(variable, kind))


class Bridge:
    """One FMI instance of a pythonfmu slave class, driven by the native bridge.

    Parameters
    ----------
    slave_module, slave_class
        Where the slave class is (the FMU's resources folder is on ``sys.path``).
    instance_name, resources, visible
        As pythonfmu passes them to the slave.
    logging_on
        ``loggingOn`` of ``fmi2Instantiate``: debug messages of every category.
    interpreter
        How the bridge found Python, for the first debug message.
    """

    def __init__(self, slave_module: str, slave_class: str, instance_name: str,
                 resources: str, visible: bool, logging_on: bool, interpreter: str):
        self.slave_class = getattr(importlib.import_module(slave_module), slave_class)
        self.instance_name, self.resources, self.visible = instance_name, resources, bool(visible)
        self.log: list[tuple[int, str, str]] = []
        self.strings: tuple[str, ...] = ()
        self.categories = tuple(self.slave_class.log_categories)
        self._debug_on = dict.fromkeys(self.categories, bool(logging_on))
        self._interpreter = interpreter
        self._new_slave()

    # -- instance and buffers ----------------------------------------------------------

    def _new_slave(self) -> None:
        slave = self.slave_class(instance_name=self.instance_name, resources=self.resources,
                                 visible=self.visible)
        self.slave, self.vars = slave, slave.vars
        n = max(self.vars, default=-1) + 1
        outputs = [vr for vr, v in self.vars.items()
                   if isinstance(v, Real) and v.causality == Fmi2Causality.output]
        reals = getattr(slave, "fmi_reals", None)
        if reals is None:
            self.reals = np.zeros(n)
            self._copied = [self.vars[vr].getter for vr in outputs]
            contiguous = outputs == list(range(outputs[0], outputs[0] + len(outputs))) \
                if outputs else True
            self._copy_to = slice(outputs[0], outputs[-1] + 1) if outputs and contiguous \
                else outputs
            self._mirrored = np.array(outputs, dtype=np.intp)
        else:
            if reals.dtype != np.float64 or reals.ndim != 1 or len(reals) < n \
                    or not reals.flags.c_contiguous:
                raise TypeError(f"{type(slave).__name__}.fmi_reals must be a contiguous float64 "
                                f"array of at least {n} values")
            self.reals = reals
            self._copied, self._copy_to = [], []
            self._mirrored = np.array(slave.fmi_mirrored_reals, dtype=np.intp)
        self.valid = np.zeros(len(self.reals), dtype=np.uint8)
        self.state = INSTANTIATED
        self.time = self.start_time = 0.0
        self._failure = ""
        self._debug(f"{type(slave).__name__} {self.instance_name!r}: Python "
                    f"{sys.version.split()[0]} ({self._interpreter}), prefix {sys.prefix}, "
                    f"resources {self.resources}")

    def _publish(self) -> None:
        """Make the mirrored Reals current and valid (after init, a set, a restore)."""
        self._copy()
        self.valid[self._mirrored] = 1

    def _copy(self) -> None:
        """Copy the outputs of a slave without ``fmi_reals`` into :attr:`reals`."""
        if self._copied:
            self.reals[self._copy_to] = [getter() for getter in self._copied]

    # -- steps the host takes itself (the engine) --------------------------------------------

    def engine(self, current_time: float, step_size: float):
        """The slave's engine for steps of ``step_size`` [s] from ``current_time`` [s] on (its
        ``fmi_engine``: the engine, the held inputs' value references and values), where the
        bridge would take such a step: in step mode, at the time the last step ended, a
        positive finite step; otherwise None."""
        engine = getattr(self.slave, "fmi_engine", None)
        now = self.time
        if engine is None or not (self.state is STEPPING and 0.0 < step_size < _INF and (
                current_time == now or abs(current_time - now) <= 1e-9 * max(abs(now),
                                                                              step_size))):
            return None
        return engine(current_time, step_size)

    def prefetch(self) -> None:
        """Let the slave prepare its next engine while the host steps (its ``fmi_prefetch``,
        if it has one): called after an engine was handed over, before the next request."""
        prefetch = getattr(self.slave, "fmi_prefetch", None)
        if prefetch is not None:
            prefetch()

    def real_inputs(self) -> list[int]:
        """The value references of the Real inputs: in step mode the bridge takes any value
        for them, so that the host may collect their sets and send them with its next call."""
        return sorted(vr for vr, v in self.vars.items()
                      if isinstance(v, Real) and v.causality == Fmi2Causality.input)

    def advance(self, steps: int, time: float, x, previous) -> None:
        """The host took ``steps`` steps of :meth:`engine` itself, reaching the state ``x`` and
        the track signals ``previous`` at ``time`` [s]; its outputs are in :attr:`reals`."""
        self.slave.fmi_advance(steps, time, x, previous)
        self.time = time

    # -- logging --------------------------------------------------------------------------

    def _emit(self, status: int, category: str | None, message: str) -> None:
        if category not in self.categories:
            category = STATUS_CATEGORIES[status] if status < len(STATUS_CATEGORIES) else "logAll"
        if status > OK or self._debug_on.get(category, False):
            self.log.append((status, category, message))

    def _debug(self, message: str) -> None:
        self._emit(OK, "logAll", message)

    def _drain_slave_log(self) -> None:
        queue = self.slave.log_queue
        for entry in queue:
            self._emit(int(entry.status), entry.category, str(entry.msg))
        queue.clear()

    def set_debug_logging(self, logging_on, categories) -> int:
        unknown = [c for c in categories if c not in self.categories]
        if unknown:
            self._emit(ERROR, None, f"fmi2SetDebugLogging: unknown log category {unknown[0]!r}; "
                                    f"the FMU declares {', '.join(self.categories)}")
            return ERROR
        for category in categories or self.categories:
            self._debug_on[category] = bool(logging_on)
        return OK

    # -- calling the slave ----------------------------------------------------------------

    def _call(self, function: str, call, fail_instance: bool = False) -> int:
        """Run ``call()``; an exception becomes status error (and the error state if asked)."""
        try:
            status = call()
        except Refused as exc:
            self._emit(ERROR, None, f"{function}: {exc}")
            status = ERROR
        except Exception as exc:  # noqa: BLE001 - the FMI caller gets a status, never an exception
            status = self._exception(function, exc, fail_instance)
        if self.slave.log_queue:
            self._drain_slave_log()
        return OK if status is None else status

    def _exception(self, function: str, exc: Exception, fail_instance: bool) -> int:
        if isinstance(exc, (ValueError, ArithmeticError)):
            message = f"{function}: {exc}"
        else:
            message = (f"{function} failed: {type(exc).__name__}: {exc}\n"
                       f"{''.join(traceback.format_exception(exc))}")
        if fail_instance:
            self.state, self._failure = FAILED, message
            self.valid[:] = 0
        self._emit(ERROR, None, message)
        return ERROR

    def _require(self, function: str, *states: str) -> None:
        if self.state not in states:
            reason = f" ({self._failure})" if self.state == FAILED else ""
            raise Refused(f"not allowed in the {self.state} state{reason}; allowed in: "
                          f"{', '.join(states)}")

    def setup_experiment(self, tolerance_defined, tolerance, start_time, stop_time_defined,
                         stop_time) -> int:
        def call():
            self._require("fmi2SetupExperiment", INSTANTIATED)
            if not math.isfinite(start_time):
                raise Refused(f"startTime must be finite [s]; got {start_time!r}")
            if stop_time_defined and not stop_time >= start_time:
                raise Refused(f"stopTime must be >= startTime = {start_time!r} s [s]; "
                              f"got {stop_time!r}")
            self.slave.setup_experiment(start_time, stop_time if stop_time_defined else None,
                                        tolerance if tolerance_defined else None)
            self.start_time = self.time = float(start_time)
        return self._call("fmi2SetupExperiment", call)

    def enter_initialization_mode(self) -> int:
        def call():
            self._require("fmi2EnterInitializationMode", INSTANTIATED)
            self.slave.enter_initialization_mode()
            self.state = INITIALISING
        return self._call("fmi2EnterInitializationMode", call)

    def exit_initialization_mode(self) -> int:
        def call():
            self._require("fmi2ExitInitializationMode", INITIALISING)
            self.slave.exit_initialization_mode()
            self.state, self.time = STEPPING, self.start_time
            self._publish()
        return self._call("fmi2ExitInitializationMode", call, fail_instance=True)

    def do_step(self, current_time: float, step_size: float, no_set_prior) -> int:
        # the hot path: one comparison chain, the refusals' messages only when needed
        now = self.time
        if not (self.state is STEPPING and 0.0 < step_size < _INF
                and (current_time == now
                     or abs(current_time - now) <= 1e-9 * max(abs(now), step_size))):
            return self._call("fmi2DoStep", lambda: self._refuse_step(current_time, step_size))
        slave = self.slave
        try:
            done = slave.do_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - see _call
            self._exception(f"fmi2DoStep at t = {current_time!r} s", exc, True)
            if slave.log_queue:
                self._drain_slave_log()
            return ERROR
        if slave.log_queue:
            self._drain_slave_log()
        if not done:  # pythonfmu's meaning of False: the step was discarded
            return DISCARD
        self.time = current_time + step_size
        if self._copied:
            self._copy()
        return OK

    def _refuse_step(self, current_time: float, step_size: float):
        self._require("fmi2DoStep", STEPPING)
        if not (math.isfinite(step_size) and step_size > 0):
            raise Refused(f"communicationStepSize must be positive and finite [s]; "
                          f"got {step_size!r}")
        raise Refused(f"currentCommunicationPoint must equal the end of the last step, "
                      f"{self.time!r} [s]; got {current_time!r} (the FMU cannot go back or "
                      "jump ahead in time; fmi2SetFMUstate returns to a saved time)")

    def terminate(self) -> int:
        def call():
            self._require("fmi2Terminate", STEPPING, FAILED)
            self.slave.terminate()
            self.state = TERMINATED
        return self._call("fmi2Terminate", call)

    def reset(self) -> int:
        def call():
            self._new_slave()
        return self._call("fmi2Reset", call)

    # -- variables ------------------------------------------------------------------------

    def _variables(self, function: str, vrs, kind: str) -> list:
        variables = []
        for vr in vrs:
            variable = self.vars.get(vr)
            if variable is None:
                raise Refused(f"unknown value reference {vr} (the FMU has 0 to {len(self.vars) - 1})")
            if _type_name(variable) != kind:
                raise Refused(f"value reference {vr} is {variable.name}, "
                              f"{_article(_type_name(variable))} variable, not {_article(kind)}")
            variables.append(variable)
        return variables

    def _get(self, function: str, kind: str, vrs, values, convert) -> int:
        def call():
            refs = list(vrs)
            self._variables(function, refs, kind)
            got = getattr(self.slave, f"get_{kind.lower()}")(refs)
            for i, value in enumerate(got):
                values[i] = convert(value)
        return self._call(function, call)

    def get_real(self, vrs, values) -> int:
        return self._get("fmi2GetReal", "Real", vrs, values, float)

    def get_integer(self, vrs, values) -> int:
        return self._get("fmi2GetInteger", "Integer", vrs, values, int)

    def get_boolean(self, vrs, values) -> int:
        return self._get("fmi2GetBoolean", "Boolean", vrs, values, lambda v: 1 if v else 0)

    def get_string(self, vrs) -> int:
        def call():
            refs = list(vrs)
            self._variables("fmi2GetString", refs, "String")
            self.strings = tuple(str(s) for s in self.slave.get_string(refs))
        return self._call("fmi2GetString", call)

    def _set(self, function: str, kind: str, vrs, values, convert) -> int:
        def call():
            refs = list(vrs)
            for variable in self._variables(function, refs, kind):
                # a parameter without a declared variability is a fixed one (pythonfmu's default)
                key = (variable.causality, (variable.variability or Fmi2Variability.fixed)
                       if variable.causality == Fmi2Causality.parameter else None)
                states = _SETTABLE.get(key)
                if states is None:
                    what = (variable.causality.name if variable.causality else "local variable")
                    if variable.variability == Fmi2Variability.constant:
                        what = "constant"
                    raise Refused(f"{variable.name} is {_article(what)}; only parameters and inputs can "
                                  "be set")
                if self.state not in states:
                    kind_text = ("a fixed parameter" if key[1] == Fmi2Variability.fixed
                                 else f"a {variable.causality.name}")
                    raise Refused(f"{variable.name} is {kind_text}: it can be set only in the "
                                  f"{' and '.join(states)} states, not in the {self.state} state")
            getattr(self.slave, f"set_{kind.lower()}")(refs, [convert(v) for v in values])
            if self.state is STEPPING and self._copied:
                self._publish()
        return self._call(function, call)

    def set_real(self, vrs, values) -> int:
        return self._set("fmi2SetReal", "Real", vrs, values, float)

    def set_integer(self, vrs, values) -> int:
        return self._set("fmi2SetInteger", "Integer", vrs, values, int)

    def set_boolean(self, vrs, values) -> int:
        return self._set("fmi2SetBoolean", "Boolean", vrs, values, bool)

    def set_string(self, vrs, values) -> int:
        return self._set("fmi2SetString", "String", vrs, values, str)

    # -- state and status -----------------------------------------------------------------

    def get_state(self):
        saved = []

        def call():
            saved.append((self.slave._get_fmu_state(), self.state, self.time, self.start_time,
                          self._failure))
        self._call("fmi2GetFMUstate", call)
        return saved[0] if saved else None

    def set_state(self, saved) -> int:
        def call():
            slave_state, state, self.time, self.start_time, self._failure = saved
            self.slave._set_fmu_state(slave_state)
            self.state = state
            self.valid[:] = 0
            if state in (STEPPING, TERMINATED):
                self._publish()
        return self._call("fmi2SetFMUstate", call)

    def real_status(self, kind: int) -> tuple[int, float]:
        if kind == 2:  # fmi2LastSuccessfulTime
            return OK, self.time
        return DISCARD, 0.0

    def boolean_status(self, kind: int) -> tuple[int, bool]:
        if kind == 3:  # fmi2Terminated: the slave never asks to end the simulation
            return OK, False
        return DISCARD, False
