"""The Observer component: identity by default; noise, bias, dropouts and latency when asked."""

import numpy as np
import pytest

from components.msgs import Command, VehicleState
from components.sensors.observer import NOISE_GROUPS
from components.sensors.observer import Observer
from components.plant.vehicle import Vehicle10DoF
from dataflow import ParamError
from dataflow.testing import Harness

PERIOD_NS = 5_000_000


@pytest.fixture(scope="module")
def truth():
    """300 ticks of ground truth from the plant (a turn with speed changes)."""
    h = Harness(Vehicle10DoF, params={"vx0": 20.0})
    out = []
    for k in range(300):
        out.append(h.step(command=Command(torque=800.0 if k < 150 else -1500.0, steer=0.03))["state"])
    return out


def run(truth, params=None, seed=0):
    h = Harness(Observer, params=params or {}, seed=seed)
    return [h.step_samples(truth=m)["state"] for m in truth]


def test_defaults_are_the_identity_bit_for_bit(truth):
    out = run(truth)
    for k, (m, s) in enumerate(zip(truth, out)):
        assert s.t == k * PERIOD_NS
        assert s.value.to_bytes() == m.to_bytes()


def test_no_truth_yet_means_nothing_published():
    h = Harness(Observer, params={"noise": {"position": 1.0}})
    assert h.step() == {"state": None}


CONST = VehicleState(**{n: float(i + 1) for i, n in enumerate(VehicleState.fields)})
STD = {"position": 0.5, "angle": 0.01, "speed": 0.2, "rate": 0.003, "accel": 0.05}
BIAS = {"position": 1.0, "angle": -0.02, "speed": 0.1, "rate": 0.0, "accel": 0.3}


def test_noise_std_and_bias_per_group():
    """N = 4000 samples of a constant truth: per field, the sample std is the group's std within
    6 % (the estimate's own std is 1/sqrt(2N) = 1.1 %), the mean is truth + bias within 5 sigma
    of the mean's estimate; fields outside the groups are untouched (bit-exact)."""
    n = 4000
    h = Harness(Observer, params={"noise": STD, "bias": BIAS})
    vals = np.array([h.step(truth=CONST)["state"].values() for _ in range(n)])
    base = np.array(CONST.values())
    grouped = set()
    for group, names in NOISE_GROUPS.items():
        for name in names:
            i = VehicleState.fields.index(name)
            grouped.add(i)
            col = vals[:, i]
            assert col.std(ddof=1) == pytest.approx(STD[group], rel=0.06), name
            assert abs(col.mean() - (base[i] + BIAS[group])) < 5 * STD[group] / np.sqrt(n), name
    for i in set(range(len(base))) - grouped:
        assert np.all(vals[:, i] == base[i]), VehicleState.fields[i]
    # fields of one group are independent
    x, y = vals[:, VehicleState.fields.index("x")], vals[:, VehicleState.fields.index("y")]
    assert abs(np.corrcoef(x, y)[0, 1]) < 0.06


def test_bias_alone_is_a_constant_offset():
    h = Harness(Observer, params={"bias": {"rate": 0.01}})
    s = h.step(truth=CONST)["state"]
    assert s.yaw_rate == CONST.yaw_rate + 0.01 and s.omega_rr == CONST.omega_rr + 0.01
    assert s.x == CONST.x and s.ax == CONST.ax


def test_dropout_fraction():
    """p = 0.2 over N = 5000 ticks: the dropped fraction is within 4 sigma (0.023) of 0.2."""
    n, prob = 5000, 0.2
    h = Harness(Observer, params={"dropout": prob})
    dropped = sum(h.step(truth=CONST)["state"] is None for _ in range(n))
    assert abs(dropped / n - prob) < 4 * np.sqrt(prob * (1 - prob) / n)
    full = Harness(Observer, params={"dropout": 1.0})
    assert all(full.step(truth=CONST)["state"] is None for _ in range(50))


@pytest.mark.parametrize("latency", [1, 3, 10])
def test_latency_shifts_by_exactly_n_ticks_and_keeps_the_origin_time(truth, latency):
    out = run(truth, {"latency": latency})
    assert out[:latency] == [None] * latency
    for k in range(latency, len(truth)):
        s = out[k]
        assert s.t == (k - latency) * PERIOD_NS
        assert s.value.to_bytes() == truth[k - latency].to_bytes()


def test_same_seed_same_output_other_seed_other_output(truth):
    params = {"noise": STD, "dropout": 0.1, "latency": 2, "seed": 7}
    a, b = run(truth, params, seed=11), run(truth, params, seed=11)
    assert [None if s is None else (s.t, s.value.to_bytes()) for s in a] == \
           [None if s is None else (s.t, s.value.to_bytes()) for s in b]
    c = run(truth, {**params, "seed": 8}, seed=11)          # other param seed
    d = run(truth, params, seed=12)                          # other runtime seed
    first = next(s for s in a if s is not None).value
    assert next(s for s in c if s is not None).value != first
    assert next(s for s in d if s is not None).value != first


