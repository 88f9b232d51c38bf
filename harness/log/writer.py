"""The MCAP ride log: topic layout and streaming writer (the reader: :mod:`railride.log.reader`).

This module owns the on-disk format written by ``railride simulate`` (contract, "MCAP log
format"): one message per communication point per topic, every field a named float64 scalar,
so that Foxglove's Plot panel shows each field as a time series. Messages are ROS 2 CDR under a
``ros2msg`` schema, the fastest encoding measured with the Python writer that Foxglove decodes.
Sample k, the FMU's outputs at the communication point t = k*h (k = 0 after initialisation), is
logged at start + k*h in integer nanoseconds (start = 0 unless ``simulate --start-time`` anchors
it at a wall-clock instant); the publish time equals it.

The same writer, with the same conventions and crash safety, writes every other log railride
makes: measured data converted from tables (``railride convert``: sample topics with the log
times of the measurement) and ride-index annotations (``railride wz --annotate``, and a run's
comfort channels in its own log: series topics at their own rates, e.g. Wz per window, next to
the evaluated accelerations).  Units are in the
schema comments and in the channel metadata (``unit.<field>``).

Why not :class:`mcap.writer.Writer` for messages: its ``add_message`` costs about 3.6 us per
message, 24 us per step for the six topics, which is more than twice a bare fmpy step (about
10 us on the no-op FMU). :class:`RideLogWriter` therefore encodes whole blocks of samples with one
numpy structured array, byte for byte the Message records that ``Writer`` would produce, and
derives the per-chunk message indexes arithmetically. Every other record (header, schemas,
channels, chunks, metadata, attachments, indexes, statistics, summary offsets, footer) is
serialised by mcap's own record classes.

Streaming and crash safety: memory is bounded by one chunk whatever the duration. A chunk is
closed when it reaches ``chunk_size`` bytes or when ``flush_interval_s`` of wall time has passed
since the last one, and the stream is flushed to the OS after every chunk, so a writer killed
with SIGKILL leaves a file whose completed chunks all read back (with the streaming reader,
:mod:`railride.log.reader`). Run metadata and attachments go to the front of the data section,
so a killed run still says what it was. A write that fails (full disk, file-size limit) does not
cost the file either: :meth:`RideLogWriter.finish_after_error` cuts it back to the last record
that reached the operating system, adds a record saying why it ends there and writes the
summary, dropping the latest chunks when even that does not fit.

A tap (:class:`LogTap`, given to the writer) sees everything the log gets as it gets it: each
topic when its channel is written, each block of messages as it is appended, with their log
times and their CDR payloads, the bytes of the Message records; ``--live`` serves a run over the
Foxglove WebSocket protocol that way (:mod:`railride.log.live`). Without a tap the writer does
nothing more than one ``is None`` test per block.

One writer per file: since a log is written in place (which is what keeps a killed run's
chunks), :meth:`RideLogWriter.start` first takes an exclusive ``flock`` on it
(:func:`railride.files.lock_output`) and holds it until the log is finished. A second writer
of the same file, in this process or another, is refused with a
:class:`~railride.errors.UserError` naming the file and the first writer's pid, before it has
truncated a byte; without the lock, two runs into one file both completed and left a file
that no MCAP reader could read. The lock dies with its process, so a killed run leaves none.
"""

from __future__ import annotations

import os
import re
import struct
import time
import zlib
from contextlib import contextmanager
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache
from os import PathLike
from pathlib import Path
from typing import BinaryIO, Callable, Iterable, Iterator, Mapping, Protocol, Sequence

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC

from railride import __version__
from railride.errors import Interrupted, RunError
from railride.files import is_write_error, lock_output


@dataclass(frozen=True)
class LogField:
    """One float64 field of a topic and what it carries: an FMU output, a source column."""

    name: str
    output: str
    unit: str


