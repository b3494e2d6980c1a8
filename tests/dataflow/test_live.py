"""The live view (``--live``): it never changes the run or its log, it streams what it says it
does, and its bad input is one line before tick 0.  The test with Foxglove's own protocol
client (Node) is tests/live/test_foxglove_client.py."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time

import pytest

from dataflow.log import read_metadata
from dataflow.message import Encoded, message_type_from_schema
from tests.kit import ENV, ROOT, log_messages

SIL = str(ROOT / "graphs" / "sil.yaml")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dataflow(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dataflow", *args], capture_output=True, text=True, env=ENV,
                          cwd=ROOT, timeout=timeout)


def _run_params(path) -> tuple:
    meta = read_metadata(path)["dataflow.run"]
    return meta["params"], meta["seeds"], meta["graph"]


@pytest.mark.parametrize("processes", ["single", "multi"])
def test_a_viewer_changes_nothing_in_the_log_and_streams_what_its_rate_allows(tmp_path, processes):
    """The same messages, byte for byte, with and without --live; the viewer's count is the
    closed form of the decimation: 5 s of a 200 Hz topic at 50 Hz is one message in four."""
    plain, live = tmp_path / "plain.mcap", tmp_path / "live.mcap"
    a = dataflow("run", SIL, "--duration", "5s", "--processes", processes, "--record", str(plain))
    b = dataflow("run", SIL, "--duration", "5s", "--processes", processes, "--record", str(live),
                 "--live", f"127.0.0.1:{free_port()}")
    assert a.returncode == 0 and b.returncode == 0, (a.stderr, b.stderr)
    msgs = log_messages(plain)
    assert msgs == log_messages(live)
    assert _run_params(plain) == _run_params(live)   # the viewer is not a component of the run's record
    counts: dict[str, int] = {}
    for topic, *_ in msgs:
        counts[topic] = counts.get(topic, 0) + 1
    assert counts["vehicle/state"] == 1000 and counts["scene/pose"] == 250 and counts["reference/path"] == 1
    # at most 50 a second of sim time (200 Hz topics: one in four; the pose: all; the path: its
    # one) and of wall time: the run takes a fraction of a second
    most = sum(n // 4 if n == 1000 else n for n in counts.values())
    line = re.search(r"live view: (\d+) messages streamed \(at most 50 a second per topic\)", b.stderr)
    assert line, b.stderr
    wall = float(re.search(r"simulated in ([\d.]+) s", b.stdout)[1])
    assert 0 < int(line[1]) <= min(most, len(counts) * (50 * (wall + 0.5) + 1))


def test_live_rate_zero_streams_every_message(tmp_path):
    r = dataflow("run", SIL, "--duration", "2s", "--processes", "single", "--no-record",
                 "--live", f"127.0.0.1:{free_port()}", "--live-rate", "0")
    assert r.returncode == 0, r.stderr
    # 400 ticks: six 200 Hz topics, 100 poses, 1 path
    assert "live view: 2501 messages streamed\n" in r.stderr


def test_a_port_in_use_and_an_unknown_host_are_one_line_before_tick_0(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = dataflow("run", SIL, "--duration", "1s", "--record", str(tmp_path / "x.mcap"), "--live", f"127.0.0.1:{port}")
    assert r.returncode == 2
    assert r.stderr == f"error: --live 127.0.0.1:{port}: cannot listen there: the port is in use\n"
    assert not (tmp_path / "x.mcap").exists()
    r = dataflow("replay", str(tmp_path / "nothing.mcap"), "--replace", "reference", "--live", "no-such-host.invalid:8765")
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    r = dataflow("run", SIL, "--live", "no-such-host.invalid:8765")
    assert r.returncode == 2
    assert r.stderr.startswith("error: --live no-such-host.invalid:8765: unknown host (") and r.stderr.count("\n") == 1
    r = dataflow("run", SIL, "--live", "127.0.0.1:70000")
    assert (r.returncode, r.stderr) == (2, "error: --live 127.0.0.1:70000: port 70000 is out of range (1-65535)\n")


def test_live_wait_without_a_viewer_ends_the_run_naming_the_flag(tmp_path):
    t0 = time.monotonic()
    r = dataflow("run", SIL, "--duration", "1s", "--processes", "single", "--record", str(tmp_path / "x.mcap"),
                 "--live", f"127.0.0.1:{free_port()}", "--live-wait", "1")
    assert r.returncode == 1
    assert re.search(r"component 'viewer' failed in setup: RuntimeError: no viewer subscribed to "
                     r"ws://127\.0\.0\.1:\d+ within 1 s \(--live-wait\)", r.stderr), r.stderr
    assert time.monotonic() - t0 < 30


def test_a_component_named_viewer_is_told_to_rename_when_live_is_asked(tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text("name: v\nclock: {period: 5ms, duration: 1s}\ncomponents:\n"
                 "  viewer: {type: tests.kit:Source}\n")
    r = dataflow("run", str(g), "--live", f"127.0.0.1:{free_port()}")
    assert r.returncode == 2
    assert r.stderr == (f"error: {g}: components.viewer: the name is reserved for the live view that --live "
                        "adds: rename the component\n")


# ----------------------------------------------------------------------------- nested ROS 2 types

def test_pose_and_path_bytes_are_what_ros2s_own_serializer_writes():
    rosbags = pytest.importorskip("rosbags.typesys")
    import numpy as np

    from components.msgs import Path, PoseStamped, quaternion
    ts = rosbags.get_typestore(rosbags.Stores.ROS2_JAZZY)
    T, H = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    PS, Pose = ts.types["geometry_msgs/msg/PoseStamped"], ts.types["geometry_msgs/msg/Pose"]
    Pt, Q = ts.types["geometry_msgs/msg/Point"], ts.types["geometry_msgs/msg/Quaternion"]

    def pose(sec, nsec, x, y, z, q):
        return PS(header=H(stamp=T(sec=sec, nanosec=nsec), frame_id="map"),
                  pose=Pose(position=Pt(x=x, y=y, z=z), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3])))
    q = quaternion(0.01, -0.02, 2.5)
    assert bytes(ts.serialize_cdr(pose(12, 5_000_000, 1.5, -2.0, 0.1, q), PS.__msgtype__)) == \
        PoseStamped.of(12_005_000_000, 1.5, -2.0, 0.1, 0.01, -0.02, 2.5).to_bytes()
    xs, ys, yaws = np.array([0.0, 1.0, 2.5]), np.array([0.0, 0.5, 1.0]), np.array([0.0, 0.3, -3.0])
    poses = [pose(3, 7, x, y, 0.0, quaternion(0.0, 0.0, w)) for x, y, w in zip(xs, ys, yaws)]
    P = ts.types["nav_msgs/msg/Path"](header=H(stamp=T(sec=3, nanosec=7), frame_id="map"), poses=poses)
    assert bytes(ts.serialize_cdr(P, P.__msgtype__)) == Path.of(3_000_000_007, xs, ys, yaws).to_bytes()


def test_a_nested_type_read_from_a_log_is_carried_as_its_bytes():
    from components.msgs import Path
    T = message_type_from_schema(Path.schema_name, Path.schema_text)
    assert T is Path
    Other = message_type_from_schema("pkg/msg/Odd", "std_msgs/Header header\nstring note\n")
    assert issubclass(Other, Encoded) and Other.fields == ()
    assert Other.from_bytes(b"\x00\x01\x00\x00xyz").to_bytes() == b"\x00\x01\x00\x00xyz"
    with pytest.raises(ValueError, match="pkg/msg/Odd: expected CDR bytes"):
        Other.from_bytes(b"\x01\x00")


BIG = """\
name: big
clock: {period: 5ms, duration: 1s}
components:
  src: {type: tests.dataflow.test_live:BigSource, process: a}
  sink: {type: tests.dataflow.test_live:BigSink, inputs: {x: src/out}, process: b}
