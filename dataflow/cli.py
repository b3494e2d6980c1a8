"""The ``dataflow`` command: a thin layer over functions a test can call directly.

Exit status: 0 done, 1 a run (or comparison) failed, 2 bad input (a graph, a log, a flag), 130
interrupted (Ctrl-C), 141 stdout closed early (``dataflow info LOG | head -1``: the status a
shell shows for any command cut off by a closed pipe, 128 + SIGPIPE).  Every error is one line
on stderr; ``--debug`` adds the traceback.  Shell completion: ``eval "$(dataflow completion bash)"``.
"""

# PYTHON_ARGCOMPLETE_OK   (argcomplete's marker: this entry point completes itself)

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import pathlib
import sys
import traceback
from typing import Any

from .graph import GraphError, load_graph
from .log import LogError
from .params import ParamError
from .units import parse_duration

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
EXIT_INTERRUPTED, EXIT_PIPE = 130, 141
PROCESSES = ("single", "multi")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, status 2
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _fail(msg: str, code: int = EXIT_USAGE) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return code


def _single(args: argparse.Namespace) -> bool:
    """``--processes`` (or the old ``--single-process`` / ``--multi-process``), else the command's default."""
    return (args.processes or args.processes_default) == "single"


def _load(args: argparse.Namespace, extra_sets: list[str] | None = None):
    sets = list(args.set or [])
    if getattr(args, "duration", None) is not None:
        sets.append(f"clock.duration={args.duration}")
    if getattr(args, "mode", None) is not None:
        sets.append(f"clock.mode={args.mode}")
    if getattr(args, "speed", None) is not None:
        sets.append(f"clock.speed={args.speed}")
    return load_graph(args.graph, sets + (extra_sets or []), host=getattr(args, "host", None),
                      ros2_names=_ros2_names(args))


def _ros2_names(args: argparse.Namespace) -> bool:
    """``--ros2-names`` (moot with ``--no-record``: there is no log to name)."""
    return bool(getattr(args, "ros2_names", False)) and not getattr(args, "no_record", False)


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
    return _run_graph(g, args, single=_single(args))


def _run_graph(g, args: argparse.Namespace, *, single: bool) -> int:
    from .runtime import default_log_path
    from .single import run_single
    if getattr(args, "no_record", False) or g.record is None:
        path = None
        g = g.without_recorder()
    else:
        path = pathlib.Path(args.record) if args.record else default_log_path(g)
    argv = ["dataflow"] + sys.argv[1:]
    control = bool(getattr(args, "control", False)) or g.clock.mode == "realtime"
    paused = bool(getattr(args, "paused", False))
    if getattr(args, "live_wait", None) and getattr(args, "live", None) is None:
        args.live = "127.0.0.1:8765"   # --live-wait alone: the default viewer
    if getattr(args, "live", None) is not None:
        try:
            g = _with_viewer(g, args)
        except ValueError as exc:
            return _fail(str(exc))
        control = True   # the viewer's player bar sends `dataflow ctl` commands
    if getattr(args, "ros2", None) is not None and "ros2" not in g.components:   # the graph's ros2: wins
        try:
            g = _with_ros2(g, args)
        except ValueError as exc:
            return _fail(str(exc))

    def started(run_id: str) -> None:
        if control or paused or sys.stderr.isatty():
            print(f"run {run_id} started ({'paused; ' if paused else ''}`dataflow ctl {run_id} "
                  "pause|resume|step|seek T|speed X`)", file=sys.stderr, flush=True)
    host = getattr(args, "host", None)
    if host is not None and host not in g.hosts:
        return _fail(f"--host {host}: the graph has no such host (hosts: {', '.join(g.hosts) or 'none'})")
    if single and host is None:
        res = run_single(g, record_path=path, argv=argv, control=control or paused, on_start=started,
                         start_paused=paused, tick_timeout=_tick_timeout(args))
    else:
        from .supervisor import run_multi
        if host is not None and g.record is not None:   # the log is written where the recorder is placed
            rec_host = g.host_of(g.components["recorder"].process)
            path = path if rec_host == host else None
        res = run_multi(g, record_path=path, argv=argv, on_start=started, start_paused=paused, host=host,
                        listen=getattr(args, "listen", None), connect=getattr(args, "connect", None),
                        run_id=getattr(args, "run_id", None),
                        start_timeout=getattr(args, "start_timeout", None) or 60.0,
                        tick_timeout=_tick_timeout(args))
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


