import subprocess
import sys
import textwrap

import pytest

from dataflow.cli import main
from dataflow.graph import GraphError, parse_graph, load_graph

GOOD = """\
name: g
clock: {period: 5ms, duration: 1s}
components:
  src:
    type: tests.kit:Source
  gain:
    type: tests.kit:Gain
    params: {k: 3.0}
    inputs: {x: src/out}
"""


def err(text: str, sets=None) -> str:
    with pytest.raises(GraphError) as ei:
        parse_graph(textwrap.dedent(text), file="g.yaml", sets=sets)
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


def test_good_graph_loads_frozen_and_ordered():
    g = parse_graph(GOOD, file="g.yaml")
    assert list(g.components) == ["src", "gain", "recorder"]
    assert g.components["gain"].params.k == 3.0
    assert g.clock.n_ticks == 200
    assert [e.topic for e in g.components["recorder"].inputs] == ["gain/y", "src/out"]
    with pytest.raises(Exception):
        g.components["gain"].params.k = 1.0


BAD = [
    ("unknown top-level key",
     GOOD + "colour: red\n",
     "g.yaml:10: colour: unknown key (known: clock, clock_host, components, cpus, description, events, hosts, name, record, report, ros2, seed)"),
    ("unknown component key",
     GOOD.replace("    params: {k: 3.0}\n", "    params: {k: 3.0}\n    priority: 1\n"),
     "g.yaml:9: components.gain.priority: unknown key (known: description, host, inputs, params, period, process, type)"),
    ("type does not resolve",
     GOOD.replace("tests.kit:Gain", "tests.kit:Gane"),
     "g.yaml:7: components.gain.type: module 'tests.kit' has no 'Gane'"),
    ("unknown param",
     GOOD.replace("{k: 3.0}", "{kk: 3.0}"),
     "g.yaml:8: components.gain.params.kk: unknown param (known: k)"),
    ("mistyped param",
     GOOD.replace("{k: 3.0}", "{k: fast}"),
     "g.yaml:8: components.gain.params.k: expected a number, got a string 'fast'"),
    ("input not connected",
     GOOD.replace("    inputs: {x: src/out}\n", ""),
     "g.yaml:6: components.gain.inputs: input 'x' is not connected"),
    ("unknown input port",
     GOOD.replace("{x: src/out}", "{x: src/out, z: src/out}"),
     "g.yaml:9: components.gain.inputs.z: Gain has no input 'z' (inputs: x)"),
    ("unknown producer",
     GOOD.replace("{x: src/out}", "{x: sauce/out}"),
     "g.yaml:9: components.gain.inputs.x: no component 'sauce' (components: src, gain)"),
    ("producer has no such port",
     GOOD.replace("{x: src/out}", "{x: src/output}"),
     "g.yaml:9: components.gain.inputs.x: src (Source) has no output 'output' (outputs: out)"),
    ("port types differ",
     GOOD + "  sink:\n    type: tests.kit:OtherSink\n    inputs: {x: gain/y}\n",
     "g.yaml:12: components.sink.inputs.x: type mismatch: gain/y carries tests/msg/Num, sink.x expects tests/msg/Other"),
    ("period not a multiple of the tick",
     GOOD.replace("    type: tests.kit:Source\n", "    type: tests.kit:Source\n    period: 7ms\n"),
     "g.yaml:6: components.src.period: 7ms is not a multiple of the clock period (5 ms)"),
    ("non-positive period",
     GOOD.replace("period: 5ms", "period: 0ms"),
     "g.yaml:2: clock.period: must be positive, got '0ms'"),
    ("bad duration",
     GOOD.replace("duration: 1s", "duration: soon"),
     "g.yaml:2: clock.duration: expected a duration such as 5ms or 60s, got 'soon'"),
    ("unknown policy",
     GOOD.replace("{x: src/out}", "{x: {from: src/out, policy: newest}}"),
     "g.yaml:9: components.gain.inputs.x.policy: unknown policy 'newest' (known: latest, fifo, trigger, sync)"),
    ("duplicate key",
     GOOD.replace("    params: {k: 3.0}\n", "    params: {k: 3.0}\n    params: {k: 4.0}\n"),
     "g.yaml:9: components.gain.params: duplicate key"),
    ("record pattern matches nothing",
     GOOD + "record: {topics: [nothing/*]}\n",
     "g.yaml:10: record.topics: pattern 'nothing/*' matches no topic (topics: gain/y, src/out)"),
    ("reserved name",
     GOOD + "  recorder:\n    type: tests.kit:Source\n",
     "g.yaml:10: components.recorder: the name 'recorder' is reserved for the recorder the record: section adds"),
    ("invalid yaml",
     "name: g\ncomponents: [\n",
     "g.yaml:3: invalid YAML: expected the node content, but found '<stream end>'"),
    # one helper writes every "unknown key" line: each section's, byte for byte as before
    ("unknown clock key",
     GOOD.replace("duration: 1s}", "duration: 1s, tick: 1ms}"),
     "g.yaml:2: clock.tick: unknown key (known: duration, mode, period, speed, start, window)"),
    ("unknown record key",
     GOOD + "record: {topics: ['*'], compresion: lz4}\n",
     "g.yaml:10: record.compresion: unknown key (known: chunk_duration, chunk_size, compression, exclude, host, "
     "process, ros2_names, topics)"),
    ("unknown input key",
     GOOD.replace("{x: src/out}", "{x: {from: src/out, dealy: 1}}"),
     "g.yaml:9: components.gain.inputs.x.dealy: unknown key (known: delay, from, policy, tolerance)"),
    ("unknown host key",
     GOOD + "hosts:\n  a: {listen: [tcp/127.0.0.1:7447], port: 7447}\n",
     "g.yaml:11: hosts.a.port: unknown key (known: connect, listen, zenoh_config)"),
    ("input from no component/port",
     GOOD.replace("{x: src/out}", "{x: {from: srcout}}"),
     "g.yaml:9: components.gain.inputs.x.from: expected component/port, got 'srcout'"),
    ("input without from",
     GOOD.replace("{x: src/out}", "{x: {delay: 1}}"),
     "g.yaml:9: components.gain.inputs.x.from: expected component/port, got None"),
    ("event condition on no component/port",
     GOOD + "events:\n  - when: {topic: gainy, field: v, above: 1.0}\n",
     "g.yaml:11: events[0].when.topic: expected component/port, got 'gainy'"),
    ("unknown event condition key",
     GOOD + "events:\n  - when: {topic: gain/y, field: value, above: 1.0, hysteresis: 0.1}\n    set: {gain.k: 1.0}\n",
     "g.yaml:11: events[0].when.hysteresis: unknown key (known: above, below, field, topic)"),
]


