"""The comfort channels a run writes as it goes: equal to ``wz --annotate`` on its log, for
``simulate`` and ``cosim``; left out by ``--no-comfort``; a stopped run keeps a valid prefix;
Wz at the midpoint of its window; ``--annotate`` copies its input log whole."""

import json
import threading

import numpy as np
import pytest
from mcap.reader import make_reader

from railride.cli import main
from railride.comfort import ride_index, standards
from railride.comfort.annotate import COMFORT_SUFFIXES, RECORD
from railride.fmi.simulate import SimulationConfig, simulate
from railride.log.reader import read_log
from railride.log.writer import RIDE_TOPICS

FS = 200.0  # the smallest rate the Wz band allows is 60 Hz; 200 Hz keeps the runs short [Hz]
TOPIC = "/carbody/acceleration"
# values are O(0.01-1) m/s^2 (running RMS, Cc) and O(1) (Wz): the live and offline passes
# run the same code on the same samples, cut into other blocks, so they differ by the rounding
# of the overlap-save FFTs and the running sums (about 1e-15 measured); 1e-9 absolute leaves
# room for longer runs and other block sizes, and is far below any digit the indices are read at
TOLERANCE = 1e-9


def run_cli(capsys, *argv):
    code = main([*map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def comfort_topics(log):
    return sorted(t for t in log.series if t.startswith(f"{TOPIC}/"))


def report(log):
    return json.loads(log.metadata[RECORD]["report_json"])


def assert_same_numbers(a, b, path=""):
    """Two JSON documents equal, numbers within TOLERANCE."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same_numbers(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert abs(a - b) <= TOLERANCE, (path, a, b)
    else:
        assert a == b, (path, a, b)


def assert_channels_equal(live, offline, topics):
    """Every field of every topic within TOLERANCE, the log times exactly."""
    for topic in topics:
        a, b = live[topic], offline[topic]
        np.testing.assert_array_equal(a.log_time_ns, b.log_time_ns, err_msg=topic)
        assert a.fields.keys() == b.fields.keys() and a.units == b.units, topic
        for name in a.fields:
            np.testing.assert_allclose(a.fields[name], b.fields[name], rtol=0, atol=TOLERANCE,
                                       err_msg=f"{topic}.{name}")


@pytest.fixture(scope="module")
def run_log(built_fmu, tmp_path_factory):
    """A 30 s run at 200 Hz with its comfort channels, and the same run annotated."""
    folder = tmp_path_factory.mktemp("comfort")
    log = folder / "run.mcap"
    assert main(["simulate", "--fmu", str(built_fmu), "--out", str(log), "--duration-s", "30",
                 "--sample-rate-hz", str(FS), "--seed", "4", "--quiet"]) == 0
    annotated = folder / "annotated.mcap"
    assert main(["wz", str(log), "--annotate", str(annotated), "--json"]) == 0
    return log, annotated


def test_a_run_logs_the_comfort_channels_that_annotate_computes(run_log):
    log, annotated = run_log
    live, offline = read_log(log), read_log(annotated)
    expected = sorted(f"{TOPIC}/{s}" for s in COMFORT_SUFFIXES if s != "iso2631_rms_wd")
    assert comfort_topics(live) == comfort_topics(offline) == expected
    assert_channels_equal(live, offline, expected)
    assert_same_numbers(report(live), report(offline))
    assert live.metadata[RECORD]["run"] == "complete"
    # the whole run is rated: six 5 s records of the 6001 samples, the last sample left over
    assert live[f"{TOPIC}/wz_comfort"].log_time_ns.size == 6
    assert "6 complete windows of 5 s" in live.metadata[RECORD]["wz_coverage"]


def test_wz_is_logged_at_the_midpoint_of_the_window_it_rates(run_log):
    """Record k covers the samples [k L, (k + 1) L) (L = 5 s of samples), the time span
    [5k, 5(k + 1)) s: its Wz is stamped at 5k + 2.5 s and equals the batch Wz of those samples."""
    log = read_log(run_log[0])
    acc = log[TOPIC]
    L = int(5.0 * FS)
    for index in ride_index.INDICES:
        wz = log[f"{TOPIC}/wz_{index}"]
        k = np.arange(wz.log_time_ns.size)
        np.testing.assert_array_equal(wz.log_time_ns, (k * 5_000_000_000 + 2_500_000_000))
        for name, values in wz.fields.items():
            records = np.stack([acc.fields[name][r * L:(r + 1) * L] for r in k])
            batch = ride_index.wz_from_signal(records, FS, index, "vertical", "energy", 5.0)
            # one record each: the same FFT on the same samples, to rounding
            np.testing.assert_allclose(values, batch, rtol=1e-12, err_msg=f"{index} {name}")
    with open(run_log[0], "rb") as stream:
        channels = {c.topic: c.metadata for c in make_reader(stream).get_summary().channels.values()}
    assert channels[f"{TOPIC}/wz_quality"]["window_s"] == "5"
    assert "midpoint" in channels[f"{TOPIC}/wz_quality"]["log_time"]


def messages(path):
    """topic -> [(log time, publish time, sequence, payload)], and the channels and schemas."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        out = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, message.sequence, bytes(message.data)))
        channels = {c.topic: (dict(c.metadata), c.message_encoding,
                              summary.schemas[c.schema_id].name,
                              bytes(summary.schemas[c.schema_id].data))
                    for c in summary.channels.values()}
        attachments = {a.name: (a.media_type, bytes(a.data)) for a in reader.iter_attachments()}
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return out, channels, attachments, metadata


def test_annotate_copies_every_topic_of_its_input_message_for_message(run_log):
    log, annotated = run_log
    ours, our_channels, our_attachments, our_metadata = messages(log)
    theirs, their_channels, their_attachments, their_metadata = messages(annotated)
    copied = [t.name for t in RIDE_TOPICS]
    assert set(ours) == set(theirs)  # the comfort topics replaced, none twice
    for topic in copied:
        assert theirs[topic] == ours[topic], topic
        assert their_channels[topic] == our_channels[topic], topic
    assert their_attachments == our_attachments
    assert {k: v for k, v in their_metadata.items() if k != RECORD} == \
        {k: v for k, v in our_metadata.items() if k != RECORD}
    assert their_metadata[RECORD]["source"] == str(log.resolve())


def test_no_comfort_leaves_the_channels_out(built_fmu, tmp_path, capsys):
    out = tmp_path / "plain.mcap"
    code, _, err = run_cli(capsys, "simulate", "--fmu", built_fmu, "--out", out,
                           "--duration-s", "6", "--sample-rate-hz", FS, "--no-comfort",
                           "--quiet")
    assert code == 0, err
    log = read_log(out)
    assert set(log.series) == {t.name for t in RIDE_TOPICS}
    assert RECORD not in log.metadata


class StopAfter(threading.Event):
    """A stop request that comes after ``n`` checks (the runner's Python steps check once per
    step; its steps in C once per chunk of a wall-clock length, which the tests disable)."""

    reason = "interrupted by SIGINT"

    def __init__(self, n):
        super().__init__()
        self.n = n

    def is_set(self):
        self.n -= 1
        return self.n < 0


def test_a_stopped_run_keeps_a_valid_prefix_of_its_comfort_channels(built_fmu, run_log,
                                                                      tmp_path, capsys,
                                                                      monkeypatch):
    # steps one by one, so that the stop comes after a given number of steps
    monkeypatch.setattr("railride.fmi.runner.load_steps", lambda: None)
    out = tmp_path / "stopped.mcap"
    config = SimulationConfig(out=out, fmu=built_fmu, duration_s=30.0, sample_rate_hz=FS, seed=4)
    outcome = simulate(config, stop=StopAfter(int(17.3 * FS)))
    assert outcome.stop_reason == "interrupted by SIGINT"
    stopped, full = read_log(out), read_log(run_log[0])
    assert stopped.complete  # finished and indexed
    end_ns = int(stopped[TOPIC].log_time_ns[-1])
    assert 10e9 < end_ns < 30e9
    record = stopped.metadata[RECORD]
    assert record["run"].startswith("stopped early (interrupted by SIGINT)")
    assert "have no Wz (an incomplete window is not rated)" in record["wz_coverage"]
    # a prefix of the complete run's channels: the same times, the same values while the
    # weighting FIR (FIR_DELAY_SAMPLES ahead of each output) saw no end of the samples
    delay_ns = standards.FIR_DELAY_SAMPLES / FS * 1e9
    for topic in comfort_topics(full):
        a, b = stopped[topic], full[topic]
        n = a.log_time_ns.size
        assert 0 < n < b.log_time_ns.size, topic
        np.testing.assert_array_equal(a.log_time_ns, b.log_time_ns[:n], err_msg=topic)
        settled = a.log_time_ns <= end_ns - delay_ns
        # only the 10 Hz values of the last FIR delay see the end (Wz: none, whole records)
        assert settled.sum() >= n - (delay_ns // 100_000_000 + 1), topic
        for name in a.fields:
            np.testing.assert_allclose(a.fields[name][settled], b.fields[name][:n][settled],
                                       rtol=0, atol=TOLERANCE, err_msg=f"{topic}.{name}")
    # only complete windows: the last Wz window ends before the last sample
    wz = stopped[f"{TOPIC}/wz_comfort"].log_time_ns
    assert wz.size == int(end_ns // 5e9) and wz[-1] + 2.5e9 <= end_ns + 1e9 / FS
    # and they are what annotate finds on the stopped log
    annotated = tmp_path / "stopped_annotated.mcap"
    code, _, err = run_cli(capsys, "wz", out, "--annotate", annotated)
    assert code == 0, err
    offline = read_log(annotated)
    assert_channels_equal(stopped, offline, comfort_topics(stopped))
    assert_same_numbers(report(stopped), report(offline))


@pytest.fixture(scope="module")
def ssp(built_fmu, skyhook_fmu, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "skyhook.ssp"
    assert main(["build-ssp", "--out", str(out), "--fmu", str(built_fmu), "--skyhook-fmu",
                 str(skyhook_fmu), "--skyhook-gain-ns-m", "4e4", "--speed-kmh", "160",
                 "--seed", "3"]) == 0
    return out


def test_a_cosim_log_carries_the_vehicle_comfort_channels_and_no_comfort_drops_them(
        ssp, tmp_path, capsys):
    out = tmp_path / "cosim.mcap"
    code, _, err = run_cli(capsys, "cosim", ssp, "--out", out, "--duration-s", "11",
                           "--step-s", 1 / FS, "--quiet")
    assert code == 0, err
    annotated = tmp_path / "cosim_annotated.mcap"
    code, _, err = run_cli(capsys, "wz", out, "--annotate", annotated)
    assert code == 0, err
    live, offline = read_log(out), read_log(annotated)
    assert "/controller" in live.series and set(live.series) == set(offline.series)
    topics = comfort_topics(live)
    assert len(topics) == 5 and topics == comfort_topics(offline)
    assert_channels_equal(live, offline, topics)
    assert_same_numbers(report(live), report(offline))
    assert live[f"{TOPIC}/wz_quality"].log_time_ns.tolist() == [2_500_000_000, 7_500_000_000]
    plain = tmp_path / "plain.mcap"
    code, _, err = run_cli(capsys, "cosim", ssp, "--out", plain, "--duration-s", "1",
                           "--step-s", 1 / FS, "--no-comfort", "--quiet")
    assert code == 0, err
    log = read_log(plain)
    assert not comfort_topics(log) and RECORD not in log.metadata


def test_an_fmu_error_keeps_the_comfort_channels_computed_before_it(tmp_path, capsys):
    from railride.fmi.stub import build_stub_fmu

    stub = build_stub_fmu(tmp_path / "stub", "scripted")
    out = tmp_path / "failed.mcap"
    code, _, err = run_cli(capsys, "simulate", "--fmu", stub, "--out", out, "--duration-s", "20",
                           "--sample-rate-hz", FS, "--set", "fail_at=7.5", "--quiet")
    assert code == 1 and "stub failure at t = 7.5 s" in err
    log = read_log(out)
    assert log.complete
    record = log.metadata[RECORD]
    assert record["run"].startswith("stopped early (") and "stub failure" in record["run"]
    # 7.5 s of samples: one complete record, rated at its midpoint; the rest has no Wz
    assert log[f"{TOPIC}/wz_comfort"].log_time_ns.tolist() == [2_500_000_000]
    assert "1 complete windows of 5 s rated; the last 2.5" in record["wz_coverage"]
    assert log[f"{TOPIC}/en12299_cc"].log_time_ns[-1] == 7_500_000_000


def test_at_a_rate_whose_step_is_no_whole_nanosecond_the_channels_sit_on_the_samples(
        built_fmu, tmp_path, capsys):
    """At 300 Hz the log times are k / fs rounded to the nanosecond: the channels' times are
    sample times, the same for the run and for annotate (the rate is not re-estimated from
    rounded intervals, which put them a few ns off after a minute)."""
    out = tmp_path / "run300.mcap"
    code, _, err = run_cli(capsys, "simulate", "--fmu", built_fmu, "--out", out,
                           "--duration-s", "12", "--sample-rate-hz", "300", "--quiet")
    assert code == 0, err
    annotated = tmp_path / "annotated300.mcap"
    code, _, err = run_cli(capsys, "wz", out, "--annotate", annotated)
    assert code == 0, err
    live, offline = read_log(out), read_log(annotated)
    assert_channels_equal(live, offline, comfort_topics(live))
    samples = set(live[TOPIC].log_time_ns.tolist())
    for topic in ("iso2631_rms_wb", "en12299_cc"):
        assert set(live[f"{TOPIC}/{topic}"].log_time_ns.tolist()) <= samples, topic


def test_annotate_writes_a_foreign_topic_it_cannot_copy_as_evaluated(tmp_path, capsys):
    """A JSON log: its topic cannot go through railride's writer as it is, so the annotated
    log holds it as the evaluated samples (the same times and values), with the channels."""
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    t = np.arange(int(12 * FS)) / FS
    az = 0.3 * np.sin(2 * np.pi * 1.3 * t)
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        schema = writer.register_schema("Acc", "jsonschema", json.dumps(
            {"type": "object", "properties": {"az": {"type": "number"}}}).encode())
        channel = writer.register_channel(TOPIC, "json", schema)
        for i, value in enumerate(az):
            ns = i * 5_000_000
            writer.add_message(channel, ns, json.dumps({"az": float(value)}).encode(), ns)
        writer.finish()
    annotated = tmp_path / "annotated.mcap"
    code, _, err = run_cli(capsys, "wz", path, "--annotate", annotated)
    assert code == 0, err
    back = read_log(annotated)
    np.testing.assert_array_equal(back[TOPIC].log_time_ns, np.arange(t.size) * 5_000_000)
    np.testing.assert_array_equal(back[TOPIC].fields["az"], az)
    assert len(comfort_topics(back)) == 5 and "not_copied" not in back.metadata[RECORD]


def test_the_channels_of_a_run_do_not_depend_on_how_the_runner_cuts_its_blocks(tmp_path):
    """The runner hands its sink blocks cut by wall time too, so a paced run (--live) and a
    plain one of the same samples cut them elsewhere: both logs get the same comfort channels
    and report to the bit (exact: the stream is fed the same pieces whatever the cuts)."""
    from railride.comfort.annotate import LiveComfort
    from railride.log.writer import RideLogWriter

    h, n = 1 / 200, 200 * 23  # 23 s: four whole blocks of 5 s and a part
    rng = np.random.default_rng(7)
    outputs = rng.standard_normal((n, sum(len(t.fields) for t in RIDE_TOPICS)))

    def channels(name, cuts):
        log = RideLogWriter(tmp_path / name, h)
        log.start()
        comfort = LiveComfort.for_log(log)
        for a, b in zip(cuts[:-1], cuts[1:]):
            comfort.write_samples(int(a), outputs[a:b])
        comfort.finish()
        log.finish()
        read = read_log(tmp_path / name)
        return ({t: (read[t].log_time_ns.tolist(), {f: v.tobytes() for f, v in
                                                      read[t].fields.items()})
                 for t in comfort_topics(read)}, read.metadata[RECORD]["report_json"])

    ragged = np.unique(np.r_[0, rng.integers(1, n, 40), n])  # 40 cuts anywhere
    assert channels("ragged.mcap", ragged) == channels("even.mcap", np.r_[0:n:256, n])
