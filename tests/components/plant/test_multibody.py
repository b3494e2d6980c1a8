"""The CommonRoad multi-body plant (components/vehicle_mb.py, components/vehicle_mb_model.py).

The port is checked against the library's own ``vehicle_dynamics_mb``; the component against the
level-1 plant (Vehicle10DoF) where both models should agree.  Every run uses the SIL timing: a
5 ms tick, 5 RK4 sub-steps at speed.  Tolerances are stated at each assertion with the value
measured when the test was written.
"""

import dataclasses
import math
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

from components.plant import multibody_math as mm
from components.plant import vehicle_math as vm
from components.msgs import Command, VehicleState
from components.plant.vehicle import Vehicle10DoF
from components.plant.multibody import VehicleMB
from dataflow import Component, Output, ParamError
from dataflow.testing import Harness

vehiclemodels = pytest.importorskip("vehiclemodels")
from vehiclemodels.init_mb import init_mb  # noqa: E402
from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb  # noqa: E402

DT = 0.005
G = 9.81
L1 = vm.VehicleParams()
MASS = 1600.0                      # both plants' default mass [kg]
R_MB = 0.344                       # the CommonRoad sets' wheel radius [m] (level 1: 0.30)
K_AERO = 0.5 * 1.225 * 0.31 * 2.1  # level 1's drag, also the MB default [kg/m]


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def run(cls, params, command, seconds):
    """Drive ``cls`` for ``seconds``; ``command(t, state) -> Command``. Returns the states."""
    h = Harness(cls, params=params)
    s = h.step()["state"]
    out = [s]
    for k in range(1, int(round(seconds / DT))):
        s = h.step(command=command(k * DT, s))["state"]
        out.append(s)
    return h, out


def cruise(speed, r_wheel, kp=3000.0):
    """Torque law holding ``speed``: drag + rolling-resistance feed-forward + P [N.m/(m/s)]."""
    def torque(s):
        return (K_AERO * s.vx ** 2 + 0.012 * MASS * G) * r_wheel + kp * (speed - s.vx)
    return torque


def mb_bicycle(p):
    """(wheelbase [m], understeer gradient K [rad/(m/s^2)]) of the MB model's linear bicycle:
    axle cornering stiffness |p_ky1| Fz at the static axle loads."""
    L = p[mm.P_A] + p[mm.P_B]
    fz_f = p[mm.P_MS] * G * p[mm.P_B] / L + p[mm.P_MUF] * G
    fz_r = p[mm.P_MS] * G * p[mm.P_A] / L + p[mm.P_MUR] * G
    cf, cr = -p[mm.T_PKY1] * fz_f, -p[mm.T_PKY1] * fz_r
    return L, p[mm.P_M] / L * (p[mm.P_B] / cf - p[mm.P_A] / cr)


def state_array(s):
    return np.array([getattr(s, f) for f in VehicleState.fields])


# ---------------------------------------------------------------------------------------------
# the port
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("vehicle_set", [1, 2, 3])
def test_port_equals_the_library_at_random_states_and_inputs(vehicle_set):
    """library_derivative == vehiclemodels.vehicle_dynamics_mb at 400 random states around the
    library's own init_mb (speeds -2..40 m/s, some in the kinematic band |vx| < 0.1, wheels
    spinning backwards, steering and acceleration inputs beyond the library's limits): within
    1e-9 relative (measured: 2e-16, i.e. the same float operations)."""
    lib = mm.library_params(vehicle_set)
    p = mm.params_array(lib)
    rng = np.random.default_rng(vehicle_set)
    spread = np.array([50, 50, 0.3, 0, 3, 0.8, 0.05, 0.3, 0.03, 0.3, 2, 0.02, 0.2,
                       0.03, 0.3, 2, 0.003, 0.3, 0.03, 0.3, 2, 0.003, 0.3, 8, 8, 8, 8, 0.01, 0.01])
    compared = 0
    for k in range(400):
        v = rng.uniform(-0.09, 0.09) if k % 8 == 0 else rng.uniform(-2.0, 40.0)
        x0 = init_mb([0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0], lib)
        assert np.array_equal(mm.initial_state(p, vx0=v, settle=False)[:29], x0)
        x = np.array(x0) + rng.normal(size=29) * spread
        u = [rng.uniform(-0.8, 0.8), rng.uniform(-15.0, 15.0)]
        try:
            expected = np.array(vehicle_dynamics_mb(x.tolist(), u, lib))
        except ZeroDivisionError:          # the library divides by a wheel speed clipped at 0
            continue
        got = mm.library_derivative(x, np.array(u), p)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
        compared += 1
    assert compared > 300


