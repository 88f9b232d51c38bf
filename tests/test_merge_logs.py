"""railride merge-logs: a copy of each run's log under its name (railride.log.copy.copy_logs).

The runs' logs are written here as railride writes a run's (RideLogWriter: the ride topics at
500 Hz, a comfort channel with its channel notes, metadata, the SSD attachment of a cosim log),
so the tests need no FMU; tests/test_layouts.py merges two real cosim runs.
"""

import tracemalloc

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from railride.cli import main
from railride.log.merge import merge_logs
from railride.log.writer import RideLogWriter, float64_topic, output_names

STEP_S = 0.002
CC = float64_topic("/carbody/acceleration/en12299_cc", [("centre", "centre", "m/s2")],
                   notes={"sample_rate_hz": "10", "sampling": "every 50th value"})


def write_run(path, seed: int, duration_s: float) -> None:
    """A run's log: every ride topic at 500 Hz and Cc(t) at 10 Hz, written 1 s at a time as a
    run writes them, its railride.run record and SystemStructure.ssd."""
    rng = np.random.default_rng(seed)
    per_s = round(1 / STEP_S)
    with RideLogWriter(path, STEP_S, series=[CC]) as log:
        log.add_metadata("railride.run", {"seed": str(seed)})
        log.add_attachment("SystemStructure.ssd", "application/xml", b"<ssd:SystemStructure/>")
        for second in range(round(duration_s)):
            log.write_samples(second * per_s, rng.standard_normal((per_s, len(output_names()))))
            t = (second * 10 + np.arange(10)) * 100_000_000
            log.write_series(CC.name, t.astype(np.uint64), rng.random((10, 1)))


def messages(path):
    """Topic -> [(log time, publish time, sequence, payload)] of every message, file order."""
    out = {}
    with open(path, "rb") as stream:
        for _, channel, m in make_reader(stream).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((m.log_time, m.publish_time, m.sequence,
                                                      bytes(m.data)))
    return out


def summary(path):
    with open(path, "rb") as stream:
        return make_reader(stream).get_summary()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    paths = {"passive": folder / "passive.mcap", "active": folder / "active.mcap"}
    for seed, path in enumerate(paths.values()):
        write_run(path, seed, 12.0)
    merged = folder / "merged.mcap"
    assert main(["merge-logs", str(merged), *(f"{n}={p}" for n, p in paths.items()),
                 "--quiet"]) == 0
    return paths, merged


def test_merged_messages_are_the_inputs_messages(runs):
    """Each topic of each run under /<run>: the same messages, payload bytes, log and publish
    times and sequence numbers, in the same order."""
    paths, merged = runs
    both = messages(merged)
    expected = {f"/{run}{topic}": m for run, path in paths.items()
                for topic, m in messages(path).items()}
    assert set(both) == set(expected)
    for topic, m in expected.items():
        assert both[topic] == m, topic


def test_merged_chunks_follow_log_time_across_the_runs(runs):
    """The runs interleaved in time blocks: the chunks start in log-time order in the file, so
    an app playing it finds each stretch of both runs in the chunks of that time."""
    _, merged = runs
    chunks = sorted(summary(merged).chunk_indexes, key=lambda c: c.chunk_start_offset)
    starts = [c.message_start_time for c in chunks]
    assert len(chunks) > 2 and starts == sorted(starts)


def test_merged_channels_keep_their_metadata(runs):
    """Units and the channel notes (how Cc(t) is sampled) of every channel, under /<run>."""
    paths, merged = runs
    channels = {c.topic: dict(c.metadata) for c in summary(merged).channels.values()}
    for run, path in paths.items():
        for channel in summary(path).channels.values():
            assert channels[f"/{run}{channel.topic}"] == dict(channel.metadata), channel.topic
    assert channels[f"/active{CC.name}"]["sampling"] == "every 50th value"


def test_merged_attachments_keep_their_media_types(runs):
    """The SSD of a cosim log is application/xml, which its suffix does not tell."""
    paths, merged = runs
    media = {a.name: a.media_type for a in summary(merged).attachment_indexes}
    assert media == {f"{run}/SystemStructure.ssd": "application/xml" for run in paths}


def merge_peak(folder, duration_s: float) -> int:
    """Peak Python allocations of merging two logs of ``duration_s`` [bytes]."""
    folder.mkdir()
    runs = [(name, folder / f"{name}.mcap") for name in ("a", "b")]
    for seed, (_, path) in enumerate(runs):
        write_run(path, seed, duration_s)
    tracemalloc.start()
    try:
        merge_logs(folder / "merged.mcap", runs)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert summary(folder / "merged.mcap").statistics.message_count == \
        2 * round(duration_s / STEP_S * 7 + duration_s * 10)
    return peak


def test_merge_memory_is_bounded_by_chunks_not_logs(tmp_path):
    """Two 120 s logs hold 23 MB of float64 values and log times (what reading them whole
    holds, as merge-logs did: 53 MiB peak); merged in step, chunk by chunk, they take no more
    than two 30 s logs do (10 %: the reader's chunk indexes grow with the file), and at most
    16 MiB. Per run the merge holds the chunk being written and the one read ahead (1 MiB of
    messages each, the writer's chunk size; their decoded arrays are smaller), and the chunk
    being decompressed (1 MiB), the writer its open chunk and that chunk's compressed copy
    (2 MiB): about 8 MiB (9 MiB measured), twice that with numpy's temporaries and rounding."""
    values = 2 * 120 / STEP_S * (len(output_names()) + 1) * 8  # both logs [bytes]
    short, long = merge_peak(tmp_path / "short", 30.0), merge_peak(tmp_path / "long", 120.0)
    assert long < 1.1 * short and long < 16 * 2**20 < values, (short, long)


def write_foreign(path) -> None:
    """A log of another tool: one JSON message on /gps/speed."""
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        speed = writer.register_schema("Speed", "jsonschema", b"{}")
        writer.add_message(writer.register_channel("/gps/speed", "json", speed), 0,
                           b'{"v": 40.0}', 0)
        writer.finish()


def test_a_foreign_topic_is_left_out_and_named(tmp_path, capsys):
    run, foreign = tmp_path / "run.mcap", tmp_path / "gps.mcap"
    write_run(run, 0, 2.0)
    write_foreign(foreign)
    out = tmp_path / "out.mcap"
    assert main(["merge-logs", str(out), f"run={run}", f"gps={foreign}", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run 'gps'" in err[0] and "/gps/speed" in err[0], err
    assert not any(topic.startswith("/gps/") for topic in messages(out))
    assert f"/run{CC.name}" in messages(out)


def test_a_damaged_log_is_refused_in_one_line_and_nothing_is_left(tmp_path, capsys):
    good, cut = tmp_path / "good.mcap", tmp_path / "cut.mcap"
    write_run(good, 0, 4.0)
    data = good.read_bytes()
    cut.write_bytes(data[:len(data) // 2])  # a killed writer's log, its end missing
    out = tmp_path / "out.mcap"
    assert main(["merge-logs", str(out), f"good={good}", f"cut={cut}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{cut}: log is damaged" in err, err
    assert not out.exists()
