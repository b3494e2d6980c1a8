"""Runtime benchmarks, measured side by side in one run.

    python bench/run.py            # everything (about a minute)
    python bench/run.py --quick    # fewer ticks and repeats

Prints a table and, as its last line, one JSON object with the medians:
raw_zenoh_roundtrip_us (and _tuned), runtime_roundtrip_us, loop_hz_multi (and _pinned),
loop_hz_single, recorder_msgs_per_s, sil_realtime_factor_single/_multi, step_us per component,
and the ratios. Benchmarks are never timed assertions in tests: this is where speed is measured.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from dataflow.graph import parse_graph  # noqa: E402
from dataflow.single import run_single  # noqa: E402
from dataflow.supervisor import run_multi  # noqa: E402

PINGPONG = """\
name: pingpong
clock: {{period: 1ms, duration: {ticks}ms, mode: sim, window: 256}}
record: false
components:
  ping: {{type: bench.loop_kit:Ping, inputs: {{back: {{from: pong/out, delay: 1}}}}}}
  pong: {{type: bench.loop_kit:Pong, inputs: {{inp: ping/out}}}}
"""

PLANT_LOOP = """\
name: loop
clock: {{period: 1ms, duration: {ticks}ms, mode: sim, window: 256}}
record: false
{cpus}
components:
  setpoint: {{type: components.demo:Setpoint, process: plant}}
  plant: {{type: components.demo:FirstOrderPlant, inputs: {{u: {{from: controller/u, delay: 1}}}}, process: plant}}
  controller: {{type: components.demo:PIController, inputs: {{measured: plant/y, setpoint: setpoint/r}}}}
"""

BURST = """\
name: burst
clock: {{period: 1ms, duration: {ticks}ms}}
record: {{topics: ["*"], process: {rec_process}}}
components:
  burst: {{type: bench.loop_kit:Burst}}
"""


def _graph(text: str, **kw) -> object:
    return parse_graph(text.format(**kw), file="bench", base_dir=ROOT)


PINNED = "cpus: {{plant: [0], controller: [0]}}"


def loop_hz(text: str, ticks: int, multi: bool, cpus: str = "") -> float:
    g = _graph(text, ticks=ticks, cpus=cpus.replace("{{", "{").replace("}}", "}"))
    r = (run_multi if multi else run_single)(g, progress=False)
    assert r.status == "completed", r.error
    return r.ticks / r.wall_s


def recorder_rate(ticks: int, remote: bool) -> float:
    with tempfile.TemporaryDirectory() as d:
        g = _graph(BURST, ticks=ticks, rec_process="rec" if remote else "burst")
        path = pathlib.Path(d) / "b.mcap"
        r = (run_multi if remote else run_single)(g, record_path=path, progress=False)
        assert r.status == "completed", r.error
        from dataflow.log import log_info
        n = log_info(path).messages
        assert n == 8 * r.ticks, (n, r.ticks)   # lossless
        return n / r.wall_s


def recorder_writer_rate(n_msgs: int) -> float:
    """The recorder component alone: its step writing pre-built samples (the writer path)."""
    from dataflow.component import Inputs
    from dataflow.record import Recorder
    from dataflow.sample import Sample
    from loop_kit import Count
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder("recorder", Recorder.Params(path=pathlib.Path(d) / "w.mcap"))
        topics = {f"burst/o{i}": Count for i in range(8)}
        from dataflow.component import Input
        rec.inputs_spec = {t: Input(None, "fifo") for t in topics}
        rec.run_info({"topics": topics, "metadata": {}})
        rec.setup()
        per_tick = [Sample(0, 0, Count(n=i)) for i in range(8)]
        ticks = n_msgs // 8
        t0 = time.perf_counter()
        for k in range(ticks):
            samples = [Sample(k, k, s.value) for s in per_tick]
            rec.step(k, Inputs({t: [samples[i]] for i, t in enumerate(topics)}))
        rec.teardown()
        return ticks * 8 / (time.perf_counter() - t0)


def sil_factor(multi: bool, seconds: float) -> float:
    """Simulated seconds per wall second of graphs/sil.yaml (recording on, as a user runs it)."""
    from dataflow.graph import load_graph
    with tempfile.TemporaryDirectory() as d:
        g = load_graph(ROOT / "graphs" / "sil.yaml", [f"clock.duration={seconds}s"])
        r = (run_multi if multi else run_single)(g, record_path=pathlib.Path(d) / "s.mcap", progress=False)
        assert r.status == "completed", r.error
        return r.realtime_factor


def replay_and_compare(seconds: float) -> tuple[float, float]:
    """Open-loop replay of a SIL log through the MFC (single process): simulated s per wall s;
    and `compare` of two such logs: messages (both logs) per second."""
    from dataflow.compare import compare_logs
    from dataflow.graph import load_graph
    from dataflow.log import log_info
    from dataflow.replay import replay_graph
    with tempfile.TemporaryDirectory() as d:
        a, b = pathlib.Path(d) / "a.mcap", pathlib.Path(d) / "b.mcap"
        run_single(load_graph(ROOT / "graphs" / "sil.yaml", [f"clock.duration={seconds}s"]), record_path=a,
                   progress=False)
        g = replay_graph(a, through=ROOT / "graphs" / "sil.yaml", replace=["vehicle", "observer", "reference"])
        r = run_single(g, record_path=b, progress=False)
        assert r.status == "completed", r.error
        n = log_info(a).messages + log_info(b).messages
        t0 = time.perf_counter()
        compare_logs(a, b)
        return r.realtime_factor, n / (time.perf_counter() - t0)


HOSTS_LOOP = """\
name: loop-hosts
clock: {{period: 1ms, duration: {ticks}ms, mode: sim, window: 256}}
record: false
hosts:
  sim: {{connect: [tcp/127.0.0.1:{port}]}}
  ctl: {{connect: [tcp/127.0.0.1:{port}]}}
