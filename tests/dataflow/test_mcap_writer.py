"""The lean MCAP writer against the reference reader of the mcap package."""

import io

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from dataflow.mcap_writer import McapWriter


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_files_read_back_with_the_mcap_package(compression):
    b = io.BytesIO()
    w = McapWriter(b, chunk_size=4096, compression=compression, profile="ros2")
    sid = w.register_schema("p/msg/A", "ros2msg", b"float64 x\n")
    a = w.register_channel("a/x", "cdr", sid)
    c = w.register_channel("b/y", "cdr", sid, {"k": "v"})
    w.add_metadata("dataflow.run", {"graph": "g"})
    for i in range(3000):
        w.add_message(a, i * 1000, b"\x00\x01\x00\x00" + i.to_bytes(8, "little"), i * 1000 + 7, i)
        if i % 3 == 0:
            w.add_message(c, i * 1000 + 5, b"hello", i * 1000, i // 3)
    w.add_metadata("dataflow.summary", {"status": "ok"})
    w.finish()
    b.seek(0)
    r = make_reader(b)
    s = r.get_summary()
    assert s.statistics.message_count == 4000
    assert s.statistics.channel_message_counts == {0: 3000, 1: 1000}
    assert (s.statistics.message_start_time, s.statistics.message_end_time) == (0, 2_999_000)
    assert len(s.chunk_indexes) > 10 and s.channels[1].metadata == {"k": "v"}
    assert [m.name for m in r.iter_metadata()] == ["dataflow.run", "dataflow.summary"]
    msgs = list(r.iter_messages(log_time_order=True))
    assert [m.sequence for _, ch, m in msgs if ch.topic == "a/x"] == list(range(3000))
    assert (msgs[0][2].publish_time, msgs[1][2].publish_time) == (7, 0)
    # a time window is read through the chunk index
    win = list(r.iter_messages(starting_at=1_000_000, ending_before=1_100_000))
    assert len(win) == 100 + 33     # i = 1000..1099, and the multiples of 3 among them
    # every record, CRCs checked
    b.seek(0)
    assert sum(1 for _ in StreamReader(b, validate_crcs=True).records) > 4000


def _write_sample_file(stream, **kw) -> McapWriter:
    w = McapWriter(stream, chunk_size=4096, profile="ros2", **kw)
    sid = w.register_schema("p/msg/A", "ros2msg", b"float64 x\n")
    a = w.register_channel("a/x", "cdr", sid)
    w.add_metadata("dataflow.run", {"graph": "g"})
    for i in range(5000):
        w.add_message(a, i * 1000, i.to_bytes(8, "little") * 3, i * 1000, i)
        if i == 2500:
            w.add_metadata("middle", {"i": str(i)})
    w.add_metadata("dataflow.summary", {"status": "ok"})
    w.finish()
    return w


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_the_writer_thread_writes_the_same_bytes(compression):
    """Chunks compressed and written off the caller's thread: the file is byte for byte the same."""
    sync, bg = io.BytesIO(), io.BytesIO()
    _write_sample_file(sync, compression=compression)
    w = _write_sample_file(bg, compression=compression, background=True)
    assert w._thread is None                           # ended by finish
    assert bg.getvalue() == sync.getvalue()
    assert len(list(make_reader(io.BytesIO(bg.getvalue())).iter_messages())) == 5000


class _FillsUp(io.RawIOBase):
    """A stream that takes ``room`` bytes, then fails every write with ENOSPC."""

    def __init__(self, room: int):
        self.room, self.got = room, bytearray()

    def writable(self):
        return True

    def write(self, b):
        import errno
        if len(self.got) + len(b) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.got += b
        return len(b)


def test_an_error_of_the_writer_thread_is_raised_by_the_next_call_and_by_finish():
    f = _FillsUp(room=20_000)
    w = McapWriter(f, chunk_size=4096, compression="none", background=True)
    a = w.register_channel("a/x", "cdr", w.register_schema("p/msg/A", "ros2msg", b"float64 x\n"))
    with pytest.raises(OSError, match="No space left on device") as first:
        for i in range(100_000):                       # bounded: the disk fills up after ~5 chunks
            w.add_message(a, i, b"x" * 64, i)
    with pytest.raises(OSError) as again:
        w.finish()
    assert again.value is first.value                  # the same failure, not a second one
    assert w._thread is None
    assert len(f.got) <= 20_000 and f.got.startswith(b"\x89MCAP0\r\n")
