"""FMI 2.0 statuses of the FMU through fmpy and libcosimpy: refused calls, their messages, and
an instance that stays usable after a refused call (the C host's cases: tests/test_c_host.py).

Status numbers are FMI 2.0's: 0 ok, 1 warning, 2 discard, 3 error, 4 fatal.
"""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

from test_fmu import H, Instance, plain_model
from test_simulation import assert_ahead_equals_single

ERROR = 3
SPEED = 30.0  # [m/s], the speed of the reference runs


class Slave(Instance):
    """test_fmu's Instance, with debug logging on or off, that reports statuses."""

    def __init__(self, fmu, logging_on):
        super().__init__(*fmu, logging_on=logging_on)
        self.fmu, self.logging_on = self.slave, logging_on
        self.refs = [v.valueReference for v in self.outputs]
        self.categories = {c.name for c in self.md.logCategories}

    def status(self, call, *args, **kwargs):
        """The FMI status of ``call(*args)`` (fmpy raises for error and fatal)."""
        try:
            call(*args, **kwargs)
        except FMICallException as exc:
            return exc.status
        return 0

    def init(self, **values):
        """Set up, set ``values`` by FMI name, initialise: the status of the initialisation."""
        return self.status(self.initialise, **values)

    def errors(self):
        return [m for status, _, m in self.messages if status == ERROR]


@pytest.fixture(scope="module")
def fmu(built_fmu):
    return built_fmu, extract(str(built_fmu)), read_model_description(str(built_fmu))


@pytest.fixture(scope="module")
def reference(fmu):
    """The FMU's outputs of 20 steps at SPEED without a refused call: what a usable instance
    still gives, to the bit (the FMU's host takes every step with the same arithmetic; that it
    is the plain model's is test_fmu.py's)."""
    s = Slave(fmu, logging_on=False)
    assert s.init(speed=SPEED) == 0
    rows = s.run(20)
    s.fmu.freeInstance()
    assert_ahead_equals_single(rows, plain_model(SPEED, 20)[1])
    return rows


@pytest.fixture(params=[True, False], ids=["logging on", "logging off"])
def slave(request, fmu):
    s = Slave(fmu, logging_on=request.param)
    yield s
    s.fmu.freeInstance()


def _check_logging(slave):
    """Every message has a declared category; debug lines (status ok) only with logging on."""
    assert slave.messages
    assert all(category in slave.categories for _, category, _ in slave.messages)
    debug = [m for status, _, m in slave.messages if status == 0]
    assert bool(debug) == slave.logging_on


@pytest.mark.parametrize("name, value, message", [
    ("speed", -10.0, "speed must be from 0.2778 to 138.9 m/s (1 to 500 km/h), the speeds the "
                           "model is meant for [m/s]; got -10.0"),
    ("carbody.mass", 0.0, "carbody.mass must be positive and finite [kg]; got 0.0"),
    ("track.A", math.nan, "track.A must be finite [m.rad]; got nan"),
    ("track.normalisation", 3, "track.normalisation must be 1 (one-sided per rad/m) or 2 (the "
                               "paper's eq. 47); got 3"),
    ("track.seed", -1, "track.seed must be an integer from 0 to 2147483647; got -1"),
    ("track.spectrum", 3, "track.spectrum must be 0 (ORE B176), 1 (FRA class) or 2 (TB/T "
                          "3352-2014); got 3"),
    ("bogie.wheelbase", 19.5, "bogie.wheelbase must be smaller than carbody_wheelbase"),
    ("carbody.point_x", 30.0, "carbody.point_x must be within the carbody"),
    ("carbody.bending_frequency", 60.0, "carbody.bending_frequency must be from 0 (rigid "
                                        "carbody) to 50 Hz, a carbody's first bending mode "
                                        "[Hz]; got 60.0"),
    # values within the declared range that would break the model: the model's own checks
    ("secondary.stiffness", 1e300, "secondary.stiffness must be from 0.0012 to 1.2e+15 N/m, "
                                   "within a factor 1e+09 of 1.2e+06 N/m"),
    ("primary.damping", 1e13, "primary.damping must be small enough that the "
                              "front_bogie_bounce coordinate's damping rate C_ii / M_ii"),
])
def test_bad_parameter_fails_initialisation_with_its_message(slave, name, value, message):
    assert slave.init(**{name: value}) == ERROR
    errors = slave.errors()
    assert len(errors) == 1 and errors[0].startswith(f"fmi2ExitInitializationMode: {message}")
    # the instance is in the error state: a step is refused with the same message
    assert slave.status(slave.fmu.doStep, 0.0, H) == ERROR
    assert message in slave.errors()[-1]
    _check_logging(slave)
    # fmi2Reset brings it back: initialised with valid values, it runs
    slave.fmu.reset()
    assert slave.init(speed=SPEED) == 0
    assert np.isfinite(slave.run(3)).all()


DISCARD = 2
#: fmi2StatusKind: fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
STATUS_KINDS = (0, 1, 2, 3)


