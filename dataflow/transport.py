"""Zenoh session, key naming and the wire codec.

Keys: ``dataflow/<run-id>/_link/<from process>/<to process>`` for data (every sample one
process sends another rides on one link), ``dataflow/<run-id>/_ctl/...`` for the run's control
traffic, ``dataflow/<run-id>/_live/<process>/<component>`` and (workers that are
clients of a host's router) ``dataflow/<run-id>/_ready/<process>`` for liveliness.  The run id
keeps runs apart.

A link's payload is a batch of frames, each a 31-byte header (topic id, message length, tick, t,
seq, flag) followed by the message's bytes: the samples one sweep of the executor (a tick of
each ready component) published for that peer, in the order they were published, so one put and
one callback carry them instead of one per sample.  A flag of 0 is the "nothing this
tick" marker, which carries no message.  The topic id is the topic's index in the sorted list of
the graph's topics (:func:`topic_ids`), which every process computes from the same graph.
Publishers are reliable with congestion control BLOCK (lossless) and ``express`` (no batching
delay).  Every setting here,
and the measurements behind it: ``docs/transport.md``.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import threading
from typing import Any

__all__ = ["link_key", "ctl_key", "live_key", "ready_key", "zenoh_config", "open_session", "free_port",
           "wait_peers", "FRAME", "MAX_PAYLOAD", "PROGRESS_AT", "encode_frame", "topic_ids", "DecodeError"]

FRAME = struct.Struct("<HIqqqB")     # topic id, message length, tick, t, seq, flag
#: a realtime worker's progress: the tick, and the monotonic time [ns] at which it completed it
#: (sim mode sends the tick alone, 8 bytes)
PROGRESS_AT = struct.Struct("<qq")
#: [bytes] the largest payload one zenoh put may carry: the low-latency transport does not fragment
#: and loses a message of about 49,140 B or more without an error at the sender (docs/transport.md),
#: so a link's batch of frames stops well short of it
MAX_PAYLOAD = 48_000
_MARK = 0
_DATA = 1


class DecodeError(ValueError):
    pass


def link_key(run_id: str, src: str = "*", dst: str = "*") -> str:
    return f"dataflow/{run_id}/_link/{src}/{dst}"


def ctl_key(run_id: str, what: str) -> str:
    return f"dataflow/{run_id}/_ctl/{what}"


def live_key(run_id: str, process: str = "*", component: str = "*") -> str:
    return f"dataflow/{run_id}/_live/{process}/{component}"


def ready_key(run_id: str, process: str = "*") -> str:
    return f"dataflow/{run_id}/_ready/{process}"


def topic_ids(topics) -> dict[str, int]:
    """topic -> its id on the wire: its index among the graph's topics, sorted."""
    return {t: i for i, t in enumerate(sorted(topics))}


