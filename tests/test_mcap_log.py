"""The MCAP ride log: lossless round trip, standard readers, indexes, crash safety."""

import math
import shutil
import struct
import zlib
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from mcap.exceptions import McapError
from mcap.reader import make_reader
import zstandard
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory

from railride.errors import UserError
from railride.log.reader import read_log
from railride.log.writer import (
    RIDE_TOPICS,
    RideLogWriter,
    log_times_ns,
    output_names,
)

N_FIELDS = len(output_names())


def write_log(path, samples, *, step_size_s=0.002, block=97, **options):
    """Write ``samples`` in blocks of ``block`` rows, with one metadata record and attachment."""
    with RideLogWriter(path, step_size_s, **options) as log:
        log.add_metadata("railride.run", {"duration_s": "1.0"})
        log.add_attachment("modelDescription.xml", "application/xml", b"<fmiModelDescription/>")
        for first in range(0, len(samples), block):
            log.write_samples(first, samples[first:first + block])
    return path


def columns(log):
    """The log's fields back in output_names() column order: (samples, 23)."""
    return np.column_stack([log[t.name].fields[f.name] for t in RIDE_TOPICS for f in t.fields])


@pytest.fixture
def samples(rng):
    return rng.standard_normal((1000, N_FIELDS))


def test_topic_layout_is_the_contracts():
    layout = {t.name: [f.name for f in t.fields] for t in RIDE_TOPICS}
    assert layout == {
        "/carbody/acceleration": ["centre", "front", "rear", "point"],
        "/carbody/motion": ["bounce", "pitch", "bending"],
        "/carbody/velocity": ["front", "rear"],
        "/bogies": ["front_bounce", "front_pitch", "rear_bounce", "rear_pitch"],
        "/suspension/secondary": ["front", "rear"],
        "/suspension/primary": ["axle1", "axle2", "axle3", "axle4"],
        "/track": ["axle1", "axle2", "axle3", "axle4"],
    }
    assert len(set(output_names())) == N_FIELDS == 23


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 300), st.just(N_FIELDS))),
       st.integers(1, 128))
def test_round_trip_is_bit_exact(tmp_path_factory, values, block):
    # float64 fields are copied, never converted: every bit pattern (NaN, inf, -0.0) survives
    path = write_log(tmp_path_factory.mktemp("log") / "log.mcap", values, block=block,
                     chunk_size=4096)
    back = columns(read_log(path))
    assert back.view(np.uint64).tobytes() == values.view(np.uint64).tobytes()


def test_mcap_seeking_reader_and_ros2_decoder_read_it(tmp_path, samples):
    path = write_log(tmp_path / "log.mcap", samples, chunk_size=50_000)
    seen = {t.name: 0 for t in RIDE_TOPICS}
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(samples) * len(RIDE_TOPICS)
        assert set(summary.statistics.channel_message_counts.values()) == {len(samples)}
        assert summary.statistics.message_end_time == (len(samples) - 1) * 2_000_000
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count > 1
        column = {}
        start = 0
        for t in RIDE_TOPICS:
            column[t.name] = start
            start += len(t.fields)
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            k = message.log_time // 2_000_000
            assert message.log_time == message.publish_time == k * 2_000_000
            topic = next(t for t in RIDE_TOPICS if t.name == channel.topic)
            got = [getattr(decoded, f.name) for f in topic.fields]
            c = column[topic.name]
            assert got == samples[k, c:c + len(topic.fields)].tolist()
            seen[topic.name] += 1
        assert [m.name for m in reader.iter_metadata()] == ["railride.run"]
        assert [a.data for a in reader.iter_attachments()] == [b"<fmiModelDescription/>"]
    assert set(seen.values()) == {len(samples)}


