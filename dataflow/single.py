"""The single-process run: every component in this process, every hop a local call.

The components run on a thread of their own (set-up, ticks, drain after a failure); the calling
thread watches it.  So a run always answers SIGINT/SIGTERM within about a second, even when a
step never returns; a call (step, setup, reset) that has not returned for the tick timeout ends
the run naming its component; and the log is closed on every way out: the other components are
torn down first, so their teardown errors are in the log's summary.
"""

from __future__ import annotations

import contextlib
import pathlib
import sys
import threading
import traceback
from typing import Any, Callable

from .clock import Clock, monotonic_ns
from .executor import Executor, Node, StepError, Watchdog, describe_exception
from .graph import RECORDER, Graph
from .runtime import (DEFAULT_TICK_TIMEOUT_S, Progress, RunError, RunResult, Signals, build_nodes, component_notes,
                      close_recorder, interrupted_status, log_state, new_run_id, recorder_info,
                      start_components, teardown_components)

__all__ = ["run_single"]

#: [s] after SIGINT/SIGTERM, how long the run thread may take to stop before it is left behind
STOP_GRACE_S = 1.0


def run_single(graph: Graph, *, record_path: pathlib.Path | None = None, run_id: str | None = None,
               progress: bool | None = None, argv: list[str] | None = None,
               on_tick: Callable[[int], None] | None = None, control: bool = False,
               on_start: Callable[[str], None] | None = None, start_paused: bool = False,
               tick_timeout: float | None = DEFAULT_TICK_TIMEOUT_S) -> RunResult:
    """Run the whole graph in this process.

    ``control``: accept player controls (``dataflow ctl``) through a zenoh queryable.
    ``tick_timeout`` [s]: end the run when a component's call has not returned for that long
    (None or 0: never)."""
    try:
        run = SingleRun(graph, record_path=record_path, run_id=run_id, progress=progress, argv=argv,
                        on_tick=on_tick, control=control, on_start=on_start, start_paused=start_paused,
                        tick_timeout=tick_timeout)
    except RunError as exc:   # a component that cannot be built
        return RunResult(run_id or new_run_id(), "failed", 0, 0.0, 0.0, None, error=str(exc), errors=[str(exc)])
    return run.execute()


