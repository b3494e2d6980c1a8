"""Reading recorded logs (MCAP): samples by topic, a summary for ``dataflow info``."""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass, field
from typing import Any, Iterator

from .message import Message, SchemaError, message_type_from_schema
from .sample import Sample

__all__ = ["LogError", "LogInfo", "read_topic", "iter_samples", "log_info", "read_metadata", "raw_messages",
           "fast_messages", "log_summary", "topic_type", "decompress_chunk"]


class LogError(ValueError):
    """A log that cannot be read as asked (missing, not MCAP, truncated, corrupt, not decodable)."""


def _recover_hint(path) -> str:
    return f"`dataflow recover {path} OUT.mcap`"


def topic_type(path, topic: str, schema: Any, message_encoding: str = "cdr") -> type[Message]:
    """The message class of a topic of the log at ``path`` (``schema``: its mcap Schema record);
    LogError, naming the file and the topic, when dataflow cannot decode it."""
    what = f"{path}: topic {topic!r}"
    if schema is None:
        raise LogError(f"{what} has no schema, which dataflow cannot decode")
    if schema.encoding != "ros2msg" or message_encoding != "cdr":
        raise LogError(f"{what} has schema {schema.name} in {schema.encoding or 'no encoding'} with "
                       f"{message_encoding} messages, which dataflow cannot decode (it reads ros2msg and cdr)")
    try:
        return message_type_from_schema(schema.name, schema.data.decode())
    except SchemaError as exc:
        reason = exc.reason
    except (UnicodeDecodeError, TypeError, ValueError) as exc:
        reason = str(exc).split("\n")[0]
    raise LogError(f"{what} has schema {schema.name}, which dataflow cannot decode: {reason}")


def _mcap_errors() -> tuple[type[BaseException], ...]:
    """What the mcap package's reader raises on a corrupt file (records, zstd, lz4)."""
    import struct
    import zstandard
    from mcap.exceptions import McapError
    return (McapError, zstandard.ZstdError, RuntimeError, struct.error, EOFError)


def _reader(f):
    from mcap.reader import make_reader
    return make_reader(f)


def _check(path: str | pathlib.Path):
    p = pathlib.Path(path)
    if not p.exists():
        raise LogError(f"{path}: no such log")
    with open(p, "rb") as f:
        head = f.read(8)
        if head[:5] != b"\x89MCAP":
            raise LogError(f"{path}: not an MCAP file")
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - 8))
        tail = f.read(8)
    if size < 16 or tail[:5] != b"\x89MCAP":
        raise LogError(f"{path}: the log is truncated (the run that wrote it did not finish it); "
                       f"{_recover_hint(path)} keeps every whole message")
    return p


def raw_messages(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                 end: int | None = None, *, time_order: bool = True) -> Iterator[tuple[str, Any, Any]]:
    """(topic, schema, mcap message) in log-time order (file order if not ``time_order``: faster);
    ``end`` is exclusive."""
    p = _check(path)
    with open(p, "rb") as f:
        r = _reader(f)
        kw = {}
        if start is not None:
            kw["starting_at"] = max(0, start)
        if end is not None:
            kw["ending_before"] = end
        try:
            for schema, channel, msg in r.iter_messages(topics=topics, log_time_order=time_order, **kw):
                yield channel.topic, schema, msg
        except _mcap_errors() as exc:
            raise LogError(f"{path}: the log is corrupt near byte {f.tell()} ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0] if str(exc) else '?'}); {_recover_hint(path)}") from None


def iter_samples(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                 end: int | None = None) -> Iterator[tuple[str, Sample]]:
    types: dict[str, type[Message]] = {}
    encodings = {ch.topic: ch.message_encoding for ch in log_summary(path).channels.values()}
    for topic, schema, msg in raw_messages(path, topics, start, end):
        t = types.get(topic)
        if t is None:
            t = types[topic] = topic_type(path, topic, schema, encodings.get(topic, "cdr"))
        yield topic, Sample(msg.log_time, msg.sequence, _decode(path, topic, t, msg.data))


def _decode(path, topic: str, cls: type[Message], data: bytes) -> Message:
    try:
        return cls.from_bytes(data)
    except ValueError as exc:
        raise LogError(f"{path}: topic {topic!r}: {exc}") from None


def read_topic(path: str | pathlib.Path, topic: str) -> list[Sample]:
    """Every sample of ``topic``, decoded, in time order (LogError if the topic is absent)."""
    s = log_summary(path)
    chans = [ch for ch in s.channels.values() if ch.topic == topic]
    if not chans:
        topics = sorted(ch.topic for ch in s.channels.values())
        raise LogError(f"{path}: no topic {topic!r} (topics: {', '.join(topics) or 'none'})")
    cls = topic_type(path, topic, s.schemas.get(chans[0].schema_id), chans[0].message_encoding)
    rows = fast_messages(path, [topic])[topic]
    rows.sort(key=lambda r: (r[0], r[2]))      # log time, then sequence
    return [Sample(lt, seq, _decode(path, topic, cls, data)) for lt, pt, seq, data in rows]


