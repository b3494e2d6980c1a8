"""A worker process: hosts the components of one placement group.

Started by the supervisor (or a follower host) as ``python -m dataflow.worker --run-id ID
--process NAME --components a,b`` (so ``ps`` shows what it runs), with its spec as JSON on stdin.
It says how it is doing on stdout, one line at a time (the protocol is in
:mod:`dataflow.children`): its endpoint once its session is connected and declared, each
component's setup and reset as it calls them, ``ready`` once it sees every component of the
graph, a failure at once, and how its teardown went.  SIGUSR1 dumps its threads' stacks to stderr.

Threads: the *body* thread opens the session and sets the components up; steps run inside zenoh's
callbacks (a sample or a horizon update arrives, the ready steps run at once and publish, so a
hop costs one delivery and no thread hand-off; what a sweep of the executor (a tick of each ready
component) sends another process goes in one put on the link to it, and arrives in one callback;
the samples of components that run ahead of everything remote, such as sources, are batched
until a sweep steps a component fed by another process, or the pass ends); the *main* thread
watches: it ends the worker on
a stop, a failure, SIGTERM or a lost supervisor, names a call that does not return (the tick
timeout), and tears the components down.  The recorder closes the log last, with the summary the
supervisor sends once every process has torn down (so teardown errors are in the log).
"""

from __future__ import annotations

import argparse
import dataclasses
import faulthandler
import json
import os
import pathlib
import signal
import struct
import sys
import threading
import traceback
from typing import Any

from .clock import monotonic_ns
from .executor import Executor, Node, PublishError, StepError, Watchdog, describe_exception
from .graph import RECORDER, parse_graph, tap_params
from .runtime import (RunError, build_nodes, close_recorder, component_notes, start_components,
                      teardown_components)
from .sample import Sample
from .transport import (FRAME, MAX_PAYLOAD, PROGRESS_AT, DecodeError, ctl_key, encode_frame, link_key, live_key,
                        open_listening, open_session, poll_tokens, publisher, ready_key, topic_ids, wait_peers)

_Q = struct.Struct("<q")
_new_sample = tuple.__new__   # Sample(t, seq, value) without its __new__ (the receive path)

EXIT_OK, EXIT_FAILED, EXIT_ORPHANED = 0, 1, 3

#: [s] how long the recorder waits for the supervisor's final summary before it closes the log
FINAL_WAIT_S = 5.0

# How samples reach the executor:
#   callback: zenoh-python runs the plain callback on its own Python thread, which steps and puts
#             (the fastest here with the low-latency transport);
#   queue:    callbacks only enqueue, one executor thread steps and puts (never blocks zenoh's
#             threads in a put: the safe choice for heavy traffic, about twice the latency).
# (Running on zenoh's network thread itself, Callback(indirect=False), was slower with the
# low-latency transport and failed a run now and then: dropped.)
DISPATCH = os.environ.get("DATAFLOW_DISPATCH", "callback")
if DISPATCH not in ("callback", "queue"):
    raise SystemExit(f"DATAFLOW_DISPATCH={DISPATCH!r}: expected callback or queue")


