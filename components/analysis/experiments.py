"""Every SIL case of ``docs/results.md``, run, tabulated and plotted with one command::

    python -m components.analysis.experiments [--out logs/experiments] [--jobs 2] [--only main,hard,tau,sens]
                                     [--figures docs/figures]

Each case is one run of ``graphs/sil.yaml`` (MFC), ``graphs/sil_pid.yaml`` or
``graphs/sil_flat.yaml`` with ``--set`` overrides, through :func:`dataflow.runtime.run_single`,
recorded to ``OUT/logs/<case>.mcap`` (so ``dataflow report`` reads any of them again).  The
numbers come from :func:`components.analysis.report.metrics`; the tables go to ``OUT/tables.md``, every
case's numbers to ``OUT/results.json``, the figures to ``--figures`` (default ``OUT/figures``).

Groups:

- ``main``: PID / flat / MFC at mu = 1, 0.7, 0.5, 0.3 on the normal drive (the paper's table);
- ``hard``: the same three at mu = 1 and 0.7 on the hard drive (``data/reference_drive_hard.mcap``);
- ``tau``: MFC at mu = 1, lateral window tau_lat and longitudinal window tau_long swept over
  15, 25, 50, 100, 250 ms, without noise and with observer noise (``NOISE``);
- ``sens``: tuning sensitivity (flatness outer loop damped, no position loop; MFC alpha; the
  earlier PID retune and the paper's PID gains; the MFC without the speed preview).

About 60 runs of 48-60 simulated seconds, 1.5-2 s each: under a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

ROOT = pathlib.Path(__file__).resolve().parents[2]
GRAPHS = {"mfc": ROOT / "graphs" / "sil.yaml", "pid": ROOT / "graphs" / "sil_pid.yaml",
          "flat": ROOT / "graphs" / "sil_flat.yaml"}
#: The hard drive (profile 0.8 g, recorded peak 0.84 g, lap 48.5 s, start speed 30 m/s).
HARD = ("reference.source=../data/reference_drive_hard.mcap", "vehicle.vx0=30.0", "clock.duration=48s")
#: Observer noise cases (standard deviations; white, per tick, see components/observer.py).
#: "all": a good RTK-GNSS/INS: 1 cm position, 1 mrad angles, 1 cm/s speeds, 1 mrad/s rates
#: (and wheel speeds), 0.05 m/s^2 accelerations.
NOISE = {
    "none": (),
    "pos 1 mm": ("observer.noise.position=0.001",),
    "pos 1 cm": ("observer.noise.position=0.01",),
    "all channels": ("observer.noise.position=0.01", "observer.noise.angle=0.001",
                     "observer.noise.speed=0.01", "observer.noise.rate=0.001",
                     "observer.noise.accel=0.05"),
}
#: The longitudinal sweep's noise: the speed channel that F1 differentiates.
NOISE_LONG = {"none": (), "speed 1 cm/s": ("observer.noise.speed=0.01",)}
TAUS = (0.015, 0.025, 0.05, 0.1, 0.25)
MUS = (1.0, 0.7, 0.5, 0.3)


@dataclass(frozen=True)
class Case:
    name: str
    kind: str                      # mfc | pid | flat (which graph)
    sets: tuple[str, ...] = ()
    group: str = "main"
    label: str = ""
    info: dict = field(default_factory=dict, compare=False, hash=False)


def cases(groups: set[str]) -> list[Case]:
    out: list[Case] = []
    if "main" in groups:
        for mu in MUS:
            for k in ("pid", "flat", "mfc"):
                out.append(Case(f"{k}_mu{mu:g}", k, (f"vehicle.mu={mu}",), "main", info={"mu": mu}))
    if "hard" in groups:
        for mu in (1.0, 0.7):
            for k in ("pid", "flat", "mfc"):
                out.append(Case(f"hard_{k}_mu{mu:g}", k, HARD + (f"vehicle.mu={mu}",), "hard",
                                info={"mu": mu}))
    if "tau" in groups:
        for nname, nsets in NOISE.items():
            for tau in TAUS:
                out.append(Case(f"tau_lat{tau * 1000:g}ms_{nname.replace(' ', '')}", "mfc",
                                (f"estimator.tau_lat={tau}",) + nsets, "tau_lat",
                                info={"tau": tau, "noise": nname}))
        for nname, nsets in NOISE_LONG.items():
            for tau in TAUS:
                out.append(Case(f"tau_long{tau * 1000:g}ms_{nname.replace(' ', '').replace('/', '')}",
                                "mfc", (f"estimator.tau_long={tau}",) + nsets, "tau_long",
                                info={"tau": tau, "noise": nname}))
    if "sens" in groups:
        s = [
            ("flat_damped", "flat", ("controller.position.kd=2.76",),
             "flat, outer loop zeta = 1 (kp 1.9, kd 2.76)"),
            ("flat_fast", "flat", ("controller.poles.lateral=12", "controller.position.kd=2.76"),
             "flat, zeta = 1, inner triple pole at 12 rad/s"),
            ("flat_nopos", "flat", ("controller.position.kp=0", "controller.position.kd=0",
                                    "controller.poles.lateral=4"),
             "flat as in the paper: no position loop, poles 2 / 4 rad/s"),
            ("flat_p4", "flat", ("controller.poles.lateral=4",), "flat, inner triple pole at 4 rad/s"),
            ("flat_exact_c", "flat", ("controller.vehicle.cf=100000.0", "controller.vehicle.cr=100000.0"),
             "flat, nominal stiffnesses = the plant's at static load (1e5 N/rad)"),
            ("mfc_alpha1", "mfc", ("controller.lateral.alpha=1.0", "estimator.alpha_lat=1.0"),
             "MFC, lateral alpha 1.0 (matched to the plant's 1.09 per deg)"),
            ("mfc_swrad", "mfc", ("controller.lateral.alpha=0.5454", "estimator.alpha_lat=0.5454"),
             "MFC, alpha 1.95 per steering-wheel rad (= 0.545 per road-wheel deg)"),
            ("mfc_nolead", "mfc", ("reference.lead=0", "estimator.input_delay_long=0"),
             "MFC without the speed preview and input alignment"),
            ("mfc_tau_paper", "mfc", ("estimator.tau_lat=0.025", "estimator.tau_long=0.05"),
             "MFC, the earlier windows (tau_lat 25 ms, tau_long 50 ms)"),
            ("pid_slow", "pid", ("controller.lateral.kp=2.336", "controller.lateral.ki=0.539",
                                 "controller.lateral.kd=2.072", "controller.lateral.tf=0.05"),
             "PID, first lateral retune (wn 1.4, zeta 0.7: Kp 2.34, Ki 0.54, Kd 2.07)"),
            ("pid_fast", "pid", ("controller.lateral.kp=110.008", "controller.lateral.ki=45.837",
                                 "controller.lateral.kd=37.128"),
             "PID, twice the bandwidth (wn 10, zeta 2: Kp 110, Ki 45.8, Kd 37.1)"),
            ("pid_paper_speed", "pid", ("controller.longitudinal.kp=1.51", "controller.longitudinal.ki=0.75",
                                        "controller.longitudinal.kd=0.52", "controller.longitudinal.tf=0.05"),
             "PID, the paper's speed gains (Kp 1.51, Ki 0.75, Kd 0.52)"),
            ("pid_paper_lateral", "pid", ("controller.lateral.kp=0.95", "controller.lateral.ki=46",
                                          "controller.lateral.kd=0.36", "controller.lateral.tf=0.05"),
             "PID, the paper's lateral gains (Kp 0.95, Ki 46, Kd 0.36)"),
        ]
        noisy = NOISE["all channels"]
        s += [
            ("noise_pid", "pid", noisy, "PID, observer noise (all channels)"),
            ("noise_pid_kin", "pid", noisy + ("controller.lateral.derivative=kinematic",),
             "PID, derivative from the measured velocities, observer noise (all channels)"),
            ("noise_flat", "flat", noisy, "flat, observer noise (all channels)"),
            ("noise_mfc", "mfc", noisy, "MFC (tau_lat 15 ms), observer noise (all channels)"),
            ("noise_mfc250", "mfc", noisy + ("estimator.tau_lat=0.25", "estimator.tau_long=0.05"),
             "MFC, tau_lat 250 ms / tau_long 50 ms, observer noise (all channels)"),
        ]
        for mu in (1.0, 0.7):
            for name, k, sets, label in s:
                if mu == 0.7 and name.startswith(("pid_paper", "mfc_tau", "mfc_nolead", "pid_slow", "noise")):
                    continue
                out.append(Case(f"sens_{name}_mu{mu:g}", k, sets + (f"vehicle.mu={mu}",), "sens",
                                label=label, info={"mu": mu}))
    return out


def run_case(case: Case, logdir: pathlib.Path) -> dict:
    """Run one case (recorded) and return its metrics plus the case's description."""
    from dataflow.graph import load_graph
    from dataflow.single import run_single

    from .report import load_run, metrics

    log = logdir / f"{case.name}.mcap"
    try:
        g = load_graph(GRAPHS[case.kind], list(case.sets))
    except Exception as exc:  # GraphError does not cross a process pool (pickling)
        raise RuntimeError(f"case {case.name}: {exc}") from None
    t0 = time.perf_counter()
    res = run_single(g, record_path=log, progress=False)
    m = metrics(load_run(log))
    m.update(case=case.name, group=case.group, label=case.label, sets=list(case.sets),
             status=res.status, wall_s=round(time.perf_counter() - t0, 2), **case.info)
    return m


