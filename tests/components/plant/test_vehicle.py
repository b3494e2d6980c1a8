"""The Vehicle10DoF component: a thin, exact adapter over vehicle_model."""

import math

import numpy as np
import pytest

from components.plant import vehicle_math as vm
from components.msgs import Command, VehicleState
from components.plant.vehicle import Vehicle10DoF
from dataflow import ParamError, Sample
from dataflow.testing import Harness

PERIOD_NS = 5_000_000


def commands(n, seed=3):
    rng = np.random.default_rng(seed)
    return [Command(torque=float(t), steer=float(s))
            for t, s in zip(rng.uniform(-3000, 3000, n), rng.uniform(-0.2, 0.2, n))]


def test_adapter_reproduces_vehicle_step_exactly():
    """Tick k publishes outputs_of(x_k) stamped k * period, then x_{k+1} = vehicle_step(x_k, u_k):
    bit for bit against the plain functions (zero command before the first one)."""
    h = Harness(Vehicle10DoF, params={"mu": 0.7, "vx0": 20.0, "substeps": 5}, period="5ms")
    p = vm.params_array(vm.VehicleParams(mu=0.7))
    x = vm.initial_state(p, vx0=20.0)
    cmds = [None] * 3 + commands(400)
    u = np.zeros(2)
    for k, c in enumerate(cmds):
        out = h.step_samples(command=c)["state"]
        assert out.t == k * PERIOD_NS
        assert out.value.to_bytes() == VehicleState.from_array(vm.outputs_of(x, p)).to_bytes()
        if c is not None:
            u = np.array([c.torque, c.steer])
        x = vm.vehicle_step(x, u, p, 0.005, 5)
    assert h.component.x.tobytes() == x.tobytes()
    assert out.value.x > 20.0 and out.value.mu == 0.7


def test_first_state_is_the_initial_pose():
    h = Harness(Vehicle10DoF, params={"x0": 10.0, "y0": -5.0, "yaw0": math.pi / 2, "vx0": 15.0})
    s = h.step()["state"]
    assert (s.x, s.y, s.yaw, s.vx, s.speed) == (10.0, -5.0, math.pi / 2, 15.0, 15.0)
    assert s.omega_fl == pytest.approx(15.0 / 0.30)
    assert s.fz_fl + s.fz_fr + s.fz_rl + s.fz_rr == pytest.approx(1600 * 9.81, rel=1e-12)
    for _ in range(200):                      # 1 s coasting north
        s = h.step()["state"]
    assert s.x == pytest.approx(10.0, abs=1e-9) and s.y == pytest.approx(-5.0 + 14.8, abs=0.2)


def test_latest_command_is_held_between_samples():
    a = Harness(Vehicle10DoF, params={"vx0": 10.0})
    b = Harness(Vehicle10DoF, params={"vx0": 10.0})
    c = Command(torque=500.0, steer=0.05)
    for k in range(50):
        sa = a.step(command=c)["state"]
        sb = b.step(command=c if k == 0 else None)["state"]
        assert sa == sb
    assert sa.steer == pytest.approx(0.05) and sa.torque == pytest.approx(500.0)


def test_reset_returns_to_the_initial_state():
    h = Harness(Vehicle10DoF, params={"vx0": 12.0})
    first = h.step(command=Command(torque=1000.0, steer=0.1))["state"]
    for _ in range(20):
        h.step()
    h.component.reset()
    assert h.step()["state"] == first


def test_vehicle_params_are_settable_and_checked():
    h = Harness(Vehicle10DoF, params={"mu": 0.5, "vehicle": {"mass": 1700.0, "cy": 6e4, "delta_max": 0.3}})
    p = h.component._p
    assert (p[vm.P_MASS], p[vm.P_CY], p[vm.P_DMAX], p[vm.P_MU]) == (1700.0, 6e4, 0.3, 0.5)
    assert h.component.vehicle_params.mass == 1700.0
    for _ in range(200):
        s = h.step(command=Command(steer=1.0))["state"]
    assert s.steer == pytest.approx(0.3)                    # the overridden limit
    with pytest.raises(ParamError):
        Harness(Vehicle10DoF, params={"vehicle": {"mas": 1.0}})      # unknown key
    with pytest.raises(ParamError):
        Harness(Vehicle10DoF, params={"substeps": 2.5})               # wrong type
    with pytest.raises(ParamError):
        Harness(Vehicle10DoF, params={"vehicle": {"mass": -1.0}})     # invalid value
    with pytest.raises(ParamError):
        Harness(Vehicle10DoF, params={"vehicle": {"mu": 0.5}})        # mu lives at the top
    with pytest.raises(ValueError, match="sub-step"):
        Harness(Vehicle10DoF, params={"substeps": 2}, period="10ms")  # 5 ms sub-steps: unstable


def test_the_state_from_the_output_vector_is_the_keyword_message():
    rng = np.random.default_rng(0)
    out = rng.normal(size=vm.N_OUT)
    assert VehicleState.from_array(out) == VehicleState(**dict(zip(VehicleState.fields, out.tolist())))
    assert VehicleState.fields == vm.OUTPUT_FIELDS and len(VehicleState.fields) == 45


def test_substeps_change_the_integration_not_the_tick():
    """10 sub-steps instead of 5: the same tick times, a state within RK4 error (< 1 mm / 1 s)."""
    a = Harness(Vehicle10DoF, params={"vx0": 20.0, "substeps": 5})
    b = Harness(Vehicle10DoF, params={"vx0": 20.0, "substeps": 10})
    c = Command(torque=300.0, steer=0.02)
    for _ in range(200):
        sa = a.step_samples(command=c)["state"]
        sb = b.step_samples(command=c)["state"]
    assert sa.t == sb.t == 199 * PERIOD_NS
    assert abs(sa.value.x - sb.value.x) < 1e-3 and abs(sa.value.y - sb.value.y) < 1e-3


def test_command_given_as_sample_is_accepted():
    h = Harness(Vehicle10DoF, params={"vx0": 5.0})
    h.step(command=Sample(0, 0, Command(torque=200.0)))
    s = h.step()["state"]
    assert s.torque == pytest.approx(200.0)