class Worker:
    def __init__(self, spec: dict[str, Any]):
        self.spec = spec
        self.run_id = spec["run_id"]
        self.process = spec["process"]
        self.names: list[str] = spec["components"]
        self.graph = parse_graph(spec["graph_text"], file=spec["graph_file"], base_dir=spec["base_dir"],
                                 host=spec.get("graph_host"))
        for name, params, proc in spec.get("taps") or ():   # --live, --ros2 (not in the graph's text)
            # (a graph's own ros2: section is in its text too: placed as the supervisor placed it)
            g = dataclasses.replace(self.graph, components={k: v for k, v in self.graph.components.items()
                                                            if k != name})
            self.graph = g.with_tap(name, tap_params(name, params), in_process=proc)
        clk = self.graph.clock
        self.n_ticks = clk.n_ticks
        self.realtime = clk.mode == "realtime"
        self.report_every = 1 if self.realtime else max(1, clk.window // 4)
        rec = spec.get("record_path")
        info = spec.get("recorder_info")
        if info is not None:
            info = dict(info)
            info["topics"] = self.graph.topics
        self.nodes = build_nodes(self.graph, self.names, record_path=pathlib.Path(rec) if rec else None,
                                 info=info)
        self.recorder = next((n for n in self.nodes if n.name == RECORDER), None)
        self.ex = Executor(self.nodes, self.n_ticks)
        self.ex.connect_local()
        self.lock = threading.RLock()      # held by whoever steps the executor
        self.horizon = -1
        self.reported = -1
        self.finished = threading.Event()  # stop, failure, SIGTERM or a lost supervisor
        self.final = threading.Event()     # the supervisor's last word (the summary to log)
        self.connect_to = threading.Event()   # the parent said where to connect (its turn)
        self.connect_info: dict = {}
        self.quiet = threading.Event()     # never set: a timed wait
        import queue as _queue
        self.q: _queue.SimpleQueue = _queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="dataflow-executor", daemon=True)
        self.exit_code = EXIT_OK
        # reentrant: the SIGTERM handler runs on the main thread, which may hold them
        self._fail_lock = threading.RLock()
        self._say_lock = threading.RLock()
        self.failed: str | None = None    # our own failure, once reported
        self.stopped = False      # no more steps (tearing down)
        self.drain = False        # the run was aborted: let the recorder catch up first
        self.fail_tick: int | None = None   # the tick a component failed at, when known
        self.stop_summary: dict | None = None
        self.final_summary: dict | None = None
        self.set_up: list[Node] = []
        self.session = None
        self._declared: list = []
        self.links: dict[str, _Link] = {}      # process -> the link this one sends it samples on
        self._names: dict[int, str] = {}
        self._routes: dict[int, tuple[list, type]] = {}   # topic id -> (its input buffers, its type)
        self.types = self.graph.topics

    # ----- zenoh wiring ------------------------------------------------------------------------
    def open(self) -> None:
        """Open the session where the parent says (its ``connect`` line), and declare."""
        while not self.connect_to.wait(0.05):
            if self.finished.is_set():
                return
        s = dict(self.spec, **self.connect_info)
        # on a host with a zenoh config file (TLS, user/password authentication), every session of
        # that host uses it: the host's router then accepts its own workers as it accepts the others
        cfg = None
        if self.graph.hosts:
            hs = self.graph.hosts.get(self.graph.host_of(self.process) or "")
            cfg = hs.zenoh_config if hs else None
        if s.get("mode") == "client":   # behind the host's router: it routes for us
            self.session = open_session(mode="client", connect=s["connect"], config_file=cfg)
            self.endpoint = "client"
        else:
            self.session, self.endpoint = open_listening(s.get("host", "127.0.0.1"), s["connect"],
                                                         config_file=cfg)
            # the open returned before the links to the supervisor and the earlier workers are
            # up; declaring while zenoh sets them up can deadlock it (transport.wait_peers)
            timeout = float(s.get("start_timeout", 30.0))
            have = wait_peers(self.session, len(s["connect"]), timeout, stop=self.finished)
            if self.finished.is_set():
                return
            if have < len(s["connect"]):
                raise RunError(f"process {self.process!r} reached {have} of its {len(s['connect'])} "
                               f"peer(s) within {timeout:g} s ({', '.join(s['connect'])})")
        self._error_pub = publisher(self.session, ctl_key(self.run_id, "error"))
        self._torndown_pub = publisher(self.session, ctl_key(self.run_id, f"torndown/{self.process}"))
        self._declare_data()
        self._declared += [
            self.session.declare_subscriber(ctl_key(self.run_id, "horizon"), self._on_horizon),
            self.session.declare_subscriber(ctl_key(self.run_id, "event"), self._on_event)]
        self._progress_pub = publisher(self.session, ctl_key(self.run_id, f"progress/{self.process}"))

    def _declare_data(self) -> None:
        """A link to each process that reads an output of this one (one publisher; what the
        executor publishes for it sent in one put when a sweep that stepped a component fed by
        another process is done, or when its pass ends), and one subscriber for the links of the
        others to this one."""
        ids = topic_ids(self.types)
        self._names = {i: t for t, i in ids.items()}
        self._routes = {i: (self.ex.by_topic.get(t, []), self.types[t]) for t, i in ids.items()}
        readers: dict[str, set] = {}
        for c in self.graph.components.values():
            for e in c.inputs:
                readers.setdefault(e.topic, set()).add(c.process)
        for n in self.nodes:
            for out in n.out_list:
                dsts = sorted(readers.get(out.topic, set()) - {self.process})
                if dsts:
                    out.remote = _sender([self._link(d) for d in dsts], ids[out.topic], out.topic)
        self.ex.flush = [link.flush for link in self.links.values()]
        remote = set(self.ex.remote_topics())
        for n in self.nodes:   # a sweep that steps one of these is flushed at once (Executor.run_ready)
            n.fed_remotely = any(b.topic in remote for b in n.inputs)
        for src in sorted({c.process for c in self.graph.components.values()
                           if any(f"{c.name}/{p}" in remote for p in c.outputs)}):
            # one subscriber a sending process, on its exact key (no wildcard to match per sample)
            self._declared.append(self.session.declare_subscriber(link_key(self.run_id, src, self.process),
                                                                  self._receiver()))

    def _link(self, dst: str) -> "_Link":
        link = self.links.get(dst)
        if link is None:
            pub = publisher(self.session, link_key(self.run_id, self.process, dst))
            self._declared.append(pub)
            link = self.links[dst] = _Link(pub)
        return link

    def _deliver_batch(self, buf: bytes, zs: Any) -> None:
        """Hand a link's frames (:func:`transport.encode_frame`) to the executor (the caller
        holds the lock): the hot path of every hop, so :meth:`InBuffer.push` is inlined over
        the topic's route (its input buffers and message type, by topic id)."""
        routes, unpack, size = self._routes, FRAME.unpack_from, FRAME.size
        at, end, tid = 0, len(buf), None
        try:
            while at < end:
                tid, n, tick, t, seq, flag = unpack(buf, at)
                at += size
                into, cls = routes[tid]
                if flag:
                    if flag != 1 or at + n > end:
                        raise DecodeError(f"bad frame (flag {flag}, {n} bytes of {end - at} left)")
                    entry = (tick, _new_sample(Sample, (t, seq, cls.from_bytes(buf[at:at + n]))))
                    at += n
                else:
                    entry = (tick, None)
                for b in into:
                    b.queue.append(entry)
                    b.received = tick
        except (DecodeError, ValueError, KeyError, struct.error) as exc:
            src = str(zs.key_expr).split("/")[-2] if zs is not None else "?"
            on = f"on topic {self._names[tid]!r}" if tid in self._names else "in a batch"
            why = f"unknown topic id {exc}" if isinstance(exc, KeyError) else str(exc)
            raise DecodeError(f"{on} from process {src!r}: {why}") from None

    def _loop(self) -> None:
        """queue dispatch: callbacks only enqueue; this thread steps and publishes."""
        import queue as _queue
        q = self.q
        while True:
            item = q.get()
            if item is None:
                return
            try:
                with self.lock:
                    while True:
                        key, buf = item
                        if key is None:
                            (h,) = _Q.unpack(buf)
                            self.horizon = max(self.horizon, h)
                        else:
                            self._deliver_batch(buf, key)
                        try:
                            item = q.get_nowait()
                        except _queue.Empty:
                            break
                        if item is None:
                            q.put(None)
                            break
                    self._advance()
            except DecodeError as exc:
                self.fail(None, f"cannot decode a sample {exc}")
            except BaseException as exc:
                self._fail_exc(exc)

    def _receiver(self):
        if DISPATCH == "queue":
            put = self.q.put

            def enqueue(zs) -> None:
                put((zs, zs.payload.to_bytes()))
            return enqueue

        def on_batch(zs) -> None:
            try:
                buf = zs.payload.to_bytes()
                with self.lock:
                    self._deliver_batch(buf, zs)
                    self._advance()
            except DecodeError as exc:
                self.fail(None, f"cannot decode a sample {exc}")
            except BaseException as exc:  # zenoh would swallow it
                self._fail_exc(exc)
        return on_batch

    def _on_horizon(self, zs) -> None:
        if DISPATCH == "queue":
            self.q.put((None, zs.payload.to_bytes()))
            return
        try:
            (h,) = _Q.unpack(zs.payload.to_bytes())
            with self.lock:
                if h > self.horizon:
                    self.horizon = h
                    self._advance()
        except BaseException as exc:
            self._fail_exc(exc)

    def hear_parent(self, stdin: Any) -> None:
        """The parent's lines after the spec: ``stop {json}``, ``final {json}``; the end of the
        pipe means it is gone (a thread of its own)."""
        for raw in stdin:
            kind, _, rest = raw.strip().partition(" ")
            try:
                msg = json.loads(rest) if rest else {}
            except ValueError:
                continue
            if kind == "connect":
                self.connect_info = msg
                self.connect_to.set()
            elif kind == "stop":
                self._on_stop(msg)
            elif kind == "final":
                self.final_summary = msg.get("summary")
                self.final.set()
        if not self.finished.is_set():
            self.exit_code = EXIT_ORPHANED
            self.finished.set()
        self.final.set()

    def _on_stop(self, msg: dict) -> None:
        self.stop_summary = msg.get("summary")
        if msg.get("status") != "completed":
            self.drain = True
            if msg.get("fail_tick") is not None:
                self.fail_tick = int(msg["fail_tick"])
            if self.failed is None and msg.get("status") == "failed":
                self.exit_code = EXIT_FAILED
        self.finished.set()

    def _on_event(self, zs) -> None:
        try:
            msg = json.loads(zs.payload.to_bytes())
            with self.lock:
                if msg["kind"] == "rebase":
                    self.ex.rebase(int(msg["data"]["from_tick"]), int(msg["data"]["start_ns"]))
                else:
                    for n in self.nodes:
                        n.comp.run_event(msg["kind"], msg["data"])
        except BaseException as exc:
            self._fail_exc(exc)

    def _on_supervisor(self, zs) -> None:
        import zenoh
        if zs.kind == zenoh.SampleKind.DELETE and not self.finished.is_set():
            self.exit_code = EXIT_ORPHANED
            self.finished.set()
            self.final.set()

    # ----- running -----------------------------------------------------------------------------
    def _advance(self) -> None:
        if self.stopped:
            return
        try:
            self.ex.run_ready(self.horizon)
        except StepError as exc:
            self.fail(exc.component, str(exc), tick=exc.tick)
            return
        finally:   # the pass's end: what ran ahead, and what a failure cut short
            for flush in self.ex.flush:
                flush()
        p = self.ex.progress
        if p >= self.reported + self.report_every or (p == self.n_ticks - 1 and p > self.reported):
            self.reported = p
            self._progress_pub.put(PROGRESS_AT.pack(p, monotonic_ns()) if self.realtime else _Q.pack(p))

    def _fail_exc(self, exc: BaseException) -> None:
        self.fail(None, f"process {self.process!r}: internal error: {describe_exception(exc)}",
                  tb=traceback.format_exc())

    def fail(self, component: str | None, message: str, tb: str | None = None, tick: int | None = None) -> None:
        """Report a failure (the first one only), on the pipe and over zenoh, and end the worker.
        It takes no lock a stuck step could hold: it is called from a signal handler too."""
        with self._fail_lock:
            if self.failed is not None:
                return
            self.failed = message
            self.drain = True
            if tick is not None:
                self.fail_tick = tick if self.fail_tick is None else min(self.fail_tick, tick)
            self.exit_code = EXIT_FAILED
        if tb:
            sys.stderr.write(tb)
        sys.stderr.write(f"{message}\n")
        report = {"process": self.process, "component": component, "message": message, "tick": tick}
        self.say("error " + json.dumps(report))
        try:
            if hasattr(self, "_error_pub"):
                self._error_pub.put(json.dumps(report).encode())
        except Exception:
            pass
        finally:
            self.finished.set()

    def _drain(self, limit_s: float = 10.0) -> None:
        """The run was aborted: keep stepping while samples still come in, so the log holds every
        tick completed before the failure: when the failing tick is known, until the recorder has
        reached it; otherwise (a killed worker) until nothing moved for a while."""
        rec = self.recorder
        patience = 1_000_000_000 if self.fail_tick is not None else 300_000_000   # [ns] without progress
        now = monotonic_ns()
        end, last_move = now + int(limit_s * 1e9), now
        while now < end:
            with self.lock:
                if self.fail_tick is not None and rec.next_tick >= self.fail_tick:
                    return
                before = [n.next_tick for n in self.nodes]
            self.quiet.wait(0.02)
            now = monotonic_ns()
            with self.lock:
                if [n.next_tick for n in self.nodes] != before:
                    last_move = now
            if now - last_move > patience:
                return

    def body(self) -> None:
        """Set the components up (while the other workers start), open the session when the
        parent says, declare, and say ``ready`` once every component of the graph is seen (the
        body thread)."""
        self.say(f"thread {threading.get_ident()}")
        try:
            start_components(self.nodes, self.set_up, self.ex, on_phase=lambda n, ph: self.say(f"phase {n} {ph}"))
            self.say("started")
            # Every declaration of this process, in one go, before it says where it listens: the
            # supervisor lets the next worker (which dials this one) connect only then, so no zenoh
            # declaration here overlaps another process's connection to this one.
            self.open()
            if self.finished.is_set():   # the run ended before this worker was up
                return
            liv = self.session.liveliness()
            for n in self.nodes:   # the tokens, then the liveliness subscribers
                self._declared.append(liv.declare_token(live_key(self.run_id, self.process, n.name)))
            self._declared.append(liv.declare_subscriber(f"dataflow/{self.run_id}/_sup", self._on_supervisor,
                                                         history=True))
            seen = _Seen({(c.process, c.name) for c in self.graph.components.values()})
            self._declared.append(liv.declare_subscriber(live_key(self.run_id, "*", "*"), seen.on_live,
                                                         history=True))
            self.say(f"endpoint {self.endpoint}")
            if DISPATCH == "queue":
                self._thread.start()
            self._await_everyone(seen)
        except RunError as exc:
            self.fail(exc.component, str(exc))
        except BaseException as exc:
            self._fail_exc(exc)

    def _await_everyone(self, seen: "_Seen") -> None:
        timeout = float(self.spec.get("start_timeout", 30.0))
        deadline = monotonic_ns() + int(timeout * 1e9)
        polled = monotonic_ns()
        while not (seen.all.is_set() or self.finished.is_set()) and monotonic_ns() < deadline:
            seen.all.wait(0.05)          # a failure or a stop while starting ends the wait too
            if not seen.all.is_set() and monotonic_ns() - polled > 1_000_000_000:
                polled = monotonic_ns()   # a fallback query, in case a declaration was missed
                for k in poll_tokens(self.session, live_key(self.run_id, "*", "*"), 0.3):
                    seen.add(k)
        if self.finished.is_set():
            return
        if not seen.all.is_set():
            self.fail(None, f"process {self.process!r} never saw component(s) {', '.join(seen.missing())}")
            return
        # ready: told to the supervisor on the pipe (a declaration now would race the other
        # workers' own); a client behind a router also says it with a token, for the clock
        # host on another machine
        if self.connect_info.get("mode") == "client":
            self._declared.append(self.session.liveliness().declare_token(ready_key(self.run_id, self.process)))
        self.say("ready")

    def run(self) -> int:
        """The main thread: start the body, watch, end."""
        body = threading.Thread(target=self.body, name="dataflow-body", daemon=True)
        body.start()
        dog = Watchdog(self.ex, self.spec.get("tick_timeout"), monotonic_ns)
        while not self.finished.wait(0.25):
            stuck = dog.check()
            if stuck is not None:
                busy = self.ex.busy()
                self.fail(busy[0].name if busy else None, stuck, tick=busy[2] if busy else None)
        body.join(1.0)   # it returns at once after a stop, unless a setup does not return
        try:
            if self.drain and self.recorder is not None and self.recorder in self.set_up:
                self._drain()
            self._end()
        except BaseException as exc:
            self._fail_exc(exc)
        finally:
            self._close_session()
        return self.exit_code

    def _end(self) -> None:
        """Tear down; report; the recorder closes the log with the supervisor's final summary."""
        self.ex.stop = True
        locked = self.lock.acquire(timeout=1.0)   # not when a step that never returns holds it
        try:
            self.stopped = True
            stuck = None if locked else self.ex.current
            if stuck is None and self.ex.current is not None and self.ex.phase in ("setup", "reset"):
                stuck = self.ex.current           # the body thread is inside a setup or reset
            if stuck is not None:
                sys.stderr.write(f"component {stuck.name!r} is not torn down: its {self.ex.phase} "
                                 "did not return\n")
            errors = teardown_components([n for n in self.set_up if n is not stuck])
        finally:
            if locked:
                self.lock.release()
        for e in errors:
            sys.stderr.write(e + "\n")
        if errors:
            self.exit_code = EXIT_FAILED
        self._report_torndown(errors)
        if self.recorder is not None and self.recorder in self.set_up and self.recorder is not stuck:
            self._close_log(locked)

    def _close_log(self, lock: bool) -> None:
        """Wait for the final summary (and the overruns it counts: they come over zenoh, the
        summary on the pipe), write it, finish the file."""
        self.final.wait(FINAL_WAIT_S)
        summary = (self.final_summary or self.stop_summary
                   or {"status": "failed" if self.failed else "aborted", "error": self.failed})
        rec = self.recorder.comp
        want, deadline = int(summary.get("overruns") or 0), monotonic_ns() + 1_000_000_000
        while getattr(rec, "overruns_logged", want) < want and monotonic_ns() < deadline:
            self.quiet.wait(0.005)
        if lock and not self.lock.acquire(timeout=1.0):
            lock = False
        try:
            err = close_recorder(self.recorder, summary)
        finally:
            if lock:
                self.lock.release()
        if err:
            sys.stderr.write(err + "\n")
            self.exit_code = EXIT_FAILED
        self.say("closed " + json.dumps({"error": err}))

    def _report_torndown(self, errors: list[str]) -> None:
        report = json.dumps({"process": self.process, "errors": errors, "progress": self.ex.progress,
                             "notes": component_notes(self.set_up)})
        self.say("torndown " + report)
        try:
            if hasattr(self, "_torndown_pub"):
                self._torndown_pub.put(report.encode())
        except Exception:
            pass

    def _close_session(self) -> None:
        if self.session is None:
            return

        def close() -> None:   # zenoh's close can wait on a stuck link: bounded
            try:
                for d in reversed(self._declared):
                    d.undeclare()
                self.session.close()
            except Exception:
                pass
        closer = threading.Thread(target=close, daemon=True)
        closer.start()
        closer.join(3.0)

    def say(self, line: str) -> None:
        """A line to the parent, on stdout (from any thread)."""
        with self._say_lock:
            try:
                sys.stdout.write(line + "\n")
                sys.stdout.flush()
            except (OSError, ValueError):   # the parent is gone
                pass


