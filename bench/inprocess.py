"""The benchmarks that call dataflow's internals in this process, so they measure only the tree
this file lives in (bench/run.py runs this script for the working tree, behind the same table).

    python bench/inprocess.py [--quick] [--repeats N] [--only KEY,...]

Keys: raw_zenoh_roundtrip_us (and _tuned: bare zenoh, no dataflow code, the floor of
runtime_roundtrip_us), recorder_writer_msgs_per_s, loop_hz_two_hosts_router,
sil_three_hosts_realtime_factor, sil_three_hosts_tick_latency_us, compare_msgs_per_s and
tick_us.<component> (Node.run_tick of each SIL component: its step plus the runtime's input and
publish work).  dataflow is imported inside each measurement, so a name that moved fails that
key alone: its error is printed and the others go on.  Last line of stdout: one JSON object
{"values": {key: [one value a repeat]}, "errors": {key: [message]}}.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def raw_roundtrips(quick: bool) -> dict[str, float]:
    from zenoh_raw import RECOMMENDED, run_raw_roundtrip
    n = 1500 if quick else 5000
    return {"raw_zenoh_roundtrip_us": run_raw_roundtrip(n=n, warmup=200)["raw_zenoh_roundtrip_us"],
            "raw_zenoh_roundtrip_tuned_us":
                run_raw_roundtrip(n=n, warmup=200, variant=RECOMMENDED)["raw_zenoh_roundtrip_us"]}


def recorder_writer(quick: bool) -> dict[str, float]:
    """The recorder component alone: its step writing pre-built samples (the writer path)."""
    from dataflow.component import Input, Inputs
    from dataflow.record import Recorder
    from dataflow.sample import Sample
    from loop_kit import Count
    n_msgs = 50_000 if quick else 200_000
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder("recorder", Recorder.Params(path=pathlib.Path(d) / "w.mcap"))
        topics = {f"burst/o{i}": Count for i in range(8)}
        rec.inputs_spec = {t: Input(None, "fifo") for t in topics}
        rec.run_info({"topics": topics, "metadata": {}})
        rec.setup()
        values = [Count(n=i) for i in range(8)]
        t0 = time.perf_counter()
        for k in range(n_msgs // 8):
            rec.step(k, Inputs({t: [Sample(k, k, values[i])] for i, t in enumerate(topics)}))
        rec.teardown()
        return {"recorder_writer_msgs_per_s": n_msgs // 8 * 8 / (time.perf_counter() - t0)}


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


def _cli(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "dataflow", *args], env=env, cwd=ROOT, **kw)


@contextlib.contextmanager
def router():
    """`dataflow router` on a free loopback port, for as long as the block runs: the port."""
    from dataflow.transport import free_port
    port = free_port()
    r = _cli("router", "--listen", f"tcp/127.0.0.1:{port}", stdout=subprocess.PIPE, text=True)
    try:
        r.stdout.readline()             # it says when it listens
        yield port
    finally:
        r.terminate()
        r.wait(10)


def _run_hosts(graph: pathlib.Path, leader: str, followers: tuple[str, ...]):
    """The leader host's part in this process, the followers' as `dataflow run --host`."""
    from dataflow.graph import parse_graph
    from dataflow.supervisor import run_multi
    fs = [_cli("run", str(graph), "--host", h, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
          for h in followers]
    try:
        r = run_multi(parse_graph(graph.read_text(), file=str(graph), base_dir=graph.parent),
                      host=leader, progress=False)
    finally:
        for f in fs:
            try:
                f.wait(30)
            except subprocess.TimeoutExpired:
                f.terminate()
                f.wait(10)
    if r.status != "completed":
        raise RuntimeError(r.error)
    return r


def hosts_loop(quick: bool) -> dict[str, float]:
    """The plant <-> controller loop with the two sides on two hosts meeting through a router."""
    ticks = 3000 if quick else 10000
    with router() as port, tempfile.TemporaryDirectory() as d:
        gp = pathlib.Path(d) / "g.yaml"
        gp.write_text(HOSTS_LOOP.format(ticks=ticks, port=port))
        r = _run_hosts(gp, "sim", ("ctl",))
        return {"loop_hz_two_hosts_router": r.ticks / r.wall_s}


def _absolute_paths(params: dict, base: pathlib.Path) -> None:
    for k, v in params.items():
        if isinstance(v, str) and v.startswith("../"):
            params[k] = str((base / v).resolve())


def sil_three_hosts(quick: bool) -> dict[str, float]:
    """graphs/sil.yaml with its placement groups on three hosts meeting through a router:
    the real-time factor and the wall time per tick [us] (one lockstep tick end to end)."""
    import yaml
    data = yaml.safe_load((ROOT / "graphs" / "sil.yaml").read_text())
    with router() as port, tempfile.TemporaryDirectory() as d:
        data["hosts"] = {h: {"connect": [f"tcp/127.0.0.1:{port}"]} for h in ("simhost", "ctlhost", "loghost")}
        data["clock_host"] = "simhost"
        for name, c in data["components"].items():
            c["host"] = {"sim": "simhost", "control": "ctlhost"}.get(c.get("process", name), "simhost")
            _absolute_paths(c.get("params") or {}, ROOT / "graphs")
        data["record"].update(host="loghost", process="logger")
        data["clock"]["duration"] = "10s" if quick else "30s"
        gp = pathlib.Path(d) / "sil_three_hosts.yaml"
        gp.write_text(yaml.safe_dump(data, sort_keys=False))
        r = _run_hosts(gp, "simhost", ("ctlhost", "loghost"))
        return {"sil_three_hosts_realtime_factor": r.realtime_factor,
                "sil_three_hosts_tick_latency_us": r.wall_s / r.ticks * 1e6}


def compare_rate(quick: bool) -> dict[str, float]:
    """`compare` of a closed-loop SIL log with its open-loop replay: messages (both logs) a second."""
    from dataflow.compare import compare_logs
    from dataflow.graph import load_graph
    from dataflow.log import log_info
    from dataflow.replay import replay_graph
    from dataflow.single import run_single
    sil = ROOT / "graphs" / "sil.yaml"
    with tempfile.TemporaryDirectory() as d:
        a, b = pathlib.Path(d) / "a.mcap", pathlib.Path(d) / "b.mcap"
        run_single(load_graph(sil, [f"clock.duration={10 if quick else 60}s"]), record_path=a, progress=False)
        g = replay_graph(a, through=sil, replace=["vehicle", "observer", "reference"])
        r = run_single(g, record_path=b, progress=False)
        if r.status != "completed":
            raise RuntimeError(r.error)
        n = log_info(a).messages + log_info(b).messages
        t0 = time.perf_counter()
        compare_logs(a, b)
        return {"compare_msgs_per_s": n / (time.perf_counter() - t0)}


def tick_costs(quick: bool) -> dict[str, float]:
    """Median Node.run_tick of each SIL component [us] over one run without a recorder."""
    from dataflow.executor import Executor
    from dataflow.graph import load_graph
    from dataflow.runtime import build_nodes
    from loop_kit import run_tick_ns
    ticks = 2000 if quick else 6000
    g = load_graph(ROOT / "graphs" / "sil.yaml", [f"clock.duration={ticks * 5}ms"]).without_recorder()
    nodes = build_nodes(g)
    ex = Executor(nodes, g.clock.n_ticks)
    ex.connect_local()
    for n in nodes:
        n.comp.setup()
        n.comp.reset()
    return {f"tick_us.{k}": statistics.median(v) / 1e3 for k, v in run_tick_ns(nodes, ex).items()}


MEASURES = {            # name -> (function, the keys it yields; "tick_us." is a prefix)
    "raw_roundtrips": (raw_roundtrips, ("raw_zenoh_roundtrip_us", "raw_zenoh_roundtrip_tuned_us")),
    "recorder_writer": (recorder_writer, ("recorder_writer_msgs_per_s",)),
    "hosts_loop": (hosts_loop, ("loop_hz_two_hosts_router",)),
    "sil_three_hosts": (sil_three_hosts, ("sil_three_hosts_realtime_factor", "sil_three_hosts_tick_latency_us")),
    "compare_rate": (compare_rate, ("compare_msgs_per_s",)),
    "tick_costs": (tick_costs, ("tick_us.",)),
}


def chosen(only: list[str] | None) -> dict:
    if not only:
        return MEASURES
    return {name: m for name, m in MEASURES.items()
            if name in only or any(k == o or (k.endswith(".") and (o.startswith(k) or o == k[:-1]))
                                   for k in m[1] for o in only)}


def one_line(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}".strip().splitlines()
    return text[0] if text else type(exc).__name__


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer ticks and repeats")
    ap.add_argument("--repeats", type=int, default=None, help="default 3, 2 with --quick")
    ap.add_argument("--only", default="", help="comma-separated keys or measurement names")
    args = ap.parse_args(argv)
    reps = args.repeats or (2 if args.quick else 3)
    measures = chosen([o for o in args.only.split(",") if o])
    values: dict[str, list[float]] = {}
    errors: dict[str, list[str]] = {}
    for r in range(reps):               # interleaved, so drift on this shared machine hits all alike
        for name, (fn, _) in measures.items():
            try:
                for k, v in fn(args.quick).items():
                    values.setdefault(k, []).append(v)
            except Exception as exc:    # noqa: BLE001 - one key fails, the others go on
                errors.setdefault(name, []).append(one_line(exc))
                print(f"error: {name} (repeat {r + 1}): {one_line(exc)}", file=sys.stderr)
    print(json.dumps({"values": values, "errors": errors}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
