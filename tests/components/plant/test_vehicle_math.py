"""Physical invariants of the 10-DoF plant (components/vehicle_model.py).

Every run uses the SIL timing: a 5 ms tick with 5 RK4 sub-steps (1 kHz plant).  Tolerances are
stated at each assertion, with the value measured when the test was written.
"""

import dataclasses
import math

import numpy as np
import pytest

from components.plant import vehicle_math as vm
from components.plant.vehicle_math import (N_OUT, NX, VehicleParams, initial_state,
                                      linear_understeer_gradient, outputs_of, params_array,
                                      vehicle_derivative, vehicle_outputs, vehicle_step)

DT = 0.005   # [s] tick
SUB = 5      # sub-steps per tick


def simulate(p, x0, command, seconds, dt=DT, substeps=SUB):
    """Run ``seconds``; ``command(t, x) -> (torque, steer)`` is evaluated once per tick.
    Returns (states (n+1, NX), outputs (n, N_OUT))."""
    n = int(round(seconds / dt))
    xs = np.empty((n + 1, NX))
    outs = np.empty((n, N_OUT))
    xs[0] = x0
    x = x0
    u = np.empty(2)
    for k in range(n):
        u[0], u[1] = command(k * dt, x)
        x = vehicle_step(x, u, p, dt, substeps)
        xs[k + 1] = x
        outs[k] = outputs_of(x, p)
    return xs, outs


def cruise(vp, speed, kp=3000.0):
    """Torque law holding ``speed`` [m/s]: drag + rolling resistance feed-forward + P [N.m/(m/s)]."""
    def torque(x):
        v = x[vm.IVX]
        ff = (0.5 * vp.rho_air * vp.cd * vp.area * v * v + vp.f_roll * vp.mass * vp.g) * vp.r_wheel
        return ff + kp * (speed - v)
    return torque


# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [15.0, 20.0, 25.0])
def test_steady_cornering_matches_linear_bicycle_yaw_rate_gain(speed):
    """At 0.15 g the steady yaw-rate gain is the linear bicycle's V / (L + K V^2), K from the
    axle stiffnesses (2 cy each): within 2 % (measured -0.5 % at 15 m/s .. -1.2 % at 25 m/s;
    the residual is the drive force's combined slip at the front and the four-wheel geometry)."""
    vp = VehicleParams()
    p = params_array(vp)
    K = linear_understeer_gradient(vp)
    L = vp.wheelbase
    delta = 0.15 * vp.g * (L + K * speed ** 2) / speed ** 2      # linear estimate for 0.15 g
    hold = cruise(vp, speed)
    xs, outs = simulate(p, initial_state(p, vx0=speed), lambda t, x: (hold(x), delta), 12.0)
    r_tail = xs[-200:, vm.IR]
    assert np.ptp(r_tail) < 1e-6                                  # steady state reached
    vx = xs[-1, vm.IVX]
    assert abs(vx - speed) < 0.05                                 # speed held
    ay = outs[-1, vm.O_AY]
    assert 0.1 * vp.g < ay < 0.2 * vp.g
    gain = xs[-1, vm.IR] / xs[-1, vm.IDELTA]
    linear = vx / (L + K * vx ** 2)
    assert gain == pytest.approx(linear, rel=0.02)
    # kinematics of a steady turn: ay = r V, course rate = yaw rate
    assert ay == pytest.approx(xs[-1, vm.IR] * vx, rel=1e-3)


def test_understeer_gradient_of_the_default_car():
    """K = m/L (lr/Cf - lf/Cr) with Cf = Cr = 1e5 N/rad: 2.963e-3 rad/(m/s^2) (understeer)."""
    assert linear_understeer_gradient() == pytest.approx(1600 / 2.7 * (1.6 - 1.1) / 1e5, rel=1e-12)


