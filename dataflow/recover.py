"""Recovery of a damaged log (a killed process, a full disk, a flipped byte).

The stock reader yields nothing in time order from a file without its summary section, and stops
at the first bad chunk.  This walks the file's records from the start and writes a new, valid,
indexed MCAP file with every schema, channel, metadata record and every message of every chunk
that decompresses and passes its CRC.  A record that does not parse (a cut, a flipped byte) is
skipped: the walk resynchronizes on the next plausible record (a chunk whose CRC passes, a message
index, a metadata record, the data end or the footer; found by a regular expression over the
bytes, and the chunk candidates it decompresses may cost at most ``RESYNC_BUDGET``: the work is
linear in the file size).
Each damaged stretch is reported with its bytes and, when the message index records after a bad
chunk say so, how many messages (and which log times) it held; otherwise the count is unknown.
Schemas and channels come from the summary section too when its CRC passes, so a damaged channel
record does not lose its messages.
"""

from __future__ import annotations

import json
import mmap
import pathlib
import re
import struct
import zlib
from dataclasses import dataclass, field
from typing import Any

from .mcap_read import (MAGIC, MESSAGE, OP_CHANNEL, OP_CHUNK, OP_CHUNK_INDEX, OP_DATA_END, OP_FOOTER, OP_HEADER,
                        OP_MESSAGE, OP_MESSAGE_INDEX, OP_METADATA, OP_SCHEMA, RECORD, LogError, decompress_chunk)
from .mcap_writer import McapWriter

__all__ = ["recover", "RecoverResult", "Lost"]

_KNOWN = set(range(0x01, 0x10))
_CHUNK = struct.Struct("<QQQII")          # start, end, uncompressed size, crc, compression length
# a record header that can start a resynchronization: opcode, then a length < 2**40 bytes (a
# lookahead: candidates may overlap)
_CANDIDATE = re.compile(rb"(?=[\x02\x06\x07\x0c\x0f][\x00-\xff]{5}\x00\x00\x00)", re.DOTALL)
# bytes that chunk candidates may cost (compressed + declared uncompressed) while resynchronizing:
# 4 times the file plus 64 MiB, so that overlapping fake chunk headers cannot make the work quadratic
RESYNC_BUDGET = (4, 64 << 20)


@dataclass
class Lost:
    """A damaged stretch of the source: what was skipped there."""

    start: int                   # [byte] where the damage starts
    end: int                     # [byte] where reading resumed (the file size if it did not)
    reason: str
    messages: int | None = None  # messages it held (None: unknown)
    first_ns: int | None = None  # [ns] log time span of those messages, when known
    last_ns: int | None = None

    def describe(self) -> str:
        n = "an unknown number of" if self.messages is None else str(self.messages)
        when = (f", log time {self.first_ns / 1e9:.3f} .. {self.last_ns / 1e9:.3f} s"
                if self.first_ns is not None and self.last_ns is not None else "")
        return f"bytes {self.start}..{self.end}: {n} messages{when} ({self.reason})"

    def to_dict(self) -> dict[str, Any]:
        return {"start": self.start, "end": self.end, "messages": self.messages, "first_ns": self.first_ns,
                "last_ns": self.last_ns, "reason": self.reason}


@dataclass
class RecoverResult:
    kept: int
    channels: int
    stopped_at: int | None          # [byte] first damaged record or where the file is cut (None: whole)
    reason: str
    lost: list[Lost] = field(default_factory=list)   # the damaged stretches, in file order
    orphaned: int = 0               # messages dropped: their channel's or schema's record is lost

    @property
    def lost_messages(self) -> int | None:
        """Messages lost in all (None when a damaged stretch's count is unknown)."""
        counts = [x.messages for x in self.lost]
        return None if None in counts else sum(counts) + self.orphaned  # type: ignore[arg-type]

    def describe(self) -> str:
        """One line: kept, lost and where."""
        head = f"recovered {self.kept} messages on {self.channels} channel(s)"
        if not self.lost and not self.orphaned:
            return f"{head} ({self.reason})"
        n = self.lost_messages
        parts = [x.describe() for x in self.lost]
        if self.orphaned:
            parts.append(f"{self.orphaned} messages of channels whose channel or schema record is lost")
        return (f"{head}; {'an unknown number of' if n is None else n} messages lost: " + "; ".join(parts))


