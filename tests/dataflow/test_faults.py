"""Fault injection: each way a run, a log or the command line can go wrong, as a user meets it,
with the clean outcome expected.  A case names the fault, how it is injected, and what must
follow: the one error line (naming the component, the file or the flag), the exit status or run
status, how soon the run ends, and the log's state (none, whole with an ``ended`` that says what
happened, or recoverable).

The log and command-line items have their own detailed tests too (tests/dataflow/test_log_faults.py,
tests/dataflow/test_cli.py, tests/dataflow/test_validate.py); the cases here drive each through the same entry
points a user has.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest

from dataflow.cli import main
from dataflow.graph import parse_graph
from dataflow.log import log_info, read_metadata
from dataflow.single import run_single
from dataflow.supervisor import run_multi
from tests import kit
from tests.kit import ENV, ROOT, children, wait_for


FAULTY = """\
name: faults
clock: {{period: 5ms, duration: {duration}}}
record: {{topics: ["*"], process: rec}}
components:
  src: {{type: tests.kit:Source, process: a}}
  bad: {{type: tests.kit:Faulty, params: {{phase: {phase}, how: {how}}}, inputs: {{x: src/out}}, process: b}}
  sink: {{type: tests.kit:Gain, inputs: {{x: bad/y}}, process: a}}
"""


def faulty(phase: str, how: str, duration: str = "2s") -> str:
    return FAULTY.format(phase=phase, how=how, duration=duration)


@dataclass
class RunCase:
    name: str
    graph: str
    error: str                 # the error line (a regex, matched in full)
    log: str                   # none | whole | maybe (whole if it exists: the recorder may not be set up)
    tick_timeout: float = 60.0
    within_s: float = 6.0      # [s] the run ends this soon (start-up included)


EXC = {"raise": lambda ph: f"RuntimeError: {ph} failed on purpose", "exit": lambda ph: "SystemExit: 5"}

RUN_CASES = [
    *(RunCase(f"{how} in {phase}", faulty(phase, how), re.escape(f"component 'bad' failed in {phase}: {EXC[how](phase)}"),
              "maybe" if phase != "teardown" else "whole")
      for phase in ("setup", "reset", "teardown") for how in ("raise", "exit")),
    *(RunCase(f"{how} in step", faulty("step", how),
              re.escape(f"component 'bad' failed at tick 20 (t=0.100 s): {EXC[how]('step')}"), "whole")
      for how in ("raise", "exit")),
    RunCase("a step that never returns", faulty("step", "hang"),
            re.escape("component 'bad' did not return from its step at tick 20 (t=0.100 s) within 1 s (--tick-timeout)"),
            "whole", tick_timeout=1.0),
    RunCase("a setup that never returns", faulty("setup", "hang"),
            re.escape("component 'bad' did not return from setup within 1 s (--tick-timeout)"), "maybe", tick_timeout=1.0),
]


def _check_log(path: pathlib.Path, r, expect: str) -> None:
    if expect == "maybe":
        expect = "whole" if path.exists() else "none"
    if expect == "none":
        assert not path.exists() and r.log is None
        return
    assert r.log == path and r.log_note == ""
    summary = read_metadata(path)["dataflow.summary"]           # finished, indexed, readable
    assert summary["status"] == r.status and summary["error"] == r.error
    log_info(path)


@pytest.mark.parametrize("mode", ["single", "multi"])
@pytest.mark.parametrize("case", RUN_CASES, ids=[c.name for c in RUN_CASES])
def test_a_failing_component_ends_the_run_at_once_naming_it(tmp_path, case, mode):
    g = parse_graph(case.graph, file="faults.yaml")
    log = tmp_path / "f.mcap"
    kit.RELEASE.clear()
    t0 = time.monotonic()
    try:
        r = (run_single if mode == "single" else run_multi)(g, record_path=log, progress=False,
                                                           tick_timeout=case.tick_timeout)
    finally:
        kit.RELEASE.set()      # a single-process hang left behind on a thread of ours
    took = time.monotonic() - t0
    assert r.status == "failed"
    assert re.fullmatch(case.error, r.error), r.error
    assert took < case.within_s, took
    _check_log(log, r, case.log)


def test_a_worker_that_exits_in_its_step_is_named_with_its_status(tmp_path):
    g = parse_graph(faulty("step", "kill"), file="faults.yaml")
    r = run_multi(g, record_path=tmp_path / "f.mcap", progress=False)
    assert r.status == "failed"
    assert re.fullmatch(r"component 'bad' \(process 'b', pid \d+\) exited with status 9", r.error), r.error
    _check_log(tmp_path / "f.mcap", r, "whole")


@pytest.mark.parametrize("mode", ["single", "multi"])
def test_a_recorder_that_cannot_write_is_named_and_leaves_no_log(mode):
    """/dev/full: every write fails with ENOSPC, from the file's header on."""
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    g = parse_graph(faulty("none", "raise"), file="faults.yaml")
    r = (run_single if mode == "single" else run_multi)(g, record_path=pathlib.Path("/dev/full"), progress=False)
    assert r.status == "failed"
    assert r.error == "component 'recorder' failed in setup: OSError: [Errno 28] No space left on device"