def test_coast_down_deceleration_is_drag_plus_rolling_resistance():
    """T = 0 from 30 m/s: the mean deceleration over [0.5 s, 1.5 s] is
    (1/2 rho Cd A v^2 + f_roll m g) / (m + 4 Iw / R^2) within 1 % (measured 1e-5; the wheels'
    rotational inertia is 2.8 % of the mass, so it has to be in); the speed falls at every tick."""
    vp = VehicleParams()
    p = params_array(vp)
    xs, outs = simulate(p, initial_state(p, vx0=30.0), lambda t, x: (0.0, 0.0), 60.0)
    v = xs[:, vm.IVX]
    assert np.all(np.diff(v) < 0.0)
    assert 15.0 < v[-1] < 17.0
    i, j = int(0.5 / DT), int(1.5 / DT)
    decel = (v[i] - v[j]) / (1.5 - 0.5)
    vmid = 0.5 * (v[i] + v[j])
    force = 0.5 * vp.rho_air * vp.cd * vp.area * vmid ** 2 + vp.f_roll * vp.mass * vp.g
    m_eff = vp.mass + 4 * vp.i_wheel / vp.r_wheel ** 2
    assert decel == pytest.approx(force / m_eff, rel=0.01)
    # the car rolls straight
    assert np.all(xs[:, vm.IY] == 0.0) and np.all(xs[:, vm.IPSI] == 0.0)


def _peak_lateral(mu, speed=20.0):
    vp = VehicleParams(mu=mu)
    p = params_array(vp)
    hold = cruise(vp, speed)
    xs, outs = simulate(p, initial_state(p, vx0=speed),
                        lambda t, x: (hold(x), min(0.02 * t, 0.6)), 16.0)
    return np.abs(outs[:, vm.O_AY]).max(), vp.g


def test_peak_lateral_acceleration_scales_with_mu():
    """Ramp steer (0.02 rad/s) at a held 20 m/s.  The peak |ay| never exceeds mu g (the tires
    cannot give more than mu Fz), reaches 0.82 mu g at mu = 1 and 0.91 mu g at mu = 0.5
    (measured), so: within 20 % of mu g at mu = 1, 15 % at mu = 0.5, ratio 1.8 in [1.7, 2.1].
    Why not closer to mu g at mu = 1: the Dugoff force approaches mu Fz only asymptotically,
    Fy = mu Fz (1 - mu Fz / (4 Cy tan a)), so with 5e4 N/rad per tire the front axle gives 90 %
    of mu Fz only at 0.23 rad of slip, where the front-drive force that holds the speed takes
    its share of the friction circle.  The lower mu, the closer to the limit."""
    peak1, g = _peak_lateral(1.0)
    peak05, _ = _peak_lateral(0.5)
    assert 0.80 * g <= peak1 <= 1.0 * g
    assert 0.85 * 0.5 * g <= peak05 <= 0.5 * g
    assert 1.7 <= peak1 / peak05 <= 2.1


def test_left_and_right_turns_are_mirror_images():
    """delta and -delta (with speed control and a brake pulse) give mirrored Y, yaw, yaw rate,
    lateral speed and roll to 1e-9, and the same X (measured: bit-exact)."""
    vp = VehicleParams()
    p = params_array(vp)
    hold = cruise(vp, 20.0)

    def command(sign):
        def c(t, x):
            torque = -3000.0 if 4.0 <= t < 5.0 else hold(x)
            return torque, sign * (0.05 * math.sin(1.3 * t) + 0.03)
        return c

    left, _ = simulate(p, initial_state(p, vx0=20.0), command(+1.0), 8.0)
    right, _ = simulate(p, initial_state(p, vx0=20.0), command(-1.0), 8.0)
    assert np.abs(left[:, vm.IY]).max() > 5.0          # it did turn
    for i in (vm.IY, vm.IPSI, vm.IR, vm.IVY, vm.IPHI, vm.IP):
        np.testing.assert_allclose(left[:, i], -right[:, i], rtol=0, atol=1e-9)
    for i in (vm.IX, vm.IVX, vm.IZ, vm.ITHETA):
        np.testing.assert_allclose(left[:, i], right[:, i], rtol=0, atol=1e-9)
    # the wheels swap sides
    np.testing.assert_allclose(left[:, vm.IW_FL], right[:, vm.IW_FR], rtol=0, atol=1e-9)
    np.testing.assert_allclose(left[:, vm.IK_RL], right[:, vm.IK_RR], rtol=0, atol=1e-9)


