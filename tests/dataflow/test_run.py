"""Whole runs: the determinism contract, failures, signals, realtime pacing."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from dataflow.graph import load_graph, parse_graph
from dataflow.log import LogError, log_info, read_metadata
from dataflow.single import run_single
from dataflow.supervisor import run_multi
from dataflow import Component, Output
from tests.kit import Num, children, log_messages, wait_for

ROOT = pathlib.Path(__file__).resolve().parents[2]
GRAPHS = sorted((ROOT / "graphs").glob("*.yaml"))


def run(graph, mode, path):
    fn = run_single if mode == "single" else run_multi
    return fn(graph, record_path=path, progress=False)


POLICY_GRAPH = """\
name: mixed
clock: {period: 5ms, duration: 2s}
components:
  src: {type: tests.kit:Source, params: {scale: 0.1}}
  slow: {type: tests.kit:Source, period: 25ms, params: {scale: 3.0, every: 2}}
  gain: {type: tests.kit:Gain, inputs: {x: {from: slow/out, policy: trigger}}, process: work}
  sum: {type: tests.kit:Adder, inputs: {a: src/out, b: {from: sum/y, delay: 1}}, process: work}
  fifo: {type: tests.kit:Collect, inputs: {x: gain/y}}
record: {topics: ["*"], process: work}
"""


@pytest.mark.parametrize("graph", ["demo", "mixed"])
def test_single_and_multi_process_logs_are_bit_identical(tmp_path, graph):
    g = load_graph(ROOT / "graphs" / "demo.yaml") if graph == "demo" else parse_graph(POLICY_GRAPH, file="m.yaml")
    a, b = tmp_path / "single.mcap", tmp_path / "multi.mcap"
    ra, rb = run(g, "single", a), run(g, "multi", b)
    assert ra.status == rb.status == "completed", (ra.error, rb.error)
    assert rb.processes == len(g.processes()) > 1
    ma, mb = log_messages(a), log_messages(b)
    assert len(ma) > 1000
    assert ma == mb
    # every sample of every topic is there, in order
    info = log_info(b)
    n = g.clock.n_ticks
    for topic, ti in info.topics.items():
        seqs = [m[3] for m in mb if m[0] == topic]
        assert seqs == list(range(len(seqs)))
        if topic in ("src/out", "plant/y", "controller/u", "setpoint/r", "sum/y"):
            assert ti.count == n


def test_the_log_says_how_to_rerun_it(tmp_path):
    g = load_graph(ROOT / "graphs" / "demo.yaml", ["controller.kp=1.5"])
    p = tmp_path / "d.mcap"
    run_single(g, record_path=p, progress=False, run_id="feedc0ffee00")
    meta = read_metadata(p)
    runm = meta["dataflow.run"]
    assert runm["run_id"] == "feedc0ffee00"
    assert "kp: 1.5" in runm["graph"]
    again = parse_graph(runm["graph"], file="from-log")
    assert again.components["controller"].params.kp == 1.5
    assert '"numpy"' in runm["versions"] and '"controller"' in runm["seeds"]
    assert meta["dataflow.summary"]["status"] == 'completed'


@pytest.mark.parametrize("path", GRAPHS, ids=[p.stem for p in GRAPHS])
def test_every_graph_smoke_runs(tmp_path, path):
    g = load_graph(path, ["clock.duration=0.25s"])
    r = run_single(g, record_path=tmp_path / "s.mcap", progress=False)
    assert r.status == "completed", r.error
    assert r.ticks == g.clock.n_ticks
    if g.record is not None:
        assert log_info(tmp_path / "s.mcap").messages > 0


BOOM = """\
name: boom
clock: {period: 5ms, duration: 5s}
components:
  src: {type: tests.kit:Source}
  boom: {type: tests.kit:Boom, params: {at_tick: 50}, inputs: {x: src/out}}
"""


@pytest.mark.parametrize("mode", ["single", "multi"])
def test_a_component_that_raises_stops_the_run_with_its_name_and_a_readable_log(tmp_path, mode):
    g = parse_graph(BOOM, file="b.yaml")
    p = tmp_path / "b.mcap"
    r = run(g, mode, p)
    assert r.status == "failed"
    assert "component 'boom' failed at tick 50 (t=0.250 s): ZeroDivisionError: boom on purpose" in r.error
    info = log_info(p)                         # finished, indexed, readable
    assert info.topics["boom/y"].count == 50
    assert info.topics["src/out"].count >= 50
    assert read_metadata(p)["dataflow.summary"]["status"] == 'failed'


LONG = """\
name: long
clock: {period: 5ms, duration: 3600s}
record: {topics: ["*"], chunk_size: 4096}
components:
  setpoint: {type: components.demo:Setpoint}
  plant: {type: components.demo:FirstOrderPlant, inputs: {u: {from: controller/u, delay: 1}}}
  controller: {type: components.demo:PIController, inputs: {measured: plant/y, setpoint: setpoint/r}}
