"""The paper's report (components/report.py, ``dataflow report``): its numbers on short SIL runs
against values computed here independently (decoded samples, plain loops), the JSON contract,
the controller kind from the log's metadata, lost-path detection, the table and the figures."""

import json
import math
import pathlib

import pytest

from dataflow.graph import load_graph
from dataflow.log import iter_samples, read_metadata
from dataflow.single import run_single

from components.analysis.report import LOST_LATERAL_M, report

ROOT = pathlib.Path(__file__).resolve().parents[3]
KEYS = {"log", "controller", "mu", "vx_pct", "yaw_pct", "lat_pct", "vx_abs_kmh", "yaw_abs_deg",
        "lat_abs_m", "lat_vs_drive_m", "lost_path_at_s"}


def _run(graph, sets, path):
    res = run_single(load_graph(ROOT / "graphs" / graph, sets), record_path=path, progress=False)
    assert res.status == "completed", res.error
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    return {
        "mfc": _run("sil.yaml", ["clock.duration=5s"], d / "a.mcap"),
        # a PID run whose file name says "mfc": the kind must come from the metadata
        "pid": _run("sil_pid.yaml", ["clock.duration=5s", "vehicle.mu=0.7"], d / "sil-mfc-lookalike.mcap"),
        # mu = 0.3: the first corner asks for 0.45 g, more than the road gives
        "lost": _run("sil.yaml", ["clock.duration=7s", "vehicle.mu=0.3"], d / "c.mcap"),
    }


def _independent(log):
    """The report's numbers recomputed from decoded samples with plain Python."""
    veh, ref, cmd = {}, {}, {}
    for topic, s in iter_samples(log, ["vehicle/state", "reference/target", "controller/command"]):
        {"vehicle/state": veh, "reference/target": ref, "controller/command": cmd}[topic][s.t] = s.value
    ts = sorted(t for t in veh if t in ref and ref[t].valid)
    ev, eyaw, ey, ey_drive, dy = [], [], [], [], []
    for t in ts:
        v, r = veh[t], ref[t]
        ev.append(v.vx - r.v)
        eyaw.append(v.yaw - r.yaw_rec)
        ey.append(-math.sin(r.psi) * (v.x - r.x) + math.cos(r.psi) * (v.y - r.y))
        c = r.yaw_rec + math.atan2(r.vy, r.v)
        ey_drive.append(-math.sin(c) * (v.x - r.x_rec) + math.cos(c) * (v.y - r.y_rec))
        dy.append(v.y - r.y_rec)
    amax = lambda xs: max(abs(x) for x in xs)  # noqa: E731
    lost = next((t * 1e-9 for t, e, ew in zip(ts, ey, eyaw)
                 if abs(e) > LOST_LATERAL_M or abs(ew) > math.radians(30.0)), None)
    steer = [cmd[t].steer for t in ts]
    rate = [(b - a) / 0.005 * 180 / math.pi for a, b in zip(steer, steer[1:])]
    return {
        "vx_pct": 100 * amax(ev) / amax([ref[t].v for t in ts]),
        "yaw_pct": 100 * amax(eyaw) / amax([ref[t].yaw_rec for t in ts]),
        "lat_pct": 100 * amax(dy) / amax([ref[t].y_rec for t in ts]),
        "vx_abs_kmh": 3.6 * amax(ev),
        "yaw_abs_deg": math.degrees(amax(eyaw)),
        "lat_abs_m": amax(ey),
        "lat_vs_drive_m": amax(ey_drive),
        "lost_path_at_s": lost,
        "steer_rate_rms_dps": math.sqrt(sum(x * x for x in rate) / len(rate)),
    }


def _json_report(capsys, paths, out):
    """(the markdown report's lines, the JSON rows): with as_json stdout is only the JSON."""
    assert report(paths, out=out, as_json=True) == 0
    rows = json.loads(capsys.readouterr().out)
    return (pathlib.Path(out) / "report.md").read_text().splitlines(), rows


def test_report_numbers_match_an_independent_computation(logs, capsys, tmp_path):
    lines, rows = _json_report(capsys, [logs["mfc"], logs["pid"], logs["lost"]], tmp_path / "rep")
    assert len(rows) == 3
    for row, log in zip(rows, [logs["mfc"], logs["pid"], logs["lost"]]):
        assert KEYS <= set(row), KEYS - set(row)
        assert row["log"] == str(log)
        want = _independent(log)
        for k, v in want.items():
            if v is None:
                assert row[k] is None, k
            else:
                assert row[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    mfc, pid, lost = rows
    # controller kind and mu from the metadata (the PID log's file name says "mfc")
    assert (mfc["controller"], mfc["mu"]) == ("mfc", 1.0)
    assert (pid["controller"], pid["mu"]) == ("pid", 0.7)
    assert read_metadata(logs["pid"])["dataflow.run"]["controller"] == "pid"
    # regression: the first 5 s (start straight, entry of the 150 m corner) with the defaults
    assert mfc["lost_path_at_s"] is None and pid["lost_path_at_s"] is None
    assert mfc["lat_abs_m"] < 0.03 and mfc["vx_abs_kmh"] < 0.15 and mfc["yaw_abs_deg"] < 0.2
    assert 0.0 < mfc["vx_pct"] < 0.15 and 0.0 < mfc["lat_pct"]
    assert pid["vx_abs_kmh"] > mfc["vx_abs_kmh"]
    # mu = 0.3 loses the path in the first corner, and the report says when
    assert lost["lost_path_at_s"] == pytest.approx(5.2, abs=0.3)
    assert lost["lost_path_reason"].startswith("|e_y| > 2 m")
    # the paper's table: rows mu and signal, columns PID / flat / MFC (no flat run here)
    text = "\n".join(lines)
    assert "| mu | signal | PID | MFC |" in text
    assert "| 1 | V_x % | - |" in text and "| 0.7 | lateral % |" in text and "| 0.3 | yaw % |" in text
    assert "lost at 5." in text
    # figures
    for name in ("trajectory", "speed", "inputs", "errors"):
        p = tmp_path / "rep" / f"{name}.png"
        assert p.stat().st_size > 10_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "rep" / "report.md").read_text().startswith("## Maximum normalized errors")


