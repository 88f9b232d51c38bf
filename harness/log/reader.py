"""The one MCAP reader: numeric signals, metadata and attachments of any MCAP file, ours or foreign.

This module owns getting data out of an MCAP log, with every check and recovery in one place:

* record-level streaming through the file in file order (what mcap's non-seeking reader does with
  ``log_time_order=False``), so memory stays bounded for hour-long logs;
* checks: the framing of every record (each must fill its length exactly), each chunk's
  uncompressed CRC, each attachment's CRC and the data-section CRC of the Data End record;
* recovery: a damaged record is skipped and reading resumes at the next intact record (through
  the record offsets of the summary when it survived, else by scanning for a record that parses
  and is followed by another), so a killed, cut or corrupted log yields every intact chunk, with
  a :class:`Recovery` report of what was read and what was lost;
* message decoding through the mcap support packages' decoder factories (JSON with a small factory
  of ours, protobuf with ``mcap_protobuf``, ROS 2 CDR with ``mcap_ros2``);
* a vectorised fast path: when a chunk is followed by its message indexes, the target messages are
  located from the index and, for fixed-layout payloads (protobuf or CDR messages of fixed-width
  numbers), decoded for the whole chunk at once with numpy.  Everything else goes through the
  decoder factories.
* :class:`LogReader` (any topics, block by block), :class:`SignalReader` (one topic) and
  :func:`read_log` (a whole log into arrays, with its metadata and attachments);
* :class:`UniformSampler` (log time in, uniform samples out: checks the intervals, resamples
  linearly with a report when they are not uniform, and never interpolates across a gap) and
  :class:`RecordBuffer` (re-blocking into fixed-length records with carry-over), the block-wise
  accumulation used by the post-processors.

The mcap library's own readers are correct but decode record by record in Python (about 0.2
million samples/s on per-step messages, and its MessageIndex parser alone costs more than the rest
of this reader), and they stop at the first damaged record; the framing here uses its record
classes for everything except Chunk payloads and message indexes.
"""

from __future__ import annotations

import gc
import io
import json
import struct
import zlib
from contextlib import contextmanager
from dataclasses import dataclass
from operator import attrgetter, itemgetter
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.decoder import DecoderFactory
from mcap.exceptions import McapError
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
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from railride.errors import UserError
from railride.log.writer import log_times_ns

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
#: bytes from a Message record's start to its payload: opcode, length, channel id, sequence,
#: log time, publish time
_MESSAGE_PAYLOAD_OFFSET = 1 + 8 + 2 + 4 + 8 + 8
_MESSAGE_FIXED_FIELDS = 2 + 4 + 8 + 8


class JsonDecoderFactory(DecoderFactory):
    """mcap decoder factory for ``message_encoding == "json"`` (any schema, or none)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None):
        return json.loads if message_encoding == "json" else None


def decoder_factories() -> tuple[DecoderFactory, ...]:
    """Fresh decoder factories for one file (the support packages cache decoders by schema id,
    which is only unique within a file)."""
    return (JsonDecoderFactory(), ProtobufDecoderFactory(), Ros2DecoderFactory())


# ----------------------------------------------------------------------------- numeric fields

def _numeric_leaves(obj: Any, prefix: str = "") -> Iterator[tuple[str, Callable[[Any], Any]]]:
    """(dotted path, getter) for every numeric leaf of a decoded message.

    Dicts (JSON), protobuf messages (all fields of the descriptor, so zero-valued proto3 fields
    are not missed) and ROS 2 messages (``__slots__``) are walked; lists are walked by index.
    Booleans are not numbers here.
    """
    if isinstance(obj, bool):
        return
    if isinstance(obj, (int, float)):
        yield prefix.rstrip("."), lambda o: o
        return
    if isinstance(obj, dict):
        items = [(k, itemgetter(k)) for k in obj]
    elif hasattr(obj, "DESCRIPTOR") and hasattr(obj.DESCRIPTOR, "fields"):
        items = [(f.name, attrgetter(f.name)) for f in obj.DESCRIPTOR.fields]
    elif hasattr(obj, "__slots__"):
        items = [(k, attrgetter(k)) for k in obj.__slots__]
    elif isinstance(obj, (list, tuple)) or (hasattr(obj, "__len__") and hasattr(obj, "__getitem__")
                                             and not isinstance(obj, (str, bytes))):
        items = [(str(i), itemgetter(i)) for i in range(len(obj))]
    else:
        return
    for name, getter in items:
        value = getter(obj)
        if _is_number(value):  # a leaf: the getter itself (operator's, in C), not a chain
            yield f"{prefix}{name}.".rstrip("."), getter
            continue
        for sub_path, sub_getter in _numeric_leaves(value, f"{prefix}{name}."):
            yield sub_path, (lambda g, s: lambda o: s(g(o)))(getter, sub_getter)


def _is_number(obj: Any) -> bool:
    return isinstance(obj, (int, float)) and not isinstance(obj, bool)


@contextmanager
def _collector_paused():
    """Pause Python's cyclic garbage collector (reference counting goes on) [-]."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


# ----------------------------------------------------------------------------- fixed layouts

@dataclass(frozen=True)
class FixedLayout:
    """Byte layout of a payload whose numeric fields sit at fixed offsets.

    ``constant`` lists (offset, byte) pairs every payload must show (protobuf tags, the CDR
    encapsulation header); a payload of ``size`` bytes that shows them decodes as
    ``values[i] = payload[offsets[i]:offsets[i] + itemsize].view(dtypes[i])``.
    """

    size: int
    names: tuple[str, ...]
    offsets: tuple[int, ...]
    dtypes: tuple[str, ...]
    constant: tuple[tuple[int, int], ...]

    def decode(self, payloads_u8: np.ndarray) -> np.ndarray | None:
        """(n_fields, n) float64 from an (n, size) uint8 matrix; None if a constant byte differs."""
        for offset, byte in self.constant:
            if not np.all(payloads_u8[:, offset] == byte):
                return None
        out = np.empty((len(self.names), payloads_u8.shape[0]))
        for i, (offset, dtype) in enumerate(zip(self.offsets, self.dtypes)):
            width = np.dtype(dtype).itemsize
            # a (n, 1) view of the field in place (rows may be strided and unaligned): one copy
            out[i] = payloads_u8[:, offset:offset + width].view(dtype)[:, 0]
        return out


_PROTO_FIXED = {1: ("<f8", 1), 2: ("<f4", 5), 6: ("<u8", 1), 7: ("<u4", 5),
                15: ("<i4", 5), 16: ("<i8", 1)}


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte, value = value & 0x7F, value >> 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def protobuf_layout(message_class) -> FixedLayout | None:
    """Fixed layout of a protobuf message made only of singular fixed-width numbers, all present.

    Fields serialise as tag + value in field-number order; a proto3 field equal to zero is omitted
    and such a payload simply fails the size test and takes the general path.
    """
    fields = sorted(message_class.DESCRIPTOR.fields, key=lambda f: f.number)
    if not fields or any(f.is_repeated or f.type not in _PROTO_FIXED for f in fields):
        return None
    offset, names, offsets, dtypes, constant = 0, [], [], [], []
    for f in fields:
        dtype, wire = _PROTO_FIXED[f.type]
        tag = _varint(f.number << 3 | wire)
        constant.extend((offset + i, b) for i, b in enumerate(tag))
        offset += len(tag)
        names.append(f.name)
        offsets.append(offset)
        dtypes.append(dtype)
        offset += np.dtype(dtype).itemsize
    return FixedLayout(offset, tuple(names), tuple(offsets), tuple(dtypes), tuple(constant))