def test_wrapper_model_is_the_library_above_the_low_speed_floors():
    """mb_derivative (wheel torques in, the wrapper's slip formulas) equals the library when it
    is given the library's own torques (m R_w a split by T_sb / T_se), no drag, no rolling
    resistance, and the wheels move forward faster than the 1 m/s slip floor: within 1e-9
    (measured 4e-15: the wheel-frame slip angle is the library's atan(N / D) - delta rewritten)."""
    lib = mm.library_params(2)
    p = mm.params_array(lib)           # no drag, no rolling resistance, the set's shares
    rng = np.random.default_rng(7)
    for _ in range(300):
        v = rng.uniform(3.0, 40.0)
        x = mm.initial_state(p, vx0=v)[:29]
        x += rng.normal(size=29) * np.array([50, 50, 0.1, 0, 3, 0.3, 0.03, 0.2, 0.02, 0.2, 0.5, 0.01, 0.1,
                                             0.004, 0.2, 0.5, 0.001, 0.1, 0.004, 0.2, 0.5, 0.001, 0.1,
                                             0, 0, 0, 0, 0.005, 0.005])
        fz = mm.vehicle_outputs(np.append(x, 0.0), p)[30:34]
        assert fz.min() > 0.0                  # (the wrapper clips negative loads, the library not)
        x[23:27] *= 1.0 + rng.uniform(-0.05, 0.05, 4)          # a few % of slip
        sr, acc = rng.uniform(-0.4, 0.4), rng.uniform(-10.0, min(10.0, 11.5 * 7.319 / v))
        t_b, t_e = (0.0, p[mm.P_M] * R_MB * acc) if acc > 0 else (p[mm.P_M] * R_MB * acc, 0.0)
        front = 0.5 * lib.T_sb * t_b + 0.5 * lib.T_se * t_e
        rear = 0.5 * (1 - lib.T_sb) * t_b + 0.5 * (1 - lib.T_se) * t_e
        got = mm.mb_derivative(x, sr, np.array([front, front, rear, rear]), p)
        expected = mm.library_derivative(x, np.array([sr, acc]), p)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-8)


def test_mass_override_scales_the_whole_car():
    """mass = 1600 kg on set 2 (1093 kg): every mass, inertia and vertical rate times
    1600 / 1093, geometry and wheel inertia unchanged, the tire loads in proportion."""
    lib = mm.library_params(2)
    p0, p1 = mm.params_array(lib), mm.params_array(lib, mass=MASS)
    k = MASS / lib.m
    for i in (mm.P_M, mm.P_MS, mm.P_MUF, mm.P_IZ, mm.P_IPHIS, mm.P_KSF, mm.P_KSDR, mm.P_KZT, mm.P_KRAS):
        assert p1[i] == pytest.approx(k * p0[i], rel=1e-12)
    for i in (mm.P_A, mm.P_B, mm.P_TF, mm.P_HS, mm.P_RW, mm.P_IYW, mm.T_PKY1):
        assert p1[i] == p0[i]
    assert p1[mm.P_M] == pytest.approx(MASS)
    x0, x1 = mm.initial_state(p0, vx0=10.0), mm.initial_state(p1, vx0=10.0)
    np.testing.assert_allclose(x1, x0, rtol=1e-12, atol=0)    # the same equilibrium deflections
    o0, o1 = mm.vehicle_outputs(x0, p0), mm.vehicle_outputs(x1, p1)
    assert sum(o1[30:34]) == pytest.approx(MASS * G, rel=1e-6)
    assert o1[30:34] == pytest.approx(k * o0[30:34], rel=1e-12)


