"""Runtime benchmarks: the working tree against a baseline commit, side by side in one run.

    python bench/run.py --baseline REV               # working tree vs REV, 5 repeats (~20 min)
    python bench/run.py --baseline HEAD~1 --quick    # shorter runs, 2 repeats
    python bench/run.py --baseline REV --only sil_realtime_factor_single,loop_hz_multi
    python bench/run.py --baseline HEAD --quick      # A/A: how far apart identical code lands here
    python bench/run.py                              # the working tree alone (3 repeats)
    python bench/run.py --only campaign              # campaign throughput and efficiency (bench/campaign.py)
    python bench/run.py --only realtime              # 60 s realtime SIL runs: overruns, lateness, and their floor (not by default)
    python bench/run.py --only loop_multi,peers      # the loop against socketpair, dora-rs, ezmsg (bench/peers.py)

With --baseline, REV is checked out into a temporary git worktree (removed at the end, on
Ctrl-C or failure too).  Every measurement of bench/measures.py then runs for both trees,
interleaved (A B, then B A on the next repeat), each in fresh subprocesses with
PYTHONPATH=<tree> and cwd=<tree>, through the command line only (`python -m dataflow run ...`),
so any version with the same flags can be measured.  The benchmarks that need dataflow's
internals (bench/inprocess.py) then run for the working tree alone, in the same table.

The table gives, per key: the median over the repeats for the working tree ("work") and the
baseline ("base"), ratio = work / base, which way is better (a rate or factor: higher; a time:
lower), and min/max.  A measurement that fails on one tree prints its error and the run goes on.
The last line of stdout is one JSON object: {"work": medians, "base": medians, "ratio": ...}.
A speed claim on this machine is such a ratio, never an absolute figure from another hour.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import pathlib
import platform
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time

BENCH = pathlib.Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(BENCH))

import measures as M  # noqa: E402  (bench/measures.py: no dataflow imports)
import campaign as C  # noqa: E402  (bench/campaign.py: the campaign's throughput, the same way)
import peers as P  # noqa: E402  (bench/peers.py: the same loop in other frameworks, no dataflow either)

MEASURES = M.MEASURES + (M.Measure("campaign", C.measure, tuple(C.KEYS)),) + P.MEASURES
GROUPS = dict([P.GROUP])   # an --only name for several measurements

KEYS = {   # key -> (unit, "higher" or "lower" is better, what)
    "sil_realtime_factor_single": ("x", "higher", "graphs/sil.yaml, --single-process, recording every topic"),
    "sil_realtime_factor_single_norecord": ("x", "higher", "the same, --no-record"),
    "sil_realtime_factor_multi": ("x", "higher", "graphs/sil.yaml, worker processes, recording"),
    "replay_realtime_factor": ("x", "higher", "replay of a SIL log --through sil.yaml (estimator+MFC+recorder)"),
    "loop_hz_multi": ("Hz", "higher", "plant <-> PI controller at 1 ms, 2 workers + the clock"),
    "loop_hz_multi_pinned": ("Hz", "higher", "the same, both workers on CPU 0 (cpus:)"),
    "loop_hz_single": ("Hz", "higher", "the same loop, --single-process"),
    "runtime_roundtrip_us": ("us", "lower", "ping/pong components, 2 worker processes"),
    "recorder_msgs_per_s": ("msg/s", "higher", "8 topics a tick into the recorder, 1 process, lossless"),
    "recorder_msgs_per_s_remote": ("msg/s", "higher", "the same, the recorder in its own process"),
    "startup_floor_s": ("s", "lower", 'python -c "import numpy, zenoh, mcap, yaml"'),
    "startup_validate_s": ("s", "lower", "dataflow validate graphs/sil.yaml"),
    "startup_run_single_s": ("s", "lower", "dataflow run graphs/sil.yaml --duration 50ms --no-record --single-process"),
    "startup_run_multi_s": ("s", "lower", "the same, multi-process"),
    "startup_validate_x": ("x", "lower", "startup_validate_s / startup_floor_s (same repeat)"),
    "startup_run_single_x": ("x", "lower", "startup_run_single_s / startup_floor_s"),
    "startup_run_multi_x": ("x", "lower", "startup_run_multi_s / startup_floor_s"),
    "raw_zenoh_roundtrip_us": ("us", "lower", "bare zenoh ping-pong, 2 processes, default config (floor)"),
    "raw_zenoh_roundtrip_tuned_us": ("us", "lower", "the same, lowlatency + handover (the runtime's config)"),
    "recorder_writer_msgs_per_s": ("msg/s", "higher", "the recorder's write path alone"),
    "loop_hz_two_hosts_router": ("Hz", "higher", "the loop, two hosts meeting through dataflow router"),
    "sil_three_hosts_realtime_factor": ("x", "higher", "sil.yaml on 3 hosts via a router"),
    "sil_three_hosts_tick_latency_us": ("us", "lower", "the same: wall time per tick"),
    "compare_msgs_per_s": ("msg/s", "higher", "dataflow compare of two SIL logs"),
    "sil_realtime_factor_live": ("x", "higher", "sil_single with --live and one Foxglove client (tests/live)"),
    "live_overhead": ("x", "higher", "sil_realtime_factor_live / a run without --live, back to back; target >= 0.9"),
    **{f"realtime_overruns_{d}_{p}": ("n", "lower", f"overruns of a {d} realtime sil.yaml run, {p}-process, "
                                      "recording; target 0") for d in ("60s", "10s") for p in ("single", "multi")},
    **{f"realtime_lateness_p999_ratio_{p}": ("x", "lower", f"p99.9 of the clock's release lateness / the period, "
                                             f"{p}-process; target < 0.1") for p in ("single", "multi")},
    **{f"realtime_response_p999_ratio_{p}": ("x", "lower", f"p99.9 of a tick's release-to-completion / the "
                                             f"period, {p}-process") for p in ("single", "multi")},
    **{f"realtime_overruns_{d}_floor": ("n", "lower", f"the floor: a bare {d} sleep to each 200 Hz release "
                                        "(no dataflow), wake-ups later than a period") for d in ("60s", "10s")},
    "realtime_lateness_p999_ratio_floor": ("x", "lower", "the floor: p99.9 of that sleep's lateness / the period"),
    **{k: (unit, "lower" if unit == "s" else "higher", what) for k, (unit, what) in C.KEYS.items()},
    **P.KEYS,
}
PREFIXES = {"step_us.": ("us", "lower", "step() alone, median over the run (bench/probe_steps.py)"),
            "tick_us.": ("us", "lower", "Node.run_tick: step + the runtime's input/publish work")}
GATE = ("sil_realtime_factor_single", "sil_realtime_factor_multi", "loop_hz_multi")   # >= 0.95x base
GATE_RATIO = 0.95


def key_info(key: str) -> tuple[str, str, str]:
    if key in KEYS:
        return KEYS[key]
    for p, info in PREFIXES.items():
        if key.startswith(p):
            return info
    return ("", "higher", "")


# ---------------------------------------------------------------- the trees

def git(*args: str) -> str:
    p = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"error: git {' '.join(args)}: {(p.stderr.strip().splitlines() or ['failed'])[-1]}")
    return p.stdout.strip()


def work_tree() -> M.Tree:
    head = git("rev-parse", "--short=10", "HEAD")
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return M.Tree("work", ROOT, head + (" + uncommitted changes" if dirty else ""))


@contextlib.contextmanager
def baseline_tree(rev: str):
    """REV checked out (detached) into a temporary git worktree, removed when the block ends."""
    p = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"], cwd=ROOT,
                       capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"error: --baseline {rev}: not a commit of the repository at {ROOT}")
    full = p.stdout.strip()
    where = pathlib.Path(tempfile.mkdtemp(prefix="dataflow-bench-base-"))
    try:
        git("worktree", "add", "--detach", str(where), full)
        yield M.Tree("base", where, full[:10])
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(where)], cwd=ROOT, capture_output=True)
        shutil.rmtree(where, ignore_errors=True)
        subprocess.run(["git", "worktree", "prune"], cwd=ROOT, capture_output=True)


def prepare(tree: M.Tree) -> None:
    """Check that the tree's own code is what its subprocesses import; byte-compile it and
    fill numba's cache (a fresh worktree compiles for seconds on its first run)."""
    try:
        where = M.run_py(tree, ["-c", "import dataflow, components; print(dataflow.__file__)"]).stdout.strip()
    except M.BenchError as exc:
        raise SystemExit(f"error: {tree.label} tree {tree.path}: {exc}") from None
    if not pathlib.Path(where).resolve().is_relative_to(tree.path.resolve()):
        raise SystemExit(f"error: {tree.label} tree {tree.path} imports dataflow from {where}")
    for warm in (["-m", "compileall", "-q", "dataflow", "components", "bench"],
                 [str(BENCH / "probe_steps.py"), "--duration", "1s", *M.PROBE_GRAPHS]):
        try:
            M.run_py(tree, warm)
        except M.BenchError as exc:   # the measurements will say what fails
            print(f"  warning: warming up {tree.label}: {exc}", file=sys.stderr)


