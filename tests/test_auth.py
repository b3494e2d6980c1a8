"""User/password authentication between hosts, passed through to zenoh by the graph's zenoh_config."""

from tests.test_hosts import finish, msgs, single_log, start, write_graph
from dataflow.transport import free_port


def _auth_files(d):
    (d / "users.txt").write_text("ctl:s3cret\nsim:other\n")
    (d / "srv.json5").write_text('{transport: {auth: {usrpwd: {user: "sim", password: "other", '
                                 'dictionary_file: "%s"}}}}' % (d / "users.txt"))
    (d / "cli.json5").write_text('{transport: {auth: {usrpwd: {user: "ctl", password: "s3cret", '
                                 'dictionary_file: "%s"}}}}' % (d / "users.txt"))
    (d / "bad.json5").write_text('{transport: {auth: {usrpwd: {user: "ctl", password: "wrong", '
                                 'dictionary_file: "%s"}}}}' % (d / "users.txt"))


def test_two_hosts_with_user_password_authentication(tmp_path):
    _auth_files(tmp_path)
    port = free_port()
    g = write_graph(tmp_path, f"{{listen: [tcp/127.0.0.1:{port}], zenoh_config: srv.json5}}",
                    f"{{connect: [tcp/127.0.0.1:{port}], zenoh_config: cli.json5}}")
    b = start("run", str(g), "--host", "ctl", cwd=tmp_path)
    a = start("run", str(g), "--host", "sim", "--record", str(tmp_path / "a.mcap"), cwd=tmp_path)
    (ca, _, ea), (cb, _, eb) = finish(a, b)
    assert (ca, cb) == (0, 0), (ea, eb)
    assert msgs(tmp_path / "a.mcap") == msgs(single_log(g, tmp_path))
    # a wrong password: the session is refused, the clock host gives up naming what never came
    g2 = write_graph(tmp_path, f"{{listen: [tcp/127.0.0.1:{port}], zenoh_config: srv.json5}}",
                     f"{{connect: [tcp/127.0.0.1:{port}], zenoh_config: bad.json5}}")
    b = start("run", str(g2), "--host", "ctl", "--start-timeout", "3", cwd=tmp_path)
    a = start("run", str(g2), "--host", "sim", "--start-timeout", "3", "--no-record", cwd=tmp_path)
    (ca, _, ea), (cb, _, eb) = finish(a, b)
    assert ca == 1 and "controller (on host(s) ctl) did not announce themselves" in ea, ea
    assert cb == 1
