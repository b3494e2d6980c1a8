"""Replay (graph rewrite), compare, rerun and recover, on the demo graph."""

import json
import pathlib
import struct

import pytest

from dataflow.cli import main
from dataflow.compare import compare_logs
from dataflow.graph import GraphError, load_graph
from dataflow.log import LogError, log_info
from dataflow.recover import recover
from dataflow.replay import replay_graph
from dataflow.single import run_single
from tests.kit import log_messages

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("demo") / "demo.mcap"
    r = run_single(load_graph(ROOT / "graphs" / "demo.yaml"), record_path=p, progress=False)
    assert r.status == "completed"
    return p


def test_closed_loop_replay_of_the_exogenous_input_is_bit_exact(demo_log, tmp_path):
    g = replay_graph(demo_log, replace=["setpoint"])
    assert g.components["setpoint"].type == "dataflow.replay:Player"
    out = tmp_path / "r.mcap"
    assert run_single(g, record_path=out, progress=False).status == "completed"
    assert log_messages(out) == log_messages(demo_log)


def test_open_loop_replay_feeds_recorded_samples_to_a_new_controller(demo_log, tmp_path):
    out = tmp_path / "open.mcap"
    code = main(["replay", str(demo_log), "--through", str(ROOT / "graphs" / "demo.yaml"),
                 "--replace", "plant,setpoint", "--set", "controller.kp=3.0", "--record", str(out)])
    assert code == 0
    a, b = log_info(demo_log), log_info(out)
    assert b.topics["controller/u"].count == a.topics["controller/u"].count
    same = [d for d in compare_logs(demo_log, out) if d.ok]
    assert sorted(d.signal for d in same) == ["plant/y.value", "setpoint/r.value"]   # replayed as is
    diff = {d.signal: d for d in compare_logs(demo_log, out)}["controller/u.value"]
    assert diff.max_abs > 0.01 and diff.first_divergence_s is not None


def test_a_window_replays_from_the_log_time_base(demo_log, tmp_path):
    g = replay_graph(demo_log, replace=["setpoint", "plant"], start="2s", end="3s")
    assert g.clock.start_ns == 2_000_000_000 and g.clock.n_ticks == 201
    out = tmp_path / "w.mcap"
    run_single(g, record_path=out, progress=False)
    ts = [m[1] for m in log_messages(out) if m[0] == "plant/y"]
    assert ts[0] == 2_000_000_000 and ts[-1] == 3_000_000_000


@pytest.mark.parametrize("kw, message", [
    ({"replace": ["nope"]}, "--replace: nope: no component 'nope' in the graph (components: setpoint, plant, controller)"),
    ({"replace": ["plant"], "start": "20s"}, "--start/--end: 20..9.995 s: outside the log's time span 0..9.995 s"),
    ({"replace": ["plant"], "remap": ["bad"]}, "--remap: bad: expected LOG_TOPIC=GRAPH_TOPIC (component/port each)"),
])
def test_replay_input_errors(demo_log, kw, message):
    with pytest.raises(GraphError) as ei:
        replay_graph(demo_log, **kw)
    assert str(ei.value) == message


