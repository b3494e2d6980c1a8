"""Reading policies, periods and delays, through the harness and through whole graphs."""

import textwrap

import pytest

from dataflow import Component, Input, Output, Sample
from dataflow.graph import parse_graph
from dataflow.single import run_single
from dataflow.testing import Harness, drive

from tests.kit import Gain, Num


class Seen(Component):
    """Publishes what it saw: count of fifo samples, held latest value, whether it ran."""

    a = Input(Num)
    b = Input(Num)
    out = Output(Num)

    def reset(self):
        self.log = []

    def step(self, now, inputs):
        self.log.append((now, inputs.a, inputs.b, set(inputs.new)))
        return {"out": Num(v=float(len(self.log)))}


def test_latest_holds_the_last_sample():
    h = Harness(Seen)
    h.step(a=Num(v=1.0))
    h.step()
    h.step(a=Num(v=2.0), b=Num(v=5.0))
    log = h.component.log
    assert [x[1].value.v for x in log] == [1.0, 1.0, 2.0]
    assert log[0][2] is None and log[2][2].value.v == 5.0
    assert [x[3] for x in log] == [{"a"}, set(), {"a", "b"}]
    assert [x[1].t for x in log] == [0, 0, 10_000_000]


def _log_new(self, now, inputs):
    self.log.append(set(inputs.new))


# eleven inputs i0..i10; its log says which brought a sample, step by step
Eleven = type("Eleven", (Component,), {**{f"i{j}": Input(Num) for j in range(11)},
                                       "reset": lambda self: setattr(self, "log", []), "step": _log_new})


def test_new_names_the_ports_of_every_combination_even_past_the_kept_ones():
    # 2,048 combinations of 11 inputs: more than the executor keeps built (1,024)
    h = Harness(Eleven)
    masks = [(m * 1237) % 2048 for m in range(2048)]   # every mask once, in a scrambled order
    for m in masks + masks[:50]:                         # and some again, kept or not
        h.step(**{f"i{j}": Num(v=float(m)) for j in range(11) if m >> j & 1})
    want = [{f"i{j}" for j in range(11) if m >> j & 1} for m in masks + masks[:50]]
    assert h.component.log == want


def test_fifo_gets_every_sample_since_the_last_step():
    h = Harness(Seen, policies={"a": "fifo"})
    h.step(a=[Num(v=1.0), Num(v=2.0)])
    h.step()
    log = h.component.log
    assert [s.value.v for s in log[0][1]] == [1.0, 2.0]
    assert log[1][1] == []


def test_trigger_runs_only_on_new_samples_and_publishes_nothing_otherwise():
    h = Harness(Seen, policies={"a": "trigger"})
    outs = [h.step(a=Num(v=1.0)), h.step(b=Num(v=3.0)), h.step(), h.step(a=Num(v=2.0))]
    assert [o["out"].v if o["out"] else None for o in outs] == [1.0, None, None, 2.0]
    # the latest b (sent while the component did not run) is there when it runs again
    assert h.component.log[1][2].value.v == 3.0


def test_sync_pairs_samples_of_equal_time_within_tolerance():
    h = Harness(Seen, policies={"a": "sync", "b": "sync"})
    ms = 1_000_000
    r1 = h.step(a=Sample(0, 0, Num(v=1.0)))                        # b missing: no step
    r2 = h.step(b=Sample(0, 0, Num(v=10.0)), a=Sample(5 * ms, 1, Num(v=2.0)))
    assert r1["out"] is None and r2["out"] is not None
    a, b = h.component.log[0][1], h.component.log[0][2]
    assert (a.t, b.t, a.value.v, b.value.v) == (0, 0, 1.0, 10.0)
    # tolerance: 1 ms apart matches only with a tolerance
    h2 = Harness(Seen, policies={"a": "sync", "b": "sync"})
    h2._bufs["a"].tolerance = 2 * ms
    out = h2.step(a=Sample(0, 0, Num(v=1.0)), b=Sample(1 * ms, 0, Num(v=2.0)))
    assert out["out"] is not None


def test_drive_scripts_inputs_and_stamps_outputs():
    out = drive(Gain, {"x": [Num(v=1.0), None, Num(v=4.0)]}, 3, params={"k": 0.5}, period="10ms")
    assert [(s.t, s.seq, s.value.v) for s in out["y"]] == [(0, 0, 0.5), (10_000_000, 1, 0.5),
                                                             (20_000_000, 2, 2.0)]


def test_harness_rejects_unknown_ports_and_params():
    with pytest.raises(KeyError, match="no input"):
        Harness(Gain).step(z=Num())
    from dataflow.params import ParamError
    with pytest.raises(ParamError, match="unknown param"):
        Harness(Gain, {"kk": 1})


def test_wrong_output_type_is_an_error_naming_the_port():
    from dataflow.executor import StepError
    from tests.kit import WrongOutput
    with pytest.raises(StepError, match="output 'y' expects Num, got Other"):
        Harness(WrongOutput, name="w").step()


def test_a_step_that_returns_a_message_instead_of_a_dict_is_an_error_naming_the_component():
    from dataflow import Component, Output
    from dataflow.executor import StepError

    class Bare(Component):
        y = Output(Num)

        def step(self, now, inputs):
            return Num(v=1.0)
    with pytest.raises(StepError, match=r"component 'b' failed at tick 0 \(t=0.000 s\): step returned Num; "
                                        r"expected a dict \{output port: message\} or None \(outputs: y\)"):
        Harness(Bare, name="b").step()


def _run(text, **kw):
    g = parse_graph(textwrap.dedent(text), file="t.yaml")
    return run_single(g, progress=False, **kw)


def test_periods_and_delays_in_a_graph(tmp_path):
    # src publishes every 4th tick; a fifo consumer running every tick sees 1 sample on those
    # ticks and 0 otherwise; a delayed edge sees the previous tick's sample
    log = tmp_path / "p.mcap"
    r = _run("""\
    name: p
    clock: {period: 5ms, duration: 100ms}
    components:
      src: {type: tests.kit:Source, period: 20ms}
      fifo: {type: tests.kit:Collect, inputs: {x: src/out}}
      slow: {type: tests.kit:Collect, period: 10ms, inputs: {x: {from: fifo/n, policy: fifo}}}
      late: {type: tests.kit:Gain, params: {k: 1.0}, inputs: {x: {from: src/out, delay: 1}}}
    """, record_path=log)
    assert r.status == "completed" and r.ticks == 20
    from dataflow.log import read_topic
    assert [s.value.v for s in read_topic(log, "fifo/n")] == [1.0, 0, 0, 0] * 5
    assert [s.t for s in read_topic(log, "src/out")] == [k * 20_000_000 for k in range(5)]
    # slow runs every 2nd tick and gets the 2 fifo samples of ticks 2k-1, 2k (1 at the start)
    assert [s.value.v for s in read_topic(log, "slow/n")] == [1.0] + [2.0] * 9
    late = read_topic(log, "late/y")
    assert [s.value.v for s in late[:6]] == [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]  # src's tick-4 sample at tick 5
