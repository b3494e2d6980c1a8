"""The second simulation level's cases of ``docs/results.md``, run, tabulated and plotted::

    python -m components.analysis.experiments_level2 [--out logs/level2] [--jobs 2] [--only main,faults,events]
                                            [--figures docs/figures]

Every case is ``graphs/sil_level2.yaml`` (the CommonRoad multi-body car on the Satory-like road,
reference from the real-time speed planner) with its controller and reference swapped and
``--set``-style overrides, run by :func:`dataflow.runtime.run_single` and recorded to
``OUT/logs/<case>.mcap`` (``dataflow report`` reads any of them again; each log holds the graph
as run).

Groups:

- ``main``: PID / flatness / MFC at mu = 1, 0.5, 0.3 (the paper's three frictions for this stage),
  each with the friction-aware planner (told the road's mu) and with the reference rebuilt from
  the drive recorded at mu = 1 (``data/satory_drive.mcap``), side by side;
- ``faults``: the controllers at mu = 1 (planner) through each observer fault, with the path's
  geometry at the desired point s_d(t) (the paper's) and at the point nearest the car
  (``geometry: car``: e_y is then the cross-track error);
- ``events``: ``graphs/sil_level2_events.yaml`` (rain, an obstacle, a heavier car) per controller.
"""

from __future__ import annotations

import copy
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
GRAPH = ROOT / "graphs" / "sil_level2.yaml"
EVENTS_GRAPH = ROOT / "graphs" / "sil_level2_events.yaml"
MUS = (1.0, 0.5, 0.3)
#: Start speed [m/s] per friction (the planner's and the car's): the track starts 160 m before a
#: 200 m-radius bend, which the planner takes at 17 m/s at mu = 0.3.
V0 = {1.0: 25.0, 0.5: 20.0, 0.3: 15.0}
#: One lap and a little more [s]: the planner's lap with the beacons is 187 s at mu = 1 and
#: longer on a slippery road; the recorded drive lasts 190 s.
DURATION = {("planner", 1.0): 190, ("planner", 0.5): 235, ("planner", 0.3): 300}
RECORDED_DURATION = 188
#: Radius under which a bend counts as one of "the sharpest curves" [m] (four bends: 22-28 m).
SHARP_RADIUS = 30.0

CONTROLLERS = {
    "mfc": None,   # the graph's own (components.control.controllers:ModelFreeController, with the estimator)
    "pid": {"type": "components.control.controllers:PIDController"},
    "flat": {"type": "components.control.controllers:FlatnessController"},
    # level 1's noise-robust PID variant: the lateral derivative from the measured velocities
    "pid_kin": {"type": "components.control.controllers:PIDController", "params": {"lateral": {"derivative": "kinematic"}}},
}
FAULT_KINDS = ("pid", "pid_kin", "flat", "mfc")

#: Observer faults (components/observer.py), at mu = 1 with the planner.  Graph ``events:`` switch
#: the timed ones inside the 22 m hairpin (arc length 1853-1876 m).
FAULTS: dict[str, dict] = {
    "none": {},
    "noise (all channels)": {"params": {"noise": {"position": 0.01, "angle": 0.001, "speed": 0.01,
                                                  "rate": 0.001, "accel": 0.05}}},
    "bias (angles 0.2 deg, speeds 0.05 m/s)": {"params": {"bias": {"angle": 0.00349, "speed": 0.05}}},
    "drift (position 5 mm/s)": {"params": {"drift": {"position": 0.005}}},
    "frozen 0.5 s in the 22 m hairpin": {"events": [
        {"name": "freeze", "when": {"topic": "reference/target", "field": "s", "above": 1850.0},
         "set": {"observer.frozen": True}},
        {"name": "thaw", "when": {"topic": "reference/target", "field": "s", "above": 1855.0},
         "set": {"observer.frozen": False}}]},
    "frozen 0.5 s in the 300 m bend (25 m/s)": {"events": [
        {"name": "freeze", "when": {"topic": "reference/target", "field": "s", "above": 1500.0},
         "set": {"observer.frozen": True}},
        {"name": "thaw", "when": {"topic": "reference/target", "field": "s", "above": 1512.5},
         "set": {"observer.frozen": False}}]},
    "dropouts (1 %/tick, 50 ms bursts)": {"params": {"dropout": 0.01, "dropout_ticks": 10}},
    "delay 20 ms": {"params": {"latency": 4}},
}


@dataclass(frozen=True)
class Case:
    name: str
    kind: str                   # mfc | pid | flat
    group: str
    ref: str = "planner"        # planner | recorded
    mu: float = 1.0
    fault: str = "none"
    geometry: str = "time"      # the planner's geometry: time (the paper's) | car (cross-track)
    info: dict = field(default_factory=dict, compare=False, hash=False)


