"""Logs that are damaged, sparse or written by other tools: info, compare, report, recover."""

import hashlib
import io
import json
import os
import pathlib
import re
import resource
import signal
import struct
import subprocess
import sys
from dataclasses import dataclass
from importlib import metadata

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from dataflow import Component, Input, Message
from dataflow.cli import main
from dataflow.compare import compare_logs
from dataflow.graph import GraphError, load_graph, parse_graph
from dataflow.log import LogError, iter_samples, log_info, read_topic
from dataflow.mcap_read import fast_messages
from dataflow.mcap_writer import QUEUE, McapWriter
from dataflow.recover import recover
from dataflow.runtime import run_metadata
from dataflow.single import run_single
from tests.kit import Num
from tests.kit import log_messages

ROOT = pathlib.Path(__file__).resolve().parents[2]
HEADER = b"\x00\x01\x00\x00"


class Trio(Message):
    a: float = 0.0
    b: float = 0.0
    ok: bool = False        # 21 bytes with the header: ROS 2's serializers pad it to 24


def _num(v: float) -> bytes:
    return HEADER + struct.pack("<d", v)


def _records(data: bytes, start: int = 8):
    """(opcode, offset, length) of the top-level records of an MCAP file."""
    out, pos = [], start
    while pos + 9 <= len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, length))
        pos += 9 + length
    return out


# -- dataflow info: a topic's rate ----------------------------------------------------------------

def _sparse_log(path, writer):
    """One chunk over 0..10 s: 'steady' at 200 Hz throughout, 'burst' at 100 Hz from 4 s to 5 s."""
    with open(path, "wb") as f:
        if writer == "dataflow":
            w = McapWriter(f, profile="ros2")
            sid = w.register_schema(Num.schema_name, "ros2msg", Num.schema_text.encode())
            steady, burst = w.register_channel("steady", "cdr", sid), w.register_channel("burst", "cdr", sid)
            add = w.add_message
        else:   # the mcap package's writer, without message indexes
            from mcap.writer import IndexType, Writer
            w = Writer(f, index_types=IndexType.CHUNK | IndexType.METADATA)
            w.start("ros2", "test")
            sid = w.register_schema(Num.schema_name, "ros2msg", Num.schema_text.encode())
            steady, burst = w.register_channel("steady", "cdr", sid), w.register_channel("burst", "cdr", sid)

            def add(cid, t, data, pt, seq):
                w.add_message(cid, t, data, pt, seq)
        for k in range(2001):
            t = k * 5_000_000
            add(steady, t, _num(k), t, k)
            if 4_000_000_000 <= t <= 5_000_000_000 and k % 2 == 0:
                add(burst, t, _num(k), t, k)
        w.finish()


