"""The built FMU: validation, fmpy and libcosimpy runs equal to the plain model, errors, state."""

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu
from fmpy import calloc, free

from railride.fmi.build import embedded_hash, source_hash
from railride_model.interface import simulator_from_values
from railride_model.parameters import VehicleParameters
from railride_model.simulation import AHEAD_STEPS, VehicleSimulator, make_track
from test_simulation import assert_ahead_equals_single

H = 1 / 500
N_STEPS = 400


class Instance:
    """An fmpy FMU2Slave with a logger that keeps the FMU's (status, category, message)."""

    def __init__(self, fmu, unzipped, md, logging_on=True):
        self.md, self.messages = md, []
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outputs = [v for v in md.modelVariables if v.causality == "output"]

        @fmi2CallbackLoggerTYPE
        def logger(env, name, status, category, message):
            self.messages.append((status, category.decode() if category else None,
                                  message.decode()))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName="car")
        self.slave.instantiate(loggingOn=logging_on, callbacks=self._callbacks)

    def initialise(self, **values):
        s = self.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for name, value in values.items():
            if isinstance(value, bool):
                s.setBoolean([self.vr[name]], [value])
            elif isinstance(value, int):
                s.setInteger([self.vr[name]], [value])
            else:
                s.setReal([self.vr[name]], [value])
        s.exitInitializationMode()

    def defaults(self):
        """Every parameter's start value, by FMI name (as the FMU's slave keeps them)."""
        kinds = {"Real": float, "Integer": int, "Boolean": lambda v: v == "true"}
        return {v.name: kinds[v.type](v.start) for v in self.md.modelVariables
                if v.causality == "parameter"}

    def run(self, n, start=0):
        refs = [v.valueReference for v in self.outputs]
        rows = []
        for k in range(start, start + n):
            self.slave.doStep(k * H, H)
            rows.append(self.slave.getReal(refs))
        return np.array(rows)

    def close(self):
        self.slave.terminate()
        self.slave.freeInstance()


@pytest.fixture(scope="module")
def fmu(built_fmu):
    return built_fmu, extract(str(built_fmu)), read_model_description(str(built_fmu))


@pytest.fixture
def instance(fmu):
    inst = Instance(*fmu)
    yield inst
    inst.close()


def plain_model(speed, n, ahead_steps=AHEAD_STEPS, **kw):
    sim = VehicleSimulator(VehicleParameters(), speed, point_x=kw.get("point_x", 0.0),
                           track=make_track(kw.get("track_a", 4.032e-7), kw.get("seed", 1), 1, speed),
                           ahead_steps=ahead_steps)
    sim.initialise(0.0)
    rows = []
    for k in range(n):
        sim.step(k * H, H)
        rows.append(sim.output_values())
    return sim, np.array(rows)


def test_fmu_validates_and_declares_units(fmu):
    path, _, md = fmu
    assert validate_fmu(str(path)) == []
    units = {u.name for u in md.unitDefinitions}
    reals = [v for v in md.modelVariables if v.type == "Real"]
    assert all(v.unit in units for v in reals), [v.name for v in reals if v.unit not in units]
    assert all(v.description for v in md.modelVariables)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}
    assert float(md.defaultExperiment.stepSize) == pytest.approx(0.002)
    assert embedded_hash(path) == source_hash()


def test_interface_names_tools_rely_on(fmu):
    md = fmu[2]
    by_name = {v.name: v for v in md.modelVariables}
    for name, causality, unit in [("speed", "parameter", "m/s"), ("track.A", "parameter", "m.rad"),
                                  ("carbody.acc_centre", "output", "m/s2"),
                                  ("carbody.acc_front", "output", "m/s2"),
                                  ("carbody.acc_rear", "output", "m/s2")]:
        assert by_name[name].causality == causality and by_name[name].unit == unit
    assert by_name["track.seed"].type == "Integer"


def test_fmpy_run_equals_plain_model(instance):
    instance.initialise(**{"speed": 30.0, "track.seed": 4, "carbody.point_x": 3.0})
    fmu_rows = instance.run(N_STEPS)
    sim, plain_rows = plain_model(30.0, N_STEPS, seed=4, point_x=3.0)
    assert [v.name for v in instance.outputs] == [o.name for o in sim.outputs]
    # the FMU's host takes the steps in C with the model's own discretisation and track: the
    # same numbers as the model's blocks and as its single steps, but for the order of the
    # sums in each product (rounding, which the stable recursion does not grow)
    assert_ahead_equals_single(fmu_rows, plain_rows)
    assert_ahead_equals_single(fmu_rows, plain_model(30.0, N_STEPS, 0, seed=4, point_x=3.0)[1])