def test_two_runs_are_bit_identical():
    vp = VehicleParams(mu=0.7)
    p = params_array(vp)
    rng = np.random.default_rng(1)
    cmds = np.column_stack([rng.uniform(-8000, 4000, 1000), rng.uniform(-0.6, 0.6, 1000)])

    def command(t, x):
        k = int(round(t / DT))
        return cmds[k, 0], cmds[k, 1]

    a, oa = simulate(p, initial_state(p, vx0=20.0), command, 5.0)
    b, ob = simulate(p, initial_state(p, vx0=20.0), command, 5.0)
    assert np.isfinite(a).all()
    assert a.tobytes() == b.tobytes() and oa.tobytes() == ob.tobytes()


def test_static_equilibrium_at_rest():
    """At rest with T = 0 and delta = 0 nothing moves (exactly) and the normal loads sum to m g
    (rel. 1e-12), split by the CoG position."""
    vp = VehicleParams()
    p = params_array(vp)
    x0 = initial_state(p)
    assert np.all(vehicle_derivative(x0, np.zeros(2), p) == 0.0)
    xs, outs = simulate(p, x0, lambda t, x: (0.0, 0.0), 10.0)
    assert np.all(xs == x0)
    fz = outs[-1, vm.O_FZ:vm.O_FZ + 4]
    assert fz.sum() == pytest.approx(vp.mass * vp.g, rel=1e-12)
    front = vp.mass * vp.g * vp.lr / vp.wheelbase / 2
    rear = vp.mass * vp.g * vp.lf / vp.wheelbase / 2
    np.testing.assert_allclose(fz, [front, front, rear, rear], rtol=1e-12)
    assert np.all(outs[-1, vm.O_FX:vm.O_FX + 4] == 0.0) and np.all(outs[-1, vm.O_FY:vm.O_FY + 4] == 0.0)


# ---------------------------------------------------------------------------------------------
def test_dugoff_tire():
    """Linear branch = cornering stiffness; |F| <= mu Fz everywhere; a locked wheel slides at
    mu Fz; no load, no force."""
    mu, fz, cx, cy = 0.8, 4000.0, 1e5, 5e4
    fx, fy = vm._dugoff(0.0, 0.001, fz, mu, cx, cy)
    assert fx == 0.0 and fy == pytest.approx(cy * 0.001, rel=1e-12)
    fx, fy = vm._dugoff(0.002, 0.0, fz, mu, cx, cy)
    assert fx == pytest.approx(cx * 0.002 / 1.002, rel=1e-12) and fy == 0.0
    fx, fy = vm._dugoff(-1.0, 0.0, fz, mu, cx, cy)
    assert fx == pytest.approx(-mu * fz, rel=1e-12)
    assert vm._dugoff(-1.5, 0.0, fz, mu, cx, cy) == vm._dugoff(-1.0, 0.0, fz, mu, cx, cy)
    assert vm._dugoff(0.3, 0.2, 0.0, mu, cx, cy) == (0.0, 0.0)
    worst = 0.0
    for k in np.linspace(-1.0, 3.0, 81):
        for ta in np.tan(np.linspace(-1.2, 1.2, 61)):
            fx, fy = vm._dugoff(k, ta, fz, mu, cx, cy)
            worst = max(worst, math.hypot(fx, fy) / (mu * fz))
            assert np.sign(fx) == np.sign(k) or fx == 0.0
            assert np.sign(fy) == np.sign(ta) or fy == 0.0
    assert worst <= 1.0 + 1e-12
    # pure lateral saturation: Fy = mu Fz (1 - mu Fz / (4 Cy tan a)) beyond the linear range
    ta = 0.2
    assert vm._dugoff(0.0, ta, fz, mu, cx, cy)[1] == pytest.approx(mu * fz * (1 - mu * fz / (4 * cy * ta)), rel=1e-12)