def test_status_inquiries_follow_fmi_2_for_an_fmu_whose_steps_never_pend(slave):
    """FMI 2.0 (4.2.3): the status inquiries report on a doStep that returned fmi2Pending; this
    FMU's steps finish within the call, so there is nothing to report: fmi2GetStatus,
    fmi2GetIntegerStatus and fmi2GetStringStatus return fmi2Discard for any kind, while
    fmi2GetRealStatus(fmi2LastSuccessfulTime) returns fmi2OK and the end of the last step. Each
    inquiry leaves the instance usable."""
    assert slave.init(speed=SPEED) == 0
    slave.run(5)
    for kind in STATUS_KINDS:
        for call in (slave.fmu.getStatus, slave.fmu.getIntegerStatus, slave.fmu.getStringStatus):
            assert slave.status(call, kind) == DISCARD, (call.__name__, kind)
    # returned without an exception: fmi2OK (fmpy raises above fmi2Warning), and the time of
    # the fifth step's end, 5 h exactly as the importer summed it (4 h + h)
    assert slave.fmu.getRealStatus(2) == 4 * H + H
    slave.fmu.doStep(5 * H, H)
    assert slave.fmu.getRealStatus(2) == 5 * H + H
    assert np.isfinite(slave.run(3, start=6)).all()


@pytest.mark.parametrize("step", [0.0, -H, math.nan])
def test_bad_step_is_refused_and_the_instance_stays_usable(slave, reference, step):
    assert slave.init(speed=SPEED) == 0
    first = slave.run(5)
    assert slave.status(slave.fmu.doStep, 5 * H, step) == ERROR
    assert slave.errors() == [f"fmi2DoStep: communicationStepSize must be positive and finite "
                              f"[s]; got {step!r}"]
    # the refused call changed nothing: the run goes on exactly as the plain model
    np.testing.assert_array_equal(np.vstack([first, slave.run(15, start=5)]), reference)
    _check_logging(slave)


def test_communication_point_must_follow_the_last_step(slave, reference):
    assert slave.init(speed=SPEED) == 0
    first = slave.run(5)
    for t in (0.0, 4 * H, 7 * H):  # back to the start, back a step, a jump ahead
        assert slave.status(slave.fmu.doStep, t, H) == ERROR
    assert len(slave.errors()) == 3
    assert all("currentCommunicationPoint must equal the end of the last step, "
               f"{5 * H!r} [s]" in m for m in slave.errors())
    np.testing.assert_array_equal(np.vstack([first, slave.run(15, start=5)]), reference)


def test_unknown_and_mistyped_references_are_errors(slave, reference):
    assert slave.init(speed=SPEED) == 0
    first = slave.run(5)
    fmu = slave.fmu
    assert slave.status(fmu.getReal, [999]) == ERROR
    assert slave.status(fmu.setReal, [999], [1.0]) == ERROR
    assert slave.status(fmu.getReal, [slave.vr["track.seed"]]) == ERROR
    assert slave.status(fmu.getInteger, [slave.vr["speed"]]) == ERROR
    # a batch with one bad reference among mirrored outputs is refused as a whole
    assert slave.status(fmu.getReal, slave.refs + [999]) == ERROR
    last, vr = len(slave.vr) - 1, slave.vr
    assert slave.errors() == [
        f"fmi2GetReal: unknown value reference 999 (the FMU has 0 to {last})",
        f"fmi2SetReal: unknown value reference 999 (the FMU has 0 to {last})",
        f"fmi2GetReal: value reference {vr['track.seed']} is track.seed, an Integer variable, "
        "not a Real",
        f"fmi2GetInteger: value reference {vr['speed']} is speed, a Real variable, not an "
        "Integer",
        f"fmi2GetReal: unknown value reference 999 (the FMU has 0 to {last})"]
    np.testing.assert_array_equal(np.vstack([first, slave.run(15, start=5)]), reference)
    _check_logging(slave)


def test_fixed_parameter_set_late_and_output_set_are_errors(slave, reference):
    assert slave.init(speed=SPEED) == 0
    first = slave.run(5)
    fmu, vr = slave.fmu, slave.vr
    assert slave.status(fmu.setReal, [vr["speed"]], [20.0]) == ERROR
    assert slave.status(fmu.setInteger, [vr["track.seed"]], [2]) == ERROR
    assert slave.status(fmu.setReal, [vr["carbody.acc_centre"]], [1.0]) == ERROR
    assert slave.errors() == [
        "fmi2SetReal: speed is a fixed parameter: it can be set only in the instantiated and "
        "initialization mode states, not in the step mode state",
        "fmi2SetInteger: track.seed is a fixed parameter: it can be set only in the "
        "instantiated and initialization mode states, not in the step mode state",
        "fmi2SetReal: carbody.acc_centre is an output; only parameters and inputs can be set"]
    assert fmu.getReal([vr["speed"]]) == [SPEED]  # not changed
    np.testing.assert_array_equal(np.vstack([first, slave.run(15, start=5)]), reference)