def graph_text(case: Case) -> str:
    """The YAML of one case: sil_level2.yaml (or the events graph) with its swaps applied."""
    src = EVENTS_GRAPH if case.group == "events" else GRAPH
    data = yaml.safe_load(src.read_text())
    comps = data["components"]
    data["name"] = f"l2-{case.name}".replace("_", "-")
    if case.group != "events":
        mu, v0 = case.mu, V0[case.mu]
        comps["vehicle"]["params"].update(mu=mu, vx0=v0)
        if case.ref == "planner":
            comps["reference"]["params"].update(mu=mu, v0=v0)
            data["clock"]["duration"] = f"{DURATION[('planner', mu)]}s"
        else:
            comps["reference"] = {"type": "components.reference.recorded:RecordedReference",
                                  "params": {"source": "../data/satory_drive.mcap", "topic": "vehicle/state",
                                             "lead": 0.01},
                                  "process": "control"}
            del comps["beacons"]
            comps["vehicle"]["params"]["vx0"] = 25.0
            data["clock"]["duration"] = f"{RECORDED_DURATION}s"
    if CONTROLLERS[case.kind] is not None:
        ctl = comps["controller"]
        comps["controller"] = {**CONTROLLERS[case.kind], "inputs": {"measured": ctl["inputs"]["measured"],
                                                                 "desired": ctl["inputs"]["desired"]},
                               "process": ctl["process"]}
        del comps["estimator"]
    if case.geometry != "time":
        comps["reference"]["params"]["geometry"] = case.geometry
    fault = FAULTS[case.fault]
    if fault.get("params"):
        comps["observer"]["params"] = copy.deepcopy(fault["params"])
    if fault.get("events"):
        data["events"] = copy.deepcopy(fault["events"])
    return yaml.safe_dump(data, sort_keys=False)


def cases(groups: set[str]) -> list[Case]:
    out: list[Case] = []
    if "main" in groups:
        for ref in ("planner", "recorded"):
            for mu in MUS:
                for k in ("pid", "flat", "mfc"):
                    out.append(Case(f"{ref}_{k}_mu{mu:g}", k, "main", ref, mu))
    if "faults" in groups:
        for geo in ("time", "car"):
            for i, f in enumerate(FAULTS):
                for k in FAULT_KINDS:
                    out.append(Case(f"fault{i}_{k}" + ("_car" if geo == "car" else ""), k, "faults", fault=f,
                                    geometry=geo))
    if "events" in groups:
        for k in ("pid", "flat", "mfc"):
            out.append(Case(f"events_{k}", k, "events"))
    return out


def sharp_curve_error(run) -> float:
    """[m] max |e_y| where the reference bends at a radius under SHARP_RADIUS."""
    m = np.abs(run.ref["kappa"]) >= 1.0 / SHARP_RADIUS
    return float(np.max(np.abs(run.e_y[m]))) if m.any() else float("nan")


def run_case(case: Case, logdir: pathlib.Path) -> dict:
    from dataflow.graph import parse_graph
    from dataflow.single import run_single

    from .report import load_run, metrics

    log = logdir / f"{case.name}.mcap"
    try:
        g = parse_graph(graph_text(case), file=f"<{case.name}>", base_dir=GRAPH.parent)
    except Exception as exc:  # GraphError does not cross a process pool (pickling)
        raise RuntimeError(f"case {case.name}: {exc}") from None
    t0 = time.perf_counter()
    res = run_single(g, record_path=log, progress=False)
    run = load_run(log)
    m = metrics(run)
    m.update(case=case.name, group=case.group, ref=case.ref, fault=case.fault, geometry=case.geometry,
             status=res.status,
             error=res.error, wall_s=round(time.perf_counter() - t0, 2), sharp_m=sharp_curve_error(run),
             vmean_kmh=float(np.mean(run.veh["vx"])) * 3.6, mu=case.mu, kind=case.kind)
    return m


# ----------------------------------------------------------------------------- tables

from .experiments import fmt  # noqa: E402  (the number format of the level-1 tables)


def _lost(m):
    if m["status"] != "completed":
        err = m.get("error") or ""
        if "rolled over" in err:
            t = err.split("(t=")[1].split(" s)")[0] if "(t=" in err else "?"
            return f"**rolled over at {float(t):.1f} s**"
        return f"**{m['status']}**"
    return "-" if m["lost_path_at_s"] is None else f"**{m['lost_path_at_s']:.1f} s**"


NAMES = {"pid": "PID", "pid_kin": "PID (kin. D)", "flat": "flatness", "mfc": "MFC"}