_ROS2_PRIMITIVES = {"float64": "<f8", "float32": "<f4", "int8": "<i1", "uint8": "<u1",
                    "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4",
                    "int64": "<i8", "uint64": "<u8", "byte": "<u1", "char": "<u1"}


def _ros2_definitions(schema_name: str, text: str) -> dict[str, list[tuple[str, str]]]:
    """Message definitions of a ros2msg schema: type name -> [(field type, field name)]."""
    sections = text.split("\n" + "=" * 80 + "\n")
    defs = {}
    for i, section in enumerate(sections):
        lines = section.splitlines()
        name = schema_name
        if i:
            header = next((ln for ln in lines if ln.startswith("MSG: ")), None)
            if header is None:
                continue
            name = header[5:].strip()
        fields = []
        for line in lines:
            body = line.split("#", 1)[0].strip()
            if not body or body.startswith("MSG: "):
                continue
            parts = body.split()
            if len(parts) < 2 or "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
                continue  # constants carry no payload bytes
            fields.append((parts[0], parts[1]))
        defs[name] = fields
    return defs


def _resolve_ros2_type(type_name: str, owner: str, defs) -> str | None:
    for candidate in (type_name, type_name.replace("/msg/", "/"),
                      f"{owner.split('/')[0]}/{type_name}" if "/" not in type_name else type_name):
        for key in (candidate, candidate.replace("/", "/msg/", 1)):
            if key in defs:
                return key
    return None


def ros2_layout(schema_name: str, schema_text: str) -> FixedLayout | None:
    """Fixed layout of a little-endian CDR message made only of fixed-size numbers.

    Nested messages of fixed-size numbers are flattened with dotted names; strings, sequences and
    arrays make the layout variable (None).  CDR aligns each primitive to its size, counted from
    the end of the 4-byte encapsulation header, which must read 00 01 (CDR, little endian).
    """
    defs = _ros2_definitions(schema_name, schema_text)
    names, offsets, dtypes = [], [], []
    position = 0

    def walk(type_name: str, prefix: str, depth: int) -> bool:
        nonlocal position
        if depth > 16 or type_name not in defs:
            return False
        for ftype, fname in defs[type_name]:
            if "[" in ftype or ftype.split("<")[0] in ("string", "wstring", "bool"):
                return False
            if ftype in _ROS2_PRIMITIVES:
                dtype = _ROS2_PRIMITIVES[ftype]
                width = np.dtype(dtype).itemsize
                position = (position + width - 1) // width * width
                names.append(prefix + fname)
                offsets.append(4 + position)
                dtypes.append(dtype)
                position += width
                continue
            nested = _resolve_ros2_type(ftype, type_name, defs)
            if nested is None or not walk(nested, f"{prefix}{fname}.", depth + 1):
                return False
        return True

    if not walk(schema_name, "", 0) or not names:
        return None
    return FixedLayout(4 + position, tuple(names), tuple(offsets), tuple(dtypes), ((0, 0), (1, 1)))


class ChannelDecoder:
    """Turns one channel's payloads into float64 rows of the selected numeric fields."""

    def __init__(self, channel: Channel, schema: Schema | None, factories):
        self.channel = channel
        self.decode_one = None
        for factory in factories:
            try:
                self.decode_one = factory.decoder_for(channel.message_encoding, schema)
            except (McapError, ValueError, TypeError) as exc:
                raise UserError(f"schema of topic {channel.topic} cannot be parsed for "
                                f"{channel.message_encoding} messages: {exc}") from None
            if self.decode_one is not None:
                break
        if self.decode_one is None:
            raise UserError(f"topic {channel.topic} uses message encoding "
                            f"{channel.message_encoding!r}; supported: json, protobuf, "
                            f"cdr (ros2msg schema)")
        self.layout: FixedLayout | None = None
        if channel.message_encoding == "protobuf":
            self._sample_for_layout = True
        elif channel.message_encoding == "cdr" and schema is not None:
            self.layout = ros2_layout(schema.name, schema.data.decode(errors="replace"))
            self._sample_for_layout = False
        else:
            self._sample_for_layout = False
        self.fields: list[str] | None = None
        self._getters: list[Callable[[Any], Any]] = []

    def select(self, sample_payload: bytes, wanted: list[str] | None) -> list[str]:
        """Fix the fields from a first payload: all numeric leaves, or ``wanted`` (checked)."""
        try:
            sample = self.decode_one(bytes(sample_payload))
        except Exception as exc:  # noqa: BLE001 - any decoder failure is a malformed message
            raise UserError(f"first message on {self.channel.topic} cannot be decoded as "
                            f"{self.channel.message_encoding}: {exc}") from None
        leaves = dict(_numeric_leaves(sample))
        if not leaves:
            raise UserError(f"topic {self.channel.topic} has no numeric fields")
        if wanted:
            missing = [w for w in wanted if w not in leaves]
            if missing:
                raise UserError(f"field {missing[0]!r} not found on topic {self.channel.topic}; "
                                f"numeric fields: {', '.join(leaves)}")
            names = list(wanted)
        else:
            names = list(leaves)
        self.fields = names
        self._getters = [leaves[n] for n in names]
        if self._sample_for_layout:
            self.layout = protobuf_layout(type(sample))
        if self.layout is not None and not set(names) <= set(self.layout.names):
            self.layout = None
        if self.layout is not None:
            index = {n: i for i, n in enumerate(self.layout.names)}
            keep = [index[n] for n in names]
            self.layout = FixedLayout(self.layout.size, tuple(names),
                                      tuple(self.layout.offsets[i] for i in keep),
                                      tuple(self.layout.dtypes[i] for i in keep),
                                      self.layout.constant)
        return names

    def decode_payloads(self, payloads: list) -> np.ndarray:
        """(n_fields, n) float64 from a list of payloads (bytes-like), general path."""
        if self.channel.message_encoding == "json":
            try:
                objects = json.loads(b"[" + b",".join(payloads) + b"]")
            except ValueError as exc:
                raise UserError(f"a message on {self.channel.topic} is not valid JSON: "
                                f"{exc}") from None
        else:
            try:
                objects = [self.decode_one(bytes(p)) for p in payloads]
            except Exception as exc:  # noqa: BLE001 - any decoder failure is a malformed message
                raise UserError(f"a message on {self.channel.topic} cannot be decoded as "
                                f"{self.channel.message_encoding}: {exc}") from None
        try:
            return np.array([list(map(g, objects)) for g in self._getters], dtype=float)
        except OverflowError as exc:
            raise UserError(f"a message on {self.channel.topic} holds a number beyond the range "
                            f"of a float64 (about +-1.8e308) ({exc})") from None
        except (KeyError, IndexError, AttributeError, TypeError, ValueError) as exc:
            raise UserError(f"a message on {self.channel.topic} lacks a numeric field "
                            f"({exc}); fields must be present in every message") from None

    def decode_matrix(self, payloads_u8: np.ndarray) -> np.ndarray | None:
        """(n_fields, n) float64 from an (n, L) uint8 matrix by the fixed layout, or None."""
        if self.layout is None or payloads_u8.shape[1] != self.layout.size:
            return None
        return self.layout.decode(payloads_u8)