def test_external_track_mode_and_actuator_inputs(instance):
    """External axle inputs drive the model exactly as the plain model's held inputs do."""
    instance.initialise(**{"track.external": True})
    s, vr = instance.slave, instance.vr
    sim = VehicleSimulator(VehicleParameters(), 160 / 3.6, point_x=0.0, track=None)
    sim.initialise(0.0)
    refs = [v.valueReference for v in instance.outputs]
    rng = np.random.default_rng(0)
    rows, expected = [], []
    for k in range(100):
        z, v, force = rng.normal(size=4) * 1e-3, rng.normal(size=4) * 1e-2, rng.normal(size=2) * 1e3
        s.setReal([vr[f"track.z_axle{j}_in"] for j in range(1, 5)], list(z))
        s.setReal([vr[f"track.v_axle{j}_in"] for j in range(1, 5)], list(v))
        s.setReal([vr["actuator.force_front"], vr["actuator.force_rear"]], list(force))
        s.doStep(k * H, H)
        sim.set_track_inputs(z, v)
        sim.set_force(force)
        sim.step(k * H, H)
        rows.append(s.getReal(refs))
        expected.append(sim.output_values())
    # the FMU's host steps the same discretisation in C: equal but for the order of the sums
    assert_ahead_equals_single(np.array(rows), np.array(expected))


def test_held_inputs_and_variable_steps_through_the_fmu_equal_single_steps(instance, rng):
    """External track inputs and actuator forces that change every step, then held for
    stretches (the FMU computes those ahead), with step sizes that change between runs."""
    instance.initialise(**{"track.external": True})
    s, vr = instance.slave, instance.vr
    sim = VehicleSimulator(VehicleParameters(), 160 / 3.6, point_x=0.0, track=None, ahead_steps=0)
    sim.initialise(0.0)
    refs = [v.valueReference for v in instance.outputs]
    z_refs = [vr[f"track.z_axle{j}_in"] for j in range(1, 5)]
    v_refs = [vr[f"track.v_axle{j}_in"] for j in range(1, 5)]
    f_refs = [vr["actuator.force_front"], vr["actuator.force_rear"]]
    rows, expected, t = [], [], 0.0
    for hold, h in ((1, H), (1, H), (1, H), (300, H), (1, H), (900, H / 2), (2, H), (400, H)):
        z, v, force = rng.normal(size=4) * 1e-3, rng.normal(size=4) * 1e-2, rng.normal(size=2) * 1e3
        for _ in range(hold):
            s.setReal(z_refs, list(z))
            s.setReal(v_refs, list(v))
            s.setReal(f_refs, list(force))
            s.doStep(t, h)
            rows.append(s.getReal(refs))
            sim.set_track_inputs(z, v)
            sim.set_force(force)
            sim.step(t, h)
            expected.append(sim.output_values())
            t += h
    assert_ahead_equals_single(np.array(rows), np.array(expected))


