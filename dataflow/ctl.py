"""Player controls of a running graph: pause, resume, step, seek, speed (``dataflow ctl``; the
module is named for the command, not to be mistaken for the control laws of ``components.control``).

A run that accepts controls declares a zenoh queryable ``dataflow/<run-id>/_ctl/control`` and
writes where it listens to ``<run dir>/<run-id>.json`` (the run dir is ``$DATAFLOW_RUN_DIR`` or
``<tmp>/dataflow-runs``), so ``dataflow ctl RUN-ID pause`` finds it without multicast scouting.
A query's payload is ``{"cmd": ..., "value": ...}``; the reply is the clock's state as JSON.
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
from typing import Any, Callable

from .units import parse_duration

__all__ = ["run_dir", "ControlServer", "send_control", "ControlError", "apply_command", "COMMANDS", "live_runs"]

COMMANDS = ("pause", "resume", "step", "seek", "speed", "status")


class ControlError(ValueError):
    pass


def run_dir() -> pathlib.Path:
    d = os.environ.get("DATAFLOW_RUN_DIR")
    return pathlib.Path(d) if d else pathlib.Path(tempfile.gettempdir()) / "dataflow-runs"


def control_key(run_id: str) -> str:
    return f"dataflow/{run_id}/_ctl/control"


def apply_command(clock, cmd: str, value: Any, on_seek: Callable[[int, int], None] | None) -> dict:
    """Apply one command to a :class:`~dataflow.clock.Clock` (the caller holds the run's lock)."""
    if cmd == "pause":
        clock.pause()
    elif cmd == "resume":
        clock.resume()
    elif cmd == "step":
        n = 1 if value in (None, "") else int(value)
        if n < 1:
            raise ControlError(f"step: expected a positive number of ticks, got {value!r}")
        clock.step(n)
    elif cmd == "speed":
        try:
            clock.set_speed(float(value))
        except (TypeError, ValueError):
            raise ControlError(f"speed: expected a positive number, got {value!r}") from None
    elif cmd == "seek":
        if on_seek is None:
            raise ControlError("seek: this run cannot seek (only a replay can)")
        try:
            t = parse_duration(value)
        except ValueError as exc:
            raise ControlError(f"seek: {exc}") from None
        k0, t_ns = clock.seek(t)
        on_seek(k0, t_ns - k0 * clock.period_ns)
    elif cmd != "status":
        raise ControlError(f"unknown command {cmd!r} (commands: {', '.join(COMMANDS)})")
    return clock.state()


class ControlServer:
    """The queryable side, on a session the run already has."""

    def __init__(self, session: Any, run_id: str, endpoint: str, handle: Callable[[str, Any], dict]):
        self.run_id = run_id
        self.handle = handle
        self.path = run_dir() / f"{run_id}.json"
        self._q = session.declare_queryable(control_key(run_id), self._on_query)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"run_id": run_id, "endpoint": endpoint, "pid": os.getpid()}))
        tmp.replace(self.path)

    def _on_query(self, query: Any) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b"{}"
            req = json.loads(payload or b"{}")
            state = self.handle(str(req.get("cmd")), req.get("value"))
            query.reply(query.key_expr, json.dumps({"ok": True, "state": state}).encode())
        except ControlError as exc:
            query.reply(query.key_expr, json.dumps({"ok": False, "error": str(exc)}).encode())
        except Exception as exc:  # never let zenoh swallow it silently
            query.reply(query.key_expr, json.dumps({"ok": False, "error": f"{type(exc).__name__}: {exc}"}).encode())

    def close(self) -> None:
        try:
            self._q.undeclare()
        except Exception:
            pass
        try:
            self.path.unlink()
        except OSError:
            pass


def _alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, TypeError, ValueError) as exc:
        return isinstance(exc, PermissionError)   # alive, someone else's
    return True


def live_runs() -> dict[str, dict]:
    """{run id: its run file} of the runs on this machine that accept controls; the files left
    by a run whose process is gone (killed) are removed."""
    out = {}
    d = run_dir()
    for f in sorted(d.glob("*.json")) if d.exists() else []:
        try:
            info = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        if _alive(info.get("pid")):
            out[f.stem] = info
        else:
            try:
                f.unlink()
            except OSError:
                pass
    return out


def _endpoint_of(run_id: str) -> str:
    p = run_dir() / f"{run_id}.json"
    try:
        info = json.loads(p.read_text())
        endpoint = info["endpoint"]
    except (OSError, ValueError, KeyError):
        info = None
    if info is not None and not _alive(info.get("pid")):
        live_runs()   # tidy up
        raise ControlError(f"run {run_id!r} is not running any more (its process, pid {info.get('pid')}, "
                           "is gone)")
    if info is None:
        known = sorted(live_runs())
        raise ControlError(f"no run {run_id!r} accepts controls on this machine "
                           f"(running: {', '.join(known) or 'none'})")
    return endpoint


def send_control(run_id: str, cmd: str, value: Any = None, *, endpoint: str | None = None,
                 timeout: float = 5.0) -> dict:
    """Send one command to a run; returns its reply (``{"ok": ..., "state"|"error": ...}``)."""
    if endpoint is None:
        endpoint = _endpoint_of(run_id)
    from .transport import open_session
    try:
        s = open_session(mode="client", connect=[endpoint])
    except Exception as exc:   # zenoh.ZError: nothing listens there
        raise ControlError(f"run {run_id}: cannot reach it at {endpoint} ({' '.join(str(exc).split())[:200]})") from None
    try:
        replies = s.get(control_key(run_id), payload=json.dumps({"cmd": cmd, "value": value}).encode(),
                        timeout=timeout)
        for r in replies:
            if r.ok is not None:
                return json.loads(r.ok.payload.to_bytes())
            raise ControlError(f"run {run_id}: {r.err.payload.to_bytes().decode(errors='replace')}")
        raise ControlError(f"run {run_id} did not answer within {timeout:g} s")
    finally:
        s.close()
