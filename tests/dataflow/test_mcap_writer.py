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