# ---------------------------------------------------------------------------------------------
# the component: timing, frames, units
# ---------------------------------------------------------------------------------------------
def test_adapter_reproduces_mb_step_exactly():
    """Tick k publishes vehicle_outputs(x_k) stamped k * period, then x_{k+1} = mb_step(x_k,
    torque, -steer) with the sub-steps of substeps_for(x_k): bit for bit (ISO steer + left is
    the model's - right)."""
    h = Harness(VehicleMB, params={"mu": 0.7, "vx0": 20.0}, period="5ms")
    p = h.component._p
    x = mm.initial_state(p, vx0=20.0)
    rng = np.random.default_rng(3)
    cmds = [None] * 3 + [Command(torque=float(t), steer=float(s))
                         for t, s in zip(rng.uniform(-3000, 3000, 300), rng.uniform(-0.1, 0.1, 300))]
    torque = steer = 0.0
    for k, c in enumerate(cmds):
        out = h.step_samples(command=c)["state"]
        assert out.t == k * 5_000_000
        assert out.value.to_bytes() == VehicleState.from_array(mm.vehicle_outputs(x, p)).to_bytes()
        if c is not None:
            torque, steer = c.torque, -c.steer
        n = mm.substeps_for(x, p, DT, 5, 64, 1.0)
        x = mm.mb_step(x, torque, steer, p, DT, n)
    assert h.component.x.tobytes() == x.tobytes()
    assert out.value.mu == 0.7


def test_first_state_is_the_initial_pose_in_iso_frames():
    h = Harness(VehicleMB, params={"x0": 10.0, "y0": -5.0, "yaw0": math.pi / 2, "vx0": 15.0})
    s = h.step()["state"]
    assert (s.x, s.y, s.yaw, s.vx, s.speed, s.vy, s.yaw_rate) == (10.0, -5.0, math.pi / 2, 15.0, 15.0, 0.0, 0.0)
    assert s.omega_fl == pytest.approx(15.0 / R_MB)
    assert s.fz_fl + s.fz_fr + s.fz_rl + s.fz_rr == pytest.approx(MASS * G, rel=1e-6)
    assert s.mu == 1.0 and s.steer == 0.0 and s.torque == 0.0
    for _ in range(200):                      # 1 s coasting north (+Y, heading pi/2 counter-clockwise)
        s = h.step()["state"]
    assert s.x == pytest.approx(10.0, abs=1e-3) and s.y == pytest.approx(-5.0 + 14.8, abs=0.2)
    assert s.yaw == pytest.approx(math.pi / 2, abs=1e-4)


def test_a_left_steer_turns_left_in_iso_8855():
    """steer > 0: yaw rate, ay, Y and the lateral forces positive (left); the body rolls to the
    outside (roll > 0, left side up); the outer (right) wheels carry more load; the slip angles
    are positive ("+ gives a force to the left").  A right steer gives the mirror image within
    3 % (measured 0.8 %: the tires' ply-steer shifts are not mirror-symmetric)."""
    speed = 20.0
    hold = cruise(speed, R_MB)
    _, left = run(VehicleMB, {"vx0": speed}, lambda t, s: Command(torque=hold(s), steer=0.02), 4.0)
    _, right = run(VehicleMB, {"vx0": speed}, lambda t, s: Command(torque=hold(s), steer=-0.02), 4.0)
    s = left[-1]
    assert s.steer == pytest.approx(0.02) and s.yaw_rate > 0.1 and s.ay > 2.5 and s.y > 5.0
    assert s.ay == pytest.approx(s.yaw_rate * s.vx, rel=0.01)
    assert s.roll > 0.02 and s.fz_fr > s.fz_fl + 1000 and s.fz_rr > s.fz_rl + 1000
    assert min(s.fy_fl, s.fy_fr, s.fy_rl, s.fy_rr) > 0 and min(s.alpha_fl, s.alpha_fr, s.alpha_rl, s.alpha_rr) > 0
    assert s.course == pytest.approx(s.yaw + math.atan2(s.vy, s.vx), abs=1e-12)
    m = right[-1]
    assert m.yaw_rate == pytest.approx(-s.yaw_rate, rel=0.03) and m.ay == pytest.approx(-s.ay, rel=0.03)
    assert m.roll == pytest.approx(-s.roll, rel=0.03) and m.y == pytest.approx(-s.y, rel=0.03)
    assert m.fz_fl == pytest.approx(s.fz_fr, rel=0.03)


