"""The fmpy master loop: exact samples, reset between runs, stop, FMU errors, parameter checks."""

import threading

import numpy as np
import pytest
from fmpy.model_description import ModelVariable

from railride.errors import UserError
from railride.fmi.runner import FmuError, FmuRunner, OutputRecorder, _parse, format_value
from railride.fmi.stub import OUTPUTS, build_stub_fmu, expected_outputs
from railride.log.writer import output_names

H = 1 / 500  # communication step [s]


@pytest.fixture(scope="module")
def stub(tmp_path_factory):
    return build_stub_fmu(tmp_path_factory.mktemp("stub"), "scripted")


@pytest.fixture
def runner(stub):
    with FmuRunner(stub, output_names(), block_samples=64) as runner:
        yield runner


def test_samples_are_the_fmu_outputs_at_k_h(runner):
    n = 1000  # not a multiple of the block: the last block is partial
    recorder = OutputRecorder(n, len(OUTPUTS))
    result = runner.run(n, H, recorder)
    assert (result.steps, result.samples, result.interrupted) == (n, n + 1, False)
    # the stub's outputs are a known function of t: equal to the last bit, so nothing was
    # dropped, duplicated, shifted by a step or converted
    np.testing.assert_array_equal(recorder.recorded, expected_outputs(n, H))


def test_blocks_are_contiguous_and_bounded(runner):
    blocks = []
    runner.run(300, H, lambda first, block: blocks.append((first, len(block))))
    assert blocks[0][0] == 0
    assert all(a + n == b for (a, n), (b, _) in zip(blocks, blocks[1:]))
    assert sum(n for _, n in blocks) == 301
    assert max(n for _, n in blocks) == 64


def test_a_slow_fmu_streams_by_wall_time(stub):
    # 10 ms per step and a 30 ms wall-time limit: blocks of about 3 samples, never 256
    with FmuRunner(stub, output_names(), max_block_wall_s=0.03) as runner:
        sizes = []
        runner.run(20, H, lambda first, block: sizes.append(len(block)),
                   parameters={"step_delay": 0.01})
    assert sum(sizes) == 21
    assert len(sizes) >= 5 and max(sizes) <= 6


def test_reset_between_runs_restores_the_start_values(runner):
    first = OutputRecorder(200, len(OUTPUTS))
    with pytest.raises(FmuError):
        runner.run(200, H, first, parameters={"fail_at": 0.1})
    again = OutputRecorder(200, len(OUTPUTS))
    runner.run(200, H, again)  # fail_at is back at its start value: no failure
    np.testing.assert_array_equal(again.recorded, expected_outputs(200, H))
    np.testing.assert_array_equal(first.recorded, again.recorded[:first.samples])


def test_stop_ends_the_run_after_the_current_step(runner):
    stop = threading.Event()

    def sink(first, block):
        stop.set()  # first block: samples 0..63, i.e. after step 63

    result = runner.run(1000, H, sink, stop=stop)
    assert (result.steps, result.interrupted) == (63, True)
    assert result.end_time_s == pytest.approx(63 * H, rel=1e-15)  # k*h, not accumulated


def test_fmu_error_carries_the_fmus_message_and_keeps_completed_samples(runner):
    recorder = OutputRecorder(1000, len(OUTPUTS))
    with pytest.raises(FmuError) as caught:
        runner.run(1000, H, recorder, parameters={"fail_at": 0.5})
    error = caught.value
    # the step starting at t = 0.5 s is the 251st (k = 250); samples 0..250 were completed
    assert (error.function, error.status, error.steps) == ("fmi2DoStep", 2, 250)
    assert error.time_s == 250 * H
    assert "stub failure at t = 0.5 s" in str(error)
    # the FMU's complaints; with debug logging on the messages also hold its debug lines
    assert [(m.label, m.message) for m in error.messages if m.status > 0] == [
        ("error", "stub failure at t = 0.5 s")]
    assert recorder.samples == 251
    np.testing.assert_array_equal(recorder.recorded, expected_outputs(250, H))