def main_table(ms: list[dict]) -> str:
    cols = ["reference", "mu", "controller", "V_x km/h", "yaw deg", "e_y m", "e_y in bends R < 30 m",
            "mean speed km/h", "lost path"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for ref in ("planner", "recorded"):
        for mu in MUS:
            for k in ("pid", "flat", "mfc"):
                m = next((m for m in ms if m["group"] == "main" and m["ref"] == ref and m["mu"] == mu
                          and m["kind"] == k), None)
                if m is None:
                    continue
                label = "planner (told mu)" if ref == "planner" else "recorded at mu = 1"
                lines.append("| " + " | ".join([label, f"{mu:g}", NAMES[k], fmt(m["vx_abs_kmh"]),
                                                fmt(m["yaw_abs_deg"]), fmt(m["lat_abs_m"]), fmt(m["sharp_m"]),
                                                fmt(m["vmean_kmh"]), _lost(m)]) + " |")
    return "\n".join(lines)


def faults_table(ms: list[dict], geometry: str = "time") -> str:
    cols = ["observer fault"] + [f"{NAMES[k]} max e_y m" for k in FAULT_KINDS] + \
           [f"{NAMES[k]} V_x km/h" for k in FAULT_KINDS]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for f in FAULTS:
        row = [f]
        got = {m["kind"]: m for m in ms if m["group"] == "faults" and m["fault"] == f
               and m.get("geometry", "time") == geometry}
        for k in FAULT_KINDS:
            m = got.get(k)
            row.append("-" if m is None else (fmt(m["lat_abs_m"]) if m["lost_path_at_s"] is None and
                                              m["status"] == "completed" else _lost(m)))
        for k in FAULT_KINDS:
            m = got.get(k)
            row.append("-" if m is None else fmt(m["vx_abs_kmh"]))
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def events_table(ms: list[dict]) -> str:
    cols = ["controller", "V_x km/h", "e_y m", "lost path"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for m in ms:
        if m["group"] == "events":
            lines.append("| " + " | ".join([NAMES[m["kind"]], fmt(m["vx_abs_kmh"]), fmt(m["lat_abs_m"]),
                                            _lost(m)]) + " |")
    return "\n".join(lines)


def tables(ms: list[dict]) -> str:
    parts = []
    if any(m["group"] == "main" for m in ms):
        parts += ["## Level 2: maximum absolute errors over a lap", "", main_table(ms), ""]
    if any(m["group"] == "faults" for m in ms):
        parts += ["## Level 2: observer faults (mu = 1, planner)", "", faults_table(ms), ""]
        parts += ["## Level 2: observer faults, e_y as the cross-track error (planner geometry: car)", "",
                  faults_table(ms, "car"), ""]
    if any(m["group"] == "events" for m in ms):
        parts += ["## Level 2: the events run", "", events_table(ms), ""]
    return "\n".join(parts)


# ----------------------------------------------------------------------------- figures

def make_figures(ms: list[dict], logdir: pathlib.Path, figdir: pathlib.Path, dpi: int = 80) -> list[pathlib.Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .report import load_run
    from ..reference.track import load_track

    figdir.mkdir(parents=True, exist_ok=True)
    paths = []
    colors = {"pid": "tab:orange", "pid_kin": "tab:red", "flat": "tab:green", "mfc": "tab:blue"}
    main = [m for m in ms if m["group"] == "main"]
    if main:
        tr = load_track(ROOT / "data" / "satory_routiere.yaml", ds=1.0)
        fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex="col")
        for row, mu in enumerate(MUS):
            for col, ref in enumerate(("planner", "recorded")):
                ax = axes[row, col]
                for k in ("pid", "flat", "mfc"):
                    m = next((m for m in main if m["ref"] == ref and m["mu"] == mu and m["kind"] == k), None)
                    if m is None:
                        continue
                    r = load_run(logdir / f"{m['case']}.mcap")
                    ax.plot(r.t, np.clip(r.e_y, -3, 3), lw=0.7, color=colors[k], label=NAMES[k])
                ax.set_title(f"mu = {mu:g}, {'planner told mu' if ref == 'planner' else 'reference recorded at mu = 1'}",
                             fontsize=9)
                ax.set_ylabel("e_y [m] (clipped at 3)")
                ax.grid(alpha=0.3)
                if row == 2:
                    ax.set_xlabel("t [s]")
        axes[0, 0].legend(fontsize=8)
        fig.tight_layout()
        p = figdir / "level2_lateral.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)
        # the track, the beacons, the MFC's path at mu = 1
        fig, ax = plt.subplots(figsize=(6, 7))
        ax.plot(tr.x, tr.y, color="0.6", lw=3, label="track centre line")
        m = next((m for m in main if m["ref"] == "planner" and m["mu"] == 1.0 and m["kind"] == "mfc"), None)
        if m is not None:
            r = load_run(logdir / f"{m['case']}.mcap")
            ax.plot(r.veh["x"], r.veh["y"], color="tab:blue", lw=0.8, label="MFC, mu = 1")
        for b in tr.beacons:
            ax.plot(b.x, b.y, "r^")
            ax.annotate(f"{b.name} {b.limit * 3.6:.0f} km/h", (b.x, b.y), fontsize=7)
        sharp = np.abs(tr.kappa) >= 1.0 / SHARP_RADIUS
        ax.plot(tr.x[sharp], tr.y[sharp], ".", color="tab:red", ms=1, label=f"R < {SHARP_RADIUS:g} m")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title("Satory-like road circuit (3.4 km)", fontsize=9)
        fig.tight_layout()
        p = figdir / "level2_track.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)
        # speed: reference and actual, MFC, three frictions, planner
        fig, ax = plt.subplots(figsize=(10, 3.6))
        for mu, ls in zip(MUS, ("-", "--", ":")):
            m = next((m for m in main if m["ref"] == "planner" and m["mu"] == mu and m["kind"] == "mfc"), None)
            if m is None:
                continue
            r = load_run(logdir / f"{m['case']}.mcap")
            ax.plot(r.t, r.ref["v"] * 3.6, color="0.5", lw=1.5, ls=ls)
            ax.plot(r.t, r.veh["vx"] * 3.6, color="tab:blue", lw=0.7, ls=ls, label=f"MFC mu = {mu:g}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("V_x [km/h] (grey: planner)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = figdir / "level2_speed.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)
    faults = [m for m in ms if m["group"] == "faults"]
    if faults:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        names = list(FAULTS)
        w = 0.2
        for ax, geo, title in zip(axes, ("time", "car"),
                                  ("e_y against the desired point s_d(t) (the paper's)",
                                   "e_y as the cross-track error (planner geometry: car)")):
            for i, k in enumerate(FAULT_KINDS):
                vals = []
                for f in names:
                    m = next((m for m in faults if m["fault"] == f and m["kind"] == k
                              and m.get("geometry", "time") == geo), None)
                    bad = m is not None and (m["status"] != "completed" or m["lost_path_at_s"] is not None)
                    vals.append(np.nan if m is None else (3.0 if bad else min(m["lat_abs_m"], 3.0)))
                ax.bar(np.arange(len(names)) + (i - 1.5) * w, vals, w, color=colors[k], label=NAMES[k])
            ax.set_ylabel("max |e_y| [m]\n(3: rolled over / lost)")
            ax.set_title(f"Level 2, mu = 1, observer faults: {title}", fontsize=9)
            ax.grid(alpha=0.3, axis="y")
        axes[1].set_xticks(np.arange(len(names)))
        axes[1].set_xticklabels([n.split(" (")[0] for n in names], fontsize=8, rotation=15)
        axes[0].legend(fontsize=8, ncol=4)
        fig.tight_layout()
        p = figdir / "level2_faults.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)
    ev = [m for m in ms if m["group"] == "events"]
    if ev:
        from dataflow.log import read_topic
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
        for m in ev:
            r = load_run(logdir / f"{m['case']}.mcap")
            a1.plot(r.t, r.veh["vx"] * 3.6, lw=0.7, color=colors[m["kind"]], label=NAMES[m["kind"]])
            a2.plot(r.t, np.clip(r.e_y, -3, 3), lw=0.7, color=colors[m["kind"]])
        r = load_run(logdir / f"{ev[0]['case']}.mcap")
        a1.plot(r.t, r.ref["v"] * 3.6, color="0.5", lw=1.2, label="planner")
        from dataflow.log import log_info
        for topic in log_info(logdir / f"{ev[0]['case']}.mcap").topics:
            if topic.startswith("events/"):
                for s in read_topic(logdir / f"{ev[0]['case']}.mcap", topic):
                    for a in (a1, a2):
                        a.axvline(s.t * 1e-9, color="tab:red", lw=0.6, ls="--")
                    a1.annotate(topic[7:], (s.t * 1e-9, 5), fontsize=7, rotation=90, color="tab:red")
        a1.set_ylabel("V_x [km/h]")
        a2.set_ylabel("e_y [m]")
        a2.set_xlabel("t [s]")
        a1.legend(fontsize=7)
        for a in (a1, a2):
            a.grid(alpha=0.3)
        fig.tight_layout()
        p = figdir / "level2_events.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)
    return paths


# ----------------------------------------------------------------------------- entry point

def main(argv: list[str] | None = None) -> int:
    from .experiments import run_experiments
    # a run that stops (the multi-body car rolls over under a fault) is a result here, not an error
    return run_experiments(argv, prog="python -m components.analysis.experiments_level2", doc=__doc__,
                           default_out="logs/level2", groups_all=("main", "faults", "events"),
                           cases=cases, run_case=run_case, tables=tables, make_figures=make_figures,
                           failed=lambda m: False)


if __name__ == "__main__":
    sys.exit(main())