def _with_viewer(g, args: argparse.Namespace):
    """The graph with the live view ``--live`` asks for (its address checked before tick 0)."""
    from .live import LiveView, check_address, parse_address
    host, port = parse_address(args.live)
    check_address(host, port)
    wait = args.live_wait or 0.0
    if wait:   # the viewer's wait is not a hung component
        tt = getattr(args, "tick_timeout", None)
        if tt is None or 0 < tt < wait + 10:
            args.tick_timeout = wait + 10
        if getattr(args, "start_timeout", None) is None or args.start_timeout < wait + 10:
            args.start_timeout = wait + 10
    clk = g.clock
    g = g.with_tap("viewer", LiveView.Params(host=host, port=port, rate=args.live_rate, wait=wait,
                                      playback=(clk.start_ns, clk.start_ns + clk.duration_ns)))
    print(f"live view: ws://{host}:{port} (in Foxglove: Open connection, Foxglove WebSocket, this URL)"
          + (f"; tick 0 waits for a viewer, {wait:g} s at most" if wait else ""), file=sys.stderr, flush=True)
    return g


def _with_ros2(g, args: argparse.Namespace):
    """The graph with the ROS 2 bridge ``--ros2 [DOMAIN]`` asks for."""
    from .ros2_live import DEFAULT_ROUTER, Ros2Bridge, namespace_of
    if not 0 <= args.ros2 <= 232:
        raise ValueError(f"--ros2 {args.ros2}: a ROS 2 domain id is 0 to 232")
    connect = tuple(args.ros2_connect or (DEFAULT_ROUTER,))
    g = g.with_tap("ros2", Ros2Bridge.Params(domain=args.ros2, connect=connect))
    print(f"ros2: the recorded topics under {namespace_of(g.name)}/ in ROS 2 domain {args.ros2}, through the zenoh "
          f"router at {', '.join(connect)} (rmw_zenoh's)", file=sys.stderr, flush=True)
    return g


def _tick_timeout(args: argparse.Namespace) -> float | None:
    from .runtime import DEFAULT_TICK_TIMEOUT_S
    v = getattr(args, "tick_timeout", None)
    return DEFAULT_TICK_TIMEOUT_S if v is None else (v or None)


def _report_run(g, res) -> int:
    for note in res.notes:
        print(note, file=sys.stderr)
    where = f"log {res.log}" if res.log else "no log"
    if res.log and res.log_note:
        where += f" ({res.log_note})"
    if len(res.errors) > 1:
        where += f"; {len(res.errors) - 1} more error(s): " + "; ".join(res.errors[1:])
    over = f", {res.overruns} overrun(s), worst {res.worst_overrun_ms:.2f} ms" if g.clock.mode == "realtime" else ""
    if res.lateness:     # realtime: p99.9 of how late ticks were released, and of their response time
        rel, resp = res.lateness["release"], res.lateness["response"]
        over += f", p99.9 release late {rel['p999_ms']:.2f} ms, response {resp['p999_ms']:.2f} ms"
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
                     loop=args.loop, duration=args.duration, ros2_names=_ros2_names(args))
    return _run_graph(g, args, single=_single(args))


