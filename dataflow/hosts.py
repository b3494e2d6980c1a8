"""Distributed runs: the hosts that follow the clock host, and the router.

Every host of a run is started with the same graph: ``dataflow run GRAPH --host NAME``.  Each
opens one zenoh session in router mode, listening and dialling as the graph's ``hosts:`` says
(or ``--listen``/``--connect``), and starts its own placement groups as local workers that meet
it (and each other) on loopback.  The clock host keeps the clock and decides how the run ends;
the others follow: they learn the run id from the clock host (a liveliness token
``dataflow/_runs/<graph>/<run-id>``, unless ``--run-id`` names it), report a local worker that
dies, and stop when the clock host says so or disappears.  Every host exits non-zero when the
run fails.
"""

from __future__ import annotations

import json
import pathlib
import signal
import subprocess
import threading
from typing import Any

from .clock import monotonic_ns
from .graph import Graph
from .runtime import RunResult, _Signals, recorder_info

__all__ = ["follow", "run_router"]


def follow(graph: Graph, host: str, *, record_path: pathlib.Path | None, run_id: str | None,
           argv: list[str] | None, start_timeout: float, python: str | None,
           listen: list[str] | None, connect: list[str] | None) -> RunResult:
    import zenoh
    from .supervisor import _Abort, _describe_exit, _reap, _tail, _who, spawn_workers
    from .transport import ctl_key, open_listening, publisher
    hs = graph.hosts[host]
    groups = graph.processes()
    local = [p for p in groups if graph.host_of(p) == host]
    session, ep = open_listening("127.0.0.1", list(connect or []) + list(hs.connect),
                                 extra_listen=list(listen or []) + list(hs.listen), mode="router",
                                 config_file=hs.zenoh_config)
    liv = session.liveliness()
    cv = threading.Condition()
    state: dict[str, Any] = {"runs": set(), "stop": None, "sup": None}
    t0 = monotonic_ns()
    workers: dict[str, subprocess.Popen] = {}
    logs: dict[str, Any] = {}
    subs = []
    status, error = "failed", None
    try:
        if run_id is None:   # learn it from the clock host
            def on_run(zs) -> None:
                with cv:
                    rid = str(zs.key_expr).rsplit("/", 1)[-1]
                    if zs.kind == zenoh.SampleKind.PUT:
                        state["runs"].add(rid)
                    cv.notify_all()
            subs.append(liv.declare_subscriber(f"dataflow/_runs/{graph.name}/*", on_run, history=True))
            deadline = monotonic_ns() + int(start_timeout * 1e9)
            from .transport import poll_tokens
            while True:
                with cv:
                    if state["runs"] or monotonic_ns() >= deadline:
                        runs = sorted(state["runs"])
                        break
                    cv.wait(0.2)
                # and ask now and then, in case the subscriber missed the declaration
                found = poll_tokens(session, f"dataflow/_runs/{graph.name}/*", 0.3)
                with cv:
                    state["runs"].update(k.rsplit("/", 1)[-1] for k in found)
            if not runs:
                return RunResult("?", "failed", 0, 0.0, (monotonic_ns() - t0) / 1e9, None,
                                 error=f"host {host!r}: no run of graph {graph.name!r} from clock host "
                                       f"{graph.clock_host!r} within {start_timeout:g} s (check the endpoints)")
            if len(runs) > 1:
                return RunResult("?", "failed", 0, 0.0, 0.0, None,
                                 error=f"host {host!r}: several runs of graph {graph.name!r} ({', '.join(runs)}): "
                                       "pass --run-id")
            run_id = runs[0]

        def on_stop(zs) -> None:
            with cv:
                state["stop"] = json.loads(zs.payload.to_bytes())
                cv.notify_all()

        def on_sup(zs) -> None:
            with cv:
                state["sup"] = zs.kind == zenoh.SampleKind.PUT
                cv.notify_all()
        subs.append(session.declare_subscriber(ctl_key(run_id, "stop"), on_stop))
        subs.append(liv.declare_subscriber(f"dataflow/{run_id}/_sup", on_sup, history=True))
        error_pub = publisher(session, ctl_key(run_id, "error"))
        info = recorder_info(graph, run_id, graph.clock.mode, argv)
        info.pop("topics")
        with _Signals() as sig:
            try:
                spawn_workers(graph, local, run_id=run_id, sup_ep=ep, record_path=record_path, info=info,
                              start_timeout=start_timeout, python=python, workers=workers, logs=logs,
                              mesh=False)
                while True:
                    with cv:
                        if state["stop"] is not None:
                            status = state["stop"].get("status", "failed")
                            error = (state["stop"].get("summary") or {}).get("error")
                            break
                        if state["sup"] is False:
                            raise _Abort(f"host {host!r}: the clock host {graph.clock_host!r} disappeared")
                        if sig.received is not None:
                            raise _Abort(f"host {host!r}: interrupted by {signal.Signals(sig.received).name}")
                        dead = [(p, w.returncode) for p, w in workers.items() if w.poll() is not None]
                        if dead:
                            p, code = dead[0]
                            raise _Abort(f"{_who(groups[p])} (host {host!r}, process {p!r}, pid {workers[p].pid}) "
                                         f"{_describe_exit(code)}{_tail(logs[p])}", groups[p][0])
                        cv.wait(0.1)
            except _Abort as exc:
                status, error = "failed", str(exc)
                try:   # the clock host stops everyone
                    error_pub.put(json.dumps({"process": None, "component": exc.component,
                                              "message": str(exc)}).encode())
                except Exception:
                    pass
            finally:
                _reap(workers, timeout=5.0)
        codes = [w.returncode for w in workers.values()]
        if status == "completed" and any(c not in (0, None) for c in codes):
            status, error = "failed", f"a worker on host {host!r} exited with status {codes}"
        summ = (state["stop"] or {}).get("summary") or {}   # the clock host's account of the run
        by = {k: v for k, v in (summ.get("overruns_by_component") or {}).items() if k.endswith(f"@{host}")}
        return RunResult(run_id, status, int(summ.get("ticks", 0)), float(summ.get("sim_time_s", 0.0)),
                         (monotonic_ns() - t0) / 1e9, record_path, error=error, processes=len(local),
                         overruns=int(summ.get("overruns", 0)), worst_overrun_ms=float(summ.get("worst_overrun_ms", 0.0)),
                         overruns_by_component=by)
    finally:
        for s in subs:
            try:
                s.undeclare()
            except Exception:
                pass
        session.close()
        for f in logs.values():
            f.close()


def run_router(listen: list[str], connect: list[str] | None = None, *, ready: Any = None,
               config_file: str | None = None) -> int:
    """A zenoh router (a Python session in router mode) until SIGINT/SIGTERM."""
    from .transport import open_session
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        session = open_session(mode="router", listen=listen, connect=connect or [], config_file=config_file)
    except Exception as exc:
        for s, h in old.items():
            signal.signal(s, h)
        raise RuntimeError(f"router: cannot listen on {', '.join(listen)}: {exc}") from None
    try:
        if ready is not None:
            ready()
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0
