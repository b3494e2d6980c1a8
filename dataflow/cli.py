"""The ``dataflow`` command: a thin layer over functions a test can call directly."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
from typing import Any

from .graph import GraphError, load_graph
from .log import LogError

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _fail(msg: str, code: int = EXIT_USAGE) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


def _load(args: argparse.Namespace, extra_sets: list[str] | None = None):
    sets = list(args.set or [])
    if getattr(args, "duration", None) is not None:
        sets.append(f"clock.duration={args.duration}")
    if getattr(args, "mode", None) is not None:
        sets.append(f"clock.mode={args.mode}")
    if getattr(args, "speed", None) is not None:
        sets.append(f"clock.speed={args.speed}")
    return load_graph(args.graph, sets + (extra_sets or []))


def cmd_validate(args: argparse.Namespace) -> int:
    g = _load(args)
    comps = [c for c in g.components]
    procs = g.processes()
    print(f"{args.graph}: ok: graph {g.name!r}, {len(comps)} components ({', '.join(comps)}), "
          f"{len(procs)} process group(s), {g.clock.n_ticks} ticks of {g.clock.period_ns / 1e6:g} ms, "
          f"{len(g.topics)} topics")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    g = _load(args)
    return _run_graph(g, args, single=args.single_process)


def _run_graph(g, args: argparse.Namespace, *, single: bool) -> int:
    from .runtime import default_log_path, run_single
    if getattr(args, "no_record", False) or g.record is None:
        path = None
        g = g.without_recorder()
    else:
        path = pathlib.Path(args.record) if args.record else default_log_path(g)
    argv = ["dataflow"] + sys.argv[1:]
    control = bool(getattr(args, "control", False)) or g.clock.mode == "realtime"
    paused = bool(getattr(args, "paused", False))

    def started(run_id: str) -> None:
        if control or paused or sys.stderr.isatty():
            print(f"run {run_id} started ({'paused; ' if paused else ''}`dataflow ctl {run_id} "
                  "pause|resume|step|seek T|speed X`)", file=sys.stderr, flush=True)
    host = getattr(args, "host", None)
    if host is not None and host not in g.hosts:
        return _fail(f"--host {host}: the graph has no such host (hosts: {', '.join(g.hosts) or 'none'})")
    if single and host is None:
        res = run_single(g, record_path=path, argv=argv, control=control or paused, on_start=started,
                         start_paused=paused)
    else:
        from .supervisor import run_multi
        if host is not None and g.record is not None:   # the log is written where the recorder is placed
            rec_host = g.host_of(g.components["recorder"].process)
            path = path if rec_host == host else None
        res = run_multi(g, record_path=path, argv=argv, on_start=started, start_paused=paused, host=host,
                        listen=getattr(args, "listen", None), connect=getattr(args, "connect", None),
                        run_id=getattr(args, "run_id", None),
                        start_timeout=getattr(args, "start_timeout", None) or 60.0,
                        tick_timeout=getattr(args, "tick_timeout", None))
    if host is not None and host != g.clock_host:
        if res.status == "completed":
            mine = sum(res.overruns_by_component.values())
            over = f"; overruns {res.overruns} in the run, {mine} last to finish on this host"
            if res.overruns_by_component:
                over += " (" + ", ".join(f"{k} {n}" for k, n in res.overruns_by_component.items()) + ")"
            print(f"host {host}: run {res.run_id} completed: {res.ticks} ticks, {res.sim_time_s:.3f} s "
                  f"simulated{over if res.overruns or mine else ''}")
            return EXIT_OK
        print(f"error: host {host}: run {res.run_id} {res.status}: {res.error}", file=sys.stderr)
        return EXIT_FAILED
    return _report_run(g, res)


def _report_run(g, res) -> int:
    where = f"log {res.log}" if res.log else "no log"
    over = f", {res.overruns} overrun(s), worst {res.worst_overrun_ms:.2f} ms" if g.clock.mode == "realtime" else ""
    if res.overruns_by_component:
        over += " (last to finish: " + ", ".join(f"{k} {n}" for k, n in res.overruns_by_component.items()) + ")"
    if res.status == "completed":
        print(f"run {res.run_id} completed: {res.ticks} ticks, {res.sim_time_s:.3f} s simulated in "
              f"{res.wall_s:.2f} s (x{res.realtime_factor:.1f} real time, {res.processes} process(es)"
              f"{over}); {where}")
        return EXIT_OK
    print(f"error: run {res.run_id} {res.status}: {res.error}; {res.ticks} ticks completed; {where}",
          file=sys.stderr)
    if res.status == "interrupted":
        return 130 if "SIGINT" in (res.error or "") else 143
    return EXIT_FAILED


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay_graph
    replace = [c.strip() for c in (args.replace or "").split(",") if c.strip()]
    if not replace:
        return _fail("--replace: name the components whose outputs come from the log (e.g. reference)")
    g = replay_graph(args.log, through=args.through, replace=replace, start=args.start, end=args.end,
                     topics=args.topics, remap=args.remap, sets=args.set, mode=args.mode, speed=args.speed,
                     loop=args.loop, duration=args.duration)
    return _run_graph(g, args, single=not args.multi_process)


def cmd_rerun(args: argparse.Namespace) -> int:
    from .graph import parse_graph
    from .replay import graph_from_log
    text, base, meta = graph_from_log(args.log)
    g = parse_graph(text, file=f"{args.log} (recorded graph)", base_dir=base)
    return _run_graph(g, args, single=not args.multi_process)


def cmd_compare(args: argparse.Namespace) -> int:
    from .compare import compare_logs, parse_tolerances
    diffs = compare_logs(args.a, args.b, signals=args.signals, tolerances=parse_tolerances(args.tol))
    if not diffs:
        return _fail(f"no signal matches {' '.join(args.signals or ['*'])} in {args.a} or {args.b}")
    w = max(len(d.signal) for d in diffs)
    print(f"{'signal':<{w}}  {'n':>7}  {'max |diff|':>11}  {'rms':>11}  {'tol':>8}  first divergence")
    for d in diffs:
        first = "-" if d.first_divergence_s is None else f"t = {d.first_divergence_s:.3f} s"
        note = f"  ({d.note})" if d.note else ""
        print(f"{d.signal:<{w}}  {d.n:>7}  {d.max_abs:>11.4g}  {d.rms:>11.4g}  {d.tolerance:>8.2g}  {first}{note}")
    bad = [d for d in diffs if not d.ok]
    print(f"{len(diffs) - len(bad)} of {len(diffs)} signals within tolerance"
          + (f"; first to part: {min(bad, key=lambda d: d.first_divergence_s or 0).signal}" if bad else ""))
    if args.json:
        print(json.dumps([d.to_dict() for d in diffs]))
    return EXIT_OK if not bad else EXIT_FAILED


def cmd_recover(args: argparse.Namespace) -> int:
    from .recover import recover
    r = recover(args.broken, args.out)
    print(f"{args.out}: {r.describe()}")
    return EXIT_OK


def cmd_router(args: argparse.Namespace) -> int:
    from .hosts import run_router
    def ready() -> None:
        print(f"router listening on {', '.join(args.listen)} (Ctrl-C to stop)", flush=True)
    try:
        return run_router(args.listen, args.connect, ready=ready, config_file=args.config)
    except RuntimeError as exc:
        return _fail(str(exc))


def cmd_ctl(args: argparse.Namespace) -> int:
    from .control import ControlError, send_control
    try:
        reply = send_control(args.run_id, args.command, args.value, endpoint=args.connect)
    except ControlError as exc:
        return _fail(str(exc))
    if not reply.get("ok"):
        return _fail(reply.get("error", "refused"))
    st = reply["state"]
    print(json.dumps(st) if args.json else
          f"run {args.run_id}: {'paused' if st['paused'] else 'running'}, speed {st['speed']:g}, "
          f"released tick {st['released_tick']}, completed tick {st.get('progress')}")
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    """Dispatch to the report function the logs' graph names (``report: module:function``);
    dataflow itself knows nothing of what the signals mean."""
    import importlib
    import yaml
    from .replay import graph_from_log
    names = set()
    for log in args.logs:
        text, _, _ = graph_from_log(log)
        try:
            names.add((yaml.safe_load(text) or {}).get("report"))
        except yaml.YAMLError:
            names.add(None)
    target = args.using or (names.pop() if len(names) == 1 else None)
    if target is None:
        why = "name none" if names in ({None}, set()) else f"name different ones ({', '.join(map(str, names))})"
        return _fail(f"the logs' graphs {why} under `report:`; pass --using module:function")
    mod_name, _, fn_name = target.partition(":")
    try:
        fn = getattr(importlib.import_module(mod_name), fn_name)
    except (ImportError, AttributeError) as exc:
        return _fail(f"report {target!r}: {exc}")
    return int(fn([pathlib.Path(p) for p in args.logs], out=pathlib.Path(args.out) if args.out else None,
                  as_json=args.json) or 0)


def cmd_info(args: argparse.Namespace) -> int:
    from .log import log_info
    info = log_info(args.log)
    d = info.to_dict()
    if args.json:
        print(json.dumps(d))
        return EXIT_OK
    span = (info.end - info.start) / 1e9 if info.start is not None else 0.0
    print(f"{args.log}: {info.messages} messages, {len(info.topics)} topics, "
          f"{(info.start or 0) / 1e9:.3f} .. {(info.end or 0) / 1e9:.3f} s ({span:.3f} s)")
    run = info.metadata.get("dataflow.run", {})
    summ = info.metadata.get("dataflow.summary", {})
    if run:
        print(f"  graph {run.get('graph_name')!r} from {run.get('graph_file')}, run id {run.get('run_id')}, "
              f"mode {run.get('mode')}, seed {run.get('seed')}")
    if summ:
        ended = _json_or(summ.get("status"), "?")
        err = _json_or(summ.get("error"), None)
        print(f"  ended: {ended}" + (f" ({err})" if err else ""))
    w = max([len(t) for t in info.topics] + [5])
    print(f"  {'topic':<{w}}  {'messages':>9}  {'rate Hz':>9}  schema")
    for t, ti in sorted(info.topics.items()):
        print(f"  {t:<{w}}  {ti.count:>9}  {ti.rate_hz:>9.2f}  {ti.schema}")
    if args.graph and info.graph_text:
        print(info.graph_text)
    return EXIT_OK


def _json_or(v: str | None, default: Any) -> Any:
    if v is None:
        return default
    try:
        return json.loads(v)
    except ValueError:
        return v


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="dataflow", description="Run, record and inspect graphs of time-stamped components.")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    def graph_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("graph", help="the graph file (YAML)")
        p.add_argument("--set", action="append", metavar="C.P=V",
                       help="override a param (value parsed as YAML); repeatable")

    p = sub.add_parser("run", help="run a graph")
    graph_args(p)
    p.add_argument("--duration", type=str, help="simulated duration (e.g. 60s), overrides clock.duration")
    p.add_argument("--mode", choices=["sim", "realtime"])
    p.add_argument("--speed", type=float, help="realtime speed factor")
    p.add_argument("--record", metavar="PATH", help="log file (default logs/<graph>-<time>.mcap)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--single-process", action="store_true", help="run every component in this process")
    p.add_argument("--control", action="store_true", help="accept `dataflow ctl` (on by default in realtime)")
    p.add_argument("--paused", action="store_true", help="start paused (step with `dataflow ctl RUN step`)")
    p.add_argument("--host", help="run only the components placed on this host of the graph's hosts:")
    p.add_argument("--listen", nargs="+", metavar="ENDPOINT", help="extra zenoh endpoints to listen on")
    p.add_argument("--connect", nargs="+", metavar="ENDPOINT", help="zenoh endpoints to dial (a router, hosts)")
    p.add_argument("--run-id", help="the run id (hosts of one run must agree; default: learnt from the clock host)")
    p.add_argument("--start-timeout", type=float, metavar="S", help="how long to wait for every component (60)")
    p.add_argument("--tick-timeout", type=float, metavar="S", help="stop when no tick completes for S seconds")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="check a graph without running it")
    graph_args(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("router", help="run a zenoh router so hosts that cannot reach each other meet")
    p.add_argument("--listen", nargs="+", required=True, metavar="ENDPOINT", help="e.g. tcp/0.0.0.0:7447")
    p.add_argument("--connect", nargs="+", metavar="ENDPOINT", help="other routers")
    p.add_argument("--config", metavar="FILE", help="a zenoh config file (TLS, authentication)")
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("ctl", help="control a running graph: pause, resume, step [N], seek T, speed X, status")
    p.add_argument("run_id")
    p.add_argument("command", choices=["pause", "resume", "step", "seek", "speed", "status"])
    p.add_argument("value", nargs="?")
    p.add_argument("--connect", metavar="ENDPOINT", help="the run's zenoh endpoint (default: from the run dir)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_ctl)

    p = sub.add_parser("replay", help="replay a log through live components (a graph rewrite)")
    p.add_argument("log")
    p.add_argument("--through", metavar="GRAPH", help="the graph to run (default: the one recorded in LOG)")
    p.add_argument("--replace", metavar="C1,C2", help="components whose outputs come from the log")
    p.add_argument("--record", metavar="PATH")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--mode", choices=["sim", "realtime"])
    p.add_argument("--speed", type=float)
    p.add_argument("--loop", action="store_true", help="replay the window over and over (until --duration or Ctrl-C)")
    p.add_argument("--duration", help="how long to run (simulated), e.g. 120s")
    p.add_argument("--start", help="first time to replay (log time, e.g. 12.5s)")
    p.add_argument("--end", help="last time to replay (log time)")
    p.add_argument("--topics", nargs="+", metavar="PATTERN", help="replay only these topics")
    p.add_argument("--remap", nargs="+", metavar="FROM=TO", help="log topic FROM feeds graph topic TO")
    p.add_argument("--set", action="append", metavar="C.P=V")
    p.add_argument("--multi-process", action="store_true", help="one process per placement group")
    p.add_argument("--control", action="store_true", help="accept `dataflow ctl` (on by default in realtime)")
    p.add_argument("--paused", action="store_true", help="start paused")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("rerun", help="run again exactly what a log was recorded from")
    p.add_argument("log")
    p.add_argument("--record", metavar="PATH")
    p.add_argument("--no-record", action="store_true")
    p.add_argument("--multi-process", action="store_true")
    p.set_defaults(func=cmd_rerun)

    p = sub.add_parser("compare", help="compare two logs signal by signal")
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--signals", nargs="+", metavar="PATTERN", help="topic or topic.field patterns")
    p.add_argument("--tol", nargs="+", metavar="SIGNAL=VALUE", help="absolute tolerance per signal pattern")
    p.add_argument("--json", action="store_true", help="last line: a JSON list, one object per signal")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("report", help="the report the logs' graph names (report: module:function)")
    p.add_argument("logs", nargs="+")
    p.add_argument("--out", metavar="DIR", help="where figures and tables go")
    p.add_argument("--json", action="store_true", help="last line of stdout: a JSON list, one object per log")
    p.add_argument("--using", metavar="MODULE:FUNCTION", help="the report function (default: from the logs)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("recover", help="rebuild a valid log from a damaged one")
    p.add_argument("broken")
    p.add_argument("out")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("info", help="describe a recorded log")
    p.add_argument("log")
    p.add_argument("--json", action="store_true")
    p.add_argument("--graph", action="store_true", help="print the graph the log was recorded from")
    p.set_defaults(func=cmd_info)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except GraphError as exc:
        return _fail(str(exc))
    except LogError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        return 130


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":
    entry()