# ---------------------------------------------------------------- choosing and running

def wanted(keys: tuple[str, ...], only: list[str]) -> bool:
    return not only or any(k == o or (k.endswith(".") and o.startswith(k)) or o == k.rstrip(".")
                           for k in keys for o in only)


def chosen(only: list[str]) -> list[M.Measure]:
    if not only:
        return [m for m in MEASURES if m.by_default]
    only = only + [k for o in only if o in P.RATIOS for k in P.RATIOS[o][:2]]   # a ratio: both its keys
    return [m for m in MEASURES if m.name in only or wanted(m.keys, only)
            or any(m.name in GROUPS.get(o, ()) for o in only)]


@dataclasses.dataclass
class Results:
    values: dict = dataclasses.field(default_factory=dict)   # tree -> key -> [one value a repeat]
    errors: dict = dataclasses.field(default_factory=dict)   # tree -> measure -> [messages]
    paired: dict = dataclasses.field(default_factory=dict)   # key -> [work / base within a repeat]
    notes: list = dataclasses.field(default_factory=list)    # a repeat's SIL log check: '' same

    def add_repeat(self, got: dict) -> None:
        """One repeat's {tree: {key: value}}; pairs the trees' values of the same repeat."""
        for label, per in got.items():
            for k, v in per.items():
                self.values.setdefault(label, {}).setdefault(k, []).append(v)
        if "base" in got:
            for k in got["work"].keys() & got["base"].keys():
                if got["base"][k]:
                    self.paired.setdefault(k, []).append(got["work"][k] / got["base"][k])


