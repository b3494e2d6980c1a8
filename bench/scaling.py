"""How cost grows (issue 15): a tick's wall time against the size of a graph, in one process and
in many, and the peak memory of the worker processes.

    python bench/scaling.py            # the whole grid (~10-15 min on 2 shared cores)
    python bench/scaling.py --quick    # a short version (< 1 min)

The graphs are generated into a scratch folder from the trivial components of
bench/scaling_kit.py (a source with K outputs; a relay with K inputs and K outputs whose step
returns a dict built once):

- ``chain``: c0 -> c1 -> ... -> c(n-1), every output of one read by the next;
- ``fan``: c0 -> each of c1..c(n-1) (one source, n-1 sinks reading every output of c0);

of n = 1, 10, 50, 200 components, K = 1, 10, 50 topics a component, run ``--processes single``
("single") or in P = 1, 2, 4, 8 worker processes (placement groups, ``process:``): a chain in P
contiguous blocks, a fan's sinks dealt round-robin to the P groups (the source in the first).
Each runs as ``python -m dataflow run G --no-record`` in sim mode for a number of ticks chosen
(from the runs before it) so it takes about ``--target`` s of wall time; the end line
(``run ID completed: N ticks, S s simulated in W s ...``, bench/measures.py) gives W / N, the
wall time of a tick.  While it runs, the peak RSS (/proc/PID/status VmHWM, and VmPeak, the
virtual peak) of each worker process is polled.

Derived, in the same run:

(a) ``overhead_x``: the slope of tick cost against n (--processes single, K = 1, least squares,
    one slope for both shapes, an intercept each), over a no-op Python method call timed with
    ``timeit`` in this process at the start (target <= 30); ``overhead_x_paired``: the same slope
    of each run's tick cost in no-op calls timed just before and after that run (the grid takes
    10-15 minutes, and a reference timed once at its start drifts with the machine).
(b) ``cross_sample_x``: the slope of tick cost against the samples a tick that cross processes
    (a sample put once and received by each other process that reads it counts once per
    receiving process), one slope over every multi-process run with an intercept per graph
    (shape, n, K), over a bare zenoh-python put and receive of the same bytes between two
    spawned processes (a stream, reliable, congestion control BLOCK, express, the runtime's
    transport settings, loopback, explicit endpoints, multicast scouting off; target <= 1.5).
(c) linearity: per series (shape, processes, K) a line through every n, its slope, the largest
    relative residual, and the n = 200 point over the line through the smaller n (> 1.2: a knee).
(d) ``worker_rss_mb``: the peak RSS of the SIL workers (graphs/sil.yaml, worker processes,
    recording), and of one worker holding 200 trivial components; per component (the slope of
    one worker's peak RSS against n, K = 1); targets <= 120 MB a SIL worker, <= 1 MB a trivial
    component.  bench/scaling_memory.py says where a worker's memory goes (phase by phase).

Prints a table, writes a figure (``--figure``, default bench/scaling.png) and ends with one JSON
line of every key (the runs under ``cases``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import timeit

BENCH = pathlib.Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(BENCH))
sys.path.insert(0, str(ROOT))

import measures as M  # noqa: E402  (bench/measures.py: the end line)

SHAPES = ("chain", "fan")
SIZES = (1, 10, 50, 200)
PROCS = (0, 1, 2, 4, 8)          # 0: --processes single
TOPICS = (1, 10, 50)
TIMEOUT_S = 300.0                # one run, however slow
KNEE = 1.2                       # the n = 200 point this far over the smaller n's line: a knee
TARGETS = {"overhead_x": 30.0, "cross_sample_x": 1.5, "sil_worker_rss_mb": 120.0,
           "trivial_component_rss_mb": 1.0}


# ---------------------------------------------------------------- the graphs

@dataclasses.dataclass(frozen=True)
class Case:
    shape: str
    n: int
    procs: int       # 0: --processes single, else worker processes
    k: int
    pin: bool = False   # the run and every process of it on CPU 0 (no parallelism: cost, not latency)

    @property
    def mode(self) -> str:
        return ("single" if self.procs == 0 else f"{self.procs}p") + ("-cpu0" if self.pin else "")

    @property
    def name(self) -> str:
        return f"{self.shape}-n{self.n}-{self.mode}-k{self.k}"

    @property
    def series(self) -> tuple:         # what varies along a line of (c)
        return (self.shape, self.procs, self.k, self.pin)

    @property
    def graph_id(self) -> tuple:       # the same graph, placed differently: (b)'s intercepts
        return (self.shape, self.n, self.k, self.pin)

    def group(self, i: int) -> int:
        p = max(1, self.procs)
        if self.shape == "chain":
            return i * p // self.n
        return 0 if i == 0 else (i - 1) % p

    def source_of(self, i: int) -> int:
        return i - 1 if self.shape == "chain" else 0

    @property
    def cross(self) -> int:
        """Samples a tick received by another process than their producer's (one per topic and
        receiving process: a worker subscribes once to a topic, whatever reads it there)."""
        if self.procs <= 1:
            return 0
        pairs = {(self.source_of(i), self.group(i)) for i in range(1, self.n)
                 if self.group(i) != self.group(self.source_of(i))}
        return self.k * len(pairs)

    @property
    def port_samples(self) -> int:
        """Samples a tick published (every output of every component)."""
        return self.n * self.k

    def graph(self, ticks: int) -> str:
        lines = [f"name: scaling-{self.name}",
                 f"clock: {{period: 1ms, duration: {ticks}ms, mode: sim}}",
                 "record: false", "components:"]
        for i in range(self.n):
            where = f"process: g{self.group(i)}"
            if i == 0:
                lines.append(f"  c0: {{type: bench.scaling_kit:Source{self.k}, {where}}}")
                continue
            src = f"c{self.source_of(i)}"
            ins = ", ".join(f"i{j}: {src}/o{j}" for j in range(self.k))
            lines.append(f"  c{i}: {{type: bench.scaling_kit:Relay{self.k}, {where}, inputs: {{{ins}}}}}")
        return "\n".join(lines) + "\n"


def grid(quick: bool) -> list[Case]:
    """The cases in the order they run: K, shape, processes, then n growing (so each run is
    sized from the one before it in its series); then (b)'s series on one CPU: n = 10 and 50 in
    1, 2, 4, 8 workers."""
    if quick:
        plan = [((1,), (0, 1, 2), SIZES[:3]), ((10,), (0,), SIZES[:3])]
        pinned = ((10,), (1, 2), (10,))
    else:
        plan = [(TOPICS, PROCS, SIZES)]
        pinned = (TOPICS, PROCS[1:], (10, 50))
    out = []
    for topics, procs, sizes in plan:
        for k in topics:
            for shape in SHAPES:
                for p in procs:
                    for n in sizes:
                        if p <= n and (p <= 1 or n > 1):
                            out.append(Case(shape, n, p, k))
    topics, procs, sizes = pinned
    for k in topics:
        for shape in SHAPES:
            for n in sizes:
                for p in procs:
                    out.append(Case(shape, n, p, k, pin=True))
    return out


# ---------------------------------------------------------------- running one graph, watching its workers

def _status(pid: int) -> dict[str, int]:
    """VmHWM and VmPeak [kB] of a process, and now its Pss (resident pages, a page shared by n
    processes counted 1/n) and Uss (its private pages) [kB]; empty once it is gone."""
    out = {}
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(("VmHWM:", "VmPeak:")):
                    out[line.split(":")[0]] = int(line.split()[1])
        with open(f"/proc/{pid}/smaps_rollup") as f:
            uss = 0
            for line in f:
                if line.startswith("Pss:"):
                    out["Pss"] = int(line.split()[1])
                elif line.startswith(("Private_Clean:", "Private_Dirty:")):
                    uss += int(line.split()[1])
            out["Uss"] = uss
    except OSError:
        pass
    return out


def _children(pid: int) -> list[int]:
    kids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(d))
        except (OSError, ValueError, IndexError):
            pass
    return kids


def _process_name(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline") as f:
            argv = f.read().split("\0")
        return argv[argv.index("--process") + 1]
    except (OSError, ValueError, IndexError):
        return str(pid)


@dataclasses.dataclass
class Ran:
    ticks: int
    wall_s: float
    processes: int
    rss_mb: dict          # process name -> peak RSS [MB] ("run": the run's own process)
    vmpeak_mb: dict
    pss_mb: dict = dataclasses.field(default_factory=dict)   # peak proportional set size [MB]
    uss_mb: dict = dataclasses.field(default_factory=dict)   # peak private (unique) set size [MB]


def run_graph(args: list[str], workers: int, timeout: float = TIMEOUT_S, pin: bool = False) -> Ran:
    """``python -m dataflow run ARGS`` in this tree; polls the peak RSS of the run's process and
    of its ``workers`` worker processes (children) while it runs.  ``pin``: the run's process on
    CPU 0, and so its workers (they inherit it).  BenchError unless it exits 0."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen([sys.executable, "-m", "dataflow", "run", *map(str, args)], cwd=ROOT, env=env,
                             stdout=out, stderr=err, text=True,
                             preexec_fn=(lambda: os.sched_setaffinity(0, {0})) if pin else None)
        peak: dict[int, dict] = {}
        kids: list[int] = []
        names: dict[int, str] = {p.pid: "run"}
        deadline = time.monotonic() + timeout
        last_scan = 0.0
        try:
            while p.poll() is None:
                now = time.monotonic()
                if now > deadline:
                    raise M.BenchError(f"`dataflow run {' '.join(map(str, args))}` timed out after {timeout:g} s")
                if len(kids) < workers and now - last_scan > 0.2:   # until every worker is seen
                    last_scan = now
                    kids = sorted(set(kids) | set(_children(p.pid)))
                    for pid in kids:
                        if pid not in names and _process_name(pid) != str(pid):   # once it is exec'd
                            names[pid] = _process_name(pid)
                for pid in [p.pid, *kids]:
                    st = _status(pid)
                    if st:
                        old = peak.setdefault(pid, {})
                        for key, v in st.items():
                            old[key] = max(old.get(key, 0), v)
                time.sleep(0.1)
        finally:
            if p.poll() is None:      # only the run we started, by its pid: it ends its workers
                p.terminate()
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if p.returncode != 0:
        lines = [ln for ln in (stderr or stdout).splitlines() if ln.strip()]
        raise M.BenchError(f"`dataflow run {' '.join(map(str, args))}` exited {p.returncode}: "
                           f"{lines[-1] if lines else '(no output)'}")
    e = M.end_line(stdout)
    rss = {names.get(pid, str(pid)): v.get("VmHWM", 0) / 1024 for pid, v in peak.items()}
    vm = {names.get(pid, str(pid)): v.get("VmPeak", 0) / 1024 for pid, v in peak.items()}
    pss = {names.get(pid, str(pid)): v.get("Pss", 0) / 1024 for pid, v in peak.items()}
    uss = {names.get(pid, str(pid)): v.get("Uss", 0) / 1024 for pid, v in peak.items()}
    return Ran(e.ticks, e.wall_s, e.processes, rss, vm, pss, uss)


