"""Version-stable measurements: each one runs whole `python -m dataflow ...` commands of one tree
(a checkout of this repository) in fresh subprocesses with ``PYTHONPATH=<tree>`` and
``cwd=<tree>``, and reads what it needs from the command's end line
(``run ID completed: N ticks, S s simulated in W s (xF real time, P process(es)...); ...``)
or from the MCAP log through the ``mcap`` library.  Nothing here imports ``dataflow``, so the
same code measures the working tree and any older commit (bench/run.py --baseline REV).

A measurement is ``fn(tree, plan, scratch, shared) -> {key: value}``; it raises BenchError with a
one-line reason when the command fails.  ``shared`` is a dict one tree's measurements of one
repeat share (the SIL log the single-process run recorded, which the replay then reads).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import re
import statistics
import subprocess
import sys
import time

BENCH = pathlib.Path(__file__).resolve().parent
SIL = "graphs/sil.yaml"
TIMEOUT_S = 600.0          # one command, however slow the machine gets


class BenchError(Exception):
    """A measurement failed; the message is one line."""


@dataclasses.dataclass(frozen=True)
class Tree:
    label: str                  # "work" or "base"
    path: pathlib.Path          # the checkout's root
    rev: str                    # what it is, for the table (a commit, "+ changes")


@dataclasses.dataclass(frozen=True)
class Plan:
    """How long each measurement runs (simulated seconds or ticks)."""
    sil_s: float = 20.0         # SIL runs, replay log [s simulated]
    loop_ticks_multi: int = 20000
    loop_ticks_single: int = 100000   # 20000 single-process ticks take ~0.3 s: too short for 2 decimals
    pingpong_ticks: int = 10000
    burst_ticks_local: int = 50000   # 0.01 s of the end line's wall: < 0.5 %
    burst_ticks_remote: int = 10000
    probe_s: float = 20.0       # step-cost runs [s simulated]
    campaign_cases: int = 16    # bench/campaign.py: SIL cases a campaign
    campaign_s: float = 60.0    # [s simulated] a case
    realtime_s: float = 60.0    # [s] of a realtime SIL run (wall time too)

    @classmethod
    def quick(cls) -> "Plan":
        return cls(sil_s=5.0, loop_ticks_multi=5000, loop_ticks_single=30000, pingpong_ticks=3000,
                   burst_ticks_local=10000, burst_ticks_remote=3000, probe_s=5.0, campaign_cases=6,
                   campaign_s=20.0, realtime_s=10.0)


# ---------------------------------------------------------------- running one command

@dataclasses.dataclass(frozen=True)
class Done:
    stdout: str
    stderr: str
    wall_s: float               # the whole command, interpreter start to exit [s]


def tree_env(tree: Tree) -> dict:
    return dict(os.environ, PYTHONPATH=str(tree.path))


def run_py(tree: Tree, args: list[str], timeout: float = TIMEOUT_S) -> Done:
    """``python ARGS`` in ``tree``; BenchError (last line of its stderr) unless it exits 0.
    Interrupted or timed out, the command gets SIGTERM (a run ends its workers), then SIGKILL."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, *args], cwd=tree.path, env=tree_env(tree), text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _stop(p)
        raise BenchError(f"`{' '.join(args)}` timed out after {timeout:g} s") from None
    except BaseException:
        _stop(p)
        raise
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        lines = [ln for ln in (err or out).splitlines() if ln.strip()]
        raise BenchError(f"`{' '.join(args)}` exited {p.returncode}: {lines[-1] if lines else '(no output)'}")
    return Done(out, err, wall)


def _stop(p: subprocess.Popen) -> None:
    p.terminate()
    try:
        p.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()


END = re.compile(r"run \S+ completed: (\d+) ticks, ([\d.]+) s simulated in ([\d.]+) s "
                 r"\(x([\d.]+) real time, (\d+) process")


@dataclasses.dataclass(frozen=True)
class End:
    ticks: int
    sim_s: float
    wall_s: float               # the run itself, as the command reports it [s]
    factor: float               # simulated s per wall s
    processes: int


