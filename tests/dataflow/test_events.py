"""The graph's events: section: scheduled param changes, recorded each on its own topic."""

import textwrap

import pytest

from components.demo import first_order_step
from components.msgs import Scalar
from dataflow.events import Event
from dataflow.graph import GraphError, parse_graph
from dataflow.log import read_topic
from dataflow.single import run_single
from dataflow.supervisor import run_multi

GRAPH = """\
name: ev
clock: {period: 5ms, duration: 3s}
events:
  - name: heavier
    at: 1s
    set: {plant.gain: 4.0}
  - name: calmer
    when: {topic: plant/y, field: value, above: 0.9}
    set: {controller.kp: 0.5, controller.ki: 1.0}
components:
  setpoint: {type: components.demo:Setpoint}
  plant:
    type: components.demo:FirstOrderPlant
    inputs: {u: {from: controller/u, delay: 1}}
  controller:
    type: components.demo:PIController
    inputs: {measured: plant/y, setpoint: setpoint/r}
"""

TICK = 5_000_000


def _values(path, topic):
    return [(s.t, s.value.value) for s in read_topic(path, topic)]


def test_a_time_event_changes_the_plant_on_its_tick_and_is_recorded(tmp_path):
    g = parse_graph(GRAPH, file="ev.yaml")
    log = tmp_path / "ev.mcap"
    assert run_single(g, record_path=log, progress=False).status == "completed"
    ev = read_topic(log, "events/heavier")
    assert [(s.t, s.value.index, s.value.value) for s in ev] == [(1_000_000_000, 0, 4.0)]
    y = [v for _, v in _values(log, "plant/y")]
    u = [v for _, v in _values(log, "controller/u")]
    dt = TICK / 1e9
    k0 = 200                              # the tick of t = 1 s: the new gain from its step on
    for k in range(1, len(y)):
        uk = u[k - 2] if k >= 2 else 0.0  # the plant at tick k-1 holds the command of tick k-2
        gain = 4.0 if k - 1 >= k0 else 2.0
        assert y[k] == first_order_step(y[k - 1], uk, gain, 0.5, dt), k


def test_a_condition_event_fires_on_the_tick_after_the_signal_crosses(tmp_path):
    g = parse_graph(GRAPH, file="ev.yaml")
    log = tmp_path / "ev.mcap"
    run_single(g, record_path=log, progress=False)
    y = _values(log, "plant/y")
    first = next(t for t, v in y if v > 0.9)
    ev = read_topic(log, "events/calmer")
    assert [(s.t, s.value.index, s.value.value) for s in ev] == [(first + TICK, 1, 0.5)]
    # the controller's step of that tick already uses kp = 0.5, ki = 1.0 (its integral carries over)
    u = dict(_values(log, "controller/u"))
    r = dict(_values(log, "setpoint/r"))
    yd = dict(y)
    integral, dt = 0.0, TICK / 1e9
    for t in sorted(u):
        kp, ki = (0.5, 1.0) if t >= first + TICK else (1.0, 2.0)
        e = r[t] - yd[t]
        free = kp * e + ki * (integral + e * dt)
        out = min(max(free, -10.0), 10.0)
        if out == free:
            integral += e * dt
        assert u[t] == out, t


def test_events_give_the_same_log_single_and_multi_process(tmp_path):
    g = parse_graph(GRAPH, file="ev.yaml")
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    ra = run_single(g, record_path=a, progress=False)
    rb = run_multi(g, record_path=b, progress=False)
    assert ra.status == rb.status == "completed", (ra.error, rb.error)
    from dataflow.log import raw_messages
    ma = [(t, m.log_time, m.data) for t, _, m in raw_messages(a)]
    mb = [(t, m.log_time, m.data) for t, _, m in raw_messages(b)]
    assert ma == mb and any(t == "events/heavier" for t, _, _ in ma)