class SingleRun:
    def __init__(self, graph: Graph, *, record_path: pathlib.Path | None, run_id: str | None,
                 progress: bool | None, argv: list[str] | None, on_tick: Any, control: bool,
                 on_start: Any, start_paused: bool, tick_timeout: float | None):
        self.run_id = run_id or new_run_id()
        if record_path is None:
            graph = graph.without_recorder()
        graph = graph.without_unread()
        self.graph, self.record_path = graph, record_path
        clk = self.clk = graph.clock
        info = recorder_info(graph, self.run_id, clk.mode, argv)
        self.nodes = build_nodes(graph, record_path=record_path, info=info)
        self.ex = Executor(self.nodes, clk.n_ticks)
        self.ex.connect_local()
        self.clock = Clock(clk.mode, clk.period_ns, clk.n_ticks, speed=clk.speed, window=clk.window)
        self.recorder = next((n for n in self.nodes if n.name == RECORDER), None)
        self.prog = Progress(clk.n_ticks, clk.period_ns, progress)
        self.on_tick, self.on_start, self.start_paused = on_tick, on_start, start_paused
        self.control, self.tick_timeout = control, tick_timeout
        self.lock = threading.Lock() if control else contextlib.nullcontext()
        self.wake = threading.Event()
        self.finished = threading.Event()
        self.set_up: list[Node] = []
        self._state = threading.Lock()
        self.status, self.errors = "completed", []
        self.t0 = monotonic_ns()

    def end(self, status: str, message: str) -> None:
        """The run ends with ``status``; the first word on why is the error line."""
        with self._state:
            if self.status == "completed":
                self.status = status
            if message not in self.errors:
                self.errors.append(message)

    # ----- the calling thread ----------------------------------------------------------------
    def execute(self) -> RunResult:
        with Signals() as sig:
            ctl = session = None
            try:
                if self.control:
                    ctl, session = self._open_control()
                worker = threading.Thread(target=self._body, name="dataflow-run", daemon=True)
                worker.start()
                stuck = self._watch(sig, worker)
                return self._finish(stuck)
            finally:
                if ctl is not None:
                    ctl.close()
                if session is not None:
                    session.close()

    def _watch(self, sig: Signals, worker: threading.Thread) -> Node | None:
        """Wait for the run thread to end; the node it is stuck in when it is left behind."""
        dog = Watchdog(self.ex, self.tick_timeout, monotonic_ns)
        deadline = None
        while not self.finished.wait(0.05):
            if sig.received is not None and deadline is None:
                self.end(*interrupted_status(sig.received))
                self._stop()
                deadline = monotonic_ns() + int(STOP_GRACE_S * 1e9)
            if deadline is not None:
                if monotonic_ns() > deadline:
                    return self.ex.current
                continue
            stuck = dog.check()
            if stuck is not None:
                self.end("failed", stuck)
                self._stop()
                return self.ex.current
        worker.join()
        return None

    def _stop(self) -> None:
        self.ex.stop = True
        self.wake.set()

    def _finish(self, stuck: Node | None) -> RunResult:
        clk = self.clk
        wall = (monotonic_ns() - self.t0) / 1e9
        self.prog.close()
        ticks = self.ex.progress + 1
        res = RunResult(self.run_id, "completed", ticks, ticks * clk.period_ns / 1e9, wall, None,
                        overruns=self.clock.overruns.count,
                        worst_overrun_ms=self.clock.overruns.worst_ns / 1e6, lateness=self.clock.lateness())
        with self._state:
            res.status, res.errors = self.status, list(self.errors)
            res.error = res.errors[0] if res.errors else None
        # the others first, so that their teardown errors are in the log's summary
        for e in teardown_components([n for n in self.set_up if n is not stuck]):
            res.fail(e)
        if self.recorder in self.set_up and self.recorder is not stuck:
            err = close_recorder(self.recorder, res.summary())
            if err:
                res.fail(err)
        res.log, res.log_note = log_state(self.record_path)
        res.notes = component_notes(self.set_up)
        return res

    def _open_control(self):
        from .ctl import ControlServer, apply_command
        from .transport import free_port, open_session
        ep = f"tcp/127.0.0.1:{free_port()}"
        session = open_session(listen=[ep])
        seekable = any(getattr(n.comp, "seekable", False) for n in self.nodes)

        def handle(cmd: str, value: Any) -> dict:
            with self.lock:
                st = apply_command(self.clock, cmd, value, self.ex.rebase if seekable else None)
                st["progress"] = self.ex.progress
            self.wake.set()
            return st
        return ControlServer(session, self.run_id, ep, handle), session

    # ----- the run thread --------------------------------------------------------------------
    def _body(self) -> None:
        try:
            start_components(self.nodes, self.set_up, self.ex)
            if self.ex.stop:
                return
            if self.on_start is not None:
                self.on_start(self.run_id)
            self.t0 = monotonic_ns()
            self.clock.start()
            if self.start_paused:
                self.clock.pause()
            self._loop()
        except StepError as exc:
            self.end("failed", str(exc))
            self.ex.drain(self.clock.released)   # the recorder logs every tick before the failure
        except RunError as exc:
            self.end("failed", str(exc))
        except BaseException as exc:   # a bug of the runtime's: say it, with its traceback
            traceback.print_exc(file=sys.stderr)
            self.end("failed", f"internal error: {describe_exception(exc)}")
        finally:
            self.finished.set()

    def _loop(self) -> None:
        ex, clock, clk = self.ex, self.clock, self.clk
        rec = self.recorder.comp if self.recorder is not None else None
        last_progress = -1
        while not ex.done and not ex.stop:
            with self.lock:
                horizon = clock.horizon(ex.progress)
                ran = ex.run_ready(horizon)
            p = ex.progress
            if clock.realtime and rec is not None:
                for k, late in clock.completed(p):
                    rec.run_event("overrun", {"tick": k, "late_ns": late, "t": clk.start_ns + k * clk.period_ns,
                                              "seq": clock.overruns.count - 1})
            elif clock.realtime:
                clock.completed(p)
            if p != last_progress:
                last_progress = p
                self.prog.update(p + 1, clock.overruns.count)
                if self.on_tick is not None:
                    self.on_tick(p)
            if not ran and not ex.done and not ex.stop:
                if clock.paused:
                    self.wake.wait(0.1)
                    self.wake.clear()
                elif clock.realtime and horizon < clk.n_ticks - 1:
                    clock.wait_next(timeout_s=0.05)
                else:
                    raise RunError(f"graph stalled: {ex.stalled_report()}")
