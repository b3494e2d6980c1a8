"""The three replay modes on a recorded SIL log."""

import pathlib

import pytest

from dataflow.compare import compare_logs
from dataflow.graph import load_graph
from dataflow.log import log_info
from dataflow.replay import replay_graph
from dataflow.single import run_single
from dataflow.supervisor import run_multi
from tests.kit import log_messages

ROOT = pathlib.Path(__file__).resolve().parents[2]
SIL = ROOT / "graphs" / "sil.yaml"


@pytest.fixture(scope="module")
def sil_log(tmp_path_factory):
    p = tmp_path_factory.mktemp("sil") / "sil.mcap"
    r = run_single(load_graph(SIL, ["clock.duration=4s"]), record_path=p, progress=False)
    assert r.status == "completed", r.error
    return p


def test_closed_loop_resimulation_reproduces_every_topic_bit_for_bit(sil_log, tmp_path):
    out = tmp_path / "resim.mcap"
    r = run_single(replay_graph(sil_log, replace=["reference"]), record_path=out, progress=False)
    assert r.status == "completed", r.error
    assert log_messages(out) == log_messages(sil_log)


def test_multi_process_replay_equals_the_single_process_one(sil_log, tmp_path):
    out = tmp_path / "resim_mp.mcap"
    r = run_multi(replay_graph(sil_log, replace=["reference"]), record_path=out, progress=False)
    assert r.status == "completed", r.error
    assert log_messages(out) == log_messages(sil_log)


def test_open_loop_replay_through_another_controller(sil_log, tmp_path):
    out = tmp_path / "open.mcap"
    g = replay_graph(sil_log, through=ROOT / "graphs" / "sil_pid.yaml", replace=["vehicle", "observer", "reference"])
    assert "estimator" not in g.components
    r = run_single(g, record_path=out, progress=False)
    assert r.status == "completed", r.error
    # the recorded sensors and reference come back as they were; the PID commands what it would
    # have, at the same timestamps as the MFC did
    for topic in ("vehicle/state", "observer/state", "reference/target"):
        assert log_messages(out, [topic]) == log_messages(sil_log, [topic])
    a = [m[1] for m in log_messages(sil_log, ["controller/command"])]
    b = [m[1] for m in log_messages(out, ["controller/command"])]
    assert a == b
    diff = {d.signal: d for d in compare_logs(sil_log, out, signals=["controller/command"])}
    assert diff["controller/command.steer"].max_abs > 0          # another controller, other commands
    assert log_info(out).metadata["dataflow.run"]["controller"] != log_info(sil_log).metadata["dataflow.run"]["controller"]