clock_host: sim
components:
  setpoint: {{type: components.demo:Setpoint, process: plant}}
  plant: {{type: components.demo:FirstOrderPlant, inputs: {{u: {{from: controller/u, delay: 1}}}}, process: plant}}
  controller: {{type: components.demo:PIController, inputs: {{measured: plant/y, setpoint: setpoint/r}}, host: ctl}}
"""


def _router(port: int):
    import subprocess
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.Popen([sys.executable, "-m", "dataflow", "router", "--listen", f"tcp/127.0.0.1:{port}"],
                         stdout=subprocess.PIPE, text=True, env=env)
    r.stdout.readline()
    return r


def _follower(graph_path: pathlib.Path, host: str):
    import subprocess
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "dataflow", "run", str(graph_path), "--host", host],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def hosts_loop_hz(ticks: int) -> float:
    """The plant <-> controller loop with the two sides on two hosts meeting through a router."""
    from dataflow.transport import free_port
    port = free_port()
    router = _router(port)
    try:
        with tempfile.TemporaryDirectory() as d:
            gp = pathlib.Path(d) / "g.yaml"
            gp.write_text(HOSTS_LOOP.format(ticks=ticks, port=port))
            f = _follower(gp, "ctl")
            r = run_multi(parse_graph(gp.read_text(), file=str(gp), base_dir=ROOT), host="sim", progress=False)
            f.wait(30)
            assert r.status == "completed", r.error
            return r.ticks / r.wall_s
    finally:
        router.terminate()
        router.wait(10)


def sil_three_hosts(seconds: float) -> tuple[float, float]:
    """graphs/sil.yaml with its placement groups on three hosts meeting through a router:
    (real-time factor, wall time per tick [us], i.e. the end-to-end latency of one lockstep tick)."""
    import yaml
    from dataflow.transport import free_port
    port = free_port()
    router = _router(port)
    data = yaml.safe_load((ROOT / "graphs" / "sil.yaml").read_text())
    data["hosts"] = {h: {"connect": [f"tcp/127.0.0.1:{port}"]} for h in ("simhost", "ctlhost", "loghost")}
    data["clock_host"] = "simhost"
    for name, c in data["components"].items():
        c["host"] = {"sim": "simhost", "control": "ctlhost"}.get(c.get("process", name), "simhost")
    data["record"]["host"] = "loghost"
    data["record"]["process"] = "logger"
    data["clock"]["duration"] = f"{seconds}s"
    gp = ROOT / "graphs" / f"_bench_three_hosts_{os.getpid()}.yaml"   # beside sil.yaml: its data paths
    gp.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        fs = [_follower(gp, h) for h in ("ctlhost", "loghost")]
        r = run_multi(parse_graph(gp.read_text(), file=str(gp), base_dir=gp.parent), host="simhost", progress=False)
        for f in fs:
            f.wait(30)
        assert r.status == "completed", r.error
        return r.realtime_factor, r.wall_s / r.ticks * 1e6
    finally:
        gp.unlink()
        router.terminate()
        router.wait(10)


def step_costs(ticks: int = 4000) -> dict[str, float]:
    """Median cost of one step [us] of each SIL component, from a recorded run's samples."""
    from dataflow.graph import load_graph
    from dataflow.runtime import build_nodes
    from dataflow.executor import Executor
    g = load_graph(ROOT / "graphs" / "sil.yaml", [f"clock.duration={ticks * 5}ms"]).without_recorder()
    nodes = build_nodes(g)
    ex = Executor(nodes, g.clock.n_ticks)
    ex.connect_local()
    for n in nodes:
        n.comp.setup()
        n.comp.reset()
    from loop_kit import run_tick_ns
    return {k: statistics.median(v) / 1e3 for k, v in run_tick_ns(nodes, ex).items()}


