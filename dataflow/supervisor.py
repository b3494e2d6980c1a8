"""The supervisor: starts one worker process per placement group, keeps the clock, watches.

It waits until every worker is ready (each saw every component's liveliness token) before tick 0,
grants the horizon (a window ahead of the slowest process in ``sim`` mode, tick by tick at the
wall-clock pace in ``realtime`` mode), and stops the run when every process has completed the
last tick, when a worker reports an error, when a component's liveliness token disappears or a
worker exits, or on SIGINT/SIGTERM.  Every way out tells the workers to stop, so the recorder
finishes its file.
"""

from __future__ import annotations

import json
import os
import pathlib
import signal
import struct
import subprocess
import sys
import tempfile
import threading
from typing import Any

from .clock import Clock, monotonic_ns
from .graph import RECORDER, Graph
from .runtime import Progress, RunResult, _Signals, new_run_id, recorder_info
from .transport import ctl_key, live_key, open_listening, poll_tokens, prepare_runtime_env, publisher, ready_key

_Q = struct.Struct("<q")

__all__ = ["run_multi"]


class _State:
    def __init__(self, procs: list[str]):
        self.cv = threading.Condition()
        self.progress = {p: -1 for p in procs}
        self.ready: set[str] = set()
        self.said_ready: set[str] = set()     # local workers that said so on their pipe
        self.error: str | None = None
        self.error_component: str | None = None
        self.lost: list[tuple[str, str]] = []
        self.fail_tick: int | None = None
        self.alive: set[str] = set()
        self.reported_at: dict[str, int] = {}     # when each process last reported progress
        self.late_by: dict[str, int] = {}         # overruns, blamed on the last process to finish


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "is not responding"
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with status {code}"