def test_steps_in_c_and_in_python_are_the_same_calls(stub, monkeypatch):
    """The master loop takes its steps in C (steps.c) where a compiler is found, else one by
    one in Python: the same samples to the bit, the same failing step."""
    def run():
        with FmuRunner(stub, output_names(), block_samples=64) as runner:
            recorder = OutputRecorder(1000, len(OUTPUTS))
            with pytest.raises(FmuError) as caught:
                runner.run(1000, H, recorder, parameters={"fail_at": 0.5})
            return recorder.recorded, (caught.value.function, caught.value.steps)
    in_c = run()
    monkeypatch.setattr("railride.fmi.runner.load_steps", lambda: None)
    in_python = run()
    np.testing.assert_array_equal(in_c[0], in_python[0])
    assert in_c[1] == in_python[1] == ("fmi2DoStep", 250)


def test_fmu_error_names_the_time_as_a_user_writes_it():
    """k*h carries rounding (7 x 0.1 = 0.7000000000000001): the message says 0.7 s."""
    error = FmuError("fmi2DoStep", 3, 7 * 0.1, 7, [])
    assert error.brief == "fmi2DoStep returned error at t = 0.7 s"
    assert error.time_s == 7 * 0.1  # the value itself is kept


def test_fmu_log_messages_reach_the_callback(stub):
    seen = []
    with FmuRunner(stub, output_names(), on_log=seen.append) as runner:
        with pytest.raises(FmuError):
            runner.run(10, H, lambda *_: None, parameters={"fail_at": 0.0})
    # the first message is the bridge's debug line on how it found Python (logging is on)
    assert seen[0].label == "ok" and "Python" in seen[0].message
    assert [str(m) for m in seen[1:]] == ["[error] stub failure at t = 0.0 s"]


@pytest.mark.parametrize("settings, message", [
    ({"fail_att": 1}, "unknown FMU parameter 'fail_att'; nearest: fail_at"),
    ({"speeed": 1}, "nearest: speed"),
    ({"carbody.acc_front": 1}, "carbody.acc_front is an FMU output, not a parameter"),
    ({"speed": "fast"}, "speed must be a real number [m/s]; got 'fast'"),
    ({"speed": "inf"}, "speed must be finite [m/s]; got 'inf'"),
    ({"track.seed": "1.5"}, "track.seed must be an integer; got '1.5'"),
])
def test_bad_parameters_are_refused_with_the_reason(runner, settings, message):
    with pytest.raises(UserError) as caught:
        runner.check_parameters(settings)
    assert message in str(caught.value)


def test_unknown_output_names_the_nearest(stub):
    with pytest.raises(UserError, match="no variable 'carbody.acc_centr'; nearest: carbody.acc_centre"):
        FmuRunner(stub, ["carbody.acc_centr"])


def test_declared_bounds_and_types_are_enforced():
    real = ModelVariable(name="zeta", type="Real", causality="parameter", unit="1")
    real.min, real.max = "0", "1"
    assert _parse(real, "0.5") == 0.5
    with pytest.raises(UserError, match=r"zeta must be <= 1 \[1\]; got '1.5'"):
        _parse(real, "1.5")
    flag = ModelVariable(name="track.external", type="Boolean", causality="parameter")
    assert [_parse(flag, v) for v in ("true", "0", "Yes", False)] == [True, False, True, False]
    with pytest.raises(UserError, match="boolean"):
        _parse(flag, "maybe")


def test_parameter_values_are_start_values_with_overrides_and_units(runner):
    values = runner.parameter_values({"speed": "10"})
    assert values["speed"] == 10.0 and values["track.seed"] == 1
    assert format_value(runner.parameters["speed"], values["speed"]) == "10.0 m/s"
    assert format_value(runner.parameters["track.A"], 4.032e-7) == "4.032e-07 m.rad"


def test_extracts_into_the_callers_folder_and_keeps_it(stub, tmp_path):
    folder = tmp_path / "unzipped"
    with FmuRunner(stub, output_names(), unzip_dir=folder) as runner:
        assert (folder / "modelDescription.xml").is_file()
        recorder = OutputRecorder(10, len(OUTPUTS))
        runner.run(10, H, recorder)
    assert (folder / "modelDescription.xml").is_file()  # the caller's folder: not deleted
    np.testing.assert_array_equal(recorder.recorded, expected_outputs(10, H))