def cmd_rerun(args: argparse.Namespace) -> int:
    from .graph import parse_graph
    from .replay import graph_from_log
    text, base, meta = graph_from_log(args.log)
    g = parse_graph(text, file=f"{args.log} (recorded graph)", base_dir=base, ros2_names=_ros2_names(args))
    return _run_graph(g, args, single=_single(args))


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
        return run_router(args.listen, args.connect, ready=ready, config_file=args.config, ros2=args.ros2)
    except RuntimeError as exc:
        return _fail(str(exc))


def cmd_ctl(args: argparse.Namespace) -> int:
    from .ctl import ControlError, send_control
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
    from .graph import parse_yaml
    from .replay import graph_from_log
    names, base = set(), None
    for log in args.logs:
        text, graph_dir, _ = graph_from_log(log)
        try:
            data = parse_yaml(text, str(log))[0]
        except GraphError:
            data = None
        names.add(data.get("report") if isinstance(data, dict) else None)
        base = base or graph_dir
    target = args.using or (names.pop() if len(names) == 1 else None)
    if target is None:
        why = "name none" if names in ({None}, set()) else f"name different ones ({', '.join(map(str, names))})"
        return _fail(f"the logs' graphs {why} under `report:`; pass --using module:function")
    fn = (report_function(target, "--using") if args.using else
          report_function(target, "report", base_dir=base))
    return int(fn([pathlib.Path(p) for p in args.logs], out=pathlib.Path(args.out) if args.out else None,
                  as_json=args.json) or 0)


def report_function(target: str, where: str = "--using", base_dir: pathlib.Path | None = None):
    """The function ``module:function`` names (found as a component's ``type:`` is, beside the
    graph in ``base_dir`` too: :func:`dataflow.resolve.resolve_name`), checked to be a report:
    callable as ``fn(logs, out=..., as_json=...)``; a one-line GraphError naming the target
    otherwise."""
    from .resolve import resolve_name
    mod_name, sep, fn_name = str(target).partition(":")
    if not sep or not mod_name or not fn_name:
        raise GraphError(where, None, str(target), "expected module:function, e.g. components.analysis.report:report")
    try:
        obj = resolve_name(target, base_dir)
    except ValueError as exc:
        raise GraphError(where, None, target, str(exc)) from None
    if not callable(obj) or isinstance(obj, type):
        raise GraphError(where, None, target, f"not a report function (a {type(obj).__name__})")
    try:
        inspect.signature(obj).bind([], out=None, as_json=False)
    except TypeError:
        raise GraphError(where, None, target, f"not a report function: {fn_name}{inspect.signature(obj)} "
                         "does not take (logs, out=..., as_json=...)") from None
    except ValueError:   # a builtin without a signature
        raise GraphError(where, None, target, "not a report function (no Python signature)") from None
    return obj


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


# ------------------------------------------------------------------------------ flag values

def _duration_flag(v: str) -> str:
    """A ``--duration``/``--start-timeout`` style value, checked here so the error names the flag."""
    try:
        parse_duration(v)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return v


def _number_flag(lowest: float, inclusive: bool, what: str):
    """An argparse type: a finite number above ``lowest`` (or equal, when ``inclusive``)."""
    def parse(v: str) -> float:
        try:
            x = float(v)
        except ValueError:
            x = math.nan
        if not (x >= lowest if inclusive else x > lowest) or not x < math.inf:
            raise argparse.ArgumentTypeError(f"expected {what}, got {v!r}")
        return x
    return parse


_positive = _number_flag(0.0, False, "a positive finite number")
_non_negative = _number_flag(0.0, True, "a number of seconds >= 0")


# ------------------------------------------------------------------------------ completion

def _files(*suffixes: str):
    """An argcomplete completer: folders, and files ending with one of ``suffixes``."""
    def complete(prefix: str, **_: Any) -> list[str]:
        d, _, stem = prefix.rpartition("/")
        folder = pathlib.Path(d or ".")
        try:
            entries = sorted(folder.iterdir())
        except OSError:
            return []
        out = []
        for e in entries:
            name = (d + "/" if d else "") + e.name
            if not e.name.startswith(stem) or (e.name.startswith(".") and not stem.startswith(".")):
                continue
            if e.is_dir():
                out.append(name + "/")
            elif e.name.endswith(suffixes):
                out.append(name)
        return out
    return complete


