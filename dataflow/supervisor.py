"""The supervisor: starts one worker process per placement group, keeps the clock, watches.

A run goes through four stages, one method each:

- **start** (:meth:`MultiRun.start`): every worker interpreter starts at once, then each gets its
  spec in turn and opens its session (see :func:`dataflow.children.start_in_turn`);
- **ready** (:meth:`MultiRun.wait_ready`): until every worker has set its components up and sees
  every component of the graph;
- **run** (:meth:`MultiRun.run_ticks`): the horizon is granted (a window ahead of the slowest
  process in ``sim`` mode, tick by tick at the wall-clock pace in ``realtime`` mode), realtime
  overruns are counted and blamed, progress is shown;
- **stop** (:meth:`MultiRun.stop`): every worker is told how the run ended, tears its components
  down and says how that went; then the recorder gets the final summary (with any teardown
  error) and closes the log.

In every stage the same checks end the run at once, naming the component: a worker's error
report (on its pipe or over zenoh), a worker that exits or is stopped (SIGSTOP), a component whose
liveliness token disappears, SIGINT/SIGTERM, a start or tick timeout.
"""

from __future__ import annotations

import json
import pathlib
import struct
import threading
from collections import deque
from typing import Any

from .children import Child, Children, release, start_in_turn, who, worker_spec
from .clock import Clock, monotonic_ns
from .graph import RECORDER, Graph
from .runtime import (DEFAULT_TICK_TIMEOUT_S, Progress, RunError, RunResult, Signals, interrupted_status,
                      log_state, new_run_id, recorder_info)
from .transport import PROGRESS_AT, ctl_key, live_key, open_listening, poll_tokens, publisher, ready_key

_Q = struct.Struct("<q")

__all__ = ["run_multi", "MultiRun"]

#: [s] after the stop, how long a worker may take to report its teardown before it gets SIGTERM
TEARDOWN_GRACE_S = 1.0
#: [s] and how long in all, before the final summary goes to the recorder without its word
TEARDOWN_WAIT_S = 3.0


def run_multi(graph: Graph, *, record_path: pathlib.Path | None = None, run_id: str | None = None,
              progress: bool | None = None, argv: list[str] | None = None, start_timeout: float = 60.0,
              python: str | None = None, on_start: Any = None, start_paused: bool = False,
              host: str | None = None, listen: list[str] | None = None, connect: list[str] | None = None,
              tick_timeout: float | None = DEFAULT_TICK_TIMEOUT_S) -> RunResult:
    """Run the graph with one OS process per placement group (``process:``).

    ``host``: run only the groups placed on that host of the graph's ``hosts:``; the clock host
    keeps the clock and coordinates, the others follow it (see :mod:`dataflow.hosts`).
    ``listen``/``connect``: extra zenoh endpoints of this run's session (a router, other hosts).
    ``tick_timeout`` [s]: end the run when a component's call has not returned, or no tick has
    completed, for that long (None or 0: never).
    """
    if host is not None:
        if host not in graph.hosts:
            raise ValueError(f"--host {host}: the graph has no such host (hosts: {', '.join(graph.hosts) or 'none'})")
        if host != graph.clock_host:
            from .hosts import follow
            return follow(graph, host, record_path=record_path, run_id=run_id, argv=argv,
                          start_timeout=start_timeout, python=python, listen=listen, connect=connect,
                          tick_timeout=tick_timeout)
    elif record_path is None:   # hosts of one run must see the same graph
        graph = graph.without_recorder()
    graph = graph.without_unread()
    run = MultiRun(graph, record_path=record_path, run_id=run_id, progress=progress, argv=argv,
                   start_timeout=start_timeout, python=python, host=host, listen=listen, connect=connect,
                   tick_timeout=tick_timeout)
    return run.execute(on_start=on_start, start_paused=start_paused)