class _Seen:
    """The components whose liveliness tokens this worker saw."""

    def __init__(self, everyone: set):
        self.everyone = everyone
        self.seen: set = set()
        self.all = threading.Event()

    def add(self, key: str) -> None:
        parts = key.split("/")
        self.seen.add((parts[-2], parts[-1]))
        if self.everyone <= self.seen:
            self.all.set()

    def on_live(self, zs) -> None:
        self.add(str(zs.key_expr))

    def missing(self) -> list[str]:
        return sorted(n for p, n in self.everyone - self.seen)


class _Link:
    """The frames this process has published for one peer since the last flush."""

    __slots__ = ("put", "frames", "size")

    def __init__(self, pub: Any):
        self.put = pub.put
        self.frames: list[bytes] = []
        self.size = 0

    def add(self, frame: bytes) -> None:
        if self.size + len(frame) > MAX_PAYLOAD:
            self.flush()
        self.frames.append(frame)
        self.size += len(frame)

    def flush(self) -> None:
        f = self.frames
        if f:
            self.put(f[0] if len(f) == 1 else b"".join(f))
            f.clear()
            self.size = 0


def _sender(links: list[_Link], tid: int, topic: str):
    adds = [link.add for link in links]

    def send(tick: int, sample: Sample | None) -> None:
        frame = encode_frame(tid, tick, sample)
        if len(frame) > MAX_PAYLOAD:   # zenoh would lose it and break the link: say so instead
            raise PublishError(f"{topic}: a sample of {len(frame) - FRAME.size} bytes cannot cross to another "
                               f"process (at most {MAX_PAYLOAD - FRAME.size}: zenoh's low-latency transport "
                               "does not fragment); place its consumers in the same process, or send less")
        for add in adds:
            add(frame)
    return send