def recover(src: str | pathlib.Path, dst: str | pathlib.Path) -> RecoverResult:
    """Rebuild ``dst`` from the damaged log ``src`` (see the module docstring); LogError, naming the
    file, on an unreadable source or an output that cannot be written (no ``dst`` is left then,
    nor a ``.part``)."""
    src, dst = pathlib.Path(src), pathlib.Path(dst)
    if not src.exists():
        raise LogError(f"{src}: no such log")
    if dst.exists() and src.resolve() == dst.resolve():
        raise LogError(f"{dst}: the output must be another file than the damaged log")
    try:
        with open(src, "rb") as f:
            if f.read(8)[:5] != MAGIC[:5]:
                raise LogError(f"{src}: not an MCAP file")
            with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
                return _write(src, dst, data)
    except IsADirectoryError:
        raise LogError(f"{src}: is a directory, not a log") from None
    except PermissionError as exc:
        raise LogError(f"{src}: cannot read ({exc.strerror})") from None


def _write(src: pathlib.Path, dst: pathlib.Path, data) -> RecoverResult:
    tmp = dst.with_name(dst.name + ".part")
    try:
        dst.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as out:
            walk = _Walk(data, out)
            walk.run()
            walk.counts()
            walk.finish(src)
        tmp.replace(dst)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise LogError(f"{dst}: cannot write the recovered log ({exc.strerror or exc})") from None
    return walk.result()


# ---------------------------------------------------------------------------------------------
# record bodies (MCAP specification), parsed exactly: a body that does not end where its length
# says raises ValueError