def test_torque_units_split_and_pitch_sign():
    """Drive torque T [N.m] at the front wheels: ax = (T / R_w - drag - rolling) / (m + 4 Iw /
    R_w^2) within 2 % (measured 0.02 %), front slip > 0, rear ~0.  Brake: nose down (pitch > 0),
    every slip < 0, the front share of the brake force is the set's T_sb = 0.66 within 0.02."""
    v, t_drive = 10.0, 1000.0
    h, out = run(VehicleMB, {"vx0": v}, lambda t, s: Command(torque=t_drive), 1.0)
    s = out[-1]
    m_eff = MASS + 4 * 1.7 / R_MB ** 2
    expected = (t_drive / R_MB - K_AERO * s.vx ** 2 - 0.012 * MASS * G) / m_eff
    assert s.ax == pytest.approx(expected, rel=0.02) and s.torque == t_drive
    assert s.kappa_fl > 0.005 and abs(s.kappa_rl) < 0.001 and s.pitch < 0
    h, out = run(VehicleMB, {"vx0": 20.0}, lambda t, s: Command(torque=-3000.0), 1.0)
    s = out[-1]
    assert s.pitch > 0.005 and max(s.kappa_fl, s.kappa_fr, s.kappa_rl, s.kappa_rr) < 0
    front = (s.fx_fl + s.fx_fr) / (s.fx_fl + s.fx_fr + s.fx_rl + s.fx_rr)
    assert front == pytest.approx(0.66, abs=0.02)


def test_actuator_limits_are_level_1s():
    """Steer reaches a 0.1 rad command at 1 rad/s (0.05 after 50 ms) and is clipped at 0.6 rad;
    torque rises at 5e4 N.m/s and is clipped to [-8000, 4000] N.m."""
    h = Harness(VehicleMB, params={"vx0": 10.0})
    h.step()
    states = [h.step(command=Command(torque=2000.0, steer=0.1))["state"] for _ in range(30)]
    # states[i] is published at tick i + 1, after i ticks of the command
    assert states[10].steer == pytest.approx(0.05, abs=1e-9)     # 50 ms at 1 rad/s
    assert states[20].steer == pytest.approx(0.1, abs=1e-12)
    assert states[4].torque == pytest.approx(1000.0, abs=1e-6) and states[-1].torque == 2000.0
    for _ in range(200):
        s = h.step(command=Command(torque=-20000.0, steer=2.0))["state"]
    assert s.steer == pytest.approx(0.6) and s.torque == -8000.0


# ---------------------------------------------------------------------------------------------
# against the level-1 plant
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed, delta", [(10.0, 0.03), (20.0, 0.02)])
def test_steady_cornering_agrees_with_level_1_through_the_linear_bicycle(speed, delta):
    """Constant speed and steer, 0.1-0.3 g, 8 s.  The two cars are not the same car: the MB
    tire's cornering stiffness is p_ky1 Fz (no load sensitivity), so set 2 steers nearly
    neutrally (K = 1e-4 rad/(m/s^2), wheelbase 2.58 m) where level 1 understeers (K = 3.0e-3,
    2.70 m).  So the agreement checked is through each car's own linear bicycle r = V delta /
    (L + K V^2):
    * MB within 4 % of its bicycle (measured +0.9 % at 10 m/s, +2.3 % at 20 m/s: camber,
      roll and compliance effects, front drive's combined slip);
    * the ratio of the two plants' yaw rates within 5 % of the two bicycles' ratio (measured
      +1.1 % / +3.2 %); the raw ratio is 1.17 at 10 m/s and 1.53 at 20 m/s;
    * both in steady state: ay = r V within 1 %."""
    _, s1 = run(Vehicle10DoF, {"vx0": speed}, lambda t, s, h=cruise(speed, 0.30): Command(torque=h(s), steer=delta), 8.0)
    _, s2 = run(VehicleMB, {"vx0": speed}, lambda t, s, h=cruise(speed, R_MB): Command(torque=h(s), steer=delta), 8.0)
    a, b = s1[-1], s2[-1]
    p = mm.params_array(mm.library_params(2), mass=MASS)
    l2, k2 = mb_bicycle(p)
    k1 = vm.linear_understeer_gradient(L1)
    assert abs(k2) < 5e-4 and k1 == pytest.approx(2.96e-3, rel=0.01)
    bicycle1 = speed * delta / (L1.wheelbase + k1 * speed ** 2)
    bicycle2 = speed * delta / (l2 + k2 * speed ** 2)
    assert b.yaw_rate == pytest.approx(bicycle2, rel=0.04)
    assert b.yaw_rate / a.yaw_rate == pytest.approx(bicycle2 / bicycle1, rel=0.05)
    for s in (a, b):
        assert s.vx == pytest.approx(speed, abs=0.05)
        assert s.ay == pytest.approx(s.yaw_rate * s.vx, rel=0.01)


