"""What every way of running a graph shares: building nodes, the run's metadata, the log path,
and the single-process run."""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import platform
import secrets
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from . import __version__
from .clock import Clock, monotonic_ns, wall_ns
from .executor import Executor, InBuffer, Node, StepError
from .graph import RECORDER, Graph
from .params import params_to_dict

__all__ = ["RunResult", "RunError", "new_run_id", "default_log_path", "build_nodes", "run_metadata",
           "run_single", "Progress"]


class RunError(RuntimeError):
    """A run that stopped on an error; ``str()`` is one line naming the component."""

    def __init__(self, message: str, *, component: str | None = None, status: str = "failed"):
        super().__init__(message)
        self.component = component
        self.status = status


@dataclass
class RunResult:
    run_id: str
    status: str                   # completed | failed | interrupted
    ticks: int                    # ticks completed by every component
    sim_time_s: float
    wall_s: float
    log: pathlib.Path | None
    overruns: int = 0
    worst_overrun_ms: float = 0.0
    overruns_by_component: dict[str, int] = field(default_factory=dict)
    error: str | None = None
    processes: int = 1

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        return {"status": self.status, "ticks": self.ticks, "sim_time_s": self.sim_time_s,
                "wall_s": round(self.wall_s, 6), "overruns": self.overruns,
                "worst_overrun_ms": round(self.worst_overrun_ms, 3), "error": self.error,
                "overruns_by_component": dict(self.overruns_by_component)}


def new_run_id() -> str:
    return secrets.token_hex(6)


def default_log_path(graph: Graph, cwd: pathlib.Path | None = None) -> pathlib.Path:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(wall_ns() / 1e9))
    base = (cwd or pathlib.Path.cwd()) / "logs"
    p = base / f"{graph.name}-{stamp}.mcap"
    n = 1
    while p.exists():
        p = base / f"{graph.name}-{stamp}-{n}.mcap"
        n += 1
    return p


def _versions() -> dict[str, str]:
    """Python's, dataflow's and the version of every package a run depends on: the installed
    ``dataflow`` distribution's own requirements (extras left out), so the list follows
    pyproject.toml; a fixed list where dataflow is not installed (a bare source tree)."""
    import re
    from importlib import metadata
    try:
        reqs = metadata.requires("dataflow") or []
        names = [re.split(r"[\s;<>=!~\[(@]", r, maxsplit=1)[0] for r in reqs
                 if "extra" not in r.partition(";")[2]]
    except metadata.PackageNotFoundError:
        names = ["eclipse-zenoh", "numpy", "scipy", "mcap", "pyyaml", "zstandard", "lz4", "numba",
                 "matplotlib", "commonroad-vehicle-models"]
    out = {"dataflow": __version__, "python": platform.python_version()}
    for pkg in names:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def run_metadata(graph: Graph, run_id: str, *, mode: str, argv: list[str] | None = None) -> dict[str, Any]:
    return {
        "run_id": run_id,
        "graph_name": graph.name,
        "graph_file": graph.file,
        "graph_dir": str(graph.base_dir),
        "graph": graph.text,
        "mode": mode,
        "seed": graph.seed,
        "seeds": {c.name: c.seed for c in graph.components.values()},
        "params": {c.name: params_to_dict(c.params) for c in graph.components.values() if c.name != RECORDER},
        "controller": _controller_kind(graph),
        "versions": _versions(),
        "argv": argv if argv is not None else sys.argv,
        "started_ns": str(wall_ns()),
    }


def _controller_kind(graph: Graph) -> str:
    c = graph.components.get("controller")
    return getattr(c.cls, "kind", c.cls.__name__) if c else ""


def build_nodes(graph: Graph, names: list[str] | None = None, *, record_path: pathlib.Path | None = None,
                info: dict[str, Any] | None = None) -> list[Node]:
    """Instantiate the components named (all by default), in the graph's topological order."""
    chosen = set(graph.components if names is None else names)
    nodes = []
    n_ticks = graph.clock.n_ticks
    for spec in graph.components.values():
        if spec.name not in chosen:
            continue
        params = spec.params
        if spec.name == RECORDER:
            params = dataclasses.replace(params, path=record_path)
        comp = spec.cls(spec.name, params, period_ns=graph.clock.period_ns * spec.period, seed=spec.seed)
        comp.outputs_spec = spec.outputs
        comp.inputs_spec = spec.input_ports
        bufs = [InBuffer(e.port, e.topic, e.policy, delay=e.delay,
                         src_period=graph.components[e.src].period, tolerance=e.tolerance_ns)
                for e in spec.inputs]
        if info is not None:
            comp.run_info(info)
        nodes.append(Node(comp, spec.period, bufs, n_ticks, graph.clock.period_ns, graph.clock.start_ns,
                          events=spec.events))
    return nodes


def recorder_info(graph: Graph, run_id: str, mode: str, argv: list[str] | None = None) -> dict[str, Any]:
    return {"version": __version__, "topics": graph.topics, "mode": mode,
            "metadata": run_metadata(graph, run_id, mode=mode, argv=argv)}


class Progress:
    """A one-line progress display on a terminal (stderr), at most a few times a second."""

    def __init__(self, total_ticks: int, period_ns: int, enabled: bool | None = None):
        self.total = total_ticks
        self.period_ns = period_ns
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.t0 = monotonic_ns()
        self.last = 0
        self.shown = False

    def update(self, done_ticks: int, overruns: int = 0, force: bool = False) -> None:
        if not self.enabled:
            return
        now = monotonic_ns()
        if not force and now - self.last < 250_000_000:
            return
        self.last = now
        sim = done_ticks * self.period_ns / 1e9
        wall = (now - self.t0) / 1e9
        rtf = sim / wall if wall > 0 else 0.0
        pct = 100.0 * done_ticks / self.total if self.total else 100.0
        sys.stderr.write(f"\r  t = {sim:8.2f} / {self.total * self.period_ns / 1e9:.2f} s  ({pct:5.1f} %)"
                         f"  x{rtf:7.1f} real time  overruns {overruns}   ")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