# ----------------------------------------------------------------------------- damage report

@dataclass
class Recovery:
    """What a read covered: complete, or how much of a damaged file was recovered.

    ``bytes_read`` counts the bytes of intact records, ``bytes_skipped`` those of damaged ones
    passed over on the way to the next intact record; ``chunks_expected`` is the chunk count of
    the file's summary when that survived.
    """

    file_bytes: int = 0
    bytes_read: int = 0
    bytes_skipped: int = 0
    chunks: int = 0
    chunks_expected: int | None = None
    damaged_regions: int = 0
    messages: int = 0
    complete: bool = False
    damage: str | None = None

    def damaged(self, reason: str) -> None:
        """Record one damaged region; the first one's reason is kept [-]."""
        self.damaged_regions += 1
        if self.damage is None:
            self.damage = reason

    def summary(self, topic: str, duration_s: float) -> str:
        """One line for the user about a damaged file [-]."""
        pct = 100.0 * self.bytes_read / self.file_bytes if self.file_bytes else 0.0
        regions = (f"; {self.damaged_regions} damaged regions, {self.bytes_skipped} bytes "
                   f"skipped" if self.damaged_regions > 1 or self.bytes_skipped else "")
        chunks = (f"{self.chunks} of {self.chunks_expected}" if self.chunks_expected is not None
                  else f"{self.chunks}")
        return (f"log is damaged ({self.damage}{regions}); recovered {chunks} complete chunks, "
                f"{self.bytes_read} of {self.file_bytes} bytes ({pct:.1f} %), {self.messages} "
                f"messages on {topic} ({duration_s:.3f} s); indices are from the recovered part")

    def refusal(self, path, spans: Mapping[str, tuple[int, int]]) -> str:
        """The error for a damaged file that is refused, ``spans`` the first and last log time
        recovered of each topic [ns]."""
        span = max((float(last - first) * 1e-9 for first, last in spans.values()), default=0.0)
        return f"{path}: " + self.summary(", ".join(sorted(spans)) or "no topic", span)


class _Damaged(Exception):
    """Internal: this record cannot be trusted; the reader resynchronises after it."""


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression not in ("zstd", "lz4", ""):
        raise UserError(f"chunk compression {chunk.compression!r} is not supported; "
                        f"supported: zstd, lz4, none")
    try:
        if chunk.compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            data = lz4.frame.decompress(chunk.data)
        else:
            data = chunk.data
    except (zstandard.ZstdError, RuntimeError) as exc:
        raise _Damaged(f"a chunk cannot be decompressed: {exc}") from None
    if len(data) != chunk.uncompressed_size:
        raise _Damaged(f"a chunk decompresses to {len(data)} bytes instead of "
                       f"{chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise _Damaged("a chunk fails its CRC check")
    return data


_RECORD_CLASSES = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
                   Opcode.CHUNK: Chunk, Opcode.METADATA: Metadata, Opcode.ATTACHMENT: Attachment,
                   Opcode.DATA_END: DataEnd, Opcode.FOOTER: Footer,
                   Opcode.CHUNK_INDEX: ChunkIndex, Opcode.METADATA_INDEX: MetadataIndex,
                   Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.STATISTICS: Statistics,
                   Opcode.SUMMARY_OFFSET: SummaryOffset}
_OPCODES = frozenset(int(o) for o in Opcode)
#: records the reader resynchronises on after damage: self-checking, or in the data section
_RESYNC_OPCODES = np.array([Opcode.CHUNK, Opcode.METADATA, Opcode.ATTACHMENT, Opcode.DATA_END,
                            Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE], np.uint8)
_RESYNC_WINDOW = 1 << 20


def _parse_record(opcode: int, body: bytes):
    """The record of a body, checked to fill it exactly; raises _Damaged if it does not parse.

    A Message Index stays raw (the reader decodes its entries with numpy); the fields of an
    Attachment are checked against its CRC.
    """
    if opcode == Opcode.MESSAGE_INDEX:
        if len(body) < 6 or int.from_bytes(body[2:6], "little") != len(body) - 6 \
                or (len(body) - 6) % 16:
            raise _Damaged("a message index is malformed")
        return None
    stream = ReadDataStream(io.BytesIO(body))
    try:
        if opcode == Opcode.MESSAGE:
            record = Message.read(stream, len(body))
            if len(body) < _MESSAGE_FIXED_FIELDS:
                raise _Damaged("a message record is too short")
            return record
        cls = _RECORD_CLASSES.get(opcode)
        if cls is None:
            return None  # an opcode of a later MCAP version: skipped, as the spec says
        record = cls.read(stream)
    except (McapError, struct.error, UnicodeDecodeError, ValueError, EOFError) as exc:
        raise _Damaged(f"a {Opcode(opcode).name.lower()} record cannot be parsed: "
                       f"{exc or type(exc).__name__}") from None
    if stream.count != len(body):
        raise _Damaged(f"a {Opcode(opcode).name.lower()} record does not fill its length")
    if opcode == Opcode.CHUNK and len(record.data) + 40 + len(record.compression.encode()) \
            != len(body):
        raise _Damaged("a chunk record does not fill its length")
    if opcode == Opcode.ATTACHMENT:
        stored = int.from_bytes(body[-4:], "little")
        if stored and zlib.crc32(body[:-4]) != stored:
            raise _Damaged("an attachment fails its CRC check")
    return record


def _spacing(offsets: np.ndarray) -> int | None:
    """The common interval of sorted record offsets, None unless they are evenly spaced (per-step
    logs interleave topics in a fixed order, so each channel's messages are) [bytes]."""
    if offsets.size < 2:
        return None
    stride = int(offsets[1] - offsets[0])
    return stride if np.all(np.diff(offsets) == stride) else None


def _gather(buf: np.ndarray, offsets: np.ndarray, at: int, width: int,
            stride: int | None) -> np.ndarray:
    """(n, width) bytes from ``at`` bytes into each record at ``offsets``: a strided view of
    ``buf`` when the records are ``stride`` apart (:func:`_spacing`), else a copy."""
    if stride is not None and stride >= width:
        return np.lib.stride_tricks.as_strided(buf[int(offsets[0]) + at:],
                                               shape=(offsets.size, width),
                                               strides=(stride, 1), writeable=False)
    return buf[(offsets + at)[:, None] + np.arange(width)]