def test_straight_braking_agrees_with_level_1():
    """From 20 m/s with the same brake *force* (torque x R_w / R_level1: the wheel radii differ,
    0.344 vs 0.30 m) and the same mass, drag and rolling resistance: the deceleration at 15 m/s
    and the stopping distance within 2 % (measured 0.8 % both: the wheels' spin inertia, 4 Iw /
    R^2 = 57 kg vs 44 kg, and the tires' slip dynamics differ).  0.43 g: no wheel locks."""
    brake = -2000.0
    _, s1 = run(Vehicle10DoF, {"vx0": 20.0}, lambda t, s: Command(torque=brake), 7.0)
    _, s2 = run(VehicleMB, {"vx0": 20.0}, lambda t, s: Command(torque=brake * R_MB / 0.30), 7.0)
    results = []
    for out in (s1, s2):
        v = np.array([s.vx for s in out])
        ax_15 = out[int(np.argmax(v < 15.0))].ax
        stop = int(np.argmax(v < 0.05))
        assert stop > 0 and abs(out[-1].vx) < 0.01          # stopped and staying stopped
        results.append((ax_15, out[stop].x))
    (a1, d1), (a2, d2) = results
    assert a2 == pytest.approx(a1, rel=0.02) and d2 == pytest.approx(d1, rel=0.02)
    assert a1 == pytest.approx(-(2000.0 / 0.30 + K_AERO * 225 + 0.012 * MASS * G) / (MASS + 4 / 0.09), rel=0.02)
    assert 45.0 < d2 < 52.0


def test_drag_is_present_and_matches_level_1():
    """Coasting from 30 m/s: the MB plant loses speed like level 1 (ax within 2 % after 2 s,
    measured 0.8 %): drag k v^2 plus rolling resistance f_roll m g over the car and its wheels'
    spin inertia (within 1 %); without air (rho_air = 0) only the rolling resistance is left,
    and without both the car coasts (|ax| < 1e-3, the tires' zero-slip offset)."""
    _, s1 = run(Vehicle10DoF, {"vx0": 30.0}, lambda t, s: Command(), 2.0)
    _, s2 = run(VehicleMB, {"vx0": 30.0}, lambda t, s: Command(), 2.0)
    a, b = s1[-1], s2[-1]
    m_eff = MASS + 4 * 1.7 / R_MB ** 2
    assert b.ax == pytest.approx(a.ax, rel=0.02)
    assert b.ax == pytest.approx(-(K_AERO * b.vx ** 2 + 0.012 * MASS * G) / m_eff, rel=0.01)
    _, s3 = run(VehicleMB, {"vx0": 30.0, "rho_air": 0.0}, lambda t, s: Command(), 2.0)
    assert s3[-1].ax == pytest.approx(-0.012 * MASS * G / m_eff, rel=0.01)
    _, s4 = run(VehicleMB, {"vx0": 30.0, "rho_air": 0.0, "f_roll": 0.0}, lambda t, s: Command(), 2.0)
    assert abs(s4[-1].ax) < 1e-3


def _peak_ay(cls, mu, r_wheel, rate, seconds):
    """Largest |ay| [m/s^2] of a steer ramp (rate [rad/s]) at 20 m/s held by torque."""
    hold = cruise(20.0, r_wheel)
    _, out = run(cls, {"vx0": 20.0, "mu": mu}, lambda t, s: Command(torque=hold(s), steer=rate * t), seconds)
    return max(abs(s.ay) for s in out if s.vx > 18.0)