class _Signals:
    """SIGINT/SIGTERM set a flag instead of raising, so a run winds down and closes its log."""

    def __init__(self):
        self.received: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "_Signals":
        try:
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._on)
        except ValueError:  # not the main thread: leave signals alone
            self._old.clear()
        return self

    def _on(self, signum: int, frame: Any) -> None:
        self.received = signum

    def __exit__(self, *exc: Any) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def run_single(graph: Graph, *, record_path: pathlib.Path | None = None, run_id: str | None = None,
               progress: bool | None = None, argv: list[str] | None = None,
               on_tick: Callable[[int], None] | None = None, control: bool = False,
               on_start: Callable[[str], None] | None = None, start_paused: bool = False) -> RunResult:
    """Run the whole graph in this process: every hop is a local call.

    ``control``: accept player controls (``dataflow ctl``) through a zenoh queryable."""
    run_id = run_id or new_run_id()
    clk = graph.clock
    if record_path is None:
        graph = graph.without_recorder()
    info = recorder_info(graph, run_id, clk.mode, argv)
    nodes = build_nodes(graph, record_path=record_path, info=info)
    ex = Executor(nodes, clk.n_ticks)
    ex.connect_local()
    clock = Clock(clk.mode, clk.period_ns, clk.n_ticks, speed=clk.speed, window=clk.window)
    recorder = next((n.comp for n in nodes if n.name == RECORDER), None)
    prog = Progress(clk.n_ticks, clk.period_ns, progress)
    status, error = "completed", None
    set_up: list[Node] = []
    t0 = monotonic_ns()
    lock = threading.Lock() if control else contextlib.nullcontext()
    wake = threading.Event()
    ctl = session = None
    with _Signals() as sig:
        try:
            if control:
                from .control import ControlServer, apply_command
                from .transport import free_port, open_session
                ep = f"tcp/127.0.0.1:{free_port()}"
                session = open_session(listen=[ep])
                seekable = any(getattr(n.comp, "seekable", False) for n in nodes)

                def handle(cmd: str, value: Any) -> dict:
                    with lock:
                        st = apply_command(clock, cmd, value, ex.rebase if seekable else None)
                        st["progress"] = ex.progress
                    wake.set()
                    return st
                ctl = ControlServer(session, run_id, ep, handle)
            start_components(nodes, set_up)
            if on_start is not None:
                on_start(run_id)
            t0 = monotonic_ns()
            clock.start()
            if start_paused:
                clock.pause()
            last_progress = -1
            while not ex.done:
                if sig.received is not None:
                    status = "interrupted"
                    error = f"interrupted by {signal.Signals(sig.received).name}"
                    break
                with lock:
                    horizon = clock.horizon(ex.progress)
                    ran = ex.run_ready(horizon)
                p = ex.progress
                if clock.realtime:
                    for k, late in clock.completed(p):
                        if recorder is not None:
                            recorder.run_event("overrun", {"tick": k, "late_ns": late, "t": clk.start_ns + k * clk.period_ns,
                                                           "seq": clock.overruns.count - 1})
                if p != last_progress:
                    last_progress = p
                    prog.update(p + 1, clock.overruns.count)
                    if on_tick is not None:
                        on_tick(p)
                if not ran and not ex.done:
                    if clock.paused:
                        wake.wait(0.1)
                        wake.clear()
                    elif clock.realtime and horizon < clk.n_ticks - 1:
                        clock.wait_next(timeout_s=0.05 if control else 0.2)
                    else:
                        raise RunError(f"graph stalled: {ex.stalled_report()}")
        except StepError as exc:
            status, error = "failed", str(exc)
            ex.drain(clock.released)
        except RunError as exc:
            status, error = "failed", str(exc)
        finally:
            wall = (monotonic_ns() - t0) / 1e9
            prog.close()
            ticks = ex.progress + 1
            result = RunResult(run_id, status, ticks, ticks * clk.period_ns / 1e9, wall, record_path,
                               overruns=clock.overruns.count,
                               worst_overrun_ms=clock.overruns.worst_ns / 1e6, error=error)
            if recorder is not None and recorder in [n.comp for n in set_up]:
                recorder.run_event("summary", result.summary())
            teardown_errors = _teardown(set_up)
            if teardown_errors and result.status == "completed":
                result.status, result.error = "failed", teardown_errors[0]
            if ctl is not None:
                ctl.close()
            if session is not None:
                session.close()
    return result


def start_components(nodes: list[Node], set_up: list[Node]) -> None:
    """setup() then reset() on every node; ``set_up`` collects those to tear down later."""
    for phase in ("setup", "reset"):
        for n in nodes:
            try:
                getattr(n.comp, phase)()
            except Exception as exc:
                raise RunError(f"component {n.name!r} failed in {phase}: {type(exc).__name__}: {exc}",
                               component=n.name) from exc
            if phase == "setup":
                set_up.append(n)


def _teardown(nodes: list[Node]) -> list[str]:
    errors = []
    # the recorder last, so a teardown that fails elsewhere is still in the log's summary
    for n in sorted(nodes, key=lambda n: n.name == RECORDER):
        try:
            n.comp.teardown()
        except Exception as exc:
            errors.append(f"component {n.name!r} failed in teardown: {type(exc).__name__}: {exc}")
    return errors