def run_interleaved(trees: list[M.Tree], measures: list[M.Measure], plan: M.Plan, repeats: int,
                    scratch: pathlib.Path) -> Results:
    """Every measure for every tree, N times, the trees' order alternating per repeat."""
    res = Results({t.label: {} for t in trees}, {t.label: {} for t in trees})
    for r in range(repeats):
        order = trees if r % 2 == 0 else trees[::-1]
        shared = {t.label: {} for t in trees}
        got = {t.label: {} for t in trees}
        for m in measures:
            for t in order:
                t0 = time.perf_counter()
                try:
                    got[t.label].update(m.fn(t, plan, scratch / f"{t.label}{r}", shared[t.label]))
                except M.BenchError as exc:
                    res.errors[t.label].setdefault(m.name, []).append(str(exc))
                    print(f"  error: {m.name} ({t.label}, repeat {r + 1}): {exc}", file=sys.stderr)
                    continue
                print(f"  repeat {r + 1}/{repeats} {t.label}: {m.name} {time.perf_counter() - t0:.1f} s",
                      file=sys.stderr)
        for per in got.values():   # loop_multi over each peer: the same repeat's values
            per.update(P.ratios(per))
        res.add_repeat(got)
        note = check_logs(shared, r)
        if note is not None:
            res.notes.append(note)
        shutil.rmtree(scratch, ignore_errors=True)
    return res


def check_logs(shared: dict, r: int) -> str:
    """Do both trees' SIL logs of this repeat hold the same messages? '' if so, a note if not,
    None when there are not two logs to compare."""
    logs = [s.get("sil_log") for s in shared.values()]
    if len(logs) != 2 or None in logs:
        return None
    try:
        diff = M.same_messages(*logs)
    except Exception as exc:     # noqa: BLE001 - a check, not a measurement: say it and go on
        return f"repeat {r + 1}: the SIL logs could not be compared: {type(exc).__name__}: {exc}"
    return f"repeat {r + 1}: the SIL logs differ: {diff}" if diff else ""