@pytest.mark.parametrize("values", [
    {},
    {"track.spectrum": 1},
    {"track.spectrum": 2},
    {"carbody.bending_frequency": 8.0},
    {"secondary.damper_series_stiffness": 5e6},
    {"carbody.bending_frequency": 8.0, "secondary.damper_series_stiffness": 5e6,
     "track.spectrum": 1},
], ids=["ORE", "FRA", "TBT", "flexible", "Maxwell", "flexible Maxwell FRA"])
def test_the_fmu_steps_equal_the_model_for_every_case(instance, rng, values):
    """The host's C steps against the model's own single steps (numpy) on the internal track of
    every spectrum, the flexible carbody and the Maxwell dampers: runs of equal steps longer
    than a block (new blocks), actuator forces changing every step and held, step sizes that
    change, and a state taken and restored in the middle of a block."""
    instance.initialise(**values)
    s, vr = instance.slave, instance.vr
    sim = simulator_from_values({**instance.defaults(), **values})
    sim.ahead_steps = 0
    sim.initialise(0.0)
    refs = [v.valueReference for v in instance.outputs]
    f_refs = [vr["actuator.force_front"], vr["actuator.force_rear"]]
    rows, expected, t = [], [], 0.0
    for hold, h, count in ((1, H, 40), (2000, H, 2000), (1, H / 2, 30), (600, H / 2, 600),
                           (1, H, 1)):
        force = rng.normal(size=2) * 1e3
        for k in range(count):
            if k % hold == 0:
                force = rng.normal(size=2) * 1e3
                s.setReal(f_refs, list(force))
                sim.set_force(force)
            s.doStep(t, h)
            sim.step(t, h)
            rows.append(s.getReal(refs))
            expected.append(sim.output_values())
            t += h
    state, saved = s.getFMUState(), sim.snapshot()
    first = None
    for run in range(2):
        if run:
            s.setFMUState(state)
            sim.restore(saved)
        tail, tail_expected, u = [], [], t
        for _ in range(1500):
            s.doStep(u, H)
            sim.step(u, H)
            tail.append(s.getReal(refs))
            tail_expected.append(sim.output_values())
            u += H
        if run:
            np.testing.assert_array_equal(np.array(tail), first)  # restored: the same bits
        first = np.array(tail)
        assert_ahead_equals_single(first, np.array(tail_expected))
    s.freeFMUState(state)
    assert_ahead_equals_single(np.array(rows), np.array(expected))


def test_get_and_set_state_round_trip(instance):
    """The state taken in the middle of a block computed ahead: both continuations agree to
    the bit, and with single steps."""
    instance.initialise()
    before = instance.run(50)
    state = instance.slave.getFMUState()
    first = instance.run(100, start=50)
    instance.slave.setFMUState(state)
    second = instance.run(100, start=50)
    instance.slave.freeFMUState(state)
    np.testing.assert_array_equal(first, second)
    assert_ahead_equals_single(np.vstack([before, second]), plain_model(160 / 3.6, 150, 0)[1])


def test_repeated_instantiation_in_one_process(fmu):
    """pythonfmu 0.7 loses a reference per fmi2Instantiate; the FMU guards against it."""
    results = []
    for _ in range(5):
        inst = Instance(*fmu)
        inst.initialise()
        results.append(inst.run(20))
        inst.close()
    for r in results[1:]:
        np.testing.assert_array_equal(r, results[0])


def test_libcosimpy_gives_identical_results(built_fmu, instance):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    names = ["carbody.acc_centre", "carbody.acc_front", "carbody.acc_rear", "track.z_axle1"]
    n = 200
    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))   # [ns]
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(built_fmu), instance_name="car"))
    observer = CosimObserver.create_time_series(buffer_size=n + 10)
    execution.add_observer(observer=observer)
    vr = instance.vr
    for name in names:
        observer.start_time_series(index, vr[name], CosimVariableType.REAL)
    execution.real_initial_value(index, vr["speed"], 55.0)
    assert execution.step(step_count=n)
    instance.initialise(speed=55.0)
    expected = instance.run(n)
    out_names = [v.name for v in instance.outputs]
    for name in names:
        steps, _, values = observer.time_series_real_samples(index, vr[name], from_step=1, sample_count=n)
        # same FMU, same arithmetic; libcosim passes the time as integer nanoseconds, which
        # rounds V t differently in the last bit: agreement to 1e-12 relative of the signal
        column = expected[: len(values), out_names.index(name)]
        np.testing.assert_allclose(values, column, rtol=0, atol=1e-12 * np.abs(column).max())
        assert len(values) == n


def test_different_seeds_give_different_tracks_through_the_fmu(built_fmu):
    """track.seed reaches the FMU's generator: seeds 1 and 2 meet different irregularities
    (uncorrelated realisations), seed 1 twice the same one, bit for bit."""
    from railride.fmi.runner import FmuRunner, OutputRecorder

    names = ["track.z_axle1", "carbody.acc_centre"]
    n, h = 2000, 0.002

    def run(seed):
        with FmuRunner(built_fmu, names) as runner:
            recorder = OutputRecorder(n, len(names))
            runner.run(n, h, recorder, parameters={"track.seed": seed, "speed": 160 / 3.6})
            return recorder.recorded

    one, two, again = run(1), run(2), run(1)
    np.testing.assert_array_equal(one, again)
    # two independent realisations with correlation rho differ by sqrt(2 (1 - rho)) sigma;
    # over 178 m (4 s at 160 km/h) the long wavelengths can make rho as large as 0.8 by chance
    # (measured over 40 seed pairs), so the bound is set at 0.3 sigma: only the same track,
    # or a nearly identical one, falls below it
    for column in (0, 1):  # the irregularity at the first axle, the carbody acceleration
        a, b = one[:, column], two[:, column]
        assert np.std(a - b) > 0.3 * np.std(a) > 0


