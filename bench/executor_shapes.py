"""The executor alone, in process (no zenoh, no clock): the runtime's cost a tick for a few graph
shapes of trivial components, and a replay player's, for this tree or two trees alternated.

    python bench/executor_shapes.py                       # this tree, 5 runs a shape
    python bench/executor_shapes.py --against TREE        # TREE (a checkout) and this tree,
                                                          # alternated, each in a fresh process
    python bench/executor_shapes.py --repeats 7 --only chain50,player

Shapes: ``chain50`` (a source and 50 relays, one topic each: ns a node-tick), ``fan10x10`` (a
source and 10 relays of 10 topics: ns a node-tick), ``burst8`` (8 samples a tick into 8 fifo
inputs: ns a tick), ``pingpong`` (two components in lockstep through a delayed edge, one tick at
a time: ns a tick), ``player`` (one replay player of a 60 s SIL log's ``vehicle/state``: us a
tick, blocks of the log read as it goes; the log is recorded once into a temporary folder).
Each figure is a median of ``--repeats`` runs in one process; with ``--against`` the two trees'
processes alternate and ``paired`` is the median over rounds of this tree / the other tree, so
machine drift between rounds cancels (on this machine kind a figure alone swings 2x within an
hour). Only ``dataflow.executor`` (``Node``, ``InBuffer``, ``Executor``), ``dataflow.replay``
(``Player``) and ``bench/scaling_kit.py``, ``bench/loop_kit.py`` are used. Last line of stdout:
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHAPES = ("chain50", "fan10x10", "burst8", "pingpong", "player")


def _kit(tree: pathlib.Path):
    for path in (str(tree / "bench"), str(tree)):
        if path not in sys.path[:2]:
            sys.path.insert(0, path)
    from dataflow.executor import Executor, InBuffer, Node
    import loop_kit
    import scaling_kit
    return Executor, InBuffer, Node, scaling_kit, loop_kit


def _relays(S, Node, InBuffer, n: int, k: int, ticks: int) -> list:
    src_cls, relay_cls = getattr(S, f"Source{k}"), getattr(S, f"Relay{k}")
    src = src_cls("s", src_cls.Params())
    src.reset()
    nodes, prev = [Node(src, 1, [], ticks, 1000)], "s"
    for i in range(n):
        r = relay_cls(f"r{i}", relay_cls.Params())
        r.reset()
        nodes.append(Node(r, 1, [InBuffer(f"i{j}", f"{prev}/o{j}", "latest") for j in range(k)], ticks, 1000))
        prev = f"r{i}"
    return nodes


def _drive(Executor, nodes: list, ticks: int, step: int) -> float:
    ex = Executor(nodes, ticks)
    ex.connect_local()
    t0, horizon = time.perf_counter(), 0
    while not ex.done:
        horizon += step
        ex.run_ready(horizon)
    return time.perf_counter() - t0


def shape_ns(tree: pathlib.Path, shape: str, log: str | None) -> float:
    """One run of ``shape`` in this process: ns (us for ``player``) a unit, as the docstring says."""
    Executor, InBuffer, Node, S, L = _kit(tree)
    from dataflow import Component
    if shape == "chain50":
        return _drive(Executor, _relays(S, Node, InBuffer, 50, 1, 20_000), 20_000, 64) / 20_000 / 51 * 1e9
    if shape == "fan10x10":
        return _drive(Executor, _relays(S, Node, InBuffer, 10, 10, 4_000), 4_000, 64) / 4_000 / 11 * 1e9
    if shape == "burst8":
        class Sink(Component):
            def step(self, now, inputs):
                return None
        b = L.Burst("burst", L.Burst.Params())
        b.reset()
        ins = [InBuffer(f"burst/o{i}", f"burst/o{i}", "fifo") for i in range(8)]
        nodes = [Node(b, 1, [], 20_000, 1000), Node(Sink("rec", Sink.Params()), 1, ins, 20_000, 1000)]
        return _drive(Executor, nodes, 20_000, 64) / 20_000 * 1e9
    if shape == "pingpong":
        ping, pong = L.Ping("ping", L.Ping.Params()), L.Pong("pong", L.Pong.Params())
        nodes = [Node(ping, 1, [InBuffer("back", "pong/out", "latest", delay=1)], 50_000, 1000),
                 Node(pong, 1, [InBuffer("inp", "ping/out", "latest")], 50_000, 1000)]
        return _drive(Executor, nodes, 50_000, 1) / 50_000 * 1e9
    if shape == "player":
        from dataflow.params import build_params
        from dataflow.replay import Player
        params = build_params(Player.Params, {"log": log, "topics": {"state": "vehicle/state"},
                                              "period_ns": 5_000_000})
        _, outs = Player.ports_for(params)
        p = Player("vehicle", params)
        p.outputs_spec, p.period_ns = outs, 5_000_000
        p.setup()
        p.reset()
        t0 = time.perf_counter()
        for k in range(12_000):
            p.step(k * 5_000_000, None)
        return (time.perf_counter() - t0) / 12_000 * 1e6
    raise SystemExit(f"unknown shape {shape!r} (known: {', '.join(SHAPES)})")


def child(tree: pathlib.Path, shapes: list[str], repeats: int, log: str | None) -> dict[str, float]:
    """Run in a fresh process: the median of ``repeats`` runs of each shape."""
    return {s: statistics.median(shape_ns(tree, s, log) for _ in range(repeats)) for s in shapes}


def _in_fresh_process(tree: pathlib.Path, shapes: list[str], repeats: int, log: str | None) -> dict:
    code = ("import json, pathlib, sys; sys.path.insert(0, sys.argv[1]); import executor_shapes as E; "
            "print(json.dumps(E.child(pathlib.Path(sys.argv[2]), sys.argv[3].split(','), int(sys.argv[4]), "
            "sys.argv[5] or None)))")
    p = subprocess.run([sys.executable, "-c", code, str(ROOT / "bench"), str(tree), ",".join(shapes),
                        str(repeats), log or ""], capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, PYTHONPATH=str(tree)))
    if p.returncode != 0:
        lines = (p.stderr or p.stdout).strip().splitlines()
        raise SystemExit(f"{tree}: {lines[-1] if lines else f'exit {p.returncode}'}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def _record_log(folder: pathlib.Path) -> str:
    """60 s of graphs/sil.yaml, single process, recorded by this tree (for the player)."""
    log = folder / "sil.mcap"
    p = subprocess.run([sys.executable, "-m", "dataflow", "run", str(ROOT / "graphs" / "sil.yaml"),
                        "--processes", "single", "--duration", "60s", "--record", str(log)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    if p.returncode != 0:
        raise SystemExit(f"recording the player's log failed: {(p.stderr or p.stdout).strip().splitlines()[-1:]}")
    return str(log)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", type=pathlib.Path, metavar="TREE", help="another checkout, alternated with this one")
    ap.add_argument("--repeats", type=int, default=5, help="runs a shape in one process (median), and rounds")
    ap.add_argument("--only", default=",".join(SHAPES), metavar="SHAPE,...", help=f"of {', '.join(SHAPES)}")
    a = ap.parse_args(argv)
    shapes = [s.strip() for s in a.only.split(",") if s.strip()]
    bad = [s for s in shapes if s not in SHAPES]
    if bad or a.repeats < 1:
        ap.error(f"--only: unknown shape(s) {', '.join(bad)} (known: {', '.join(SHAPES)})" if bad
                 else "--repeats: at least 1")
    if a.against is not None and not (a.against / "dataflow" / "executor.py").is_file():
        ap.error(f"--against {a.against}: not a dataflow checkout (no dataflow/executor.py)")
    trees = [ROOT] + ([a.against.resolve()] if a.against else [])
    with tempfile.TemporaryDirectory() as d:
        log = _record_log(pathlib.Path(d)) if "player" in shapes else None
        rounds = a.repeats if a.against else 1
        got: dict[str, list[dict]] = {str(t): [] for t in trees}
        for r in range(rounds):
            for t in (trees if r % 2 == 0 else trees[::-1]):
                got[str(t)].append(_in_fresh_process(t, shapes, a.repeats if not a.against else 3, log))
                print(f"# round {r + 1}/{rounds} {t}: "
                      + ", ".join(f"{s} {v:.1f}" for s, v in got[str(t)][-1].items()), file=sys.stderr, flush=True)
    unit = {s: ("us a tick" if s == "player" else "ns a node-tick" if s in ("chain50", "fan10x10") else "ns a tick")
            for s in shapes}
    out: dict = {"shapes": {}, "unit": unit, "trees": [str(t) for t in trees]}
    print(f"{'shape':10s} {'this tree':>12s}" + (f" {'other':>12s} {'paired':>8s}" if a.against else "") + "  unit")
    for s in shapes:
        mine = [g[s] for g in got[str(ROOT)]]
        row = {"this": statistics.median(mine)}
        line = f"{s:10s} {row['this']:12.1f}"
        if a.against:
            other = [g[s] for g in got[str(trees[1])]]
            row["other"] = statistics.median(other)
            row["paired_other_over_this"] = statistics.median(o / m for o, m in zip(other, mine))
            line += f" {row['other']:12.1f} {row['paired_other_over_this']:8.3f}"
        out["shapes"][s] = row
        print(line + f"  {unit[s]}")
    if a.against:
        print("(paired: the other tree's time over this tree's, median over rounds; > 1: this tree is faster)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
