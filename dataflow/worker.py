"""A worker process: hosts the components of one placement group.

Started by the supervisor as ``python -m dataflow.worker --run-id ID --process NAME
--components a,b`` (so ``ps`` shows what it runs), with its spec as JSON on stdin; it prints
``endpoint tcp/...`` on stdout once its session is connected and declared, then ``ready`` once it
sees every component of the graph.  SIGUSR1 dumps its threads' stacks to stderr.  It executes
inside zenoh's callbacks: a sample or a horizon update arrives, the ready steps run at once and
publish, so a hop costs one delivery and no thread hand-off.  Any exception is caught (zenoh would
print and swallow it), reported on ``_ctl/error`` and ends the run.
"""

from __future__ import annotations

import argparse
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

from .executor import Executor, StepError
from .graph import RECORDER, parse_graph
from .runtime import RunError, build_nodes, start_components, _teardown
from .transport import (DecodeError, ctl_key, data_key, decode_header, encode, live_key, open_listening, open_session,
                        poll_tokens, publisher, ready_key, wait_peers)
from .sample import Sample

_Q = struct.Struct("<q")

EXIT_OK, EXIT_FAILED, EXIT_ORPHANED = 0, 1, 3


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
        self.graph = parse_graph(spec["graph_text"], file=spec["graph_file"], base_dir=spec["base_dir"])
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
        self.ex = Executor(self.nodes, self.n_ticks)
        self.ex.connect_local()
        self.lock = threading.RLock()
        self.horizon = -1
        self.reported = -1
        self.finished = threading.Event()
        self.quiet = threading.Event()    # never set: a timed wait
        import queue as _queue
        self.q: _queue.SimpleQueue = _queue.SimpleQueue()
        self._thread = threading.Thread(target=self._loop, name="dataflow-executor", daemon=True)
        self.exit_code = EXIT_OK
        self.failed = False       # an error was reported
        self.stopped = False      # no more steps (tearing down)
        self.drain = False        # the run was aborted: let the recorder catch up first
        self.fail_tick: int | None = None   # the tick a component failed at, when known
        self.set_up: list = []
        self.session = None
        self.types = self.graph.topics

    # ----- zenoh wiring ------------------------------------------------------------------------
    def open(self) -> None:
        s = self.spec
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
            have = wait_peers(self.session, len(s["connect"]), timeout)
            if have < len(s["connect"]):
                msg = (f"process {self.process!r} reached {have} of its {len(s['connect'])} peer(s) "
                       f"within {timeout:g} s ({', '.join(s['connect'])})")
                self.fail(None, msg)
                raise RunError(msg)
        self._error_pub = publisher(self.session, ctl_key(self.run_id, "error"))
        consumers = {}
        for c in self.graph.components.values():
            for e in c.inputs:
                consumers.setdefault(e.topic, set()).add(self.graph.components[c.name].process)
        self._pubs = []
        for n in self.nodes:
            for out in n.out_list:
                if consumers.get(out.topic, set()) - {self.process}:
                    pub = publisher(self.session, data_key(self.run_id, out.topic))
                    self._pubs.append(pub)
                    out.remote = self._sender(pub)
        self._subs = []
        for topic in self.ex.remote_topics():
            self._subs.append(self.session.declare_subscriber(data_key(self.run_id, topic),
                                                              self._receiver(topic)))
        self._subs.append(self.session.declare_subscriber(ctl_key(self.run_id, "horizon"), self._on_horizon))
        self._subs.append(self.session.declare_subscriber(ctl_key(self.run_id, "stop"), self._on_stop))
        self._subs.append(self.session.declare_subscriber(ctl_key(self.run_id, "event"), self._on_event))
        self._progress_pub = publisher(self.session, ctl_key(self.run_id, f"progress/{self.process}"))

    def _sender(self, pub):
        put = pub.put

        def send(tick: int, sample: Sample | None) -> None:
            put(encode(tick, sample))
        return send

    def _decode(self, topic: str, buf: bytes):
        mtype = self.types[topic]
        tick, t, seq, has = decode_header(buf)
        if not has:
            return tick, None
        try:
            return tick, Sample(t, seq, mtype.from_bytes(buf[25:]))
        except ValueError as exc:
            raise DecodeError(str(exc)) from None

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
                        topic, buf = item
                        if topic is None:
                            (h,) = _Q.unpack(buf)
                            self.horizon = max(self.horizon, h)
                        else:
                            tick, smp = self._decode(topic, buf)
                            self.ex.deliver(topic, tick, smp)
                        try:
                            item = q.get_nowait()
                        except _queue.Empty:
                            break
                        if item is None:
                            q.put(None)
                            break
                    self._advance()
            except DecodeError as exc:
                self.fail(None, f"cannot decode a sample on topic {topic!r}: {exc}")
            except BaseException as exc:
                self._fail_exc(exc)

    def _receiver(self, topic: str):
        mtype = self.types[topic]
        deliver = self.ex.deliver
        if DISPATCH == "queue":
            put = self.q.put

            def enqueue(zs) -> None:
                put((topic, zs.payload.to_bytes()))
            return enqueue

        def on_sample(zs) -> None:
            try:
                buf = zs.payload.to_bytes()
                tick, t, seq, has = decode_header(buf)
                if has:
                    try:
                        msg = mtype.from_bytes(buf[25:])
                    except ValueError as exc:
                        raise DecodeError(str(exc)) from None
                    s = Sample(t, seq, msg)
                else:
                    s = None
                with self.lock:
                    deliver(topic, tick, s)
                    self._advance()
            except DecodeError as exc:
                self.fail(None, f"cannot decode a sample on topic {topic!r}: {exc}")
            except BaseException as exc:  # zenoh would swallow it
                self._fail_exc(exc)
        return on_sample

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

    def _on_stop(self, zs) -> None:
        try:
            msg = json.loads(zs.payload.to_bytes())
            with self.lock:
                rec = next((n.comp for n in self.nodes if n.name == RECORDER), None)
                if rec is not None and msg.get("summary"):
                    rec.run_event("summary", msg["summary"])
                if msg.get("status") != "completed":
                    self.drain = True
                    if msg.get("fail_tick") is not None:
                        self.fail_tick = int(msg["fail_tick"])
                    if not self.failed and msg.get("status") == "failed":
                        self.exit_code = EXIT_FAILED
            self.finished.set()
        except BaseException as exc:
            self._fail_exc(exc)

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

    # ----- running -----------------------------------------------------------------------------
    def _advance(self) -> None:
        if self.stopped:
            return
        try:
            self.ex.run_ready(self.horizon)
        except StepError as exc:
            self.fail(exc.component, str(exc), tick=exc.tick)
            return
        p = self.ex.progress
        if p >= self.reported + self.report_every or (p == self.n_ticks - 1 and p > self.reported):
            self.reported = p
            self._progress_pub.put(_Q.pack(p))

    def _fail_exc(self, exc: BaseException) -> None:
        self.fail(None, f"{type(exc).__name__}: {exc}", tb=traceback.format_exc())

    def fail(self, component: str | None, message: str, tb: str | None = None, tick: int | None = None) -> None:
        with self.lock:
            if self.failed:
                return
            self.failed = True
            self.drain = True
            self.fail_tick = tick if self.fail_tick is None else min(self.fail_tick, tick or self.fail_tick)
            self.exit_code = EXIT_FAILED
            rec = next((n.comp for n in self.nodes if n.name == RECORDER), None)
            if rec is not None:   # the log says why, even if the supervisor's word never comes
                rec.run_event("summary", {"status": "failed", "error": message})
        if tb:
            sys.stderr.write(tb)
        sys.stderr.write(f"{message}\n")
        try:
            if not hasattr(self, "_error_pub"):   # failed before the session opened
                return
            self._error_pub.put(json.dumps({"process": self.process, "component": component,
                                            "message": message, "tick": tick}).encode())
        finally:
            self.finished.set()

    def _drain(self, limit_s: float = 10.0) -> None:
        """The run was aborted: keep stepping while samples still come in, so the log holds every
        tick completed before the failure: when the failing tick is known, until the recorder has
        reached it; otherwise (a killed worker) until nothing moved for a while."""
        from .clock import monotonic_ns
        rec = next(n for n in self.nodes if n.name == RECORDER)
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

    def run(self) -> int:
        lt = sup = None
        tokens = []
        try:
            # Every declaration of this process, in one go, before it says where it listens: the
            # supervisor starts the next worker (which dials this one) only then, so no zenoh
            # declaration here overlaps another process's connection to this one.
            self.open()
            liv = self.session.liveliness()
            for n in self.nodes:   # the tokens, then the liveliness subscribers
                tokens.append(liv.declare_token(live_key(self.run_id, self.process, n.name)))
            sup = liv.declare_subscriber(f"dataflow/{self.run_id}/_sup", self._on_supervisor, history=True)
            # ready once this process sees every component of the graph: their subscribers were
            # declared before their tokens, so our publications now reach them
            everyone = {(c.process, c.name) for c in self.graph.components.values()}
            seen: set = set()
            got_all = threading.Event()

            def on_live(zs) -> None:
                parts = str(zs.key_expr).split("/")
                seen.add((parts[-2], parts[-1]))
                if everyone <= seen:
                    got_all.set()
            lt = liv.declare_subscriber(live_key(self.run_id, "*", "*"), on_live, history=True)
            self._say(f"endpoint {self.endpoint}")
            if DISPATCH == "queue":
                self._thread.start()
            try:   # set-up runs while the other workers start
                start_components(self.nodes, self.set_up)
            except RunError as exc:
                self.fail(exc.component, str(exc))
                raise
            timeout = float(self.spec.get("start_timeout", 30.0))
            from .clock import monotonic_ns
            deadline = monotonic_ns() + int(timeout * 1e9)
            polled = monotonic_ns()
            while not (got_all.is_set() or self.finished.is_set()) and monotonic_ns() < deadline:
                got_all.wait(0.05)          # a failure or a stop while starting ends the wait too
                if not got_all.is_set() and monotonic_ns() - polled > 1_000_000_000:
                    polled = monotonic_ns()   # a fallback query, in case a declaration was missed
                    for k in poll_tokens(self.session, live_key(self.run_id, "*", "*"), 0.3):
                        parts = k.split("/")
                        seen.add((parts[-2], parts[-1]))
                    if everyone <= seen:
                        got_all.set()
            if self.finished.is_set():
                pass
            elif not got_all.is_set():
                missing = sorted(n for p, n in everyone - seen)
                self.fail(None, f"process {self.process!r} never saw component(s) {', '.join(missing)}")
            else:
                # ready: told to the supervisor on the pipe (a declaration now would race the
                # other workers' own); a client behind a router also says it with a token, for
                # the clock host on another machine
                if self.spec.get("mode") == "client":
                    tokens.append(liv.declare_token(ready_key(self.run_id, self.process)))
                self._say("ready")
            self.finished.wait()
            if self.drain and any(n.name == RECORDER for n in self.nodes):
                self._drain()
        except RunError:
            pass
        except BaseException as exc:
            self._fail_exc(exc)
        finally:
            with self.lock:
                self.stopped = True  # no more steps
                errs = _teardown(self.set_up)
            for e in errs:
                sys.stderr.write(e + "\n")
            if self.session is not None:   # zenoh's close can wait on a stuck link: bounded
                def close() -> None:
                    try:
                        for d in [lt, sup] + tokens:
                            if d is not None:
                                d.undeclare()
                        self.session.close()
                    except Exception:
                        pass
                closer = threading.Thread(target=close, daemon=True)
                closer.start()
                closer.join(3.0)
        return self.exit_code

    @staticmethod
    def _say(line: str) -> None:
        """A line to the supervisor, on stdout."""
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def _watch_parent(w: Worker, ppid: int) -> None:
    """A worker whose supervisor died (its parent changed) ends the run on its side, and leaves
    for good if it is still here 10 s later: no orphan outlives its run."""
    import time
    while os.getppid() == ppid:
        time.sleep(0.5)
    w.exit_code = EXIT_ORPHANED
    w.finished.set()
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
    spec = json.loads(sys.stdin.read())
    cpus = spec.get("cpus")
    if cpus:   # before zenoh starts its threads, so that they inherit it
        os.sched_setaffinity(0, cpus)
    spec.setdefault("run_id", args.run_id)
    spec.setdefault("process", args.process)
    spec.setdefault("components", args.components.split(","))
    w = Worker(spec)
    signal.signal(signal.SIGTERM, lambda *_: w.fail(None, f"process {w.process!r} received SIGTERM"))
    threading.Thread(target=_watch_parent, args=(w, os.getppid()), daemon=True).start()
    code = w.run()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)   # do not wait for zenoh's threads


if __name__ == "__main__":
    sys.exit(main())