def med(xs):
    return statistics.median(xs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args(argv)
    reps = args.repeats or (2 if args.quick else 3)
    ticks_multi = 3000 if args.quick else 10000
    ticks_single = 20000 if args.quick else 100000
    from zenoh_raw import RECOMMENDED, run_raw_roundtrip
    raw, raw_t, rt, lm, lmp, ls, rec_local, rec_remote, rec_writer = [], [], [], [], [], [], [], [], []
    sil_s, sil_m, rep, cmp_, hosts, sil3, sil3_lat = [], [], [], [], [], [], []
    sil_seconds = 10.0 if args.quick else 53.0
    for _ in range(reps):     # interleaved, so drift on this shared machine hits all alike
        raw.append(run_raw_roundtrip(n=ticks_multi // 2, warmup=200)["raw_zenoh_roundtrip_us"])
        raw_t.append(run_raw_roundtrip(n=ticks_multi // 2, warmup=200, variant=RECOMMENDED)["raw_zenoh_roundtrip_us"])
        rt.append(1e6 / loop_hz(PINGPONG, ticks_multi, multi=True))
        lm.append(loop_hz(PLANT_LOOP, ticks_multi, multi=True))
        lmp.append(loop_hz(PLANT_LOOP, ticks_multi, multi=True, cpus=PINNED))
        ls.append(loop_hz(PLANT_LOOP, ticks_single, multi=False))
        rec_local.append(recorder_rate(ticks_single // 4, remote=False))
        rec_remote.append(recorder_rate(ticks_multi, remote=True))
        rec_writer.append(recorder_writer_rate(200_000 if not args.quick else 50_000))
        sil_s.append(sil_factor(False, sil_seconds))
        sil_m.append(sil_factor(True, sil_seconds))
        hosts.append(hosts_loop_hz(ticks_multi))
        f3, l3 = sil_three_hosts(10.0 if args.quick else 30.0)
        sil3.append(f3)
        sil3_lat.append(l3)
        f, c = replay_and_compare(10.0 if args.quick else 60.0)
        rep.append(f)
        cmp_.append(c)
    costs = step_costs(2000 if args.quick else 6000)
    res = {
        "raw_zenoh_roundtrip_us": round(med(raw), 1),
        "raw_zenoh_roundtrip_tuned_us": round(med(raw_t), 1),
        "runtime_roundtrip_us": round(med(rt), 1),
        "runtime_over_raw": round(med(rt) / med(raw), 3),
        "runtime_over_raw_tuned": round(med(rt) / med(raw_t), 3),
        "loop_hz_multi": round(med(lm)),
        "loop_hz_multi_pinned": round(med(lmp)),
        "loop_hz_single": round(med(ls)),
        "recorder_msgs_per_s": round(med(rec_local)),
        "recorder_msgs_per_s_remote": round(med(rec_remote)),
        "recorder_writer_msgs_per_s": round(med(rec_writer)),
        "sil_realtime_factor_single": round(med(sil_s), 1),
        "sil_realtime_factor_multi": round(med(sil_m), 1),
        "loop_hz_two_hosts_router": round(med(hosts)),
        "sil_three_hosts_realtime_factor": round(med(sil3), 1),
        "sil_three_hosts_tick_latency_us": round(med(sil3_lat), 1),
        "replay_realtime_factor": round(med(rep), 1),
        "compare_msgs_per_s": round(med(cmp_)),
        "step_us": {k: round(v, 2) for k, v in costs.items()},
        "repeats": reps,
        "machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
    }
    rows = [
        ("raw_zenoh_roundtrip_us", "bare zenoh ping-pong, 2 processes, default config", raw, "us"),
        ("raw_zenoh_roundtrip_tuned_us", "the same, lowlatency + handover (the runtime's config)", raw_t, "us"),
        ("runtime_roundtrip_us", "ping/pong components, 2 worker processes", rt, "us"),
        ("loop_hz_multi", "plant <-> PI controller, 2 workers + clock", lm, "Hz"),
        ("loop_hz_multi_pinned", "the same, both workers on CPU 0 (cpus:)", lmp, "Hz"),
        ("loop_hz_single", "the same loop, --single-process", ls, "Hz"),
        ("recorder_msgs_per_s", "8 topics/tick into the recorder, 1 process", rec_local, "msg/s"),
        ("recorder_msgs_per_s_remote", "the same, recorder in its own process", rec_remote, "msg/s"),
        ("recorder_writer_msgs_per_s", "the recorder's write path alone", rec_writer, "msg/s"),
        ("sil_realtime_factor_single", f"graphs/sil.yaml, {sil_seconds:g} s, --single-process", sil_s, "x"),
        ("sil_realtime_factor_multi", f"graphs/sil.yaml, {sil_seconds:g} s, 3 workers", sil_m, "x"),
        ("loop_hz_two_hosts_router", "the loop, two hosts meeting through dataflow router", hosts, "Hz"),
        ("sil_three_hosts_tick_latency_us", "sil.yaml on 3 hosts via a router: wall time per tick", sil3_lat, "us"),
        ("replay_realtime_factor", "open-loop replay of a SIL log through the MFC, 1 process", rep, "x"),
        ("compare_msgs_per_s", "dataflow compare of two SIL logs", cmp_, "msg/s"),
    ]
    print(f"{'metric':<28} {'median':>12} {'min':>12} {'max':>12}  unit   what")
    for key, what, xs, unit in rows:
        print(f"{key:<28} {med(xs):>12.1f} {min(xs):>12.1f} {max(xs):>12.1f}  {unit:<6} {what}")
    print(f"runtime / raw round trip: {res['runtime_over_raw']:.3f} (default config), "
          f"{res['runtime_over_raw_tuned']:.3f} (same config as the runtime)")
    print("step cost [us, median]: " + ", ".join(f"{k} {v:.1f}" for k, v in costs.items()))
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
