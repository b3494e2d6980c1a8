"""The campaigns behind docs/ins-control.md (campaigns/ins.yaml, campaigns/ins_level2.yaml) and the
summary hook that lays their rows out as its tables (components.analysis.ins_study); no runs."""

import collections
import pathlib

from dataflow.campaign import load_campaign

from components.analysis import ins_study

ROOT = pathlib.Path(__file__).resolve().parents[3]


def test_the_level1_campaign_has_every_condition_and_controller_over_the_seeds_clean_once():
    camp = load_campaign(ROOT / "campaigns" / "ins.yaml")      # validates every case's graph
    cases = camp.cases()
    assert len(cases) == 123 and camp.processes == "single" and camp.seeds == "graph"
    count = collections.Counter((c.tags["condition"], c.tags["controller"]) for c in cases)
    level1 = [c for c in ins_study.CONDITIONS if not c.startswith("l2")]
    assert set(count) == {(cond, ctl) for cond in level1 for ctl in ("mfc", "pid", "flat")}
    assert all(n == (1 if cond == "clean" else 5) for (cond, _), n in count.items())
    assert {c.seed for c in cases} == {0}                       # the graphs' own; the noise is observer.seed's
    for c in cases:
        graph = {"mfc": "sil_ins.yaml", "pid": "sil_ins_pid.yaml", "flat": "sil_ins_flat.yaml"}[c.tags["controller"]]
        assert pathlib.Path(c.graph) == ROOT / "graphs" / graph
        assert ("observer.seed" in c.factors) == (c.tags["condition"] != "clean")
    hard = next(c for c in cases if c.id.endswith("-hard-pid") and c.factors["observer.seed"] == 3)
    assert hard.sets == ('reference.source="../data/reference_drive_hard.mcap"', "vehicle.vx0=30.0",
                         'clock.duration="48s"', "observer.seed=3")


def test_the_level2_campaign_is_mfc_at_mu1_and_0_5_over_the_seeds():
    cases = load_campaign(ROOT / "campaigns" / "ins_level2.yaml").cases()
    assert [(c.tags["condition"], c.factors["observer.seed"]) for c in cases] == \
        [(cond, s) for cond in ("l2_mu1", "l2_mu0.5") for s in range(5)]
    assert {c.tags["controller"] for c in cases} == {"mfc"}
    assert cases[-1].sets == ("vehicle.mu=0.5", "reference.mu=0.5", 'clock.duration="240s"', "observer.seed=4")


def test_the_table_gives_median_and_worst_over_the_seeds_and_the_mfc_targets(tmp_path):
    camp = load_campaign(ROOT / "campaigns" / "ins.yaml")
    rows = []
    for c in camp.cases():
        if c.tags["condition"] not in ("mu1", "hard", "clean"):
            continue
        s = c.factors.get("observer.seed", 0)
        lost = c.tags["condition"] == "hard" and c.tags["controller"] != "mfc"
        rows.append({"case": c.id, "index": c.index, "error": "", "observer.seed": c.factors.get("observer.seed"),
                     **{f"tag.{k}": v for k, v in c.tags.items()},
                     "lat_abs_m": 500.0 + s if lost else 0.06 + 0.001 * s, "yaw_abs_deg": 0.35, "vx_abs_kmh": 0.09,
                     "steer_rate_rms_dps": 2.3, "lost_path_at_s": 23.1 if lost else None,
                     "lost_path_reason": "|e_y| > 2 m" if lost else None, "duration_s": 60.0})
    text = ins_study.summary(rows, tmp_path)
    assert (tmp_path / "tables.md").read_text() == text
    lines = text.splitlines()
    assert lines[0].startswith("| condition | controller | seeds |") and len(lines) == 2 + 9
    assert lines[2] == ("| mu = 1 | mfc | 5 | 0.062 / 0.064 | 0.35 / 0.35 | 0.09 / 0.09 | 2.3 / 2.3 | - | "
                        "lat <= 0.08, yaw <= 0.6, vx <= 0.25, steer <= 6 | **yes** |")
    assert [line.split(" | ")[1] for line in lines[2:]] == ["mfc", "flat", "pid"] * 3
    assert lines[6].startswith("| hard drive (0.84 g) | flat | 5 | 502 / 504 |")
    assert "seed 0: lost at 23.1 s, seed 1: lost at 23.1 s" in lines[6]
    assert lines[8].startswith("| noise-free sensors | mfc | 1 | 0.06 / 0.06 |") and lines[8].endswith("| **yes** |")
    # again from OUT/results.jsonl, as `python -m components.analysis.ins_study OUT` reads it
    import json
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in reversed(rows)) + '{"case": ')
    assert ins_study.table(ins_study.study_rows(ins_study.read_rows(tmp_path))) == text