# ----------------------------------------------------------------------------- tables

def fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}g}" if abs(x) < 1000 else f"{x:.0f}"


def _lost(m):
    return "-" if m["lost_path_at_s"] is None else f"**{m['lost_path_at_s']:.1f} s**"


def tau_table(ms: list[dict], group: str) -> str:
    """One row per (noise, tau): the error, the actuator activity, when the path is lost."""
    rows = [m for m in ms if m["group"] == group]
    if group == "tau_lat":
        head = ["observer noise", "tau_lat ms", "e_y m", "yaw deg", "V_x km/h", "steer rate RMS deg/s", "lost"]
        cell = lambda m: [fmt(m["lat_abs_m"]), fmt(m["yaw_abs_deg"]), fmt(m["vx_abs_kmh"]),  # noqa: E731
                          fmt(m["steer_rate_rms_dps"]), _lost(m)]
    else:
        head = ["observer noise", "tau_long ms", "V_x km/h", "V_x %", "torque rate RMS kN.m/s", "e_y m", "lost"]
        cell = lambda m: [fmt(m["vx_abs_kmh"]), fmt(m["vx_pct"]), fmt(m["torque_rate_rms_knms"]),  # noqa: E731
                          fmt(m["lat_abs_m"]), _lost(m)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in dict.fromkeys(m["noise"] for m in rows):
        for m in sorted((m for m in rows if m["noise"] == n), key=lambda m: m["tau"]):
            lines.append("| " + " | ".join([n, f"{m['tau'] * 1000:g}"] + cell(m)) + " |")
    return "\n".join(lines)


def sens_table(ms: list[dict]) -> str:
    cols = ["case", "mu", "V_x km/h", "yaw deg", "e_y m", "e_y vs drive m", "steer rate RMS deg/s", "lost"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for m in ms:
        lines.append("| " + " | ".join([m["label"] or m["case"], f"{m['mu']:g}", fmt(m["vx_abs_kmh"]),
                                        fmt(m["yaw_abs_deg"]), fmt(m["lat_abs_m"]), fmt(m["lat_vs_drive_m"]),
                                        fmt(m["steer_rate_rms_dps"]), _lost(m)]) + " |")
    return "\n".join(lines)


def lost_list(ms: list[dict]) -> str:
    out = []
    for m in ms:
        if m["lost_path_at_s"] is not None:
            out.append(f"- {m['case']}: {m['controller']}, mu = {m['mu']:g}, loses the path at "
                       f"t = {m['lost_path_at_s']:.2f} s ({m['lost_path_reason']})")
    return "\n".join(out) or "- none"


def tables(ms: list[dict]) -> str:
    from .report import paper_table

    parts = []
    main = [m for m in ms if m["group"] == "main"]
    if main:
        parts += ["## Maximum normalized errors, normal drive (%; absolute errors in brackets)", "",
                  paper_table(main) or "", "", "Runs that lose the path:", "", lost_list(main), ""]
    hard = [m for m in ms if m["group"] == "hard"]
    if hard:
        parts += ["## Hard drive (recorded peak 0.84 g)", "", paper_table(hard) or "", "",
                  "Runs that lose the path:", "", lost_list(hard), ""]
    if any(m["group"] == "tau_lat" for m in ms):
        parts += ["## Lateral window tau_lat (MFC, mu = 1, tau_long 25 ms)", "", tau_table(ms, "tau_lat"), ""]
    if any(m["group"] == "tau_long" for m in ms):
        parts += ["## Longitudinal window tau_long (MFC, mu = 1, tau_lat 15 ms)", "",
                  tau_table(ms, "tau_long"), ""]
    sens = [m for m in ms if m["group"] == "sens"]
    if sens:
        parts += ["## Tuning sensitivity (normal drive)", "", sens_table(sens), ""]
    return "\n".join(parts)


# ----------------------------------------------------------------------------- figures

def tau_figure(ms: list[dict], path: pathlib.Path, dpi: int = 80) -> pathlib.Path | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [m for m in ms if m["group"] == "tau_lat"]
    if not rows:
        return None
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for n, mk in zip(dict.fromkeys(m["noise"] for m in rows), "osd^"):
        sel = sorted((m for m in rows if m["noise"] == n), key=lambda m: m["tau"])
        tau = [m["tau"] * 1000 for m in sel]
        ey = [m["lat_abs_m"] if m["lost_path_at_s"] is None else float("nan") for m in sel]
        sr = [m["steer_rate_rms_dps"] if m["lost_path_at_s"] is None else float("nan") for m in sel]
        a1.plot(tau, ey, marker=mk, label=n)
        a2.plot(tau, sr, marker=mk, label=n)
    lost = sorted({m["tau"] for m in rows if m["lost_path_at_s"] is not None})
    lost_by = {t: ", ".join(m["noise"] for m in rows if m["tau"] == t and m["lost_path_at_s"] is not None)
               for t in lost}
    a1.set_ylim(0.01, 3.0)
    for t in lost:
        a1.annotate(f"lost: {lost_by[t]}", (t * 1000, 0.012), fontsize=6, ha="left", va="bottom",
                    rotation=90)
    from matplotlib.ticker import NullFormatter
    for a, yl in ((a1, "max |e_y| vs rebuilt ref. [m]"), (a2, "RMS steering rate [deg/s]")):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xticks([t * 1000 for t in TAUS])
        a.set_xticklabels([f"{t * 1000:g}" for t in TAUS])
        a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel("tau_lat [ms]")
        a.set_ylabel(yl)
        a.grid(alpha=0.3, which="both")
    a1.legend(fontsize=7, title="observer noise", title_fontsize=7)
    a1.set_title("MFC lateral window: error (lost runs omitted)", fontsize=9)
    a2.set_title("steering activity", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def make_figures(ms: list[dict], logdir: pathlib.Path, figdir: pathlib.Path) -> list[pathlib.Path]:
    from .report import figures, load_run

    sel = [m for m in ms if m["group"] == "main" and m["mu"] in (1.0, 0.7)]
    paths = []
    if sel:
        runs = [load_run(logdir / f"{m['case']}.mcap") for m in sel]
        paths += figures(runs, sel, figdir)
    p = tau_figure(ms, figdir / "tau_tradeoff.png")
    if p is not None:
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------- entry point

def run_experiments(argv, *, prog: str, doc: str, default_out: str, groups_all: tuple[str, ...],
                    cases, run_case, tables, make_figures, failed=lambda m: m["status"] != "completed") -> int:
    """The command line of an experiments module: pick groups, run the cases (a spawn pool),
    write OUT/tables.md and OUT/results.json, print the tables, draw the figures."""
    ap = argparse.ArgumentParser(prog=prog, description=doc.splitlines()[0])
    ap.add_argument("--out", default=default_out, help="output folder (logs/, tables.md, results.json)")
    ap.add_argument("--figures", default=None, help="figure folder (default OUT/figures)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--only", default=",".join(groups_all), help="comma-separated groups")
    a = ap.parse_args(argv)
    groups = {g.strip() for g in a.only.split(",") if g.strip()}
    unknown = groups - set(groups_all)
    if unknown:
        ap.error(f"unknown group(s): {', '.join(sorted(unknown))}")
    out = pathlib.Path(a.out)
    logdir = out / "logs"
    logdir.mkdir(parents=True, exist_ok=True)
    figdir = pathlib.Path(a.figures) if a.figures else out / "figures"
    todo = cases(groups)
    t0 = time.perf_counter()
    print(f"{len(todo)} runs on {a.jobs} process(es) into {logdir}", file=sys.stderr)

    def done(i, m):
        print(f"[{i + 1}/{len(todo)}] {m['case']}: {m['status']}, e_y {fmt(m['lat_abs_m'])} m, "
              f"V_x {fmt(m['vx_abs_kmh'])} km/h ({m['wall_s']} s)", file=sys.stderr)
        return m

    if a.jobs > 1:
        import multiprocessing
        with ProcessPoolExecutor(max_workers=a.jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
            ms = [done(i, m) for i, m in enumerate(ex.map(run_case, todo, [logdir] * len(todo)))]
    else:
        ms = [done(i, run_case(c, logdir)) for i, c in enumerate(todo)]
    bad = [m for m in ms if failed(m)]
    text = tables(ms)
    (out / "tables.md").write_text(text)
    (out / "results.json").write_text(json.dumps(ms, indent=1, default=str))
    print(text)
    paths = make_figures(ms, logdir, figdir)
    print(f"figures: {', '.join(str(p) for p in paths)}", file=sys.stderr)
    print(f"{len(ms)} runs in {time.perf_counter() - t0:.1f} s; tables in {out / 'tables.md'}", file=sys.stderr)
    for m in bad:
        print(f"error: {m['case']}: run {m['status']}", file=sys.stderr)
    return 1 if bad else 0


def main(argv: list[str] | None = None) -> int:
    return run_experiments(argv, prog="python -m components.analysis.experiments", doc=__doc__,
                           default_out="logs/experiments", groups_all=("main", "hard", "tau", "sens"),
                           cases=cases, run_case=run_case, tables=tables, make_figures=make_figures)


if __name__ == "__main__":
    sys.exit(main())