@pytest.mark.parametrize("why, text, message", BAD, ids=[b[0] for b in BAD])
def test_bad_graphs_give_one_exact_line(why, text, message):
    assert err(text) == message


def test_algebraic_loop_is_rejected_and_delay_accepts_it():
    loop = """\
    name: loop
    components:
      a: {type: tests.kit:Adder, inputs: {a: b/y, b: a/y}}
      b: {type: tests.kit:Gain, inputs: {x: a/y}}
    """
    msg = err(loop)
    assert msg.startswith("g.yaml:3: components.a.inputs.")
    assert "algebraic loop" in msg and "put delay: 1 on one edge of the cycle" in msg
    ok = loop.replace("{a: b/y, b: a/y}", "{a: {from: b/y, delay: 1}, b: {from: a/y, delay: 1}}")
    g = parse_graph(textwrap.dedent(ok), file="g.yaml")
    assert list(g.components)[:2] == ["a", "b"]


def test_set_overrides_and_errors():
    g = parse_graph(GOOD, file="g.yaml", sets=["gain.k=5", "clock.duration=2s"])
    assert g.components["gain"].params.k == 5.0 and g.clock.n_ticks == 400
    assert "k: 5" in g.text  # the graph as run
    assert err(GOOD, ["gain.kk=5"]) == "--set: gain.kk=5: unknown param (known: k)"
    assert err(GOOD, ["gain.k=[1"]) == "--set: gain.k=[1: value '[1' is not valid YAML"
    assert err(GOOD, ["gian.k=1"]) == "--set: gian.k=1: no component 'gian' (components: src, gain)"
    assert err(GOOD, ["gain.k=abc"]) == "--set: gain.k=abc: expected a number, got a string 'abc'"


def test_cli_validate_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("{k: 3.0}", "{kk: 3.0}"))
    monkeypatch.chdir(tmp_path)
    assert main(["validate", str(bad)]) == 2
    out = capsys.readouterr()
    assert out.err.strip() == f"error: {bad}:8: components.gain.params.kk: unknown param (known: k)"
    assert main(["run", str(bad)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.yaml"]   # no logs/ created
    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    assert main(["validate", str(good)]) == 0
    assert "ok: graph 'g'" in capsys.readouterr().out


def test_missing_graph_file_is_one_line_status_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "dataflow", "validate", str(tmp_path / "nope.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"error: {tmp_path / 'nope.yaml'}: cannot read graph: No such file or directory"]


def test_every_shipped_graph_validates():
    import pathlib
    graphs = sorted((pathlib.Path(__file__).resolve().parents[2] / "graphs").glob("*.yaml"))
    assert graphs
    for p in graphs:
        load_graph(p)


def test_set_reads_exponent_numbers_and_graph_errors_pickle():
    import pickle
    g = parse_graph(GOOD, file="g.yaml", sets=["gain.k=1e5"])
    assert g.components["gain"].params.k == 100000.0
    e = pickle.loads(pickle.dumps(GraphError("g.yaml", 3, "name", "bad")))
    assert str(e) == "g.yaml:3: name: bad"


def test_settable_keys_come_from_the_params_even_of_a_graph_that_does_not_validate(tmp_path):
    from dataflow.graph import settable_keys
    p = tmp_path / "half.yaml"
    p.write_text(GOOD.replace("inputs: {x: src/out}", "inputs: {x: nowhere/out}")
                 + "  typo:\n    type: tests.kit:Nope\n")
    with pytest.raises(GraphError):
        load_graph(p)
    keys = settable_keys(p)
    assert [k for k in keys if not k.startswith("clock.")] == ["src.scale", "src.lag", "src.every", "gain.k"]
    assert "clock.duration" in keys and "clock.period" in keys


def test_a_component_only_for_readers_is_left_out_when_nothing_reads_it():
    """sil.yaml's scene (a viewer's pose) runs when the recorder or a viewer reads it, not with
    --no-record alone; the graph's text (what a worker parses) leaves it out too."""
    import pathlib
    from dataflow.graph import tap_params
    g = load_graph(pathlib.Path(__file__).resolve().parents[2] / "graphs" / "sil.yaml")
    assert "scene" in g.without_unread().components                     # the recorder reads it
    bare = g.without_recorder().without_unread()
    assert "scene" not in bare.components
    assert "scene" not in parse_graph(bare.text, file="x", base_dir=bare.base_dir).components
    assert set(bare.components) == set(g.components) - {"scene", "recorder"}
    viewed = g.without_recorder().with_tap("viewer", tap_params("viewer", {})).without_unread()
    assert "scene" in viewed.components