def encode_frame(tid: int, tick: int, sample: Any) -> bytes:
    if sample is None:
        return FRAME.pack(tid, 0, tick, 0, 0, _MARK)
    raw = sample.value._raw
    return FRAME.pack(tid, len(raw), tick, sample.t, sample.seq, _DATA) + raw


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free right now on ``host`` (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


# zenoh's five tokio pools folded into one of two threads: with the low-latency transport this
# halves the round trip between two processes on this kind of machine (docs/transport.md)
ZENOH_RUNTIME = ("(rx: (handover: app), acc: (handover: app), tx: (handover: app), "
                 "net: (handover: app), app: (worker_threads: 2))")


def prepare_runtime_env(env: dict | None = None) -> dict:
    """Set ZENOH_RUNTIME (in ``env``, or this process's environment before zenoh starts)."""
    target = os.environ if env is None else env
    target.setdefault("ZENOH_RUNTIME", ZENOH_RUNTIME)
    return target


def zenoh_config(*, mode: str = "peer", listen: list[str] | None = None, connect: list[str] | None = None,
                 multicast: bool = False, lowlatency: bool = True, gossip: bool | None = None,
                 extra: dict[str, Any] | None = None, config_file: str | os.PathLike | None = None):
    """A zenoh Config: explicit endpoints, multicast scouting off, no scouting delay, no shared
    memory (our payloads are small and a killed process would leave segments behind), and the
    low-latency unicast transport (it needs QoS off, and both ends must have it).

    ``gossip`` (default: off for peers, zenoh's default otherwise): our peers always dial every
    peer they need explicitly (a full mesh on loopback), so gossip only adds duplicate connection
    attempts and link-state messages, and zenoh 1.10's low-latency transport can deadlock a
    session on them (see :func:`wait_peers`)."""
    prepare_runtime_env()
    import zenoh
    # a user's file (TLS certificates, user/password authentication, ...) is the base; the
    # run's own endpoints and settings go on top
    conf = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "true" if multicast else "false")
    if gossip is None:
        gossip = mode != "peer"
    if not gossip:
        conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("scouting/delay", "0")
    conf.insert_json5("listen/endpoints", json.dumps(list(listen or [])))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [])))
    try:
        conf.insert_json5("transport/shared_memory/enabled", "false")
    except Exception:  # pragma: no cover - builds without shm support
        pass
    # a hung peer (SIGSTOP, a cut link) is noticed when its lease runs out: 3 s, not 10
    conf.insert_json5("transport/link/tx/lease", "3000")
    if lowlatency:
        conf.insert_json5("transport/unicast/qos/enabled", "false")
        conf.insert_json5("transport/unicast/lowlatency", "true")
    for k, v in (extra or {}).items():
        conf.insert_json5(k, json.dumps(v))
    return conf


def open_session(**kw: Any):
    import zenoh
    return zenoh.open(zenoh_config(**kw))


def open_listening(host: str = "127.0.0.1", connect: list[str] | None = None, attempts: int = 5,
                   extra_listen: list[str] | None = None, **kw: Any):
    """A session listening on a port free right now, and its endpoint.  Retried: another program
    may take the port between the check and zenoh's bind."""
    last = None
    for _ in range(attempts):
        ep = f"tcp/{host}:{free_port(host)}"
        try:
            return open_session(listen=[ep] + list(extra_listen or []), connect=connect, **kw), ep
        except Exception as exc:   # zenoh.ZError: the port was taken meanwhile
            last = exc
    raise RuntimeError(f"cannot listen on {host}: {last}")


def wait_peers(session: Any, n: int, timeout: float, stop: threading.Event | None = None) -> int:
    """Wait until ``session`` has a transport to ``n`` peers (or ``timeout`` [s] passed, or
    ``stop`` is set); the number it has.

    With ``scouting/delay`` 0, a peer's open returns before its ``connect`` endpoints are
    connected: zenoh dials them in the background.  Declaring meanwhile races zenoh's own set-up
    of those transports, and zenoh 1.10.2 then deadlocks a session now and then, for good: the
    thread that holds the routing lock (our declaration, or zenoh handling a link-state message)
    sends on a low-latency link and waits, inside ``block_on``, for the tokio runtime, whose
    threads are all blocked on that routing lock (a new transport, incoming declarations).  Seen
    in gdb on a worker that never announced itself.  Declare only once the configured links are
    up."""
    import time
    deadline = time.monotonic() + timeout
    have = 0
    while True:
        try:
            have = len(set(session.info.peers_zid()))
        except Exception:   # pragma: no cover - a closing session
            return have
        if have >= n or time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            return have
        threading.Event().wait(0.001)


def publisher(session: Any, key: str):
    import zenoh
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE, express=True)


def poll_tokens(session: Any, key: str, timeout: float = 0.5) -> set[str]:
    """The keys of the liveliness tokens alive under ``key`` now (a query; a fallback for a
    liveliness subscriber that missed a declaration)."""
    out = set()
    try:
        for reply in session.liveliness().get(key, timeout=timeout):
            if reply.ok is not None:
                out.add(str(reply.ok.key_expr))
    except Exception:
        pass
    return out