@dataclasses.dataclass
class Result:
    case: Case
    ticks: int
    wall_s: float
    us_per_tick: float
    worker_rss_mb: float      # the largest worker's peak RSS (single: the run's process)
    worker_vmpeak_mb: float
    rss_mb: dict
    noop_ns: float = 0.0      # a no-op call timed beside this run (single-process cases; 0: not timed)

    def row(self) -> dict:
        c = self.case
        return {"shape": c.shape, "n": c.n, "processes": c.mode, "topics": c.k, "cross": c.cross,
                "ticks": self.ticks, "wall_s": self.wall_s, "us_per_tick": round(self.us_per_tick, 3),
                "worker_rss_mb": round(self.worker_rss_mb, 1), "worker_vmpeak_mb": round(self.worker_vmpeak_mb, 1),
                "noop_ns": round(self.noop_ns, 2)}


def run_case(case: Case, ticks: int, scratch: pathlib.Path) -> Result:
    """One run of the case; a single-process one between two timings of the no-op call (the
    reference of (a), paired with the run it divides rather than timed once at the start)."""
    g = scratch / f"{case.name}.yaml"
    g.write_text(case.graph(ticks))
    extra = ["--processes", "single"] if case.procs == 0 else []
    before = noop_call_ns(repeats=3, number=200_000)["median"] if case.procs == 0 else 0.0
    r = run_graph([g, "--no-record", *extra], workers=case.procs, pin=case.pin)
    noop = (before + noop_call_ns(repeats=3, number=200_000)["median"]) / 2 if case.procs == 0 else 0.0
    if r.ticks != ticks:
        raise M.BenchError(f"{case.name}: {r.ticks} of {ticks} ticks")
    if case.procs == 0:
        rss, vm = r.rss_mb.get("run", 0.0), r.vmpeak_mb.get("run", 0.0)
    else:
        ws = {k: v for k, v in r.rss_mb.items() if k != "run"}
        if len(ws) != case.procs:
            raise M.BenchError(f"{case.name}: saw {len(ws)} of {case.procs} worker processes")
        rss = max(ws.values())
        vm = max(v for k, v in r.vmpeak_mb.items() if k != "run")
    return Result(case, r.ticks, r.wall_s, r.wall_s / r.ticks * 1e6, rss, vm, r.rss_mb, noop)


