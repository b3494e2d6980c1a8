"""Per-step cost of the SIL estimator and controllers, an old version against the current one, in one run.

    python bench/step_costs.py                 # about 2 minutes
    python bench/step_costs.py --quick         # fewer ticks and repeats
    python bench/step_costs.py --old REV --multi --repeats 5

The old ``components/{estimation,estimator,control,controllers}.py`` are read from git
(``git show REV:path``; REV defaults to 4a199dd, the last commit before the per-step work) into a
temporary package ``_old_components`` whose imports of ``components.msgs`` / ``components.reference``
point at the current ones.  Old and new then run side by side in one process, against the same
runtime and the same other components, so drift on this shared machine hits both alike: every
measurement is repeated, old and new interleaved (their order alternating), and medians are quoted.

- ``step_us``: each component's ``step`` alone [us, median over ticks, then over repeats].  The
  new components run in a graph (graphs/sil.yaml for the estimator and the model-free controller,
  sil_pid.yaml, sil_flat.yaml); on every tick the old ones step beside them as a shadow chain (the
  old estimator fed the old controller's previous command, the old controller the old estimator's
  estimate), the two timed in alternating order, and their outputs are checked byte for byte.
- ``tick_us``: ``Node.run_tick`` per component in whole runs with the old or the new types: the
  step plus the runtime's input and publish work (what ``bench/run.py`` reports as step costs).
- ``rtf_single`` / ``rtf_single_norecord`` (/ ``rtf_multi`` with ``--multi``): simulated seconds per
  wall second of graphs/sil.yaml in one process with every topic recorded / without a recorder
  (/ its worker processes), as ``bench/run.py`` and ``dataflow run`` measure them; ``replay_rtf``:
  open-loop replay of a recorded sil.yaml log through estimator + controller (bench/run.py's).
- ``logs_identical``: the logs of the old and new recorded runs hold the same messages (topic, log
  time, payload bytes), for sil.yaml, sil_pid.yaml and sil_flat.yaml.

Prints a table and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

MODULES = ("estimation", "estimator", "control", "controllers")
OLD_PKG = "_old_components"
DEFAULT_OLD = "4a199dd"
GRAPHS = {"sil": "sil.yaml", "pid": "sil_pid.yaml", "flat": "sil_flat.yaml"}


def install_old(rev: str, where: pathlib.Path) -> str:
    """Write the old modules of ``rev`` as package _old_components under ``where``; put it on
    sys.path (the supervisor hands sys.path to its workers).  Returns the full commit id."""
    full = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, check=True, capture_output=True,
                          text=True).stdout.strip()
    pkg = where / OLD_PKG
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    for m in MODULES:
        text = subprocess.run(["git", "show", f"{full}:components/{m}.py"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout
        for shared in ("msgs", "reference"):   # the same message types on both sides
            text = text.replace(f"from .{shared} import", f"from components.{shared} import")
        (pkg / f"{m}.py").write_text(text)
    sys.path.insert(0, str(where))
    return full


def graph_text(name: str, variant: str, seconds: float | None = None) -> str:
    """The text of graphs/<name> with the estimator and controller types of ``variant``, its
    data paths absolute (so the text can live anywhere)."""
    text = (ROOT / "graphs" / GRAPHS[name]).read_text()
    if variant == "old":
        for m in ("estimator", "controllers"):
            text = text.replace(f"components.{m}:", f"{OLD_PKG}.{m}:")
    text = text.replace("../data/", f"{ROOT / 'data'}/")
    if seconds is not None:
        text = text.replace("duration: 60s", f"duration: {seconds:g}s")
    return text


def load(name: str, variant: str, seconds: float | None = None):
    from dataflow.graph import parse_graph
    return parse_graph(graph_text(name, variant, seconds), file=f"{GRAPHS[name]} ({variant})",
                       base_dir=ROOT / "graphs")


def _nodes(graph):
    from dataflow.executor import Executor
    from dataflow.runtime import build_nodes
    nodes = build_nodes(graph)
    ex = Executor(nodes, graph.clock.n_ticks)
    ex.connect_local()
    for n in nodes:
        n.comp.setup()
        n.comp.reset()
    return nodes, ex


def shadow_steps(name: str, seconds: float, old) -> tuple[dict, int, int]:
    """One run of graphs/<name> (new types, no recorder) with the old components stepping beside
    the new ones.  Returns ({component: (old step ns list, new step ns list)}, ticks compared,
    outputs that differ)."""
    from dataflow.component import Inputs
    from dataflow.sample import Sample
    graph = load(name, "new", seconds).without_recorder()
    nodes, ex = _nodes(graph)
    by = {n.name: n for n in nodes}
    shadow = {}
    for cname in ("estimator", "controller"):
        if cname not in by:
            continue
        comp = by[cname].comp
        mod = old.estimator if cname == "estimator" else old.controllers
        o = getattr(mod, type(comp).__name__)(comp.name, comp.params, period_ns=comp.period_ns, seed=comp.seed)
        o.setup()
        o.reset()
        shadow[cname] = o
    times = {c: ([], []) for c in shadow}
    state = {"cmd": None, "f": None, "ticks": 0, "diff": 0}
    clock = time.perf_counter_ns

    def wrap(cname, new_step):
        o, (t_old, t_new) = shadow[cname], times[cname]

        def step(now, inputs):
            d = dict(inputs.__dict__)
            new_set = d.pop("new")
            if cname == "estimator" and "command" in d:
                d["command"] = state["cmd"]
            elif "f" in d:
                d["f"] = state["f"]
            old_inputs = Inputs(d, new_set)
            if state["ticks"] % 2:
                t0 = clock(); r_old = o.step(now, old_inputs); t1 = clock()
                r_new = new_step(now, inputs); t2 = clock()
                t_old.append(t1 - t0); t_new.append(t2 - t1)
            else:
                t0 = clock(); r_new = new_step(now, inputs); t1 = clock()
                r_old = o.step(now, old_inputs); t2 = clock()
                t_new.append(t1 - t0); t_old.append(t2 - t1)
            a = {k: v.to_bytes() for k, v in (r_old or {}).items()}
            b = {k: v.to_bytes() for k, v in (r_new or {}).items()}
            state["diff"] += a != b
            if cname == "estimator":
                state["f"] = Sample(now, 0, r_old["f"]) if r_old else None
            else:
                state["cmd"] = Sample(now, 0, r_old["command"]) if r_old else None
                state["ticks"] += 1
            return r_new
        return step

    for cname in shadow:
        by[cname].comp.step = wrap(cname, by[cname].comp.step)
    while not ex.done:
        for n in nodes:
            if n.ready() and not n.done:
                n.run_tick()
    return times, state["ticks"], state["diff"]


def tick_costs(name: str, variant: str, seconds: float) -> dict[str, float]:
    """Median ns of Node.run_tick per component over a run (bench/run.py's step_costs)."""
    graph = load(name, variant, seconds).without_recorder()
    nodes, ex = _nodes(graph)
    from loop_kit import run_tick_ns
    return {k: statistics.median(v) for k, v in run_tick_ns(nodes, ex).items()}


def rtf(name: str, variant: str, seconds: float, record: pathlib.Path | None, multi: bool = False) -> float:
    from dataflow.single import run_single
    from dataflow.supervisor import run_multi
    graph = load(name, variant, seconds)
    for attempt in range(3 if multi else 1):   # a multi-process start times out now and then here
        r = (run_multi if multi else run_single)(graph, record_path=record, progress=False)
        if r.status == "completed":
            return r.realtime_factor
        print(f"  ({variant} {name}: {r.error}; again)", file=sys.stderr)
    raise AssertionError(r.error)


def replay_rtf(log: pathlib.Path, variant: str, d: pathlib.Path) -> float:
    from dataflow.replay import replay_graph
    from dataflow.single import run_single
    through = d / f"through_{variant}.yaml"
    through.write_text(graph_text("sil", variant))
    g = replay_graph(log, through=through, replace=["vehicle", "observer", "reference"])
    r = run_single(g, record_path=d / f"replayed_{variant}.mcap", progress=False)
    assert r.status == "completed", r.error
    return r.realtime_factor


def same_messages(a: pathlib.Path, b: pathlib.Path) -> tuple[bool, int]:
    """Both logs hold the same messages: per topic, the same (log_time, payload) sequence in time
    order.  Returns (identical, messages compared)."""
    from dataflow.mcap_read import fast_messages
    ma, mb = fast_messages(a), fast_messages(b)
    if set(ma) != set(mb):
        return False, 0
    n = 0
    for topic in ma:
        xa = sorted((m[0], m[3]) for m in ma[topic])
        xb = sorted((m[0], m[3]) for m in mb[topic])
        if xa != xb:
            return False, n
        n += len(xa)
    return True, n


def med(xs):
    return statistics.median(xs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", default=DEFAULT_OLD, help="git revision of the old modules (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--seconds", type=float, default=None, help="simulated seconds per step-cost run")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--multi", action="store_true", help="also the 3-worker real-time factor")
    args = ap.parse_args(argv)
    reps = args.repeats or (2 if args.quick else 3)
    seconds = args.seconds or (10.0 if args.quick else 30.0)
    sil_seconds = 20.0 if args.quick else 53.0          # bench/run.py's sil_factor duration
    with tempfile.TemporaryDirectory() as tmp:
        d = pathlib.Path(tmp)
        full = install_old(args.old, d / "old")
        import importlib
        old = type("Old", (), {m: importlib.import_module(f"{OLD_PKG}.{m}") for m in MODULES})
        step = {}          # component label -> ([old medians], [new medians]) per repeat
        ticks = {}
        diffs, compared = 0, 0
        fac = {k: ([], []) for k in ("rtf_single", "rtf_single_norecord", "replay_rtf")
               + (("rtf_multi",) if args.multi else ())}
        identical, n_msgs = {}, {}
        labels = {"sil": {"estimator": "estimator", "controller": "mfc"},
                  "pid": {"controller": "pid"}, "flat": {"controller": "flat"}}
        for r in range(reps):
            order = ("old", "new") if r % 2 == 0 else ("new", "old")
            for g in GRAPHS:
                times, n, bad = shadow_steps(g, seconds, old)
                compared += n
                diffs += bad
                for cname, (t_old, t_new) in times.items():
                    lab = labels[g][cname]
                    so, sn = step.setdefault(lab, ([], []))
                    so.append(med(t_old) / 1e3)
                    sn.append(med(t_new) / 1e3)
                for v in order:
                    c = tick_costs(g, v, seconds)
                    for cname, ns in c.items():
                        lab = labels[g].get(cname, cname if g == "sil" else None)
                        if lab is None:
                            continue
                        ticks.setdefault(lab, ([], []))[0 if v == "old" else 1].append(ns / 1e3)
            for v in order:
                i = 0 if v == "old" else 1
                log = d / f"sil_{v}.mcap"
                fac["rtf_single"][i].append(rtf("sil", v, sil_seconds, log))
                fac["rtf_single_norecord"][i].append(rtf("sil", v, sil_seconds, None))
                if args.multi:
                    fac["rtf_multi"][i].append(rtf("sil", v, sil_seconds, d / f"multi_{v}.mcap", multi=True))
                fac["replay_rtf"][i].append(replay_rtf(log, v, d))
            if r == 0:
                for g in GRAPHS:
                    logs = {}
                    for v in ("old", "new"):
                        logs[v] = d / f"full_{g}_{v}.mcap"
                        rtf(g, v, 60.0, logs[v])
                    identical[g], n_msgs[g] = same_messages(logs["old"], logs["new"])
    res = {
        "old": full[:12],
        "repeats": reps,
        "step_us": {k: {"old": round(med(o), 2), "new": round(med(n), 2), "ratio": round(med(o) / med(n), 2)}
                    for k, (o, n) in step.items()},
        "tick_us": {k: {"old": round(med(o), 2), "new": round(med(n), 2), "ratio": round(med(o) / med(n), 2)}
                    for k, (o, n) in ticks.items()},
        **{k: {"old": round(med(o), 1), "new": round(med(n), 1), "ratio": round(med(n) / med(o), 3)}
           for k, (o, n) in fac.items()},
        "shadow_ticks_compared": compared,
        "shadow_outputs_differing": diffs,
        "logs_identical": identical,
        "log_messages_compared": n_msgs,
    }
    print(f"old = {full[:12]} (git), new = working tree; {reps} interleaved repeats, medians")
    print(f"{'metric':<34} {'old':>9} {'new':>9} {'ratio':>7}   (old/new for costs, new/old for speeds)")
    for group, unit in (("step_us", "us"), ("tick_us", "us")):
        for k, v in res[group].items():
            print(f"{group + '.' + k:<34} {v['old']:>9.2f} {v['new']:>9.2f} {v['ratio']:>7.2f}   {unit}")
    for k in fac:
        v = res[k]
        print(f"{k:<34} {v['old']:>9.1f} {v['new']:>9.1f} {v['ratio']:>7.3f}   x real time")
    print(f"shadow outputs compared byte for byte: {compared} ticks, {diffs} differing")
    for g, ok in identical.items():
        print(f"logs of graphs/{GRAPHS[g]}, old vs new: {'identical' if ok else 'DIFFERENT'} "
              f"({n_msgs[g]} messages)")
    print(json.dumps(res))
    return 0 if diffs == 0 and all(identical.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