class MultiRun:
    """One multi-process run, seen from the process that keeps the clock."""

    def __init__(self, graph: Graph, *, record_path: pathlib.Path | None, run_id: str | None,
                 progress: bool | None, argv: list[str] | None, start_timeout: float, python: str | None,
                 host: str | None, listen: list[str] | None, connect: list[str] | None,
                 tick_timeout: float | None):
        self.graph, self.record_path, self.argv, self.python = graph, record_path, argv, python
        self.run_id = run_id or new_run_id()
        self.start_timeout, self.tick_timeout = start_timeout, tick_timeout or None
        self.host = host
        self.hs = graph.hosts[host] if host is not None else None
        self.listen, self.connect = list(listen or []), list(connect or [])
        self.groups = graph.processes()
        self.procs = list(self.groups)
        self.local = [p for p in self.procs if host is None or graph.host_of(p) == host]
        # the workers mesh on loopback, unless a router-mode session routes for them (hosts, --connect)
        self.mesh = not (self.hs or self.connect or self.listen)
        clk = self.clk = graph.clock
        self.clock = Clock(clk.mode, clk.period_ns, clk.n_ticks, speed=clk.speed, window=clk.window)
        self.prog = Progress(clk.n_ticks, clk.period_ns, progress)
        self.cv = threading.Condition()
        self.children = Children(self.cv, on_error=lambda child, rep: self._note_error(rep))
        self.progress = {p: -1 for p in self.procs}
        self.reported_at: dict[str, int] = {}     # when each process last reported progress
        # realtime: (tick, completed at) as each process reported them; another host's clock is
        # not ours, so its completions count when they are heard
        self.done_at: dict[str, deque] = {}
        self.late_by: dict[str, int] = {}         # overruns, blamed on the last process to finish
        self.error: dict | None = None            # the first failure reported
        self.alive: set[str] = set()              # components whose tokens were seen
        self.lost: list[tuple[str, str]] = []     # (process, component) tokens that went away
        self.ready_tokens: set[str] = set()       # processes that said ready with a token
        self.torndown: dict[str, dict] = {}       # process -> its teardown report
        self.sig: Signals | None = None
        self._looked_stopped = 0
        self.t0 = monotonic_ns()

    # ----- zenoh side ------------------------------------------------------------------------
    def _open(self) -> None:
        hs = self.hs
        self.session, self.sup_ep = open_listening(
            "127.0.0.1", self.connect + list(hs.connect if hs else ()),
            extra_listen=self.listen + list(hs.listen if hs else ()),
            # dialling out (a router, other hosts): route for the local workers
            mode="peer" if self.mesh else "router", config_file=hs.zenoh_config if hs else None)
        s, rid = self.session, self.run_id
        liv = s.liveliness()
        self._decl = [liv.declare_token(f"dataflow/{rid}/_sup")]
        if hs:
            self._decl.append(liv.declare_token(f"dataflow/_runs/{self.graph.name}/{rid}"))
        self.stop_pub = publisher(s, ctl_key(rid, "stop"))
        self.final_pub = publisher(s, ctl_key(rid, "final"))
        self.horizon_pub = publisher(s, ctl_key(rid, "horizon"))
        self.event_pub = publisher(s, ctl_key(rid, "event"))
        self._decl += [s.declare_subscriber(ctl_key(rid, "progress/*"), self._on_progress),
                       s.declare_subscriber(ctl_key(rid, "error"), self._on_error),
                       s.declare_subscriber(ctl_key(rid, "torndown/*"), self._on_torndown),
                       liv.declare_subscriber(live_key(rid, "*", "*"), self._on_live, history=True),
                       liv.declare_subscriber(ready_key(rid, "*"), self._on_ready, history=True)]
        self.ctl = self._control_server()

    def _control_server(self):
        from .ctl import ControlServer, apply_command
        seekable = any(getattr(c.cls, "seekable", False) for c in self.graph.components.values())

        def on_seek(k0: int, start_ns: int) -> None:
            self.event_pub.put(json.dumps({"kind": "rebase", "data": {"from_tick": k0, "start_ns": start_ns}}).encode())

        def handle(cmd: str, value: Any) -> dict:
            with self.cv:
                state = apply_command(self.clock, cmd, value, on_seek if seekable else None)
                state["progress"] = min(self.progress.values())
                self.cv.notify_all()
            return state
        return ControlServer(self.session, self.run_id, self.sup_ep, handle)

    def _on_progress(self, zs) -> None:
        proc = str(zs.key_expr).rsplit("/", 1)[-1]
        raw, now = zs.payload.to_bytes(), monotonic_ns()
        if len(raw) == PROGRESS_AT.size:
            p, at = PROGRESS_AT.unpack(raw)
            if proc not in self.local:
                at = now
        else:
            (p,), at = _Q.unpack(raw), now
        with self.cv:
            if p > self.progress.get(proc, -1):
                self.progress[proc] = p
                self.reported_at[proc] = now
                if self.clock.realtime:
                    self.done_at.setdefault(proc, deque()).append((p, at))
            self.cv.notify_all()

    def _completed_at(self, k: int) -> int:
        """Realtime: when the last process completed tick ``k`` (called for increasing ``k``)."""
        last = 0 if self.done_at else monotonic_ns()
        for q in self.done_at.values():
            while len(q) > 1 and q[0][0] < k:   # reports older than k are done with
                q.popleft()
            last = max(last, q[0][1] if q and q[0][0] >= k else monotonic_ns())
        return last

    def _on_error(self, zs) -> None:
        self._note_error(json.loads(zs.payload.to_bytes()))

    def _note_error(self, report: dict) -> None:
        with self.cv:
            if self.error is None:
                self.error = dict(report, message=report.get("message") or "a worker failed")
            self.cv.notify_all()

    def _on_torndown(self, zs) -> None:
        with self.cv:
            self.torndown[str(zs.key_expr).rsplit("/", 1)[-1]] = json.loads(zs.payload.to_bytes())
            self.cv.notify_all()

    def _on_live(self, zs) -> None:
        import zenoh
        parts = str(zs.key_expr).split("/")
        with self.cv:
            if zs.kind == zenoh.SampleKind.DELETE:
                self.lost.append((parts[-2], parts[-1]))
            else:
                self.alive.add(parts[-1])
            self.cv.notify_all()

    def _on_ready(self, zs) -> None:
        import zenoh
        with self.cv:
            if zs.kind == zenoh.SampleKind.PUT:
                self.ready_tokens.add(str(zs.key_expr).rsplit("/", 1)[-1])
            self.cv.notify_all()

    # ----- the run ---------------------------------------------------------------------------
    def execute(self, *, on_start: Any = None, start_paused: bool = False) -> RunResult:
        status, errors = "completed", []
        with Signals() as self.sig:
            self._open()
            try:
                try:
                    self.start()
                    self.wait_ready()
                    if on_start is not None:
                        on_start(self.run_id)
                    self.run_ticks(start_paused)
                except RunError as exc:
                    status, errors = exc.status, [str(exc)]
                    with self.cv:
                        if self.error is None:
                            self.error = {"message": str(exc), "component": exc.component, "tick": None}
                res = self._result(status, errors)
                self.stop(res)
            finally:
                self._close()
        return res

    def _result(self, status: str, errors: list[str]) -> RunResult:
        wall = (monotonic_ns() - self.t0) / 1e9
        self.prog.close()
        ticks = min(self.progress.values()) + 1 if self.progress else 0
        graph = self.graph
        by = {",".join(self.groups.get(p, [p])) + (f"@{graph.host_of(p)}" if graph.hosts else ""): n
              for p, n in sorted(self.late_by.items())}
        res = RunResult(self.run_id, status, ticks, ticks * self.clk.period_ns / 1e9, wall, None,
                        overruns=self.clock.overruns.count, worst_overrun_ms=self.clock.overruns.worst_ns / 1e6,
                        overruns_by_component=by, error=errors[0] if errors else None, processes=len(self.procs),
                        errors=list(errors), lateness=self.clock.lateness())
        return res

    def start(self) -> None:
        info = recorder_info(self.graph, self.run_id, self.clk.mode, self.argv)
        info.pop("topics")
        self.children.start({p: self.groups[p] for p in self.local}, self.run_id, self.python)
        specs = {p: worker_spec(self.graph, p, run_id=self.run_id, record_path=self.record_path, info=info,
                                start_timeout=self.start_timeout, tick_timeout=self.tick_timeout)
                 for p in self.local}
        deadline = monotonic_ns() + int(self.start_timeout * 1e9)
        try:
            start_in_turn(self.children, specs, sup_ep=self.sup_ep, mesh=self.mesh, deadline_ns=deadline,
                          check=self.check, on_timeout=self._late_endpoint)
        finally:
            release(self.children, [p for p in self.local if not self.children[p].has_spec])
        self.ready_deadline = deadline

    def _late_endpoint(self, child: Child) -> str:
        where = self.children.where_stuck(child, self.run_id)
        self.children.kill(child, "it did not start")
        if child.phase is not None:   # still setting its components up
            name, phase = child.phase
            return (f"start timeout ({self.start_timeout:g} s): component {name!r} (process {child.proc!r}, "
                    f"pid {child.pid}) did not return from {phase}{where}")
        return (f"start timeout ({self.start_timeout:g} s): {child.describe()} did not open its zenoh "
                f"session{where}")

    def wait_ready(self) -> None:
        """Until every process has set its components up and sees every component."""
        polled = monotonic_ns()
        with self.cv:
            while True:
                self.check()
                ready = self._ready()
                if len(ready) >= len(self.procs):
                    return
                if monotonic_ns() > self.ready_deadline:
                    raise RunError(self._late_ready(ready))
                self.cv.wait(0.05)
                if monotonic_ns() - polled > 1_000_000_000:   # a fallback query now and then
                    polled = monotonic_ns()
                    self._poll_tokens()

    def _ready(self) -> set[str]:
        """A local worker that said it is ready is, once its tokens reached us: it declared its
        subscribers (horizon, stop, ...) before them on the same link, so we know those by then
        (the pipe alone could overtake them).  A remote one says it with a token."""
        out = set(self.ready_tokens)
        for c in self.children:
            if c.ready and all(n in self.alive for n in c.components):
                out.add(c.proc)
        return out

    def _poll_tokens(self) -> None:
        key = live_key(self.run_id, "*", "*") if self.mesh else ready_key(self.run_id, "*")
        self.cv.release()
        try:   # the tokens of the mesh's workers, or the ready tokens of clients
            found = poll_tokens(self.session, key, 0.3)
        finally:
            self.cv.acquire()
        if self.mesh:
            self.alive.update(k.rsplit("/", 1)[-1] for k in found)
        else:
            self.ready_tokens.update(k.rsplit("/", 1)[-1] for k in found)

    def _late_ready(self, ready: set[str]) -> str:
        """Why the processes not ready are late: a component still in its setup (and where it is
        stuck), or components that never announced themselves."""
        late = [p for p in self.procs if p not in ready]
        parts = []
        for p in late:
            c = self.children.by_proc.get(p)
            if c is not None and c.phase is not None:
                name, phase = c.phase
                where = self.children.where_stuck(c, self.run_id)
                self.children.kill(c, "it did not start")
                parts.append(f"component {name!r} (process {p!r}, pid {c.pid}) did not return from {phase}{where}")
        if not parts:
            comps = [n for p in late for n in self.groups[p] if n not in self.alive]
            if comps:   # those never announced; else: announced, but their peers not seen
                late = sorted({self.graph.components[n].process for n in comps})
            else:
                comps = [n for p in late for n in self.groups[p]]
            where = ""
            if self.graph.hosts:
                where = " (on host(s) " + ", ".join(sorted({self.graph.host_of(p) or "?" for p in late})) + ")"
            stuck = ""
            for p in late:   # a local one that never announced itself is stuck: it would not hear the stop
                c = self.children.by_proc.get(p)
                if c is not None and not all(n in self.alive for n in c.components):
                    stuck += f"; process {p!r} (pid {c.pid})" + (self.children.where_stuck(c, self.run_id)[1:]
                                                                  or " is gone")
                    self.children.kill(c, "it did not start")
            parts.append(f"component(s) {', '.join(comps)}{where} did not announce themselves{stuck}")
        return f"start timeout ({self.start_timeout:g} s): " + "; ".join(parts)

    def check(self) -> None:
        """Raise RunError when the run must end now (called with ``cv`` held)."""
        if self.sig.received is not None:
            status, msg = interrupted_status(self.sig.received)
            raise RunError(msg, status=status)
        if self.error is not None:
            raise RunError(self.error["message"], component=self.error.get("component"))
        dead = self.children.dead()
        if dead:
            self._dead(dead[0])
        now = monotonic_ns()
        if now - self._looked_stopped > 200_000_000:
            self._looked_stopped = now
            for c in self.children.stopped():
                c.killed = "stopped"
                _wake_to_end(c)
                raise RunError(f"{c.describe(self._host_of(c.proc))} was stopped (SIGSTOP)", component=c.components[0])
        if self.lost:
            self._lost(*self.lost[0])

    def _host_of(self, proc: str) -> str | None:
        return self.graph.host_of(proc) if self.graph.hosts else None

    def _grace(self, done: Any, seconds: float) -> None:
        deadline = monotonic_ns() + int(seconds * 1e9)
        while not done() and monotonic_ns() < deadline:
            self.cv.wait(0.02)

    def _dead(self, c: Child) -> None:
        # its last words on the pipe come before the end of the pipe
        self._grace(lambda: c.eof or self.error is not None, 0.5)
        if self.error is not None:
            raise RunError(self.error["message"], component=self.error.get("component"))
        raise RunError(f"{c.describe(self._host_of(c.proc))} {self.children.exit_text(c)}", component=c.components[0])

    def _lost(self, proc: str, comp: str) -> None:
        c = self.children.by_proc.get(proc)
        if c is not None:   # the token went first; give the exit and the worker's report a moment
            self._grace(lambda: c.popen.poll() is not None or self.error is not None, 0.8)
            if self.error is not None:
                raise RunError(self.error["message"], component=self.error.get("component"))
            if c.popen.poll() is not None:
                self._dead(c)
        where = f"host {self.graph.host_of(proc)!r}, " if self.graph.hosts else ""
        pid = f", pid {c.pid}" if c is not None else ""
        raise RunError(f"{who(self.groups.get(proc, [comp]))} ({where}process {proc!r}{pid}) lost its "
                       "liveliness token (not responding)", component=comp)

    def run_ticks(self, start_paused: bool) -> None:
        """Grant the horizon until every process has completed the last tick."""
        clock, n = self.clock, self.clk.n_ticks
        clock.start()
        if start_paused:
            clock.pause()
        self.t0 = monotonic_ns()
        published = last_seen = -1
        last_change = monotonic_ns()
        quarter = max(1, self.clk.window // 4)
        # the workers name a call that does not return; this names a stall without one
        stall_ns = int((self.tick_timeout + 2.0) * 1e9) if self.tick_timeout else None
        with self.cv:
            while True:
                self.check()
                low = min(self.progress.values())
                if low >= n - 1:
                    self._overruns(low)     # the last ticks' too
                    self.prog.update(n, clock.overruns.count)
                    return
                now_ns = monotonic_ns()
                if low != last_seen or clock.paused:
                    last_change = now_ns
                elif stall_ns and now_ns - last_change > stall_ns:
                    raise RunError(self._stalled(low))
                if low != last_seen:
                    last_seen = low
                    self.prog.update(low + 1, clock.overruns.count)
                    self._overruns(low)
                h = clock.horizon(low)
                if h > published and (h - published >= quarter or clock.realtime or h >= n - 1 or published < 0):
                    published = h
                    self.horizon_pub.put(_Q.pack(h))
                wait = 0.1
                if clock.realtime:
                    nxt = clock.next_release_ns()
                    wait = 0.1 if nxt is None else max(0.0, min(0.1, (nxt - monotonic_ns()) / 1e9))
                self.cv.wait(wait)

    def _stalled(self, low: int) -> str:
        behind = sorted(p for p, v in self.progress.items() if v == low)
        where = [f"{p!r}" + (f" on host {self.graph.host_of(p)!r}" if self.graph.hosts else "") for p in behind]
        return (f"no tick completed for {self.tick_timeout + 2.0:g} s: process(es) {', '.join(where)} "
                f"({', '.join(c for p in behind for c in self.groups[p])}) stuck after tick {low}")

    def _overruns(self, low: int) -> None:
        clk = self.clk
        for k, late in self.clock.completed(low, self._completed_at):
            laggard = max(self.reported_at, key=self.reported_at.get) if self.reported_at else "?"
            self.late_by[laggard] = self.late_by.get(laggard, 0) + 1
            self.event_pub.put(json.dumps({"kind": "overrun", "data": {
                "tick": k, "late_ns": late, "t": clk.start_ns + k * clk.period_ns,
                "seq": self.clock.overruns.count - 1}}).encode())

    # ----- the end ---------------------------------------------------------------------------
    def stop(self, res: RunResult) -> None:
        """Tell every worker how the run ended; gather their teardowns into ``res``; hand the
        recorder the final summary; reap."""
        fail_tick = (self.error or {}).get("tick")
        stop = json.dumps({"status": res.status, "summary": res.summary(), "fail_tick": fail_tick})
        self.children.tell_all("stop " + stop)
        try:   # for the other hosts, which tell their own workers
            self.stop_pub.put(stop.encode())
        except Exception:
            pass
        self._await_teardowns()
        with self.cv:
            for proc in self.procs:
                rep = self.torndown.get(proc) or {}
                for e in rep.get("errors", []):
                    res.fail(e)
                res.notes.extend(rep.get("notes", []))
                if rep.get("progress") is not None:   # fresher than its last progress report
                    self.progress[proc] = max(self.progress[proc], int(rep["progress"]))
            res.ticks = min(self.progress.values()) + 1 if self.progress else 0
            res.sim_time_s = res.ticks * self.clk.period_ns / 1e9
        final = json.dumps({"summary": res.summary()})
        self.children.tell_all("final " + final)
        try:
            self.final_pub.put(final.encode())
        except Exception:
            pass
        rec = next((c for c in self.children if RECORDER in c.components and c.has_spec), None)
        if rec is not None:
            with self.cv:   # the recorder's word on closing the log
                self._grace(lambda: rec.closed is not None or rec.eof, 7.0)
                if rec.closed and rec.closed.get("error"):
                    res.fail(rec.closed["error"])
        self.children.reap(3.0)
        for c in self.children:
            code = c.popen.returncode
            if code not in (0, None) and not c.killed and res.status == "completed":
                res.fail(f"{c.describe()} {self.children.exit_text(c)}")
        res.log, res.log_note = log_state(self.record_path)

    def _await_teardowns(self) -> None:
        """Until every started process has reported its teardown (SIGTERM to a local one that is
        late: a step that never returns may keep zenoh's stop from it)."""
        with self.cv:
            for c in self.children:
                if c.torndown is not None:
                    self.torndown.setdefault(c.proc, c.torndown)
            started = {p for p in self.procs if any(n in self.alive for n in self.groups[p])}
            started |= {c.proc for c in self.children if c.has_spec}

            def done() -> bool:
                for c in self.children:
                    if c.torndown is not None:
                        self.torndown.setdefault(c.proc, c.torndown)
                return all(p in self.torndown or (p in self.children and self.children[p].eof)
                           for p in started)
            self._grace(done, TEARDOWN_GRACE_S)
            if not done():
                for c in self.children:
                    if c.proc not in self.torndown and c.popen.poll() is None:
                        _terminate(c)
                self._grace(done, TEARDOWN_WAIT_S - TEARDOWN_GRACE_S)

    def _close(self) -> None:
        try:
            self.children.reap(3.0)
        finally:
            self.ctl.close()
            for d in reversed(self._decl):
                try:
                    d.undeclare()
                except Exception:
                    pass
            self.session.close()
            self.children.close()


def _terminate(c: Child) -> None:
    try:
        c.popen.terminate()
    except OSError:
        pass


def _wake_to_end(c: Child) -> None:
    """A stopped worker: SIGTERM, then SIGCONT, so that it wakes up and ends as on any stop (its
    components torn down, its log closed)."""
    import signal as _signal
    try:
        c.popen.terminate()
        c.popen.send_signal(_signal.SIGCONT)
    except OSError:
        pass