class Sizer:
    """How many ticks a case needs to run ``target`` s: from the run before it in its series,
    scaled by the samples a tick, else from any run of the same graph, else a guess."""

    def __init__(self, target: float, min_ticks: int, max_ticks: int):
        self.target, self.min, self.max = target, min_ticks, max_ticks
        self.seen: dict[Case, float] = {}    # case -> us a tick
        self.reruns: list[str] = []

    def guess_us(self, c: Case) -> float:
        same = [(d, us) for d, us in self.seen.items() if d.series == c.series]
        if same:
            d, us = max(same, key=lambda x: x[0].n)
            return us * (c.n + 1) / (d.n + 1)
        graph = [us for d, us in self.seen.items() if d.graph_id == c.graph_id]
        if graph:
            return max(graph) * (1.5 if c.procs > 1 else 1.0)
        return 4.0 + 2.0 * c.n * c.k + 10.0 * c.cross

    def ticks(self, c: Case, us: float | None = None) -> int:
        us = self.guess_us(c) if us is None else us
        return int(min(self.max, max(self.min, round(self.target / (us * 1e-6), -1))))

    def run(self, c: Case, scratch: pathlib.Path) -> Result:
        """The case, run again when its guess was far off (too short a run), and once more when
        it took over 1.6x what the run before it in its series predicts (another process took
        the cores meanwhile, or a knee): the faster of the two."""
        # (a one-component run is mostly the fixed cost of a tick: no base for a prediction)
        guess = self.guess_us(c) if any(d.series == c.series and d.n >= 10 for d in self.seen) else None
        ticks = self.ticks(c)
        r = run_case(c, ticks, scratch)
        if r.wall_s < 0.4 * self.target and ticks < self.max:
            us = max(r.us_per_tick, self.target * 1e6 / self.max)
            r = run_case(c, self.ticks(c, us), scratch)
        if guess is not None and r.us_per_tick > 1.6 * guess:
            again = run_case(c, r.ticks, scratch)
            self.reruns.append(f"{c.name}: {r.us_per_tick:.1f} then {again.us_per_tick:.1f} us a tick "
                               f"(predicted {guess:.1f})")
            r = min(r, again, key=lambda x: x.us_per_tick)
        self.seen[c] = r.us_per_tick
        return r


# ---------------------------------------------------------------- the references

class _Noop:
    def noop(self):
        pass


def noop_call_ns(repeats: int = 7, number: int = 1_000_000) -> dict[str, float]:
    """A no-op Python method call (``obj.noop()``), timeit in this process: ns a call."""
    t = timeit.repeat("o.noop()", globals={"o": _Noop()}, repeat=repeats, number=number)
    per = [x / number * 1e9 for x in t]
    return {"median": statistics.median(per), "min": min(per)}


def _runtime_transport() -> tuple[dict, dict]:
    """The config keys and environment dataflow's sessions use on top of bench/zenoh_raw.py's
    bare config (dataflow/transport.py: the low-latency transport, no QoS, no gossip, a 3 s
    lease, zenoh's pools folded into one runtime); read from the tree, not re-typed."""
    from dataflow.transport import ZENOH_RUNTIME
    extra = {"transport/unicast/qos/enabled": False, "transport/unicast/lowlatency": True,
             "scouting/gossip/enabled": False, "transport/link/tx/lease": 3000}
    return extra, {"ZENOH_RUNTIME": ZENOH_RUNTIME}


def _pin(pin: bool) -> None:
    if pin:                       # before zenoh starts its threads: they inherit it
        os.sched_setaffinity(0, {0})


def _z_receiver(extra: dict, env: dict, key: str, marks: list[int], q, hello, timeout: float,
                pin: bool) -> None:
    _pin(pin)
    os.environ.update(env)
    import zenoh
    from zenoh_raw import free_port, make_config
    ep = f"tcp/127.0.0.1:{free_port()}"
    stamps: list[int] = []
    state = {"count": 0, "next": 0}
    ends = list(marks) + [-1]
    done = threading.Event()
    clock = time.perf_counter_ns

    def on_data(zs) -> None:
        zs.payload.to_bytes()                     # the bytes, as a worker takes them
        c = state["count"] = state["count"] + 1
        if c == ends[state["next"]]:
            stamps.append(clock())
            state["next"] += 1
            if state["next"] == len(marks):
                done.set()

    with zenoh.open(make_config(listen=[ep], extra=extra)) as s:
        sub = s.declare_subscriber(f"{key}/data", on_data)
        # declared after data's: a hello that arrives means the sender knew both declarations
        hsub = s.declare_subscriber(f"{key}/hello", lambda zs: hello.set())
        q.put(("listening", ep))
        done.wait(timeout)
        q.put(("stamps", stamps, state["count"]))
        hsub.undeclare()
        sub.undeclare()