def _set_completer(prefix: str, parsed_args: argparse.Namespace, **_: Any) -> list[str]:
    """``--set`` keys of the graph given on the line (``graph``, or replay's ``--through``)."""
    from .graph import settable_keys
    graph = getattr(parsed_args, "graph", None) or getattr(parsed_args, "through", None)
    if not graph:
        return []
    try:
        return [k + "=" for k in settable_keys(graph)]
    except Exception:    # a half-written graph: nothing to offer
        return []


def cmd_completion(args: argparse.Namespace) -> int:
    try:
        import argcomplete
    except ImportError:
        return _fail("completion needs argcomplete: pip install argcomplete", EXIT_FAILED)
    print(argcomplete.shellcode(["dataflow"], shell=args.shell))
    return EXIT_OK


def _autocomplete(ap: argparse.ArgumentParser) -> None:
    """Under the shell's completion hook (``_ARGCOMPLETE`` set): print the completions and exit."""
    try:
        import argcomplete
    except ImportError:
        return
    argcomplete.autocomplete(ap)


# ------------------------------------------------------------------------------ the parser

def _add(p: argparse.ArgumentParser, *names: str, completer=None, **kw: Any) -> argparse.Action:
    action = p.add_argument(*names, **kw)
    if completer is not None:
        action.completer = completer     # read by argcomplete
    return action


def _processes(p: argparse.ArgumentParser, default: str) -> None:
    """One spelling on run, replay and rerun; the old flags stay as hidden aliases."""
    _add(p, "--processes", choices=PROCESSES, default=None,
         help="single: every component in this process (every hop a local call); multi: one worker "
              f"process per placement group (default: {default})")
    _add(p, "--single-process", dest="processes", action="store_const", const="single", help=argparse.SUPPRESS)
    _add(p, "--multi-process", dest="processes", action="store_const", const="multi", help=argparse.SUPPRESS)
    p.set_defaults(processes_default=default)


def _record(p: argparse.ArgumentParser, default: str) -> None:
    _add(p, "--record", metavar="PATH", completer=_files(".mcap"), help=f"the log to write (default {default})")
    _add(p, "--no-record", action="store_true", help="write no log")
    _add(p, "--ros2-names", action="store_true",
         help="name the log's channels as ROS 2 topics, /component/port (as record: {ros2_names: true})")


def _clock(p: argparse.ArgumentParser, duration_help: str) -> None:
    _add(p, "--duration", type=_duration_flag, metavar="T", help=duration_help)
    _add(p, "--mode", choices=["sim", "realtime"],
         help="sim: lockstep, as fast as possible; realtime: at the wall-clock pace (overrides clock.mode)")
    _add(p, "--speed", type=_positive, metavar="X", help="realtime speed factor, e.g. 2 for twice real time")


def _live(p: argparse.ArgumentParser) -> None:
    _add(p, "--control", action="store_true", help="accept `dataflow ctl` (on by default in realtime)")
    _add(p, "--paused", action="store_true", help="start paused (step with `dataflow ctl RUN step`)")
    _add(p, "--live", nargs="?", const="127.0.0.1:8765", metavar="HOST:PORT",
         help="stream the recorded topics to Foxglove (a WebSocket server; default 127.0.0.1:8765, "
              "Foxglove's default connection)")
    _add(p, "--live-rate", type=_non_negative, default=50.0, metavar="HZ",
         help="in sim mode, at most HZ messages a second of sim time per topic to the viewer (default 50; "
              "0: all; realtime mode streams all)")
    _add(p, "--live-wait", nargs="?", type=_positive, const=120.0, metavar="S",
         help="hold tick 0 until a viewer subscribes (at most S seconds, default 120)")
    _add(p, "--ros2", nargs="?", type=int, const=0, metavar="DOMAIN",
         help="publish the recorded topics to ROS 2 (rmw_zenoh's keys, tokens and attachments) under "
              "/dataflow/<graph> in DOMAIN (default 0)")
    _add(p, "--ros2-connect", nargs="+", metavar="ENDPOINT",
         help="the zenoh router ROS 2 nodes meet at (default tcp/127.0.0.1:7447, rmw_zenohd's)")


