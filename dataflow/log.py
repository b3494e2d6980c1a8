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
                 end: int | None = None) -> Iterator[tuple[str, Any, Any]]:
    """(topic, schema, mcap message) in log-time order; ``end`` is exclusive."""
    p = _check(path)
    with open(p, "rb") as f:
        r = _reader(f)
        kw = {}
        if start is not None:
            kw["starting_at"] = max(0, start)
        if end is not None:
            kw["ending_before"] = end
        for schema, channel, msg in r.iter_messages(topics=topics, log_time_order=True, **kw):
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
    info = log_info(path)
    if topic not in info.topics:
        raise LogError(f"{path}: no topic {topic!r} (topics: {', '.join(sorted(info.topics)) or 'none'})")
    return [s for _, s in iter_samples(path, [topic])]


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