def test_actuator_limits_and_rate_limits():
    """Steer: |delta| <= 0.6 rad, rate 1 rad/s; torque in [-8000, 4000] N.m, rate 5e4 N.m/s."""
    vp = VehicleParams()
    p = params_array(vp)
    xs, _ = simulate(p, initial_state(p, vx0=10.0), lambda t, x: (1e6, 5.0), 0.1)
    assert xs[-1, vm.IDELTA] == pytest.approx(0.1, abs=1e-12)          # 1 rad/s x 0.1 s
    assert xs[-1, vm.ITORQUE] == pytest.approx(4000.0, abs=1e-9)       # reached within 80 ms
    assert np.all(np.diff(xs[:, vm.IDELTA]) <= vp.delta_rate_max * DT + 1e-12)
    xs, _ = simulate(p, xs[-1], lambda t, x: (-1e6, -5.0), 1.5)
    assert xs[-1, vm.IDELTA] == pytest.approx(-0.6, abs=1e-12)
    assert xs[-1, vm.ITORQUE] == pytest.approx(-8000.0, abs=1e-9)
    assert np.all(np.abs(np.diff(xs[:, vm.ITORQUE])) <= vp.torque_rate_max * DT + 1e-9)
    # custom limits through the params
    p2 = params_array(vp, delta_max=0.1, torque_max=500.0)
    xs, _ = simulate(p2, initial_state(p2, vx0=10.0), lambda t, x: (1e6, 5.0), 0.5)
    assert xs[-1, vm.IDELTA] == pytest.approx(0.1) and xs[-1, vm.ITORQUE] == pytest.approx(500.0)


def test_full_brake_stops_the_car_and_it_stays_stopped():
    """-8000 N.m from 20 m/s at mu = 1: the wheels lock, the deceleration is mu g within 5 %
    (measured 1.008 g over the first second), the car stops in 2.0-2.3 s, rocks back by the
    release of the tire's carcass spring (measured 2.6 cm at up to 0.22 m/s; allowed 5 cm,
    0.3 m/s) and is at rest after that."""
    vp = VehicleParams()
    p = params_array(vp)
    xs, outs = simulate(p, initial_state(p, vx0=20.0), lambda t, x: (-8000.0, 0.0), 4.0)
    assert -outs[40:200, vm.O_AX].mean() == pytest.approx(vp.g, rel=0.05)
    v = xs[:, vm.IVX]
    t_stop = np.argmax(v <= 0.0) * DT
    assert 2.0 <= t_stop <= 2.3
    assert v.min() > -0.3
    assert xs[:, vm.IX].max() - xs[-1, vm.IX] < 0.05
    assert abs(v[-1]) < 1e-6 and np.abs(xs[-1, vm.IW_FL:vm.IW_RR + 1]).max() < 1e-6


def test_launch_from_rest():
    """T = 1000 N.m from rest: a = (T/R - f_roll m g) / (m + 4 Iw/R^2) = 1.913 m/s^2 at low speed;
    the speed after 1 s is within 2 % of it (measured +0.2 %)."""
    vp = VehicleParams()
    p = params_array(vp)
    xs, outs = simulate(p, initial_state(p), lambda t, x: (1000.0, 0.0), 1.0)
    m_eff = vp.mass + 4 * vp.i_wheel / vp.r_wheel ** 2
    a = (1000.0 / vp.r_wheel - vp.f_roll * vp.mass * vp.g) / m_eff
    assert xs[-1, vm.IVX] == pytest.approx(a * 1.0, rel=0.02)
    assert np.all(np.diff(xs[:, vm.IVX]) >= 0.0)
    # front-wheel drive: the front tires push, the rear ones roll
    assert outs[-1, vm.O_FX] > 0 and outs[-1, vm.O_FX + 2] < 0