def read_metadata(path: str | pathlib.Path) -> dict[str, dict[str, str]]:
    p = _check(path)
    with open(p, "rb") as f:
        return _metadata(f, path)


def _metadata(f, path) -> dict[str, dict[str, str]]:
    try:
        return {m.name: dict(m.metadata) for m in _reader(f).iter_metadata()}
    except _mcap_errors() as exc:
        raise LogError(f"{path}: a metadata record is corrupt ({exc}); {_recover_hint(path)}") from None


@dataclass
class TopicInfo:
    topic: str
    schema: str
    count: int = 0
    first: int | None = None
    last: int | None = None

    @property
    def rate_hz(self) -> float:
        if self.count < 2 or self.first is None or self.last is None or self.last == self.first:
            return 0.0
        return (self.count - 1) / ((self.last - self.first) / 1e9)


@dataclass
class LogInfo:
    path: str
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    messages: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def graph_text(self) -> str | None:
        return self.metadata.get("dataflow.run", {}).get("graph")

    def to_dict(self) -> dict[str, Any]:
        run = self.metadata.get("dataflow.run", {})
        summ = self.metadata.get("dataflow.summary", {})
        return {"path": self.path, "start_ns": self.start, "end_ns": self.end, "messages": self.messages,
                "graph": run.get("graph_name"), "run_id": run.get("run_id"),
                "status": _maybe_json(summ.get("status")),
                "topics": {t: {"schema": i.schema, "count": i.count, "rate_hz": round(i.rate_hz, 3)}
                           for t, i in sorted(self.topics.items())}}


def _maybe_json(v: str | None) -> Any:
    if v is None:
        return None
    try:
        return json.loads(v)
    except ValueError:
        return v


def log_info(path: str | pathlib.Path) -> LogInfo:
    """The log's topics (count, schema, rate from each topic's own first and last message),
    time span and metadata, from its summary and message indexes (no message is decoded)."""
    p = _check(path)
    info = LogInfo(str(path))
    summary = log_summary(p)
    st = summary.statistics
    for cid, ch in summary.channels.items():
        sch = summary.schemas.get(ch.schema_id)
        ti = TopicInfo(ch.topic, sch.name if sch else "")
        if st is not None:
            ti.count = st.channel_message_counts.get(cid, 0)
        info.topics[ch.topic] = ti
    if st is not None:
        info.messages = st.message_count
        if st.message_count:
            info.start, info.end = st.message_start_time, st.message_end_time
    with open(p, "rb") as f:
        for cid, (first, last) in _topic_spans(f, path, summary).items():
            ch = summary.channels.get(cid)
            if ch is None:
                continue
            ti = info.topics[ch.topic]
            ti.first = first if ti.first is None else min(ti.first, first)
            ti.last = last if ti.last is None else max(ti.last, last)
        f.seek(0)
        info.metadata = _metadata(f, path)
    return info


# ---------------------------------------------------------------------------------------------
# A fast path for bulk reads (replay, compare): the mcap package's reader parses every record of
# every chunk through a generic stream (about 10 us a record); this one uses the summary's chunk
# index to pick the chunks that overlap the window and walks their records with struct.

import struct as _struct
import zlib as _zlib

_REC = _struct.Struct("<BQ")
_MSG = _struct.Struct("<HIQQ")
_MSG_INDEX = _struct.Struct("<BQHI")       # opcode, length, channel, records length [bytes]
_CHUNK_HEAD = _struct.Struct("<BQQQQII")   # opcode, length, start, end, size, crc, compression length
OP_CHUNK, OP_MESSAGE, OP_MESSAGE_INDEX = 0x06, 0x05, 0x07
_summaries: dict[tuple[str, float, int], Any] = {}


def log_summary(path: str | pathlib.Path):
    """The mcap Summary of a whole log (schemas, channels, statistics, chunk indexes), cached by
    file, mtime and size; LogError if the file is not a whole MCAP log."""
    path = _check(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime, st.st_size)
    s = _summaries.get(key)
    if s is None:
        with open(path, "rb") as f:
            try:
                s = _reader(f).get_summary()
            except _mcap_errors() as exc:
                raise LogError(f"{path}: the summary section is corrupt ({exc}); {_recover_hint(path)}") from None
        if s is None:
            raise LogError(f"{path}: the log has no summary section; {_recover_hint(path)}")
        if len(_summaries) > 32:
            _summaries.clear()
        _summaries[key] = s
    return s