def _sets(p: argparse.ArgumentParser) -> None:
    _add(p, "--set", action="append", metavar="C.P=V", completer=_set_completer,
         help="override a param, e.g. vehicle.mu=0.7 or clock.duration=20s (value parsed as YAML); repeatable")


def _debug(p: argparse.ArgumentParser, default: Any) -> None:
    _add(p, "--debug", action="store_true", default=default, help="on an error, print the traceback too")


def _run_parser(sub) -> None:
    p = sub.add_parser("run", help="run a graph", description="Run a graph and record it.")
    _add(p, "graph", completer=_files(".yaml", ".yml"), help="the graph file (YAML)")
    _sets(p)
    _clock(p, "simulated duration, e.g. 60s (overrides clock.duration)")
    _record(p, "logs/<graph>-<time>.mcap")
    _processes(p, "multi")
    _live(p)
    _add(p, "--host", help="run only the components placed on this host of the graph's hosts:")
    _add(p, "--listen", nargs="+", metavar="ENDPOINT", help="extra zenoh endpoints to listen on")
    _add(p, "--connect", nargs="+", metavar="ENDPOINT", help="zenoh endpoints to dial (a router, hosts)")
    _add(p, "--run-id", help="the run id (hosts of one run must agree; default: learnt from the clock host)")
    _add(p, "--start-timeout", type=_positive, metavar="S", help="how long to wait for every component [s] (60)")
    _add(p, "--tick-timeout", type=_non_negative, metavar="S",
         help="end the run when a component's step, setup or reset has not returned for S seconds "
              "(default 60; 0: never)")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_run)


def _replay_parsers(sub) -> None:
    p = sub.add_parser("replay", help="replay a log through live components (a graph rewrite)",
                       description="Players stand in for the --replace components and publish their "
                                   "recorded outputs; everything else runs live under the same clock.")
    _add(p, "log", completer=_files(".mcap"), help="the recorded log (MCAP)")
    _add(p, "--through", metavar="GRAPH", completer=_files(".yaml", ".yml"),
         help="the graph to run (default: the one recorded in LOG)")
    _add(p, "--replace", metavar="C1,C2", help="components whose outputs come from the log, e.g. reference")
    _record(p, "logs/<graph>-<time>.mcap")
    _clock(p, "how long to run (simulated), e.g. 120s (default: the replayed window)")
    _add(p, "--loop", action="store_true", help="replay the window over and over (until --duration or Ctrl-C)")
    _add(p, "--start", metavar="T", help="first time to replay (log time, e.g. 12.5s)")
    _add(p, "--end", metavar="T", help="last time to replay (log time)")
    _add(p, "--topics", nargs="+", metavar="PATTERN", help="replay only these topics (fnmatch patterns)")
    _add(p, "--remap", nargs="+", metavar="FROM=TO", help="log topic FROM feeds graph topic TO")
    _sets(p)
    _processes(p, "single")
    _live(p)
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("rerun", help="run again exactly what a log was recorded from",
                       description="Run the graph, params and seeds recorded in LOG again.")
    _add(p, "log", completer=_files(".mcap"), help="the log whose run to repeat (MCAP)")
    _record(p, "logs/<graph>-<time>.mcap")
    _processes(p, "single")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_rerun)