@dataclass(frozen=True)
class LogTopic:
    """One MCAP topic: a ROS 2 message type whose fields are float64 scalars."""

    name: str
    schema_name: str
    fields: tuple[LogField, ...]
    #: further channel metadata, (key, value) pairs (e.g. how a series is sampled)
    notes: tuple[tuple[str, str], ...] = ()

    @property
    def schema_text(self) -> str:
        """The ``ros2msg`` definition, one ``float64`` line per field with its unit as comment."""
        return "".join(f"float64 {f.name}  # [{f.unit}]\n" for f in self.fields)

    @property
    def channel_metadata(self) -> dict[str, str]:
        """``unit.<field>`` for every field (where tools that read channel metadata find
        units), and the topic's notes."""
        return {**{f"unit.{f.name}": f.unit for f in self.fields}, **dict(self.notes)}


_FIELD_NAME = re.compile(r"[a-z]([a-z0-9]|_(?!_))*(?<!_)")


def ros2_field_name(text: str) -> str:
    """A ROS 2 message field name for ``text``: lower case letters, digits and single inner
    underscores, starting with a letter ("Acc X (g)" -> "acc_x_g", "1st" -> "f_1st")."""
    name = re.sub(r"[^a-z0-9]+", "_", text.strip().lower()).strip("_")
    if not name or not name[0].isalpha():
        name = f"f_{name}".rstrip("_")
    return name


def float64_topic(name: str, fields: Sequence[tuple[str, str, str]],
                  type_name: str | None = None,
                  notes: Mapping[str, str] | None = None) -> LogTopic:
    """A topic of float64 fields ``(field name, what it carries, unit)``; the message type is
    ``railride_msgs/msg/<type_name>``, by default the topic name in CamelCase; ``notes`` go to
    the channel metadata beside the units."""
    if not name.startswith("/") or name.rstrip("/") != name or "//" in name:
        raise ValueError(f"topic name must start with / and name a topic; got {name!r}")
    for f in fields:
        if not _FIELD_NAME.fullmatch(f[0]):
            raise ValueError(f"{f[0]!r} is not a ROS 2 field name (see ros2_field_name)")
    if len({f[0] for f in fields}) != len(fields):
        raise ValueError(f"field names of {name} must be unique")
    type_name = type_name or "".join(part.capitalize()
                                     for part in re.split(r"[^A-Za-z0-9]+", name) if part)
    return LogTopic(name, f"railride_msgs/msg/{type_name}", tuple(LogField(*f) for f in fields),
                    tuple((notes or {}).items()))


def _topic(name: str, type_name: str, *fields: tuple[str, str, str]) -> LogTopic:
    return float64_topic(name, fields, type_name)


#: The contract's topic layout: topic -> fields (field name, FMU output, unit).
RIDE_TOPICS: tuple[LogTopic, ...] = (
    _topic("/carbody/acceleration", "CarbodyAcceleration",
           ("centre", "carbody.acc_centre", "m/s2"),
           ("front", "carbody.acc_front", "m/s2"),
           ("rear", "carbody.acc_rear", "m/s2"),
           ("point", "carbody.acc_point", "m/s2")),
    _topic("/carbody/motion", "CarbodyMotion",
           ("bounce", "carbody.bounce", "m"),
           ("pitch", "carbody.pitch", "rad"),
           ("bending", "carbody.bending", "m")),
    _topic("/carbody/velocity", "CarbodyVelocity",
           ("front", "carbody.vel_front", "m/s"),
           ("rear", "carbody.vel_rear", "m/s")),
    _topic("/bogies", "Bogies",
           ("front_bounce", "bogie_front.bounce", "m"),
           ("front_pitch", "bogie_front.pitch", "rad"),
           ("rear_bounce", "bogie_rear.bounce", "m"),
           ("rear_pitch", "bogie_rear.pitch", "rad")),
    _topic("/suspension/secondary", "SecondaryDeflection",
           ("front", "secondary.deflection_front", "m"),
           ("rear", "secondary.deflection_rear", "m")),
    _topic("/suspension/primary", "PrimaryDeflection",
           *((f"axle{i}", f"primary.deflection_axle{i}", "m") for i in range(1, 5))),
    _topic("/track", "TrackAtAxles",
           *((f"axle{i}", f"track.z_axle{i}", "m") for i in range(1, 5))),
)