def run_multi(graph: Graph, *, record_path: pathlib.Path | None = None, run_id: str | None = None,
              progress: bool | None = None, argv: list[str] | None = None, start_timeout: float = 60.0,
              python: str | None = None, on_start: Any = None, start_paused: bool = False,
              host: str | None = None, listen: list[str] | None = None, connect: list[str] | None = None,
              tick_timeout: float | None = None) -> RunResult:
    """Run the graph with one OS process per placement group (``process:``).

    ``host``: run only the groups placed on that host of the graph's ``hosts:``; the clock host
    keeps the clock and coordinates, the others follow it (see :mod:`dataflow.hosts`).
    ``listen``/``connect``: extra zenoh endpoints of this run's session (a router, other hosts).
    ``tick_timeout``: stop the run when no tick completes for that long [s] (a hung worker).
    """
    clk = graph.clock
    if record_path is None and host is None:   # hosts of one run must see the same graph
        graph = graph.without_recorder()
    groups = graph.processes()
    procs = list(groups)
    hs = None
    if host is not None:
        if host not in graph.hosts:
            raise ValueError(f"--host {host}: the graph has no such host (hosts: {', '.join(graph.hosts) or 'none'})")
        hs = graph.hosts[host]
        if host != graph.clock_host:
            from .hosts import follow
            return follow(graph, host, record_path=record_path, run_id=run_id, argv=argv,
                          start_timeout=start_timeout, python=python, listen=listen, connect=connect)
    run_id = run_id or new_run_id()
    local = [p for p in procs if host is None or graph.host_of(p) == host]
    st = _State(procs)
    loop = "127.0.0.1"
    session, sup_ep = open_listening(loop, list(connect or []) + list(hs.connect if hs else ()),
                                     extra_listen=list(listen or []) + list(hs.listen if hs else ()),
                                     # dialling out (a router, other hosts): route for the local workers
                                     mode="router" if (hs or connect or listen) else "peer",
                                     config_file=hs.zenoh_config if hs else None)
    clock = Clock(clk.mode, clk.period_ns, clk.n_ticks, speed=clk.speed, window=clk.window)
    workers: dict[str, subprocess.Popen] = {}
    logs: dict[str, Any] = {}
    status, error = "completed", None
    prog = Progress(clk.n_ticks, clk.period_ns, progress)
    t0 = monotonic_ns()
    liv = session.liveliness()
    sup_token = liv.declare_token(f"dataflow/{run_id}/_sup")
    run_token = liv.declare_token(f"dataflow/_runs/{graph.name}/{run_id}") if hs else None
    stop_pub = publisher(session, ctl_key(run_id, "stop"))
    horizon_pub = publisher(session, ctl_key(run_id, "horizon"))
    event_pub = publisher(session, ctl_key(run_id, "event"))

    def on_progress(zs) -> None:
        proc = str(zs.key_expr).rsplit("/", 1)[-1]
        (p,) = _Q.unpack(zs.payload.to_bytes())
        with st.cv:
            if p > st.progress.get(proc, -1):
                st.progress[proc] = p
                st.reported_at[proc] = monotonic_ns()
            st.cv.notify_all()

    def on_error(zs) -> None:
        msg = json.loads(zs.payload.to_bytes())
        with st.cv:
            if st.error is None:
                st.error = msg.get("message") or "worker failed"
                st.error_component = msg.get("component")
                st.fail_tick = msg.get("tick")
            st.cv.notify_all()

    def on_live(zs) -> None:
        import zenoh
        parts = str(zs.key_expr).split("/")
        with st.cv:
            if zs.kind == zenoh.SampleKind.DELETE:
                st.lost.append((parts[-2], parts[-1]))
            else:
                st.alive.add(parts[-1])
            st.cv.notify_all()

    def on_ready(zs) -> None:
        import zenoh
        proc = str(zs.key_expr).rsplit("/", 1)[-1]
        with st.cv:
            if zs.kind == zenoh.SampleKind.PUT:
                st.ready.add(proc)
            st.cv.notify_all()

    subs = [session.declare_subscriber(ctl_key(run_id, "progress/*"), on_progress),
            session.declare_subscriber(ctl_key(run_id, "error"), on_error),
            liv.declare_subscriber(live_key(run_id, "*", "*"), on_live, history=True),
            liv.declare_subscriber(ready_key(run_id, "*"), on_ready, history=True)]
    info = recorder_info(graph, run_id, clk.mode, argv)
    info.pop("topics")
    from .control import ControlServer, apply_command
    seekable = any(getattr(c.cls, "seekable", False) for c in graph.components.values())

    def on_seek(k0: int, start_ns: int) -> None:
        event_pub.put(json.dumps({"kind": "rebase", "data": {"from_tick": k0, "start_ns": start_ns}}).encode())

    def handle(cmd: str, value: Any) -> dict:
        with st.cv:
            state = apply_command(clock, cmd, value, on_seek if seekable else None)
            state["progress"] = min(st.progress.values())
            st.cv.notify_all()
        return state
    ctl = ControlServer(session, run_id, sup_ep, handle)
    result = None
    def on_line(proc: str, line: str) -> None:   # a local worker's word on its stdout
        if line == "ready":
            with st.cv:
                st.said_ready.add(proc)
                st.cv.notify_all()

    def settle() -> None:
        """A local worker that said it is ready is, once its tokens reached us: it declared its
        subscribers (horizon, stop, ...) before them on the same link, so we know those by then
        (the pipe alone could overtake them)."""
        for p in st.said_ready - st.ready:
            if all(c in st.alive for c in groups[p]):
                st.ready.add(p)

    mesh = not (hs or connect or listen)
    with _Signals() as sig:
        try:
            spawn_workers(graph, local, run_id=run_id, sup_ep=sup_ep, record_path=record_path, info=info,
                          start_timeout=start_timeout, python=python, workers=workers, logs=logs,
                          mesh=mesh, on_line=on_line)
            # ---- wait until every process is ready ------------------------------------------
            deadline = monotonic_ns() + int(start_timeout * 1e9)
            polled = monotonic_ns()
            with st.cv:
                while True:
                    settle()
                    if len(st.ready) >= len(procs):
                        break
                    dead = _dead(workers)
                    if st.error or dead or sig.received is not None:
                        break
                    if monotonic_ns() > deadline:
                        missing = sorted(set(procs) - st.ready)
                        comps = [c for p in missing for c in groups[p] if c not in st.alive]
                        if comps:   # those never announced; else: announced, but their peers not seen
                            missing = sorted({graph.components[c].process for c in comps})
                        else:
                            comps = [c for p in missing for c in groups[p]]
                        where = ""
                        if graph.hosts:
                            where = " (on host(s) " + ", ".join(sorted({graph.host_of(p) or "?" for p in missing})) + ")"
                        stuck = "".join(_where_stuck(p, workers[p], logs[p], run_id) for p in missing if p in workers)
                        for p in missing:   # stuck: they would not hear the stop either
                            if p in workers and workers[p].poll() is None:
                                workers[p].kill()
                        raise _Abort(f"start timeout ({start_timeout:g} s): component(s) "
                                     f"{', '.join(comps)}{where} did not announce themselves{stuck}")
                    st.cv.wait(0.05)
                    if monotonic_ns() - polled > 1_000_000_000:   # a fallback query now and then
                        polled = monotonic_ns()
                        st.cv.release()
                        try:   # the tokens of the mesh's workers, or the ready tokens of clients
                            found = poll_tokens(session, live_key(run_id, "*", "*") if mesh
                                                else ready_key(run_id, "*"), 0.3)
                        finally:
                            st.cv.acquire()
                        if mesh:
                            st.alive.update(k.rsplit("/", 1)[-1] for k in found)
                        else:
                            st.ready.update(k.rsplit("/", 1)[-1] for k in found)
            # ---- run ------------------------------------------------------------------------
            if on_start is not None:
                on_start(run_id)
            clock.start()
            if start_paused:
                clock.pause()
            t0 = monotonic_ns()
            published = -1
            last_seen = -1
            last_change = monotonic_ns()
            n = clk.n_ticks
            quarter = max(1, clk.window // 4)
            while True:
                with st.cv:
                    if sig.received is not None:
                        status = "interrupted"
                        error = f"interrupted by {signal.Signals(sig.received).name}"
                        break
                    if st.error is not None:
                        raise _Abort(st.error)
                    dead = _dead(workers)
                    if st.lost and not dead:
                        proc = st.lost[0][0]
                        w = workers.get(proc)
                        try:   # the token went first; give the exit status a moment to show
                            code = w.wait(0.5) if w else None
                        except subprocess.TimeoutExpired:
                            code = None
                        if code != 0:   # and the worker's own report, if it sent one
                            grace = monotonic_ns() + 300_000_000
                            while st.error is None and monotonic_ns() < grace:
                                st.cv.wait(0.05)
                        if st.error is not None:
                            raise _Abort(st.error)
                        why = _describe_exit(code) if code is not None else "lost its liveliness token"
                        where = f"host {graph.host_of(proc)!r}, " if graph.hosts else ""
                        pid = f", pid {w.pid}" if w else ""
                        raise _Abort(f"{_who(groups[proc])} ({where}process {proc!r}{pid}) {why}", groups[proc][0])
                    if dead:
                        proc, code = dead[0]
                        if code != 0 and st.error is None:   # its own report may still be on the way
                            grace = monotonic_ns() + 500_000_000
                            while st.error is None and monotonic_ns() < grace:
                                st.cv.wait(0.05)
                            if st.error is not None:
                                raise _Abort(st.error)
                        raise _Abort(f"{_who(groups[proc])} (process {proc!r}, pid "
                                     f"{workers[proc].pid}) {_describe_exit(code)}{_tail(logs[proc])}",
                                     groups[proc][0])
                    low = min(st.progress.values())
                    if low >= n - 1:
                        break
                    now_ns = monotonic_ns()
                    if low != last_seen or clock.paused:
                        last_change = now_ns
                    elif tick_timeout and now_ns - last_change > tick_timeout * 1e9:
                        behind = sorted(p for p, v in st.progress.items() if v == low)
                        where = [f"{p!r}" + (f" on host {graph.host_of(p)!r}" if graph.hosts else "") for p in behind]
                        raise _Abort(f"no tick completed for {tick_timeout:g} s: process(es) {', '.join(where)} "
                                     f"({', '.join(c for p in behind for c in groups[p])}) stuck after tick {low}",
                                     groups[behind[0]][0])
                    if low != last_seen:
                        last_seen = low
                        prog.update(low + 1, clock.overruns.count)
                        for k, late in clock.completed(low):
                            laggard = max(st.reported_at, key=st.reported_at.get) if st.reported_at else "?"
                            st.late_by[laggard] = st.late_by.get(laggard, 0) + 1
                            event_pub.put(json.dumps({"kind": "overrun", "data": {
                                "tick": k, "late_ns": late, "t": clk.start_ns + k * clk.period_ns,
                                "seq": clock.overruns.count - 1}}).encode())
                    h = clock.horizon(low)
                    if h > published and (h - published >= quarter or clock.realtime or h >= n - 1
                                          or published < 0):
                        published = h
                        horizon_pub.put(_Q.pack(h))
                    if clock.realtime:
                        nxt = clock.next_release_ns()
                        wait = 0.1 if nxt is None else max(0.0, min(0.1, (nxt - monotonic_ns()) / 1e9))
                    else:
                        wait = 0.1
                    st.cv.wait(wait)
        except _Abort as exc:
            status, error = "failed", str(exc)
            st.error_component = st.error_component or exc.component
        finally:
            wall = (monotonic_ns() - t0) / 1e9
            prog.close()
            ticks = min(st.progress.values()) + 1 if st.progress else 0
            result = RunResult(run_id, status, ticks, ticks * clk.period_ns / 1e9, wall, record_path,
                               overruns=clock.overruns.count, worst_overrun_ms=clock.overruns.worst_ns / 1e6,
                               overruns_by_component={
                                   ",".join(groups.get(p, [p])) + (f"@{graph.host_of(p)}" if graph.hosts else ""): n
                                   for p, n in sorted(st.late_by.items())},
                               error=error, processes=len(procs))
            try:
                stop_pub.put(json.dumps({"status": status, "summary": result.summary(),
                                         "fail_tick": st.fail_tick}).encode())
            except Exception:
                pass
            _reap(workers, timeout=5.0)
            for w in workers.values():
                if w.returncode not in (0, None) and result.status == "completed":
                    result.status = "failed"
                    result.error = f"a worker exited with status {w.returncode}"
            for s in subs:
                try:
                    s.undeclare()
                except Exception:
                    pass
            ctl.close()
            sup_token.undeclare()
            if run_token is not None:
                run_token.undeclare()
            session.close()
            for f in logs.values():
                f.close()
    return result


class _Abort(Exception):
    def __init__(self, message: str, component: str | None = None):
        super().__init__(message)
        self.component = component


def spawn_workers(graph: Graph, local: list[str], *, run_id: str, sup_ep: str,
                  record_path: pathlib.Path | None, info: dict, start_timeout: float, python: str | None,
                  workers: dict, logs: dict, mesh: bool = True, on_line: Any = None) -> None:
    """Start the workers of the placement groups ``local``; each connects to ``sup_ep`` and, with
    ``mesh``, to the workers started before it (one direct link per pair).  Behind a router-mode
    session (hosts, --connect) the workers are zenoh clients of that router: peers behind a router
    left a worker's token unseen now and then.  ``on_line(process, line)`` gets each line a
    worker prints after its endpoint (``ready``), from a thread of its own."""
    groups = graph.processes()
    host = "127.0.0.1"
    specs = {}
    for proc in local:   # every interpreter starts (imports) at once ...
        specs[proc] = {"run_id": run_id, "process": proc, "components": groups[proc],
                       "graph_text": graph.text, "graph_file": graph.file,
                       "base_dir": str(graph.base_dir),
                       "record_path": str(record_path) if record_path and RECORDER in groups[proc] else None,
                       "recorder_info": info if RECORDER in groups[proc] else None,
                       "start_timeout": start_timeout + 2.0, "cpus": list(graph.cpus.get(proc, ())),
                       "host": host}
        logs[proc] = tempfile.TemporaryFile(mode="w+b")
        cmd = [python or sys.executable, "-m", "dataflow.worker", "--run-id", run_id,
               "--process", proc, "--components", ",".join(groups[proc])]
        env = dict(os.environ)
        prepare_runtime_env(env)
        env["PYTHONPATH"] = os.pathsep.join([str(pathlib.Path.cwd())] + [p for p in sys.path if p])
        workers[proc] = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=logs[proc], env=env, start_new_session=True)
    # ... and they open their sessions in turn: each picks its own free port, connects to the
    # supervisor and to every worker before it (one link a pair, and no two runs can ever
    # fight over a port chosen for them), makes all its zenoh declarations, and only then says
    # where it listens.  So the start-up declarations of two processes never overlap a
    # connection between them (zenoh 1.10.2 deadlocks there now and then: transport.wait_peers).
    endpoints: list[str] = []
    deadline = monotonic_ns() + int(start_timeout * 1e9)
    for proc in local:
        w = workers[proc]
        spec = dict(specs[proc], connect=[sup_ep] + (endpoints if mesh else []),
                    mode="peer" if mesh else "client")
        try:
            w.stdin.write(json.dumps(spec).encode())
            w.stdin.close()
        except BrokenPipeError:
            pass
        lines = _Lines(w)
        line = lines.next(deadline)
        if line is None or not line.startswith("endpoint "):
            try:
                code = w.wait(2.0)
            except subprocess.TimeoutExpired:
                code = None
            raise _Abort(f"{_who(groups[proc])} (process {proc!r}, pid {w.pid}) "
                         + (f"{_describe_exit(code)}{_tail(logs[proc])}" if code is not None
                            else f"did not open its zenoh session within {start_timeout:g} s"
                                 f"{_where_stuck(proc, w, logs[proc], run_id)}"),
                         groups[proc][0])
        endpoints.append(line.split(" ", 1)[1])
        if on_line is not None:
            threading.Thread(target=lines.pump, args=(lambda ln, p=proc: on_line(p, ln),),
                             name=f"dataflow-lines-{proc}", daemon=True).start()