@pytest.mark.parametrize("writer", ["dataflow", "mcap-without-message-indexes"])
def test_info_gives_a_sparse_topic_the_rate_of_its_own_messages(tmp_path, writer, capsys):
    p = tmp_path / "sparse.mcap"
    _sparse_log(p, writer)
    with open(p, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) == 1     # sparse within one chunk
    info = log_info(p)
    burst, steady = info.topics["burst"], info.topics["steady"]
    assert (burst.count, burst.first, burst.last) == (101, 4_000_000_000, 5_000_000_000)
    assert burst.rate_hz == 100.0           # the chunk's bounds (0..10 s) would say 10 Hz
    assert steady.rate_hz == 200.0
    assert main(["info", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["topics"]["burst"]["rate_hz"], d["topics"]["steady"]["rate_hz"]) == (100.0, 200.0)


# -- the writer's statistics and bytes --------------------------------------------------------------

def _golden(empty_channel: bool) -> bytes:
    b = io.BytesIO()
    w = McapWriter(b, chunk_size=2048, compression="none", profile="ros2", library="golden")
    sid = w.register_schema("tests/msg/Num", "ros2msg", b"float64 v\n")
    a = w.register_channel("a/out", "cdr", sid)
    if empty_channel:
        w.register_channel("b/none", "cdr", sid)
    c = w.register_channel("c/out", "cdr", sid, {"k": "v"})
    w.add_metadata("dataflow.run", {"graph": "g"})
    for i in range(500):
        w.add_message(a, i * 5_000_000, _num(i * 0.5), i * 5_000_000, i)
        if i % 4 == 0:
            w.add_message(c, i * 5_000_000, _num(-i), i * 5_000_000, i // 4)
    w.add_metadata("dataflow.summary", {"status": "completed"})
    w.finish()
    return b.getvalue()


def _sha(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def test_statistics_count_only_channels_with_messages():
    data = _golden(empty_channel=True)
    st = make_reader(io.BytesIO(data)).get_summary().statistics
    assert st.channel_count == 3 and st.channel_message_counts == {0: 500, 2: 125}


def test_the_writer_writes_the_bytes_it_wrote_before():
    """Uncompressed, every byte is the writer's.  Hashes from dataflow 0.1.0's writer: a log whose
    channels all have messages is the same file; with a channel without messages, the data
    section is the same and the summary differs by the 10-byte count entry (u16 channel, u64 0)
    dropped from the Statistics record, with the summary offsets and the footer after it."""
    assert _sha(_golden(False)) == "de882c2856b5ca12b628954a749255b7d192dcefb8c349d9b837b0868e5403c3"
    with_empty = _golden(True)
    foot = len(with_empty) - 8 - 29
    summary_start = struct.unpack_from("<Q", with_empty, foot + 9)[0]
    assert _sha(with_empty[:summary_start]) == "dfa9f5d2f311846a978f92923c3885a426b7d57dc2492c6a7f5625b372c35827"
    assert len(with_empty) == 40069 - 10


def test_a_chunk_spans_less_than_chunk_duration_of_publish_time():
    b = io.BytesIO()
    w = McapWriter(b, compression="none", chunk_duration=1_000_000_000)
    sid = w.register_schema("tests/msg/Num", "ros2msg", b"float64 v\n")
    c = w.register_channel("a", "cdr", sid)
    for k in range(2000):                       # 10 s at 200 Hz
        w.add_message(c, k * 5_000_000, _num(k), k * 5_000_000, k)
    w.finish()
    b.seek(0)
    spans = [(ci.message_start_time, ci.message_end_time) for ci in make_reader(b).get_summary().chunk_indexes]
    assert spans == [(s * 10**9, s * 10**9 + 995_000_000) for s in range(10)]
    with pytest.raises(ValueError, match="chunk_duration must be > 0 ns"):
        McapWriter(io.BytesIO(), chunk_duration=0)


@pytest.mark.parametrize("value, message", [
    ("0s", "record.chunk_duration: expected a duration > 0 such as 1s, got '0s'"),
    ("soon", "record.chunk_duration: expected a duration such as 5ms or 60s, got 'soon'"),
])
def test_a_bad_chunk_duration_is_rejected(value, message):
    text = f"name: g\nclock: {{period: 5ms, duration: 1s}}\nrecord: {{chunk_duration: {value}}}\n" \
           "components:\n  src: {type: tests.kit:Source}\n"
    with pytest.raises(GraphError, match=re.escape(message)):
        parse_graph(text, file="g.yaml")
    g = parse_graph(text.replace(value, "250ms"), file="g.yaml")
    assert g.components["recorder"].params.chunk_duration == 250_000_000


# -- messages from other writers: padding; schemas dataflow cannot decode ---------------------------

def _trio_log(path, pad: int):
    with open(path, "wb") as f:
        w = McapWriter(f, profile="ros2")
        sid = w.register_schema(Trio.schema_name, "ros2msg", Trio.schema_text.encode())
        c = w.register_channel("t/trio", "cdr", sid)
        for k in range(300):
            raw = Trio(a=k * 0.25, b=-k, ok=k % 3 == 0).to_bytes()
            w.add_message(c, k * 5_000_000, raw + bytes(pad), k * 5_000_000, k)
        w.finish()


def test_compare_and_read_accept_cdr_with_trailing_padding(tmp_path, capsys):
    a, b = tmp_path / "a.mcap", tmp_path / "padded.mcap"
    _trio_log(a, 0)
    _trio_log(b, 3)                              # 24 bytes each, as rmw_fastrtps writes them
    assert {len(r[3]) for r in fast_messages(b)["t/trio"]} == {24}
    assert read_topic(b, "t/trio") == read_topic(a, "t/trio")
    diffs = compare_logs(a, b)
    assert [(d.signal, d.n, d.max_abs, d.ok) for d in diffs] == [
        ("t/trio.a", 300, 0.0, True), ("t/trio.b", 300, 0.0, True), ("t/trio.ok", 300, 0.0, True)]
    assert main(["compare", str(a), str(b)]) == 0


def test_load_signals_reads_indexed_topics_as_arrays_the_same_as_record_by_record(tmp_path, monkeypatch):
    """The numpy path (message indexes, fixed sizes) gives the walk's arrays, field by field;
    a padded message sends a topic back to the walk."""
    import numpy as np
    import dataflow.compare as C
    path = tmp_path / "two.mcap"
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=4096, profile="ros2")      # many chunks, both topics in each
        cs = [w.register_channel(t, "cdr", w.register_schema(cls.schema_name, "ros2msg", cls.schema_text.encode()))
              for t, cls in (("t/trio", Trio), ("t/num", Num))]
        for k in range(500):
            w.add_message(cs[0], (500 - k) * 1_000_000, Trio(a=k * 0.5, b=k, ok=k % 2 == 0).to_bytes(), k, k)
            w.add_message(cs[1], k * 1_000_000, Num(v=-k / 3).to_bytes(), k, k)
        w.finish()
    assert C.message_arrays(path, {"t/trio": Trio.size, "t/num": Num.size}) is not None   # the numpy path
    fast = C.load_signals(path)
    monkeypatch.setattr(C, "message_arrays", lambda *a, **k: None)
    walk = C.load_signals(path)
    assert set(fast) == set(walk) == {"t/trio", "t/num"}
    for topic, (t, arr) in walk.items():
        assert np.array_equal(fast[topic][0], t) and list(t) == sorted(t)   # sorted by log time
        assert all(fast[topic][1][n].tobytes() == arr[n].tobytes() for n in arr.dtype.names)
    assert list(walk["t/trio"][1]["b"][:3]) == [499, 498, 497]


def _three_topic_log(path):
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=2048, profile="ros2")      # many chunks, every topic in each
        sid = w.register_schema(Num.schema_name, "ros2msg", Num.schema_text.encode())
        cs = [w.register_channel(t, "cdr", sid) for t in ("a/x", "b/y", "c/z")]
        for k in range(600):
            for i, c in enumerate(cs):
                if i != 1 or k % 3 == 0:                        # b/y at a third of the rate
                    w.add_message(c, k * 1_000_000 + i, _num(k + i / 10), k * 1_000_000, k)
        w.finish()


def test_reading_some_topics_by_the_chunks_message_indexes_gives_the_walks_messages(tmp_path, monkeypatch):
    """A few topics of a log (what a replay's players read) come from the message indexes'
    offsets; the same messages, in the same order, as the walk of every record; an index that
    does not point at its channel's messages sends the chunk back to the walk."""
    import dataflow.mcap_read as R
    path = tmp_path / "three.mcap"
    _three_topic_log(path)
    taken = []
    indexed = R._indexed_records
    monkeypatch.setattr(R, "_indexed_records", lambda *a: taken.append(indexed(*a)) or taken[-1])
    some = fast_messages(path, ["a/x", "b/y"], 100_000_000, 400_000_000)
    assert taken and all(taken)                      # the indexed path, in every chunk it read
    every = fast_messages(path, None, 100_000_000, 400_000_000)   # all topics: the walk
    assert some == {t: every[t] for t in ("a/x", "b/y")}
    assert len(some["a/x"]) == 300 and len(some["b/y"]) == 100
    assert some["b/y"][0] == (102_000_001, 102_000_000, 102, _num(102.1))
    real = R._indexed_offsets
    monkeypatch.setattr(R, "_indexed_offsets",
                        lambda *a: {cid: offs + 1 for cid, offs in real(*a).items()})   # an index that lies
    taken.clear()
    assert fast_messages(path, ["a/x", "b/y"], 100_000_000, 400_000_000) == some
    assert taken and not any(taken)


def test_compare_names_a_message_of_the_wrong_size(tmp_path, capsys):
    a, b = tmp_path / "a.mcap", tmp_path / "long.mcap"
    _trio_log(a, 0)
    _trio_log(b, 4)                              # more than padding: not this type
    assert main(["compare", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert err == (f"error: {b}: topic 't/trio', message at t = 0.000000000 s: "
                   "tests/msg/Trio: expected 21 bytes with a CDR header, got 25\n")


def _foreign_log(path, schema_encoding, schema, message_encoding, data):
    from mcap.writer import Writer
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("", "another tool")
        sid = w.register_schema("pkg/msg/Bar", schema_encoding, schema)
        c = w.register_channel("foo", message_encoding, sid)
        w.add_message(c, 1, data, 1, 0)
        w.finish()


def test_a_log_from_another_tool_is_a_one_line_error(tmp_path, capsys):
    p = tmp_path / "other.mcap"
    _foreign_log(p, "jsonschema", b"{}", "json", b'{"name": "x"}')
    reason = ("has schema pkg/msg/Bar in jsonschema with json messages, which dataflow cannot decode "
              "(it reads ros2msg and cdr)")
    assert main(["compare", str(p), str(p)]) == 2
    assert capsys.readouterr().err == f"error: {p}: topic 'foo' {reason}\n"
    with pytest.raises(LogError, match=re.escape(reason)):
        read_topic(p, "foo")
    with pytest.raises(LogError, match=re.escape(reason)):
        list(iter_samples(p))
    assert main(["info", str(p)]) == 0          # info decodes nothing: it still describes the log


def test_a_ros2_type_of_another_tools_log_is_read_as_its_bytes(tmp_path, capsys):
    """A ros2msg type dataflow does not lay out (a string field): its samples carry the CDR bytes
    as they are (replayed, recorded again), and compare, which reads fields, says it has none."""
    p = tmp_path / "other.mcap"
    data = HEADER + b"\x02\x00\x00\x00x\x00"
    _foreign_log(p, "ros2msg", b"string name\n", "cdr", data)
    (s,) = read_topic(p, "foo")
    assert s.value.to_bytes() == data and type(s.value).fields == ()
    assert main(["compare", str(p), str(p)]) == 2
    assert capsys.readouterr().err == f"error: no signal matches * in {p} or {p}\n"
    assert [(t, s.value.to_bytes()) for t, s in iter_samples(p)] == [("foo", data)]
    assert main(["info", str(p)]) == 0


# -- corrupt chunks: one line, and a pointer to recover ---------------------------------------------

@pytest.fixture(scope="module")
def sil_log(tmp_path_factory):
    """A short SIL run in small chunks, for `report`."""
    text = (ROOT / "graphs" / "sil.yaml").read_text().replace(
        "record: {topics: [\"*\"], process: control}", "record: {topics: [\"*\"], process: control, chunk_size: 65536}")
    assert "chunk_size: 65536" in text
    g = parse_graph(text, file="sil.yaml", base_dir=ROOT / "graphs", sets=["clock.duration=1s"])
    p = tmp_path_factory.mktemp("sil") / "sil.mcap"
    assert run_single(g, record_path=p, progress=False).status == "completed"
    return p


def _break_zstd_frame(src, dst, k: int) -> int:
    """Copy ``src`` with the zstd magic of its k-th chunk overwritten; the chunk's byte offset."""
    data = bytearray(src.read_bytes())
    with open(src, "rb") as f:
        ci = make_reader(f).get_summary().chunk_indexes[k]
    at = data.index(b"\x28\xb5\x2f\xfd", ci.chunk_start_offset)
    assert at < ci.chunk_start_offset + 64
    data[at: at + 4] = b"\x00\x00\x00\x00"
    dst.write_bytes(bytes(data))
    return ci.chunk_start_offset


def test_a_corrupt_zstd_chunk_is_a_one_line_error_for_compare_read_and_report(sil_log, tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    at = _break_zstd_frame(sil_log, bad, 1)
    line = re.compile(rf"{re.escape(str(bad))}: chunk at byte {at} is corrupt \(zstd: [^\n]+\); "
                      rf"`dataflow recover {re.escape(str(bad))} OUT.mcap`")
    assert main(["compare", str(sil_log), str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and line.fullmatch(err.removeprefix("error: ").rstrip("\n")), err
    assert main(["report", str(bad), "--using", "components.analysis.report:report", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and line.fullmatch(err.removeprefix("error: ").rstrip("\n")), err
    with pytest.raises(LogError, match=line.pattern):
        read_topic(bad, "vehicle/state")
    with pytest.raises(LogError, match=r"is corrupt near byte \d+ \(ZstdError"):
        list(iter_samples(bad))
    assert main(["info", str(bad)]) == 0
    out = tmp_path / "fixed.mcap"
    assert main(["recover", str(bad), str(out)]) == 0
    assert main(["compare", str(out), str(out)]) == 0


# -- recover ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def chunky(tmp_path_factory):
    """The demo graph's 10 s (6000 messages) in chunks of 8 KiB."""
    text = (ROOT / "graphs" / "demo.yaml").read_text().replace(
        'record: {topics: ["*"]}', 'record: {topics: ["*"], chunk_size: 8192}')
    g = parse_graph(text, file="demo.yaml", base_dir=ROOT / "graphs")
    p = tmp_path_factory.mktemp("chunky") / "demo.mcap"
    assert run_single(g, record_path=p, progress=False).status == "completed"
    return p


def _chunk_messages(data: bytes, offset: int):
    """(topic, log_time, publish_time, sequence, data) of the messages of the chunk at ``offset``."""
    import zstandard
    chans = {cid: ch.topic for cid, ch in make_reader(io.BytesIO(data)).get_summary().channels.items()}
    _, _, _, _, size, _, clen = struct.unpack_from("<BQQQQII", data, offset)
    assert data[offset + 41: offset + 41 + clen] == b"zstd"
    (rlen,) = struct.unpack_from("<Q", data, offset + 41 + clen)
    start = offset + 49 + clen
    recs = zstandard.ZstdDecompressor().decompress(data[start: start + rlen], max_output_size=size)
    out, pos = [], 0
    while pos < len(recs):
        op, length = struct.unpack_from("<BQ", recs, pos)
        if op == 0x05:
            cid, seq, lt, pt = struct.unpack_from("<HIQQ", recs, pos + 9)
            out.append((chans[cid], lt, pt, seq, recs[pos + 31: pos + 9 + length]))
        pos += 9 + length
    return out


MAGIC_PREFIX = b"\x89MCAP0\r\n"


@pytest.mark.parametrize("where", ["data", "length", "opcode"])
@pytest.mark.parametrize("summary", [True, False])
def test_recover_skips_a_damaged_chunk_and_keeps_every_later_one(chunky, tmp_path, where, summary):
    data = chunky.read_bytes()
    chunks = [(o, n) for op, o, n in _records(data) if op == 0x06]
    assert len(chunks) > 20
    at, length = chunks[7]
    lost = _chunk_messages(data, at)
    bad = bytearray(data)
    flip = {"data": at + 9 + length // 2, "length": at + 6, "opcode": at}[where]
    bad[flip] ^= 0x5A
    if not summary:                              # cut after the data section: no summary to help
        bad = bad[: next(o for op, o, _ in _records(data) if op == 0x0F)]
    src, out = tmp_path / "bad.mcap", tmp_path / "out.mcap"
    src.write_bytes(bytes(bad))
    r = recover(src, out)
    want = [m for m in log_messages(chunky) if m not in lost]
    assert log_messages(out) == want                # every other message, bit for bit, in order
    assert r.kept == len(want) == 6000 - len(lost)
    assert len(r.lost) == 1 and r.lost[0].start == at and r.stopped_at == at
    x = r.lost[0]
    if where == "opcode" and not summary:        # neither a chunk header nor a chunk index to say
        assert x.messages is None and r.lost_messages is None
        assert f"an unknown number of messages lost: bytes {at}..{x.end}: an unknown number of messages (" \
            in r.describe()
    else:
        assert (x.messages, x.first_ns, x.last_ns) == (len(lost), min(m[1] for m in lost), max(m[1] for m in lost))
        assert r.lost_messages == len(lost)
        assert f"{len(lost)} messages lost: bytes {at}..{x.end}: {len(lost)} messages, log time " in r.describe()
    with open(out, "rb") as f:
        assert sorted(ch.topic for ch in make_reader(f).get_summary().channels.values()) == [
            "controller/u", "plant/y", "setpoint/r"]           # each channel once
    meta = log_info(out).metadata["dataflow.summary"]
    assert meta["status"] == "recovered" and json.loads(meta["lost"])[0]["start"] == at
    assert meta["source_status"] == "completed"


def test_recover_says_the_count_is_unknown_for_a_chunk_cut_short(chunky, tmp_path, capsys):
    data = chunky.read_bytes()
    at, length = [(o, n) for op, o, n in _records(data) if op == 0x06][-1]
    src, out = tmp_path / "cut.mcap", tmp_path / "out.mcap"
    src.write_bytes(data[: at + length // 2])
    r = recover(src, out)
    assert r.kept == 6000 - len(_chunk_messages(data, at))
    assert [(x.start, x.end, x.messages) for x in r.lost] == [(at, at + length // 2, None)]
    assert main(["recover", str(src), str(out)]) == 0
    assert capsys.readouterr().out == (
        f"{out}: recovered {r.kept} messages on 3 channel(s); an unknown number of messages lost: "
        f"bytes {at}..{at + length // 2}: an unknown number of messages (chunk record runs past "
        "the end of the file)\n")


def test_recover_resynchronizes_after_garbage(chunky, tmp_path):
    data = chunky.read_bytes()
    recs = _records(data)
    at = [o for op, o, _ in recs if op == 0x06][3]           # a chunk boundary
    data_end = next(o for op, o, _ in recs if op == 0x0F)
    # chunk-like headers whose lengths fit, uncompressed, failing their CRC, then random bytes
    body = struct.pack("<QQQII", 0, 0, 8, 1, 0) + struct.pack("<Q", 8) + bytes(8)
    garbage = (struct.pack("<BQ", 0x06, len(body)) + body) * 20_000 + os.urandom(100_000)
    src, out = tmp_path / "garbage.mcap", tmp_path / "out.mcap"
    src.write_bytes(data[:at] + garbage + data[at:data_end])     # and no summary
    r = recover(src, out)
    assert r.kept == 6000 and log_messages(out) == log_messages(chunky)
    assert [(x.start, x.end, x.messages) for x in r.lost] == [(at, at + len(garbage), None)]
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(MAGIC_PREFIX + os.urandom(1 << 20))
    r = recover(junk, out)
    assert (r.kept, r.channels, [(x.start, x.end, x.messages) for x in r.lost]) == (0, 0, [(8, 8 + (1 << 20), None)])
    assert log_info(out).messages == 0


def test_recover_does_linear_work_on_overlapping_fake_chunks(tmp_path, monkeypatch):
    """Thousands of consistent chunk headers, each claiming the rest of the file: trying each would
    cost the square of the file size; the candidates' bytes are bounded by RESYNC_BUDGET."""
    import dataflow.recover as rec
    n_fake, tail = 5000, 1 << 20
    size = len(MAGIC_PREFIX) + 9 + n_fake * 49 + tail
    parts = [MAGIC_PREFIX, struct.pack("<BQ", 0x7F, 0)]          # an unknown record: resynchronize
    for k in range(n_fake):
        pos = len(MAGIC_PREFIX) + 9 + k * 49              # a 49-byte chunk header, no compression
        rlen = size - pos - 49
        parts.append(struct.pack("<BQQQQIIQ", 0x06, rlen + 40, 0, 0, rlen, 1, 0, rlen))
    parts.append(bytes(tail))
    src = tmp_path / "fakes.mcap"
    src.write_bytes(b"".join(parts))
    assert src.stat().st_size == size
    spent = []

    def counting(comp, data, n):
        spent.append(len(data) + n)
        return rec.decompress_chunk.__wrapped__(comp, data, n)
    counting.__wrapped__ = rec.decompress_chunk
    monkeypatch.setattr(rec, "decompress_chunk", counting)
    r = recover(src, tmp_path / "out.mcap")
    assert r.kept == 0 and [(x.start, x.messages) for x in r.lost] == [(8, None)]
    budget = rec.RESYNC_BUDGET[0] * size + rec.RESYNC_BUDGET[1]
    assert 10 < len(spent) < n_fake and budget - 2 * size < sum(spent) <= budget


def _recover_cmd(src, out):
    return [sys.executable, "-m", "dataflow", "recover", str(src), str(out)]


def test_recover_onto_a_full_disk_is_one_line_and_leaves_no_part(chunky, tmp_path):
    out = tmp_path / "o" / "out.mcap"

    def small_files():   # writes past 32 KiB fail (EFBIG), as on a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (32 << 10, 32 << 10))
    p = subprocess.run(_recover_cmd(chunky, out), capture_output=True, text=True, timeout=120,
                       preexec_fn=small_files, cwd=ROOT)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr == f"error: {out}: cannot write the recovered log (File too large)\n"
    assert sorted(out.parent.iterdir()) == []


@pytest.mark.parametrize("options, error", [("ro", "Read-only file system"), ("size=64k", "No space left on device")])
def test_recover_onto_a_read_only_or_full_filesystem(chunky, tmp_path, options, error):
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    out = mnt / "out.mcap"
    cmd = " ".join(_recover_cmd(chunky, out))
    script = f"mount -t tmpfs -o {options} tmpfs {mnt} || exit 99; {cmd}; echo rc=$?; ls -A {mnt}"
    try:
        p = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=120,
                           cwd=ROOT)
    except FileNotFoundError:
        pytest.skip("no unshare(1)")
    if p.returncode == 99 or "unshare failed" in p.stderr:
        pytest.skip(f"cannot mount a tmpfs in a private mount namespace here: {p.stderr.strip()}")
    assert p.stdout == "rc=2\n"                  # and nothing left on the mount: no out, no .part
    assert p.stderr == f"error: {out}: cannot write the recovered log ({error})\n"


# -- a killed recorder loses at most one chunk_duration (and what its writer thread had queued) --------

class KillAt(Component):
    """SIGKILLs its own process at a tick (a recorder killed mid-run, at a known sim time)."""

    @dataclass(frozen=True)
    class Params:
        at_tick: int = 0

    x = Input(Num)

    def step(self, now, inputs):
        if now // self.period_ns == self.params.at_tick:
            os.kill(os.getpid(), signal.SIGKILL)
        return None


KILLED = """\
name: killed
clock: {{period: 5ms, duration: 20s}}
record: {{topics: ["*"]{extra}}}
components:
  src: {{type: tests.kit:Source}}
  killer: {{type: tests.dataflow.test_log_faults:KillAt, params: {{at_tick: 1600}}, inputs: {{x: src/out}}}}
"""


@pytest.mark.parametrize("chunk_duration, kept", [("1s", 1400), ("250ms", 1550), ("null", 0), (None, 1400)])
def test_a_kill_9_loses_at_most_chunk_duration_of_the_run(tmp_path, chunk_duration, kept):
    """Killed at t = 8 s (tick 1600), the recorder had closed the chunks up to ``kept``; it loses
    the chunk it was building: [7, 8) s with 1 s chunks (the default), [7.75, 8) s with 250 ms
    ones; and with only the 1 MiB bound (null), all of it (1600 samples of 43 bytes are 69 KB).
    (In realtime mode the writer thread may not have written the last QUEUE closed chunks yet:
    those are lost too, whole, never a part of one; the bound below allows for it.)"""
    g = tmp_path / "killed.yaml"
    g.write_text(KILLED.format(extra=f", chunk_duration: {chunk_duration}" if chunk_duration else ""))
    log, out = tmp_path / "k.mcap", tmp_path / "rec.mcap"
    p = subprocess.run([sys.executable, "-m", "dataflow", "run", str(g), "--single-process", "--record", str(log)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == -signal.SIGKILL, p.stderr
    r = recover(log, out)
    assert r.lost == []                          # the chunks written are whole
    seqs = [m[3] for m in log_messages(out) if m[0] == "src/out"]
    dur = load_graph(g).record.chunk_duration
    chunk = None if dur is None else dur // 5_000_000     # ticks a chunk spans
    assert seqs == list(range(len(seqs)))        # a prefix: every sample before t = len * 5 ms
    if chunk is None:
        assert seqs == []
    else:
        assert len(seqs) % chunk == 0 and kept - QUEUE * chunk <= len(seqs) <= kept, len(seqs)
        assert 1600 - len(seqs) <= (1 + QUEUE) * chunk


# -- the log's versions --------------------------------------------------------------------------------

def test_the_log_names_the_version_of_every_package_a_run_depends_on():
    versions = run_metadata(load_graph(ROOT / "graphs" / "demo.yaml"), "r", mode="sim")["versions"]
    for pkg in ("eclipse-zenoh", "mcap", "numpy", "scipy", "pyyaml", "numba", "zstandard", "lz4",
                "commonroad-vehicle-models"):
        assert versions[pkg] == metadata.version(pkg)
    assert "pytest" not in versions and "sympy" not in versions      # the test extra is not a run's