def _u64_at(buf: np.ndarray, offsets: np.ndarray, at: int, stride: int | None) -> np.ndarray:
    """The little-endian u64 at ``at`` bytes into each record, a view where it can be."""
    return _gather(buf, offsets, at, 8, stride).view("<u8")[:, 0]


@dataclass(frozen=True)
class LogSummary:
    """What an intact summary section says about a file, before it is read."""

    #: offsets of the chunks, metadata, attachments and the Data End record [bytes]
    record_offsets: tuple[int, ...]
    chunk_count: int
    #: messages per topic [-]
    topic_messages: dict[str, int]
    #: log times of the first and the last message [ns]
    message_start_ns: int
    message_end_ns: int
    #: the schemas and channels, also those whose own records were in a damaged chunk
    schemas_and_channels: tuple = ()


def _read_summary(stream, file_bytes: int) -> LogSummary | None:
    """The summary section, if the file ends with an intact footer and summary; else None."""
    footer_size = 9 + 20
    if file_bytes < 2 * len(MCAP_MAGIC) + footer_size:
        return None
    stream.seek(file_bytes - len(MCAP_MAGIC) - footer_size)
    tail = stream.read(footer_size + len(MCAP_MAGIC))
    if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or tail[0] != Opcode.FOOTER:
        return None
    summary_start, summary_offset_start, summary_crc = struct.unpack_from("<QQI", tail, 9)
    footer_start = file_bytes - len(MCAP_MAGIC) - footer_size
    if not 0 < summary_start <= footer_start:
        return None
    stream.seek(summary_start)
    data = stream.read(footer_start - summary_start)
    if summary_crc and zlib.crc32(tail[:9 + 16], zlib.crc32(data)) != summary_crc:
        return None
    offsets, statistics, topics, known, pos = [], None, {}, [], 0
    try:
        while pos + 9 <= len(data):
            opcode, length = _RECORD_HEADER.unpack_from(data, pos)
            record = _parse_record(opcode, data[pos + 9:pos + 9 + length])
            if isinstance(record, ChunkIndex):
                offsets.append(record.chunk_start_offset)
            elif isinstance(record, (MetadataIndex, AttachmentIndex)):
                offsets.append(record.offset)
            elif isinstance(record, Statistics):
                statistics = record
            elif isinstance(record, Channel):
                topics[record.id] = record.topic
                known.append(record)
            elif isinstance(record, Schema):
                known.append(record)
            pos += 9 + length
    except _Damaged:
        return None
    if statistics is None:
        return None
    messages: dict[str, int] = {}
    for channel_id, count in statistics.channel_message_counts.items():
        if channel_id in topics:
            messages[topics[channel_id]] = messages.get(topics[channel_id], 0) + count
    # the Data End record sits just before the summary (13 bytes: opcode, length, CRC)
    offsets.append(summary_start - 13)
    return LogSummary(tuple(sorted(set(offsets))), statistics.chunk_count, messages,
                      statistics.message_start_time, statistics.message_end_time,
                      tuple(sorted(known, key=lambda r: not isinstance(r, Schema))))


# ----------------------------------------------------------------------------- the reader

@dataclass(frozen=True)
class TopicSeries:
    """The messages of one topic as arrays: log times [ns] and one array per field."""

    topic: str
    log_time_ns: np.ndarray
    fields: dict[str, np.ndarray]
    units: dict[str, str]


@dataclass(frozen=True)
class RideLog:
    """An MCAP log read back whole: series per topic, metadata records, attachments.

    ``complete`` is false when the file is damaged or ends early (a writer that was killed);
    ``recovery`` then says how much was read.
    """

    series: dict[str, TopicSeries]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    recovery: "Recovery"

    @property
    def complete(self) -> bool:
        """Whether the whole data section was read, every CRC valid."""
        return self.recovery.complete

    def __getitem__(self, topic: str) -> TopicSeries:
        return self.series[topic]


