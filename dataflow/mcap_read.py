"""A fast reader for bulk reads of MCAP logs (replay, compare, ``dataflow info``).

The mcap package's reader parses every record of every chunk through a generic stream (about
10 us a record).  This one reads the summary section once (cached per file), uses its chunk index
to pick the chunks that overlap a window of log time, and walks their records with ``struct``.
It knows the MCAP record format, not what the messages mean: decoding is :mod:`dataflow.log`'s.

Public API:

- :class:`LogError`: a log that cannot be read as asked; its text is one line naming the file
  (and the byte, for a corrupt chunk) and, where it helps, how to recover the log.
- :func:`check_log` ``(path) -> Path``: a whole MCAP file (magic at both ends), or LogError.
- :func:`log_summary` ``(path) -> mcap Summary``: schemas, channels, statistics, chunk indexes;
  a channel named as a ROS 2 topic (``/vehicle/state``: ``--ros2-names``) has the dataflow
  topic (``vehicle/state``) as its ``topic``, so every reader sees the same topics either way.
- :func:`fast_messages` ``(path, topics, start, end) -> {topic: [(log_time, publish_time,
  sequence, data), ...]}``: the raw messages of a window, in file order.
- :func:`message_arrays` ``(path, sizes) -> {topic: (log_times, payloads)}``: the messages of
  fixed-size topics as numpy arrays, read at the offsets the chunks' message indexes give
  (``dataflow.compare.load_signals``: a report or a campaign scoring its logs).
- :func:`topic_spans` ``(path) -> {channel id: (first, last)}``: each channel's log time span.
- :func:`decompress_chunk` ``(compression, data, size) -> bytes``: a chunk's records.
- :func:`recover_hint` and :func:`reader_errors`: the advice a LogError ends with, and what the
  mcap package's own reader raises on a corrupt file (for the readers built on it).
- The record format: ``MAGIC``, the opcodes ``OP_*``, ``RECORD`` (opcode, length) and ``MESSAGE``
  (channel, sequence, log time, publish time) as ``struct.Struct``.
"""

from __future__ import annotations

import pathlib
import struct
import zlib
from typing import Any

from .ros2 import dataflow_topic

__all__ = ["LogError", "check_log", "log_summary", "fast_messages", "message_arrays", "topic_spans", "decompress_chunk",
           "recover_hint", "reader_errors", "MAGIC", "RECORD", "MESSAGE", "OP_HEADER", "OP_FOOTER",
           "OP_SCHEMA", "OP_CHANNEL", "OP_MESSAGE", "OP_CHUNK", "OP_MESSAGE_INDEX", "OP_CHUNK_INDEX",
           "OP_METADATA", "OP_DATA_END"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_METADATA, OP_DATA_END = 0x07, 0x08, 0x0C, 0x0F
RECORD = struct.Struct("<BQ")               # opcode, length [bytes]
MESSAGE = struct.Struct("<HIQQ")            # channel, sequence, log time, publish time [ns]
_MSG_INDEX = struct.Struct("<BQHI")         # opcode, length, channel, records length [bytes]
_CHUNK_HEAD = struct.Struct("<BQQQQII")     # opcode, length, start, end, size, crc, compression length
_summaries: dict[tuple[str, float, int], Any] = {}


class LogError(ValueError):
    """A log that cannot be read as asked (missing, not MCAP, truncated, corrupt, not decodable)."""


def recover_hint(path) -> str:
    """The advice a LogError on a damaged log ends with."""
    return f"`dataflow recover {path} OUT.mcap`"


def reader_errors() -> tuple[type[BaseException], ...]:
    """What the mcap package's reader raises on a corrupt file (records, zstd, lz4)."""
    import zstandard
    from mcap.exceptions import McapError
    return (McapError, zstandard.ZstdError, RuntimeError, struct.error, EOFError)


def check_log(path: str | pathlib.Path) -> pathlib.Path:
    """``path`` as a Path when it is a whole MCAP file (the magic at both ends); LogError, naming
    the file, when it is missing, not MCAP or truncated."""
    p = pathlib.Path(path)
    if not p.exists():
        raise LogError(f"{path}: no such log")
    with open(p, "rb") as f:
        head = f.read(8)
        if head[:5] != MAGIC[:5]:
            raise LogError(f"{path}: not an MCAP file")
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - 8))
        tail = f.read(8)
    if size < 16 or tail[:5] != MAGIC[:5]:
        raise LogError(f"{path}: the log is truncated (the run that wrote it did not finish it); "
                       f"{recover_hint(path)} keeps every whole message")
    return p