def _log_parsers(sub) -> None:
    p = sub.add_parser("compare", help="compare two logs signal by signal (exit 0 within tolerance, 1 not)")
    _add(p, "a", metavar="A", completer=_files(".mcap"), help="the first log (MCAP)")
    _add(p, "b", metavar="B", completer=_files(".mcap"), help="the second log (MCAP)")
    _add(p, "--signals", nargs="+", metavar="PATTERN", help="topic or topic.field patterns (default: all)")
    _add(p, "--tol", nargs="+", metavar="SIGNAL=VALUE", help="absolute tolerance per signal pattern")
    _add(p, "--json", action="store_true", help="last line: a JSON list, one object per signal")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("report", help="the report the logs' graph names (report: module:function)")
    _add(p, "logs", nargs="+", metavar="LOG", completer=_files(".mcap"), help="the logs to report on (MCAP)")
    _add(p, "--out", metavar="DIR", help="where figures and tables go (the report's default: ./report)")
    _add(p, "--json", action="store_true", help="stdout is only JSON: a list, one object per log")
    _add(p, "--using", metavar="MODULE:FUNCTION",
         help="the report function, called as f(logs, out=..., as_json=...) (default: from the logs)")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("recover", help="rebuild a valid log from a damaged one")
    _add(p, "broken", metavar="BROKEN", completer=_files(".mcap"), help="the damaged log (e.g. cut short by a crash)")
    _add(p, "out", metavar="OUT", completer=_files(".mcap"), help="the log to write (every whole message kept)")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("info", help="describe a recorded log")
    _add(p, "log", completer=_files(".mcap"), help="the log (MCAP)")
    _add(p, "--json", action="store_true", help="one JSON object instead of the table")
    _add(p, "--graph", action="store_true", help="print the graph the log was recorded from")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_info)


