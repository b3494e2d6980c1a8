"""A campaign's summary (``OUT/summary.md``) and figures (``OUT/figures/``): pass rates per
controller and per factor level, the worst cases with the command that reruns each, the km and
hours driven; pass/fail over the factors and the criteria metrics' distributions per controller.
"""

from __future__ import annotations

import inspect
import math
import pathlib
import shlex
from typing import Any

from .plan import Campaign

__all__ = ["write_summary", "group_of", "rerun_command"]


def group_of(row: dict) -> str:
    """What a row is compared by: its controller when the metrics say it, else its graph."""
    return str(row.get("controller") or row.get("graph"))


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def rerun_command(campaign: Campaign, row: dict, out: pathlib.Path) -> str:
    """How to run this case again, alone: its kept log reruns bit for bit; else the graph with the
    case's overrides and seed."""
    if row.get("log"):
        return f"dataflow rerun {shlex.quote(str(out / row['log']))}"
    case = next((c for c in campaign.cases() if c.index == row["index"]), None)
    if case is None:
        return ""
    sets = [f"seed={case.seed}", *case.sets] + ([f"clock.duration={case.duration}"] if case.duration else [])
    cmd = "dataflow run " + shlex.quote(case.graph) + "".join(f" --set {shlex.quote(s)}" for s in sets) + \
        " --processes single"
    return cmd + (f"  # on the graph as the campaign edits it: {', '.join(k for k, _ in case.edits)}"
                  if case.edits else "")


def _rate(rows: list[dict]) -> str:
    n = len(rows)
    p = sum(1 for r in rows if r.get("passed"))
    e = sum(1 for r in rows if r.get("error"))
    return f"{p}/{n} ({100.0 * p / n:.0f} %)" + (f", {e} error(s)" if e else "") if n else "-"


def _levels(campaign: Campaign, rows: list[dict], factor: str) -> list[tuple[str, list[dict]]]:
    """Rows per level of a grid factor or a choice (in the file's order), or per quartile of a
    drawn number."""
    axis = campaign.axis(factor)
    if axis is not None:
        return [(str(v), [r for r in rows if r.get(factor) == v]) for v in axis]
    if campaign.draws.get(factor, ("",))[0] == "choice":
        return [(str(v), [r for r in rows if r.get(factor) == v]) for v in campaign.draws[factor][1]]
    vals = sorted(x for x in (_num(r.get(factor)) for r in rows) if x is not None)
    if not vals:
        levels: dict[str, list] = {}
        for r in rows:
            levels.setdefault(str(r.get(factor)), []).append(r)
        return sorted(levels.items())
    edges = [vals[min(len(vals) - 1, int(q * len(vals)))] for q in (0.0, 0.25, 0.5, 0.75)] + [vals[-1]]
    out = []
    for i in range(4):
        lo, hi = edges[i], edges[i + 1]
        sel = [r for r in rows if (x := _num(r.get(factor))) is not None and (lo <= x < hi or (i == 3 and x == hi))]
        out.append((f"[{lo:.4g}, {hi:.4g}{']' if i == 3 else ')'}", sel))
    return out


def _tables(campaign: Campaign, rows: list[dict]) -> list[str]:
    groups = sorted({group_of(r) for r in rows})
    lines = ["## Pass rate per controller", "", "| controller | passed |", "|---|---|"]
    lines += [f"| {g} | {_rate([r for r in rows if group_of(r) == g])} |" for g in groups]
    for f in campaign.factor_names:
        lines += ["", f"## Pass rate per `{f}`", "", "| level | " + " | ".join(groups) + " |",
                  "|---" * (len(groups) + 1) + "|"]
        for level, sel in _levels(campaign, rows, f):
            lines.append(f"| {level} | " + " | ".join(_rate([r for r in sel if group_of(r) == g]) for g in groups) + " |")
    return lines


def _worst(campaign: Campaign, rows: list[dict], out: pathlib.Path, n: int = 5) -> list[str]:
    lines = []
    for c in campaign.criteria:
        bad = [r for r in rows if not r.get("error") and not c.holds(r)]
        if not bad:
            continue
        if c.test in ("below", "at_most"):
            bad.sort(key=lambda r: -(_num(r.get(c.metric)) or math.inf))
        elif c.test in ("above", "at_least"):
            bad.sort(key=lambda r: _num(r.get(c.metric)) if _num(r.get(c.metric)) is not None else -math.inf)
        lines += ["", f"### Worst on `{c.describe()}` ({len(bad)} case(s) fail it)", ""]
        for r in bad[:n]:
            fac = ", ".join(f"{k} {_fmt(r.get(k))}" for k in campaign.factor_names)
            lines.append(f"- case {r['case']} ({group_of(r)}; {fac}): {c.metric} = {_fmt(r.get(c.metric))}  ")
            lines.append(f"  `{rerun_command(campaign, r, out)}`")
    return (["## Worst cases"] + lines) if lines else []


def _fmt(v: Any) -> str:
    x = _num(v)
    return f"{x:.4g}" if x is not None else str(v)


