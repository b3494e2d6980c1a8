"""Multi-process start-up: a worker stuck while starting is named with where it is stuck, and a
peer session declares nothing before its links are up."""

import pathlib
import re

from dataflow.graph import parse_graph
from dataflow.supervisor import run_multi
from dataflow.transport import free_port, open_listening, open_session, wait_peers

STUCK = """\
name: stuck
clock: {period: 5ms, duration: 1s}
components:
  src: {type: tests.kit:Source}
  hang: {type: tests.kit:HangInSetup}
  gain: {type: tests.kit:Gain, inputs: {x: src/out}}
"""


def test_a_worker_stuck_while_starting_is_named_with_where_it_is_stuck(tmp_path):
    g = parse_graph(STUCK, file="stuck.yaml")
    r = run_multi(g, progress=False, start_timeout=2.0)
    assert r.status == "failed"
    assert "\n" not in r.error
    assert r.error.startswith("start timeout (2 s): component 'hang' (process 'hang', pid "), r.error
    # the innermost frame of the thread that sets the components up, from the stacks it dumped on SIGUSR1
    m = re.search(r"\) did not return from setup; it is stuck at (\S+):(\d+) in (\w+): (.*) \(all threads: (\S+)\)$",
                  r.error)
    assert m, r.error
    file, _, fn, src, stacks = m.groups()
    assert (file, fn) == ("tests/kit.py", "setup") and "Event().wait()" in src
    dump = pathlib.Path(stacks).read_text()
    assert "start_components" in dump and "Thread 0x" in dump
    pathlib.Path(stacks).unlink()
    assert r.processes == 3


def test_wait_peers_counts_the_links_that_came_up():
    a, ep = open_listening("127.0.0.1", [])
    dead = f"tcp/127.0.0.1:{free_port()}"
    b = open_session(connect=[ep, dead])
    try:
        assert wait_peers(b, 1, 10.0) == 1          # as soon as the live one is up
        assert wait_peers(b, 2, 0.3) == 1           # the dead one never comes: bounded
    finally:
        b.close()
        a.close()
