"""Reading recorded logs (MCAP): samples by topic, a summary for ``dataflow info``."""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass, field
from typing import Any, Iterator

from .message import Message, message_type_from_schema
from .sample import Sample

__all__ = ["LogError", "LogInfo", "read_topic", "iter_samples", "log_info", "read_metadata", "raw_messages"]


class LogError(ValueError):
    """A log that cannot be read as asked (missing, not MCAP, truncated)."""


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
                       f"`dataflow recover {path} OUT.mcap` keeps every whole message")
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
        for schema, channel, msg in r.iter_messages(topics=topics, log_time_order=time_order, **kw):
            yield channel.topic, schema, msg


def iter_samples(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                 end: int | None = None) -> Iterator[tuple[str, Sample]]:
    types: dict[int, type[Message]] = {}
    for topic, schema, msg in raw_messages(path, topics, start, end):
        t = types.get(schema.id)
        if t is None:
            t = types[schema.id] = message_type_from_schema(schema.name, schema.data.decode())
        yield topic, Sample(msg.log_time, msg.sequence, t.from_bytes(msg.data))


def read_topic(path: str | pathlib.Path, topic: str) -> list[Sample]:
    """Every sample of ``topic``, decoded, in time order (LogError if the topic is absent)."""
    s = _summary(_check(path))
    chans = [ch for ch in s.channels.values() if ch.topic == topic]
    if not chans:
        topics = sorted(ch.topic for ch in s.channels.values())
        raise LogError(f"{path}: no topic {topic!r} (topics: {', '.join(topics) or 'none'})")
    sch = s.schemas[chans[0].schema_id]
    cls = message_type_from_schema(sch.name, sch.data.decode())
    rows = fast_messages(path, [topic])[topic]
    rows.sort(key=lambda r: (r[0], r[2]))      # log time, then sequence
    return [Sample(lt, seq, cls.from_bytes(data)) for lt, pt, seq, data in rows]


def read_metadata(path: str | pathlib.Path) -> dict[str, dict[str, str]]:
    p = _check(path)
    with open(p, "rb") as f:
        r = _reader(f)
        return {m.name: dict(m.metadata) for m in r.iter_metadata()}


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
    p = _check(path)
    info = LogInfo(str(path))
    with open(p, "rb") as f:
        r = _reader(f)
        summary = r.get_summary()
        if summary is None:
            raise LogError(f"{path}: the log has no summary section; `dataflow recover {path} OUT.mcap`")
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
        # first/last time per topic from the chunk message indexes
        for ci in summary.chunk_indexes:
            for cid in ci.message_index_offsets:
                ch = summary.channels.get(cid)
                if ch is None:
                    continue
                ti = info.topics[ch.topic]
                ti.first = ci.message_start_time if ti.first is None else min(ti.first, ci.message_start_time)
                ti.last = ci.message_end_time if ti.last is None else max(ti.last, ci.message_end_time)
        info.metadata = {m.name: dict(m.metadata) for m in r.iter_metadata()}
    return info


# ---------------------------------------------------------------------------------------------
# A fast path for bulk reads (replay, compare): the mcap package's reader parses every record of
# every chunk through a generic stream (about 10 us a record); this one uses the summary's chunk
# index to pick the chunks that overlap the window and walks their records with struct.

import struct as _struct
import zlib as _zlib

_REC = _struct.Struct("<BQ")
_MSG = _struct.Struct("<HIQQ")
_summaries: dict[tuple[str, float, int], Any] = {}


def _summary(path: pathlib.Path):
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime, st.st_size)
    s = _summaries.get(key)
    if s is None:
        with open(path, "rb") as f:
            s = _reader(f).get_summary()
        if s is None:
            raise LogError(f"{path}: the log has no summary section; `dataflow recover {path} OUT.mcap`")
        if len(_summaries) > 32:
            _summaries.clear()
        _summaries[key] = s
    return s


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(data)
    raise LogError(f"unsupported chunk compression {compression!r}")


def fast_messages(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                  end: int | None = None) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """{topic: [(log_time, publish_time, sequence, data), ...]} in file order, for the messages of
    ``topics`` (all by default) with start <= log_time < end."""
    p = _check(path)
    s = _summary(p)
    want = {cid: ch.topic for cid, ch in s.channels.items() if topics is None or ch.topic in topics}
    out: dict[str, list] = {t: [] for t in want.values()}
    lo = -1 if start is None else start
    hi = (1 << 64) if end is None else end
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
    with open(p, "rb") as f:
        for ci in s.chunk_indexes:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            if not any(c in want for c in ci.message_index_offsets):
                continue
            f.seek(ci.chunk_start_offset)
            raw = f.read(ci.chunk_length)
            op, _ = unpack_rec(raw, 0)
            # chunk: start u64, end u64, size u64, crc u32, compression str, records u64 + bytes
            off = 9 + 8 + 8
            size, crc = _struct.unpack_from("<QI", raw, off)
            off += 12
            (clen,) = _struct.unpack_from("<I", raw, off)
            comp = raw[off + 4: off + 4 + clen].decode()
            off += 4 + clen
            (rlen,) = _struct.unpack_from("<Q", raw, off)
            off += 8
            buf = _decompress(comp, raw[off: off + rlen], size)
            if crc and _zlib.crc32(buf) != crc:
                raise LogError(f"{path}: a chunk at byte {ci.chunk_start_offset} fails its CRC; "
                               f"`dataflow recover {path} OUT.mcap`")
            pos, n = 0, len(buf)
            while pos < n:
                op, length = unpack_rec(buf, pos)
                if op == 0x05:
                    cid, seq, lt, pt = unpack_msg(buf, pos + 9)
                    topic = want.get(cid)
                    if topic is not None and lo <= lt < hi:
                        out[topic].append((lt, pt, seq, buf[pos + 31: pos + 9 + length]))
                pos += 9 + length
    return out