def test_outputs_are_consistent_with_the_derivative():
    vp = VehicleParams()
    p = params_array(vp)
    xs, _ = simulate(p, initial_state(p, vx0=20.0), lambda t, x: (800.0, 0.05), 3.0)
    x = xs[-1]
    u = np.array([x[vm.ITORQUE], x[vm.IDELTA]])
    dx = vehicle_derivative(x, u, p)
    out = vehicle_outputs(x, u, p)
    assert out.tobytes() == outputs_of(x, p).tobytes()
    assert out[vm.O_AX] == pytest.approx(dx[vm.IVX] - x[vm.IR] * x[vm.IVY], rel=1e-12)
    assert out[vm.O_AY] == pytest.approx(dx[vm.IVY] + x[vm.IR] * x[vm.IVX], rel=1e-12)
    assert out[vm.O_AZ] == dx[vm.IVZ]
    assert out[vm.O_BETA] == pytest.approx(math.atan2(x[vm.IVY], x[vm.IVX]))
    assert out[vm.O_COURSE] == pytest.approx(x[vm.IPSI] + out[vm.O_BETA])
    assert out[vm.O_SPEED] == pytest.approx(math.hypot(x[vm.IVX], x[vm.IVY]))
    # the tires carry the car: sum Fz = m (g + az)
    assert out[vm.O_FZ:vm.O_FZ + 4].sum() == pytest.approx(vp.mass * (vp.g + out[vm.O_AZ]), rel=1e-9)
    # in the turn the outer (right) wheels carry more, the body rolls outwards (roll > 0)
    assert out[vm.O_FZ + 1] > out[vm.O_FZ] and out[vm.O_FZ + 3] > out[vm.O_FZ + 2]
    assert x[vm.IPHI] > 0 and x[vm.IR] > 0
    for name, i in (("x", vm.O_X), ("yaw_rate", vm.O_R), ("kappa_fl", vm.O_KAPPA), ("mu", vm.O_MU)):
        assert vm.OUTPUT_FIELDS[i] == name


def test_rk4_converges_with_the_substep():
    """Same manoeuvre with 5 and 20 sub-steps (actuators already at their values, steer rate limit
    out of the way so that both see the same held inputs): positions agree to 1 um and yaw to
    1e-8 rad after 5 s (measured 1e-10 m; RK4 error ~ h^4; with 1 sub-step, 3e-8 m)."""
    vp = VehicleParams(delta_rate_max=1e3)
    p = params_array(vp)
    x0 = initial_state(p, vx0=20.0)
    x0[vm.ITORQUE] = 500.0

    def command(t, x):
        return 500.0, 0.05 * math.sin(2 * t)

    a, _ = simulate(p, x0, command, 5.0, substeps=5)
    b, _ = simulate(p, x0, command, 5.0, substeps=20)
    assert abs(a[-1, vm.IX] - b[-1, vm.IX]) < 1e-6 and abs(a[-1, vm.IY] - b[-1, vm.IY]) < 1e-6
    assert abs(a[-1, vm.IPSI] - b[-1, vm.IPSI]) < 1e-8


def test_params_pack_in_field_order_and_validate():
    vp = VehicleParams(mass=1700.0, mu=0.5)
    p = params_array(vp)
    assert p.dtype == np.float64 and p.shape == (vm.NP,)
    assert p[vm.P_MASS] == 1700.0 and p[vm.P_MU] == 0.5 and p[vm.P_TMIN] == -8000.0
    assert params_array(None, cy=6e4)[vm.P_CY] == 6e4
    assert [f.name for f in dataclasses.fields(VehicleParams)][vm.P_STEER_RATIO] == "steering_ratio"
    with pytest.raises(ValueError):
        VehicleParams(mass=-1.0)
    with pytest.raises(ValueError):
        VehicleParams(mu=float("nan"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        vp.mass = 1.0  # type: ignore[misc]