class LogReader:
    """Streams the numeric fields of topics of an MCAP file, ours or foreign, block by block.

    Parameters
    ----------
    path : str or Path
        The MCAP file [-].
    topics : iterable of str, optional
        Topics to read (default: every topic); every channel of a topic is read [-].
    fields : dict, optional
        Topic -> field paths (dotted for nested fields) to read; default every numeric field of
        the topic's first message [-].

    :meth:`iter_blocks` walks the file once, in file order: the framing of every record, the
    chunk CRCs and the data-section CRC are checked. A damaged record (a failed CRC, a record
    that does not parse, a length that runs past the end) is skipped and the reader
    resynchronises on the next intact record, through the summary's record offsets when the
    summary survived, else by scanning for the next record that parses and is followed by
    another; so every intact chunk is read, also after a damaged one. After the walk,
    :attr:`recovery` says whether the file was complete, :attr:`metadata` and
    :attr:`attachments` hold its Metadata and Attachment records and :attr:`units` the unit of
    each field (the channel metadata ``unit.<field>``, as railride writes it).
    """

    _TOP_LEVEL_BATCH = 8192

    def __init__(self, path, topics: Iterable[str] | None = None,
                 fields: Mapping[str, list[str] | None] | None = None):
        self.path = Path(path)
        self.wanted_topics = None if topics is None else set(topics)
        self._wanted_fields = {k: (list(v) if v else None) for k, v in (fields or {}).items()}
        self.topic_fields: dict[str, list[str]] = {}
        self.units: dict[str, dict[str, str]] = {}
        self.recovery = Recovery()
        self.topics: set[str] = set()
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        #: media type of each attachment
        self.media_types: dict[str, str] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._decoders: dict[int, ChannelDecoder] = {}
        self._factories = decoder_factories()
        self._summary: LogSummary | None | bool = False

    def channel(self, topic: str) -> tuple[Channel, Schema | None] | None:
        """The first channel of ``topic`` met so far and its schema, or None."""
        channel = next((c for c in self._channels.values() if c.topic == topic), None)
        return None if channel is None else (channel, self._schemas.get(channel.schema_id))

    def _wanted(self, topic: str) -> bool:
        return self.wanted_topics is None or topic in self.wanted_topics

    # -- channel bookkeeping
    def _add_record(self, record) -> None:
        if isinstance(record, Schema):
            self._schemas[record.id] = record
        elif isinstance(record, Channel):
            self._channels[record.id] = record
            self.topics.add(record.topic)

    def _decoder(self, channel_id: int, sample_payload) -> ChannelDecoder | None:
        dec = self._decoders.get(channel_id)
        if dec is not None:
            return dec
        channel = self._channels.get(channel_id)
        if channel is None or not self._wanted(channel.topic):
            return None
        topic = channel.topic
        dec = ChannelDecoder(channel, self._schemas.get(channel.schema_id), self._factories)
        chosen = self.topic_fields.get(topic)
        names = dec.select(sample_payload, self._wanted_fields.get(topic) if chosen is None
                           else chosen)
        if chosen is None:
            self.topic_fields[topic] = names
            self.units[topic] = {n: channel.metadata.get(f"unit.{n}", "") for n in names}
        self._decoders[channel_id] = dec
        return dec

    # -- block assembly
    @staticmethod
    def _block(times: list[np.ndarray], values: list[np.ndarray]):
        t = times[0] if len(times) == 1 else np.concatenate(times)
        x = values[0] if len(values) == 1 else np.concatenate(values, axis=1)
        if t.size > 1 and np.any(t[1:] < t[:-1]):  # uint64: a diff would wrap
            order = np.argsort(t, kind="stable")
            t, x = t[order], x[:, order]
        return t.astype(np.int64), x

    def _blocks_by_topic(self, parts: dict[str, tuple[list, list]]):
        return {topic: self._block(t, x) for topic, (t, x) in parts.items() if t}

    def _messages_block(self, messages: list[Message]) -> dict:
        """Blocks per topic from Message records (general path)."""
        parts: dict[str, tuple[list, list]] = {}
        by_channel: dict[int, list[Message]] = {}
        for m in messages:
            by_channel.setdefault(m.channel_id, []).append(m)
        for channel_id, msgs in by_channel.items():
            dec = self._decoder(channel_id, msgs[0].data)
            if dec is None:
                continue
            times, values = parts.setdefault(dec.channel.topic, ([], []))
            times.append(np.fromiter((m.log_time for m in msgs), dtype=np.uint64, count=len(msgs)))
            values.append(dec.decode_payloads([m.data for m in msgs]))
        return self._blocks_by_topic(parts)

    def _chunk_block(self, chunk: Chunk, data: bytes, indexes: dict[int, np.ndarray]) -> dict:
        """Blocks per topic from a decompressed chunk, through its message indexes when usable.

        The general path makes a chunk's worth of objects at once (payload views, decoded
        messages), all freed by reference counting as soon as their values are out: the cyclic
        garbage collector is paused meanwhile, which they would otherwise trigger into full
        collections that walk every object of the process (30 ms each, every other chunk of JSON
        messages here).
        """
        with _collector_paused():
            return self._chunk_block_of(chunk, data, indexes)

    def _chunk_block_of(self, chunk: Chunk, data: bytes, indexes: dict[int, np.ndarray]) -> dict:
        buf = np.frombuffer(data, dtype=np.uint8)
        located = self._locate(buf, data, indexes) if indexes else None
        if located is not None:
            try:
                return self._indexed_block(buf, data, located)
            except _Damaged:
                pass  # the chunk is CRC-checked; only its indexes were wrong: walk it
        return self._messages_block([r for r in self._walk_records(chunk)
                                     if isinstance(r, Message)])

    def _locate(self, buf: np.ndarray, data: bytes, indexes: dict[int, np.ndarray]):
        """Check the message indexes against the chunk and read the records they skip.

        Every indexed offset must hold a Message record; when the indexed records account for
        every byte of the chunk nothing else is in it, otherwise the gaps are walked for schemas
        and channels (and the index is unusable if a gap holds a message).  Returns, per channel
        with messages, (sorted offsets, record lengths as u64, spacing of :func:`_spacing`), or
        None when the indexes are unusable.
        """
        located, covered = {}, 0
        for channel_id, offsets in indexes.items():
            if offsets.size > 1 and np.any(offsets[1:] < offsets[:-1]):
                offsets = np.sort(offsets)
            offsets = offsets.astype(np.int64)
            if offsets.size == 0:
                continue
            if offsets[0] < 0 or offsets[-1] + _MESSAGE_PAYLOAD_OFFSET > buf.size:
                return None
            stride = _spacing(offsets)
            opcodes = (buf[int(offsets[0])::stride][:offsets.size] if stride
                       else buf[offsets])
            if not np.all(opcodes == Opcode.MESSAGE):
                return None
            lengths = _u64_at(buf, offsets, 1, stride)  # u64, a view into the chunk
            covered += int(np.sum(lengths)) + 9 * offsets.size
            located[channel_id] = (offsets, lengths, stride)
        if not located:
            return None
        if covered == buf.size:
            return located
        starts = np.concatenate([o for o, _, _ in located.values()])
        ends = np.concatenate([o + 9 + n.astype(np.int64) for o, n, _ in located.values()])
        order = np.argsort(starts, kind="stable")
        starts, ends = starts[order], ends[order]
        if ends[-1] > buf.size or np.any(ends[:-1] > starts[1:]):
            return None
        return located if self._walk_gaps(data, starts, ends) else None

    def _walk_records(self, chunk: Chunk):
        try:
            for record in breakup_chunk(chunk, validate_crc=False):
                self._add_record(record)
                yield record
        except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            # the chunk passed its CRC, so its writer put these bytes there
            raise _Damaged(f"a chunk's records cannot be parsed: {exc}") from None

    def _walk_gaps(self, data: bytes, starts: np.ndarray, ends: np.ndarray) -> bool:
        """Parse the non-message records (schemas, channels) between the indexed messages.

        Returns False if a gap holds a message: the indexes do not cover the chunk.
        """
        gap_starts = np.concatenate(([0], ends))
        gap_ends = np.concatenate((starts, [len(data)]))
        for lo, hi in zip(gap_starts[gap_starts < gap_ends].tolist(),
                          gap_ends[gap_starts < gap_ends].tolist()):
            pos = lo
            while pos + 9 <= hi:
                opcode, length = _RECORD_HEADER.unpack_from(data, pos)
                if opcode == Opcode.MESSAGE:
                    return False
                if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                    try:
                        self._add_record(_parse_record(opcode, data[pos + 9:pos + 9 + length]))
                    except _Damaged:
                        return False
                pos += 9 + length
        return True

    def _indexed_block(self, buf: np.ndarray, data: bytes, located: dict):
        parts: dict[str, tuple[list, list]] = {}
        for channel_id, (offsets, record_lengths, stride) in located.items():
            channel = self._channels.get(channel_id)
            if channel is None or not self._wanted(channel.topic):
                continue
            if not np.all(_gather(buf, offsets, 9, 2, stride).view("<u2")[:, 0] == channel_id):
                raise _Damaged("a message index points at messages of another channel")
            lengths = record_lengths.astype(np.int64) - _MESSAGE_FIXED_FIELDS
            t = _u64_at(buf, offsets, 15, stride)
            start = int(offsets[0]) + _MESSAGE_PAYLOAD_OFFSET
            first = data[start:start + lengths[0]]
            dec = self._decoder(channel_id, first)
            x = None
            if np.all(lengths == lengths[0]):
                x = dec.decode_matrix(_gather(buf, offsets, _MESSAGE_PAYLOAD_OFFSET,
                                              int(lengths[0]), stride))
            if x is None:
                mv = memoryview(data)
                starts = offsets + _MESSAGE_PAYLOAD_OFFSET
                x = dec.decode_payloads([mv[s:s + n] for s, n in zip(starts.tolist(),
                                                                     lengths.tolist())])
            times, values = parts.setdefault(channel.topic, ([], []))
            times.append(t)
            values.append(x)
        return self._blocks_by_topic(parts)

    # -- resynchronisation
    def _plausible(self, stream, pos: int) -> bool:
        """Whether an intact record starts at ``pos`` and another (or the end) follows it."""
        size = self.recovery.file_bytes
        stream.seek(pos)
        header = stream.read(9)
        if len(header) < 9:
            return False
        opcode, length = _RECORD_HEADER.unpack(header)
        if opcode not in _OPCODES or pos + 9 + length > size:
            return False
        if opcode == Opcode.MESSAGE and int.from_bytes(stream.read(2), "little") \
                not in self._channels:
            return False
        stream.seek(pos + 9)
        try:
            _parse_record(opcode, stream.read(length))
        except _Damaged:
            return False
        after = pos + 9 + length
        if after == size:
            return True
        stream.seek(after)
        following = stream.read(9)
        if following[:len(MCAP_MAGIC)] == MCAP_MAGIC[:len(following)] and after + 8 == size:
            return True
        if len(following) < 9:
            return False
        next_opcode, next_length = _RECORD_HEADER.unpack(following)
        return next_opcode in _OPCODES and after + 9 + next_length <= size

    def _resync(self, stream, bad: int, hint: int | None) -> int | None:
        """The offset of the next intact record after the damaged one at ``bad``, or None.

        ``hint`` is where the damaged record's own length says the next one starts.
        """
        if hint is not None and bad < hint < self.recovery.file_bytes \
                and self._plausible(stream, hint):
            return hint
        if self._summary:
            for offset in self._summary.record_offsets:
                if offset > bad and self._plausible(stream, offset):
                    return offset
            return None
        pos, size = bad + 1, self.recovery.file_bytes
        while pos + 9 <= size:
            stream.seek(pos)
            window = np.frombuffer(stream.read(_RESYNC_WINDOW + 8), np.uint8)
            n = window.size - 8
            if n <= 0:
                return None
            candidates = np.flatnonzero(np.isin(window[:n], _RESYNC_OPCODES))
            # a record length below 2^40: the top three bytes of the u64 are zero
            candidates = candidates[(window[candidates + 6] == 0) & (window[candidates + 7] == 0)
                                    & (window[candidates + 8] == 0)]
            for c in candidates.tolist():
                if self._plausible(stream, pos + c):
                    return pos + c
            pos += n
        return None

    # -- file walk
    def _records(self, stream) -> Iterator[tuple[int, object, bytes | None]]:
        """(opcode, record, chunk data) of every intact record of the data section, in order.

        Chunks come decompressed and CRC-checked; schemas and channels are registered on the
        way; Message Index records come as (opcode, body, None). Before any other record is
        parsed, (0, None, None) says that the chunk before it is complete with its indexes, so
        that the caller can let go of it first (one decompressed chunk in memory at a time).
        """
        rec = self.recovery
        pos = len(MCAP_MAGIC)
        crc = zlib.crc32(MCAP_MAGIC)
        skipped = False
        while True:
            stream.seek(pos)
            header = stream.read(9)
            if len(header) < 9:
                rec.damaged(f"the file ends inside a record header, at byte {pos}" if header
                            else "the file ends before its Data End record")
                return
            opcode, length = _RECORD_HEADER.unpack(header)
            damage, hint = None, None
            if opcode not in _OPCODES:
                damage = f"a record at byte {pos} has no known opcode ({opcode:#04x})"
            elif pos + 9 + length > rec.file_bytes:
                found = self._resync(stream, pos, None)
                if found is None:  # nothing intact after it: the file was cut short
                    rec.damaged(f"the file ends inside a record, at byte {rec.file_bytes} "
                                f"(the record at byte {pos} needs {9 + length} bytes)")
                    return
                damage = f"a record at byte {pos} claims {length} bytes, more than the file"
            else:
                body = stream.read(length)
                hint = pos + 9 + length
                if opcode == Opcode.DATA_END:
                    expected = int.from_bytes(body[:4], "little") if length >= 4 else 0
                    if not skipped and expected and expected != crc:
                        rec.damaged("the data section fails its CRC check")
                    rec.bytes_read += 9 + length
                    rec.complete = rec.damage is None
                    return
                if opcode == Opcode.FOOTER:
                    rec.damaged("the data section has no Data End record")
                    return
                if opcode != Opcode.MESSAGE_INDEX:
                    yield 0, None, None
                try:
                    record = _parse_record(opcode, body)
                    data = _decompress(record) if opcode == Opcode.CHUNK else None
                except _Damaged as exc:
                    damage = f"{exc} (the record at byte {pos})"
                else:
                    crc = zlib.crc32(body, zlib.crc32(header, crc))
                    rec.bytes_read += 9 + length
                    pos = hint
                    if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                        self._add_record(record)
                    if opcode == Opcode.MESSAGE_INDEX:
                        yield opcode, body, None
                    elif record is not None:
                        yield opcode, record, data
                    record = data = body = None
                    continue
            rec.damaged(damage)
            skipped = True
            found = self._resync(stream, pos, hint)
            if found is None:
                rec.bytes_skipped += rec.file_bytes - pos
                return
            rec.bytes_skipped += found - pos
            pos = found

    def iter_blocks(self) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
        """Yield (topic, log_time_ns int64 (n,), values float64 (n_fields, n)) [ns], [as logged].

        Blocks come per chunk (or per batch of unchunked messages) in file order, each sorted by
        log time. Raises :class:`~railride.errors.UserError` for a file that is not MCAP or
        cannot be opened.
        """
        for blocks in self.iter_chunks():
            for topic, (t, x) in blocks.items():
                yield topic, t, x

    def iter_chunks(self) -> Iterator[dict[str, tuple[np.ndarray, np.ndarray]]]:
        """Yield the blocks of :meth:`iter_blocks` chunk by chunk (or batch by batch of
        unchunked messages): topic -> (log_time_ns, values) of each, never empty."""
        rec = self.recovery
        try:
            rec.file_bytes = self.path.stat().st_size
            stream = open(self.path, "rb")
        except OSError as exc:
            raise UserError(f"cannot open {self.path}: {exc.strerror}") from None
        with stream:
            magic = stream.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                if magic and MCAP_MAGIC.startswith(magic):
                    rec.damaged(f"the file ends inside the MCAP magic, at byte {len(magic)}")
                    return
                raise UserError(f"{self.path} is not an MCAP file (its first bytes are not the "
                                f"MCAP magic)")
            rec.bytes_read = len(magic)
            if self._summary is False:
                self._summary = _read_summary(stream, rec.file_bytes)
            if self._summary is not None:
                rec.chunks_expected = self._summary.chunk_count
                for record in self._summary.schemas_and_channels:
                    self._add_record(record)
            pending: tuple[Chunk, bytes] | None = None
            pending_index: dict[int, np.ndarray] = {}
            top_level: list[Message] = []

            def emit(blocks: dict):
                if blocks:
                    rec.messages += sum(t.size for t, _ in blocks.values())
                    yield blocks

            def chunk_blocks():
                try:
                    return self._chunk_block(*pending, pending_index)
                except _Damaged as exc:  # intact by its CRC, yet its records do not parse
                    rec.chunks -= 1
                    rec.damaged(str(exc))
                    return {}

            for opcode, record, data in self._records(stream):
                if opcode == Opcode.MESSAGE_INDEX:
                    if pending is not None:
                        channel_id = int.from_bytes(record[:2], "little")
                        pending_index[channel_id] = np.frombuffer(record, "<u8", offset=6)[1::2]
                    continue
                if pending is not None:
                    blocks = chunk_blocks()
                    pending, pending_index = None, {}  # the chunk goes before its blocks do
                    yield from emit(blocks)
                    blocks = None
                if opcode == 0:
                    continue
                if opcode == Opcode.CHUNK:
                    rec.chunks += 1
                    pending = (record, data)
                elif opcode == Opcode.MESSAGE:
                    top_level.append(record)
                    if len(top_level) >= self._TOP_LEVEL_BATCH:
                        yield from emit(self._messages_block(top_level))
                        top_level = []
                elif opcode == Opcode.METADATA:
                    self.metadata[record.name] = dict(record.metadata)
                elif opcode == Opcode.ATTACHMENT:
                    self.attachments[record.name] = bytes(record.data)
                    self.media_types[record.name] = record.media_type
            if pending is not None:
                yield from emit(chunk_blocks())
            if top_level:
                yield from emit(self._messages_block(top_level))

    def summary(self) -> LogSummary | None:
        """The file's summary section, if it is intact (read once; no data is read) [-]."""
        if self._summary is False:
            try:
                with open(self.path, "rb") as stream:
                    self._summary = _read_summary(stream, self.path.stat().st_size)
            except OSError:
                return None
        return self._summary

    def nothing_recovered(self, what: str) -> UserError:
        """The error for a damaged file that yielded nothing of ``what``."""
        rec = self.recovery
        return UserError(f"{self.path} is damaged ({rec.damage}) and nothing of {what} could be "
                         f"recovered ({rec.chunks} intact chunks, {rec.bytes_read} of "
                         f"{rec.file_bytes} bytes readable)")