def test_reset_restarts_the_random_sequence(truth):
    h = Harness(Observer, params={"noise": STD})
    first = [h.step(truth=m)["state"] for m in truth[:20]]
    h.component.reset()
    again = [h.step(truth=m)["state"] for m in truth[:20]]
    assert first == again


def test_switching_dropouts_on_does_not_change_the_noise(truth):
    noisy = run(truth, {"noise": STD})
    dropping = run(truth, {"noise": STD, "dropout": 0.3})
    kept = [(a, b) for a, b in zip(noisy, dropping) if b is not None]
    assert 0 < len(kept) < len(truth)
    assert all(a.value == b.value and a.t == b.t for a, b in kept)


def test_params_are_checked():
    for bad in ({"dropout": 1.5}, {"latency": -1}, {"noise": {"position": -0.1}},
                {"noise": {"pos": 0.1}}, {"seed": -3}, {"latency": 1.0}):
        with pytest.raises(ParamError):
            Harness(Observer, params=bad)


# ----- sensor faults (issue 6): drift, frozen, dropout bursts; each also switched by an event

def test_drift_grows_linearly_per_second_from_zero(truth):
    out = run(truth, {"drift": {"position": 0.5, "angle": 0.01}})   # 0.5 m/s, 0.01 rad/s
    dt = PERIOD_NS * 1e-9
    for k in (0, 1, 100, 299):
        assert out[k].value.x - truth[k].x == pytest.approx(0.5 * dt * k, abs=1e-9)
        assert out[k].value.yaw - truth[k].yaw == pytest.approx(0.01 * dt * k, abs=1e-12)
        assert out[k].value.vx == truth[k].vx            # other groups untouched


def test_frozen_repeats_the_last_value_with_fresh_time_stamps(truth):
    h = Harness(Observer)
    pub = [h.step_samples(truth=m)["state"] for m in truth[:50]]
    h.component.params = Observer.Params(frozen=True)
    old = Observer.Params()
    h.component.on_params(old)
    frozen = [h.step_samples(truth=m)["state"] for m in truth[50:80]]
    assert all(s.value.to_bytes() == pub[-1].value.to_bytes() for s in frozen)
    assert [s.t for s in frozen] == [h_t for h_t in range(50 * PERIOD_NS, 80 * PERIOD_NS, PERIOD_NS)]
    h.component.params, was = Observer.Params(), h.component.params
    h.component.on_params(was)
    thawed = h.step_samples(truth=truth[80])["state"]
    assert thawed.value.to_bytes() == truth[80].to_bytes()


def test_frozen_before_any_value_publishes_nothing(truth):
    out = run(truth[:5], {"frozen": True})
    assert out == [None] * 5


def test_dropouts_come_in_bursts_of_n_ticks(truth):
    out = run(truth, {"dropout": 0.02, "dropout_ticks": 7, "seed": 3})
    gaps, n = [], 0
    for s in out:
        if s is None:
            n += 1
        elif n:
            gaps.append(n)
            n = 0
    assert gaps and all(g % 7 == 0 for g in gaps)    # back-to-back bursts merge into multiples


def test_latency_lowered_mid_run_drops_the_oldest_measurements(truth):
    h = Harness(Observer, params={"latency": 5})
    out = [h.step_samples(truth=m)["state"] for m in truth[:20]]
    assert out[5].t == 0 and out[19].t == 14 * PERIOD_NS
    old = h.component.params
    h.component.params = Observer.Params(latency=1)
    h.component.on_params(old)
    nxt = h.step_samples(truth=truth[20])["state"]
    assert nxt.t == 19 * PERIOD_NS       # now one tick behind


def test_a_fault_switched_by_a_graph_event(tmp_path):
    from dataflow.graph import parse_graph
    from dataflow.log import read_topic
    from dataflow.single import run_single
    g = parse_graph("""
name: fault
clock: {period: 5ms, duration: 1s}
events:
  - {name: stuck, at: 0.5s, set: {observer.frozen: true}}
components:
  driver: {type: components.reference.driver:ReferenceDriver, inputs: {state: vehicle/state}}
  vehicle:
    type: components.plant.vehicle:Vehicle10DoF
    params: {vx0: 23.422026814797103}
    inputs: {command: {from: driver/command, delay: 1}}
  observer: {type: components.sensors.observer:Observer, inputs: {truth: vehicle/state}}
""", file="fault.yaml")
    log = tmp_path / "f.mcap"
    assert run_single(g, record_path=log, progress=False).status == "completed"
    obs = read_topic(log, "observer/state")
    xs = [s.value.x for s in obs]
    assert len(set(xs[:100])) == 100 and len(set(xs[100:])) == 1 and xs[100] == xs[99]
    assert [s.t for s in read_topic(log, "events/stuck")] == [500_000_000]