"""


def test_a_sample_too_big_to_cross_processes_is_named_not_lost(tmp_path):
    g = tmp_path / "big.yaml"
    g.write_text(BIG)
    r = dataflow("run", str(g), "--no-record", timeout=60)
    assert r.returncode == 1
    assert re.search(r"component .src. failed at tick 0 \(t=0.000 s\): src/out: a sample of \d+ bytes cannot cross "
                     r"to another process \(at most 47969:", r.stderr), r.stderr   # MAX_PAYLOAD less a frame's header


from dataflow import Component, Input, Output  # noqa: E402


class Blob(Encoded):
    _schema_name = "tests/msg/Blob"
    _schema_text = "uint8[] data\n"


class BigSource(Component):
    out = Output(Blob)

    def step(self, now, inputs):
        return {"out": Blob.from_bytes(b"\x00\x01\x00\x00" + (60_000).to_bytes(4, "little") + bytes(60_000))}


class BigSink(Component):
    x = Input(Blob)

    def step(self, now, inputs):
        return None


# ----------------------------------------------------------------------------- the layout

def test_the_shipped_layout_is_current_and_plots_fields_the_sil_graph_has():
    from components.viz.layout import PLOTS, layout_json
    from dataflow.graph import load_graph
    assert (ROOT / "docs" / "foxglove-layout.json").read_text() == layout_json()
    topics = load_graph(SIL).topics
    for _, series, _ in PLOTS:
        for path, _ in series:
            topic, field = path.rsplit(".", 1)
            assert field in topics[topic].fields, path
    assert topics["scene/pose"].schema_name == "geometry_msgs/msg/PoseStamped"
    assert topics["reference/path"].schema_name == "nav_msgs/msg/Path"