def test_inputs_can_be_set_while_stepping(fmu):
    slave = Slave(fmu, logging_on=False)
    assert slave.init() == 0
    slave.fmu.setReal([slave.vr["actuator.force_front"]], [1000.0])
    slave.fmu.doStep(0.0, H)
    assert slave.fmu.getReal([slave.vr["actuator.force_front"]]) == [1000.0]
    assert slave.messages == []  # logging off and nothing wrong: silence
    slave.close()


def test_debug_logging_categories(fmu):
    slave = Slave(fmu, logging_on=False)
    fmu_ = slave.fmu
    assert slave.status(fmu_.setDebugLogging, True, ["logNothing"]) == ERROR
    assert "unknown log category 'logNothing'" in slave.errors()[0]
    assert slave.status(fmu_.setDebugLogging, True, ["logAll"]) == 0
    fmu_.reset()  # the bridge logs how it found Python when it makes the slave: a debug line
    assert [(s, c) for s, c, _ in slave.messages[1:]] == [(0, "logAll")]
    assert "Python 3." in slave.messages[-1][2]
    slave.fmu.freeInstance()


def test_terminated_instance_refuses_steps(fmu):
    slave = Slave(fmu, logging_on=False)
    assert slave.init() == 0
    slave.run(2)
    slave.fmu.terminate()
    assert slave.status(slave.fmu.doStep, 2 * H, H) == ERROR
    assert "not allowed in the terminated state" in slave.errors()[0]
    slave.fmu.freeInstance()


def test_state_restores_the_communication_time(fmu, reference):
    slave = Slave(fmu, logging_on=False)
    assert slave.init(speed=SPEED) == 0
    first = slave.run(5)
    state = slave.fmu.getFMUState()
    slave.run(10, start=5)
    slave.fmu.setFMUState(state)  # back to t = 5 h: stepping from there is allowed again
    np.testing.assert_array_equal(np.vstack([first, slave.run(15, start=5)]), reference)
    slave.fmu.freeFMUState(state)
    slave.close()


# -- libcosimpy (libcosim 0.0.6), which takes its step size in integer nanoseconds ----------

def _libcosim(fmu_path, body: str):
    """Run a libcosimpy script in a child process: (exit code, stdout, stderr).

    libcosim reports an FMU's failure in fmi2ExitInitializationMode by std::terminate (the
    process aborts with the FMU's message), so each case gets a process of its own.
    """
    script = textwrap.dedent(f"""
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimSlave import CosimLocalSlave
        from libcosimpy._internal import get_last_error_message
        log_output_level(CosimLogLevel.WARNING)
        ex = CosimExecution.from_step_size(step_size={round(H * 1e9)})   # [ns]
        car = ex.add_local_slave(CosimLocalSlave(fmu_path={str(fmu_path)!r}, instance_name="car"))
        manipulator = CosimManipulator.create_override()
        ex.add_manipulator(manipulator)
    """) + textwrap.dedent(body)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    return done.returncode, done.stdout, done.stderr


def test_libcosim_bad_parameter(built_fmu):
    mass = {v.name: v.valueReference
            for v in read_model_description(str(built_fmu)).modelVariables}["carbody.mass"]
    code, stdout, stderr = _libcosim(built_fmu, f"""
        ex.real_initial_value(car, {mass}, 0.0)
        ex.step(1)
    """)
    assert code != 0  # libcosim's own reaction to a failed initialisation: abort
    # libcosim's log goes to stdout, its abort message to stderr
    assert "[FMI status=error, category=logStatusError] fmi2ExitInitializationMode: carbody.mass " \
           "must be positive and finite [kg]; got 0.0" in stdout
    assert "Model error: fmi2ExitInitializationMode: carbody.mass must be positive" in stderr


def test_libcosim_late_parameter_set_fails_the_step(built_fmu):
    speed = {v.name: v.valueReference
             for v in read_model_description(str(built_fmu)).modelVariables}["speed"]
    code, stdout, stderr = _libcosim(built_fmu, f"""
        assert ex.step(5)
        manipulator.slave_real_values(car, [{speed}], [20.0])
        print(ex.step(1), get_last_error_message())
    """)
    assert code == 0, stderr
    log, result = stdout.rstrip("\n").rsplit("\n", 1)
    assert result.startswith("False Simulation error: car: Model error: fmi2SetReal: speed is a "
                             "fixed parameter: it can be set only in the instantiated")
    assert "[FMI status=error, category=logStatusError] fmi2SetReal: speed" in log


def test_libcosim_checks_references_and_step_size_itself(built_fmu):
    """An unknown reference or a zero step never reaches the FMU through libcosimpy."""
    code, stdout, stderr = _libcosim(built_fmu, """
        print(ex.real_initial_value(car, 999, 1.0))
        try:
            CosimExecution.from_step_size(step_size=0)
        except AssertionError as exc:
            print(exc)
        print(ex.step(3))
    """)
    assert code == 0, stderr
    assert stdout.split("\n")[-4:-1] == ["False",
                                         "Step size must be a positive and non-zero integer",
                                         "True"]
