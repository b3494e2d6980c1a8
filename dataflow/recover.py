"""Recovery of a log cut short (a killed process, a full disk).

The stock reader yields nothing in time order from a file without its summary section.  This
walks the records from the start, keeps every schema, channel, metadata record and every message
of every whole chunk (and a last chunk whose data is complete), stops at the first broken record,
and writes a new, valid, indexed MCAP file with all it kept.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

from .log import LogError

__all__ = ["recover", "RecoverResult"]


@dataclass
class RecoverResult:
    kept: int
    channels: int
    stopped_at: int | None          # byte offset of the first broken record (None: file was whole)
    reason: str


def recover(src: str | pathlib.Path, dst: str | pathlib.Path) -> RecoverResult:
    from mcap import records as R
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    src, dst = pathlib.Path(src), pathlib.Path(dst)
    if not src.exists():
        raise LogError(f"{src}: no such log")
    if src.resolve() == dst.resolve():
        raise LogError(f"{dst}: the output must be another file than the damaged log")
    with open(src, "rb") as f:
        head = f.read(8)
    if head[:5] != b"\x89MCAP":
        raise LogError(f"{src}: not an MCAP file")
    schemas: dict[int, R.Schema] = {}
    channels: dict[int, R.Channel] = {}
    metadata: list[R.Metadata] = []
    messages: list[R.Message] = []
    reason, stopped = "the file was whole", None
    with open(src, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, R.Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, R.Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, R.Message):
                    messages.append(rec)
                elif isinstance(rec, R.Metadata):
                    metadata.append(rec)
                elif isinstance(rec, (R.Footer, R.DataEnd)):
                    break
        except Exception as exc:  # a cut or corrupt record: keep what came before it
            stopped = f.tell()
            reason = f"{type(exc).__name__}: {exc}".split("\n")[0]
    messages = [m for m in messages if m.channel_id in channels and channels[m.channel_id].schema_id in schemas]
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(dst.name + ".part")
    with open(tmp, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="dataflow recover")
        sid_map = {}
        for sid, s in sorted(schemas.items()):
            sid_map[sid] = w.register_schema(name=s.name, encoding=s.encoding, data=s.data)
        cid_map = {}
        for cid, c in sorted(channels.items()):
            if c.schema_id in sid_map:
                cid_map[cid] = w.register_channel(topic=c.topic, message_encoding=c.message_encoding,
                                                  schema_id=sid_map[c.schema_id], metadata=dict(c.metadata))
        for m in messages:
            w.add_message(cid_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        for md in metadata:
            if md.name != "dataflow.summary":
                w.add_metadata(md.name, dict(md.metadata))
        w.add_metadata("dataflow.summary", {"status": "recovered", "messages": str(len(messages)),
                                            "source": str(src), "reason": reason})
        w.finish()
    tmp.replace(dst)
    return RecoverResult(len(messages), len(cid_map), stopped, reason)
