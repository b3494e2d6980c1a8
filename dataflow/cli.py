"""The ``dataflow`` command: a thin layer over functions a test can call directly."""

from __future__ import annotations

import argparse
import json
import pathlib
import signal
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
    from .runtime import default_log_path, run_single
    g = _load(args)
    if args.no_record or g.record is None:
        path = None
    else:
        path = pathlib.Path(args.record) if args.record else default_log_path(g)
    argv = ["dataflow"] + sys.argv[1:]
    if args.single_process:
        res = run_single(g, record_path=path, argv=argv)
    else:
        from .supervisor import run_multi
        res = run_multi(g, record_path=path, argv=argv)
    where = f"log {res.log}" if res.log else "no log"
    over = f", {res.overruns} overrun(s), worst {res.worst_overrun_ms:.2f} ms" if g.clock.mode == "realtime" else ""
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
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="check a graph without running it")
    graph_args(p)
    p.set_defaults(func=cmd_validate)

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