def log_summary(path: str | pathlib.Path):
    """The mcap Summary of a whole log (schemas, channels, statistics, chunk indexes), cached by
    file, mtime and size; LogError if the file is not a whole MCAP log."""
    path = check_log(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime, st.st_size)
    s = _summaries.get(key)
    if s is None:
        from mcap.reader import make_reader
        with open(path, "rb") as f:
            try:
                s = make_reader(f).get_summary()
            except reader_errors() as exc:
                raise LogError(f"{path}: the summary section is corrupt ({exc}); {recover_hint(path)}") from None
        if s is None:
            raise LogError(f"{path}: the log has no summary section; {recover_hint(path)}")
        for ch in s.channels.values():   # a ROS 2 name (/vehicle/state, --ros2-names): the topic
            ch.topic = dataflow_topic(ch.topic)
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
        (rlen,) = struct.unpack_from("<Q", raw, off + clen)
        off += clen + 8
        if op != OP_CHUNK or off + rlen > len(raw):
            raise ValueError("its header does not match the chunk index")
        buf = decompress_chunk(comp, raw[off: off + rlen], size)
        if crc and zlib.crc32(buf) != crc:
            raise ValueError("it fails its CRC")
    except (ValueError, struct.error) as exc:
        raise LogError(f"{path}: chunk at byte {at} is corrupt ({exc}); {recover_hint(path)}") from None
    return buf


def _overrun(path, ci) -> LogError:
    return LogError(f"{path}: chunk at byte {ci.chunk_start_offset} is corrupt (a record overruns it); "
                    f"{recover_hint(path)}")


