"""Copy the channels, metadata and attachments of a railride log into another log, streaming.

``railride wz --annotate`` copies its input this way, so that an annotated log holds the run's
own topics next to the indices.  Every topic in railride's layout (ROS 2 CDR messages of float64
fields, as :class:`~railride.log.writer.RideLogWriter` writes them: every log railride makes) is
copied through the writer, block by block as :class:`~railride.log.reader.LogReader` reads it,
with its schema, channel metadata, log times and values, so each message is byte for byte the
input's (the publish time is the log time and the sequence the message's index in its topic,
as railride writes them).  A topic of any other layout (a foreign JSON or protobuf log) cannot
go through that writer; it is left out and named (:func:`copyable` tells beforehand, from the
summary).  Memory is bounded by one chunk of the input.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Callable

from mcap.records import Channel, Schema
from mcap.well_known import MessageEncoding, SchemaEncoding

from railride.log.reader import LogReader
from railride.log.writer import LogField, LogTopic, RideLogWriter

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


def copy_log(source: str | Path, writer: RideLogWriter, *,
             skip_topic: Callable[[str], bool] = lambda topic: False,
             skip_metadata: Callable[[str], bool] = lambda name: False) -> list[str]:
    """Copy every topic of ``source`` (but those ``skip_topic`` names), then its metadata records
    (but those ``skip_metadata`` names) and attachments, into the started ``writer``; returns
    the topics left out because they are not in railride's layout."""
    reader = LogReader(source)
    keys: dict[str, str | None] = {}
    foreign: list[str] = []
    for topic, t_ns, x in reader.iter_blocks():
        if topic not in keys:
            declared = None if skip_topic(topic) else _railride_topic(reader, topic)
            if declared is None and not skip_topic(topic):
                foreign.append(topic)
            keys[topic] = None if declared is None else writer.add_series(declared)
        if keys[topic] is not None:
            writer.write_series(keys[topic], t_ns.astype("uint64"), x.T)
    for name, record in reader.metadata.items():
        if not skip_metadata(name):
            writer.add_metadata(name, record)
    for name, data in reader.attachments.items():
        writer.add_attachment(name, reader.media_types.get(name, "application/octet-stream"),
                              data)
    return foreign