def end_line(out: str) -> End:
    m = None
    for m in END.finditer(out):
        pass
    if m is None:
        tail = out.strip().splitlines()[-1:] or ["(no output)"]
        raise BenchError(f"no end line `run ... completed: ...` in the output: {tail[0]}")
    t, s, w, f, p = m.groups()
    return End(int(t), float(s), float(w), float(f), int(p))


def dataflow(tree: Tree, *args: str) -> End:
    return end_line(run_py(tree, ["-m", "dataflow", *map(str, args)]).stdout)


def hz(e: End) -> float:
    if e.wall_s <= 0:
        raise BenchError(f"{e.ticks} ticks in a reported 0.00 s: run more ticks")
    return e.ticks / e.wall_s


# ---------------------------------------------------------------- graphs of the loop benchmarks

PLANT_LOOP = """\
name: loop
clock: {{period: 1ms, duration: {ticks}ms, mode: sim, window: 256}}
record: false
{cpus}
components:
  setpoint: {{type: components.demo:Setpoint, process: plant}}
  plant: {{type: components.demo:FirstOrderPlant, inputs: {{u: {{from: controller/u, delay: 1}}}}, process: plant}}
  controller: {{type: components.demo:PIController, inputs: {{measured: plant/y, setpoint: setpoint/r}}}}
"""
PINNED = "cpus: {plant: [0], controller: [0]}"

PINGPONG = """\
name: pingpong
clock: {{period: 1ms, duration: {ticks}ms, mode: sim, window: 256}}
record: false
components:
  ping: {{type: bench.loop_kit:Ping, inputs: {{back: {{from: pong/out, delay: 1}}}}}}
  pong: {{type: bench.loop_kit:Pong, inputs: {{inp: ping/out}}}}
"""

BURST = """\
name: burst
clock: {{period: 1ms, duration: {ticks}ms}}
record: {{topics: ["*"], process: {rec_process}}}
components:
  burst: {{type: bench.loop_kit:Burst}}
"""


def graph_file(scratch: pathlib.Path, name: str, template: str, **kw) -> pathlib.Path:
    """The graph written outside the tree (its components are named by module, so the tree's
    PYTHONPATH decides which code runs); its absolute path."""
    scratch.mkdir(parents=True, exist_ok=True)
    path = scratch / f"{name}.yaml"
    path.write_text(template.format(**kw))
    return path


# ---------------------------------------------------------------- reading logs (mcap library only)

def topic_counts(log: pathlib.Path) -> dict[str, int]:
    """Messages per topic, from the log's summary statistics."""
    from mcap.reader import make_reader
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None:
        raise BenchError(f"{log}: no summary statistics")
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}


