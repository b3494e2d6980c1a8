"""The runtime's two-process loop against peers and a floor that run the same loop (issue 15).

    python bench/run.py --only loop_multi,peers --repeats 5     # loop_hz_multi and the peers, interleaved
    python bench/run.py --only peers                            # the peers alone (no ratios)
    DATAFLOW_BENCH_PEER_PYTHON=/work/peers-venv/bin/python python bench/run.py --only loop_multi,peers

The loop is loop_hz_multi's (bench/measures.py PLANT_LOOP: components/demo.py's first-order
plant and PI controller, 1 ms period, lockstep): the plant in one Python process, the controller
in another, one message each way a tick (the plant's y with the setpoint r, the controller's u),
the same arithmetic (bench/peers/loop_math.py):

- ``loop_hz_socketpair``: struct-packed doubles over a socketpair (AF_UNIX stream): the Python
  floor (bench/peers/socketpair_loop.py); always measured;
- ``loop_hz_dora``: a two-node dora-rs dataflow, the loop through dora's own inputs and outputs,
  run by ``dora run`` (the daemon in-process, no coordinator, loopback only; it ends with the
  dataflow, and is killed with its process group past a time bound): bench/peers/dora_*.py;
  needs ``pip install dora-rs==1.1.0 dora-rs-cli==1.1.0``;
- ``loop_hz_ezmsg``: two ezmsg units in two processes (Collection.process_components, spawn),
  through a GraphServer of its own on a free loopback port: bench/peers/ezmsg_loop.py; needs
  ``pip install ezmsg==3.9.0``.

A peer that is not installed is skipped with a one-line note (``pip install '.[peers]'``
installs both, pinned; they added only new packages to the project's interpreter here).  dora and ezmsg run under
``$DATAFLOW_BENCH_PEER_PYTHON`` when set (a venv of their own, when they would conflict with the
project's packages), else under this interpreter; the dora CLI is the one beside that
interpreter, else the one on PATH.

Timing, the same rule as the runtime's own end line (loop_hz_multi = ticks / the run's wall,
from the clock's start, once every worker is up, to the last tick): each peer's clock starts at
its first message, once both sides are up (the process start, imports, connecting excluded),
and stops after the last tick's reply; every tick in between counts (none is dropped as a
warm-up, for the runtime's loop cannot drop any either).  A peer runs for SECONDS of ticks.

``loop_multi_over_<peer>`` = loop_hz_multi / loop_hz_<peer> of the same repeat and tree,
computed by bench/run.py (RATIOS) once both are measured: the peers' measurements stay free of
dataflow (they measure the same for any tree), and loop_multi runs once a repeat, not once more
per peer.  Nothing here imports dataflow.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys

import measures as M

PEERS = pathlib.Path(__file__).resolve().parent / "peers"
SECONDS = 3.0                 # of ticks a peer loop runs [s of wall]
BOUND_S = SECONDS + 60.0      # a whole peer command, start-up and teardown included

RATIOS = {   # key -> (numerator, denominator, target)
    "loop_multi_over_socketpair": ("loop_hz_multi", "loop_hz_socketpair", 0.3),
    "loop_multi_over_dora": ("loop_hz_multi", "loop_hz_dora", 2.5),
    "loop_multi_over_ezmsg": ("loop_hz_multi", "loop_hz_ezmsg", 3.0),
}
KEYS = {
    "loop_hz_socketpair": ("Hz", "higher", "the same loop, 2 Python processes, a socketpair (the floor)"),
    "loop_hz_dora": ("Hz", "higher", "the same loop, 2 dora-rs nodes (dora run)"),
    "loop_hz_ezmsg": ("Hz", "higher", "the same loop, 2 ezmsg units in 2 processes"),
    **{k: ("x", "higher", f"{a} / {b}, same repeat; target >= {t:g}") for k, (a, b, t) in RATIOS.items()},
}

_noted: set[str] = set()


def note_once(text: str) -> None:
    if text not in _noted:
        _noted.add(text)
        print(f"  note: {text}", file=sys.stderr)


def ratios(got: dict) -> dict:
    """The RATIOS one tree's values of one repeat give."""
    return {k: got[a] / got[b] for k, (a, b, _) in RATIOS.items() if got.get(a) and got.get(b)}


def peer_python() -> str:
    return os.environ.get("DATAFLOW_BENCH_PEER_PYTHON") or sys.executable