def test_peak_lateral_acceleration_scales_with_mu():
    """Steer ramp at 20 m/s: the MB plant's peak ay / (mu g) is 1.00-1.10 (measured 1.017,
    1.032, 1.038 at mu = 0.3, 0.5, 0.7: its tires' p_dy1 = 1.049 plus camber gain), the same
    within 3 % at every mu (proportional), and 1.0-1.25 times level 1's (measured 1.08-1.19:
    level 1's Dugoff tires lose grip to the load transfer, 0.87-0.94 mu g).  mu = 1 is left
    out: there the MB car rolls over before its tires slide (see the roll-over test)."""
    ratios, level1 = [], []
    for mu in (0.3, 0.5, 0.7):
        ratios.append(_peak_ay(VehicleMB, mu, R_MB, 0.03, 4.0) / (mu * G))
        level1.append(_peak_ay(Vehicle10DoF, mu, 0.30, 0.03, 10.0) / (mu * G))
    for r, r1 in zip(ratios, level1):
        assert 1.0 <= r <= 1.10
        assert 1.0 <= r / r1 <= 1.25
    assert max(ratios) / min(ratios) < 1.03


def test_the_car_rolls_over_near_1_g_at_mu_1_and_the_step_says_so():
    """At mu = 1 a fast steer ramp lifts the inner wheels (0.8-1.1 g, measured 0.92 g) and rolls the car over
    (near 1.1 g; the model has no bump stops): the step raises instead of publishing NaN."""
    hold = cruise(20.0, R_MB)
    h = Harness(VehicleMB, params={"vx0": 20.0})
    s = h.step()["state"]
    ay_lift = None
    with pytest.raises(RuntimeError, match="rolled over"):
        for k in range(1, 2000):
            s = h.step(command=Command(torque=hold(s), steer=0.05 * k * DT))["state"]
            assert math.isfinite(s.vx)
            if ay_lift is None and min(s.fz_fl, s.fz_rl) == 0.0:
                ay_lift = s.ay                       # the first inner wheel leaves the ground
    assert 0.8 * G < ay_lift < 1.1 * G


# ---------------------------------------------------------------------------------------------
# low speed, standstill, wheel-spin sign
# ---------------------------------------------------------------------------------------------
def test_a_car_at_rest_stays_at_rest():
    """vx0 = 0, no command, then steering at rest: nothing moves by more than 5 mm in 3 s, no
    NaN, the wheels stay at zero spin."""
    h = Harness(VehicleMB, params={"x0": 1.0, "y0": 2.0})
    for k in range(600):
        s = h.step(command=Command(steer=0.3 if k > 300 else 0.0))["state"]
        assert np.all(np.isfinite(state_array(s)))
    assert math.hypot(s.x - 1.0, s.y - 2.0) < 5e-3 and abs(s.yaw) < 1e-3 and s.steer == pytest.approx(0.3)
    assert max(s.omega_fl, s.omega_fr, s.omega_rl, s.omega_rr) < 0.05


def test_hard_braking_at_low_mu_locks_the_wheels_stops_and_drives_off():
    """mu = 0.3, full brake from 20 m/s: all four wheels lock at exactly zero spin (never
    negative), slip -1; the locked tires slide at about 0.6-0.75 mu g (PAC2002 past its peak;
    measured 0.71); the car stops (in 95.5 m) and stays stopped (|vx| < 5 mm/s, no reversing)
    under brake and without it; released at speed, the wheels spin up again; then it drives off
    with 800 N.m (below the front axle's traction).  No NaN throughout."""
    h = Harness(VehicleMB, params={"vx0": 20.0, "mu": 0.3})
    states = []
    for k in range(2400):
        states.append(h.step(command=Command(torque=-8000.0 if k < 2000 else 0.0))["state"])
    arr = np.array([state_array(s) for s in states])
    assert np.all(np.isfinite(arr))
    omegas = arr[:, 18:22]
    assert omegas.min() == 0.0
    mid = states[400]                                        # 2 s in, 12 m/s
    assert max(mid.omega_fl, mid.omega_fr, mid.omega_rl, mid.omega_rr) == 0.0
    assert mid.kappa_fl == pytest.approx(-1.0) and mid.kappa_rr == pytest.approx(-1.0)
    assert 0.6 * 0.3 * G < -mid.ax < 0.75 * 0.3 * G
    vx = arr[:, 6]
    stop = int(np.argmax(vx < 0.05))
    assert stop > 0 and np.all(np.abs(vx[stop + 20:]) < 5e-3)    # 0.1 s after passing 5 cm/s
    assert states[-1].x == pytest.approx(95.6, abs=1.0)
    # released at speed: the locked wheels roll again
    h = Harness(VehicleMB, params={"vx0": 20.0, "mu": 0.3})
    for k in range(300):
        s = h.step(command=Command(torque=-8000.0 if k < 200 else 0.0))["state"]
    assert s.vx > 10.0 and min(s.omega_fl, s.omega_rl) > 0.9 * s.vx / R_MB and s.kappa_fl > -0.05
    # drive off from the stop
    h = Harness(VehicleMB, params={"mu": 0.3})
    for _ in range(400):
        s = h.step(command=Command(torque=800.0))["state"]
    assert 2.0 < s.vx < 3.5 and abs(s.vy) < 0.05 and abs(s.yaw) < 0.01 and 0.0 < s.kappa_fl < 0.1