def test_message_indexes_point_at_their_messages(tmp_path, samples):
    path = write_log(tmp_path / "log.mcap", samples, chunk_size=30_000)
    checked = 0
    with open(path, "rb") as stream:
        for record in StreamReader(stream, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                raw = zstandard.decompress(record.data, max_output_size=record.uncompressed_size)
            elif isinstance(record, MessageIndex):
                for log_time, offset in record.records:
                    opcode = raw[offset]
                    channel, _, t = struct.unpack_from("<HIQ", raw, offset + 9)
                    assert (opcode, channel, t) == (0x05, record.channel_id, log_time)
                    checked += 1
    assert checked == len(samples) * len(RIDE_TOPICS)


def test_chunk_indexes_point_at_each_channels_message_index(tmp_path, samples):
    """The summary's chunk indexes, read back: each message_index_offsets entry is the file
    offset of that channel's MessageIndex record (opcode 0x07, its channel, entries for every
    message of the channel in the chunk), and the records tile message_index_length exactly,
    right after the chunk. (mcap's own readers go through the chunks, not these offsets, so
    only reading them here catches an offset that is off.)"""
    path = write_log(tmp_path / "log.mcap", samples, chunk_size=30_000)
    data = path.read_bytes()
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.chunk_indexes) > 1
    per_chunk = {}
    for index in summary.chunk_indexes:
        start = index.chunk_start_offset + index.chunk_length
        assert sorted(index.message_index_offsets) == sorted(summary.channels)
        spans = []
        for channel, offset in index.message_index_offsets.items():
            opcode, length = struct.unpack_from("<BQ", data, offset)
            channel_id, body = struct.unpack_from("<HI", data, offset + 9)
            assert (opcode, channel_id, body) == (0x07, channel, length - 6)
            entries = np.frombuffer(data, "<u8", body // 8, offset + 15).reshape(-1, 2)
            per_chunk.setdefault(channel, []).append(entries[:, 0])
            spans.append((offset, offset + 9 + length))
        spans.sort()
        assert spans[0][0] == start and spans[-1][1] == start + index.message_index_length
        assert all(a[1] == b[0] for a, b in zip(spans, spans[1:]))
    # every message of every channel, in log-time order, once
    times = np.rint(np.arange(len(samples)) * 0.002 * 1e9).astype(np.uint64)
    for channel in summary.channels:
        np.testing.assert_array_equal(np.concatenate(per_chunk[channel]), times)


@given(st.integers(0, 10**9), st.integers(60, 100_000))
def test_log_time_is_k_h_to_the_nearest_ns(k, fs):
    # the writer's integer arithmetic must equal the exact rational k/fs rounded, halves up
    expected = math.floor(Fraction(k * 10**9, fs) + Fraction(1, 2))
    assert int(log_times_ns(k, 1, 1 / fs)[0]) == expected


def test_log_time_of_an_irrational_step_is_within_a_thousandth_ns():
    h = math.pi * 1e-3
    for k in (0, 1, 10**6, 8 * 10**7):  # up to 70 h of simulated time, 2.5e14 ns
        exact = k * Fraction(h) * 10**9
        # two float64 roundings (h*1e9, then k*that): relative 4.4e-16, at most 0.11 ns here,
        # on top of the half ns of rounding to an integer
        assert abs(int(log_times_ns(k, 1, h)[0]) - exact) <= Fraction(1, 2) + Fraction(12, 100)


def test_chunks_close_on_size_and_on_wall_time(tmp_path, samples):
    def chunk_count(path):
        with open(path, "rb") as stream:
            return make_reader(stream).get_summary().statistics.chunk_count

    per_sample = 35 * len(RIDE_TOPICS) + 8 * N_FIELDS  # record headers + CDR values [bytes]
    by_size = write_log(tmp_path / "size.mcap", samples, block=10, chunk_size=100 * per_sample,
                        flush_interval_s=1e9)
    assert chunk_count(by_size) == 10
    by_time = write_log(tmp_path / "time.mcap", samples, block=100, flush_interval_s=0.0)
    assert chunk_count(by_time) == 10  # every block flushed at once


def test_unfinished_file_keeps_flushed_chunks_and_metadata(tmp_path, samples):
    path = tmp_path / "log.mcap"
    log = RideLogWriter(path, 0.002, flush_interval_s=1e9)
    log.start()
    log.add_metadata("railride.run", {"duration_s": "2.0"})
    log.write_samples(0, samples[:300])
    log.flush()
    log.write_samples(300, samples[300:600])  # still in memory: lost if the process dies now
    killed = tmp_path / "killed.mcap"
    shutil.copy(path, killed)
    log.finish()

    damaged = read_log(killed, allow_damaged=True)
    assert not damaged.complete
    assert damaged.metadata == {"railride.run": {"duration_s": "2.0"}}
    np.testing.assert_array_equal(columns(damaged), samples[:300])
    assert damaged["/track"].log_time_ns.tolist() == list(range(0, 300 * 2_000_000, 2_000_000))
    with pytest.raises(UserError, match="log is damaged .*the file ends before its Data End "
                                         "record"):
        read_log(killed)
    with open(killed, "rb") as stream, pytest.raises(McapError):
        list(make_reader(stream).iter_messages())

    # cut inside the second chunk: the first chunk still reads, CRC-checked
    with open(tmp_path / "cut.mcap", "wb") as cut:
        cut.write(path.read_bytes()[:killed.stat().st_size + 4000])
    np.testing.assert_array_equal(
        columns(read_log(tmp_path / "cut.mcap", allow_damaged=True)), samples[:300])


def test_every_chunk_carries_the_crc_of_its_records(tmp_path, samples):
    path = write_log(tmp_path / "log.mcap", samples, chunk_size=8192)
    with open(path, "rb") as stream:
        chunks = [r for r in StreamReader(stream, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert len(chunks) > 5
    for chunk in chunks:
        data = zstandard.ZstdDecompressor().decompress(chunk.data,
                                                       max_output_size=chunk.uncompressed_size)
        assert chunk.uncompressed_crc == zlib.crc32(data) != 0


def test_a_corrupted_chunk_is_caught_by_its_own_crc_and_only_it_is_lost(tmp_path, samples):
    """A flipped bit in a chunk's zstd literals decompresses silently: only the chunk CRC can
    see it. Without chunk CRCs the reader would return the altered values, and only the data
    section's CRC would say anything was wrong (the second check below would fail)."""
    path = write_log(tmp_path / "log.mcap", samples, chunk_size=8192)
    with open(path, "rb") as stream:
        index = make_reader(stream).get_summary().chunk_indexes
    victim = index[2]
    data = bytearray(path.read_bytes())
    # random doubles do not compress: mid-chunk bytes are zstd literals, which zstd (without
    # its own checksum) passes through
    data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(UserError, match="a chunk fails its CRC check"):
        read_log(path)
    log = read_log(path, allow_damaged=True)
    assert log.recovery.damage.startswith("a chunk fails its CRC check")
    assert (log.recovery.chunks, log.recovery.chunks_expected) == (len(index) - 1, len(index))
    t = log["/carbody/acceleration"].log_time_ns
    lost = (t >= victim.message_start_time) & (t <= victim.message_end_time)
    assert not lost.any()
    kept = np.round(t / 2e6).astype(int)  # sample numbers, h = 2 ms
    assert kept.size == len(samples) - (victim.message_end_time - victim.message_start_time) \
        // 2_000_000 - 1
    np.testing.assert_array_equal(columns(log), samples[kept])


def test_samples_must_be_contiguous(tmp_path, samples):
    with RideLogWriter(tmp_path / "log.mcap", 0.002) as log:
        log.write_samples(0, samples[:10])
        with pytest.raises(ValueError, match="expected sample 10, got 11"):
            log.write_samples(11, samples[11:20])


def test_reader_takes_files_of_other_writers(tmp_path, samples):
    # mcap's own Writer, topics interleaved in another order and one topic only half the time:
    # the reader's record-by-record path must give the same series
    path = tmp_path / "other.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream)
        writer.start()
        ids = {}
        for t in reversed(RIDE_TOPICS):
            schema = writer.register_schema(t.schema_name, "ros2msg", t.schema_text.encode())
            ids[t.name] = writer.register_channel(t.name, "cdr", schema)
        offsets = np.cumsum([0] + [len(t.fields) for t in RIDE_TOPICS])
        for k in range(100):
            for j, t in reversed(list(enumerate(RIDE_TOPICS))):
                if t.name == "/track" and k % 2:
                    continue
                payload = b"\x00\x01\x00\x00" + samples[k, offsets[j]:offsets[j + 1]].tobytes()
                writer.add_message(ids[t.name], k * 1000, payload, k * 1000)
        writer.finish()
    log = read_log(path)
    np.testing.assert_array_equal(log["/carbody/acceleration"].fields["rear"], samples[:100, 2])
    np.testing.assert_array_equal(log["/track"].fields["axle4"], samples[:100:2, N_FIELDS - 1])
    assert log["/track"].log_time_ns.tolist() == list(range(0, 100_000, 2000))


# -- the writer beyond the ride topics: any float64 topics, own log times, series, start time

def test_converted_and_annotation_topics_go_through_the_same_writer(tmp_path, rng):
    """Sample topics with log times of their own (a measured, irregular time base), series
    topics at their own rate, a wall-clock start: every message back bit for bit, through
    mcap's seeking reader (summary, per-channel statistics, message indexes) and its ROS 2
    decoder."""
    from railride.log.writer import float64_topic

    measured = float64_topic("/measured/acceleration", [("az", "az [g]", "m/s2"),
                                                         ("ay", "ay", "m/s2")])
    wz = float64_topic("/ride/wz", [("az", "az", "1")])
    n = 700
    start = 1_714_730_400_000_000_000  # 2024-05-03T10:00:00Z [ns]
    times = start + np.cumsum(rng.integers(4_000_000, 6_000_000, n)).astype(np.int64)
    values = rng.standard_normal((n, 2))
    w_times = times[::50]
    w_values = rng.standard_normal((w_times.size, 1))
    path = tmp_path / "converted.mcap"
    with RideLogWriter(path, None, topics=[measured], series=[wz], chunk_size=3000) as log:
        for first in range(0, n, 64):
            log.write_samples(first, values[first:first + 64], times[first:first + 64])
            mine = (w_times >= times[first]) & (w_times <= times[min(first + 63, n - 1)])
            log.write_series("/ride/wz", w_times[mine], w_values[mine])
    back = read_log(path)
    np.testing.assert_array_equal(back["/measured/acceleration"].log_time_ns, times)
    np.testing.assert_array_equal(back["/measured/acceleration"].fields["ay"], values[:, 1])
    np.testing.assert_array_equal(back["/ride/wz"].log_time_ns, w_times)
    np.testing.assert_array_equal(back["/ride/wz"].fields["az"], w_values[:, 0])
    assert back["/measured/acceleration"].units == {"az": "m/s2", "ay": "m/s2"}
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        stats = reader.get_summary().statistics
        assert stats.message_count == n + w_times.size
        assert stats.message_start_time == times[0] and stats.message_end_time == times[-1]
        assert sorted(stats.channel_message_counts.values()) == [w_times.size, n]
        got = {"/measured/acceleration": [], "/ride/wz": []}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            got[channel.topic].append((message.log_time, *(getattr(decoded, s) for s in
                                                           decoded.__slots__)))
    assert [g[0] for g in got["/measured/acceleration"]] == times.tolist()
    assert [g[1:] for g in got["/ride/wz"]] == [tuple(v) for v in w_values.tolist()]


def test_start_time_offsets_every_log_time(tmp_path, samples):
    start = 1_700_000_000_123_456_789
    path = write_log(tmp_path / "log.mcap", samples[:300], start_time_ns=start)
    back = read_log(path)
    for t in RIDE_TOPICS:
        np.testing.assert_array_equal(back[t.name].log_time_ns,
                                      start + np.arange(300, dtype=np.int64) * 2_000_000)


def test_writer_refuses_times_that_go_back_and_bad_names(tmp_path):
    from railride.log.writer import float64_topic, ros2_field_name

    topic = float64_topic("/m", [("a", "a", "m/s2")])
    with RideLogWriter(tmp_path / "x.mcap", None, topics=[topic]) as log:
        log.write_samples(0, np.zeros((3, 1)), np.array([0, 5, 10]))
        with pytest.raises(ValueError, match="non-decreasing"):
            log.write_samples(3, np.zeros((2, 1)), np.array([9, 20]))
        with pytest.raises(ValueError, match="no step size"):
            log.write_samples(3, np.zeros((2, 1)))
    assert [ros2_field_name(s) for s in ("Acc X (g)", "1st", "a__b", "ÄZ")] == [
        "acc_x_g", "f_1st", "a_b", "z"]
    with pytest.raises(ValueError, match="not a ROS 2 field name"):
        float64_topic("/m", [("Az", "Az", "g")])


def test_series_groups_added_after_start(tmp_path):
    from railride.log.writer import float64_topic

    a = float64_topic("/a", [("x", "x", "m/s2")])
    b = float64_topic("/a/rms", [("x", "x", "m/s2"), ("y", "y", "m/s2")])
    c = float64_topic("/a/cc", [("x", "x", "m/s2")])
    path = tmp_path / "late.mcap"
    with RideLogWriter(path, 0.01, topics=[a]) as log:
        log.write_samples(0, np.arange(5.0)[:, None])
        key = log.add_series((b, c))
        assert key == "/a/rms"
        log.write_series(key, np.array([10, 20]), np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
        with pytest.raises(ValueError, match="already in the log"):
            log.add_series(c)
    back = read_log(path)
    np.testing.assert_array_equal(back["/a/rms"].fields["y"], [2.0, 5.0])
    np.testing.assert_array_equal(back["/a/cc"].log_time_ns, [10, 20])
    np.testing.assert_array_equal(back["/a"].fields["x"], np.arange(5.0))
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert sorted(ch.topic for ch in summary.channels.values()) == ["/a", "/a/cc", "/a/rms"]
    assert summary.statistics.message_count == 5 + 2 + 2