"""


def _start_cli(tmp_path, *extra):
    gpath = tmp_path / "long.yaml"
    gpath.write_text(LONG)
    log = tmp_path / "long.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "dataflow", "run", str(gpath), "--record", str(log), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    return proc, log


def test_a_killed_worker_stops_the_run_naming_it_and_the_log_stays_readable(tmp_path):
    proc, log = _start_cli(tmp_path)
    try:
        wait_for(lambda: log.exists() and log.stat().st_size > 50_000)      # mid-run
        plant = [pid for pid, cmd in children(proc.pid) if "--process plant" in cmd]
        assert len(plant) == 1
        t_kill = time.monotonic()
        os.kill(plant[0], signal.SIGKILL)
        out, err = proc.communicate(timeout=30)
        stopped_in = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert "component 'plant' (process 'plant', pid" in err and "SIGKILL" in err, err
    assert len(err.strip().splitlines()) == 1
    assert stopped_in < 5.0
    info = log_info(log)
    assert info.topics["plant/y"].count > 100
    assert read_metadata(log)["dataflow.summary"]["status"] == 'failed'


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("mode", ["single", "multi"])
def test_sigint_and_sigterm_stop_cleanly_with_a_finished_log(tmp_path, sig, code, mode):
    extra = ["--single-process"] if mode == "single" else []
    proc, log = _start_cli(tmp_path, *extra)
    try:
        wait_for(lambda: log.exists() and log.stat().st_size > 20_000)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert f"interrupted by {signal.Signals(sig).name}" in err
    assert log_info(log).messages > 100
    assert read_metadata(log)["dataflow.summary"]["status"] == 'interrupted'
    assert children(proc.pid) == []


def test_realtime_paces_ticks_and_counts_overruns(tmp_path):
    # 40 ticks of 5 ms at speed 1 take >= 195 ms of wall time (tick 39 is released at 195 ms)
    g = load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=0.2s", "clock.mode=realtime"])
    r = run_single(g, record_path=tmp_path / "rt.mcap", progress=False)
    assert r.status == "completed" and r.ticks == 40
    assert r.wall_s >= 0.195
    # every tick's release lateness and response time are counted; the log's summary has them
    late = r.lateness
    assert late["release"]["ticks"] == 40 and late["response"]["ticks"] == 40
    assert 0 <= late["release"]["p50_ms"] <= late["release"]["p999_ms"] <= late["release"]["max_ms"]
    assert 0 < late["response"]["p50_ms"] <= late["response"]["p999_ms"] <= late["response"]["max_ms"]
    assert json.loads(read_metadata(tmp_path / "rt.mcap")["dataflow.summary"]["lateness"]) == late
    # at speed 10000 a tick lasts 0.5 us of wall time: every tick overruns, and the log says so
    g = load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=0.5s", "clock.mode=realtime",
                                                    "clock.speed=10000"])
    p = tmp_path / "rt2.mcap"
    r = run_single(g, record_path=p, progress=False)
    assert r.status == "completed" and r.overruns > 50
    assert log_info(p).topics["clock/overrun"].count == r.overruns


def test_a_truncated_log_is_reported_with_a_pointer_to_recover(tmp_path):
    g = load_graph(ROOT / "graphs" / "demo.yaml")
    p = tmp_path / "t.mcap"
    run_single(g, record_path=p, progress=False)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogError, match="truncated.*dataflow recover"):
        log_info(cut)


def test_realtime_multi_process_overruns_are_counted_and_blamed_per_process(tmp_path):
    g = load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=0.5s", "clock.mode=realtime",
                                                    "clock.speed=10000"])
    p = tmp_path / "rtm.mcap"
    r = run_multi(g, record_path=p, progress=False)
    assert r.status == "completed" and r.overruns > 10
    assert sum(r.overruns_by_component.values()) == r.overruns
    assert set(r.overruns_by_component) <= {"plant", "controller", "setpoint", "recorder"}
    assert log_info(p).topics["clock/overrun"].count == r.overruns


@pytest.mark.parametrize("dispatch", ["queue"])
def test_every_dispatch_mode_gives_the_same_log(tmp_path, monkeypatch, dispatch):
    monkeypatch.setenv("DATAFLOW_DISPATCH", dispatch)     # read by each worker at start
    g = parse_graph(POLICY_GRAPH, file="m.yaml")
    a, b = tmp_path / "single.mcap", tmp_path / f"{dispatch}.mcap"
    assert run(g, "single", a).status == "completed"
    r = run(g, "multi", b)
    assert r.status == "completed", r.error
    assert log_messages(a) == log_messages(b)


class Wide(Component):
    """Eight outputs a tick and no inputs: it runs ahead of the recorder, so a worker batches
    many ticks of its samples into one put (up to transport.MAX_PAYLOAD)."""

    o0, o1, o2, o3, o4, o5, o6, o7 = (Output(Num) for _ in range(8))

    def step(self, now, inputs):
        return {f"o{i}": Num(v=float(now + i)) for i in range(8)}


WIDE = """\
name: wide
clock: {period: 1ms, duration: 3s}
record: {topics: ["*"], process: rec}
components:
  wide: {type: tests.dataflow.test_run:Wide}
"""


def test_batches_of_a_source_running_ahead_reach_a_recorder_in_another_process_whole(tmp_path):
    """A source 256 ticks ahead fills its link's batches to the limit: none may be lost (zenoh's
    low-latency transport drops a put of ~49,140 B or more without an error)."""
    g = parse_graph(WIDE, file=str(tmp_path / "wide.yaml"), base_dir=tmp_path)
    p = tmp_path / "w.mcap"
    r = run_multi(g, record_path=p, progress=False, tick_timeout=30)
    assert r.status == "completed", r.error
    counts = {t: s.count for t, s in log_info(p).topics.items()}
    assert counts == {f"wide/o{i}": 3000 for i in range(8)}
    assert [m[3] for m in log_messages(p, ["wide/o7"])] == list(range(3000))   # every sequence, in order