def _z_sender(extra: dict, env: dict, key: str, ep: str, total: int, size: int, q, hello, finish,
              timeout: float, pin: bool) -> None:
    _pin(pin)
    os.environ.update(env)
    import zenoh
    from zenoh_raw import make_config
    BLOCK, RELIABLE = zenoh.CongestionControl.BLOCK, zenoh.Reliability.RELIABLE
    with zenoh.open(make_config(connect=[ep], extra=extra)) as s:
        t_end = time.monotonic() + 10
        while not list(s.info.peers_zid()) and time.monotonic() < t_end:   # declare once linked
            time.sleep(0.001)
        pub = s.declare_publisher(f"{key}/data", congestion_control=BLOCK, reliability=RELIABLE, express=True)
        hpub = s.declare_publisher(f"{key}/hello", congestion_control=BLOCK, reliability=RELIABLE, express=True)
        for _ in range(400):
            hpub.put(b"hello")
            if hello.wait(0.05):
                break
        else:
            q.put(("error", "no hello reached the receiver in 20 s"))
            return
        payload = bytes(size)
        put = pub.put
        t0 = time.perf_counter_ns()
        for _ in range(total):
            put(payload)
        q.put(("sent", (time.perf_counter_ns() - t0) / total))
        finish.wait(timeout)
        hpub.undeclare()
        pub.undeclare()


def zenoh_stream_us(size: int, n: int, windows: int, warmup: int, runtime_settings: bool = True,
                    pin: bool = False, timeout: float = 60.0) -> dict[str, float]:
    """One spawned process puts ``warmup + windows * n`` samples of ``size`` bytes on a declared
    publisher, another receives them in a callback (``payload.to_bytes()``): the receiver's time
    per sample over each window of n (the stream's steady rate), median over the windows, and the
    sender's put time per sample.  ``pin``: both processes on CPU 0 (put and receive then add up)."""
    extra, env = _runtime_transport() if runtime_settings else ({}, {})
    ctx = mp.get_context("spawn")
    q, hello, finish = ctx.Queue(), ctx.Event(), ctx.Event()
    key = f"bench/scaling/{os.getpid()}/{time.monotonic_ns() % 10**9}"
    marks = [warmup + i * n for i in range(windows + 1)]
    total = marks[-1]
    procs = []
    try:
        recv = ctx.Process(target=_z_receiver, args=(extra, env, key, marks, q, hello, timeout, pin),
                           daemon=True)
        recv.start()
        procs.append(recv)
        tag, ep = q.get(timeout=timeout)
        send = ctx.Process(target=_z_sender, args=(extra, env, key, ep, total, size, q, hello, finish, timeout,
                                                            pin),
                           daemon=True)
        send.start()
        procs.append(send)
        got: dict = {}
        t_end = time.monotonic() + timeout
        while "stamps" not in got:
            left = t_end - time.monotonic()
            if left <= 0:
                raise M.BenchError("the bare zenoh stream timed out")
            try:
                msg = q.get(timeout=min(1.0, left))
            except Exception:          # queue.Empty
                if not recv.is_alive():
                    raise M.BenchError(f"the bare zenoh receiver died (exit {recv.exitcode})") from None
                continue
            if msg[0] == "error":
                raise M.BenchError(f"bare zenoh stream: {msg[1]}")
            got[msg[0]] = msg[1:]
        stamps, count = got["stamps"]
        if len(stamps) != len(marks):
            raise M.BenchError(f"bare zenoh stream: {count} of {total} samples received")
        finish.set()
        if "sent" not in got:
            got["sent"] = (q.get(timeout=timeout)[1],)
        per = [(b - a) / n / 1e3 for a, b in zip(stamps, stamps[1:])]
        return {"us": statistics.median(per), "min_us": min(per), "max_us": max(per),
                "put_us": got["sent"][0] / 1e3}
    finally:
        finish.set()
        for p in procs:                # only the processes we started
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
                p.join(timeout=5)


def sample_bytes() -> int:
    """The bytes a worker puts for one sample of the kit's message (header + message; a tree
    without ``transport.HEADER``, whose links batch samples, gets the same 25-byte header)."""
    import struct
    from dataflow import transport
    from scaling_kit import Count
    header = getattr(transport, "HEADER", None)
    return (header.size if header is not None else struct.calcsize("<qqqB")) + len(Count(n=1)._raw)


# ---------------------------------------------------------------- fits

def lstsq(cols: list[list[float]], y: list[float]):
    import numpy as np
    a = np.array(cols, dtype=float).T
    coef, *_ = np.linalg.lstsq(a, np.array(y, dtype=float), rcond=None)
    return coef, a @ coef


def common_slope(points: list[tuple[object, float, float]]) -> tuple[float, dict, list[float]]:
    """One slope over (group, x, y) points with an intercept per group: (slope, intercepts,
    fitted values)."""
    groups = sorted({g for g, _, _ in points}, key=str)
    cols = [[x for _, x, _ in points]] + [[1.0 if g == h else 0.0 for h, _, _ in points] for g in groups]
    coef, fit = lstsq(cols, [y for _, _, y in points])
    return float(coef[0]), dict(zip(groups, map(float, coef[1:]))), list(map(float, fit))


