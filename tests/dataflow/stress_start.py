"""Stress the multi-process start-up (a script, not a test): many short multi-process runs back
to back, optionally with the CPU loaded by busy-loop processes this script starts (and stops, by
PID), counting the runs that fail and printing each failure's error.

    python tests/stress_start.py --runs 60 --load 2 --max-minutes 10

Bounded in count (--runs) and in time (--max-minutes).  Exit status 1 when any run failed.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _burn(stop_at: float) -> None:   # a busy loop that ends by itself, should the script die
    x = 0
    while time.time() < stop_at:
        for _ in range(100_000):
            x += 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--load", type=int, default=0, help="busy-loop processes to start beside the runs")
    ap.add_argument("--max-minutes", type=float, default=10.0)
    ap.add_argument("--duration", default="0.1s", help="simulated duration of each run")
    ap.add_argument("--start-timeout", type=float, default=10.0)
    ap.add_argument("--graph", default=str(ROOT / "graphs" / "demo.yaml"))
    args = ap.parse_args(argv)

    from dataflow.graph import load_graph
    from dataflow.supervisor import run_multi

    end = time.monotonic() + args.max_minutes * 60
    ctx = mp.get_context("spawn")
    burners = [ctx.Process(target=_burn, args=(time.time() + args.max_minutes * 60 + 30,), daemon=True)
               for _ in range(args.load)]
    for b in burners:
        b.start()
    failures: list[str] = []
    done = 0
    walls: list[float] = []
    slow = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(args.runs):
                if time.monotonic() > end:
                    print(f"time budget of {args.max_minutes:g} min spent", flush=True)
                    break
                g = load_graph(args.graph, [f"clock.duration={args.duration}"])
                t = time.monotonic()
                r = run_multi(g, record_path=pathlib.Path(tmp) / f"r{i}.mcap", progress=False,
                              start_timeout=args.start_timeout)
                walls.append(time.monotonic() - t)
                done += 1
                start_s = walls[-1] - r.wall_s
                if start_s > 0.9:
                    slow += 1
                if r.status != "completed":
                    failures.append(r.error or r.status)
                    print(f"run {i}: FAILED ({walls[-1]:.1f} s): {r.error}", flush=True)
                else:
                    print(f"run {i}: ok ({walls[-1]:.2f} s, start {start_s:.2f} s)", flush=True)
    finally:
        for b in burners:
            if b.is_alive():
                b.terminate()
            b.join(5)
    walls.sort()
    med = walls[len(walls) // 2] if walls else 0.0
    print(f"{len(failures)} failure(s) in {done} run(s), {slow} slow start(s) (> 0.9 s), load {args.load}, "
          f"median wall {med:.2f} s", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