def write_summary(campaign: Campaign, rows: list[dict], out: pathlib.Path, outcome: Any,
                  figures: bool = True) -> list[str]:
    """OUT/summary.md and OUT/figures/*.png; the notes to tell the user."""
    o = outcome.to_json()
    lines = [f"# Campaign {campaign.name}", "",
             f"`{campaign.file}`: {o['cases']} cases, {len(rows)} run: {o['passed']} passed, {o['failed']} failed, "
             f"{o['errors']} error(s); {o['km']:.1f} km and {o['sim_hours']:.2f} h simulated"
             f" in {o['wall_s']:.0f} s of this run ({o['km_per_hour']:.0f} km per hour).", ""]
    if outcome.interrupted:
        lines += ["**Interrupted**: `dataflow campaign FILE --out OUT --resume` runs the rest.", ""]
    if campaign.criteria:
        lines += ["A case passes when " + " and ".join(f"`{c.describe()}`" for c in campaign.criteria) + ".", ""]
    lines += _tables(campaign, rows) + [""] + _worst(campaign, rows, out)
    errs = [r for r in rows if r.get("error")]
    if errs:
        lines += ["", "## Errors", ""] + [f"- case {r['case']}: {r['error']}" for r in errs[:20]]
    notes = []
    if campaign.summary:
        try:
            fn = _hook(campaign)
            lines += ["", str(fn(rows, out) if _takes_out(fn) else fn(rows))]
        except Exception as exc:
            notes.append(f"summary: {campaign.summary} failed: {type(exc).__name__}: {exc}")
    if figures and rows:
        try:
            paths = _figures(campaign, rows, out / "figures")
            lines += ["", "## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in paths]
        except Exception as exc:   # the tables are the results; a figure that fails says so
            notes.append(f"figures: {type(exc).__name__}: {exc}")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    return notes


def _hook(campaign: Campaign):
    from ..resolve import resolve_name
    return resolve_name(campaign.summary, campaign.base_dir)


def _takes_out(fn) -> bool:
    """A summary hook is ``fn(rows)`` or ``fn(rows, out)`` (``out``: OUT, where the kept logs are,
    for a hook that draws figures from them or writes files of its own)."""
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return False
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return True
    return len([p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]) >= 2


def _figures(campaign: Campaign, rows: list[dict], d: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d.mkdir(parents=True, exist_ok=True)
    groups = sorted({group_of(r) for r in rows})
    paths = []
    numeric = [f for f in campaign.factor_names if any(_num(r.get(f)) is not None for r in rows)]
    if numeric:
        fx, fy = numeric[0], (numeric[1] if len(numeric) > 1 else None)
        fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups), 3.4), squeeze=False, sharey=True)
        for ax, g in zip(axes[0], groups):
            sel = [r for r in rows if group_of(r) == g]
            for ok, color, label in ((True, "tab:green", "passed"), (False, "tab:red", "failed")):
                pts = [r for r in sel if bool(r.get("passed")) == ok]
                xs = [_num(r.get(fx)) for r in pts]
                ys = [_num(r.get(fy)) if fy else 0.0 for r in pts]
                ax.scatter(xs, ys, s=10, c=color, label=label, alpha=0.7)
            ax.set_title(f"{g}: {_rate(sel)}", fontsize=9)
            ax.set_xlabel(fx, fontsize=8)
        axes[0][0].set_ylabel(fy or "", fontsize=8)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        paths.append(_save(fig, d / "pass_fail.png"))
    if campaign.factor_names and campaign.criteria:
        paths.append(_rates_figure(campaign, rows, groups, d / "pass_rates.png"))
    for c in campaign.criteria:
        if not any(_num(r.get(c.metric)) is not None for r in rows):
            continue
        fig, ax = plt.subplots(figsize=(max(4, 1.6 * len(groups)), 3.2))
        data = [[x for x in (_num(r.get(c.metric)) for r in rows if group_of(r) == g) if x is not None] for g in groups]
        ax.boxplot([v or [math.nan] for v in data], tick_labels=groups, showfliers=True)
        if c.test != "equals":
            ax.axhline(float(c.value), color="tab:red", lw=1, ls="--", label=c.describe())
            ax.legend(fontsize=7)
        ax.set_ylabel(c.metric)
        flat = [x for v in data for x in v]
        if flat and min(flat) > 0 and max(flat) / min(flat) > 1e3:   # a few runs far off: both ends readable
            ax.set_yscale("log")
        fig.tight_layout()
        paths.append(_save(fig, d / f"{c.metric}.png"))
    plt.close("all")
    return paths


def _rates_figure(campaign: Campaign, rows: list[dict], groups: list[str], path: pathlib.Path) -> pathlib.Path:
    """Pass rate per level of each factor (the summary's tables), a line per controller."""
    import matplotlib.pyplot as plt
    factors = campaign.factor_names[:6]
    fig, axes = plt.subplots(1, len(factors), figsize=(3.6 * len(factors), 3.2), squeeze=False, sharey=True)
    for ax, f in zip(axes[0], factors):
        levels = _levels(campaign, rows, f)
        for g in groups:
            ys = []
            for _, sel in levels:
                mine = [r for r in sel if group_of(r) == g]
                ys.append(100.0 * sum(1 for r in mine if r.get("passed")) / len(mine) if mine else math.nan)
            ax.plot(range(len(levels)), ys, marker="o", label=g)
        ax.set_xticks(range(len(levels)))
        ax.set_xticklabels([name for name, _ in levels], fontsize=7, rotation=20)
        ax.set_xlabel(f, fontsize=8)
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("passed [%]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: pathlib.Path) -> pathlib.Path:
    fig.savefig(path, dpi=80)
    return path