FMI_ERROR = 3


def _fmu_with_a_failing_model(folder):
    """The FMU built from a copy of the model whose step raises ZeroDivisionError from t = 0.1 s
    on, every step taken by the model itself (AHEAD_STEPS = 0: the host's engine gets no track
    ahead, so it hands each step to the model); machine-bound, which is quick to build and runs
    the model the same way."""
    import shutil

    import railride.fmi.build as build

    source = folder / "railride_model"
    shutil.copytree(build.SOURCE_DIR, source, ignore=shutil.ignore_patterns("__pycache__"))
    simulation = source / "simulation.py"
    simulation.write_text(simulation.read_text().replace("AHEAD_STEPS = 1024", "AHEAD_STEPS = 0")
                          + """

_step = VehicleSimulator.step


def _failing(self, current_time, step_size):
    if current_time >= 0.1:
        raise ZeroDivisionError("the model divided by zero")
    return _step(self, current_time, step_size)


VehicleSimulator.step = _failing
""")
    original = build.SOURCE_DIR
    build.SOURCE_DIR = source
    try:
        return build.build_fmu(folder / "Failing.fmu", native=True, runtime="machine")
    finally:
        build.SOURCE_DIR = original


def test_an_exception_inside_the_fmu_is_an_error_with_its_message(tmp_path):
    """Whatever the model raises inside fmi2DoStep reaches the importer as fmi2Error with the
    exception's message; the harness finishes the log with it and the instance, reset, runs
    again."""
    from railride.fmi.runner import FmuRunner
    from railride.fmi.simulate import SimulationConfig, simulate
    from railride.log.reader import read_log
    from railride.log.writer import output_names

    fmu = _fmu_with_a_failing_model(tmp_path)
    with FmuRunner(fmu, output_names()) as runner:
        outcome = simulate(SimulationConfig(out=tmp_path / "failed.mcap", duration_s=1.0),
                           runner=runner)
        assert outcome.exit_code == 1 and outcome.error.status == FMI_ERROR
        assert outcome.error.function == "fmi2DoStep" and outcome.steps == 50
        assert "ZeroDivisionError" not in outcome.error.brief  # the message, not a traceback
        assert "the model divided by zero" in outcome.error.brief
        log = read_log(tmp_path / "failed.mcap")
        assert log.metadata["railride.stop"]["time_s"] == "0.1"
        assert "the model divided by zero" in log.metadata["railride.stop"]["reason"]
        assert len(log["/carbody/acceleration"].log_time_ns) == 51
        assert simulate(SimulationConfig(out=tmp_path / "again.mcap", duration_s=0.05),
                        runner=runner).exit_code == 0


def test_a_non_finite_output_is_an_error_at_its_step(built_fmu):
    """An external track input that is not finite makes the outputs non-finite: the step is
    refused with fmi2Error naming the time, and the samples before it are kept."""
    from railride.fmi.runner import FmuError, FmuRunner, OutputRecorder

    names = ["carbody.acc_centre", "track.z_axle1"]
    inputs = np.zeros((41, 1))
    inputs[25, 0] = np.nan  # set before step 25, from t = 0.05 s
    recorder = OutputRecorder(40, len(names))
    with FmuRunner(built_fmu, names) as runner:
        with pytest.raises(FmuError) as info:
            runner.run(40, 0.002, recorder, parameters={"track.external": True},
                       inputs=(["track.z_axle1_in"], inputs))
        # steps 0-24 completed; step 25, from t = 0.05 s, is refused
        assert info.value.status == FMI_ERROR and info.value.steps == 25
        assert info.value.time_s == 0.05 and "non-finite output at t = 0.052 s" in str(info.value)
        assert recorder.samples == 26 and np.all(np.isfinite(recorder.recorded))
        runner.run(10, 0.002, OutputRecorder(10, len(names)))  # usable after the reset