def line(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line."""
    coef, _ = lstsq([list(xs), [1.0] * len(xs)], ys)
    return float(coef[0]), float(coef[1])


def linearity(results: list[Result]) -> list[dict]:
    """(c): per series (shape, processes, K) with three sizes or more."""
    out = []
    by: dict[tuple, list[Result]] = {}
    for r in results:
        by.setdefault(r.case.series, []).append(r)
    for (shape, procs, k, _), rs in sorted(by.items(), key=lambda x: (x[0][2], x[0][0], x[0][1])):
        rs = sorted(rs, key=lambda r: r.case.n)
        if len(rs) < 3 or rs[0].case.pin:
            continue
        xs, ys = [r.case.n for r in rs], [r.us_per_tick for r in rs]
        b, a = line(xs, ys)
        resid = max(abs(y - (a + b * x)) / y for x, y in zip(xs, ys))         # of the measured value
        resid10 = max(abs(y - (a + b * x)) / y for x, y in zip(xs, ys) if x >= 10)
        small = [(x, y) for x, y in zip(xs, ys) if x < xs[-1]]
        bs, as_ = line([x for x, _ in small], [y for _, y in small])
        over = ys[-1] / (as_ + bs * xs[-1]) if as_ + bs * xs[-1] > 0 else float("inf")
        out.append({"shape": shape, "processes": rs[0].case.mode, "topics": k, "n_max": xs[-1],
                    "slope_us_per_component": round(b, 3), "max_rel_residual": round(resid, 3),
                    "max_rel_residual_n10": round(resid10, 3),
                    "last_over_small_line": round(over, 3), "knee": over > KNEE})
    return out


# ---------------------------------------------------------------- the SIL workers

def sil_workers(scratch: pathlib.Path, duration_s: float) -> dict:
    """graphs/sil.yaml in its worker processes (as `dataflow run graphs/sil.yaml` runs it,
    recording), and without the recorder: each worker's peak RSS [MB]."""
    out = {}
    for label, rec in (("record", ["--record", scratch / "sil.mcap"]), ("norecord", ["--no-record"])):
        r = run_graph(["graphs/sil.yaml", "--duration", f"{duration_s:g}s", *rec], workers=2)
        out[label] = {k: round(v, 1) for k, v in sorted(r.rss_mb.items())}
        out[label + "_vmpeak"] = {k: round(v, 1) for k, v in sorted(r.vmpeak_mb.items())}
        # RSS counts the pages the workers share (numba's LLVM, numpy's and zenoh's libraries)
        # in each of them; PSS splits them, USS leaves them out
        out[label + "_pss"] = {k: round(v, 1) for k, v in sorted(r.pss_mb.items())}
        out[label + "_uss"] = {k: round(v, 1) for k, v in sorted(r.uss_mb.items())}
    return out


def memory_breakdown(quick: bool) -> dict:
    """bench/scaling_memory.py in fresh processes: where a SIL worker's and a trivial worker's
    memory goes, phase by phase."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = {}
    for label, args in (("sil_sim", ["sil", "graphs/sil.yaml", "sim"]),
                        ("sil_control", ["sil", "graphs/sil.yaml", "control"]),
                        ("trivial", ["trivial", "200", "1"] if not quick else ["trivial", "50", "1"]),
                        ("trivial_k50", ["trivial", "200", "50"] if not quick else ["trivial", "50", "10"]),
                        ("zenoh", ["zenoh", "2000" if not quick else "500"])):
        p = subprocess.run([sys.executable, str(BENCH / "scaling_memory.py"), *args], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=TIMEOUT_S)
        try:
            out[label] = json.loads(p.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            lines = (p.stderr or p.stdout).strip().splitlines()
            out[label] = {"error": lines[-1] if lines else f"exit {p.returncode}"}
    return out


# ---------------------------------------------------------------- report

def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def cross_points(results: list[Result], pin: bool) -> list[tuple]:
    """(graph, samples across processes a tick, us a tick) of the worker runs, for the graphs
    run with two different counts or more."""
    pts = [(r.case.graph_id, r.case.cross, r.us_per_tick) for r in results
           if r.case.procs >= 1 and r.case.pin == pin]
    ids: dict = {}
    for g, x, _ in pts:
        ids.setdefault(g, set()).add(x)
    return [p for p in pts if len(ids[p[0]]) >= 2]


def derive(results: list[Result], noop: dict, bare: dict) -> dict:
    d: dict = {}
    noop_ns = noop["median"]
    # (a) the runtime's cost a component a tick, one process
    for procs, tag in ((0, ""), (1, "_1worker")):
        for k in TOPICS:
            pts = [(r.case.shape, r.case.n, r.us_per_tick * 1e3) for r in results
                   if r.case.procs == procs and r.case.k == k and not r.case.pin]
            if len({x for _, x, _ in pts}) < 2:
                continue
            slope, _, _ = common_slope(pts)
            sfx = tag + ("" if k == 1 else f"_k{k}")
            d["overhead_ns_per_component" + sfx] = round(slope, 1)
            d["overhead_x" + sfx] = round(slope / noop_ns, 1)
            # paired: each run's tick in no-op calls timed beside it, then the slope of that
            paired = [(r.case.shape, r.case.n, r.us_per_tick * 1e3 / r.noop_ns) for r in results
                      if r.case.procs == procs and r.case.k == k and not r.case.pin and r.noop_ns > 0]
            if len(paired) == len(pts):
                d["overhead_x_paired" + sfx] = round(common_slope(paired)[0], 1)
            for shape in SHAPES:
                sp = [(x, y) for s, x, y in pts if s == shape]
                if len(sp) >= 2:
                    d[f"overhead_ns_per_component_{shape}" + sfx] = round(line(*zip(*sp))[0], 1)
    # (b) the cost of a sample across processes: on one CPU (what it costs) and as run (wall)
    for pin, sfx, ref in ((True, "", bare["cpu0"]), (False, "_wall", bare["free"])):
        pts = cross_points(results, pin)
        if not pts:
            continue
        # the headline: K = 1, one sample a tick on each link, as the bare stream's one sample a
        # put (a tree whose links batch a tick's samples into one put pays less a sample at K > 1)
        one = [p for p in pts if p[0][2] == 1]
        basis = one if len({x for _, x, _ in one}) >= 2 else pts
        slope, _, _ = common_slope(basis)
        d["cross_sample_us" + sfx] = round(slope, 3)
        d["cross_sample_x" + sfx] = round(slope / ref["us"], 2)
        d["cross_sample_basis" + sfx] = "K=1" if basis is one else "every K"
        pooled = common_slope(pts)[0]
        d["cross_sample_us_every_k" + sfx] = round(pooled, 3)
        d["cross_sample_x_every_k" + sfx] = round(pooled / ref["us"], 2)
        d["bare_zenoh_put_recv_us" + sfx] = round(ref["us"], 3)
        for i, (what, dims) in enumerate((("n", SIZES), ("topics", TOPICS))):
            by = {}
            for v in dims:
                sub = [p for p in pts if p[0][1 + i] == v]
                if len({g for g, _, _ in sub}) and len({x for _, x, _ in sub}) >= 2:
                    by[str(v)] = round(common_slope(sub)[0], 3)
            d[f"cross_sample_us{sfx}_by_{what}"] = by
    # (c) linearity
    lin = linearity(results)
    d["linearity"] = lin
    d["knees"] = [f"{x['shape']} {x['processes']} K={x['topics']}" for x in lin if x["knee"]]
    # (d) memory of one worker against n (K = 1) and against K (n = 200)
    one = sorted((r for r in results if r.case.procs == 1 and r.case.k == 1 and r.case.shape == "chain"
                  and not r.case.pin),
                 key=lambda r: r.case.n)
    if len(one) >= 2:
        d["trivial_component_rss_mb"] = round(line([r.case.n for r in one], [r.worker_rss_mb for r in one])[0], 4)
        d["worker_rss_mb_n1"] = round(one[0].worker_rss_mb, 1)
        d[f"worker_rss_mb_n{one[-1].case.n}"] = round(one[-1].worker_rss_mb, 1)
        d[f"worker_vmpeak_mb_n{one[-1].case.n}"] = round(one[-1].worker_vmpeak_mb, 1)
    big = sorted((r for r in results if r.case.procs == 1 and r.case.shape == "chain" and r.case.n == max(SIZES)
                  and not r.case.pin),
                 key=lambda r: r.case.k)
    if len(big) >= 2:
        d["rss_mb_per_topic_per_component"] = round(
            line([r.case.k for r in big], [r.worker_rss_mb / r.case.n for r in big])[0], 4)
    return d


def print_table(results: list[Result]) -> None:
    print(f"{'shape':6s} {'n':>4s} {'proc':>6s} {'K':>3s} {'cross':>6s} {'ticks':>7s} {'wall s':>7s} "
          f"{'us/tick':>9s} {'us/comp':>8s} {'rss MB':>7s} {'vmpeak':>7s}")
    for r in results:
        c = r.case
        print(f"{c.shape:6s} {c.n:4d} {c.mode:>6s} {c.k:3d} {c.cross:6d} {r.ticks:7d} {r.wall_s:7.2f} "
              f"{r.us_per_tick:9.2f} {r.us_per_tick / c.n:8.3f} {r.worker_rss_mb:7.1f} {r.worker_vmpeak_mb:7.0f}")


def figure(results: list[Result], d: dict, sil: dict, path: pathlib.Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 3, figsize=(17, 9))
    colors = {1: "C0", 10: "C1", 50: "C2"}
    styles = {"chain": "-", "fan": "--"}
    # one process, every K
    a = ax[0][0]
    for k in TOPICS:
        for shape in SHAPES:
            rs = sorted((r for r in results if r.case.procs == 0 and r.case.k == k and r.case.shape == shape
                         and not r.case.pin),
                        key=lambda r: r.case.n)
            if rs:
                a.plot([r.case.n for r in rs], [r.us_per_tick for r in rs], styles[shape], marker="o",
                       color=colors[k], label=f"{shape}, K={k}")
    a.set(xscale="log", yscale="log", xlabel="components", ylabel="wall time a tick [us]",
          title=f"--processes single (a: {d.get('overhead_ns_per_component', '?')} ns a component "
                f"= {d.get('overhead_x', '?')}x a no-op call, {d.get('overhead_x_paired', '?')}x paired)")
    a.legend(fontsize=7)
    # processes, K = 1
    a = ax[0][1]
    for i, p in enumerate(PROCS):
        for shape in SHAPES:
            rs = sorted((r for r in results if r.case.procs == p and r.case.k == 1 and r.case.shape == shape
                         and not r.case.pin),
                        key=lambda r: r.case.n)
            if rs:
                a.plot([r.case.n for r in rs], [r.us_per_tick for r in rs], styles[shape], marker="o",
                       color=f"C{i}", label=f"{shape}, {rs[0].case.mode}")
    a.set(xscale="log", yscale="log", xlabel="components", ylabel="wall time a tick [us]",
          title="K = 1 topic a component, by processes")
    a.legend(fontsize=7, ncol=2)
    # cross-process samples, each graph's own intercept removed
    a = ax[1][0]
    for pin, marker, fill in ((True, "o", True), (False, "x", False)):
        pts = cross_points(results, pin)
        if not pts:
            continue
        slope, icpt, _ = common_slope(pts)
        tag = "one CPU" if pin else "as run"
        for k in TOPICS:
            sub = [(x, y - icpt[g]) for g, x, y in pts if g[2] == k]
            if sub:
                a.scatter([x for x, _ in sub], [y for _, y in sub], s=16, marker=marker, color=colors[k],
                          label=f"{tag}, K={k}")
        xmax = max(x for _, x, _ in pts)
        sfx = "" if pin else "_wall"
        slope = d.get("cross_sample_us_every_k" + ("" if pin else "_wall"), slope)
        a.plot([0, xmax], [0, slope * xmax], "k-" if pin else "k--", lw=1,
               label=f"{tag}, every K: {slope:.2f} us a sample = {d.get('cross_sample_x_every_k' + sfx, '?')}x bare "
                     f"({d.get('bare_zenoh_put_recv_us' + sfx, 0):.2f} us)")
    a.set(xlabel="samples a tick across processes", ylabel="tick cost over the graph's own intercept [us]",
          title=f"b: a sample across processes, one CPU, K=1: {d.get('cross_sample_us', '?')} us = "
                f"{d.get('cross_sample_x', '?')}x bare (target <= {TARGETS['cross_sample_x']}x)")
    a.legend(fontsize=7)
    # memory
    a = ax[1][1]
    for k in TOPICS:
        rs = sorted((r for r in results if r.case.procs == 1 and r.case.k == k and r.case.shape == "chain"
                     and not r.case.pin),
                    key=lambda r: r.case.n)
        if rs:
            a.plot([r.case.n for r in rs], [r.worker_rss_mb for r in rs], marker="o", color=colors[k],
                   label=f"one worker, chain, K={k}")
    for name, mb in (sil.get("record") or {}).items():
        if name != "run":
            a.axhline(mb, color="C3", ls=":", lw=1)
            a.text(1, mb, f" SIL worker '{name}' {mb:.0f} MB", color="C3", fontsize=7, va="bottom")
    a.axhline(TARGETS["sil_worker_rss_mb"], color="C3", lw=0.8)
    a.text(1, TARGETS["sil_worker_rss_mb"], " SIL target", color="C3", fontsize=7, va="top")
    a.set(xscale="log", xlabel="components in the worker", ylabel="peak RSS (VmHWM) [MB]",
          title=f"d: {d.get('trivial_component_rss_mb', '?')} MB a trivial component (target <= 1)")
    a.legend(fontsize=7)
    # the cost a component by topics, one process
    a = ax[0][2]
    for shape in SHAPES:
        for n in SIZES[1:]:
            rs = sorted((r for r in results if r.case.procs == 0 and r.case.n == n and r.case.shape == shape
                         and not r.case.pin), key=lambda r: r.case.k)
            if rs:
                a.plot([r.case.k for r in rs], [r.us_per_tick / n for r in rs], styles[shape], marker="o",
                       color=f"C{SIZES.index(n)}", label=f"{shape}, n={n}")
    a.set(xscale="log", yscale="log", xlabel="topics a component (K)", ylabel="wall time a tick / n [us]",
          title="--processes single: a component's cost by its topics")
    a.legend(fontsize=7, ncol=2)
    # the largest worker's peak against the samples it takes in a tick
    a = ax[1][2]
    for k in TOPICS:
        rs = [r for r in results if r.case.procs >= 2 and r.case.k == k and not r.case.pin]
        if rs:
            a.scatter([r.case.cross for r in rs], [r.worker_rss_mb for r in rs], s=16, color=colors[k],
                      label=f"K={k}, as run")
    a.set(xscale="symlog", xlabel="samples a tick across processes",
          ylabel="largest worker's peak RSS (VmHWM) [MB]",
          title="worker processes: peak RSS against the traffic")
    a.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _case_of(row: dict) -> Case:
    mode = row["processes"]
    pin = mode.endswith("-cpu0")
    mode = mode.removesuffix("-cpu0")
    return Case(row["shape"], row["n"], 0 if mode == "single" else int(mode.rstrip("p")), row["topics"], pin)


def replot(json_path: pathlib.Path, out: pathlib.Path) -> int:
    """The figure again from a run's JSON line (the last line of its stdout, or a file of it)."""
    data = json.loads(json_path.read_text().strip().splitlines()[-1])
    results = [Result(_case_of(r), r["ticks"], r["wall_s"], r["us_per_tick"], r["worker_rss_mb"],
                      r["worker_vmpeak_mb"], {}, r.get("noop_ns", 0.0)) for r in data["cases"]]
    # derived again from the cases (the same data; this file's way of deriving): printed as JSON
    noop = {"median": data["noop_call_ns"], "min": data["noop_call_ns_min"]}
    data.update(derive(results, noop, data["bare_zenoh"]))
    print(json.dumps({k: v for k, v in data.items() if k not in ("cases", "memory", "linearity")}))
    title = (f"How cost grows (issue 15): {data['started']}, load before {data['load_before']}, "
             f"after {data['load_after']}")
    figure(results, data, data.get("sil", {}), out, title)
    print(f"# figure: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes, processes and topics, shorter runs (< 1 min)")
    ap.add_argument("--target", type=float, default=None, help="wall seconds a run (default 1.5, quick 0.3)")
    ap.add_argument("--figure", type=pathlib.Path, default=BENCH / "scaling.png")
    ap.add_argument("--no-memory", action="store_true", help="skip bench/scaling_memory.py's breakdown")
    ap.add_argument("--replot", type=pathlib.Path, metavar="JSON",
                    help="only draw the figure again from an earlier run's output (its JSON last line)")
    args = ap.parse_args(argv)
    if args.replot:
        return replot(args.replot, args.figure)
    target = args.target or (0.3 if args.quick else 1.5)
    started, load0 = time.strftime("%Y-%m-%d %H:%M:%S"), load()
    t_start = time.monotonic()
    noop = noop_call_ns(repeats=3 if args.quick else 7)
    size = sample_bytes()
    n_bare = 10_000 if args.quick else 40_000
    windows = 2 if args.quick else 3
    bare = {"cpu0": zenoh_stream_us(size, n=n_bare, windows=windows, warmup=2000, pin=True),
            "free": zenoh_stream_us(size, n=n_bare, windows=windows, warmup=2000),
            "free_default_transport": zenoh_stream_us(size, n=n_bare, windows=windows, warmup=2000,
                                                      runtime_settings=False)}
    print(f"# {started}  load {load0}  cpus {os.cpu_count()}  python {sys.version.split()[0]}")
    print(f"# no-op method call: {noop['median']:.1f} ns (min {noop['min']:.1f}); bare zenoh put+receive of "
          f"{size} B, a stream: {bare['cpu0']['us']:.2f} us a sample on one CPU, {bare['free']['us']:.2f} us "
          f"unpinned (put {bare['free']['put_us']:.2f} us; zenoh's default transport "
          f"{bare['free_default_transport']['us']:.2f} us)", flush=True)
    sizer = Sizer(target, min_ticks=100, max_ticks=200_000)
    results, errors = [], []
    with tempfile.TemporaryDirectory(prefix="scaling-") as d:
        scratch = pathlib.Path(d)
        for c in grid(args.quick):
            try:
                r = sizer.run(c, scratch)
            except M.BenchError as exc:
                errors.append(f"{c.name}: {exc}")
                print(f"# {c.name}: FAILED {exc}", file=sys.stderr, flush=True)
                continue
            results.append(r)
            print(f"# {c.name:24s} {r.ticks:7d} ticks {r.wall_s:6.2f} s  {r.us_per_tick:9.2f} us a tick  "
                  f"rss {r.worker_rss_mb:6.1f} MB  load {load()}", file=sys.stderr, flush=True)
        try:
            sil = sil_workers(scratch, 3.0 if args.quick else 10.0)
        except M.BenchError as exc:
            sil = {"error": str(exc)}
            errors.append(f"sil: {exc}")
    mem = {} if args.no_memory else memory_breakdown(args.quick)
    derived = derive(results, noop, bare)
    sil_rec = {k: v for k, v in (sil.get("record") or {}).items() if k != "run"}
    if sil_rec:
        derived["sil_worker_rss_mb"] = sil_rec
        derived["sil_worker_rss_mb_max"] = max(sil_rec.values())
        derived["sil_worker_pss_mb"] = {k: v for k, v in (sil.get("record_pss") or {}).items() if k != "run"}
        derived["sil_worker_uss_mb"] = {k: v for k, v in (sil.get("record_uss") or {}).items() if k != "run"}
    print_table(results)
    print()
    print(f"(a) runtime overhead a component a tick, --processes single, K=1: "
          f"{derived.get('overhead_ns_per_component', '?')} ns = {derived.get('overhead_x', '?')}x a no-op method "
          f"call of {noop['median']:.1f} ns timed at the start (target <= {TARGETS['overhead_x']:g}x); "
          f"{derived.get('overhead_x_paired', '?')}x paired (each run over the no-op timed beside it); in one "
          f"worker: {derived.get('overhead_ns_per_component_1worker', '?')} ns = "
          f"{derived.get('overhead_x_1worker', '?')}x")
    for k in TOPICS[1:]:
        if f"overhead_x_k{k}" in derived:
            print(f"    K={k}: {derived[f'overhead_ns_per_component_k{k}']} ns a component "
                  f"({derived[f'overhead_ns_per_component_k{k}'] / k:.1f} ns a topic)")
    print(f"(b) a sample across processes, every process on one CPU ({derived.get('cross_sample_basis')}): "
          f"{derived.get('cross_sample_us', '?')} us = {derived.get('cross_sample_x', '?')}x a bare zenoh put+receive "
          f"on one CPU of {bare['cpu0']['us']:.2f} us (target <= {TARGETS['cross_sample_x']:g}x); every K: "
          f"{derived.get('cross_sample_us_every_k')} us = {derived.get('cross_sample_x_every_k')}x; by n: "
          f"{derived.get('cross_sample_us_by_n')}, by K: {derived.get('cross_sample_us_by_topics')}")
    print(f"    as run (2 cores, wall): {derived.get('cross_sample_us_wall', '?')} us = "
          f"{derived.get('cross_sample_x_wall', '?')}x the bare stream unpinned ({bare['free']['us']:.2f} us); "
          f"by n: {derived.get('cross_sample_us_wall_by_n')}, by K: {derived.get('cross_sample_us_wall_by_topics')}")
    print("(c) linearity (a line through every n; the largest n over the line of the smaller ones):")
    for x in derived["linearity"]:
        print(f"    {x['shape']:5s} {x['processes']:>6s} K={x['topics']:<2d} slope {x['slope_us_per_component']:9.3f} us a "
              f"component, max residual {x['max_rel_residual'] * 100:5.1f} % ({x['max_rel_residual_n10'] * 100:4.1f} % "
              f"for n >= 10), n={x['n_max']} at "
              f"{x['last_over_small_line']:.2f}x the small-n line{'  KNEE' if x['knee'] else ''}")
    print(f"(d) peak RSS: SIL workers {sil.get('record')} MB recording, {sil.get('norecord')} without "
          f"(target <= {TARGETS['sil_worker_rss_mb']:g} each; peak PSS {sil.get('record_pss')}, peak USS "
          f"{sil.get('record_uss')} MB recording: the pages they share counted once / not at all); one worker: "
          f"{derived.get('worker_rss_mb_n1', '?')} MB with 1 trivial component, "
          f"{derived.get('worker_rss_mb_n200', derived.get('worker_rss_mb_n50', '?'))} MB with the most; "
          f"{derived.get('trivial_component_rss_mb', '?')} MB a trivial component (target <= 1); "
          f"VmPeak (virtual) {derived.get('worker_vmpeak_mb_n200', derived.get('worker_vmpeak_mb_n50', '?'))} MB")
    for label, m in mem.items():
        print(f"    memory, {label}: {json.dumps(m)}")
    if sizer.reruns:
        print(f"# run twice (the faster kept): {'; '.join(sizer.reruns)}")
    if errors:
        print(f"# {len(errors)} failed: {'; '.join(errors)}")
    try:
        figure(results, derived, sil, args.figure,
               f"How cost grows (issue 15): {started}, load before {load0}, after {load()}")
        print(f"# figure: {args.figure}")
    except Exception as exc:       # the numbers stand without it
        print(f"# no figure: {type(exc).__name__}: {exc}", file=sys.stderr)
    out = {"started": started, "load_before": load0, "load_after": load(),
           "wall_s": round(time.monotonic() - t_start, 1), "quick": args.quick, "target_wall_s": target,
           "noop_call_ns": round(noop["median"], 2), "noop_call_ns_min": round(noop["min"], 2),
           "sample_bytes": size, "bare_zenoh": {v: {k: round(x, 3) for k, x in b.items()} for v, b in bare.items()},
           **derived, "targets": TARGETS, "reruns": sizer.reruns, "sil": sil, "memory": mem, "errors": errors,
           "cases": [r.row() for r in results]}
    print(json.dumps(out))
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
