"""What every way of running a graph shares: building nodes, the run's metadata, the log path,
and the single-process run."""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import platform
import secrets
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from . import __version__
from .clock import monotonic_ns, wall_ns
from .executor import Executor, InBuffer, Node, describe_exception
from .graph import RECORDER, TAPS, Graph
from .params import params_to_dict

__all__ = ["RunResult", "RunError", "new_run_id", "default_log_path", "build_nodes", "run_metadata",
           "recorder_info", "Progress", "Signals", "start_components", "teardown_components",
           "close_recorder", "log_state", "interrupted_status", "DEFAULT_TICK_TIMEOUT_S"]

#: [s] a call (step, setup, reset) that has not returned for this long ends the run, naming the
#: component; generous, so that a first step that compiles (numba) on a slow machine is not cut
DEFAULT_TICK_TIMEOUT_S = 60.0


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
    errors: list[str] = field(default_factory=list)   # every failure, the first one is ``error``
    log_note: str = ""             # "" or why the log is not whole (see :func:`log_state`)
    notes: list[str] = field(default_factory=list)   # what components had to say at the end (``notes``)
    lateness: dict[str, dict[str, float]] = field(default_factory=dict)   # realtime: Clock.lateness()

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        return {"status": self.status, "ticks": self.ticks, "sim_time_s": self.sim_time_s,
                "wall_s": round(self.wall_s, 6), "overruns": self.overruns,
                "worst_overrun_ms": round(self.worst_overrun_ms, 3), "error": self.error,
                "errors": list(self.errors), "overruns_by_component": dict(self.overruns_by_component),
                **({"lateness": self.lateness} if self.lateness else {})}

    def fail(self, message: str) -> None:
        """Count a failure; the first one decides the status and the error line.  A component
        that failed already is not named again (a recorder on a full disk fails in its step,
        and again when it tries to finish the file)."""
        import re
        if message in self.errors:
            return
        named = re.match(r"component '[^']+' ", message)
        if named and any(e.startswith(named.group(0)) for e in self.errors):
            return
        self.errors.append(message)
        if self.status == "completed":
            self.status, self.error = "failed", message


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
    return dict(_installed_versions())


@functools.lru_cache(maxsize=1)
def _installed_versions() -> dict[str, str]:
    """(Once a process: a campaign's worker records them in every case's log.)  Python's, dataflow's and the version of every package a run depends on: the installed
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
        "seeds": {c.name: c.seed for c in graph.components.values() if c.name not in TAPS},
        "params": {c.name: params_to_dict(c.params) for c in graph.components.values()
                   if c.name != RECORDER and c.name not in TAPS},
        "controller": _controller_kind(graph),
        # False when a component's samples depend on the network's timing (a ROS 2 input)
        "reproducible": all(getattr(c.cls, "reproducible", True) for c in graph.components.values()),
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
        try:
            comp = spec.cls(spec.name, params, period_ns=graph.clock.period_ns * spec.period, seed=spec.seed)
        except Exception as exc:
            raise RunError(f"component {spec.name!r} could not be built: {describe_exception(exc)}",
                           component=spec.name) from exc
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




class Signals:
    """SIGINT/SIGTERM set a flag instead of raising, so a run winds down and closes its log."""

    def __init__(self):
        self.received: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "Signals":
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


def interrupted_status(signum: int) -> tuple[str, str]:
    return "interrupted", f"interrupted by {signal.Signals(signum).name}"


def start_components(nodes: list[Node], set_up: list[Node], ex: Executor | None = None,
                     on_phase: Any = None) -> None:
    """setup() then reset() on every node; ``set_up`` collects those to tear down later.

    ``ex.current``/``ex.phase`` say which call runs (for a watchdog); ``on_phase(name, phase)``
    is told before each call (a worker tells its supervisor)."""
    for phase in ("setup", "reset"):
        for n in nodes:
            if ex is not None and ex.stop:   # the run ended meanwhile
                return
            if on_phase is not None:
                on_phase(n.name, phase)
            if ex is not None:
                ex.current, ex.phase = n, phase
            try:
                getattr(n.comp, phase)()
            except BaseException as exc:   # SystemExit too: a component cannot end the process
                raise RunError(f"component {n.name!r} failed in {phase}: {describe_exception(exc)}",
                               component=n.name) from exc
            finally:
                if ex is not None:
                    ex.current = None
            if phase == "setup":
                set_up.append(n)


def teardown_components(nodes: list[Node]) -> list[str]:
    """teardown() on every node but the recorder (see :func:`close_recorder`); the errors."""
    errors = []
    for n in nodes:
        if n.name == RECORDER:
            continue
        try:
            n.comp.teardown()
        except BaseException as exc:
            errors.append(f"component {n.name!r} failed in teardown: {describe_exception(exc)}")
    return errors


def component_notes(nodes: list[Node]) -> list[str]:
    """What the components say at the end of a run (a component's ``notes`` list, filled by its
    teardown: the live view's count of the messages it streamed)."""
    return [str(x) for n in nodes for x in getattr(n.comp, "notes", ())]


def close_recorder(node: Node | None, summary: dict[str, Any]) -> str | None:
    """Write the run's summary into the log and finish it; the error if that failed (a full
    disk: the file then ends early, and `dataflow recover` keeps every whole chunk)."""
    if node is None:
        return None
    errors = []
    try:
        node.comp.run_event("summary", summary)
    except BaseException as exc:
        errors.append(exc)
    try:
        node.comp.teardown()
    except BaseException as exc:
        errors.append(exc)
    if not errors:
        return None
    return f"component 'recorder' failed in teardown: {describe_exception(errors[0])}"


def log_state(path: pathlib.Path | None) -> tuple[pathlib.Path | None, str]:
    """(the log, "") when whole; (the log, why not) when it ends early; (None, "") when none was
    written."""
    if path is None or not path.exists():
        return None, ""
    try:
        with open(path, "rb") as f:
            f.seek(0, 2)
            size = f.tell()
            f.seek(max(0, size - 8))
            tail = f.read(8)
    except OSError as exc:
        return path, f"unreadable: {exc.strerror or exc}"
    if size < 16 or tail != b"\x89MCAP0\r\n":
        return path, f"incomplete: `dataflow recover {path} OUT.mcap` keeps every whole chunk"
    return path, ""