def _watch_parent(w: Worker, ppid: int) -> None:
    """A worker whose supervisor died (its parent changed) ends the run on its side, and leaves
    for good if it is still here 10 s later: no orphan outlives its run."""
    import time
    while os.getppid() == ppid:
        time.sleep(0.5)
    w.exit_code = EXIT_ORPHANED
    w.finished.set()
    w.final.set()
    time.sleep(10.0)
    os._exit(EXIT_ORPHANED)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="dataflow.worker")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--process", required=True)
    ap.add_argument("--components", required=True)
    args = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the supervisor decides how a run ends
    # SIGUSR1 dumps every thread's Python stack to stderr: the supervisor asks for it when this
    # worker does not start in time, and says where it was stuck
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    spec = json.loads(sys.stdin.readline() or "null")
    if spec is None:   # the run ended before this worker was needed
        return EXIT_OK
    cpus = spec.get("cpus")
    if cpus:   # before zenoh starts its threads, so that they inherit it
        os.sched_setaffinity(0, cpus)
    spec.setdefault("run_id", args.run_id)
    spec.setdefault("process", args.process)
    spec.setdefault("components", args.components.split(","))
    try:
        w = Worker(spec)
    except BaseException as exc:   # a component that cannot be built: say which, and why
        comp = getattr(exc, "component", None)
        msg = str(exc) if isinstance(exc, RunError) else f"process {args.process!r}: {describe_exception(exc)}"
        sys.stdout.write("error " + json.dumps({"process": args.process, "component": comp, "message": msg,
                                                "tick": None}) + "\n")
        sys.stdout.flush()
        traceback.print_exc()
        return EXIT_FAILED
    signal.signal(signal.SIGTERM, lambda *_: w.fail(None, f"process {w.process!r} received SIGTERM"))
    threading.Thread(target=w.hear_parent, args=(sys.stdin,), name="dataflow-parent", daemon=True).start()
    threading.Thread(target=_watch_parent, args=(w, os.getppid()), daemon=True).start()
    code = w.run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)   # do not wait for zenoh's threads


if __name__ == "__main__":
    sys.exit(main())