# ---------------------------------------------------------------------------------------------
# run-time params (graph events)
# ---------------------------------------------------------------------------------------------
def _event(h, **changes):
    """What the executor does for an event: replace the params, then call on_params(old)."""
    comp = h.component
    old = comp.params
    comp.params = dataclasses.replace(old, **changes)
    x = comp.x.copy()
    comp.on_params(old)
    assert comp.x.tobytes() == x.tobytes()             # the dynamic state stays


def test_a_mu_step_mid_run_changes_the_grip_and_keeps_the_state_continuous():
    """A steady 0.5 g turn at 20 m/s on mu = 1; at 2 s the road turns to mu = 0.3: the state
    carries over (the published pose and speeds move by no more than one tick's worth), mu is
    published from the next tick, and the lateral acceleration falls to the new grip (<= 1.1 x
    0.3 g after 0.5 s) while the car slides out (sideslip grows)."""
    hold = cruise(20.0, R_MB)
    h = Harness(VehicleMB, params={"vx0": 20.0})
    s = h.step()["state"]
    out = [s]
    for k in range(1, 800):
        if k == 400:
            _event(h, mu=0.3)
        s = h.step(command=Command(torque=hold(s), steer=0.033))["state"]
        out.append(s)
    before, at = out[399], out[400]
    assert before.mu == 1.0 and at.mu == 0.3
    assert before.ay > 0.45 * G
    d = state_array(at) - state_array(out[399])
    d_prev = state_array(out[399]) - state_array(out[398])
    for f in ("x", "y", "yaw", "vx", "vy", "yaw_rate"):
        i = VehicleState.fields.index(f)
        assert abs(d[i]) <= 2.0 * abs(d_prev[i]) + 1e-5, f
    late = out[500:]
    assert max(abs(s.ay) for s in late) < 1.1 * 0.3 * G
    assert abs(out[-1].beta) > abs(before.beta) + 0.05


def test_mass_and_cornering_stiffness_change_mid_run():
    """mass 1600 -> 2000 kg at rest: the car stays at its equilibrium (heave < 0.1 mm, pitch <
    1e-4 rad; the library's own initial state would sag 1.8 cm, see initial_state);
    under a constant drive torque the acceleration falls by about 1600 / 2000 (within 2 %).
    cornering_stiffness_scale 1 -> 0.5 in a steady turn: 3 s later the car is in the steady
    turn of a car that had 0.5 from the start (slip angles, yaw rate, sideslip, ay within 2 %);
    the slip angles grow by more than 1.5x (not exactly 2x: the tire's shift S_hy, about
    0.003 rad, is a large part of these 0.007 rad)."""
    h = Harness(VehicleMB)
    for _ in range(20):
        s = h.step()["state"]
    _event(h, mass=2000.0)
    for _ in range(100):
        s = h.step()["state"]
    assert abs(s.z) < 1e-4 and abs(s.pitch) < 1e-4
    assert s.fz_fl + s.fz_fr + s.fz_rl + s.fz_rr == pytest.approx(2000.0 * G, rel=1e-4)

    h = Harness(VehicleMB, params={"vx0": 10.0, "rho_air": 0.0, "f_roll": 0.0})
    for _ in range(200):
        a1 = h.step(command=Command(torque=1000.0))["state"].ax
    _event(h, mass=2000.0)
    for _ in range(200):
        a2 = h.step(command=Command(torque=1000.0))["state"].ax
    assert a2 / a1 == pytest.approx((MASS + 4 * 1.7 / R_MB ** 2) / (2000.0 + 4 * 1.7 / R_MB ** 2), rel=0.02)

    hold = cruise(15.0, R_MB)

    def turn(params, event_at=None):
        h = Harness(VehicleMB, params={"vx0": 15.0, **params})
        s = h.step()["state"]
        for k in range(1, 1200):
            if k == event_at:
                before = s
                _event(h, cornering_stiffness_scale=0.5)
            s = h.step(command=Command(torque=hold(s), steer=0.02))["state"]
        return (before if event_at else None), s

    before, after = turn({}, event_at=600)
    _, softer = turn({"cornering_stiffness_scale": 0.5})
    assert after.alpha_rl > 1.5 * before.alpha_rl                   # softer tires slip more
    for f in ("alpha_fl", "alpha_rl", "yaw_rate", "beta", "ay"):     # ... as if set from the start
        assert getattr(after, f) == pytest.approx(getattr(softer, f), rel=0.02), f