def messages_by_topic(log: pathlib.Path) -> dict[str, list[tuple[int, bytes]]]:
    from mcap.reader import make_reader
    out: dict[str, list] = {}
    with open(log, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((msg.log_time, msg.data))
    return {t: sorted(v) for t, v in out.items()}


def same_messages(a: pathlib.Path, b: pathlib.Path) -> str:
    """'' when both logs hold the same messages (per topic: the same log times and payload
    bytes), else a one-line account of the first differences."""
    ma, mb = messages_by_topic(a), messages_by_topic(b)
    notes = [f"only in {x.name}: {', '.join(sorted(set(m1) - set(m2)))}"
             for x, m1, m2 in ((a, ma, mb), (b, mb, ma)) if set(m1) - set(m2)]
    diff = sorted(t for t in set(ma) & set(mb) if ma[t] != mb[t])
    if diff:
        notes.append(f"different messages on {', '.join(diff)}")
    return "; ".join(notes)


# ---------------------------------------------------------------- the measurements

def sil_single(tree, plan, scratch, shared):
    """graphs/sil.yaml in one process, recording every topic (as a user runs it); keeps the log."""
    log = scratch / "sil_single.mcap"
    scratch.mkdir(parents=True, exist_ok=True)
    e = dataflow(tree, "run", SIL, "--duration", f"{plan.sil_s:g}s", "--record", log, "--single-process")
    shared["sil_log"] = log
    return {"sil_realtime_factor_single": e.factor}


def sil_single_norecord(tree, plan, scratch, shared):
    e = dataflow(tree, "run", SIL, "--duration", f"{plan.sil_s:g}s", "--no-record", "--single-process")
    return {"sil_realtime_factor_single_norecord": e.factor}


def sil_multi(tree, plan, scratch, shared):
    scratch.mkdir(parents=True, exist_ok=True)
    e = dataflow(tree, "run", SIL, "--duration", f"{plan.sil_s:g}s", "--record", scratch / "sil_multi.mcap")
    return {"sil_realtime_factor_multi": e.factor}


def replay(tree, plan, scratch, shared):
    """Open-loop replay of this tree's SIL log through estimator + controller (+ recorder)."""
    log = shared.get("sil_log")
    if log is None:                       # sil_single was not chosen (--only) or failed
        sil_single(tree, plan, scratch, shared)
        log = shared["sil_log"]
    e = dataflow(tree, "replay", log, "--through", SIL, "--replace", "vehicle,observer,reference",
                 "--record", scratch / "replayed.mcap")
    return {"replay_realtime_factor": e.factor}


def loop_multi(tree, plan, scratch, shared):
    g = graph_file(scratch, "loop", PLANT_LOOP, ticks=plan.loop_ticks_multi, cpus="")
    return {"loop_hz_multi": hz(dataflow(tree, "run", g, "--no-record"))}


def loop_multi_pinned(tree, plan, scratch, shared):
    g = graph_file(scratch, "loop_pinned", PLANT_LOOP, ticks=plan.loop_ticks_multi, cpus=PINNED)
    return {"loop_hz_multi_pinned": hz(dataflow(tree, "run", g, "--no-record"))}


def loop_single(tree, plan, scratch, shared):
    g = graph_file(scratch, "loop", PLANT_LOOP, ticks=plan.loop_ticks_single, cpus="")
    return {"loop_hz_single": hz(dataflow(tree, "run", g, "--no-record", "--single-process"))}


def pingpong(tree, plan, scratch, shared):
    """Ping/pong components (the tree's bench/loop_kit.py) in 2 worker processes: us a round trip."""
    g = graph_file(scratch, "pingpong", PINGPONG, ticks=plan.pingpong_ticks)
    return {"runtime_roundtrip_us": 1e6 / hz(dataflow(tree, "run", g, "--no-record"))}


def _recorder(tree, scratch, ticks: int, remote: bool) -> float:
    g = graph_file(scratch, "burst", BURST, ticks=ticks, rec_process="rec" if remote else "burst")
    log = scratch / "burst.mcap"
    e = dataflow(tree, "run", g, "--record", log, *(() if remote else ("--single-process",)))
    n = sum(c for t, c in topic_counts(log).items() if t.startswith("burst/"))
    if n != 8 * e.ticks:
        raise BenchError(f"the recorder lost messages: {n} of {8 * e.ticks} in {log.name}")
    return n / e.wall_s


def recorder_local(tree, plan, scratch, shared):
    return {"recorder_msgs_per_s": _recorder(tree, scratch, plan.burst_ticks_local, remote=False)}


def recorder_remote(tree, plan, scratch, shared):
    return {"recorder_msgs_per_s_remote": _recorder(tree, scratch, plan.burst_ticks_remote, remote=True)}


FLOOR = ["-c", "import numpy, zenoh, mcap, yaml"]
STARTUP = {
    "startup_validate_s": ["-m", "dataflow", "validate", SIL],
    "startup_run_single_s": ["-m", "dataflow", "run", SIL, "--duration", "50ms", "--no-record", "--single-process"],
    "startup_run_multi_s": ["-m", "dataflow", "run", SIL, "--duration", "50ms", "--no-record"],
}


def startup(tree, plan, scratch, shared):
    """Whole commands a user types, and the floor (importing the libraries; median of 3), one
    after another; startup_*_x: each over the floor of this repeat."""
    res = {"startup_floor_s": statistics.median(run_py(tree, FLOOR).wall_s for _ in range(3))}
    for key, args in STARTUP.items():
        res[key] = run_py(tree, args).wall_s
        res[key[:-2] + "_x"] = res[key] / res["startup_floor_s"]
    return res


OVERRUNS = re.compile(r"(\d+) overrun\(s\)")
LATE = re.compile(r"p99\.9 release late ([\d.]+) ms, response ([\d.]+) ms")
SIL_PERIOD_MS = 5.0


# The floor of the realtime keys: a Python process that only sleeps to each 200 Hz release, as
# the clock does (dataflow/clock.py: time.sleep of what is left), and notes how late it woke.
# No dataflow import: every tree measures the same thing.
SLEEP_FLOOR = """\
import sys, time
period, n = int(sys.argv[1]), int(sys.argv[2])
t0 = time.monotonic_ns() + period
late = []
for k in range(n):
    due = t0 + k * period
    d = due - time.monotonic_ns()
    if d > 0:
        time.sleep(d / 1e9)
    late.append(time.monotonic_ns() - due)
late.sort()
print(late[min(n - 1, int(0.999 * n))], sum(x > period for x in late))
"""


def realtime(tree, plan, scratch, shared):
    """sil.yaml in realtime mode at 200 Hz for ``realtime_s``, recording, single- and
    multi-process: its overruns, and the 99.9th percentile of how late the clock released a
    tick (and of a tick's response: release to completion) over the period.  A tree whose end
    line does not give the percentiles (older than 004fd66) yields the overruns only.  First the
    floor (``_floor`` keys, :data:`SLEEP_FLOOR`): the same releases with no work at all, its
    p99.9 lateness and the wake-ups later than a period (what would overrun whatever the work)."""
    tag = f"{plan.realtime_s:g}s"
    n = round(plan.realtime_s * 1000 / SIL_PERIOD_MS)
    floor = run_py(tree, ["-c", SLEEP_FLOOR, str(int(SIL_PERIOD_MS * 1e6)), str(n)], timeout=plan.realtime_s * 2 + 60)
    late_ns, late_ticks = (int(x) for x in floor.stdout.split()[-2:])
    out = {f"realtime_overruns_{tag}_floor": late_ticks,
           "realtime_lateness_p999_ratio_floor": late_ns / 1e6 / SIL_PERIOD_MS}
    for procs in ("single", "multi"):
        done = run_py(tree, ["-m", "dataflow", "run", SIL, "--mode", "realtime", "--duration", tag,
                             "--processes", procs, "--record", str(scratch / f"rt_{procs}.mcap")],
                      timeout=plan.realtime_s * 3 + 120)
        e = end_line(done.stdout)
        line = [ln for ln in done.stdout.splitlines() if " completed: " in ln][-1]
        m = OVERRUNS.search(line)
        out[f"realtime_overruns_{tag}_{procs}"] = int(m.group(1)) if m else 0
        late = LATE.search(line)
        if late:
            out[f"realtime_lateness_p999_ratio_{procs}"] = float(late.group(1)) / SIL_PERIOD_MS
            out[f"realtime_response_p999_ratio_{procs}"] = float(late.group(2)) / SIL_PERIOD_MS
        if e.ticks != round(plan.realtime_s * 1000 / SIL_PERIOD_MS):
            raise BenchError(f"realtime {procs}: {e.ticks} ticks")
    return out


def live(tree, plan, scratch, shared):
    """sil.yaml in one process, sim mode, recording, with one Foxglove client attached
    (tests/live/client.mjs, the third-party npm libraries) against the same run without --live,
    back to back: ``live_overhead`` = the first's real-time factor over the second's.  The run
    waits for the client before tick 0 (--live-wait), so its factor is the stream's cost alone."""
    import shutil
    import socket
    node = shutil.which("node")
    client = tree.path / "tests" / "live" / "client.mjs"
    if node is None or not (client.parent / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        raise BenchError("live_overhead needs node and `npm ci --prefix tests/live`")
    scratch.mkdir(parents=True, exist_ok=True)
    args = ["run", SIL, "--duration", f"{plan.sil_s:g}s", "--processes", "single"]
    plain = dataflow(tree, *args, "--record", scratch / "live_plain.mcap")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = subprocess.Popen([sys.executable, "-m", "dataflow", *args, "--record", str(scratch / "live.mcap"),
                          "--live", f"127.0.0.1:{port}", "--live-wait", "60"], cwd=tree.path, env=tree_env(tree),
                         text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while True:   # the server listens once the run's set-up reaches it: dial until it answers
            c = subprocess.run([node, str(client), f"ws://127.0.0.1:{port}", "--idle-seconds", "5"],
                               capture_output=True, text=True, timeout=TIMEOUT_S)
            if c.returncode == 0 or time.monotonic() > deadline or p.poll() is not None:
                break
            time.sleep(0.2)
        out, err = p.communicate(timeout=TIMEOUT_S)
    finally:
        if p.poll() is None:
            _stop(p)
    if p.returncode != 0 or c.returncode != 0:
        raise BenchError(f"the --live run exited {p.returncode}, its client {c.returncode}: "
                         f"{(err or c.stderr).strip().splitlines()[-1:]}")
    e = end_line(out)
    return {"sil_realtime_factor_live": e.factor, "live_overhead": e.factor / plain.factor}


PROBE_GRAPHS = (SIL, "graphs/sil_pid.yaml", "graphs/sil_flat.yaml")


def step_costs(tree, plan, scratch, shared):
    """step() of each component [us, median over the run's ticks], timed by bench/probe_steps.py
    inside a single-process `dataflow run` of the tree (no recorder): step_us.<component> for
    sil.yaml, step_us.<graph>.<component> for the others' components sil.yaml does not have."""
    out = run_py(tree, [str(BENCH / "probe_steps.py"), "--duration", f"{plan.probe_s:g}s",
                        *PROBE_GRAPHS]).stdout
    try:
        found = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise BenchError("bench/probe_steps.py printed no JSON last line") from None
    return {f"step_us.{k}": v for k, v in found.items()}


@dataclasses.dataclass(frozen=True)
class Measure:
    name: str
    fn: object
    keys: tuple[str, ...]       # what it yields ("step_us." is a prefix)
    by_default: bool = True     # False: only when named with --only (a long wall-clock run)


MEASURES = (
    Measure("sil_single", sil_single, ("sil_realtime_factor_single",)),
    Measure("sil_single_norecord", sil_single_norecord, ("sil_realtime_factor_single_norecord",)),
    Measure("sil_multi", sil_multi, ("sil_realtime_factor_multi",)),
    Measure("replay", replay, ("replay_realtime_factor",)),
    Measure("loop_multi", loop_multi, ("loop_hz_multi",)),
    Measure("loop_multi_pinned", loop_multi_pinned, ("loop_hz_multi_pinned",)),
    Measure("loop_single", loop_single, ("loop_hz_single",)),
    Measure("pingpong", pingpong, ("runtime_roundtrip_us",)),
    Measure("recorder_local", recorder_local, ("recorder_msgs_per_s",)),
    Measure("recorder_remote", recorder_remote, ("recorder_msgs_per_s_remote",)),
    Measure("startup", startup, ("startup_floor_s", *STARTUP, *(k[:-2] + "_x" for k in STARTUP))),
    Measure("step_costs", step_costs, ("step_us.",)),
    Measure("live", live, ("sil_realtime_factor_live", "live_overhead")),
    Measure("realtime", realtime, tuple(f"{k}_{p}" for p in ("single", "multi") for k in (
        "realtime_overruns_60s", "realtime_overruns_10s", "realtime_lateness_p999_ratio",
        "realtime_response_p999_ratio")) + tuple(f"{k}_floor" for k in (
        "realtime_overruns_60s", "realtime_overruns_10s", "realtime_lateness_p999_ratio")), by_default=False),
)
