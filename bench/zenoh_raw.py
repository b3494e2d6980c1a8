"""Bare zenoh-python ping-pong between two processes (no dataflow code).

What it measures: the round trip of one small sample, process A (pinger, listens) ->
process B (echo, connects) -> A, peer to peer over tcp/127.0.0.1, reliable, congestion
control BLOCK, multicast scouting off, scouting/delay 0, shared memory off.
Both sides run in processes started with multiprocessing "spawn"; the parent never opens
a zenoh session, so it can be imported from bench/inprocess.py safely.

    python bench/zenoh_raw.py              # all variants side by side, 3 interleaved repeats
    python bench/zenoh_raw.py --quick      # baseline only
    python bench/zenoh_raw.py --n 3000 --repeats 5 --only base,lowlatency
    python bench/zenoh_raw.py --pin split  # controlled: every variant pinned cpu0/cpu1
    python bench/zenoh_raw.py --list       # variant names

Unpinned results are bimodal on a 2-core VM: about 45 us when the scheduler keeps both
processes on one core, 180-230 us (default config) when they sit on different cores. Read
docs/transport.md for the measured table and the caveats of the lowlatency transport.

Last line of stdout is one JSON object: {"raw_zenoh_roundtrip_us": median, "p90": .., "n": ..}
(the baseline variant). Library use: ``run_raw_roundtrip(n=2000, warmup=200) -> dict``.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import socket
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field, replace

# NOTE: zenoh is imported lazily inside the child processes only, after CPU pinning and
# after ZENOH_RUNTIME is set (both must happen before zenoh starts its tokio threads).

KIND_DATA = 0
KIND_STOP = 1
PING_TIMEOUT_S = 2.0      # a single round trip longer than this is a failure
CHILD_TIMEOUT_S = 60.0    # whole variant (spawn + handshake + rounds) must finish in this


@dataclass(frozen=True)
class Variant:
    name: str
    echo_put: str = "publisher"       # "publisher" (declared Publisher.put) | "session" (Session.put)
    express: bool = False             # express=True on publishers / puts (skip batching wait)
    handler: str = "callback"         # "callback": both sides driven from zenoh callbacks (plain
    #                                     Python function = handlers.Callback(f, indirect=True):
    #                                     zenoh-python runs it on its own Python thread)
    #                                   | "direct": handlers.Callback(f, indirect=False), runs on
    #                                     the zenoh network thread itself (one hop less)
    #                                   | "fifo": FifoChannel + recv() loop in the main thread
    pin: str = "none"                 # "none" | "same" (both on cpu 0) | "split" (cpu 0 / cpu 1)
    payload: int = 64                 # bytes
    config: dict = field(default_factory=dict)   # extra json5 key -> json value
    env: dict = field(default_factory=dict)      # extra env for the children (ZENOH_RUNTIME)


LOWLAT = {"transport/unicast/lowlatency": True, "transport/unicast/qos/enabled": False}
NOQOS = {"transport/unicast/qos/enabled": False}
NOBATCH = {"transport/link/tx/queue/batching/enabled": False}
RT_HANDOVER = ("(rx: (handover: app), acc: (handover: app), tx: (handover: app), "
               "net: (handover: app), app: (worker_threads: 2))")
RT_ONE = ("(app: (worker_threads: 1), rx: (worker_threads: 1), tx: (worker_threads: 1), "
          "acc: (worker_threads: 1), net: (worker_threads: 1))")

BASE = Variant("base")      # publisher.put, plain-function callbacks, 64 B, default transport
# Lowest-latency combination found (see docs/transport.md for its caveats).
RECOMMENDED = Variant("lowlat+handover", config=LOWLAT, env={"ZENOH_RUNTIME": RT_HANDOVER})
VARIANTS: list[Variant] = [
    BASE,
    Variant("session_put", echo_put="session"),              # (a) Session.put vs Publisher.put
    Variant("express", express=True),                        # (b) express=True
    Variant("fifo_recv", handler="fifo"),                    # (c) FifoChannel + recv()
    Variant("direct_callback", handler="direct"),            # (c') Callback(indirect=False)
    Variant("pin_same_core", pin="same"),                    # (d) both on cpu 0
    Variant("pin_split_cores", pin="split"),                 # (d') cpu 0 / cpu 1
    Variant("payload_1KiB", payload=1024),                   # (e) 1 KiB vs 64 B
    Variant("lowlatency", config=LOWLAT),                    # config keys, one at a time
    Variant("qos_off", config=NOQOS),
    Variant("batching_off", config=NOBATCH),
    Variant("rt_handover", env={"ZENOH_RUNTIME": RT_HANDOVER}),
    Variant("rt_one_thread_each", env={"ZENOH_RUNTIME": RT_ONE}),
    Variant("lowlat+express", express=True, config=LOWLAT),  # combinations
    RECOMMENDED,
    replace(RECOMMENDED, name="lowlat+handover+express", express=True),
    replace(RECOMMENDED, name="lowlat+handover+fifo", handler="fifo"),
    replace(RECOMMENDED, name="lowlat+handover+direct", handler="direct"),
    replace(RECOMMENDED, name="lowlat+handover+1KiB", payload=1024),
    replace(RECOMMENDED, name="lowlat+handover+pin_same", pin="same"),
    replace(RECOMMENDED, name="lowlat+handover+pin_split", pin="split"),
]


# ----------------------------------------------------------------------------- helpers
def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind 0, read, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_config(listen=(), connect=(), extra: dict | None = None, mode: str = "peer"):
    """zenoh.Config: peer, explicit endpoints, no multicast, scouting delay 0, no shm."""
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/delay", "0")
    c.insert_json5("transport/shared_memory/enabled", "false")
    for k, v in (extra or {}).items():
        c.insert_json5(k, json.dumps(v))
    return c


def _prepare_child(v: Variant, role: str) -> None:
    """Pin and set env BEFORE zenoh is imported (threads inherit the calling thread's mask)."""
    for k, val in v.env.items():
        os.environ[k] = val
    if v.pin != "none" and hasattr(os, "sched_setaffinity"):
        ncpu = len(os.sched_getaffinity(0))
        cpu = 0 if (v.pin == "same" or role == "pinger" or ncpu < 2) else 1
        os.sched_setaffinity(0, {cpu})


def _encode(kind: int, seq: int, size: int) -> bytes:
    head = bytes([kind]) + seq.to_bytes(8, "little")
    return head + b"\0" * max(0, size - len(head))


def _seq_of(zbytes) -> int:
    b = zbytes.to_bytes()
    return int.from_bytes(b[1:9], "little")


def _wrap(zenoh, fn, handler: str):
    """Plain function (zenoh-python wraps it as Callback(fn, indirect=True)) or direct."""
    if handler == "direct":
        return zenoh.handlers.Callback(fn, indirect=False)
    return fn


def _keys(run: str) -> tuple[str, str]:
    return f"bench/{run}/ping", f"bench/{run}/pong"


# ----------------------------------------------------------------------------- echo side
def _echo_main(vd: dict, port: int, run: str, q) -> None:
    v = Variant(**vd)
    _prepare_child(v, "echo")
    import threading

    import zenoh

    ping_key, pong_key = _keys(run)
    BLOCK = zenoh.CongestionControl.BLOCK
    deadline = time.monotonic() + CHILD_TIMEOUT_S
    with zenoh.open(make_config(connect=[f"tcp/127.0.0.1:{port}"], extra=v.config)) as s:
        pub = s.declare_publisher(pong_key, congestion_control=BLOCK, express=v.express,
                                  reliability=zenoh.Reliability.RELIABLE)
        if v.echo_put == "publisher":
            def send(payload):
                pub.put(payload)
        else:
            def send(payload):
                s.put(pong_key, payload, congestion_control=BLOCK, express=v.express)

        if v.handler in ("callback", "direct"):
            stop = threading.Event()
            errors: list[BaseException] = []

            def on_ping(sample):
                try:
                    send(sample.payload)               # echo the ZBytes as is (no copy to bytes)
                    if sample.payload.to_bytes()[0] == KIND_STOP:
                        stop.set()
                except BaseException as e:             # never let zenoh swallow it silently
                    errors.append(e)
                    stop.set()

            sub = s.declare_subscriber(ping_key, _wrap(zenoh, on_ping, v.handler))
            stop.wait(max(0.0, deadline - time.monotonic()))
            sub.undeclare()
            if errors:
                raise errors[0]
        else:
            sub = s.declare_subscriber(ping_key, zenoh.handlers.FifoChannel(1024))
            for _ in range(10_000_000):                # bounded; parent kills us on timeout
                sample = sub.recv()
                send(sample.payload)
                if sample.payload.to_bytes()[0] == KIND_STOP:
                    break
                if time.monotonic() > deadline:
                    break
            sub.undeclare()


# ----------------------------------------------------------------------------- pinger side
def _pinger_main(vd: dict, port: int, run: str, n: int, warmup: int, q) -> None:
    v = Variant(**vd)
    _prepare_child(v, "pinger")
    import threading

    import zenoh

    ping_key, pong_key = _keys(run)
    BLOCK = zenoh.CongestionControl.BLOCK
    total = warmup + n
    rtts = [0] * total
    with zenoh.open(make_config(listen=[f"tcp/127.0.0.1:{port}"], extra=v.config)) as s:
        pub = s.declare_publisher(ping_key, congestion_control=BLOCK, express=v.express,
                                  reliability=zenoh.Reliability.RELIABLE)
        payloads = [_encode(KIND_DATA, i, v.payload) for i in range(total)]
        hello = [_encode(KIND_DATA, (1 << 62) + i, v.payload) for i in range(400)]
        stop_msg = _encode(KIND_STOP, 0, v.payload)
        perf = time.perf_counter_ns
        state = {"i": -1, "t0": 0, "hello_seen": False}
        done = threading.Event()
        got = threading.Event()
        errors: list[BaseException] = []

        if v.handler in ("callback", "direct"):
            def on_pong(sample):
                try:
                    t1 = perf()
                    i = state["i"]
                    seq = _seq_of(sample.payload)
                    if i < 0:                               # handshake phase
                        if seq >= (1 << 62):
                            state["hello_seen"] = True
                            got.set()
                        return
                    if seq != i:                             # stale handshake echo
                        return
                    rtts[i] = t1 - state["t0"]
                    i += 1
                    if i >= total:
                        done.set()
                        return
                    state["i"] = i
                    state["t0"] = perf()
                    pub.put(payloads[i])                     # next ping from inside the callback
                except BaseException as e:
                    errors.append(e)
                    done.set()

            sub = s.declare_subscriber(pong_key, _wrap(zenoh, on_pong, v.handler))
        else:
            sub = s.declare_subscriber(pong_key, zenoh.handlers.FifoChannel(1024))

        q.put(("listening", os.getpid()))

        # handshake: ping until one echo comes back (subscriber declarations need to travel)
        ok = False
        t_hs = time.monotonic()
        for k in range(len(hello)):
            pub.put(hello[k])
            if v.handler != "fifo":
                if got.wait(0.05):
                    ok = True
                    break
            else:
                t_end = time.monotonic() + 0.05
                while time.monotonic() < t_end:
                    smp = sub.try_recv()
                    if smp is not None and _seq_of(smp.payload) >= (1 << 62):
                        ok = True
                        break
                    time.sleep(0.0005)
                if ok:
                    break
        if not ok:
            raise RuntimeError("handshake failed: no echo within %d pings" % len(hello))
        handshake_ms = (time.monotonic() - t_hs) * 1e3
        time.sleep(0.05)                                    # let late hello echoes land
        if v.handler == "fifo":
            for _ in range(10_000):
                if sub.try_recv() is None:
                    break

        t_start = time.perf_counter()
        if v.handler != "fifo":
            state["t0"] = perf()
            state["i"] = 0
            pub.put(payloads[0])
            if not done.wait(PING_TIMEOUT_S + total * 0.01):
                raise RuntimeError(f"callback ping-pong stalled at i={state['i']}")
            if errors:
                raise errors[0]
        else:
            for i in range(total):
                t0 = perf()
                pub.put(payloads[i])
                while True:                                 # skip any stale handshake echo
                    smp = sub.recv()
                    t1 = perf()
                    if _seq_of(smp.payload) == i:
                        break
                rtts[i] = t1 - t0
        wall = time.perf_counter() - t_start
        pub.put(stop_msg)
        time.sleep(0.02)
        sub.undeclare()
    q.put(("result", {"rtts_ns": rtts[warmup:], "wall_s": wall, "handshake_ms": handshake_ms}))


# ----------------------------------------------------------------------------- parent
def _stats_us(rtts_ns: list[int]) -> dict:
    xs = sorted(r / 1000.0 for r in rtts_ns)
    n = len(xs)

    def pct(p):
        return xs[min(n - 1, int(p * n))]

    return {"median": statistics.median(xs), "p10": pct(0.10), "p90": pct(0.90),
            "p99": pct(0.99), "min": xs[0], "max": xs[-1], "n": n}


def run_variant(v: Variant, n: int = 2000, warmup: int = 200) -> dict:
    """Run one variant in two fresh spawned processes; returns stats in microseconds."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    port = free_port()
    run = "r%d_%d" % (os.getpid(), time.monotonic_ns() % 10**9)
    vd = asdict(v)
    pinger = ctx.Process(target=_pinger_main, args=(vd, port, run, n, warmup, q), daemon=True)
    echo = ctx.Process(target=_echo_main, args=(vd, port, run, q), daemon=True)
    procs = [pinger]
    try:
        pinger.start()
        deadline = time.monotonic() + CHILD_TIMEOUT_S
        msg = q.get(timeout=CHILD_TIMEOUT_S)
        if msg[0] != "listening":
            raise RuntimeError(f"unexpected message {msg!r}")
        echo.start()
        procs.append(echo)
        res = None
        while res is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"variant {v.name} timed out")
            try:
                tag, payload = q.get(timeout=min(left, 1.0))
            except Exception:  # queue.Empty
                if not pinger.is_alive():
                    raise RuntimeError(f"pinger died (exit {pinger.exitcode}) in {v.name}")
                continue
            if tag == "result":
                res = payload
        for p in procs:
            p.join(timeout=5)
        st = _stats_us(res["rtts_ns"])
        st["wall_s"] = res["wall_s"]
        st["handshake_ms"] = res["handshake_ms"]
        st["exit"] = [p.exitcode for p in procs]
        return st
    finally:
        for p in procs:                     # only the PIDs we started
            if p.is_alive():
                p.kill()
                p.join(timeout=5)


def run_raw_roundtrip(n: int = 2000, warmup: int = 200, variant: Variant | None = None) -> dict:
    """Baseline raw zenoh round trip (or the given variant, e.g. RECOMMENDED), as the dict
    main() prints last: {"raw_zenoh_roundtrip_us": median, "p90": .., "p99": .., "n": ..}.
    Takes about 1 s for n=2000 (two spawned processes)."""
    st = run_variant(variant or BASE, n=n, warmup=warmup)
    return {"raw_zenoh_roundtrip_us": round(st["median"], 1), "p90": round(st["p90"], 1),
            "p99": round(st["p99"], 1), "n": st["n"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="timed round trips per run")
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats of each variant")
    ap.add_argument("--only", default="", help="comma-separated variant names")
    ap.add_argument("--quick", action="store_true", help="baseline only, 1 repeat")
    ap.add_argument("--list", action="store_true", help="list variant names and exit")
    ap.add_argument("--pin", choices=["none", "same", "split"], default=None,
                    help="force this CPU pinning on every variant (a controlled comparison: "
                         "unpinned results are bimodal, fast when the scheduler happens to put "
                         "both processes on one core)")
    args = ap.parse_args(argv)

    if args.list:
        for v in VARIANTS:
            print(v.name)
        return 0
    variants = VARIANTS
    if args.quick:
        variants, args.repeats = [BASE], 1
    elif args.only:
        names = set(args.only.split(","))
        variants = [v for v in VARIANTS if v.name in names]
        unknown = names - {v.name for v in variants}
        if unknown:
            ap.error(f"unknown variant(s): {sorted(unknown)}; known: {[v.name for v in VARIANTS]}")

    if args.pin is not None:
        variants = [replace(v, pin=args.pin) for v in variants
                    if v.pin == "none" or v.pin == args.pin]
        variants = list({v.name: v for v in variants}.values())
    per: dict[str, list[dict]] = {v.name: [] for v in variants}
    load0 = _load()
    for r in range(args.repeats):                 # interleave so drift hits all variants alike
        for v in variants:
            try:
                per[v.name].append(run_variant(v, n=args.n, warmup=args.warmup))
            except Exception as e:                # report, keep going
                print(f"# {v.name} repeat {r}: FAILED {type(e).__name__}: {e}", file=sys.stderr)

    print(f"zenoh {_zenoh_version()}  cpus={os.cpu_count()}  n={args.n} warmup={args.warmup} "
          f"repeats={args.repeats}  pin={args.pin or 'per variant'}  "
          f"loadavg(1m) before={load0} after={_load()}")
    print("(round trip in microseconds; median over runs of each run's median / p10 / p90 / p99;"
          " noisy when other processes use the cores: compare variants within one run)")
    print(f"{'variant':26s} {'median':>8s} {'p10':>8s} {'p90':>8s} {'p99':>8s}  runs(medians)")
    summary = {}
    for v in variants:
        rs = per[v.name]
        if not rs:
            print(f"{v.name:26s} FAILED")
            continue
        med = statistics.median(r["median"] for r in rs)
        p10 = statistics.median(r["p10"] for r in rs)
        p90 = statistics.median(r["p90"] for r in rs)
        p99 = statistics.median(r["p99"] for r in rs)
        summary[v.name] = {"median": med, "p90": p90, "p99": p99, "n": sum(r["n"] for r in rs)}
        runs = " ".join(f"{r['median']:.0f}" for r in rs)
        print(f"{v.name:26s} {med:8.1f} {p10:8.1f} {p90:8.1f} {p99:8.1f}  [{runs}]")
    base = summary.get(BASE.name) or next(iter(summary.values()), None)
    if base is None:
        print(json.dumps({"raw_zenoh_roundtrip_us": None, "p90": None, "n": 0}))
        return 1
    out = {"raw_zenoh_roundtrip_us": round(base["median"], 1), "p90": round(base["p90"], 1),
           "n": base["n"]}
    if len(summary) > 1:
        out["variants_us"] = {k: round(s["median"], 1) for k, s in summary.items()}
    print(json.dumps(out))
    return 0


def _load() -> str:
    try:
        return "%.2f" % os.getloadavg()[0]
    except OSError:
        return "?"


def _zenoh_version() -> str:
    try:
        from importlib.metadata import version
        return version("eclipse-zenoh")
    except Exception:
        return "?"


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
