"""`railride simulate`: the log equals the FMU's outputs, metadata, errors, signals, crashes."""

import fcntl
import hashlib
import os
import pty
import select
import signal
import struct
import subprocess
import sys
import termios
import time
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from mcap.exceptions import McapError
from mcap.reader import make_reader

from railride.cli import main
from railride.fmi.stub import build_stub_fmu, expected_outputs
from railride.log.reader import read_log
from railride.log.writer import RIDE_TOPICS, output_names
from railride_model.parameters import VehicleParameters

H = 1 / 500  # default communication step [s]


@pytest.fixture(scope="module")
def stub(tmp_path_factory):
    return build_stub_fmu(tmp_path_factory.mktemp("stub"), "scripted")


def cli(capsys, *argv):
    """Run ``railride simulate ...`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main(["simulate", *map(str, argv)])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def columns(log):
    """The log's fields in output_names() order: (samples, 23)."""
    return np.column_stack([log[t.name].fields[f.name] for t in RIDE_TOPICS for f in t.fields])


def ride_messages(reader):
    """Messages of the ride topics by the summary (the comfort channels beside them not
    counted)."""
    summary = reader.get_summary()
    ride = {t.name for t in RIDE_TOPICS}
    return sum(n for c, n in summary.statistics.channel_message_counts.items()
               if summary.channels[c].topic in ride)


def fmpy_reference(fmu, n_steps, h, reals, integers={}):
    """The FMU's outputs at t = k*h from a plain fmpy loop, independent of railride's runner."""
    md = read_model_description(str(fmu))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="reference")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([refs[name] for name in reals], list(reals.values()))
    slave.setInteger([refs[name] for name in integers], list(integers.values()))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    outputs = [refs[name] for name in output_names()]
    rows = [slave.getReal(outputs)]
    for k in range(n_steps):
        slave.doStep(k * h, h)
        rows.append(slave.getReal(outputs))
    slave.terminate()
    slave.freeInstance()
    return np.array(rows)