def _err(events_yaml: str) -> str:
    text = GRAPH.split("events:")[0] + textwrap.dedent(events_yaml) + "components:" + GRAPH.split("components:")[1]
    with pytest.raises(GraphError) as ei:
        parse_graph(text, file="ev.yaml")
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("events, expected", [
    ("events:\n  - {at: 1s, set: {plant.y0: 1.0}}\n",
     "ev.yaml:4: events[0].set.plant.y0: FirstOrderPlant.y0 cannot change during a run (tunable: gain, tau)"),
    ("events:\n  - {at: 1s, set: {plant.tau: -1.0}}\n",
     "ev.yaml:4: events[0].set.plant.tau: tau must be positive, got -1.0"),
    ("events:\n  - {at: 1s, set: {plant.gain: fast}}\n",
     "ev.yaml:4: events[0].set.plant.gain: expected a number, got a string 'fast'"),
    ("events:\n  - {at: 1s, set: {truck.gain: 1.0}}\n",
     "ev.yaml:4: events[0].set.truck.gain: no component 'truck' (components: setpoint, plant, controller)"),
    ("events:\n  - {at: 1s, when: {topic: plant/y, field: value, above: 1}, set: {plant.gain: 1.0}}\n",
     "ev.yaml:4: events[0]: an event has exactly one of at (a time) or when (a condition)"),
    ("events:\n  - {when: {topic: plant/y, field: speed, above: 1}, set: {plant.gain: 1.0}}\n",
     "ev.yaml:4: events[0].when.field: plant/y (Scalar) has no numeric field 'speed' (fields: value)"),
    ("events:\n  - {when: {topic: plant/z, field: value, above: 1}, set: {plant.gain: 1.0}}\n",
     "ev.yaml:4: events[0].when.topic: no topic 'plant/z' (topics: controller/u, plant/y, setpoint/r)"),
    ("events:\n  - {name: a, at: 1s, set: {plant.gain: 1.0}}\n  - {name: a, at: 2s, set: {plant.gain: 2.0}}\n",
     "ev.yaml:5: events[1].name: two events are named 'a'"),
    ("events:\n  - {at: soon, set: {plant.gain: 1.0}}\n",
     "ev.yaml:4: events[0].at: expected a duration such as 5ms or 60s, got 'soon'"),
    ("events:\n  - {at: 1s, sets: {plant.gain: 1.0}}\n",
     "ev.yaml:4: events[0].sets: unknown key (known: at, description, name, set, when)"),
])
def test_bad_events_give_one_line_naming_the_key(events, expected):
    assert _err(events) == expected


def test_the_events_name_is_reserved():
    text = GRAPH.replace("  setpoint: {type: components.demo:Setpoint}",
                         "  setpoint: {type: components.demo:Setpoint}\n  events: {type: components.demo:Setpoint}")
    with pytest.raises(GraphError, match="the name 'events' is reserved"):
        parse_graph(text, file="ev.yaml")


def test_an_event_message_is_its_index_and_value():
    e = Event.from_bytes(Event(index=3, value=0.5).to_bytes())
    assert (e.index, e.value) == (3, 0.5)
    assert Scalar(value=1.0).value == 1.0


def test_a_replay_keeps_the_events_of_live_components_and_drops_those_of_players(tmp_path):
    from dataflow.log import raw_messages
    from dataflow.replay import replay_graph
    g = parse_graph(GRAPH, file="ev.yaml")
    log = tmp_path / "ev.mcap"
    run_single(g, record_path=log, progress=False)
    # the plant comes from the log (its gain event is dropped: the log holds its effect); the
    # controller runs live and still gets its kp / ki change on the same tick
    rg = replay_graph(log, replace=["plant"])
    assert [e.name for e in rg.components["events"].params.schedule] == ["heavier", "calmer"]
    assert "_event_heavier" not in rg.components["plant"].input_ports
    assert "_event_calmer" in rg.components["controller"].input_ports
    out = tmp_path / "replay.mcap"
    assert run_single(rg, record_path=out, progress=False).status == "completed"
    a = sorted((t, m.log_time, m.data) for t, _, m in raw_messages(log))
    b = sorted((t, m.log_time, m.data) for t, _, m in raw_messages(out))
    assert a == b


def test_an_event_without_set_is_a_recorded_marker(tmp_path):
    text = GRAPH.replace("events:\n", "events:\n  - {name: lap, at: 0.5s}\n")
    g = parse_graph(text, file="ev.yaml")
    log = tmp_path / "m.mcap"
    run_single(g, record_path=log, progress=False)
    assert [(s.t, s.value.index) for s in read_topic(log, "events/lap")] == [(500_000_000, 0)]
