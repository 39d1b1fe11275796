"""Recover what a killed writer left, and summarise recordings (no rclpy import).

:func:`salvage` reads a possibly unfinished or damaged MCAP file record by record (:func:`scan`).
A record that is incomplete or does not parse (a chunk cut by a kill, a chunk that fails its
CRC) starts a damaged stretch; the scan goes on at the next whole chunk after it, so a corrupt
chunk in the middle of a file loses only its own messages and a cut file loses its tail.
Every schema, channel, metadata and message read is rewritten into a new, finished file
(summary, indexes, footer). :func:`info` summarises a file: from its summary if it has one,
else by scanning it the same way.
"""

from __future__ import annotations

import io
import mmap
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from bike_bag.bagfile import MAGIC, PROFILE, BagError


@dataclass
class ScanResult:
    """What a streaming pass over a file found before the first bad record."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    chunks: int = 0
    messages: int = 0
    counts: Counter = field(default_factory=Counter)
    first_ns: dict[int, int] = field(default_factory=dict)
    last_ns: dict[int, int] = field(default_factory=dict)
    complete: bool = False
    #: the first damage met (empty: none)
    stopped_at: str = ""
    #: damaged stretches ``(first byte, byte where the scan went on)``: what was lost
    damaged: list[tuple[int, int]] = field(default_factory=list)
    #: messages whose channel record was lost with a damaged stretch (not decodable)
    orphans: int = 0

    @property
    def start_ns(self) -> int:
        return min(self.first_ns.values(), default=0)

    @property
    def end_ns(self) -> int:
        return max(self.last_ns.values(), default=0)

    @property
    def span_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0


def _check_magic(path: Path) -> None:
    if not path.is_file():
        raise BagError(f"{path}: no such file")
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic)")


#: the record types a scan reads (the others are skipped by their length); a Footer or the
#: DataEnd record ends the data section
_READERS = {Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read,
            Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read,
            Opcode.METADATA: Metadata.read}
_KNOWN = {int(o) for o in Opcode}
#: a chunk's compression is one of these (what a resync candidate must name)
_COMPRESSIONS = {"", "zstd", "lz4"}


def _chunk_at(buf, pos: int) -> tuple[Chunk, list, int] | None:
    """The chunk record at byte ``pos`` with its records and its end, when one starts there
    and is whole: its length fits the file, it names a known compression, it decompresses,
    its CRC (when the writer set one) matches and its records parse. Else None."""
    size = len(buf)
    if pos + 9 > size or buf[pos] != Opcode.CHUNK:
        return None
    length = int.from_bytes(buf[pos + 1:pos + 9], "little")
    end = pos + 9 + length
    if length < 8 * 3 + 4 + 4 + 8 or end > size:
        return None
    comp_len = int.from_bytes(buf[pos + 9 + 28:pos + 9 + 32], "little")
    if comp_len > 8:
        return None
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(buf[pos + 9:end])))
        if chunk.compression not in _COMPRESSIONS:
            return None
        inner = breakup_chunk(chunk, validate_crc=chunk.uncompressed_crc != 0)
    except Exception:  # noqa: BLE001 - not a whole chunk
        return None
    return chunk, inner, end


def _resync(buf, pos: int) -> tuple[int, tuple | None]:
    """The next whole chunk after byte ``pos``: ``(start, (chunk, records, end))``, or
    ``(len(buf), None)`` when none follows."""
    find = buf.find
    q = find(bytes([Opcode.CHUNK]), pos + 1)
    while q >= 0:
        found = _chunk_at(buf, q)
        if found is not None:
            return q, found
        q = find(bytes([Opcode.CHUNK]), q + 1)
    return len(buf), None


def _record_at(buf, pos: int):
    """``(record or None, end)`` of the record at ``pos`` (None: a type a scan skips);
    raises ValueError when no whole record starts there."""
    size = len(buf)
    if pos + 9 > size:
        raise ValueError(f"{size - pos} bytes of an incomplete record")
    opcode = buf[pos]
    length = int.from_bytes(buf[pos + 1:pos + 9], "little")
    end = pos + 9 + length
    if opcode not in _KNOWN:
        raise ValueError(f"unknown record type 0x{opcode:02x}")
    if end > size:
        raise ValueError(f"a record of {length} bytes cut at the end of the file")
    if opcode == Opcode.MESSAGE:
        return Message.read(ReadDataStream(io.BytesIO(buf[pos + 9:end])), length), end
    reader = _READERS.get(opcode)
    if reader is None:
        marker = Opcode(opcode)
        return (marker if marker in (Opcode.FOOTER, Opcode.DATA_END) else None), end
    return reader(ReadDataStream(io.BytesIO(buf[pos + 9:end]))), end


def scan(path: str | os.PathLike, on_message=None) -> ScanResult:
    """Read ``path`` record by record; past a damaged stretch, go on at the next whole chunk.

    A record that does not parse or a chunk that does not decompress or fails its CRC is a
    damaged stretch: the scan searches on for the next whole chunk (:func:`_chunk_at`) and
    goes on from there, so one corrupt chunk in the middle loses only its own messages. A
    file cut by a kill ends in such a stretch with nothing after it. ``on_message(result,
    message)`` is called for every message read (in file order), after its channel and
    schema are known; a message whose channel record was lost is counted in
    ``result.orphans``.
    """
    path = Path(path)
    _check_magic(path)
    res = ScanResult()
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        pos, size = len(MAGIC), len(buf)
        while pos < size:
            try:
                rec, end = _record_at(buf, pos)
                inner = [rec]
                if isinstance(rec, Chunk):
                    inner = breakup_chunk(rec, validate_crc=rec.uncompressed_crc != 0)
            except Exception as exc:  # noqa: BLE001 - a damaged stretch: find the next chunk
                what = "bad chunk" if buf[pos] == Opcode.CHUNK else "bad record"
                res.stopped_at = res.stopped_at or (
                    f"{what} at byte {pos}: {type(exc).__name__}: {exc}")
                start, found = _resync(buf, pos)
                res.damaged.append((pos, start))
                if found is None:
                    break
                rec, inner, end = found
            if rec is Opcode.FOOTER or rec is Opcode.DATA_END:
                res.complete = not res.damaged   # the end of the data section
                break
            if isinstance(rec, Chunk):
                res.chunks += 1
            for r in inner:
                if r is not None:
                    _take(res, r, on_message)
            pos = end
    return res


def _take(res: ScanResult, rec, on_message) -> None:
    if isinstance(rec, Header):
        res.header = rec
    elif isinstance(rec, Schema):
        res.schemas.setdefault(rec.id, rec)
    elif isinstance(rec, Channel):
        res.channels.setdefault(rec.id, rec)
    elif isinstance(rec, Metadata):
        res.metadata.append(rec)
    elif isinstance(rec, Message):
        if rec.channel_id not in res.channels:
            res.orphans += 1   # its channel record was lost: cannot be decoded
            return
        res.messages += 1
        res.counts[rec.channel_id] += 1
        res.first_ns.setdefault(rec.channel_id, rec.log_time)
        res.first_ns[rec.channel_id] = min(res.first_ns[rec.channel_id], rec.log_time)
        res.last_ns[rec.channel_id] = max(res.last_ns.get(rec.channel_id, 0), rec.log_time)
        if on_message is not None:
            on_message(res, rec)


@dataclass
class SalvageReport:
    source: Path
    output: Path
    messages: int
    chunks: int
    topics: dict[str, int]
    start_ns: int
    end_ns: int
    source_complete: bool
    stopped_at: str
    #: damaged stretches of the source ``(first byte, byte the scan went on at)``
    damaged: list[tuple[int, int]] = field(default_factory=list)
    #: messages left out because their channel record was in a damaged stretch
    orphans: int = 0
    #: the source's size [bytes]
    size: int = 0

    @property
    def span_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0

    def summary(self) -> str:
        if self.source_complete:
            state = "the source was complete"
        else:
            state = f"first damage: {self.stopped_at}"
            skipped = [(a, b) for a, b in self.damaged if b < self.size]
            if skipped:
                state += (f"; went on past {len(skipped)} damaged stretch"
                          f"{'es' if len(skipped) > 1 else ''} "
                          f"({sum(b - a for a, b in skipped)} bytes lost)")
            if self.orphans:
                state += f"; {self.orphans} messages of channels lost with them left out"
        return (f"recovered {self.messages} messages on {len(self.topics)} topics from "
                f"{self.chunks} complete chunks, {self.span_s:.3f} s "
                f"({self.start_ns / 1e9:.3f} .. {self.end_ns / 1e9:.3f}) -> {self.output}; "
                f"{state}")


def salvage(source: str | os.PathLike, output: str | os.PathLike,
            overwrite: bool = False) -> SalvageReport:
    """Rewrite the complete records of ``source`` into a finished MCAP file ``output``.

    Raises
    ------
    BagError
        ``source`` is missing or not MCAP, or ``output`` exists (unless ``overwrite``) or is
        the source.
    """
    source, output = Path(source), Path(output)
    _check_magic(source)
    if output.exists() and (output.resolve() == source.resolve()):
        raise BagError(f"{output}: the output must not be the input file")
    if output.exists() and not overwrite:
        raise BagError(f"{output} exists; choose another output")
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(output.name + ".partial")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(tmp, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        started = False

        def ensure_started(res: ScanResult) -> None:
            nonlocal started
            if not started:
                h = res.header
                writer.start(profile=h.profile if h else PROFILE,
                             library=(h.library if h else "") + "+bike_bag-salvage")
                for md in res.metadata:
                    writer.add_metadata(md.name, dict(md.metadata))
                started = True

        def on_message(res: ScanResult, msg: Message) -> None:
            ensure_started(res)
            ch = res.channels[msg.channel_id]
            cid = channel_ids.get(ch.id)
            if cid is None:
                sid = 0
                if ch.schema_id != 0 and ch.schema_id in res.schemas:
                    sid = schema_ids.get(ch.schema_id)
                    if sid is None:
                        s = res.schemas[ch.schema_id]
                        sid = writer.register_schema(name=s.name, encoding=s.encoding,
                                                     data=s.data)
                        schema_ids[ch.schema_id] = sid
                cid = writer.register_channel(topic=ch.topic,
                                              message_encoding=ch.message_encoding,
                                              schema_id=sid, metadata=dict(ch.metadata))
                channel_ids[ch.id] = cid
            writer.add_message(channel_id=cid, log_time=msg.log_time, data=msg.data,
                               publish_time=msg.publish_time, sequence=msg.sequence)

        try:
            res = scan(source, on_message)
            ensure_started(res)
            writer.finish()
        except BaseException:
            f.close()
            tmp.unlink(missing_ok=True)
            raise
    os.replace(tmp, output)
    topics = {res.channels[c].topic: n for c, n in res.counts.items()}
    return SalvageReport(source, output, res.messages, res.chunks, topics, res.start_ns,
                         res.end_ns, res.complete, res.stopped_at, res.damaged, res.orphans,
                         source.stat().st_size)


# ------------------------------------------------------------------------------------- info
@dataclass
class TopicInfo:
    topic: str
    type: str
    count: int
    first_ns: int
    last_ns: int
    qos: str

    @property
    def rate_hz(self) -> float:
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class BagInfo:
    path: Path
    size: int
    complete: bool
    profile: str
    library: str
    chunks: int
    messages: int
    start_ns: int
    end_ns: int
    topics: list[TopicInfo]

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) / 1e9 if self.messages else 0.0

    def text(self) -> str:
        lines = [
            f"file:      {self.path} ({self.size / 1e6:.2f} MB)"
            + ("" if self.complete else "  UNFINISHED (no summary): `bike bag salvage` it"),
            f"profile:   {self.profile} ({self.library})",
            f"duration:  {self.duration_s:.3f} s  ({self.start_ns / 1e9:.3f} .. "
            f"{self.end_ns / 1e9:.3f})",
            f"messages:  {self.messages} in {self.chunks} chunks, {len(self.topics)} topics",
        ]
        w = max((len(t.topic) for t in self.topics), default=5)
        tw = max((len(t.type) for t in self.topics), default=4)
        lines.append(f"  {'topic':<{w}}  {'type':<{tw}}  {'count':>7}  {'rate Hz':>8}  qos")
        for t in sorted(self.topics, key=lambda t: t.topic):
            lines.append(f"  {t.topic:<{w}}  {t.type:<{tw}}  {t.count:>7}  "
                         f"{t.rate_hz:>8.2f}  {t.qos}")
        return "\n".join(lines)


def _qos_brief(channel: Channel) -> str:
    from bike_bag.qos import METADATA_KEY, profiles_from_yaml

    try:
        profiles = profiles_from_yaml(channel.metadata.get(METADATA_KEY, ""))
    except Exception:  # noqa: BLE001 - info shows what it can
        return "?"
    return ",".join(sorted({f"{p['reliability']}/{p['durability']}" for p in profiles})) or "-"


def readable(path: str | os.PathLike) -> tuple[Path, str | None]:
    """``(path, None)`` when the file is finished and reads; else ``(salvaged, why)``: its
    complete records salvaged next to it as ``<stem>.salvaged.mcap``. Raises
    :class:`BagError` when neither reads."""
    from .bagfile import check_file

    path = Path(path)
    try:
        check_file(path)
        return path, None
    except Exception as exc:  # noqa: BLE001 - any parse error: try the complete records
        why = str(exc)
    fixed = path.with_suffix(".salvaged.mcap")
    try:
        salvage(path, fixed, overwrite=True)
    except Exception as exc:  # noqa: BLE001
        raise BagError(f"{path} is unreadable ({why}) and cannot be salvaged ({exc})") from None
    return fixed, why


def info(path: str | os.PathLike) -> BagInfo:
    """Topics, types, counts, rates and duration of a recording (finished or not).

    A finished file is read through its summary (counts, chunks) plus one pass over the
    messages for the per-topic first and last times; an unfinished one is streamed up to its
    first incomplete record, as :func:`salvage` would recover it.
    """
    path = Path(path)
    _check_magic(path)
    size = path.stat().st_size
    summary = None
    with open(path, "rb") as f:
        f.seek(max(0, size - 8))
        if f.read(8) == MAGIC:
            from mcap.reader import make_reader

            f.seek(0)
            try:
                reader = make_reader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is not None and summary.statistics is not None:
                    first: dict[int, int] = {}
                    last: dict[int, int] = {}
                    for _s, channel, message in reader.iter_messages(log_time_order=False):
                        cid = channel.id
                        first[cid] = min(first.get(cid, message.log_time), message.log_time)
                        last[cid] = max(last.get(cid, 0), message.log_time)
                else:
                    summary = None
            except Exception:  # noqa: BLE001 - a broken summary: stream the file instead
                summary = None
    if summary is not None:
        complete = True
        schemas, channels = summary.schemas, summary.channels
        counts = Counter(summary.statistics.channel_message_counts)
        chunks = summary.statistics.chunk_count
    else:
        res = scan(path)
        header, schemas, channels = res.header, res.schemas, res.channels
        counts, first, last, chunks = res.counts, res.first_ns, res.last_ns, res.chunks
        complete = False
    topics = []
    for cid, ch in channels.items():
        schema = schemas.get(ch.schema_id)
        topics.append(TopicInfo(ch.topic, schema.name if schema else "?", counts.get(cid, 0),
                                first.get(cid, 0), last.get(cid, 0), _qos_brief(ch)))
    return BagInfo(path, size, complete, header.profile if header else "?",
                   header.library if header else "?", chunks, sum(counts.values()),
                   min(first.values(), default=0), max(last.values(), default=0), topics)