def _other_parsers(sub) -> None:
    p = sub.add_parser("validate", help="check a graph without running it")
    _add(p, "graph", completer=_files(".yaml", ".yml"), help="the graph file (YAML)")
    _sets(p)
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("router", help="run a zenoh router so hosts that cannot reach each other meet")
    _add(p, "--listen", nargs="+", required=True, metavar="ENDPOINT", help="where to listen, e.g. tcp/0.0.0.0:7447")
    _add(p, "--connect", nargs="+", metavar="ENDPOINT", help="other routers to dial")
    _add(p, "--config", metavar="FILE", completer=_files(".json5", ".json", ".yaml"),
         help="a zenoh config file (TLS, authentication)")
    _add(p, "--ros2", action="store_true",
         help="a router for ROS 2 (rmw_zenohd's transport) where --ros2 runs and ROS 2 nodes meet, e.g. "
              "--listen tcp/127.0.0.1:7447")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_router)

    p = sub.add_parser("ctl", help="control a running graph: pause, resume, step [N], seek T, speed X, status")
    _add(p, "run_id", metavar="RUN-ID", help="the run id `dataflow run` printed")
    _add(p, "command", choices=["pause", "resume", "step", "seek", "speed", "status"], help="what to do")
    _add(p, "value", nargs="?", help="step: N ticks (1); seek: a time such as 12.5s; speed: a factor")
    _add(p, "--connect", metavar="ENDPOINT", help="the run's zenoh endpoint (default: from the run dir)")
    _add(p, "--json", action="store_true", help="print the run's state as JSON")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_ctl)

    p = sub.add_parser("campaign", help="run a graph over many scenarios (factors, random draws), scored by "
                                        "its report's metrics, on a local pool or a Dask cluster")
    _add(p, "file", metavar="FILE", completer=_files(".yaml", ".yml"), help="the campaign file (YAML)")
    _add(p, "--out", metavar="DIR", help="where the results go (default logs/campaigns/<name>)")
    _add(p, "--workers", type=int, metavar="N", help="local worker processes (default: the number of cores)")
    _add(p, "--cluster", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    _add(p, "--shared-out", action="store_true",
         help="with --cluster: the workers see --out too (a shared folder): they write the kept logs there")
    _add(p, "--resume", action="store_true", help="run only the cases OUT's results lack")
    _add(p, "--dry-run", action="store_true", help="list the cases and estimate the time; run nothing else")
    _add(p, "--no-figures", action="store_true", help="no figures in OUT/figures")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("types", help="the message types of modules or graphs: fields, units, schema names")
    _add(p, "targets", nargs="*", metavar="MODULE|GRAPH", completer=_files(".yaml", ".yml"),
         help="a module (e.g. components.msgs: the types it defines) or a graph file (the types of its ports)")
    _add(p, "--markdown", action="store_true", help="a Markdown page (docs/messages.md is this for components.msgs)")
    _add(p, "--ros2-package", metavar="OUT",
         help="write ROS 2 interface packages into OUT, one per ROS package of the types (package.xml, "
              "CMakeLists.txt, msg/*.msg) for colcon build; standard ROS 2 types are dependencies")
    _debug(p, argparse.SUPPRESS)
    p.set_defaults(func=cmd_types)


def cmd_campaign(args: argparse.Namespace) -> int:
    from .campaign import default_out, dry_run, load_campaign, run_campaign
    camp = load_campaign(args.file)
    workers = args.workers or os.cpu_count() or 1
    if args.workers is not None and args.workers < 1:
        return _fail(f"--workers {args.workers}: expected a number of processes >= 1")
    if args.dry_run:
        cases, estimate = dry_run(camp, workers)
        for c in cases:
            print(f"{c.id}  {pathlib.Path(c.graph).name}  seed={c.seed}  " + " ".join(c.sets))
        print(f"{len(cases)} cases; {estimate}")
        return EXIT_OK
    out = pathlib.Path(args.out) if args.out else default_out(camp)
    if args.cluster:
        from .campaign.pools import DaskPool
        try:
            pool = DaskPool(args.cluster, shared_out=args.shared_out)
        except ValueError as exc:
            return _fail(str(exc))
    else:
        from .campaign.pools import LocalPool
        pool = LocalPool(workers)
    res = run_campaign(camp, out=out, pool=pool, resume=args.resume, figures=not args.no_figures)
    if args.resume:
        print(f"resumed: {res.cases - res.ran} of {res.cases} cases were in {out}, {res.ran} to run",
              file=sys.stderr)
    for note in res.notes:
        print(f"note: {note}", file=sys.stderr)
    o = res.to_json()
    line = (f"campaign {camp.name}: {o['cases']} cases, {o['passed']} passed, {o['failed']} failed, "
            f"{o['errors']} error(s), {o['km']:.1f} km in {o['wall_s']:.0f} s; {out}/summary.md")
    if res.interrupted:
        import signal
        print(f"error: {line}; interrupted: --resume runs the rest", file=sys.stderr)
        print(json.dumps(o))
        return EXIT_INTERRUPTED if res.signal == signal.SIGINT else 143
    print(line)
    print(json.dumps(o))
    return EXIT_OK


def cmd_types(args: argparse.Namespace) -> int:
    from .catalog import describe, markdown, types_of
    try:
        types = types_of(args.targets)
    except ValueError as exc:
        return _fail(str(exc))
    if not types:
        return _fail(f"no message type in {' '.join(args.targets) or 'the modules imported'}")
    if args.ros2_package:
        return _ros2_packages(types, args)
    print(markdown(types) if args.markdown else describe(types), end="")
    return EXIT_OK


def _ros2_packages(types: list, args: argparse.Namespace) -> int:
    from .ros2 import ros2_definitions, write_ros2_packages
    if any(t.endswith((".yaml", ".yml")) or pathlib.Path(t).is_file() for t in args.targets):
        from .record import Overrun      # what a recorder writes itself (clock/overrun, realtime runs)
        types = types + [Overrun] if all(t.schema_name != Overrun.schema_name for t in types) else types
    try:
        _, _, standard = ros2_definitions(types)
        dirs = write_ros2_packages(types, args.ros2_package)
    except ValueError as exc:
        return _fail(str(exc))
    for d in dirs:
        msgs = sorted(p.stem for p in (d / "msg").glob("*.msg"))
        print(f"{d}: package.xml, CMakeLists.txt, msg/ ({', '.join(msgs)})")
    deps = sorted({n.split("/")[0] for n in standard})
    if deps:
        print(f"standard ROS 2 types, not written (dependencies): {', '.join(sorted(standard))}")
    if not dirs:
        print("no package to write: every type is a standard ROS 2 type")
    else:
        print(f"build them in a ROS 2 workspace: colcon build --base-paths {args.ros2_package}")
    return EXIT_OK


def _completion_parser(sub) -> None:
    p = sub.add_parser("completion", help="print the shell completion script",
                       description='Shell completion: eval "$(dataflow completion bash)" (or zsh, fish) in '
                                   'your shell\'s rc file; the same as eval "$(register-python-argcomplete dataflow)".')
    _add(p, "shell", choices=["bash", "zsh", "fish"], help="the shell to complete in")
    p.set_defaults(func=cmd_completion)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    ap = _Parser(prog="dataflow", description="Run, record and inspect graphs of time-stamped components.",
                 epilog="Exit status: 0 ok, 1 a run or comparison failed, 2 bad input, 130 interrupted. "
                        'Completion: eval "$(dataflow completion bash)".')
    _add(ap, "--version", action="version", version=f"dataflow {__version__}", help="print the version and exit")
    _debug(ap, False)
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND", parser_class=_Parser,
                            help="what to do (`dataflow COMMAND -h` for its flags)")
    _run_parser(sub)
    _other_parsers(sub)
    _replay_parsers(sub)
    _log_parsers(sub)
    _completion_parser(sub)
    return ap


