"""Copy the channels, metadata and attachments of railride logs into another log, streaming.

``railride wz --annotate`` copies its input this way, so that an annotated log holds the run's
own topics next to the indices; ``railride merge-logs`` copies several runs' logs into one, each
under a name of its own (:class:`Source`).  Every topic in railride's layout (ROS 2 CDR messages
of float64 fields, as :class:`~railride.log.writer.RideLogWriter` writes them: every log railride
makes) is copied through the writer, block by block as :class:`~railride.log.reader.LogReader`
reads it, with its schema, channel metadata, log times and values, so each message is byte for
byte the input's (the publish time is the log time and the sequence the message's index in its
topic, as railride writes them).  A topic of any other layout (a foreign JSON or protobuf log)
cannot go through that writer; it is left out and named (:func:`copyable` tells beforehand,
from the summary).

Several sources are read in step, chunk by chunk, and written in time blocks of
:data:`BLOCK_NS`, every source's topics together, so that the output's chunks follow log time
across the sources (an app playing the file reads each stretch of time from a few chunks).
Memory is bounded by the chunks a source is read ahead of the block being written: up to the
first chunk that starts after the block, about two chunks of each source when its chunks start
in time order, as railride writes them (a chunk holds about 1 MiB of messages).  A file whose
chunks do not start in time order is copied as well, its messages in the order they are read
(each topic's in time order, as in the file).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from mcap.records import Channel, Schema
from mcap.well_known import MessageEncoding, SchemaEncoding

from railride.log.reader import LogReader
from railride.log.writer import LogField, LogTopic, RideLogWriter

#: with several sources, messages are written in blocks of this much log time [ns]
BLOCK_NS = 1_000_000_000
_FIELD_LINE = re.compile(r"float64 (\S+)  # \[([^\]\n]*)\]\n")


def _declared(channel: Channel, schema: Schema | None) -> LogTopic | None:
    """The channel's topic as railride's writer declares it, if it is in that layout."""
    if (schema is None or schema.encoding != SchemaEncoding.ROS2
            or channel.message_encoding != MessageEncoding.CDR):
        return None
    text = bytes(schema.data).decode("utf-8", "replace")
    fields = tuple(LogField(name, name, unit) for name, unit in _FIELD_LINE.findall(text))
    notes = tuple((k, v) for k, v in channel.metadata.items() if not k.startswith("unit."))
    out = LogTopic(channel.topic, schema.name, fields, notes)
    if not fields or out.schema_text != text or out.channel_metadata != dict(channel.metadata):
        return None
    return out


def _railride_topic(reader: LogReader, topic: str) -> LogTopic | None:
    """The topic as railride's writer would declare it, if its channel is in that layout and
    the reader reads its fields in their order."""
    found = reader.channel(topic)
    out = None if found is None else _declared(*found)
    if out is None or reader.topic_fields.get(topic) != [f.name for f in out.fields]:
        return None
    return out


def copyable(source: str | Path, topic: str) -> bool:
    """Whether :func:`copy_log` copies ``topic`` of ``source``, by the file's summary (False
    when it has none: a killed log, which is not read to find out)."""
    summary = LogReader(source).summary()
    if summary is None:
        return False
    schemas = {r.id: r for r in summary.schemas_and_channels if isinstance(r, Schema)}
    return any(_declared(r, schemas.get(r.schema_id)) is not None
               for r in summary.schemas_and_channels
               if isinstance(r, Channel) and r.topic == topic)


def _never(name: str) -> bool:
    return False


@dataclass(frozen=True)
class Source:
    """A log to copy and how.

    ``name``: copy it under this name, its topics under ``/name`` (``/carbody/acceleration``
    becomes ``/name/carbody/acceleration``, message type ``NameCarbodyAcceleration``), its
    metadata records and attachments as ``name/<record>``; None copies the names as they are.
    ``skip_topic`` and ``skip_metadata`` name (by the source's names) the topics and metadata
    records left out.
    """

    path: Path
    name: str | None = None
    skip_topic: Callable[[str], bool] = _never
    skip_metadata: Callable[[str], bool] = _never

    def topic(self, declared: LogTopic) -> LogTopic:
        """The output topic of a topic of the source."""
        if self.name is None:
            return declared
        words = re.split(r"[^A-Za-z0-9]+", f"{self.name}/{declared.name}")
        return LogTopic(f"/{self.name}{declared.name}",
                        "railride_msgs/msg/" + "".join(w[:1].upper() + w[1:] for w in words if w),
                        declared.fields, declared.notes)

    def record(self, name: str) -> str:
        """The output name of a metadata record or an attachment of the source."""
        return name if self.name is None else f"{self.name}/{name}"


@dataclass
class Copied:
    """What was copied of one source: its reader (with its :attr:`~LogReader.recovery`), the
    messages written per output topic, the first and last log time read per topic of the
    source [ns], and the topics left out because they are not in railride's layout."""

    reader: LogReader
    counts: dict[str, int] = field(default_factory=dict)
    spans: dict[str, tuple[int, int]] = field(default_factory=dict)
    foreign: list[str] = field(default_factory=list)


class _Stream:
    """One source read chunk by chunk, the blocks read but not yet written in ``pending``:
    [output topic, log times uint64 [ns], values (n, fields), rows written]."""

    def __init__(self, source: Source, writer: RideLogWriter):
        self.source = source
        self.writer = writer
        self.copied = Copied(LogReader(source.path))
        self._chunks = self.copied.reader.iter_chunks()
        self._keys: dict[str, str | None] = {}
        self.pending: list[list] = []
        self._last_start: int | None = None  # of the last chunk read [ns]; None: none read

    def _key(self, topic: str) -> str | None:
        if topic not in self._keys:
            skip = self.source.skip_topic(topic)
            declared = None if skip else _railride_topic(self.copied.reader, topic)
            if declared is None and not skip:
                self.copied.foreign.append(topic)
            self._keys[topic] = (None if declared is None
                                 else self.writer.add_series(self.source.topic(declared)))
            if declared is not None:
                self.copied.counts[self._keys[topic]] = 0
        return self._keys[topic]

    def _read(self) -> bool:
        """Read the next chunk, its blocks to be copied into ``pending``; False at the end."""
        blocks = next(self._chunks, None)
        if blocks is None:
            return False
        for topic, (t_ns, x) in blocks.items():
            first, _ = self.copied.spans.get(topic, (int(t_ns[0]), 0))
            self.copied.spans[topic] = (first, int(t_ns[-1]))
            key = self._key(topic)
            if key is not None:
                self.pending.append([key, t_ns.astype(np.uint64), x.T, 0])
        self._last_start = min(int(t[0]) for t, _ in blocks.values())
        return True

    def next_time(self) -> int | None:
        """The log time of the first message not yet written [ns], None at the end."""
        while not self.pending and self._read():
            pass
        return min((int(t[done]) for _, t, _, done in self.pending), default=None)

    def write_before(self, end_ns: int) -> None:
        """Write every message before ``end_ns`` of the chunks up to the first that starts
        there or later (the file's chunks start in time order: then all such messages)."""
        while (self._last_start is None or self._last_start < end_ns) and self._read():
            pass
        for part in self.pending:
            key, t, x, done = part
            cut = int(np.searchsorted(t, end_ns, side="left"))
            if cut > done:
                self.writer.write_series(key, t[done:cut], x[done:cut])
                self.copied.counts[key] += cut - done
                part[3] = cut
        self.pending = [part for part in self.pending if part[3] < len(part[1])]

    def finish(self) -> None:
        """Copy the metadata records and the attachments (read on the way)."""
        reader, source = self.copied.reader, self.source
        for name, record in reader.metadata.items():
            if not source.skip_metadata(name):
                self.writer.add_metadata(source.record(name), record)
        for name, data in reader.attachments.items():
            self.writer.add_attachment(source.record(name),
                                       reader.media_types.get(name, "application/octet-stream"),
                                       data)


def copy_logs(sources: Sequence[Source], writer: RideLogWriter) -> list[Copied]:
    """Copy every topic of each source (but those it leaves out) into the started ``writer``,
    the sources read in step and written in blocks of :data:`BLOCK_NS` of log time, then each
    source's metadata records and attachments; what was copied of each."""
    streams = [_Stream(source, writer) for source in sources]
    while True:
        times = [t for t in (s.next_time() for s in streams) if t is not None]
        if not times:
            break
        end = min(times) + BLOCK_NS
        for stream in streams:
            stream.write_before(end)
    for stream in streams:
        stream.finish()
    return [s.copied for s in streams]


def copy_log(source: str | Path, writer: RideLogWriter, *,
             skip_topic: Callable[[str], bool] = _never,
             skip_metadata: Callable[[str], bool] = _never) -> list[str]:
    """Copy every topic of ``source`` (but those ``skip_topic`` names), then its metadata records
    (but those ``skip_metadata`` names) and attachments, into the started ``writer``; returns
    the topics left out because they are not in railride's layout."""
    (copied,) = copy_logs([Source(Path(source), None, skip_topic, skip_metadata)], writer)
    return copied.foreign
