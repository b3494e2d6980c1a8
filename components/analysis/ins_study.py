"""The tables of ``docs/ins-control.md`` (issue 13's INS-grade sensor study), from the rows of
``campaigns/ins.yaml`` (level 1) and ``campaigns/ins_level2.yaml`` (level 2)::

    dataflow campaign campaigns/ins.yaml --out logs/ins --workers 2            # 123 runs, ~3 min on 2 cores
    dataflow campaign campaigns/ins_level2.yaml --out logs/ins-l2 --workers 2  # 10 runs, ~1.5 min
    python -m components.analysis.ins_study logs/ins [logs/ins-l2]             # the table(s) again, from OUT/results.jsonl

The campaigns run every case (``graphs/sil_ins{,_pid,_flat}.yaml``, level 2
``graphs/sil_ins_level2.yaml``, with the condition's ``--set`` overrides and ``observer.seed`` =
0..4, single-process) and score each with :func:`components.analysis.report.log_metrics` (what
``dataflow report LOG --json`` prints, and more); their ``summary:`` hook is :func:`summary` here,
which lays the rows out as the table (median and worst over the seeds per condition and
controller, MFC against the issue's targets), into ``OUT/summary.md`` and alone into
``OUT/tables.md``.  A row's tags say where it goes (``condition``, ``controller``); its
``observer.seed`` factor names the seed.
"""

from __future__ import annotations

import math
import pathlib
import statistics
import sys

__all__ = ["CONDITIONS", "TARGETS", "METRICS", "study_rows", "table", "summary", "read_rows", "main"]

#: condition (a case's ``condition`` tag) -> its row label, in the table's order
CONDITIONS: dict[str, str] = {
    "mu1": "mu = 1",
    "mu0.7": "mu = 0.7",
    "mass1840": "mass 1840 kg (+15 %)",
    "latency2": "2-tick observer latency",
    "bias0.2": "accelerometer bias 0.2 m/s^2",
    "hard": "hard drive (0.84 g)",
    "clean": "noise-free sensors",
    "noise2x": "sensors twice as noisy as the filter assumes",
    "dropout": "dropouts: 1 % of ticks start a 10-tick (50 ms) gap",
    "l2_mu1": "level 2, mu = 1",
    "l2_mu0.5": "level 2, mu = 0.5",
}

#: condition -> MFC targets (metric -> upper bound) of the issue
_BASE = {"lat_abs_m": 0.08, "yaw_abs_deg": 0.6, "vx_abs_kmh": 0.25, "steer_rate_rms_dps": 6.0}
TARGETS: dict[str, dict[str, float]] = {
    "mu1": _BASE,
    "mu0.7": {**_BASE, "yaw_abs_deg": 1.0},
    "mass1840": {**_BASE, "yaw_abs_deg": 1.0},
    "latency2": {"vx_abs_kmh": 0.3},
    "bias0.2": {"lat_abs_m": 0.1},
    "hard": {"lat_abs_m": 0.38},
    # today's noise-free MFC (graphs/sil.yaml) + 10 %
    "clean": {"lat_abs_m": 0.0634 * 1.1, "yaw_abs_deg": 0.343 * 1.1, "vx_abs_kmh": 0.091 * 1.1},
    "noise2x": {},
    "dropout": {},
    "l2_mu1": {},
    "l2_mu0.5": {},
}
METRICS = ("lat_abs_m", "yaw_abs_deg", "vx_abs_kmh", "steer_rate_rms_dps")


def study_rows(rows: list[dict]) -> list[dict]:
    """Campaign rows as the table reads them: ``condition`` and ``controller`` (the tags), ``seed``
    (the observer's: the ``observer.seed`` factor; None for a case run once with the graph's),
    the metrics, and ``error`` (the run's, if it stopped; "" else)."""
    out = []
    for r in rows:
        row = {"condition": r["tag.condition"], "controller": r["tag.controller"], "seed": r.get("observer.seed"),
               "error": " ".join(str(r.get("error") or "").split())[:300]}
        row.update({k: _number(r.get(k)) for k in (*METRICS, "lost_path_at_s", "lost_path_reason", "duration_s")})
        out.append(row)
    return out


def _number(v):
    """A non-finite float that a JSON round trip made a string ('nan', 'inf') back to a float."""
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return v


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.3g}"


def _failed(r: dict) -> bool:
    return bool(r.get("error")) or r.get("lost_path_at_s") is not None


def table(rows: list[dict]) -> str:
    """Median / worst over the seeds per (condition, controller); MFC rows against the targets
    (``rows``: :func:`study_rows`)."""
    head = ("| condition | controller | seeds | e_y m (med / worst) | yaw deg | V_x km/h | "
            "steer rate RMS deg/s | lost / error | MFC target | met |")
    lines = [head, "|" + "---|" * 10]
    order = {c: i for i, c in enumerate(CONDITIONS)}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["condition"], r["controller"]), []).append(r)
    for (cond, ctl), rs in sorted(groups.items(), key=lambda kv: (order[kv[0][0]], kv[0][1] != "mfc", kv[0][1])):
        cells = []
        for k in METRICS:
            v = [r[k] for r in rs if r.get(k) is not None]
            cells.append(f"{_fmt(statistics.median(v))} / {_fmt(max(v))}" if v else "-")
        bad = [r for r in rs if _failed(r)]
        lost = ", ".join(("" if r["seed"] is None else f"seed {r['seed']}: ")
                         + (r.get("error") or f"lost at {r['lost_path_at_s']:.1f} s") for r in bad) or "-"
        tgt, met = "", ""
        if ctl == "mfc":
            t = TARGETS[cond]
            tgt = ", ".join(f"{k.split('_')[0]} <= {v:.3g}" for k, v in t.items()) or "keeps the road"
            ok = not bad and all(r.get(k) is not None and r[k] <= v for r in rs for k, v in t.items())
            met = "**yes**" if ok else "no"
        lines.append(f"| {CONDITIONS[cond]} | {ctl} | {len(rs)} | " + " | ".join(cells)
                     + f" | {lost} | {tgt} | {met} |")
    return "\n".join(lines) + "\n"


def summary(rows: list[dict], out: pathlib.Path | None = None) -> str:
    """The campaigns' ``summary:`` hook: the table (and, with ``out``, OUT/tables.md)."""
    text = table(study_rows(rows))
    if out is not None:
        (pathlib.Path(out) / "tables.md").write_text(text)
    return text


def read_rows(out: str | pathlib.Path) -> list[dict]:
    """A campaign output folder's rows, from OUT/results.jsonl, in case order (read only: a
    campaign may still be appending; a line not whole yet is skipped)."""
    import json
    rows = []
    for line in (pathlib.Path(out) / "results.jsonl").read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue
    return sorted(rows, key=lambda r: int(r["index"]))


def main(argv: list[str] | None = None) -> int:
    """Print the table of each campaign output folder given (from its results.jsonl)."""
    args = sys.argv[1:] if argv is None else argv
    if not args or any(a.startswith("-") for a in args):
        print("usage: python -m components.analysis.ins_study OUT [OUT ...]   (OUT: the --out of "
              "dataflow campaign campaigns/ins.yaml or campaigns/ins_level2.yaml)", file=sys.stderr)
        return 2
    for a in args:
        try:
            rows = read_rows(a)
        except OSError as exc:
            print(f"error: {a}: {exc.strerror}: run dataflow campaign campaigns/ins.yaml --out {a}", file=sys.stderr)
            return 1
        print(table(study_rows(rows)), end="")
    return 0

if __name__ == "__main__":
    sys.exit(main())
