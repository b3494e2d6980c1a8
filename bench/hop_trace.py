"""Where a hop's microseconds go: a two-process ping-pong (bench/loop_kit.py's Ping and Pong, one
in each worker, 1 ms ticks in sim mode) run with a traced copy of a tree's worker.

    python bench/hop_trace.py [--tree TREE] [--ticks 10000] [--runs 2]

The tree (this one by default) is copied to a temporary folder and its ``dataflow/worker.py``
patched there (the checkout is not touched): the link callback stamps ``perf_counter_ns`` at its
entry, once the lock is held, after the frames are delivered and at its end, and the link's flush
before and after zenoh's put. Each worker writes its stamps at exit; the segments' medians over
the hops are printed per worker: the lock and ``to_bytes``, the delivery, the executor's sweep up
to the put, the put, what follows it, and the wait for the peer (from the end of one hop to the
entry of the next). A patch that no longer applies (the worker changed) fails with the anchor it
did not find. Last line of stdout: one JSON object {worker pid: {segment: median us}}.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile

from measures import PINGPONG   # the ping-pong graph bench/run.py's pingpong runs

ROOT = pathlib.Path(__file__).resolve().parent.parent

PATCHES = [  # (anchor in dataflow/worker.py, what replaces it)
    ("""        def on_batch(zs) -> None:
            try:
                buf = zs.payload.to_bytes()
                with self.lock:
                    self._deliver_batch(buf, zs)
                    self._advance()""",
     """        def on_batch(zs) -> None:
            _T.append(_pc())
            try:
                buf = zs.payload.to_bytes()
                with self.lock:
                    _T.append(_pc())
                    self._deliver_batch(buf, zs)
                    _T.append(_pc())
                    self._advance()
                    _T.append(_pc())"""),
    ("""        if f:
            self.put(f[0] if len(f) == 1 else b"".join(f))""",
     """        if f:
            _T.append(-_pc())
            self.put(f[0] if len(f) == 1 else b"".join(f))
            _T.append(-_pc())"""),
    ("""_Q = struct.Struct("<q")""",
     """_Q = struct.Struct("<q")
import time as _time
_pc = _time.perf_counter_ns
_T: list = []


def _dump():
    with open(os.path.join(os.environ["HOP_TRACE_DIR"], f"hop_{os.getpid()}.txt"), "w") as f:
        f.write(" ".join(map(str, _T)))"""),
    ("""    os._exit(code)""", """    _dump()
    os._exit(code)"""),
]

SEGMENTS = ("lock+to_bytes", "deliver", "sweep_to_put", "put", "after_put", "wait_for_peer")


def traced_copy(tree: pathlib.Path, into: pathlib.Path) -> pathlib.Path:
    dst = into / "tree"
    shutil.copytree(tree / "dataflow", dst / "dataflow", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(tree / "bench", dst / "bench", ignore=shutil.ignore_patterns("__pycache__", "*.png"))
    if (tree / "components").is_dir():
        shutil.copytree(tree / "components", dst / "components", ignore=shutil.ignore_patterns("__pycache__"))
    w = dst / "dataflow" / "worker.py"
    text = w.read_text()
    for anchor, new in PATCHES:
        if anchor not in text:
            raise SystemExit(f"{tree / 'dataflow' / 'worker.py'}: the trace patch no longer applies "
                             f"(not found: {anchor.strip().splitlines()[0]!r})")
        text = text.replace(anchor, new, 1)
    w.write_text(text)
    return dst


def segments(stamps: list[int]) -> dict[str, list[float]]:
    """Per hop: entry, locked, delivered, [-put start, -put end], end (us per segment)."""
    out: dict[str, list[float]] = {k: [] for k in SEGMENTS}
    i, last_end = 0, None
    while i + 3 < len(stamps):
        if stamps[i] < 0:
            i += 1
            continue
        e, lk, d = stamps[i:i + 3]
        j, puts = i + 3, []
        while j < len(stamps) and stamps[j] < 0:
            puts.append(-stamps[j])
            j += 1
        if j >= len(stamps) or not (e <= lk <= d):
            break
        end = stamps[j]
        out["lock+to_bytes"].append((lk - e) / 1e3)
        out["deliver"].append((d - lk) / 1e3)
        if len(puts) >= 2:
            out["sweep_to_put"].append((puts[0] - d) / 1e3)
            out["put"].append((puts[1] - puts[0]) / 1e3)
            out["after_put"].append((end - puts[1]) / 1e3)
        if last_end is not None:
            out["wait_for_peer"].append((e - last_end) / 1e3)
        last_end = end
        i = j + 1
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", type=pathlib.Path, default=ROOT, help="the checkout to trace (default: this one)")
    ap.add_argument("--ticks", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=2)
    a = ap.parse_args(argv)
    if not (a.tree / "dataflow" / "worker.py").is_file():
        ap.error(f"--tree {a.tree}: not a dataflow checkout (no dataflow/worker.py)")
    if a.ticks < 10 or a.runs < 1:
        ap.error("--ticks: at least 10; --runs: at least 1")
    result: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        tree = traced_copy(a.tree.resolve(), tmp)
        graph = tmp / "pingpong.yaml"
        graph.write_text(PINGPONG.format(ticks=a.ticks))
        for r in range(a.runs):
            out = tmp / f"run{r}"
            out.mkdir()
            env = dict(os.environ, PYTHONPATH=str(tree), HOP_TRACE_DIR=str(out))
            p = subprocess.run([sys.executable, "-m", "dataflow", "run", str(graph)], cwd=tree, env=env,
                               capture_output=True, text=True, timeout=600)
            if p.returncode != 0:
                lines = (p.stderr or p.stdout).strip().splitlines()
                raise SystemExit(f"the traced run failed: {lines[-1] if lines else p.returncode}")
            print(f"# run {r + 1}: {p.stdout.strip().splitlines()[-1]}", file=sys.stderr)
            for f in sorted(out.glob("hop_*.txt")):
                seg = segments([int(x) for x in f.read_text().split()])
                med = {k: round(statistics.median(v), 2) for k, v in seg.items() if v}
                result[f"run{r + 1}/{f.stem[4:]}"] = med
                print(f"run {r + 1}, worker {f.stem[4:]}: {len(seg['deliver'])} hops; "
                      + ", ".join(f"{k} {v:.1f}" for k, v in med.items()) + " us (medians)")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
