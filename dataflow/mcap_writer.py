"""A lean MCAP writer for the recorder's hot path.

The ``mcap`` package's writer builds a record object and walks a generic builder per message
(about 4 us a message here, a third of a single-process SIL tick).  This one appends each
message to the chunk buffer with one ``struct`` call and writes the same format: chunked
(zstd, lz4 or none), with message indexes, a summary section (schemas, channels, statistics,
chunk and metadata indexes, summary offsets) and CRCs, as the MCAP specification lays it out.
Files are read back by the ``mcap`` package's reader in the tests.  Schemas and channels go into
the data section before any chunk, so a file cut short still says what its messages are.

A chunk is closed when its uncompressed records reach ``chunk_size`` bytes or, if
``chunk_duration`` is given, when a message is published ``chunk_duration`` [ns] or more after the
chunk's first one: what a killed writer loses (the chunk it was building) is bounded by both.
The statistics list message counts only for channels that have messages, as the ``mcap``
package's writers do (MCAP checkers reject a count of 0 for a channel no message uses).

With ``background=True`` (the recorder's choice in realtime mode) a closed chunk is compressed and written by a
writer thread, off the caller's path: zstd, lz4, CRC and file writes release the GIL, so a
realtime tick no longer waits for the few milliseconds a 1 MiB chunk takes.  The caller only
appends messages to the chunk being built.  Everything written after the first chunk (chunks,
metadata, the summary) goes through the thread in order, so the file's bytes are the same as
without it; what is written before (header, schemas, channels, the first metadata: the set-up)
is written at once, so a file that cannot be written fails in set-up.  At most ``QUEUE`` closed
chunks wait for the thread (the caller blocks beyond: lossless, bounded memory); a killed
process loses those and the chunk being built.  An error of the thread (a full disk) is raised
by the caller's next call (:meth:`check`, :meth:`add_message` when it closes a chunk,
:meth:`add_metadata`, :meth:`finish`), always the same exception.
"""

from __future__ import annotations

import os
import queue
import struct
import threading
import zlib
from typing import BinaryIO

__all__ = ["McapWriter"]

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_MSG = struct.Struct("<BQHIQQ")       # opcode, length, channel, sequence, log_time, publish_time
_REC = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_NEVER = 1 << 64      # a publish time no message reaches
QUEUE = 2             # closed chunks that may wait for the writer thread
NICE = 10             # the writer thread's nice value (Linux), above the process's 0