# ------------------------------------------------------------------------------ main

_BAD_PATH = (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError)


def _error_line(exc: BaseException) -> tuple[str, int]:
    """The one line and exit status of an exception that reached the top."""
    if isinstance(exc, ParamError):
        return f"{exc.key}: {exc.message}" if exc.key else exc.message, EXIT_USAGE
    if isinstance(exc, (GraphError, LogError)):
        return str(exc), EXIT_USAGE
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", EXIT_INTERRUPTED
    if isinstance(exc, OSError):
        what = exc.strerror or str(exc) or type(exc).__name__
        where = exc.filename if exc.filename is not None else None
        line = f"{where}: {what}" if where is not None else what
        # a path the command line named that cannot be used is bad input; a disk that fills or
        # fails during the work is a failed run
        return line, EXIT_USAGE if isinstance(exc, _BAD_PATH) else EXIT_FAILED
    tb = traceback.extract_tb(exc.__traceback__)
    at = f"at {tb[-1].filename}:{tb[-1].lineno}; " if tb else ""
    return f"{type(exc).__name__}: {exc} ({at}run with --debug for the traceback)", EXIT_FAILED


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    if "_ARGCOMPLETE" in os.environ:
        _autocomplete(ap)            # prints the completions and exits
    argv = sys.argv[1:] if argv is None else list(argv)
    args = ap.parse_args(argv)
    if args.cmd is None:             # bare `dataflow`: the help, as argparse's usage error would
        ap.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return args.func(args)
    except BrokenPipeError:
        raise                        # entry() quiets stdout and exits 141
    except (Exception, KeyboardInterrupt) as exc:
        if args.debug:
            traceback.print_exc()
        line, code = _error_line(exc)
        return _fail(line, code)


def entry() -> None:
    try:
        code = main()
        sys.stdout.flush()           # a closed pipe shows here for output still buffered
    except BrokenPipeError:
        # the reader went away (`| head -1`): nothing more to say to it; point stdout at
        # /dev/null so the interpreter's own flush at exit stays quiet (Python's documented idiom)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        code = EXIT_PIPE
    sys.exit(code)


if __name__ == "__main__":
    entry()