def run_inprocess(quick: bool, repeats: int, only: list[str]) -> tuple[dict, dict]:
    """bench/inprocess.py for the working tree: ({key: [values]}, {measure: [errors]})."""
    args = [str(BENCH / "inprocess.py"), "--repeats", str(repeats)]
    args += ["--quick"] if quick else []
    args += ["--only", ",".join(only)] if only else []
    try:
        done = M.run_py(work_tree(), args, timeout=3 * 3600)
        got = json.loads(done.stdout.strip().splitlines()[-1])
    except (M.BenchError, ValueError, IndexError) as exc:
        print(f"  error: bench/inprocess.py: {exc}", file=sys.stderr)
        return {}, {"inprocess": [str(exc)]}
    for name, errs in got["errors"].items():
        for e in errs:
            print(f"  error: {name} (work): {e}", file=sys.stderr)
    return got["values"], got["errors"]


# ---------------------------------------------------------------- the table

def med(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3g}" if abs(x) < 10 else f"{x:.1f}" if abs(x) < 1000 else f"{x:.0f}"


def span(xs: list[float]) -> str:
    return f"{fmt(min(xs))}..{fmt(max(xs))}" if xs else "-"


def ordered_keys(values: dict) -> list[str]:
    seen = {k for per in values.values() for k in per}
    known = [k for k in KEYS if k in seen]
    return known + sorted(seen - set(known))


def ratios(work: dict, base: dict) -> dict[str, float]:
    return {k: work[k] / base[k] for k in work if work.get(k) and base.get(k)}


def direction(key: str, ratio: float) -> str:
    """'better' / 'worse' beyond 5 %, else 'same', in the key's own direction."""
    gain = ratio if key_info(key)[1] == "higher" else 1 / ratio
    return "better" if gain > 1.05 else "worse" if gain < 1 / 1.05 else "same"


def verdict(key: str, of_medians: float | None, paired: float | None) -> str:
    """Both estimates' direction when they agree, else 'unclear' (the machine's drift)."""
    got = {direction(key, r) for r in (of_medians, paired) if r}
    return "" if not got else got.pop() if len(got) == 1 else "unclear"


class Table:
    """The medians, both ratios and the spreads of a Results, for printing and for JSON."""

    def __init__(self, res: Results):
        self.res = res
        self.med = {lab: {k: med(v) for k, v in per.items() if v} for lab, per in res.values.items()}
        self.has_base = "base" in self.med
        self.ratio = ratios(self.med["work"], self.med["base"]) if self.has_base else {}
        self.paired = {k: med(v) for k, v in res.paired.items() if v}

    def row(self, k: str) -> str:
        unit, better, _ = key_info(k)
        v = self.res.values
        row = f"{k:<38} {fmt(self.med['work'].get(k)):>9}"
        if self.has_base:
            r, p = self.ratio.get(k), self.paired.get(k)
            row += (f" {fmt(self.med['base'].get(k)):>9} {('%.3f' % r) if r else '-':>7}"
                    f" {('%.3f' % p) if p else '-':>7} {verdict(k, r, p):<7}")
        row += f" {span(v['work'].get(k, [])):>17}"
        if self.has_base:
            row += f" {span(v['base'].get(k, [])):>17}"
        return row + f"  {unit:<5} {better}"

    def print(self, trees: list[M.Tree], repeats: int) -> None:
        for t in trees:
            print(f"{t.label} = {t.rev} ({t.path})")
        if self.has_base:
            print(f"{repeats} repeats, the trees interleaved (order alternating), medians; ratio = median work / "
                  f"median base; paired = median over repeats of work / base within the repeat (cancels the "
                  f"machine's drift between repeats); 'better' / 'worse' beyond 5 % in the key's direction "
                  f"(rates and factors: higher; times: lower) when both ratios agree")
            head = f"{'key':<38} {'work':>9} {'base':>9} {'ratio':>7} {'paired':>7} {'':<7}"
            head += f" {'work min..max':>17} {'base min..max':>17}"
        else:
            print(f"{repeats} repeats, the measurements interleaved, medians")
            head = f"{'key':<38} {'work':>9} {'work min..max':>17}"
        print(head + "  unit  better")
        for k in ordered_keys(self.res.values):
            print(self.row(k))

    def gate_lines(self) -> list[str]:
        """The issue's no-speed-lost check: each GATE key at least 0.95x the baseline."""
        out = []
        for k in GATE:
            r, p = self.ratio.get(k), self.paired.get(k)
            if r is None or p is None:
                out.append(f"{k}: not measured on both trees")
                continue
            ok = [x >= GATE_RATIO for x in (r, p)]
            word = "ok" if all(ok) else "LOST SPEED" if not any(ok) else "unclear (the two ratios disagree: more --repeats)"
            out.append(f"{k}: {r:.3f}x the baseline (ratio of medians), {p:.3f}x (paired): {word}, "
                       f"needs >= {GATE_RATIO}")
        return out

    def summary(self, trees: list[M.Tree], repeats: int, load: dict) -> dict:
        rnd = lambda d: {k: round(x, 4) for k, x in d.items()}   # noqa: E731
        res = {"work": rnd(self.med["work"]), "work_rev": trees[0].rev}
        if self.has_base:
            notes = self.res.notes
            res.update(base=rnd(self.med["base"]), base_rev=trees[1].rev, ratio=rnd(self.ratio),
                       paired_ratio=rnd(self.paired), sil_logs_identical=(not any(notes)) if notes else None)
        rt, raw = self.med["work"].get("runtime_roundtrip_us"), self.med["work"].get("raw_zenoh_roundtrip_us")
        if rt and raw:
            res["runtime_over_raw"] = round(rt / raw, 3)
        res["samples"] = {lab: {k: [round(x, 4) for x in v] for k, v in per.items()}
                          for lab, per in self.res.values.items()}
        res.update(errors={lab: {m: len(e) for m, e in per.items()} for lab, per in self.res.errors.items() if per},
                   repeats=repeats, load=load, date=time.strftime("%Y-%m-%d %H:%M"),
                   machine=f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}")
        return res