def test_replacing_a_component_whose_topics_are_not_in_the_log(demo_log, tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text((ROOT / "graphs" / "demo.yaml").read_text().replace("record: {topics: [\"*\"]}",
                                                                       "record: {topics: [plant/*]}"))
    p = tmp_path / "partial.mcap"
    run_single(load_graph(g), record_path=p, progress=False)
    with pytest.raises(GraphError, match=r"components\.setpoint\.params: the log .* has no topic 'setpoint/r'"):
        replay_graph(p, replace=["setpoint"])


def test_a_schema_that_does_not_match_the_port_is_rejected(demo_log, tmp_path):
    # remap a topic of another type onto the controller's input: rejected before the start
    from tests.kit import Num  # noqa: F401  (registers tests/msg/Num)
    other = tmp_path / "other.yaml"
    other.write_text("name: o\nclock: {period: 5ms, duration: 1s}\ncomponents:\n"
                     "  src: {type: tests.kit:Source}\n")
    lo = tmp_path / "o.mcap"
    run_single(load_graph(other), record_path=lo, progress=False)
    with pytest.raises(GraphError, match="type mismatch: setpoint/r carries tests/msg/Num, controller.setpoint expects components/msg/Scalar"):
        replay_graph(lo, through=ROOT / "graphs" / "demo.yaml", replace=["setpoint"], remap=["src/out=setpoint/r"])


def test_rerun_reproduces_the_log(demo_log, tmp_path, capsys):
    out = tmp_path / "again.mcap"
    assert main(["rerun", str(demo_log), "--record", str(out)]) == 0
    assert log_messages(out) == log_messages(demo_log)


def test_compare_identical_logs_exit_0(demo_log, capsys):
    assert main(["compare", str(demo_log), str(demo_log), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {r["signal"] for r in rows} == {"controller/u.value", "plant/y.value", "setpoint/r.value"}
    assert all(r["ok"] and r["max_abs"] == 0.0 for r in rows)


def _altered_copy(src, dst, topic, at_index, delta):
    """Rewrite a log with one field of one message changed (a float64 at payload offset 4)."""
    from mcap.writer import Writer
    from mcap.reader import make_reader
    with open(src, "rb") as f, open(dst, "wb") as o:
        r = make_reader(f)
        w = Writer(o)
        w.start()
        ids, sch = {}, {}
        k = 0
        for schema, ch, m in r.iter_messages(log_time_order=True):
            if schema.id not in sch:
                sch[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if ch.id not in ids:
                ids[ch.id] = w.register_channel(ch.topic, ch.message_encoding, sch[schema.id])
            data = m.data
            if ch.topic == topic:
                if k == at_index:
                    v = struct.unpack_from("<d", data, 4)[0] + delta
                    data = data[:4] + struct.pack("<d", v) + data[12:]
                k += 1
            w.add_message(ids[ch.id], m.log_time, data, m.publish_time, m.sequence)
        w.finish()


def test_a_log_rewritten_at_the_same_path_is_replayed_anew_in_the_same_process(demo_log, tmp_path):
    """The players' blocks are cached per process (a campaign replays many cases in one): a log
    replaced at the same path (same window, same topics) must not replay the old one's samples."""
    import os
    DEMO = ROOT / "graphs" / "demo.yaml"
    log = tmp_path / "same.mcap"
    _altered_copy(demo_log, log, "setpoint/r", 0, 0.0)
    first = tmp_path / "first.mcap"
    assert run_single(replay_graph(log, through=DEMO, replace=["setpoint"]), record_path=first, progress=False).status == "completed"
    st = log.stat()
    _altered_copy(demo_log, log, "setpoint/r", 3, 5.0)      # another value at the 4th sample
    os.utime(log, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))   # (a coarse clock: force a new mtime)
    second = tmp_path / "second.mcap"
    assert run_single(replay_graph(log, through=DEMO, replace=["setpoint"]), record_path=second, progress=False).status == "completed"
    diff = {d.signal: d for d in compare_logs(first, second)}["setpoint/r.value"]
    assert diff.max_abs == 5.0


def test_compare_names_the_altered_field_and_its_first_divergence(demo_log, tmp_path, capsys):
    alt = tmp_path / "alt.mcap"
    _altered_copy(demo_log, alt, "plant/y", 300, 1e-6)
    assert main(["compare", str(demo_log), str(alt), "--json"]) == 1
    out = capsys.readouterr().out
    rows = {r["signal"]: r for r in json.loads(out.strip().splitlines()[-1])}
    assert rows["plant/y.value"]["first_divergence_s"] == pytest.approx(1.5)
    assert rows["plant/y.value"]["max_abs"] == pytest.approx(1e-6, rel=1e-6)
    assert rows["controller/u.value"]["ok"] and rows["setpoint/r.value"]["ok"]
    assert "first to part: plant/y.value" in out
    # a tolerance above the change makes it pass
    assert main(["compare", str(demo_log), str(alt), "--tol", "plant/y.value=1e-5"]) == 0


def test_compare_reports_a_missing_topic(demo_log, tmp_path, capsys):
    g = tmp_path / "g.yaml"
    g.write_text((ROOT / "graphs" / "demo.yaml").read_text().replace('record: {topics: ["*"]}',
                                                                       "record: {topics: [plant/*, controller/*]}"))
    p = tmp_path / "fewer.mcap"
    run_single(load_graph(g), record_path=p, progress=False)
    assert main(["compare", str(demo_log), str(p)]) == 1
    assert "topic missing in B" in capsys.readouterr().out
    assert main(["compare", str(demo_log), str(p), "--tol", "oops"]) == 2


def test_recover_keeps_a_prefix_at_every_cut(demo_log, tmp_path):
    full = tmp_path / "full.mcap"
    # small chunks so that cuts land inside and between many of them
    text = (ROOT / "graphs" / "demo.yaml").read_text().replace('record: {topics: ["*"]}',
                                                                'record: {topics: ["*"], chunk_size: 8192}')
    gp = tmp_path / "g.yaml"
    gp.write_text(text)
    run_single(load_graph(gp, ["clock.duration=30s"]), record_path=full, progress=False)
    data = full.read_bytes()
    want = sorted((t, lt, seq, d) for t, lt, pt, seq, d in log_messages(full))
    kept_counts = []
    for frac in (0.05, 0.2, 0.37, 0.5, 0.81, 0.99):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(LogError, match="truncated"):
            log_info(cut)
        out = tmp_path / f"rec{frac}.mcap"
        r = recover(cut, out)
        got = [(t, lt, seq, d) for t, lt, pt, seq, d in log_messages(out)]
        assert r.kept == len(got)
        # a prefix of each topic's samples, nothing invented
        for topic in ("plant/y", "controller/u", "setpoint/r"):
            a = [x for x in want if x[0] == topic]
            b = [x for x in got if x[0] == topic]
            assert b == a[: len(b)]
        assert log_info(out).metadata["dataflow.summary"]["status"] == "recovered"
        kept_counts.append(r.kept)
    assert kept_counts == sorted(kept_counts) and kept_counts[-1] > 0.9 * len(want)
    assert main(["recover", str(tmp_path / "missing.mcap"), str(tmp_path / "x.mcap")]) == 2


def test_player_controls_step_a_paused_replay_tick_by_tick(demo_log, tmp_path, monkeypatch):
    import threading
    import time as _time
    from dataflow.ctl import send_control
    monkeypatch.setenv("DATAFLOW_RUN_DIR", str(tmp_path / "runs"))
    g = replay_graph(demo_log, replace=["setpoint", "plant"])
    out = tmp_path / "ctl.mcap"
    started = threading.Event()
    ids = []
    res = {}

    def go():
        res["r"] = run_single(g, record_path=out, progress=False, control=True, start_paused=True,
                              on_start=lambda rid: (ids.append(rid), started.set()))
    th = threading.Thread(target=go)
    th.start()
    try:
        assert started.wait(30)
        rid = ids[0]

        def status_until(pred):
            for _ in range(500):                   # bounded poll of the run's state
                st = send_control(rid, "status")["state"]
                if pred(st):
                    return st
                _time.sleep(0.01)
            raise AssertionError(st)
        st = status_until(lambda s: s["paused"])
        assert st["released_tick"] == -1 and st["progress"] == -1
        for k in range(3):
            assert send_control(rid, "step")["state"]["released_tick"] == k
            status_until(lambda s, k=k: s["progress"] == k)
        assert send_control(rid, "seek", "5s")["state"]["released_tick"] == 2
        send_control(rid, "step")
        status_until(lambda s: s["progress"] == 3)
        bad = send_control(rid, "speed", "-1")
        assert not bad["ok"] and "positive" in bad["error"]
        send_control(rid, "resume")
    finally:
        th.join(60)
    r = res["r"]
    assert r.status == "completed"
    ys = [m for m in log_messages(out) if m[0] == "plant/y"]
    # ticks 0, 1, 2 replay t = 0, 5, 10 ms; after the seek, tick 3 replays the sample of t = 5 s
    assert [m[1] for m in ys[:4]] == [0, 5_000_000, 10_000_000, 5_000_000_000]
    orig = {m[1]: m[4] for m in log_messages(demo_log) if m[0] == "plant/y"}
    assert ys[3][4] == orig[5_000_000_000]


def test_loop_replays_the_window_again_with_times_that_keep_increasing(demo_log, tmp_path):
    g = replay_graph(demo_log, replace=["setpoint", "plant"], start="1s", end="2s", loop=True, duration="3s")
    out = tmp_path / "loop.mcap"
    assert run_single(g, record_path=out, progress=False).status == "completed"
    ys = [m for m in log_messages(out) if m[0] == "setpoint/r"]
    ts = [m[1] for m in ys]
    assert ts == sorted(ts) and len(ts) == 600 and ts[0] == 1_000_000_000
    orig = {m[1]: m[4] for m in log_messages(demo_log) if m[0] == "setpoint/r"}
    span = 1_005_000_000                      # the window [1 s, 2 s] and one tick
    for m in ys:                              # every sample is the recorded one, a whole span later
        assert m[4] == orig[1_000_000_000 + (m[1] - 1_000_000_000) % span]


def test_info_describes_a_log(demo_log, capsys):
    assert main(["info", str(demo_log), "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["graph"] == "demo" and d["status"] == "completed" and d["messages"] == 6000
    assert d["topics"]["plant/y"] == {"schema": "components/msg/Scalar", "count": 2000, "rate_hz": 200.0}
    assert main(["info", str(demo_log), "--graph"]) == 0
    out = capsys.readouterr().out
    assert "plant/y" in out and "type: components.demo:FirstOrderPlant" in out
