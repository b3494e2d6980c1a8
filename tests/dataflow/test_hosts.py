"""Distributed runs: several hosts simulated on one machine, each its own `dataflow run --host`
process with its own zenoh session on loopback endpoints, peer to peer and through a router."""

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from dataflow.graph import load_graph, parse_graph
from dataflow.log import log_info, read_metadata
from dataflow.single import run_single
from dataflow.transport import free_port
from tests.kit import children, log_messages, wait_for

ROOT = pathlib.Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))

GRAPH = """\
name: twohost
clock: {{period: 5ms, duration: {duration}}}
record: {{topics: ["*"], chunk_size: 4096}}
hosts:
  sim: {sim}
  ctl: {ctl}
clock_host: sim
components:
  setpoint: {{type: components.demo:Setpoint}}
  plant: {{type: components.demo:FirstOrderPlant, inputs: {{u: {{from: controller/u, delay: 1}}}}}}
  controller: {{type: components.demo:PIController, inputs: {{measured: plant/y, setpoint: setpoint/r}}, host: ctl}}
"""


def write_graph(tmp_path, sim, ctl, duration="4s"):
    g = tmp_path / "g.yaml"
    g.write_text(GRAPH.format(sim=sim, ctl=ctl, duration=duration))
    return g


def start(*args, cwd):
    if args and args[0] == "run" and "--start-timeout" not in args:
        args = (*args, "--start-timeout", "25")   # a failure to meet reports before the test's timeout
    return subprocess.Popen([sys.executable, "-m", "dataflow", *args], cwd=cwd, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def finish(*procs, timeout=60):
    out = []
    for p in procs:
        try:
            o, e = p.communicate(timeout=timeout)
        finally:
            if p.poll() is None:
                p.kill()
                p.communicate()
        out.append((p.returncode, o, e))
    return out


def single_log(g, tmp_path):
    p = tmp_path / "single.mcap"
    assert run_single(load_graph(g), record_path=p, progress=False).status == "completed"
    return p


def test_two_hosts_peer_to_peer_give_the_single_process_log(tmp_path):
    port = free_port()
    g = write_graph(tmp_path, f"{{listen: [tcp/127.0.0.1:{port}]}}", f"{{connect: [tcp/127.0.0.1:{port}]}}")
    b = start("run", str(g), "--host", "ctl", cwd=tmp_path)
    a = start("run", str(g), "--host", "sim", "--record", str(tmp_path / "a.mcap"), cwd=tmp_path)
    (ca, oa, ea), (cb, ob, eb) = finish(a, b)
    assert (ca, cb) == (0, 0), (ea, eb)
    assert "completed" in oa and "host ctl: run" in ob and "completed: 800 ticks, 4.000 s simulated" in ob
    assert log_messages(tmp_path / "a.mcap") == log_messages(single_log(g, tmp_path))


def test_realtime_overruns_are_reported_on_every_host_per_component(tmp_path):
    import re
    port = free_port()
    g = write_graph(tmp_path, f"{{listen: [tcp/127.0.0.1:{port}]}}", f"{{connect: [tcp/127.0.0.1:{port}]}}",
                    duration="0.5s")
    # paced 10000x faster than the wall clock: nearly every tick overruns its deadline
    extra = ("--mode", "realtime", "--speed", "10000", "--no-record")
    b = start("run", str(g), "--host", "ctl", *extra, cwd=tmp_path)
    a = start("run", str(g), "--host", "sim", *extra, cwd=tmp_path)
    (ca, oa, ea), (cb, ob, eb) = finish(a, b)
    assert (ca, cb) == (0, 0), (ea, eb)
    total = int(re.search(r"(\d+) overrun\(s\)", oa).group(1))
    assert total > 10
    # the clock host lists every overrun by the last group to finish, with its host
    blamed = dict((k, int(n)) for k, n in re.findall(r"([a-z,]+@[a-z]+) (\d+)", oa))
    assert sum(blamed.values()) == total and set(blamed) <= {"setpoint@sim", "plant@sim", "controller@ctl"}
    # the other host reports the run's count and its own share, per component
    assert f"overruns {total} in the run, {blamed.get('controller@ctl', 0)} last to finish on this host" in ob


def test_two_hosts_meet_through_dataflow_router(tmp_path):
    port = free_port()
    router = start("router", "--listen", f"tcp/127.0.0.1:{port}", cwd=tmp_path)
    try:
        assert router.stdout.readline().startswith("router listening on")
        ep = f"{{connect: [tcp/127.0.0.1:{port}]}}"
        g = write_graph(tmp_path, ep, ep)
        b = start("run", str(g), "--host", "ctl", cwd=tmp_path)
        a = start("run", str(g), "--host", "sim", "--record", str(tmp_path / "a.mcap"), cwd=tmp_path)
        (ca, _, ea), (cb, _, eb) = finish(a, b)
        assert (ca, cb) == (0, 0), (ea, eb)
        assert log_messages(tmp_path / "a.mcap") == log_messages(single_log(g, tmp_path))
    finally:
        router.send_signal(signal.SIGTERM)
        assert router.wait(10) == 0


@pytest.mark.parametrize("how", ["SIGKILL", "SIGSTOP"])
def test_a_dead_or_hung_worker_on_one_host_stops_every_host(tmp_path, how):
    port = free_port()
    g = write_graph(tmp_path, f"{{listen: [tcp/127.0.0.1:{port}]}}", f"{{connect: [tcp/127.0.0.1:{port}]}}",
                    duration="3600s")
    log = tmp_path / "a.mcap"
    b = start("run", str(g), "--host", "ctl", cwd=tmp_path)
    a = start("run", str(g), "--host", "sim", "--record", str(log), "--tick-timeout", "3", cwd=tmp_path)
    victim = None
    try:
        wait_for(lambda: log.exists() and log.stat().st_size > 30_000)
        victim = wait_for(lambda: [p for p, c in children(b.pid) if "--process controller" in c])[0]
        t0 = time.monotonic()
        os.kill(victim, getattr(signal, how))
        (ca, oa, ea), (cb, ob, eb) = finish(a, b, timeout=30)
        took = time.monotonic() - t0
    finally:
        if victim is not None and how == "SIGSTOP":
            try:
                os.kill(victim, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert ca != 0 and cb != 0, (ea, eb)
    assert "controller" in ea and len(ea.strip().splitlines()) == 1, ea
    assert took < 15
    info = log_info(log)                 # readable, every tick before the failure
    assert info.topics["plant/y"].count > 100
    assert read_metadata(log)["dataflow.summary"]["status"] == "failed"


def test_two_concurrent_runs_of_one_graph_on_one_router_stay_apart(tmp_path):
    port = free_port()
    router = start("router", "--listen", f"tcp/127.0.0.1:{port}", cwd=tmp_path)
    try:
        assert router.stdout.readline().startswith("router listening on")
        g = ROOT / "graphs" / "demo.yaml"
        runs = [start("run", str(g), "--connect", f"tcp/127.0.0.1:{port}", "--record", str(tmp_path / f"{i}.mcap"),
                      cwd=tmp_path) for i in range(2)]
        res = finish(*runs)
        assert [r[0] for r in res] == [0, 0], [r[2] for r in res]
        ref = single_log(g, tmp_path)
        assert log_messages(tmp_path / "0.mcap") == log_messages(ref) == log_messages(tmp_path / "1.mcap")
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


def test_an_unreachable_peer_host_gives_a_clear_error_within_the_start_timeout(tmp_path):
    dead = free_port()
    g = write_graph(tmp_path, "{}", f"{{connect: [tcp/127.0.0.1:{dead}]}}")
    t0 = time.monotonic()
    (code, out, err), = finish(start("run", str(g), "--host", "sim", "--start-timeout", "3",
                                     "--record", str(tmp_path / "x.mcap"), cwd=tmp_path))
    assert code == 1 and time.monotonic() - t0 < 20
    assert "start timeout (3 s): component(s) controller (on host(s) ctl) did not announce themselves" in err
    (code, out, err), = finish(start("run", str(g), "--host", "ctl", "--start-timeout", "2", cwd=tmp_path))
    assert code == 1 and "no run of graph 'twohost' from clock host 'sim' within 2 s" in err


def test_host_errors_in_the_graph():
    base = GRAPH.format(sim="{listen: [tcp/127.0.0.1:1]}", ctl="{}", duration="1s")
    from dataflow.graph import GraphError
    with pytest.raises(GraphError, match="components.controller.host: no host 'ctrl' .hosts: sim, ctl."):
        parse_graph(base.replace("host: ctl", "host: ctrl"), file="g.yaml")
    with pytest.raises(GraphError, match=r"hosts.sim.listen: expected a list of zenoh endpoints"):
        parse_graph(base.replace("{listen: [tcp/127.0.0.1:1]}", "{listen: 7447}"), file="g.yaml")
    with pytest.raises(GraphError, match="clock_host: no host 'moon'"):
        parse_graph(base.replace("clock_host: sim", "clock_host: moon"), file="g.yaml")


def test_a_sample_that_cannot_be_decoded_stops_the_run_naming_the_topic(tmp_path):
    import threading
    from dataflow.supervisor import run_multi
    from dataflow.transport import open_session
    port = free_port()
    router = start("router", "--listen", f"tcp/127.0.0.1:{port}", cwd=tmp_path)
    try:
        assert router.stdout.readline().startswith("router listening on")
        g = load_graph(ROOT / "graphs" / "demo.yaml", ["clock.duration=3600s"])
        res = {}
        th = threading.Thread(target=lambda: res.setdefault("r", run_multi(
            g, record_path=tmp_path / "d.mcap", run_id="garbled", progress=False,
            connect=[f"tcp/127.0.0.1:{port}"])))
        th.start()
        s = open_session(mode="client", connect=[f"tcp/127.0.0.1:{port}"])
        try:
            from dataflow.transport import FRAME, topic_ids
            pub = s.declare_publisher("dataflow/garbled/_link/setpoint/controller")
            garbage = FRAME.pack(topic_ids(g.topics)["setpoint/r"], 7, 0, 0, 0, 1) + b"garbage"
            for _ in range(600):                 # bounded: until the run has stopped (about 60 s at most)
                pub.put(garbage)
                th.join(0.1)
                if not th.is_alive():
                    break
        finally:
            s.close()
        th.join(30)
        r = res["r"]
        assert r.status == "failed"
        assert "cannot decode a sample on topic 'setpoint/r' from process 'setpoint'" in r.error
        # the garbage may come before the recorder is set up (then there is no log, and the
        # result says so), or later: then the log is finished and readable
        assert (tmp_path / "d.mcap").exists() == (r.log is not None) and not r.log_note
        if r.log is not None:
            assert log_info(r.log).metadata["dataflow.summary"]["status"] == "failed"
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)


def _certs(d):
    import shutil
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    run = lambda *a: subprocess.run(["openssl", *a], cwd=d, check=True, capture_output=True, timeout=60)
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=dataflow-test-ca")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "key.pem", "-out", "srv.csr", "-subj", "/CN=localhost")
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("x509", "-req", "-in", "srv.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out", "cert.pem",
        "-days", "2", "-extfile", "ext.cnf")
    (d / "srv.json5").write_text('{transport: {link: {tls: {listen_private_key: "%s", listen_certificate: "%s", '
                                 'root_ca_certificate: "%s"}}}}' % (d / "key.pem", d / "cert.pem", d / "ca.pem"))
    (d / "cli.json5").write_text('{transport: {link: {tls: {root_ca_certificate: "%s"}}}}' % (d / "ca.pem"))


def _secured_pair(tmp_path, ep, srv, cli, bad):
    """Two hosts whose sessions use zenoh config files: they meet and give the single-process log;
    with ``bad`` for the second host's config (None: no file) it cannot join, and the clock host
    gives up naming what never came."""
    side = lambda conf: f", zenoh_config: {conf}" if conf else ""   # noqa: E731
    g = write_graph(tmp_path, f"{{listen: [{ep}]{side(srv)}}}", f"{{connect: [{ep}]{side(cli)}}}")
    b = start("run", str(g), "--host", "ctl", cwd=tmp_path)
    a = start("run", str(g), "--host", "sim", "--record", str(tmp_path / "a.mcap"), cwd=tmp_path)
    (ca, _, ea), (cb, _, eb) = finish(a, b)
    assert (ca, cb) == (0, 0), (ea, eb)
    assert log_messages(tmp_path / "a.mcap") == log_messages(single_log(g, tmp_path))
    g2 = write_graph(tmp_path, f"{{listen: [{ep}]{side(srv)}}}", f"{{connect: [{ep}]{side(bad)}}}")
    b = start("run", str(g2), "--host", "ctl", "--start-timeout", "3", cwd=tmp_path)
    a = start("run", str(g2), "--host", "sim", "--start-timeout", "3", "--no-record", cwd=tmp_path)
    (ca, _, ea), (cb, _, eb) = finish(a, b)
    assert ca == 1 and "controller (on host(s) ctl) did not announce themselves" in ea, ea
    assert cb == 1


def test_two_hosts_over_tls_with_the_graphs_zenoh_config_files(tmp_path):
    _certs(tmp_path)
    # without the CA, the second host cannot join
    _secured_pair(tmp_path, f"tls/localhost:{free_port()}", "srv.json5", "cli.json5", None)


def test_two_hosts_with_user_password_authentication(tmp_path):
    """transport.auth.usrpwd through the hosts' zenoh_config; a wrong password is refused."""
    users = tmp_path / "users.txt"
    users.write_text("ctl:s3cret\nsim:other\n")
    for name, user, pw in (("srv", "sim", "other"), ("cli", "ctl", "s3cret"), ("bad", "ctl", "wrong")):
        (tmp_path / f"{name}.json5").write_text(
            '{transport: {auth: {usrpwd: {user: "%s", password: "%s", dictionary_file: "%s"}}}}' % (user, pw, users))
    _secured_pair(tmp_path, f"tcp/127.0.0.1:{free_port()}", "srv.json5", "cli.json5", "bad.json5")


def _netns_pair():
    """Two network namespaces joined by a veth pair: test hosts at 10.213.<n>.1 and .2."""
    import shutil
    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs root and iproute2 for network namespaces")
    tag = f"{os.getpid() % 10000}"
    a, b = f"dfa{tag}", f"dfb{tag}"
    net = f"10.213.{os.getpid() % 200 + 10}"
    cmds = [["netns", "add", a], ["netns", "add", b],
            ["link", "add", f"va{tag}", "type", "veth", "peer", "name", f"vb{tag}"],
            ["link", "set", f"va{tag}", "netns", a], ["link", "set", f"vb{tag}", "netns", b],
            ["-n", a, "addr", "add", f"{net}.1/24", "dev", f"va{tag}"],
            ["-n", b, "addr", "add", f"{net}.2/24", "dev", f"vb{tag}"],
            ["-n", a, "link", "set", f"va{tag}", "up"], ["-n", b, "link", "set", f"vb{tag}", "up"],
            ["-n", a, "link", "set", "lo", "up"], ["-n", b, "link", "set", "lo", "up"]]
    for c in cmds:
        r = subprocess.run(["ip", *c], capture_output=True, text=True, timeout=30)
        if r.returncode != 0:
            subprocess.run(["ip", "netns", "del", a], capture_output=True, timeout=30)
            subprocess.run(["ip", "netns", "del", b], capture_output=True, timeout=30)
            pytest.skip(f"network namespaces do not work here: ip {' '.join(c)}: {r.stderr.strip()}")
    return a, b, f"{net}.1"


def test_hosts_in_separate_network_namespaces(tmp_path):
    a, b, addr = _netns_pair()
    try:
        port = 7700 + os.getpid() % 200
        g = write_graph(tmp_path, f"{{listen: [tcp/{addr}:{port}]}}", f"{{connect: [tcp/{addr}:{port}]}}")
        in_ns = lambda ns, *args: subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, "-m", "dataflow", *args],
                                                   cwd=tmp_path, env=ENV, text=True, stdout=subprocess.PIPE,
                                                   stderr=subprocess.PIPE)
        pb = in_ns(b, "run", str(g), "--host", "ctl")
        pa = in_ns(a, "run", str(g), "--host", "sim", "--record", str(tmp_path / "a.mcap"))
        (ca, _, ea), (cb, _, eb) = finish(pa, pb)
        assert (ca, cb) == (0, 0), (ea, eb)
        assert log_messages(tmp_path / "a.mcap") == log_messages(single_log(g, tmp_path))
    finally:
        subprocess.run(["ip", "netns", "del", a], capture_output=True, timeout=30)
        subprocess.run(["ip", "netns", "del", b], capture_output=True, timeout=30)