@pytest.fixture(scope="module")
def vehicle_log(built_fmu, tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    code = main(["simulate", "--fmu", str(built_fmu), "--out", str(path), "--duration-s", "1",
                 "--speed-kmh", "120", "--track", "poor", "--seed", "7", "--quiet"])
    assert code == 0
    return path


def test_log_holds_the_fmus_outputs_exactly(built_fmu, vehicle_log):
    log = read_log(vehicle_log)
    reals = {"speed": 120 / 3.6, "track.A": 1.080e-6}
    reference = fmpy_reference(built_fmu, 500, H, reals, {"track.seed": 7})
    # bit-exact: the log copies the float64 outputs, and the step times are the same k*h
    np.testing.assert_array_equal(columns(log), reference)
    assert not np.array_equal(fmpy_reference(built_fmu, 500, H, reals), reference)  # seed used
    for topic in RIDE_TOPICS:
        # one message per communication point, k = 0..500, at exactly k*h
        assert log[topic.name].log_time_ns.tolist() == [k * 2_000_000 for k in range(501)]


def test_metadata_records_the_run_the_parameters_and_the_fmu(built_fmu, vehicle_log):
    log = read_log(vehicle_log)
    md = read_model_description(str(built_fmu))
    parameters = log.metadata["railride.parameters"]
    assert set(parameters) == {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert parameters["speed"] == f"{120 / 3.6!r} m/s"
    assert parameters["track.A"] == "1.08e-06 m.rad"
    assert parameters["secondary.damping"] == "34440.0 N.s/m"
    assert log.metadata["railride.fmu"]["guid"] == md.guid
    assert log.metadata["railride.fmu"]["sha256"] == hashlib.sha256(
        built_fmu.read_bytes()).hexdigest()
    run = log.metadata["railride.run"]
    assert (run["steps"], run["sample_rate_hz"], run["track"], run["speed_kmh"]) == (
        "500", "500.0", "poor", repr(120 / 3.6 * 3.6))
    assert {"railride", "fmpy", "mcap", "numpy", "python"} <= set(log.metadata["railride.versions"])
    assert "railride.stop" not in log.metadata
    with zipfile.ZipFile(built_fmu) as fmu:
        assert log.attachments["modelDescription.xml"] == fmu.read("modelDescription.xml")


def test_damping_ratios_set_the_damping_constants(built_fmu, tmp_path, capsys):
    code, _, _ = cli(capsys, "--fmu", built_fmu, "--out", tmp_path / "z.mcap",
                     "--duration-s", "0.1", "--zeta-secondary", "0.25", "--zeta-primary", "0.15",
                     "--quiet")
    assert code == 0
    values = {k: float(v.split()[0])
              for k, v in read_log(tmp_path / "z.mcap").metadata["railride.parameters"].items()
              if k.startswith(("carbody.", "bogie.", "secondary.", "primary."))}
    vehicle = VehicleParameters(**{k.replace(".", "_", 1): v for k, v in values.items()
                                   if k != "carbody.point_x"})
    # eq. (48) inverted and re-applied: equal up to float rounding of a square root
    assert vehicle.zeta_secondary == pytest.approx(0.25, rel=1e-12)
    assert vehicle.zeta_primary == pytest.approx(0.15, rel=1e-12)
    assert values["secondary.stiffness"] == 1.2e6  # stiffness untouched


@pytest.mark.parametrize("argv, message", [
    (["--sample-rate-hz", "50"], "sample rate must be >= 60 Hz to cover the 30 Hz band [Hz]; got 50"),
    (["--duration-s", "-1"], "duration must be positive and finite [s]; got -1"),
    (["--duration-s", "0.0001"], "duration must last at least one step"),
    (["--speed-kmh", "0"], "--speed-kmh must be from 1 to 500 km/h, the speeds the model is "
                              "meant for [km/h]; got 0"),
    (["--speed-kmh", "fast"], "argument --speed-kmh: invalid float value: 'fast'"),
    (["--track", "average"], "argument --track: invalid choice: 'average'"),
    (["--track", "good", "--track-a", "1e-7"], "not allowed with argument --track"),
    (["--set", "secondary.dampng=1"], "unknown FMU parameter 'secondary.dampng'; nearest: "
                                      "secondary.damping"),
    # the FMU declares min = 0 for positive quantities (FMI bounds are inclusive)
    (["--set", "secondary.damping=-3"], "secondary.damping must be >= 0.0 [N.s/m]; got '-3'"),
    (["--set", "secondary.damping=0"], "secondary.damping must be positive and finite "
                                       "[N.s/m]; got 0.0"),
    (["--set", "carbody.point_x=30"], "carbody.point_x must be within the carbody"),
    (["--set", "track.normalisation=3"], "track.normalisation must be <= 2; got '3'"),
    (["--set", "speed"], "--set expects NAME=VALUE; got 'speed'"),
    (["--set", "carbody.acc_centre=1"], "carbody.acc_centre is an FMU output, not a parameter"),
    (["--speed-kmh", "100", "--set", "speed=3"], "--speed-kmh and --set speed both set speed"),
    (["--zeta-secondary", "-0.1"], "zeta_secondary must be positive and finite"),
    (["--zeta-primary", "0.2", "--set", "primary.damping=1"], "give one"),
    (["--fmu", "missing.fmu"], "FMU missing.fmu does not exist"),
])
def test_bad_arguments_give_one_line_and_exit_2(built_fmu, tmp_path, capsys, argv, message):
    out = tmp_path / "never.mcap"
    fmu = [] if "--fmu" in argv else ["--fmu", built_fmu]
    code, stdout, stderr = cli(capsys, *fmu, "--out", out, *argv)
    assert code == 2
    assert stderr.count("\n") == 1 and stderr.startswith("railride simulate: error: ")
    assert message in stderr
    assert not out.exists()  # refused before the run


def test_missing_out_is_a_usage_error(capsys):
    code, _, stderr = cli(capsys, "--duration-s", "1")
    assert code == 2 and "the following arguments are required: --out" in stderr


def test_fmu_error_is_shown_and_the_log_finished(stub, tmp_path, capsys):
    out = tmp_path / "failed.mcap"
    code, _, stderr = cli(capsys, "--fmu", stub, "--out", out, "--duration-s", "2",
                          "--set", "fail_at=0.5", "--quiet")
    assert code == 1
    assert "stub failure at t = 0.5 s" in stderr  # the FMU's own log message
    log = read_log(out)  # finished: footer and summary present, CRCs valid
    assert log.complete
    assert log.metadata["railride.stop"]["time_s"] == "0.5"
    assert "stub failure at t = 0.5 s" in log.metadata["railride.stop"]["reason"]
    np.testing.assert_array_equal(columns(log), expected_outputs(250, H))
    with open(out, "rb") as stream:
        assert ride_messages(make_reader(stream)) == 251 * len(RIDE_TOPICS)


def spawn_simulate(fmu, out, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "railride", "simulate", "--fmu", str(fmu), "--out", str(out),
         "--duration-s", "60", "--quiet", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_growth(path, process, minimum=20_000, timeout=20.0):
    """Wait until the log holds its metadata and at least one chunk."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size > minimum):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the log did not grow"
        time.sleep(0.02)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_after_the_step_and_finishes_the_log(stub, tmp_path, signum):
    out = tmp_path / "interrupted.mcap"
    process = spawn_simulate(stub, out, "--set", "step_delay=0.0005")
    wait_for_growth(out, process)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 130, stderr
    assert f"interrupted by {signum.name}" in stderr
    log = read_log(out)  # valid, indexed and complete: no allow_truncated
    assert log.complete
    samples = len(log["/carbody/acceleration"].log_time_ns)
    assert 1 < samples < 30_001
    assert log.metadata["railride.stop"]["time_s"] == repr((samples - 1) * H)
    np.testing.assert_array_equal(columns(log), expected_outputs(samples - 1, H))
    with open(out, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        assert ride_messages(reader) == samples * len(RIDE_TOPICS)
        assert sum(1 for _ in reader.iter_messages(topics=[t.name for t in RIDE_TOPICS])) \
            == samples * len(RIDE_TOPICS)


def test_sigkilled_writer_leaves_its_completed_chunks(stub, tmp_path):
    out = tmp_path / "killed.mcap"
    process = spawn_simulate(stub, out, "--set", "step_delay=0.0005")
    wait_for_growth(out, process)
    changes, size, start = [], out.stat().st_size, time.monotonic()
    while time.monotonic() - start < 3.0:
        if out.stat().st_size != size:
            size = out.stat().st_size
            changes.append(time.monotonic())
        time.sleep(0.01)
    process.kill()
    process.communicate(timeout=10)
    # the writer flushes a chunk at least every 0.8 s of wall time plus one 0.2 s block:
    # nothing older than about 1 s is ever lost (0.25 s margin for scheduling)
    gaps = np.diff([start, *changes, time.monotonic()])
    assert gaps.max() < 1.25, gaps

    log = read_log(out, allow_damaged=True)
    assert not log.complete and "railride.stop" not in log.metadata
    assert log.metadata["railride.run"]["steps"] == "30000"
    assert "modelDescription.xml" in log.attachments
    samples = len(log["/carbody/acceleration"].log_time_ns)
    assert samples > 1000
    np.testing.assert_array_equal(columns(log), expected_outputs(samples - 1, H))
    with open(out, "rb") as stream, pytest.raises(McapError):
        list(make_reader(stream).iter_messages())  # the seeking reader needs the footer


@pytest.mark.parametrize("limit", [400_000, 2_000_000])
def test_full_disk_finishes_the_log_with_what_fits(stub, tmp_path, limit):
    """A file-size limit (``ulimit -f``) fails a write mid-run: the log is cut back to its last
    complete record, says why it ends and is finished within the limit (exit 1, one line)."""
    import resource

    out = tmp_path / "full.mcap"
    process = subprocess.Popen(
        [sys.executable, "-m", "railride", "simulate", "--fmu", str(stub), "--out", str(out),
         "--duration-s", "60", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 1, stderr
    assert stderr.count("\n") == 1 and "Traceback" not in stderr
    assert stderr.startswith("railride simulate: error: cannot write the log: File too large; "
                             "log finished at t = ")
    assert out.stat().st_size <= limit
    log = read_log(out)
    assert log.complete
    samples = len(log["/carbody/acceleration"].log_time_ns) if log.series else 0
    # the larger limit keeps chunks; the smaller keeps the metadata and what chunks fit below
    # it (a chunk is flushed after 0.8 s of wall time too, so how many is the machine's pace)
    assert samples < 30_001 and (samples > 0 or limit < 1_000_000)
    stop = log.metadata["railride.stop"]
    assert stop["reason"] == "cannot write the log: File too large"
    assert stop["time_s"] == repr(max(samples - 1, 0) * H)
    assert f"t = {max(samples - 1, 0) * H:g} s" in stderr
    assert log.metadata["railride.run"]["steps"] == "30000"
    if samples:
        np.testing.assert_array_equal(columns(log), expected_outputs(samples - 1, H))


def test_silent_without_a_terminal(stub, tmp_path, capsys):
    code, stdout, stderr = cli(capsys, "--fmu", stub, "--out", tmp_path / "a.mcap",
                               "--duration-s", "0.2")
    assert (code, stderr) == (0, "")
    assert stdout.startswith(f"wrote {tmp_path / 'a.mcap'}: 101 samples, 0.2 s at 500 Hz")
    assert cli(capsys, "--fmu", stub, "--out", tmp_path / "b.mcap", "--duration-s", "0.2",
               "--quiet") == (0, "", "")


def test_progress_bar_with_eta_on_a_terminal(stub, tmp_path):
    leader, follower = pty.openpty()
    # a terminal 100 columns wide: tqdm draws nothing on a terminal of width 0
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    process = subprocess.Popen(
        [sys.executable, "-m", "railride", "simulate", "--fmu", str(stub),
         "--out", str(tmp_path / "p.mcap"), "--duration-s", "1", "--set", "step_delay=0.001"],
        stdout=subprocess.PIPE, stderr=follower)
    os.close(follower)
    shown = b""
    while select.select([leader], [], [], 30)[0]:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the terminal closed with the process
            break
        if not chunk:
            break
        shown += chunk
    os.close(leader)
    process.wait(timeout=30)
    assert process.returncode == 0, shown.decode(errors="replace")[-2000:]
    text = shown.decode(errors="replace")
    assert "simulate: 100%" in text and "1.0/1.0 s [" in text and "<" in text  # elapsed<ETA


def test_default_fmu_is_built_when_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, _, _ = cli(capsys, "--out", "run.mcap", "--duration-s", "0.1", "--quiet")
    assert code == 0
    fmu = tmp_path / "artifacts" / "RailVehicle.fmu"
    assert read_log(tmp_path / "run.mcap").metadata["railride.fmu"]["sha256"] == \
        hashlib.sha256(fmu.read_bytes()).hexdigest()


def test_an_open_runner_is_reset_between_simulations(stub, tmp_path):
    from railride.fmi.runner import FmuRunner
    from railride.fmi.simulate import SimulationConfig, simulate

    with FmuRunner(stub, output_names()) as runner:
        failed = simulate(SimulationConfig(out=tmp_path / "a.mcap", duration_s=1,
                                           settings={"fail_at": "0.2"}), runner=runner)
        clean = simulate(SimulationConfig(out=tmp_path / "b.mcap", duration_s=1), runner=runner)
        assert (failed.exit_code, clean.exit_code) == (1, 0)  # fail_at did not survive the reset
        np.testing.assert_array_equal(columns(read_log(tmp_path / "b.mcap")),
                                      expected_outputs(500, H))
    with FmuRunner(stub, ["carbody.acc_centre"]) as partial, \
            pytest.raises(ValueError, match="must record output_names"):
        simulate(SimulationConfig(out=tmp_path / "c.mcap", duration_s=1), runner=partial)


def test_start_time_anchors_log_time_at_a_wall_clock_instant(stub, tmp_path, capsys):
    out = tmp_path / "dated.mcap"
    code, _, err = cli(capsys, "--fmu", stub, "--out", out, "--duration-s", "0.1",
                       "--start-time", "2024-05-03T12:00:00.25+02:00", "--quiet")
    assert code == 0, err
    log = read_log(out)
    start = 1_714_730_400_250_000_000  # 2024-05-03T10:00:00.25Z [ns since the Unix epoch]
    expected = start + np.arange(51, dtype=np.int64) * 2_000_000
    for topic in RIDE_TOPICS:
        np.testing.assert_array_equal(log[topic.name].log_time_ns, expected)
    run = log.metadata["railride.run"]
    assert run["log_time_start_ns"] == str(start)
    assert run["log_time_start_utc"] == "2024-05-03T10:00:00.250000+00:00"
    # the default stays 0, and says so
    assert cli(capsys, "--fmu", stub, "--out", tmp_path / "zero.mcap", "--duration-s", "0.1",
               "--quiet")[0] == 0
    default = read_log(tmp_path / "zero.mcap")
    assert default["/carbody/acceleration"].log_time_ns[0] == 0
    assert default.metadata["railride.run"]["log_time_start_ns"] == "0"
    before = time.time_ns()
    assert cli(capsys, "--fmu", stub, "--out", tmp_path / "now.mcap", "--duration-s", "0.1",
               "--start-time", "now", "--quiet")[0] == 0
    first = read_log(tmp_path / "now.mcap")["/track"].log_time_ns[0]
    assert before <= first <= time.time_ns()


@pytest.mark.parametrize("value, message", [
    ("yesterday", "--start-time must be now or an ISO 8601 instant"),
    ("2024-05-03T10:00:00", "has no UTC offset; add one"),
    ("1969-12-31T23:59:59Z", "must not lie before 1970-01-01"),
])
def test_bad_start_times_are_refused_before_the_run(stub, tmp_path, capsys, value, message):
    out = tmp_path / "never.mcap"
    code, _, stderr = cli(capsys, "--fmu", stub, "--out", out, "--start-time", value)
    assert code == 2 and message in stderr and stderr.count("\n") == 1
    assert not out.exists()