class _Lines:
    """The lines a worker prints on its stdout."""

    def __init__(self, w: subprocess.Popen):
        self.w = w
        self.buf = b""
        self.eof = False

    def next(self, deadline_ns: int) -> str | None:
        """The next line (None at the end of the pipe, or if the deadline passed first)."""
        import select
        while b"\n" not in self.buf:
            left = (deadline_ns - monotonic_ns()) / 1e9
            if self.eof or left <= 0:
                return None
            try:
                ready, _, _ = select.select([self.w.stdout], [], [], min(left, 0.5))
                chunk = os.read(self.w.stdout.fileno(), 4096) if ready else None
            except (OSError, ValueError):   # closed meanwhile
                chunk = b""
            if chunk is None:
                continue
            if not chunk:
                self.eof = True
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return line.decode(errors="replace").strip()

    def pump(self, fn: Any) -> None:
        """Hand every further line to ``fn`` until the worker closes its stdout."""
        while not self.eof:
            line = self.next(monotonic_ns() + 3_600_000_000_000)
            if line is not None:
                fn(line)


def _where_stuck(proc: str, w: subprocess.Popen, log: Any, run_id: str, wait_s: float = 2.0) -> str:
    """Where a live worker that is late to start is stuck: it dumps every thread's Python stack
    to its stderr on SIGUSR1 (faulthandler).  The innermost frame of its main thread, for the
    error line, and the whole dump saved to a file named there.  "" when it is gone."""
    if w.poll() is not None:
        return ""
    try:
        log.flush()
        start = os.fstat(log.fileno()).st_size
        os.kill(w.pid, signal.SIGUSR1)
    except OSError:
        return ""
    deadline = monotonic_ns() + int(wait_s * 1e9)
    dump, size, still = "", start, 0
    while monotonic_ns() < deadline:   # bounded: until the dump is whole and stops growing
        threading.Event().wait(0.02)
        now = os.fstat(log.fileno()).st_size
        if now == size and "<module>" in dump:
            still += 1
            if still >= 3:
                break
        else:
            still = 0
        size = now
        # pread: the worker writes through the same open file, whose offset must not move
        dump = os.pread(log.fileno(), max(0, now - start), start).decode(errors="replace")
    main = _main_thread_frame(dump)
    if not main:
        return f"; process {proc!r} (pid {w.pid}) did not dump its stacks"
    path = pathlib.Path(tempfile.gettempdir()) / f"dataflow-{run_id}-{proc}.stacks.txt"
    try:
        path.write_text(dump)
        saved = f" (all threads: {path})"
    except OSError:
        saved = ""
    return f"; process {proc!r} (pid {w.pid}) is stuck at {main}{saved}"