class SignalReader(LogReader):
    """Streams one topic's numeric fields from an MCAP file as (log time, values) blocks.

    Parameters
    ----------
    path : str or Path
        The MCAP file [-].
    topic : str
        Topic to read; every channel with that topic is read [-].
    fields : list of str, optional
        Field paths (dotted for nested fields); default every numeric field of the first
        message [-].

    See :class:`LogReader` for the checks and the recovery of damaged files.
    """

    def __init__(self, path, topic: str, fields: list[str] | None = None):
        super().__init__(path, [topic], {topic: fields})
        self.topic = topic

    @property
    def fields(self) -> list[str] | None:
        """The topic's fields, known once the first block is read [-]."""
        return self.topic_fields.get(self.topic)

    @property
    def field_units(self) -> dict[str, str]:
        """Unit of each field by the channel metadata, '' where none is given [-]."""
        return self.units.get(self.topic, {})

    def blocks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Yield blocks (log_time_ns int64 (n,), values float64 (n_fields, n)) [ns], [as logged].

        Raises :class:`~railride.errors.UserError` when the topic has no messages: naming the
        topics there are, or saying that the file is damaged and nothing was recovered.
        """
        for _, t, x in self.iter_blocks():
            yield t, x
        if self.recovery.messages == 0:
            if self.recovery.damage is not None:
                raise self.nothing_recovered(f"topic {self.topic}")
            known = ", ".join(sorted(self.topics)) or "none"
            raise UserError(f"topic {self.topic} has no messages in {self.path} "
                            f"(topics: {known})")


def read_log(path, topics: Iterable[str] | None = None, *,
             allow_damaged: bool = False) -> RideLog:
    """Read the topics of an MCAP log into arrays, with its metadata and attachments.

    Every CRC is checked (:class:`LogReader`). A damaged or unfinished file raises
    :class:`~railride.errors.UserError` with the recovery report unless ``allow_damaged``:
    then the log holds every intact chunk and ``complete`` is false.
    """
    reader = LogReader(path, topics)
    times: dict[str, list[np.ndarray]] = {}
    values: dict[str, list[np.ndarray]] = {}
    for topic, t, x in reader.iter_blocks():
        times.setdefault(topic, []).append(t)
        values.setdefault(topic, []).append(x)
    rec = reader.recovery
    if not rec.complete and not allow_damaged:
        raise UserError(rec.refusal(path, {topic: (int(ts[0][0]), int(ts[-1][-1]))
                                           for topic, ts in times.items()}))
    series = {}
    for cid, channel in sorted(reader._channels.items()):
        topic = channel.topic
        if topic in series or not reader._wanted(topic):
            continue
        names = reader.topic_fields.get(topic, [])
        if topic in times:
            t = np.concatenate(times[topic])
            x = np.concatenate(values[topic], axis=1)
        else:
            t, x = np.zeros(0, np.int64), np.zeros((len(names), 0))
        order = np.argsort(t, kind="stable")
        series[topic] = TopicSeries(topic, t[order], {n: np.ascontiguousarray(x[i, order])
                                                      for i, n in enumerate(names)},
                                    dict(reader.units.get(topic, {})))
    return RideLog(series, reader.metadata, reader.attachments, rec)


# ----------------------------------------------------------------------------- uniform sampling

#: an interval longer than this many nominal intervals is a gap, never interpolated [-]
GAP_INTERVALS = 10


@dataclass
class SamplingReport:
    """How the log times were turned into uniform samples."""

    sample_rate_hz: float = 0.0
    n_in: int = 0
    n_out: int = 0
    irregular_intervals: int = 0
    min_interval_s: float = np.inf
    max_interval_s: float = 0.0
    resampled: bool = False
    t0_ns: int = 0
    gaps: int = 0
    gap_s: float = 0.0
    first_gap_s: float | None = None

    def warning(self, topic: str) -> str | None:
        """One line if the samples were resampled [-]."""
        if not self.resampled:
            return None
        return (f"sampling of {topic} is not uniform ({self.irregular_intervals} irregular "
                f"intervals, from {1e3 * self.min_interval_s:.3f} to "
                f"{1e3 * self.max_interval_s:.3f} ms); resampled linearly at "
                f"{self.sample_rate_hz:.6g} Hz")

    def gap_warning(self, topic: str) -> str | None:
        """One line if the samples have gaps [-]."""
        if not self.gaps:
            return None
        return (f"{topic} has {self.gaps} gaps longer than {GAP_INTERVALS} samples, "
                f"{self.gap_s:.3f} s in all (the first at t = {self.first_gap_s:.3f} s); they "
                f"are not interpolated: no record of the indices spans one")


class UniformSampler:
    """Log-time samples in, uniformly spaced samples out, block by block.

    The nominal interval is the mean interval of the first block when its intervals agree, else its
    median.  While every sample lies within ``tolerance`` of an interval of the grid
    ``t0 + k dt`` and each interval is within ``tolerance`` of dt, samples pass through untouched;
    from the first one that does not, the signal is interpolated linearly onto the grid (and the
    report says so).  An interval longer than :data:`GAP_INTERVALS` nominal intervals (a chunk
    lost to damage, a recording pause) is a gap: the samples after it start a new segment
    (:meth:`feed_segments`) on a grid of their own, and nothing is interpolated across it.  A
    time that goes backwards across blocks is an error: the reader streams in file order.

    Parameters
    ----------
    tolerance : float
        Accepted timing deviation as a fraction of the interval; 1 % moves a 30 Hz sine by at most
        0.2 % of its amplitude at 1 kHz [-].
    min_rate_hz : float
        Lowest accepted sample rate [Hz].
    """

    def __init__(self, tolerance: float = 0.01, min_rate_hz: float = 60.0):
        self.tolerance = tolerance
        self.min_rate_hz = min_rate_hz
        self.report = SamplingReport()
        self._dt_ns: float | None = None
        self._origin_ns = 0
        self._t_last: int | None = None
        self._x_last: np.ndarray | None = None
        self._k_next = 0
        self._held: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def sample_rate_hz(self) -> float:
        return self.report.sample_rate_hz

    @property
    def segment_t0_ns(self) -> int:
        """Log time of the current segment's first grid point [ns]: its sample j is at
        ``segment_t0_ns + j / sample_rate_hz`` (the first sample's time until a gap)."""
        return self._origin_ns

    def _start(self, t: np.ndarray) -> None:
        d = np.diff(t).astype(float)
        median = float(np.median(d))
        if median <= 0:
            raise UserError("log times do not increase: at least half of the intervals are zero "
                            "[ns]")
        mean = float(t[-1] - t[0]) / (t.size - 1)
        self._dt_ns = mean if np.all(np.abs(d - mean) <= self.tolerance * mean + 1) else median
        rate = 1e9 / self._dt_ns
        whole = round(rate)
        if whole >= 1 and np.array_equal(t - t[0], log_times_ns(0, t.size, 1.0 / whole)):
            # k / fs rounded to the nanosecond, as railride logs a whole rate: that rate
            # exactly, so that the indices' log times fall on the samples' whatever the block
            # (the mean of rounded intervals is off by up to 0.5 ns over the block)
            self._dt_ns, rate = 1e9 / whole, float(whole)
        if rate < self.min_rate_hz:
            raise UserError(f"sample rate must be >= {self.min_rate_hz:g} Hz to cover the 30 Hz "
                            f"band [Hz]; got {rate:.6g}")
        self.report.sample_rate_hz = rate
        self.report.t0_ns = self._origin_ns = int(t[0])

    def feed(self, t_ns: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Uniform samples (n_fields, m) for the next block of log times (n,) and values (k, n);
        the segments of :meth:`feed_segments` joined."""
        segments = self.feed_segments(t_ns, x)
        if not segments:
            return np.empty((x.shape[0], 0))
        return np.concatenate([out for _, out in segments], axis=1)

    def feed_segments(self, t_ns: np.ndarray, x: np.ndarray) -> list[tuple[bool, np.ndarray]]:
        """(after a gap, uniform samples (n_fields, m)) for each segment of the next block."""
        first = self._dt_ns is None
        if first:
            self._held.append((t_ns, x))
            if sum(b[0].size for b in self._held) < 3:
                return []
            t_ns = np.concatenate([b[0] for b in self._held])
            x = np.concatenate([b[1] for b in self._held], axis=1)
            self._held = []
            self._start(t_ns)
        elif t_ns.size and t_ns[0] < self._t_last:
            raise UserError(f"log times go backwards across chunks (from "
                            f"{self._t_last * 1e-9:.6f} s to {t_ns[0] * 1e-9:.6f} s); this "
                            f"reader streams in file order and needs each topic in log-time "
                            f"order [s]")
        if not t_ns.size:
            return []
        limit = GAP_INTERVALS * self._dt_ns
        cuts = (np.flatnonzero(np.diff(t_ns) > limit) + 1).tolist()
        if not first and t_ns[0] - self._t_last > limit:
            cuts.insert(0, 0)
        out, bounds = [], [0, *cuts, t_ns.size]
        for a, b in zip(bounds[:-1], bounds[1:]):
            if a == b:
                continue
            gap = a in cuts
            if gap:
                previous = self._t_last if a == 0 else int(t_ns[a - 1])
                rep = self.report
                rep.gaps += 1
                rep.gap_s += (int(t_ns[a]) - previous - self._dt_ns) * 1e-9
                if rep.first_gap_s is None:
                    rep.first_gap_s = (previous - rep.t0_ns) * 1e-9
                self._origin_ns, self._k_next = int(t_ns[a]), 0
            out.append((gap, self._advance(t_ns[a:b], x[:, a:b], first=first or gap)))
            first = False
        return out

    def _advance(self, t: np.ndarray, x: np.ndarray, first: bool) -> np.ndarray:
        rep, dt = self.report, self._dt_ns
        rep.n_in += t.size
        t_all = t if first else np.concatenate(([self._t_last], t))
        d = np.diff(t_all).astype(float)
        if d.size:
            rep.min_interval_s = min(rep.min_interval_s, float(d.min()) * 1e-9)
            rep.max_interval_s = max(rep.max_interval_s, float(d.max()) * 1e-9)
        rel = (t_all - self._origin_ns).astype(float) / dt
        k = np.rint(rel)
        bad = np.abs(d - dt) > self.tolerance * dt + 1.0
        rep.irregular_intervals += int(np.count_nonzero(bad))
        on_grid = (not rep.resampled and not np.any(bad)
                   and np.all(np.abs(rel - k) <= self.tolerance)
                   and (k[0] == self._k_next if first else k[1] == self._k_next))
        x_before = self._x_last
        self._t_last, self._x_last = int(t_all[-1]), x[:, -1].copy()
        if on_grid:
            out = x
            self._k_next = int(k[-1]) + 1
        else:
            x_all = x if first else np.concatenate((x_before[:, None], x), axis=1)
            rep.resampled = True
            k_end = int(np.floor(rel[-1] + 1e-9))
            grid = np.arange(self._k_next, k_end + 1) * dt
            tt = (t_all - self._origin_ns).astype(float)
            out = np.array([np.interp(grid, tt, row) for row in x_all]).reshape(x.shape[0], -1)
            self._k_next = k_end + 1
        rep.n_out += out.shape[1]
        return out


class RecordBuffer:
    """Re-blocks a stream of (k, n) blocks into complete records of ``record_len`` samples.

    ``feed`` returns an array (k, m, record_len) of the records completed by the block; the
    remainder (< record_len samples) is carried to the next call.
    """

    def __init__(self, record_len: int):
        self.record_len = record_len
        self._carry: np.ndarray | None = None

    def reset(self) -> None:
        """Drop the incomplete record carried over (at a gap: no record spans it)."""
        self._carry = None

    def feed(self, x: np.ndarray) -> np.ndarray:
        if self._carry is not None and self._carry.shape[1]:
            x = np.concatenate((self._carry, x), axis=1)
        m = x.shape[1] // self.record_len
        self._carry = x[:, m * self.record_len:]
        return x[:, : m * self.record_len].reshape(x.shape[0], m, self.record_len)