def test_report_cli_dispatches_from_the_graph_and_rejects_other_logs(logs, tmp_path):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-m", "dataflow", "report", str(logs["mfc"]), "--json",
                          "--out", str(tmp_path / "r")], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout.strip().splitlines()[-1])
    assert rows[0]["controller"] == "mfc" and KEYS <= set(rows[0])
    # a log without the SIL topics: exit status 2, one line
    drive = ROOT / "data" / "reference_drive.mcap"
    assert report([drive], out=tmp_path / "x", as_json=True) == 2


def test_report_json_puts_only_json_on_stdout_and_says_where_the_files_went(logs, tmp_path, capsys,
                                                                            monkeypatch):
    from dataflow.cli import main
    assert main(["report", str(logs["mfc"]), str(logs["pid"]), "--json", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr()
    rows = json.loads(out.out)                      # the whole of stdout is one JSON document
    assert out.out.count("\n") == 1 and [r["controller"] for r in rows] == ["mfc", "pid"]
    assert out.err == (f"report written to {tmp_path / 'r'}/: report.md, trajectory.png, speed.png, "
                       "inputs.png, errors.png\n")
    # without --out: the default folder, and the line says it is the default
    monkeypatch.chdir(tmp_path)
    assert main(["report", str(logs["mfc"])]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == ("report written to report/ (the default: pass --out DIR): report.md, trajectory.png, "
                    "speed.png, inputs.png, errors.png")
    assert (tmp_path / "report" / "trajectory.png").stat().st_size > 10_000


def test_two_logs_in_one_cell_leave_the_paper_table_out_with_a_note(logs, tmp_path, capsys):
    import shutil
    twin = tmp_path / "twin.mcap"
    shutil.copy(logs["mfc"], twin)
    assert report([logs["mfc"], twin], out=tmp_path / "r") == 0
    text = capsys.readouterr().out
    assert "| mu | signal |" not in text
    assert ("- the paper-layout table is left out: a.mcap and twin.mcap share its cell (drive "
            "reference_drive, mu 1, mfc) and a cell holds one run; report them separately") in text


@pytest.fixture(scope="module")
def replays(logs, tmp_path_factory):
    """An open-loop replay (recorded plant, live PID) and a closed-loop one (recorded reference)."""
    from dataflow.replay import replay_graph
    d = tmp_path_factory.mktemp("replays")
    out = {}
    for name, replace, through in (("open", ["vehicle", "observer", "reference"], ROOT / "graphs" / "sil_pid.yaml"),
                                   ("closed", ["reference"], None)):
        g = replay_graph(logs["mfc"], replace=replace, through=through)
        res = run_single(g, record_path=d / f"{name}.mcap", progress=False)
        assert res.status == "completed", res.error
        out[name] = d / f"{name}.mcap"
    return out


def test_an_open_loop_replay_row_names_the_replayed_plant_and_its_source_params(logs, replays, capsys,
                                                                                tmp_path):
    lines, rows = _json_report(capsys, [replays["open"], logs["mfc"]], tmp_path / "r")
    rep, src = rows
    # mu and the drive come from the log the plant and the reference were replayed from
    assert (rep["mu"], rep["drive"]) == (1.0, "reference_drive") == (src["mu"], src["drive"])
    assert rep["controller"] == "pid"          # the live controller ...
    assert (rep["plant_replayed_from"], rep["plant_controller"]) == (str(logs["mfc"]), "mfc")
    assert rep["replayed"] == ["observer", "reference", "vehicle"]
    # ... but the plant is the recorded one: its errors are the source run's, to the bit
    for k in ("vx_pct", "yaw_pct", "lat_pct", "vx_abs_kmh", "yaw_abs_deg", "lat_abs_m", "lat_vs_drive_m"):
        assert rep[k] == src[k], k
    assert rep["steer_rate_rms_dps"] != src["steer_rate_rms_dps"]   # the live PID's commands
    assert src["plant_replayed_from"] is None and src["replayed"] == []
    report([replays["open"], logs["mfc"]], out=tmp_path / "r")
    text = capsys.readouterr().out
    assert "| open.mcap | pid (plant replayed: mfc's errors, from a.mcap) | 1 |" in text
    assert (f"- open.mcap is left out of the paper table: its plant was replayed from {logs['mfc']}, "
            "so its errors are those of the mfc run, not of pid") in text


def test_a_closed_loop_replay_keeps_its_live_plant_and_finds_the_drive_in_the_source(logs, replays, capsys,
                                                                                   tmp_path):
    _, rows = _json_report(capsys, [replays["closed"]], tmp_path / "r")
    (row,) = rows
    assert (row["controller"], row["mu"], row["drive"]) == ("mfc", 1.0, "reference_drive")
    assert row["replayed"] == ["reference"] and row["plant_replayed_from"] is None