# ---------------------------------------------------------------- main

def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="REV", help="a git revision to measure beside the working tree")
    ap.add_argument("--repeats", type=int, default=None, help="repeats per tree (default 5 with --baseline, "
                    "else 3; 2 with --quick)")
    ap.add_argument("--quick", action="store_true", help="shorter runs and 2 repeats")
    ap.add_argument("--only", default="", metavar="KEY,...", help="measure only these keys (or "
                    "measurement names, or step_us / tick_us)")
    args = ap.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        ap.error(f"--repeats: must be at least 1, got {args.repeats}")
    args.only = [o.strip() for o in args.only.split(",") if o.strip()]
    names = {m.name for m in MEASURES} | set(KEYS) | set(GROUPS) | {p.rstrip(".") for p in PREFIXES}
    bad = [o for o in args.only if o not in names and not any(o.startswith(p) for p in PREFIXES)]
    if bad:
        ap.error(f"--only: unknown key {bad[0]!r} (keys: {', '.join(sorted(names))})")
    return args


def on_signal(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def measure(args, trees: list[M.Tree]) -> int:
    reps = args.repeats or (2 if args.quick else 5 if args.baseline else 3)
    plan = M.Plan.quick() if args.quick else M.Plan()
    load = {"before": [round(x, 2) for x in os.getloadavg()]}
    for t in trees:
        print(f"preparing {t.label} ({t.rev})", file=sys.stderr)
        prepare(t)
    with tempfile.TemporaryDirectory(prefix="dataflow-bench-") as tmp:
        res = run_interleaved(trees, chosen(args.only), plan, reps, pathlib.Path(tmp))
    ip_values, ip_errors = run_inprocess(args.quick, reps, args.only)
    res.values["work"].update(ip_values)
    res.errors["work"].update(ip_errors)
    load["after"] = [round(x, 2) for x in os.getloadavg()]
    table = Table(res)
    table.print(trees, reps)
    for line in (table.gate_lines() if args.baseline else []) + [n for n in res.notes if n]:
        print(line)
    if res.notes:
        print(f"SIL logs of the two trees compared in {len(res.notes)} repeat(s): "
              f"{sum(not n for n in res.notes)} with the same messages")
    print("load average (1, 5, 15 min): {:.2f} {:.2f} {:.2f} before, {:.2f} {:.2f} {:.2f} after".format(
        *load["before"], *load["after"]))
    print(json.dumps(table.summary(trees, reps, load)))
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if started with SIGINT ignored
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    try:
        if args.baseline is None:
            return measure(args, [work_tree()])
        with baseline_tree(args.baseline) as base:
            return measure(args, [work_tree(), base])
    except KeyboardInterrupt:
        print("interrupted: the temporary worktree is removed", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