def installed(python: str, module: str, dist: str) -> str | None:
    """The distribution's version if ``python`` imports ``module``, else None."""
    try:
        p = subprocess.run([python, "-c", f"import {module}, importlib.metadata as m; print(m.version({dist!r}))"],
                           capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return p.stdout.strip() if p.returncode == 0 else None


def run_bounded(args: list[str], cwd: pathlib.Path, result: pathlib.Path | None = None) -> dict:
    """Run a peer command in its own process group (all of it killed past BOUND_S); its result,
    {"ticks", "wall_s"}, from the file ``result`` or else its last stdout line."""
    cwd.mkdir(parents=True, exist_ok=True)
    p = subprocess.Popen(args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    cmd = " ".join(map(str, args))
    try:
        out, err = p.communicate(timeout=BOUND_S)
    except BaseException as exc:   # timed out or interrupted: the whole group, dora's nodes too
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        if isinstance(exc, subprocess.TimeoutExpired):
            raise M.BenchError(f"`{cmd}` did not end within {BOUND_S:g} s") from None
        raise
    try:
        if p.returncode != 0:
            raise ValueError
        return json.loads(result.read_text() if result else out.strip().splitlines()[-1])
    except (OSError, ValueError, IndexError):
        lines = [ln for ln in (err or out).splitlines() if ln.strip()]
        raise M.BenchError(f"`{cmd}` exited {p.returncode} without a result: "
                           f"{lines[-1] if lines else '(no output)'}") from None


def hz(res: dict, name: str) -> float:
    if res["wall_s"] < 2.0 or res["ticks"] < 100:
        raise M.BenchError(f"{name}: {res['ticks']} ticks in {res['wall_s']:.2f} s: too short to measure")
    return res["ticks"] / res["wall_s"]


def socketpair(tree, plan, scratch, shared):
    res = run_bounded([sys.executable, str(PEERS / "socketpair_loop.py"), "--seconds", str(SECONDS)], scratch)
    return {"loop_hz_socketpair": hz(res, "socketpair")}


DORA_FLOW = """\
nodes:
  - id: plant
    path: {python}
    args: {peers}/dora_plant.py {seconds} {out}
    inputs: {{u: controller/u}}
    outputs: [yr]
  - id: controller
    path: {python}
    args: {peers}/dora_controller.py
    inputs: {{yr: plant/yr}}
    outputs: [u]
"""


def dora(tree, plan, scratch, shared):
    python = peer_python()
    version = installed(python, "dora", "dora-rs")
    cli = shutil.which("dora", path=str(pathlib.Path(python).parent)) or shutil.which("dora")
    if version is None or cli is None:
        note_once(f"loop_hz_dora skipped: dora-rs (and its CLI) not installed for {python} "
                  "(pip install dora-rs==1.1.0 dora-rs-cli==1.1.0)")
        return {}
    note_once(f"dora-rs {version} ({python}, {cli})")
    where = scratch / "dora"
    out = where / "result.json"
    flow = M.graph_file(where, "dataflow", DORA_FLOW, python=python, peers=PEERS, seconds=SECONDS, out=out)
    res = run_bounded([cli, "run", str(flow), "--stop-after", f"{BOUND_S - 10:g}s"], where, out)
    return {"loop_hz_dora": hz(res, "dora")}


def ezmsg(tree, plan, scratch, shared):
    python = peer_python()
    version = installed(python, "ezmsg.core", "ezmsg")
    if version is None:
        note_once(f"loop_hz_ezmsg skipped: ezmsg not installed for {python} (pip install ezmsg==3.9.0)")
        return {}
    note_once(f"ezmsg {version} ({python})")
    out = scratch / "ezmsg.json"
    res = run_bounded([python, str(PEERS / "ezmsg_loop.py"), "--seconds", str(SECONDS), "--out", str(out)],
                      scratch, out)
    return {"loop_hz_ezmsg": hz(res, "ezmsg")}


MEASURES = (
    M.Measure("peer_socketpair", socketpair, ("loop_hz_socketpair",)),
    M.Measure("peer_dora", dora, ("loop_hz_dora",)),
    M.Measure("peer_ezmsg", ezmsg, ("loop_hz_ezmsg",)),
)
GROUP = ("peers", tuple(m.name for m in MEASURES))   # --only peers