def _main_thread_frame(dump: str) -> str:
    """``file:line in function: source`` of the innermost frame of the main thread (the one
    that runs a ``<module>``) in a faulthandler dump, leaving out the standard library's."""
    import linecache
    import re
    import sysconfig
    stdlib = sysconfig.get_paths()["stdlib"]
    for block in dump.split("\n\n"):
        frames = re.findall(r'File "([^"]+)", line (\d+) in (\S+)', block)
        if any(f[2] == "<module>" for f in frames):
            ours = [f for f in frames if not (f[0].startswith(stdlib) or f[0].startswith("<"))]
            file, line, fn = (ours or frames)[0]
            src = linecache.getline(file, int(line)).strip()
            short = "/".join(pathlib.Path(file).parts[-2:])
            return f"{short}:{line} in {fn}" + (f": {src[:100]}" if src else "")
    return ""


def _who(names: list[str]) -> str:
    if len(names) == 1:
        return f"component {names[0]!r}"
    return "components " + ", ".join(repr(n) for n in names)


def _dead(workers: dict[str, subprocess.Popen]) -> list[tuple[str, int]]:
    return [(p, w.returncode) for p, w in workers.items() if w.poll() is not None]


def _tail(f: Any) -> str:
    try:
        f.flush()
        f.seek(0)
        lines = [ln for ln in f.read().decode(errors="replace").splitlines() if ln.strip()]
    except Exception:
        return ""
    return f": {lines[-1].strip()}" if lines else ""


def _reap(workers: dict[str, subprocess.Popen], timeout: float) -> None:
    deadline = monotonic_ns() + int(timeout * 1e9)
    for w in workers.values():
        left = max(0.0, (deadline - monotonic_ns()) / 1e9)
        try:
            w.wait(left)
        except subprocess.TimeoutExpired:
            w.kill()
            w.wait(5)
