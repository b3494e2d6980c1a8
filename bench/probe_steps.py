"""Time every component's step() in single-process runs of graphs, in whichever tree PYTHONPATH
names.  It wraps the ``step`` of the classes each graph names (``type: module:Class``) and runs
the command line (``python -m dataflow run GRAPH --single-process --no-record``) in this
process, so it needs nothing of dataflow but its command line and ``Component.step``.

    PYTHONPATH=TREE python bench/probe_steps.py [--duration 20s] graphs/sil.yaml [GRAPH ...]

Prints the runs' own output, then as its last line one JSON object: component -> median step
[us] for the first graph; "<graph stem>.<component>" for a later graph's components whose type
the first graph does not have.  bench/measures.py (step_costs) runs it for each tree.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import pathlib
import runpy
import statistics
import sys
import time

import yaml


def component_types(graph: pathlib.Path) -> dict[str, str]:
    """name -> "module:Class" of the graph's components."""
    data = yaml.safe_load(graph.read_text())
    return {name: spec["type"] for name, spec in (data.get("components") or {}).items()}


def load_class(spec: str) -> type:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


@contextlib.contextmanager
def timed_steps(classes: dict[str, type]):
    """While inside, each class's step() appends its duration [ns] to the yielded lists."""
    sinks = {label: [] for label in classes}
    saved = {}
    for label, cls in classes.items():
        saved[cls] = cls.__dict__.get("step")
        cls.step = _timer(cls.step, sinks[label])
    try:
        yield sinks
    finally:
        for cls, own in saved.items():
            if own is None:
                del cls.step
            else:
                cls.step = own


def _timer(step, sink: list):
    clock = time.perf_counter_ns

    def timed(self, *args, **kw):
        t0 = clock()
        try:
            return step(self, *args, **kw)
        finally:
            sink.append(clock() - t0)
    return timed


def run_cli(argv: list[str]) -> None:
    """``python -m dataflow ARGV`` in this process; SystemExit on a non-zero exit."""
    sys.argv = ["dataflow", *argv]
    try:
        runpy.run_module("dataflow", run_name="__main__", alter_sys=True)
    except SystemExit as e:
        if e.code not in (None, 0):
            raise SystemExit(f"probe_steps: `dataflow {' '.join(argv)}` exited {e.code}") from None


def probe(graph: pathlib.Path, duration: str, skip_types: set[str], prefix: str) -> dict[str, float]:
    types = {n: t for n, t in component_types(graph).items() if t not in skip_types}
    by_type: dict[str, list[str]] = {}
    for n, t in types.items():
        by_type.setdefault(t, []).append(n)
    classes = {prefix + "+".join(names): load_class(t) for t, names in by_type.items()}
    with timed_steps(classes) as sinks:
        run_cli(["run", str(graph), "--duration", duration, "--no-record", "--single-process"])
    return {label: round(statistics.median(ns) / 1e3, 3) for label, ns in sinks.items() if ns}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("graphs", nargs="+", type=pathlib.Path)
    ap.add_argument("--duration", default="20s", help="simulated duration of each run")
    args = ap.parse_args(argv)
    first = set(component_types(args.graphs[0]).values())
    found = probe(args.graphs[0], args.duration, set(), "")
    for g in args.graphs[1:]:
        found.update(probe(g, args.duration, first, g.stem + "."))
    print(json.dumps(found))
    return 0


if __name__ == "__main__":
    sys.exit(main())