class HoldCommand(Component):
    """A constant Command (for the graph test below)."""

    @dataclass(frozen=True)
    class Params:
        torque: float = 0.0
        steer: float = 0.0

    command = Output(Command)

    def step(self, now, inputs):
        return {"command": Command(torque=self.params.torque, steer=self.params.steer)}


def test_a_graph_event_changes_mu_and_mass(tmp_path):
    """Through the runtime: an events: entry sets vehicle.mu and vehicle.mass at 0.5 s; the
    recorded state shows mu from that tick on; an event on a param that is not tunable is
    rejected before the run."""
    from dataflow.graph import GraphError, parse_graph
    from dataflow.log import read_topic
    from dataflow.single import run_single
    graph = textwrap.dedent("""\
        name: mb-events
        clock: {period: 5ms, duration: 1s}
        events:
          - {name: wet, at: 0.5s, set: {vehicle.mu: 0.5, vehicle.mass: 1700.0}}
        components:
          driver:
            type: tests.components.plant.test_multibody:HoldCommand
            params: {torque: 300.0, steer: 0.02}
          vehicle:
            type: components.plant.multibody:VehicleMB
            params: {vx0: 15.0}
            inputs: {command: {from: driver/command, delay: 1}}
        """)
    log = tmp_path / "mb.mcap"
    result = run_single(parse_graph(graph, file="mb.yaml"), record_path=log, progress=False)
    assert result.status == "completed", result.error
    states = read_topic(log, "vehicle/state")
    mus = [(s.t, s.value.mu) for s in states]
    assert all(mu == (0.5 if t >= 500_000_000 else 1.0) for t, mu in mus)
    loads = [s.value.fz_fl + s.value.fz_fr + s.value.fz_rl + s.value.fz_rr for s in states]
    assert loads[0] == pytest.approx(MASS * G, rel=1e-6)
    with pytest.raises(GraphError, match="cannot change during a run"):
        parse_graph(graph.replace("vehicle.mass: 1700.0", "vehicle.vehicle_set: 1"), file="mb.yaml")


# ---------------------------------------------------------------------------------------------
# params
# ---------------------------------------------------------------------------------------------
def test_params_are_checked():
    for bad in ({"mu": 0.0}, {"vehicle_set": 4}, {"mass": -1.0}, {"brake_front_share": 1.5},
                {"substeps": 0}, {"cornering_stiffness_scale": 0.0}, {"torque_min": 10.0}):
        with pytest.raises(ParamError):
            Harness(VehicleMB, params=bad)
    with pytest.raises(ParamError):
        Harness(VehicleMB, params={"masss": 1.0})
    with pytest.raises(ValueError, match="sub-step"):
        Harness(VehicleMB, params={"substeps": 2}, period="10ms")
    h = Harness(VehicleMB, params={"vehicle_set": 1, "mass": None, "brake_front_share": 0.6})
    p = h.component._p
    assert p[mm.P_M] == pytest.approx(mm.library_params(1).m) and p[mm.P_BRAKE_F] == 0.6
    assert p[mm.P_DRIVE_F] == 1.0 and p[mm.P_KAERO] == pytest.approx(K_AERO)