class _Body:
    def __init__(self, buf, start: int, end: int):
        self.buf, self.pos, self.end = buf, start, end

    def take(self, fmt: struct.Struct) -> tuple:
        if self.pos + fmt.size > self.end:
            raise ValueError("record overruns its length")
        v = fmt.unpack_from(self.buf, self.pos)
        self.pos += fmt.size
        return v

    def raw(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise ValueError("record overruns its length")
        b = bytes(self.buf[self.pos: self.pos + n])
        self.pos += n
        return b

    def string(self) -> str:
        return self.raw(self.take(_U32)[0]).decode()

    def mapping(self) -> dict[str, str]:
        (size,) = self.take(_U32)
        end = self.pos + size
        if end > self.end:
            raise ValueError("map overruns its record")
        sub, out = _Body(self.buf, self.pos, end), {}
        while sub.pos < end:
            k = sub.string()
            out[k] = sub.string()
        self.pos = end
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise ValueError(f"{self.end - self.pos} bytes left over in the record")


_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


def _schema(b: _Body) -> tuple[int, str, str, bytes]:
    (sid,) = b.take(_U16)
    name, enc = b.string(), b.string()
    sdata = b.raw(b.take(_U32)[0])
    b.done()
    return sid, name, enc, sdata


def _channel(b: _Body) -> tuple[int, int, str, str, dict[str, str]]:
    cid, sid = b.take(_U16)[0], b.take(_U16)[0]
    topic, enc = b.string(), b.string()
    meta = b.mapping()
    b.done()
    return cid, sid, topic, enc, meta


def _chunk_index(b: _Body) -> tuple[int, dict[int, int]]:
    """(chunk start [byte], {channel: message index record's byte}) of a chunk index record."""
    b.take(_U64)
    b.take(_U64)
    (start,) = b.take(_U64)
    b.take(_U64)
    (size,) = b.take(_U32)
    if size % 10:
        raise ValueError("message index offsets are 10 bytes each")
    offsets = dict(struct.iter_unpack("<HQ", b.raw(size)))
    return start, offsets


def _metadata(b: _Body) -> tuple[str, dict[str, str]]:
    name = b.string()
    meta = b.mapping()
    b.done()
    return name, meta


def _message_index(b: _Body) -> tuple[int, list[int]]:
    (cid,) = b.take(_U16)
    (n,) = b.take(_U32)
    if n % 16:
        raise ValueError("message index entries are 16 bytes each")
    arr = b.raw(n)
    b.done()
    return cid, list(struct.unpack(f"<{n // 8}Q", arr)[0::2])


def _chunk_records(buf, start: int, end: int, spend=None) -> bytes:
    """The decompressed, CRC-checked records of the chunk whose body is buf[start:end];
    ``spend(nbytes)`` is called once the header is consistent, before the decompression."""
    b = _Body(buf, start, end)
    _, _, size, crc, clen = b.take(_CHUNK)
    comp = b.raw(clen).decode()
    (rlen,) = b.take(_U64)
    if comp not in ("", "zstd", "lz4"):
        raise ValueError(f"unknown chunk compression {comp!r}")
    if b.pos + rlen != end:
        raise ValueError("the chunk's records do not end where the chunk does")
    if spend is not None:
        spend(rlen + size)
    records = decompress_chunk(comp, buf[b.pos: end], size)
    if crc and zlib.crc32(records) != crc:
        raise ValueError("CRC mismatch")
    return records


# ---------------------------------------------------------------------------------------------

class _Walk:
    """One pass over the source's records, writing what is whole to ``out`` as it goes."""

    def __init__(self, data, out):
        self.data, self.n = data, len(data)
        self.out = out
        self.w: McapWriter | None = None
        self.profile = "ros2"
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[int, str, str, dict[str, str]]] = {}
        self.sid_out: dict[int, int] = {}
        self.cid_out: dict[int, int] = {}
        self.kept = 0
        self.orphaned = 0
        self.lost: list[Lost] = []
        self.counting: Lost | None = None    # a bad chunk whose message indexes are being read
        self.summary_meta: dict[str, str] = {}
        self.spent = 0                       # [bytes] of chunk candidates tried (see RESYNC_BUDGET)
        self.cut: int | None = None          # [byte] where the file ends without its summary
        self.footer_ok = False
        self.chunk_index: dict[int, dict[int, int]] = {}   # chunk start [byte] -> its message indexes
        self._summary_section()

    # -- the summary section: schemas and channels, if its CRC passes --------------------------
    def _summary_section(self) -> None:
        d, n = self.data, self.n
        foot = n - 8 - 9 - 20
        if foot < 8 or d[n - 8: n] != MAGIC or d[foot] != OP_FOOTER:
            return
        start, _, crc = struct.unpack_from("<QQI", d, foot + 9)
        if not 8 <= start <= foot or (crc and zlib.crc32(d[start: foot + 9 + 16]) != crc):
            return
        self.footer_ok = True
        pos = start
        try:
            while pos < foot:
                op, length = RECORD.unpack_from(d, pos)
                end = pos + 9 + length
                if end > foot:
                    return
                if op == OP_SCHEMA:
                    self._add_schema(*_schema(_Body(d, pos + 9, end)))
                elif op == OP_CHANNEL:
                    cid, sid, topic, enc, meta = _channel(_Body(d, pos + 9, end))
                    self.channels.setdefault(cid, (sid, topic, enc, meta))
                elif op == OP_CHUNK_INDEX:
                    chunk_at, offsets = _chunk_index(_Body(d, pos + 9, end))
                    self.chunk_index[chunk_at] = offsets
                pos = end
        except (ValueError, struct.error, UnicodeDecodeError):
            return

    def _count_from_summary(self, x: Lost) -> None:
        """How many messages a damaged stretch held, from the summary's chunk index (the chunks
        that start in it) and their message index records; left as is if one does not parse."""
        if not self.footer_ok or not self.chunk_index:
            return
        n, times = 0, []
        for start, offsets in self.chunk_index.items():
            if not x.start <= start < x.end:
                continue
            for off in offsets.values():
                try:
                    op, length = RECORD.unpack_from(self.data, off)
                    if op != OP_MESSAGE_INDEX:
                        return
                    _, t = _message_index(_Body(self.data, off + 9, off + 9 + length))
                except (ValueError, struct.error):
                    return
                n += len(t)
                times += t
        x.messages = n
        x.first_ns, x.last_ns = (min(times), max(times)) if times else (None, None)

    # -- the walk ----------------------------------------------------------------------------
    def run(self) -> None:
        pos = 8
        while pos < self.n:
            if pos + 9 > self.n:
                self._damage(pos, self.n, None, "the file is cut inside a record header")
                return
            op, length = RECORD.unpack_from(self.data, pos)
            end = pos + 9 + length
            if op in (OP_DATA_END, OP_FOOTER) and end <= self.n:
                self._stop_counting()
                if not self.footer_ok:
                    self.cut = self.n
                return
            try:
                ok = self._record(op, pos, end)
                why = (f"{_opname(op)} record runs past the end of the file" if end > self.n
                       else f"unknown opcode 0x{op:02x}")
            except (ValueError, struct.error, UnicodeDecodeError) as exc:
                ok, why = False, f"{_opname(op)} record: {exc}"
            if ok:
                pos = end
                continue
            if end <= self.n and op in _KNOWN and self._plausible(end):
                self._damage(pos, end, op, why)      # its length is right: skip just this record
                pos = end
                continue
            nxt = self._resync(pos + 1)
            self._damage(pos, self.n if nxt is None else nxt, op if op == OP_CHUNK else None, why)
            if nxt is None:
                break
            pos = nxt
        else:
            self.cut = self.n
        self._stop_counting()

    def counts(self) -> None:
        """Settle each damaged stretch's message count with the summary's chunk index."""
        for x in self.lost:
            self._count_from_summary(x)

    def _record(self, op: int, pos: int, end: int) -> bool:
        """Handle one top-level record; False if it is not whole (raises ValueError on a bad body)."""
        if end > self.n or not (op in _KNOWN or op >= 0x80):
            return False
        d, body = self.data, _Body(self.data, pos + 9, end)
        if op == OP_MESSAGE_INDEX:
            self._count(*_message_index(body))
            return True
        self._stop_counting()
        if op == OP_HEADER:
            self.profile = body.string()
        elif op == OP_SCHEMA:
            self._add_schema(*_schema(body))
        elif op == OP_CHANNEL:
            self._add_channel(*_channel(body))
        elif op == OP_MESSAGE:
            self._write_messages([_message(d, pos, end)])
        elif op == OP_CHUNK:
            self._chunk(_chunk_records(d, pos + 9, end))
        elif op == OP_METADATA:
            name, meta = _metadata(body)
            if name == "dataflow.summary":
                self.summary_meta = meta
            else:
                self._writer().add_metadata(name, meta)
        return True

    def _chunk(self, records: bytes) -> None:
        """The chunk's schemas, channels and messages: all of them, or none if a record is bad."""
        pos, n, msgs, defs = 0, len(records), [], []
        while pos < n:
            op, length = RECORD.unpack_from(records, pos)
            end = pos + 9 + length
            if end > n:
                raise ValueError("a record overruns its chunk")
            if op == OP_MESSAGE:
                msgs.append(_message(records, pos, end))
            elif op == OP_SCHEMA:
                defs.append((self._add_schema, _schema(_Body(records, pos + 9, end))))
            elif op == OP_CHANNEL:
                defs.append((self._add_channel, _channel(_Body(records, pos + 9, end))))
            pos = end
        for add, args in defs:
            add(*args)
        self._write_messages(msgs)

    def _write_messages(self, msgs: list[tuple[int, int, int, int, bytes]]) -> None:
        for cid, seq, lt, pt, data in msgs:
            out = self._out_channel(cid)
            if out is None:
                self.orphaned += 1
                continue
            self._writer().add_message(out, lt, data, pt, seq)
            self.kept += 1

    # -- schemas and channels, registered in the output when first needed ----------------------
    def _add_schema(self, sid: int, name: str, enc: str, sdata: bytes) -> None:
        self.schemas.setdefault(sid, (name, enc, sdata))

    def _add_channel(self, cid: int, sid: int, topic: str, enc: str, meta: dict[str, str]) -> None:
        self.channels.setdefault(cid, (sid, topic, enc, meta))
        self._out_channel(cid)

    def _out_channel(self, cid: int) -> int | None:
        w = self._writer()                   # first: it registers the summary's channels
        out = self.cid_out.get(cid)
        if out is not None or cid not in self.channels:
            return out
        sid, topic, enc, meta = self.channels[cid]
        if sid != 0 and sid not in self.schemas:
            return None
        if sid != 0 and sid not in self.sid_out:
            name, senc, sdata = self.schemas[sid]
            self.sid_out[sid] = w.register_schema(name, senc, sdata)
        out = self.cid_out[cid] = w.register_channel(topic, enc, self.sid_out.get(sid, 0), meta)
        return out

    def _writer(self) -> McapWriter:
        if self.w is None:
            self.w = McapWriter(self.out, compression="zstd", profile=self.profile, library="dataflow recover")
            for cid in sorted(self.channels):    # from the summary section: every channel of the log
                self._out_channel(cid)
        return self.w

    # -- damage ------------------------------------------------------------------------------
    def _damage(self, pos: int, end: int, op: int | None, why: str) -> None:
        """Bytes pos..end skipped: a record ``op`` whose length was right (its messages: 0 for a
        record that holds none, a chunk's from the message indexes that follow), or a stretch
        that does not parse (``op`` None, or a chunk: unknown unless message indexes follow)."""
        self._stop_counting(cut_short=True)
        known = 0 if op not in (None, OP_CHUNK, OP_MESSAGE) else (1 if op == OP_MESSAGE else None)
        x = Lost(pos, end, why, known)
        self.lost.append(x)
        if op == OP_CHUNK:
            self.counting = x
        if end >= self.n:
            self.cut = pos

    def _count(self, cid: int, times: list[int]) -> None:
        """A message index after a bad chunk: how many messages it held, and when."""
        x = self.counting
        if x is None or not times:
            return
        x.messages = (x.messages or 0) + len(times)
        x.first_ns = min(times) if x.first_ns is None else min(x.first_ns, min(times))
        x.last_ns = max(times) if x.last_ns is None else max(x.last_ns, max(times))

    def _stop_counting(self, cut_short: bool = False) -> None:
        if self.counting is not None and cut_short:
            self.counting.messages = None   # its message indexes may be in the damage that follows
        self.counting = None

    def _spend(self, nbytes: int) -> None:
        self.spent += nbytes
        if self.spent > RESYNC_BUDGET[0] * self.n + RESYNC_BUDGET[1]:
            raise ValueError("the resynchronization budget is spent")

    def _resync(self, start: int) -> int | None:
        """The byte of the next plausible record at or after ``start`` (None: none)."""
        for m in _CANDIDATE.finditer(self.data, start):
            if self._plausible(m.start()):
                return m.start()
        return None

    def _plausible(self, pos: int) -> bool:
        """Whether a whole record that the walk can take starts at ``pos``."""
        d, n = self.data, self.n
        if pos + 9 > n:
            return pos == n
        op, length = RECORD.unpack_from(d, pos)
        end = pos + 9 + length
        if end > n:
            return False
        body = _Body(d, pos + 9, end)
        try:
            if op == OP_CHUNK:
                _chunk_records(d, pos + 9, end, self._spend)
            elif op == OP_MESSAGE_INDEX:
                _message_index(body)
            elif op == OP_METADATA:
                _metadata(body)
            elif op == OP_DATA_END:
                return length == 4
            elif op == OP_FOOTER:
                return length == 20 and end + 8 == n and d[end: n] == MAGIC
            else:
                return False
        except (ValueError, struct.error, UnicodeDecodeError):
            return False
        return True

    # -- the end -----------------------------------------------------------------------------
    def finish(self, src: pathlib.Path) -> None:
        w = self._writer()
        meta = {"status": "recovered", "messages": str(self.kept), "source": str(src),
                "reason": self.reason(), "lost": json.dumps([x.to_dict() for x in self.lost]),
                "orphaned": str(self.orphaned)}
        if "status" in self.summary_meta:
            meta["source_status"] = self.summary_meta["status"]
        w.add_metadata("dataflow.summary", meta)
        w.finish()

    def reason(self) -> str:
        if self.lost:
            return self.lost[0].reason
        if self.cut is not None:
            return f"the file ends at byte {self.cut} without its summary section"
        return "the file was whole"

    def result(self) -> RecoverResult:
        starts = [x.start for x in self.lost] + ([self.cut] if self.cut is not None else [])
        return RecoverResult(self.kept, len(self.cid_out), min(starts, default=None), self.reason(),
                             list(self.lost), self.orphaned)


def _message(buf, pos: int, end: int) -> tuple[int, int, int, int, bytes]:
    """(channel, sequence, log_time, publish_time, data) of the message record at buf[pos:end]."""
    if end - pos < 9 + MESSAGE.size:
        raise ValueError("message record shorter than its header")
    cid, seq, lt, pt = MESSAGE.unpack_from(buf, pos + 9)
    return cid, seq, lt, pt, bytes(buf[pos + 9 + MESSAGE.size: end])


def _opname(op: int) -> str:
    names = {OP_HEADER: "header", OP_FOOTER: "footer", OP_SCHEMA: "schema", OP_CHANNEL: "channel",
             OP_MESSAGE: "message", OP_CHUNK: "chunk", OP_MESSAGE_INDEX: "message index",
             OP_METADATA: "metadata", OP_DATA_END: "data end"}
    return names.get(op, f"0x{op:02x}")