def _str(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _bytes(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _map_ss(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in sorted(d.items()))
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


class McapWriter:
    """Write an MCAP file to a binary stream (call :meth:`finish` to write the summary)."""

    def __init__(self, stream: BinaryIO, *, chunk_size: int = 1 << 20, compression: str = "zstd",
                 profile: str = "", library: str = "dataflow", chunk_duration: int | None = None,
                 background: bool = False):
        if compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"unknown compression {compression!r}")
        if chunk_duration is not None and chunk_duration <= 0:
            raise ValueError(f"chunk_duration must be > 0 ns, got {chunk_duration!r}")
        self.f = stream
        self.chunk_size = chunk_size
        self.chunk_duration = chunk_duration     # [ns] of publish time, None: no time bound
        self._flush_at = _NEVER                  # [ns] publish time that closes the chunk being built
        self.compression = "" if compression == "none" else compression
        if compression == "zstd":
            import zstandard
            self._compress = zstandard.ZstdCompressor(level=3).compress
        elif compression == "lz4":
            import lz4.frame
            self._compress = lz4.frame.compress
        else:
            self._compress = None
        self.pos = 0
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._n_schemas = 0
        self._channel_ids: list[int] = []
        self._n_metadata = 0
        self._n_chunks = 0
        self._n_messages = 0
        self._t0: int | None = None
        self._t1 = 0
        self._buf = bytearray()
        self._index: dict[int, list[int]] = {}
        self._crc = 0
        self._finished = False
        self.background = background
        self._jobs: queue.Queue | None = None    # the writer thread's work, once it runs
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None  # what the writer thread met (raised by the caller)
        self._write(MAGIC)
        self._write(_record(OP_HEADER, _str(profile) + _str(library)))

    def _write(self, b: bytes) -> None:
        self._put(b)
        self._crc = zlib.crc32(b, self._crc)
        self.pos += len(b)

    def _put(self, b: bytes) -> None:
        """All of ``b``: an unbuffered file may take part of it (a disk that fills up), and
        says so by the count it returns rather than by an error."""
        n = self.f.write(b)
        if n is None or n == len(b):
            return
        view = memoryview(b)
        while n < len(b):   # the next write raises (ENOSPC) when no byte fits
            got = self.f.write(view[n:])
            if not got:
                import errno
                import os
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            n += got

    # ----- the writer thread ----------------------------------------------------------------
    def _submit(self, fn, *args) -> None:
        """Run ``fn(*args)`` now, or in order on the writer thread once it runs."""
        self.check()
        if self._thread is None:
            fn(*args)
            return
        while True:     # a full queue waits for the thread, unless the thread has failed
            try:
                self._jobs.put((fn, args), timeout=0.1)
                return
            except queue.Full:
                self.check()

    def _start_thread(self) -> None:
        self._jobs = queue.Queue(maxsize=QUEUE)
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        try:    # Linux: a thread's own nice value; the tick's threads come first when cores are short
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), NICE)
        except (AttributeError, OSError):
            pass
        jobs = self._jobs
        while True:
            job = jobs.get()
            if job is None:
                return
            if self._error is None:      # after a failure the rest is dropped (the file is cut there)
                try:
                    job[0](*job[1])
                except BaseException as e:  # noqa: BLE001  (raised again by the caller)
                    self._error = e

    def check(self) -> None:
        """Raise what the writer thread met, if anything."""
        if self._error is not None:
            raise self._error

    def _join(self) -> None:
        if self._thread is not None:
            self._jobs.put(None)
            self._thread.join()
            self._thread = None

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._n_schemas += 1
        sid = self._n_schemas
        rec = _record(OP_SCHEMA, _U16.pack(sid) + _str(name) + _str(encoding) + _bytes(data))
        self._schemas.append(rec)
        self._submit(self._write, rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channel_ids)
        self._channel_ids.append(cid)
        rec = _record(OP_CHANNEL, _U16.pack(cid) + _U16.pack(schema_id) + _str(topic) + _str(message_encoding)
                      + _map_ss(metadata or {}))
        self._channels.append(rec)
        self._counts[cid] = 0
        self._submit(self._write, rec)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        if publish_time >= self._flush_at:       # the chunk spans chunk_duration of publish time
            self._flush_chunk()
        buf = self._buf
        if not buf and self.chunk_duration is not None:
            self._flush_at = publish_time + self.chunk_duration
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append(log_time)
        idx.append(len(buf))
        buf += _MSG.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF, log_time, publish_time)
        buf += data
        if len(buf) >= self.chunk_size:
            self._flush_chunk()

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        self._flush_chunk()
        rec = _record(OP_METADATA, _str(name) + _map_ss(metadata))
        self._n_metadata += 1
        self._submit(self._write_metadata, name, rec)

    def _write_metadata(self, name: str, rec: bytes) -> None:
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, _U64.pack(self.pos) + _U64.pack(len(rec))
                                              + _str(name)))
        self._write(rec)

    def _flush_chunk(self) -> None:
        """Close the chunk being built and hand it to the file side (now, or the writer thread)."""
        buf = self._buf
        if not buf:
            return
        job = (buf, self._index)
        self._buf = bytearray()
        self._index = {}
        self._flush_at = _NEVER
        if self.background and self._thread is None and not self._finished:
            self._start_thread()      # the set-up is written: from the first chunk on, off the caller
        self._submit(self._write_chunk, *job)

    def _write_chunk(self, buf: bytearray, index: dict[int, list[int]]) -> None:
        raw = buf       # (no copy: the caller builds the next chunk in a new bytearray)
        # the chunk's first and last log time, from its index (log time, offset, log time, ...):
        # here, once a chunk (and off the tick's path with a writer thread), not per message
        c0 = min(min(entries[0::2]) for entries in index.values())
        c1 = max(max(entries[0::2]) for entries in index.values())
        data = self._compress(raw) if self._compress else raw
        body = (_U64.pack(c0) + _U64.pack(c1) + _U64.pack(len(raw)) + _U32.pack(zlib.crc32(raw))
                + _str(self.compression) + _U64.pack(len(data)))
        chunk_start = self.pos
        head = _REC.pack(OP_CHUNK, len(body) + len(data)) + body
        chunk_len = len(head) + len(data)
        # the chunk and its message indexes in one write: each write (and CRC) releases the GIL,
        # and a writer thread takes it back from the tick's thread each time
        parts = [head, data]
        at = idx_start = chunk_start + chunk_len
        offsets = []
        for cid in sorted(index):
            entries = index[cid]
            n = len(entries) // 2
            self._counts[cid] += n
            self._n_messages += n
            arr = struct.pack(f"<{len(entries)}Q", *entries)
            offsets.append((cid, at))
            rec = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(arr)) + arr)
            parts.append(rec)
            at += len(rec)
        self._write(b"".join(parts))
        idx_len = self.pos - idx_start
        offs = b"".join(_U16.pack(c) + _U64.pack(o) for c, o in offsets)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, _U64.pack(c0) + _U64.pack(c1) + _U64.pack(chunk_start)
                                           + _U64.pack(chunk_len) + _U32.pack(len(offs)) + offs
                                           + _U64.pack(idx_len) + _str(self.compression)
                                           + _U64.pack(len(data)) + _U64.pack(len(raw))))
        self._n_chunks += 1
        if self._t0 is None or c0 < self._t0:
            self._t0 = c0
        self._t1 = max(self._t1, c1)

    def finish(self) -> None:
        """Write the last chunk and the summary; with a writer thread, wait for it and end it."""
        if self._finished:
            self.check()
            return
        self._finished = True
        try:
            self._flush_chunk()
            self._submit(self._write_summary)
        finally:
            self._join()
        self.check()

    def _write_summary(self) -> None:
        self._write(_record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self.pos
        scrc = 0
        groups = []

        def put(op_group: int, recs: list[bytes]) -> None:
            nonlocal scrc
            if not recs:
                return
            start = self.pos
            for r in recs:
                self._put(r)
                scrc = zlib.crc32(r, scrc)
                self.pos += len(r)
            groups.append((op_group, start, self.pos - start))

        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in sorted(self._counts.items()) if n)
        stats = _record(OP_STATISTICS, _U64.pack(self._n_messages) + _U16.pack(self._n_schemas)
                        + _U32.pack(len(self._channel_ids)) + _U32.pack(0) + _U32.pack(self._n_metadata)
                        + _U32.pack(self._n_chunks) + _U64.pack(self._t0 or 0) + _U64.pack(self._t1)
                        + _U32.pack(len(counts)) + counts)
        put(OP_SCHEMA, self._schemas)
        put(OP_CHANNEL, self._channels)
        put(OP_STATISTICS, [stats])
        put(OP_CHUNK_INDEX, self._chunk_indexes)
        put(OP_METADATA_INDEX, self._metadata_indexes)
        offset_start = self.pos
        put(-1, [_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, s, n)) for op, s, n in list(groups)])
        footer_head = _REC.pack(OP_FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(offset_start)
        scrc = zlib.crc32(footer_head, scrc)
        self._put(footer_head + _U32.pack(scrc) + MAGIC)
        self.pos += len(footer_head) + 4 + len(MAGIC)