def _index_pairs(f, ci, want=None) -> dict | None:
    """{channel id: its (log time, offset) pairs, a uint64 array of shape (n, 2)} from a chunk's
    message index records (only the channels in ``want``, if given); None when one does not parse."""
    import numpy as np
    base = ci.chunk_start_offset + ci.chunk_length
    f.seek(base)
    raw = f.read(ci.message_index_length)
    out = {}
    for cid, off in ci.message_index_offsets.items():
        if want is not None and cid not in want:
            continue
        o = off - base
        if o < 0 or o + _MSG_INDEX.size > len(raw):
            return None
        op, length, ch, n = _MSG_INDEX.unpack_from(raw, o)
        if op != OP_MESSAGE_INDEX or ch != cid or n % 16 or length != 6 + n or o + _MSG_INDEX.size + n > len(raw):
            return None
        if n:
            out[cid] = np.frombuffer(raw, "<u8", n // 8, o + _MSG_INDEX.size).reshape(-1, 2)
    return out


def _index_times(f, ci) -> dict[int, tuple[int, int]] | None:
    """{channel id: (first, last) log time [ns]} from a chunk's message index records (every
    message's log time per channel); None when the chunk has none or they do not parse."""
    if not ci.message_index_offsets:
        return None
    pairs = _index_pairs(f, ci)
    if pairs is None:
        return None
    return {cid: (int(p[:, 0].min()), int(p[:, 0].max())) for cid, p in pairs.items()}


def _chunk_times(f, path, ci) -> dict[int, tuple[int, int]]:
    """{channel id: (first, last) log time [ns]} from a chunk's message records."""
    buf = _read_chunk(f, path, ci)
    out: dict[int, tuple[int, int]] = {}
    pos, n = 0, len(buf)
    try:
        while pos < n:
            op, length = RECORD.unpack_from(buf, pos)
            if op == OP_MESSAGE:
                cid, _, lt, _ = MESSAGE.unpack_from(buf, pos + 9)
                lo, hi = out.get(cid, (lt, lt))
                out[cid] = (min(lo, lt), max(hi, lt))
            pos += 9 + length
    except struct.error:
        raise _overrun(path, ci) from None
    return out


def topic_spans(path: str | pathlib.Path) -> dict[int, tuple[int, int]]:
    """{channel id: (first, last) log time [ns]} over the log: from the message indexes (not the
    chunk bounds, which a sparse topic does not fill), or a chunk's records where it has none;
    LogError on a corrupt chunk."""
    p = check_log(path)
    summary = log_summary(p)
    spans: dict[int, tuple[int, int]] = {}
    with open(p, "rb") as f:
        for ci in summary.chunk_indexes:
            times = _index_times(f, ci)
            if times is None:
                times = _chunk_times(f, path, ci)
            for cid, (lo, hi) in times.items():
                sp = spans.get(cid)
                spans[cid] = (lo, hi) if sp is None else (min(sp[0], lo), max(sp[1], hi))
    return spans


def fast_messages(path: str | pathlib.Path, topics: list[str] | None = None, start: int | None = None,
                  end: int | None = None) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """{topic: [(log_time, publish_time, sequence, data), ...]} in file order, for the messages of
    ``topics`` (all by default) with start <= log_time < end [ns]; LogError on a corrupt chunk."""
    p = check_log(path)
    s = log_summary(p)
    want = {cid: ch.topic for cid, ch in s.channels.items() if topics is None or ch.topic in topics}
    out: dict[str, list] = {t: [] for t in want.values()}
    lo = -1 if start is None else start
    hi = (1 << 64) if end is None else end
    unpack_rec, unpack_msg = RECORD.unpack_from, MESSAGE.unpack_from
    with open(p, "rb") as f:
        for ci in s.chunk_indexes:
            if ci.message_end_time < lo or ci.message_start_time >= hi:
                continue
            if ci.message_index_offsets and not any(c in want for c in ci.message_index_offsets):
                continue
            # a few of the chunk's channels: only their records, at their message index's offsets
            offsets = (_indexed_offsets(f, ci, want) if topics is not None
                       and len(want) < len(ci.message_index_offsets) else None)
            buf = _read_chunk(f, path, ci)
            if offsets is not None and _indexed_records(buf, offsets, want, lo, hi, out):
                continue
            pos, n = 0, len(buf)
            try:
                while pos < n:
                    op, length = unpack_rec(buf, pos)
                    if op == 0x05:      # OP_MESSAGE (a literal: this loop is the hot path)
                        cid, seq, lt, pt = unpack_msg(buf, pos + 9)
                        topic = want.get(cid)
                        if topic is not None and lo <= lt < hi:
                            out[topic].append((lt, pt, seq, buf[pos + 31: pos + 9 + length]))
                    pos += 9 + length
            except struct.error:
                raise _overrun(path, ci) from None
    return out


def _indexed_records(buf: bytes, offsets: dict, want: dict, lo: int, hi: int, out: dict) -> bool:
    """Append to ``out`` the messages at ``offsets`` ({channel id: offsets ascending}) of the
    chunk's records ``buf`` with lo <= log_time < hi; False (nothing appended) when an offset does
    not point at a message of its channel, so the caller walks the chunk instead."""
    unpack_rec, unpack_msg, n = RECORD.unpack_from, MESSAGE.unpack_from, len(buf)
    got = []
    try:
        for cid, offs in offsets.items():
            part = []
            for pos in offs.tolist():
                if pos < 0:                 # (unpack_from would read from the end)
                    return False
                op, length = unpack_rec(buf, pos)
                c, seq, lt, pt = unpack_msg(buf, pos + 9)
                if op != 0x05 or c != cid or pos + 9 + length > n:
                    return False
                if lo <= lt < hi:
                    part.append((lt, pt, seq, buf[pos + 31: pos + 9 + length]))
            got.append((want[cid], part))
    except struct.error:
        return False
    for topic, part in got:
        out[topic] += part
    return True


def message_arrays(path: str | pathlib.Path, sizes: dict[str, int]) -> dict[str, tuple[Any, Any]] | None:
    """{topic: (log times [ns] int64 array, payloads uint8 array (n, size))} in file order, for
    the topics of ``sizes`` whose every message is ``sizes[topic]`` bytes, read at the offsets of
    the chunks' message indexes with numpy (no object per message); None when a chunk has no
    index, an index does not match its chunk's records, or a message has another size (then
    :func:`fast_messages` reads them); LogError on a corrupt chunk."""
    import numpy as np
    p = check_log(path)
    s = log_summary(p)
    want = {cid: ch.topic for cid, ch in s.channels.items() if ch.topic in sizes}
    parts: dict[str, list] = {t: [] for t in want.values()}
    with open(p, "rb") as f:
        for ci in s.chunk_indexes:
            if not ci.message_index_offsets:
                return None
            where = _indexed_offsets(f, ci, want)
            if where is None:
                return None
            if not where:
                continue
            a = np.frombuffer(_read_chunk(f, path, ci), np.uint8)
            for cid, offs in where.items():
                got = _gather(a, offs, cid, sizes[want[cid]])
                if got is None:
                    return None
                parts[want[cid]].append(got)
    out = {}
    for topic, got in parts.items():
        size = sizes[topic]
        out[topic] = (np.concatenate([g[0] for g in got]) if got else np.zeros(0, np.int64),
                      np.concatenate([g[1] for g in got]) if got else np.zeros((0, size), np.uint8))
    return out


def _indexed_offsets(f, ci, want: dict) -> dict | None:
    """{wanted channel id: its messages' offsets in the chunk's records, ascending} from the
    chunk's message index records; None when one does not parse."""
    import numpy as np
    pairs = _index_pairs(f, ci, want)
    if pairs is None:
        return None
    return {cid: np.sort(p[:, 1].astype(np.int64)) for cid, p in pairs.items()}


def _gather(a: Any, offs: Any, cid: int, size: int) -> tuple[Any, Any] | None:
    """(log times, payloads) of the messages at ``offs`` of the records ``a`` (uint8), or None
    when one of them is not a message of channel ``cid`` with a payload of ``size`` bytes."""
    import numpy as np
    if offs[0] < 0 or offs[-1] + 31 + size > len(a):
        return None

    def field(at: int, width: int, dtype: str):
        return a[(offs + at)[:, None] + np.arange(width)].view(dtype).ravel()
    if (a[offs] != OP_MESSAGE).any() or (field(1, 8, "<u8") != 22 + size).any() or (field(9, 2, "<u2") != cid).any():
        return None
    return field(15, 8, "<u8").astype(np.int64), a[(offs + 31)[:, None] + np.arange(size)]