def decompress_chunk(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records from its compressed bytes (``size``: the uncompressed size it declares,
    which bounds the output); ValueError, saying what is wrong, on corrupt data, a size that does
    not match or an unknown compression."""
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard
        try:
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise ValueError(f"zstd: {exc}") from None
    elif compression == "lz4":
        import lz4.frame
        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
        except RuntimeError as exc:
            raise ValueError(f"lz4: {exc}") from None
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise ValueError(f"{compression or 'uncompressed'}: {len(out)} bytes of records, the chunk says {size}")
    return out


def _read_chunk(f, path, ci) -> bytes:
    """The records of the chunk that ``ci`` (a ChunkIndex) points at, decompressed and CRC-checked;
    LogError naming the byte where the chunk starts when it is corrupt."""
    at = ci.chunk_start_offset
    f.seek(at)
    raw = f.read(ci.chunk_length)
    try:
        op, _, _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(raw, 0)
        off = _CHUNK_HEAD.size
        comp = raw[off: off + clen].decode()
        (rlen,) = _struct.unpack_from("<Q", raw, off + clen)
        off += clen + 8
        if op != OP_CHUNK or off + rlen > len(raw):
            raise ValueError("its header does not match the chunk index")
        buf = decompress_chunk(comp, raw[off: off + rlen], size)
        if crc and _zlib.crc32(buf) != crc:
            raise ValueError("it fails its CRC")
    except (ValueError, _struct.error) as exc:
        raise LogError(f"{path}: chunk at byte {at} is corrupt ({exc}); {_recover_hint(path)}") from None
    return buf


def _index_times(f, ci) -> dict[int, tuple[int, int]] | None:
    """{channel id: (first, last) log time [ns]} from a chunk's message index records (every
    message's log time per channel); None when the chunk has none or they do not parse."""
    if not ci.message_index_offsets:
        return None
    import numpy as np
    base = ci.chunk_start_offset + ci.chunk_length
    f.seek(base)
    raw = f.read(ci.message_index_length)
    out = {}
    for cid, off in ci.message_index_offsets.items():
        o = off - base
        if o < 0 or o + _MSG_INDEX.size > len(raw):
            return None
        op, length, ch, n = _MSG_INDEX.unpack_from(raw, o)
        if op != OP_MESSAGE_INDEX or ch != cid or n % 16 or length != 6 + n or o + _MSG_INDEX.size + n > len(raw):
            return None
        if n:
            t = np.frombuffer(raw, "<u8", n // 8, o + _MSG_INDEX.size)[0::2]   # (log time, offset) pairs
            out[cid] = (int(t.min()), int(t.max()))
    return out


def _chunk_times(f, path, ci) -> dict[int, tuple[int, int]]:
    """{channel id: (first, last) log time [ns]} from a chunk's message records."""
    buf = _read_chunk(f, path, ci)
    out: dict[int, tuple[int, int]] = {}
    pos, n = 0, len(buf)
    try:
        while pos < n:
            op, length = _REC.unpack_from(buf, pos)
            if op == OP_MESSAGE:
                cid, _, lt, _ = _MSG.unpack_from(buf, pos + 9)
                lo, hi = out.get(cid, (lt, lt))
                out[cid] = (min(lo, lt), max(hi, lt))
            pos += 9 + length
    except _struct.error:
        raise LogError(f"{path}: chunk at byte {ci.chunk_start_offset} is corrupt (a record overruns it); "
                       f"{_recover_hint(path)}") from None
    return out


def _topic_spans(f, path, summary) -> dict[int, list[int]]:
    """{channel id: [first, last] log time [ns]} over the log: from the message indexes (not the
    chunk bounds, which a sparse topic does not fill), or a chunk's records where it has none."""
    spans: dict[int, list[int]] = {}
    for ci in summary.chunk_indexes:
        times = _index_times(f, ci)
        if times is None:
            times = _chunk_times(f, path, ci)
        for cid, (lo, hi) in times.items():
            sp = spans.get(cid)
            if sp is None:
                spans[cid] = [lo, hi]
            else:
                sp[0], sp[1] = min(sp[0], lo), max(sp[1], hi)
    return spans


def fast_messages(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                  end: int | None = None) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """{topic: [(log_time, publish_time, sequence, data), ...]} in file order, for the messages of
    ``topics`` (all by default) with start <= log_time < end; LogError on a corrupt chunk."""
    p = _check(path)
    s = log_summary(p)
    want = {cid: ch.topic for cid, ch in s.channels.items() if topics is None or ch.topic in topics}
    out: dict[str, list] = {t: [] for t in want.values()}
    lo = -1 if start is None else start
    hi = (1 << 64) if end is None else end
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
    with open(p, "rb") as f:
        for ci in s.chunk_indexes:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            if ci.message_index_offsets and not any(c in want for c in ci.message_index_offsets):
                continue
            buf = _read_chunk(f, path, ci)
            pos, n = 0, len(buf)
            try:
                while pos < n:
                    op, length = unpack_rec(buf, pos)
                    if op == 0x05:
                        cid, seq, lt, pt = unpack_msg(buf, pos + 9)
                        topic = want.get(cid)
                        if topic is not None and lo <= lt < hi:
                            out[topic].append((lt, pt, seq, buf[pos + 31: pos + 9 + length]))
                    pos += 9 + length
            except _struct.error:
                raise LogError(f"{path}: chunk at byte {ci.chunk_start_offset} is corrupt (a record overruns "
                               f"it); {_recover_hint(path)}") from None
    return out