def output_names(topics: Sequence[LogTopic] = RIDE_TOPICS) -> tuple[str, ...]:
    """FMU outputs in the column order that :meth:`RideLogWriter.write_samples` expects."""
    return tuple(f.output for t in topics for f in t.fields)


@lru_cache(maxsize=16)
def _step_ns(step_size_s: float) -> tuple[int, int] | None:
    """h in ns as an exact ratio (num, den) when h is a ratio of small integers, e.g. 1/fs."""
    ratio = Fraction(step_size_s).limit_denominator(10**6)
    if float(ratio) != step_size_s:
        return None
    return ratio.numerator * 10**9, ratio.denominator


def log_times_ns(first_sample: int, count: int, step_size_s: float) -> np.ndarray:
    """Log times k*h of samples ``first_sample .. first_sample+count-1`` [ns], as uint64.

    Computed from the index, never accumulated. When h is a ratio of integers up to 10^6 (any
    1/fs with integer fs), k*h is rounded to the nearest ns, halves up, in exact integer
    arithmetic; otherwise in float64 (two roundings, relative error 4.4e-16: under 0.05 ns of
    extra error for runs up to a day).
    """
    k = np.arange(first_sample, first_sample + count, dtype=np.int64)
    exact = _step_ns(step_size_s)
    if exact is not None and 2 * (first_sample + count) * exact[0] < 2**63:
        num, den = exact
        return ((2 * k * num + den) // (2 * den)).astype(np.uint64)
    return np.rint(k * (step_size_s * 1e9)).astype(np.uint64)


# CDR encapsulation header: representation CDR_LE (0x0001, big-endian on the wire), no options.
# With only float64 fields after it, the CDR body needs no padding.
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
# Message record = opcode, record length, channel id, sequence, log time, publish time, data.
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")


def _sample_dtype(topics: Sequence[LogTopic]) -> np.dtype:
    """Packed layout of the Message records of one sample, one per topic."""
    spec = []
    for j, topic in enumerate(topics):
        spec += [(f"op{j}", "u1"), (f"len{j}", "<u8"), (f"ch{j}", "<u2"), (f"seq{j}", "<u4"),
                 (f"log{j}", "<u8"), (f"pub{j}", "<u8"), (f"cdr{j}", "u1", (4,)),
                 (f"val{j}", "<f8", (len(topic.fields),))]
    return np.dtype(spec, align=False)


class _Group:
    """Topics written together, one message per topic per row, as one numpy record array."""

    def __init__(self, topics: Sequence[LogTopic], first_channel: int):
        self.topics = tuple(topics)
        self.channels = tuple(range(first_channel, first_channel + len(self.topics)))
        self.dtype = _sample_dtype(self.topics)
        self.widths = [len(t.fields) for t in self.topics]
        # byte offset of each topic's message inside one row's records
        self.record_offsets = [self.dtype.fields[f"op{j}"][1] for j in range(len(self.topics))]
        self.rows = 0  # rows handed to the writer
        self.last_time: int | None = None
        self._template: np.ndarray | None = None

    def records(self, first_row: int, times: np.ndarray, values: np.ndarray) -> bytes:
        count = len(times)
        if self._template is None or len(self._template) < count:
            template = np.zeros(max(count, 64), dtype=self.dtype)
            for j, (topic, channel) in enumerate(zip(self.topics, self.channels)):
                template[f"op{j}"] = Opcode.MESSAGE
                template[f"len{j}"] = _MESSAGE_FIXED + 4 + 8 * len(topic.fields)
                template[f"ch{j}"] = channel
                template[f"cdr{j}"] = np.frombuffer(_CDR_LE_HEADER, np.uint8)
            self._template = template
        records = self._template[:count]
        sequence = (np.arange(first_row, first_row + count) & 0xFFFFFFFF).astype(np.uint32)
        column = 0
        for j, width in enumerate(self.widths):
            records[f"log{j}"] = times
            records[f"pub{j}"] = times
            records[f"seq{j}"] = sequence
            records[f"val{j}"] = values[:, column:column + width]
            column += width
        return records.tobytes()

    def payloads(self, data: bytes) -> list[np.ndarray]:
        """The CDR payloads of ``data`` (rows of :meth:`records`), per topic: (rows, bytes)
        uint8 views, row i the message of sample i."""
        rows = np.frombuffer(data, np.uint8).reshape(-1, self.dtype.itemsize)
        start = 1 + 8 + _MESSAGE_FIXED  # opcode, record length, then the fixed fields
        return [rows[:, offset + start:offset + start + len(_CDR_LE_HEADER) + 8 * width]
                for offset, width in zip(self.record_offsets, self.widths)]


@dataclass(frozen=True)
class _Part:
    """Consecutive rows of one group inside the open chunk."""

    group: _Group
    times: np.ndarray
    data: bytes


@dataclass(frozen=True)
class _Checkpoint:
    """The writer's state after a record that reached the operating system."""

    offset: int
    crc: int
    chunks: int
    metadata: int
    attachments: int
    rows: tuple[int, ...]  # rows of each group in closed chunks
    time_range: tuple[int, int] | None
    groups: int


@dataclass
class _OpenChunk:
    parts: list[_Part] = field(default_factory=list)
    size: int = 0


def _check_times(times: np.ndarray, count: int, after: int | None) -> np.ndarray:
    times = np.asarray(times)
    if times.shape != (count,) or times.dtype.kind not in "iu":
        raise ValueError(f"log times must be {count} integers [ns]; got {times.dtype} "
                         f"{times.shape}")
    if count and (times[0] < 0 or np.any(np.diff(times) < 0)
                  or (after is not None and times[0] < after)):
        raise ValueError("log times must be non-negative and non-decreasing [ns]")
    return times.astype(np.uint64)


class LogTap(Protocol):
    """An observer of a log as it is written (see the module docstring), e.g. a live server."""

    def add_topics(self, topics: Sequence[LogTopic]) -> None:
        """Topics whose schemas and channels were just written."""

    def append(self, topics: Sequence[LogTopic], times_ns: np.ndarray,
               payloads: Sequence[np.ndarray]) -> None:
        """Rows just appended: their log times (rows,) uint64 [ns] and, per topic, the CDR
        payloads of its messages (rows, bytes) uint8, valid during the call."""

    def hold_back(self, delay_s: float) -> None:
        """Series will be written up to ``delay_s`` of log time behind the latest sample (a
        run's comfort channels) [s]; called before the first message, if at all."""

    def finish(self, log: "RideLogWriter") -> None:
        """Called as the log is finished, before its last chunk and summary; may add metadata
        (called again if finishing is retried after a write error)."""


class RideLogWriter:
    """Streams float64 topics to an MCAP file, block by block: ride simulations, converted
    measurements and ride-index annotations alike.

    Lifecycle, as in :class:`mcap.writer.Writer`: :meth:`start`, any :meth:`add_metadata` and
    :meth:`add_attachment`, repeated :meth:`write_samples` (and :meth:`write_series`), then
    :meth:`finish` (also on error: the context manager finishes the file whatever happens).

    Parameters
    ----------
    path
        Output file; created or truncated.
    step_size_s
        Step h of the samples; sample k is logged at start_time + k*h [s]. None when every
        block of samples brings its own log times.
    topics
        Topics of the samples, one message per topic per sample; the columns of each block
        follow :func:`output_names` of them.
    series
        Further topics with log times of their own (e.g. a ride index per window), written by
        :meth:`write_series`: each a topic, or a tuple of topics that share their log times
        (one message each per row); more can be added after :meth:`start` with
        :meth:`add_series`.
    start_time_ns
        Log time of sample 0 [ns since the Unix epoch; 0 keeps log time = simulation time].
    chunk_size
        A chunk is closed when its uncompressed messages exceed this size [bytes]. Bounds the
        writer's memory.
    flush_interval_s
        A chunk is also closed, and the file flushed, when this much wall time has passed since
        the last flush: the most a killed writer loses, plus one block of the caller [s].
    compression_level
        zstd level of the chunks; 1 keeps compression a small share of the cost per sample.
    tap
        A :class:`LogTap` that sees every channel and message as it is written.
    """

    def __init__(self, path: str | PathLike, step_size_s: float | None, *,
                 topics: Sequence[LogTopic] = RIDE_TOPICS,
                 series: Sequence[LogTopic | Sequence[LogTopic]] = (),
                 start_time_ns: int = 0, chunk_size: int = 1 << 20,
                 flush_interval_s: float = 0.8, compression_level: int = 1,
                 tap: LogTap | None = None):
        if step_size_s is not None and not step_size_s > 0:
            raise ValueError(f"step size must be positive [s]; got {step_size_s}")
        if not 0 <= int(start_time_ns) < 2**63:
            raise ValueError(f"start time must be a non-negative int64 [ns]; got {start_time_ns}")
        self.path = Path(path)
        self.step_size_s = None if step_size_s is None else float(step_size_s)
        self.start_time_ns = int(start_time_ns)
        self.topics = tuple(topics)
        self.chunk_size = int(chunk_size)
        self.flush_interval_s = float(flush_interval_s)
        self._compressor = zstandard.ZstdCompressor(level=compression_level)
        self._groups: list[_Group] = []
        self._series: dict[str, _Group] = {}
        self._samples = self._add_group(self.topics) if self.topics else None
        self._stream: BinaryIO | None = None
        self._lock: int | None = None  # the descriptor holding lock_output on the file
        self._offset = 0
        self._crc = 0
        self._chunk = _OpenChunk()
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._rows_in_chunks = [0] * len(self._groups)
        self._time_range: tuple[int, int] | None = None  # of the messages in closed chunks
        self._checkpoints: list[_Checkpoint] = []
        self._last_flush = time.monotonic()
        self._finished = False
        self._tap = tap
        for group in series:
            self.add_series(group)

    @property
    def all_topics(self) -> tuple[LogTopic, ...]:
        """Every topic of the log, sample topics first, in channel order."""
        return tuple(t for g in self._groups for t in g.topics)

    def _add_group(self, topics: Sequence[LogTopic]) -> _Group:
        known = {t.name for t in self.all_topics}
        for topic in topics:
            if topic.name in known:
                raise ValueError(f"topic {topic.name} is already in the log")
            known.add(topic.name)
        group = _Group(topics, 1 + len(self.all_topics))
        self._groups.append(group)
        return group

    def add_series(self, topics: LogTopic | Sequence[LogTopic]) -> str:
        """Add series topics (one topic, or topics sharing their log times); the name to give
        :meth:`write_series`: the first topic's. After :meth:`start` their schemas and
        channels are written at this point of the file."""
        topics = (topics,) if isinstance(topics, LogTopic) else tuple(topics)
        group = self._add_group(topics)
        self._series[topics[0].name] = group
        self._rows_in_chunks.append(0)
        if self.started:
            self._flush_chunk()
            self._write_channels(group)
            self._flushed()
        return topics[0].name

    def _write_channels(self, group: _Group) -> None:
        records = RecordBuilder()
        for topic, j in zip(group.topics, group.channels):
            schema = Schema(id=j, name=topic.schema_name, encoding=SchemaEncoding.ROS2,
                            data=topic.schema_text.encode())
            channel = Channel(id=j, topic=topic.name, message_encoding=MessageEncoding.CDR,
                              schema_id=j, metadata=topic.channel_metadata)
            schema.write(records)
            channel.write(records)
            self._schemas.append(schema)
            self._channels.append(channel)
        self._write(records.end())
        if self._tap is not None:
            self._tap.add_topics(group.topics)

    # -- lifecycle ---------------------------------------------------------------------------

    def start(self) -> None:
        """Lock the file (:func:`~railride.files.lock_output`: a second writer of it is
        refused, a :class:`~railride.errors.UserError`, before anything is truncated), open it
        and write the header, the schemas and the channels."""
        self._lock = lock_output(self.path)
        try:
            self._stream = open(self.path, "wb")
        except BaseException:
            self._unlock()
            raise
        self._write(MCAP0_MAGIC)
        records = RecordBuilder()
        Header(profile="", library=f"railride/{__version__} {LIBRARY_IDENTIFIER}").write(records)
        self._write(records.end())
        for group in self._groups:
            self._write_channels(group)
        self._flushed()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write one metadata record (string keys and values) and flush it to the file."""
        self._flush_chunk()
        records = RecordBuilder()
        Metadata(name=name, metadata=dict(data)).write(records)
        self._metadata_indexes.append(
            MetadataIndex(offset=self._offset, length=records.count, name=name))
        self._write(records.end())
        self._flushed()

    def add_attachment(self, name: str, media_type: str, data: bytes,
                       log_time_ns: int = 0) -> None:
        """Write one attachment (e.g. the FMU's modelDescription.xml) and flush it.

        ``log_time_ns`` is the log time it belongs to [ns].
        """
        self._flush_chunk()
        records = RecordBuilder()
        Attachment(create_time=0, log_time=log_time_ns, name=name, media_type=media_type,
                   data=data).write(records)
        self._attachment_indexes.append(AttachmentIndex(
            offset=self._offset, length=records.count, log_time=log_time_ns, create_time=0,
            data_size=len(data), name=name, media_type=media_type))
        self._write(records.end())
        self._flushed()

    def sample_times_ns(self, first_sample: int, count: int) -> np.ndarray:
        """Log times start_time + k*h of samples ``first_sample ..`` [ns], as uint64."""
        if self.step_size_s is None:
            raise ValueError("this writer has no step size: give the log times")
        return log_times_ns(first_sample, count, self.step_size_s) + np.uint64(self.start_time_ns)

    def write_samples(self, first_sample: int, outputs: np.ndarray,
                      times_ns: np.ndarray | None = None) -> None:
        """Append samples ``first_sample .. first_sample + len(outputs) - 1``.

        Parameters
        ----------
        first_sample
            Index k of the first row; blocks must follow each other without gaps.
        outputs
            (samples, fields) float64, columns in :func:`output_names` order, in the units of
            the topics. Copied: the caller may reuse the buffer.
        times_ns
            Log times of the rows [ns], non-decreasing; default start_time + k*h.
        """
        group = self._samples
        if group is None:
            raise ValueError("this writer has no sample topics")
        count = len(outputs)
        if first_sample != group.rows:
            raise ValueError(f"samples must be contiguous: expected sample {group.rows}, got "
                             f"{first_sample}")
        if count == 0:
            return
        times = (self.sample_times_ns(first_sample, count) if times_ns is None
                 else _check_times(times_ns, count, group.last_time))
        self._append(group, times, outputs)

    def write_series(self, topic: str, times_ns: np.ndarray, values: np.ndarray) -> None:
        """Append rows of the series ``topic`` (the first topic of its group): log times (n,)
        [ns], non-decreasing across calls, and values (n, fields of the group's topics in
        order) in their units."""
        group = self._series.get(topic)
        if group is None:
            raise ValueError(f"{topic!r} is not a series of this writer")
        values = np.asarray(values, dtype=float).reshape(len(times_ns), -1)
        if len(times_ns):
            self._append(group, _check_times(times_ns, len(times_ns), group.last_time), values)

    def _append(self, group: _Group, times: np.ndarray, values: np.ndarray) -> None:
        data = group.records(group.rows, times, values)
        if self._tap is not None:
            self._tap.append(group.topics, times, group.payloads(data))
        group.rows += len(times)
        group.last_time = int(times[-1])
        self._chunk.parts.append(_Part(group, times, data))
        self._chunk.size += len(data)
        if (self._chunk.size >= self.chunk_size
                or time.monotonic() - self._last_flush >= self.flush_interval_s):
            self.flush()

    def flush(self) -> None:
        """Close the open chunk, if any, and flush the file to the operating system."""
        self._flush_chunk()
        self._flushed()
        self._last_flush = time.monotonic()

    def finish(self) -> None:
        """Close the last chunk, write the summary section and the footer, close the file."""
        if self._finished:
            return
        if self._tap is not None:
            self._tap.finish(self)
        self._flush_chunk()
        records = RecordBuilder()
        DataEnd(data_section_crc=self._crc).write(records)
        self._write(records.end())

        summary_start = self._offset
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, items: Iterable) -> None:
            start = summary.count
            for item in items:
                item.write(summary)
            if summary.count > start:
                offsets.append(SummaryOffset(group_opcode=opcode,
                                             group_start=summary_start + start,
                                             group_length=summary.count - start))

        counts = {c: rows for g, rows in zip(self._groups, self._rows_in_chunks)
                  for c in g.channels}
        first, last = self._time_range or (0, 0)
        statistics = Statistics(
            message_count=sum(counts.values()), schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=first, message_end_time=last, channel_message_counts=counts)
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        summary_data = summary.end()
        # The footer CRC covers the summary and the footer's fields before the CRC itself.
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                  summary_offset_start)
        summary_crc = zlib.crc32(footer_head, zlib.crc32(summary_data))
        self._write(summary_data)
        records = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=summary_crc).write(records)
        self._write(records.end())
        self._write(MCAP0_MAGIC)
        self._stream.close()
        self._finished = True
        self._unlock()

    def finish_after_error(self, name: str,
                           record: Callable[[int], Mapping[str, str]]) -> int:
        """Finish a log whose writing failed (full disk, file-size limit); the samples it keeps.

        The file is cut back to the last record that reached the operating system, a metadata
        record ``name`` is added with ``record(samples kept)`` and the summary is written; when
        that does not fit either, the latest chunk is dropped and it is tried again, down to
        the header. Raises the last OSError if not even the header's records fit.
        """
        error: OSError | None = None
        for checkpoint in list(reversed(self._checkpoints)):
            try:
                self._roll_back(checkpoint)
                self.add_metadata(name, record(self.samples_in_chunks))
                self.finish()
                return self.samples_in_chunks
            except OSError as exc:
                error = exc
        if error is None:
            raise RuntimeError("finish_after_error before start")
        self._unlock()
        raise error

    def _unlock(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def _flushed(self) -> None:
        self._stream.flush()
        self._checkpoints.append(_Checkpoint(
            self._offset, self._crc, len(self._chunk_indexes), len(self._metadata_indexes),
            len(self._attachment_indexes), tuple(self._rows_in_chunks), self._time_range,
            len(self._groups)))

    def _roll_back(self, checkpoint: _Checkpoint) -> None:
        """Cut the file back to a checkpoint; the rows after it are dropped."""
        try:
            self._stream.close()  # flushes what it can; the file is cut back below anyway
        except OSError:
            pass
        self._stream = open(self.path, "r+b")
        self._stream.truncate(checkpoint.offset)
        self._stream.seek(checkpoint.offset)
        self._offset, self._crc = checkpoint.offset, checkpoint.crc
        del self._chunk_indexes[checkpoint.chunks:]
        del self._metadata_indexes[checkpoint.metadata:]
        del self._attachment_indexes[checkpoint.attachments:]
        for group in self._groups[checkpoint.groups:]:
            self._series.pop(group.topics[0].name, None)
        del self._groups[checkpoint.groups:]
        n_channels = len(self.all_topics)
        del self._schemas[n_channels:]
        del self._channels[n_channels:]
        self._rows_in_chunks = list(checkpoint.rows)
        self._time_range = checkpoint.time_range
        for group, rows in zip(self._groups, checkpoint.rows):
            group.rows = rows
        self._chunk = _OpenChunk()
        del self._checkpoints[self._checkpoints.index(checkpoint) + 1:]

    def __enter__(self) -> "RideLogWriter":
        self.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self.finish()

    @property
    def started(self) -> bool:
        """Whether :meth:`start` opened the file."""
        return self._stream is not None

    @property
    def finished(self) -> bool:
        """Whether :meth:`finish` completed."""
        return self._finished

    @property
    def samples_written(self) -> int:
        """Samples handed to :meth:`write_samples` so far."""
        return self._samples.rows if self._samples is not None else 0

    @property
    def samples_in_chunks(self) -> int:
        """Samples in closed chunks: what a reader finds in the file."""
        return self._rows_in_chunks[0] if self._samples is not None else 0

    # -- internals ---------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        self._crc = zlib.crc32(data, self._crc)

    def _flush_chunk(self) -> None:
        chunk = self._chunk
        if not chunk.parts:
            return
        data = b"".join(p.data for p in chunk.parts)
        first = int(min(int(p.times[0]) for p in chunk.parts))
        last = int(max(int(p.times[-1]) for p in chunk.parts))
        compressed = self._compressor.compress(data)
        records = RecordBuilder()
        Chunk(compression="zstd", data=compressed, message_start_time=first,
              message_end_time=last, uncompressed_crc=zlib.crc32(data),
              uncompressed_size=len(data)).write(records)
        chunk_start = self._offset
        chunk_length = records.count
        self._write(records.end())

        # Message indexes: row i of a part starts at the part's offset + i * itemsize in the
        # uncompressed data; each channel's entries in the order written (log-time order).
        entries: dict[int, list[np.ndarray]] = {}
        position = 0
        for part in chunk.parts:
            itemsize = part.group.dtype.itemsize
            starts = np.uint64(position) + np.arange(len(part.times), dtype=np.uint64) * np.uint64(
                itemsize)
            for channel, offset in zip(part.group.channels, part.group.record_offsets):
                e = np.empty((len(part.times), 2), dtype="<u8")
                e[:, 0] = part.times
                e[:, 1] = starts + np.uint64(offset)
                entries.setdefault(channel, []).append(e)
            position += len(part.data)
        index_offsets = {}
        index_start = self._offset
        index_bytes = []
        position = index_start
        for channel in sorted(entries):
            body = np.concatenate(entries[channel]).tobytes()
            head = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(body), channel,
                                            len(body))
            index_offsets[channel] = position
            index_bytes += [head, body]
            position += len(head) + len(body)
        self._write(b"".join(index_bytes))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=first, message_end_time=last,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=index_offsets, message_index_length=position - index_start,
            compression="zstd", compressed_size=len(compressed), uncompressed_size=len(data)))
        for part in chunk.parts:
            self._rows_in_chunks[self._groups.index(part.group)] += len(part.times)
        self._time_range = (first, last) if self._time_range is None else (
            min(first, self._time_range[0]), max(last, self._time_range[1]))
        self._chunk = _OpenChunk()


@contextmanager
def open_log(log: RideLogWriter) -> Iterator[RideLogWriter]:
    """Start ``log`` and finish it whatever happens in the block, with a record of why it ends.

    A write error (full disk, file-size limit) cuts the file back to what reached the disk and
    raises :class:`~railride.errors.RunError` saying what it kept; an interrupt raises
    :class:`~railride.errors.Interrupted` saying the same; any other exception propagates. In
    each case the log is finished and indexed, with a "railride.stop" metadata record giving
    the reason and the samples kept.
    """
    log.start()
    try:
        yield log
    except BaseException as exc:
        if isinstance(exc, OSError) and is_write_error(exc):
            reason = f"cannot write {log.path}: {exc.strerror or exc}"
            kept = log.finish_after_error("railride.stop", lambda n: {
                "reason": reason, "samples": str(n)})
            raise RunError(f"{reason}; the log is finished with the first {kept} samples") from exc
        if log.finished:
            raise
        reason = (str(exc) or "interrupted" if isinstance(exc, KeyboardInterrupt)
                  else f"{type(exc).__name__}: {exc}")
        log.add_metadata("railride.stop", {"reason": reason, "samples": str(log.samples_written)})
        log.finish()
        if isinstance(exc, KeyboardInterrupt):
            raise Interrupted(f"{reason}; {log.path} is finished with the first "
                              f"{log.samples_written} samples") from exc
        raise
    log.finish()