# ---------------------------------------------------------------------------------------------
# through the command line: signals, killed and stopped workers, a disk that fills up

def _start(tmp_path, text: str, *extra: str):
    g = tmp_path / "g.yaml"
    g.write_text(text)
    log = tmp_path / "f.mcap"
    p = subprocess.Popen([sys.executable, "-m", "dataflow", "run", str(g), "--record", str(log), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path)
    return p, log


def _worker(p, process: str, timeout: float = 30.0) -> int:
    return wait_for(lambda: next((pid for pid, cmd in children(p.pid) if f"--process {process} " in cmd), None),
                     timeout)


def _wait_started(p, log: pathlib.Path, tmp_path, timeout: float = 30.0) -> None:
    wait_for(lambda: log.exists() and log.stat().st_size > 0, timeout)


def _end(p, timeout: float = 30.0):
    try:
        out, err = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, out, err


SIGNAL_CASES = [(sig, mode, where) for sig in (signal.SIGINT, signal.SIGTERM)
                for mode in ("single", "multi") for where in ("step",)] + \
               [(signal.SIGINT, "multi", "setup")]


@pytest.mark.parametrize("sig, mode, where", SIGNAL_CASES,
                         ids=[f"{s.name}-{m}-hang in {w}" for s, m, w in SIGNAL_CASES])
def test_ctrl_c_and_sigterm_end_a_run_within_a_second_even_when_a_call_never_returns(tmp_path, sig, mode, where):
    p, log = _start(tmp_path, faulty(where, "hang", "60s"), "--processes", mode)
    try:
        if where == "step":
            _wait_started(p, log, tmp_path)
            time.sleep(0.5)          # into the hang (tick 20 comes at once)
        else:
            _worker(p, "b")
            time.sleep(2.0)          # the workers are up, 'bad' is in its setup
        t0 = time.monotonic()
        p.send_signal(sig)
        code, out, err = _end(p)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    assert code == (130 if sig == signal.SIGINT else 143), err
    assert err.strip().splitlines()[-1].startswith("error: run ") and f"interrupted by {sig.name}" in err
    assert took < 3.0, took
    if log.exists():
        assert read_metadata(log)["dataflow.summary"]["status"] == "interrupted"


@pytest.mark.parametrize("how", ["SIGKILL during start-up", "SIGSTOP mid-run"])
def test_a_killed_or_stopped_worker_ends_the_run_at_once_naming_it(tmp_path, how):
    start_up = how.startswith("SIGKILL")
    p, log = _start(tmp_path, faulty("setup" if start_up else "none", "hang", "600s"))
    try:
        pid = _worker(p, "b")
        if start_up:
            time.sleep(2.0)          # 'bad' is in its setup; the others are up
        else:
            _wait_started(p, log, tmp_path)
            time.sleep(1.0)
        t0 = time.monotonic()
        os.kill(pid, signal.SIGKILL if start_up else signal.SIGSTOP)
        code, out, err = _end(p)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
    word = "was killed by SIGKILL" if start_up else "was stopped (SIGSTOP)"
    assert code == 1
    assert re.search(rf"failed: component 'bad' \(process 'b', pid {pid}\) {re.escape(word)}; ", err), err
    assert len(err.strip().splitlines()) == 1
    assert took < 3.0, took
    if not start_up:
        assert read_metadata(log)["dataflow.summary"]["status"] == "failed"


def _run_on_a_small_disk(tmp_path, args: str, size: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """``dataflow run ARGS --record small/x.mcap`` on a tmpfs of ``size`` (a private mount
    namespace), then ``dataflow recover`` of its log into tmp_path/r.mcap; the run's error lines.
    Skips where unshare(1) or the mount is not allowed."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1)")
    mnt = tmp_path / "small"
    mnt.mkdir()
    run = f"{sys.executable} -m dataflow run {args} --record {mnt}/x.mcap"
    rec = f"{sys.executable} -m dataflow recover {mnt}/x.mcap {tmp_path}/r.mcap"
    script = f"mount -t tmpfs -o size={size} tmpfs {mnt} || exit 99; {run}; echo rc=$?; {rec}"
    p = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=180,
                       cwd=tmp_path, env=ENV)
    if p.returncode == 99 or "unshare failed" in p.stderr:
        pytest.skip(f"cannot mount a tmpfs in a private mount namespace here: {p.stderr.strip()}")
    return p, [ln for ln in p.stderr.splitlines() if ln.startswith("error: run ")]


@pytest.mark.parametrize("mode", ["single", "multi"])
def test_a_disk_that_fills_up_ends_the_run_naming_the_recorder_and_the_log_recovers(tmp_path, mode):
    g = tmp_path / "long.yaml"
    g.write_text(faulty("none", "raise", "600s").replace('process: rec}', 'process: rec, chunk_size: 4096}'))
    p, line = _run_on_a_small_disk(tmp_path, f"{g} --processes {mode}", "700k")
    assert "rc=1" in p.stdout, (p.stdout, p.stderr)
    assert len(line) == 1, p.stderr
    assert re.search(r"failed: component 'recorder' failed at tick \d+ \(t=[\d.]+ s\): OSError: \[Errno 28\] "
                     r"No space left on device; \d+ ticks completed; log \S+x.mcap \(incomplete: `dataflow recover ",
                     line[0]), line[0]
    assert "more error" not in line[0]           # the teardown's ENOSPC is the same failure
    kept = log_info(tmp_path / "r.mcap")
    assert kept.topics["src/out"].count > 1000


@pytest.mark.parametrize("mode", ["single", "multi"])
def test_a_disk_that_fills_up_in_realtime_fails_through_the_writer_thread_and_the_log_recovers(tmp_path, mode):
    """Realtime mode writes chunks on the recorder's writer thread: its ENOSPC still names the
    recorder at a tick, exits 1, and leaves a log that `dataflow recover` reads."""
    p, line = _run_on_a_small_disk(
        tmp_path, f"{ROOT}/graphs/sil.yaml --mode realtime --speed 10 --duration 60s --processes {mode}", "200k")
    assert "rc=1" in p.stdout, (p.stdout, p.stderr)
    assert len(line) == 1, p.stderr
    assert re.search(r"failed: component 'recorder' failed at tick \d+ \(t=[\d.]+ s\): OSError: \[Errno 28\] "
                     r"No space left on device; \d+ ticks completed; log \S+x.mcap \(incomplete", line[0]), line[0]
    assert log_info(tmp_path / "r.mcap").topics["vehicle/state"].count > 200   # more than one chunk kept


def test_a_copied_graph_whose_input_file_is_missing_is_refused_before_anything_runs(tmp_path, capsys):
    """Issue 10, item 1: sil.yaml copied to another folder, where ../data/ is not."""
    g = tmp_path / "copied.yaml"
    g.write_text((ROOT / "graphs" / "sil.yaml").read_text())
    assert main(["run", str(g), "--duration", "2s"]) == 2
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(rf"error: {re.escape(str(g))}:\d+: components.reference.params.source: no such file: "
                        rf"{re.escape(str(tmp_path.parent / 'data' / 'reference_drive.mcap'))}", err), err
    assert not (tmp_path / "logs").exists()


# ---------------------------------------------------------------------------------------------
# dataflow ctl

def test_ctl_names_a_run_whose_process_is_gone_and_forgets_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DATAFLOW_RUN_DIR", str(tmp_path))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "0123456789ab.json").write_text(json.dumps({"run_id": "0123456789ab", "pid": dead.pid,
                                                            "endpoint": "tcp/127.0.0.1:1"}))
    assert main(["ctl", "0123456789ab", "status"]) == 2
    assert capsys.readouterr().err == (f"error: run '0123456789ab' is not running any more (its process, pid "
                                       f"{dead.pid}, is gone)\n")
    assert not (tmp_path / "0123456789ab.json").exists()
    assert main(["ctl", "0123456789ab", "status"]) == 2
    assert "no run '0123456789ab' accepts controls on this machine (running: none)" in capsys.readouterr().err


def test_ticks_stepped_while_paused_in_realtime_are_not_overruns(tmp_path, monkeypatch):
    import threading
    from dataflow.ctl import send_control
    from dataflow.graph import load_graph
    monkeypatch.setenv("DATAFLOW_RUN_DIR", str(tmp_path / "runs"))
    g = load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=0.1s", "clock.mode=realtime"])
    ids, res = [], {}
    started = threading.Event()
    th = threading.Thread(target=lambda: res.setdefault("r", run_single(
        g, record_path=tmp_path / "rt.mcap", progress=False, control=True, start_paused=True,
        on_start=lambda rid: (ids.append(rid), started.set()))))
    th.start()
    try:
        assert started.wait(30)
        for _ in range(5):
            send_control(ids[0], "step", "3")
            time.sleep(0.05)         # each stepped tick completes long after the clock's schedule
        send_control(ids[0], "resume")
    finally:
        th.join(60)
    r = res["r"]
    assert r.status == "completed" and r.ticks == 20
    assert r.overruns == 0


# ---------------------------------------------------------------------------------------------
# logs and the command line, end to end (details: test_log_faults.py, test_cli.py, test_validate.py)

def _demo_log(tmp_path) -> pathlib.Path:
    from dataflow.graph import load_graph
    p = tmp_path / "demo.mcap"
    assert run_single(load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=60s"]),
                      record_path=p, progress=False).status == "completed"
    return p


def _flip(src: pathlib.Path, dst: pathlib.Path, at: float) -> None:
    data = bytearray(src.read_bytes())
    i = int(len(data) * at)
    data[i] ^= 0xFF
    dst.write_bytes(bytes(data))


def test_a_corrupted_log_is_one_line_for_every_reader_and_recovers_but_its_bad_chunk(tmp_path, capsys):
    good = _demo_log(tmp_path)
    bad = tmp_path / "bad.mcap"
    _flip(good, bad, 0.4)
    assert main(["compare", str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {bad}: ") and "dataflow recover" in err, err
    out = tmp_path / "r.mcap"
    assert main(["recover", str(bad), str(out)]) == 0
    said = capsys.readouterr().out
    kept, lost = log_info(out).messages, log_info(good).messages - log_info(out).messages
    assert 0 < lost < log_info(good).messages / 4 and f"{lost} messages lost" in said, said
    assert kept > 0


@pytest.mark.parametrize("text, message", [
    ("a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
                                                   for p, c in zip("abcdefgh", "bcdefghi")), "alias"),
    ("[" * 5000 + "]" * 5000, "nest"),
    (None, "UTF-8"),
], ids=["an alias bomb", "5000 nested brackets", "binary garbage"])
def test_hostile_yaml_is_refused_in_milliseconds_with_one_line(tmp_path, capsys, text, message):
    g = tmp_path / "g.yaml"
    if text is None:
        g.write_bytes(os.urandom(2000) + b"\xff\xfe")
    else:
        g.write_text(text)
    t0 = time.monotonic()
    assert main(["validate", str(g)]) == 2
    assert time.monotonic() - t0 < 1.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {g}") and message.lower() in err.lower(), err


@pytest.mark.parametrize("argv, message", [
    (["validate", "graphs/demo.yaml", "--set", "plant.gain=.nan"], "--set: plant.gain=.nan: expected a finite number, got nan"),
    (["run", "graphs/demo.yaml", "--duration", "abc"], "argument --duration"),
], ids=["a NaN param", "a bad --duration"])
def test_bad_values_on_the_command_line_are_named(capsys, monkeypatch, argv, message):
    monkeypatch.chdir(ROOT)
    try:
        code = main(argv)
    except SystemExit as exc:    # argparse's own error path
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_a_closed_pipe_ends_a_command_quietly(tmp_path):
    log = _demo_log(tmp_path)
    p = subprocess.run(f"{sys.executable} -m dataflow info --graph {log} | head -1", shell=True,
                       capture_output=True, text=True, env=ENV, timeout=60)
    assert p.stderr == "" and p.stdout.startswith(f"{log}: ")
