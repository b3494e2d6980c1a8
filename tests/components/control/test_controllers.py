"""Component adapters: estimator, model-free / PID / flatness controllers, reference driver.

Unit checks with the Harness (closed forms in the controllers' units), then a short closed loop
on the 10-DoF plant: the reference driver records a drive, the reference is rebuilt from it, and
each controller follows it.
"""

import math

import numpy as np
import pytest

from dataflow import ParamError, Sample
from dataflow.testing import Harness

from components.plant import vehicle_math as vm
from components.control.controllers_math import (
    BicycleParams,
    bicycle3dof_derivative,
    ipd_control,
)
from components.control.tuning import PID_RETUNED_LATERAL, PID_RETUNED_LONGITUDINAL
from components.control.controllers import (
    FlatnessController,
    MFCLongitudinal,
    ModelFreeController,
    PIDController,
)
from components.reference.driver import ReferenceDriver, pure_pursuit_steer
from components.control.estimator_math import held_input_integral
from components.control.estimator import AlgebraicEstimator
from components.msgs import Command, VehicleState
from components.msgs import FEstimate, Reference
from components.reference.recorded_math import reference_from_states
from components.reference.track import test_track as make_track

TS = 0.005
DEG = math.pi / 180.0


def fest(f1=0.0, f2=0.0, a1=1.5, a2=1.95, valid=True):
    return FEstimate(f1=f1, f2=f2, alpha1=a1, alpha2=a2, valid1=valid, valid2=valid)


# ----------------------------------------------------------------------------- model-free

def test_mfc_command_is_the_ip_ipd_law_in_kNm_and_degrees():
    h = Harness(ModelFreeController, period="5ms")
    # path along +x; the car 0.3 m left of it, moving at 19 m/s with vy = 0.2 m/s, yaw 0
    m = VehicleState(x=5.0, y=0.3, yaw=0.0, vx=19.0, vy=0.2)
    # the speed feed-forward is the reference's previewed dv_lead (dv is not used)
    d = Reference(x=5.0, y=0.0, psi=0.0, dpsi=0.0, v=20.0, dv=9.9, dv_lead=0.5)
    out = h.step(measured=m, desired=d, f=fest(0.2, -0.1))
    u1 = -(0.2 - 0.5 + 2.0 * (19.0 - 20.0)) / 1.5  # [kN.m]
    u2 = -(-0.1 + 1.9 * 0.3 + 0.5 * 0.2) / 1.95  # [deg]; de_y = vy here
    assert out["command"].torque == pytest.approx(1000.0 * u1)
    assert out["command"].steer == pytest.approx(u2 * DEG)
    tr = out["tracking"]
    assert tr.e_y == pytest.approx(0.3) and tr.de_y == pytest.approx(0.2)
    assert tr.e_v == pytest.approx(-1.0) and tr.u1 == pytest.approx(u1)
    assert tr.f1 == 0.2 and tr.f2 == -0.1 and not tr.saturated


def test_mfc_params_from_yaml_mapping_and_unknown_keys():
    h = Harness(ModelFreeController, params={"longitudinal": {"alpha": 3.0, "kp": 1.0},
                                             "lateral": {"alpha": 0.5, "kp": 1.0, "kd": 2.0}})
    m = VehicleState(x=0.0, y=-0.2, vx=20.0)
    d = Reference(v=20.0)
    out = h.step(measured=m, desired=d, f=fest(1.5, 0.0, a1=3.0, a2=0.5))
    assert out["command"].torque == pytest.approx(1000.0 * (-1.5 / 3.0))
    assert out["command"].steer == pytest.approx(ipd_control(0.0, 0.0, -0.2, 0.0, 0.5, 1.0, 2.0) * DEG)
    with pytest.raises(ParamError) as exc:
        Harness(ModelFreeController, params={"lateral": {"kpp": 1.0}})
    assert exc.value.key == "lateral.kpp"


def test_mfc_rejects_an_estimator_with_other_alphas():
    h = Harness(ModelFreeController)
    with pytest.raises(Exception, match="alphas must be the controller"):
        h.step(measured=VehicleState(vx=20.0), desired=Reference(v=20.0), f=fest(a2=1.0))


def test_mfc_without_inputs_and_saturation():
    h = Harness(ModelFreeController)
    assert h.step() == {"command": None, "tracking": None}
    # no F yet (or windows not full): F = 0
    out = h.step(measured=VehicleState(vx=0.0, y=-50.0), desired=Reference(v=30.0, dv=5.0),
                 f=fest(100.0, 0.0, valid=False))
    assert out["command"].torque == pytest.approx(4000.0)  # plant range [-8, 4] kN.m
    assert out["command"].steer == pytest.approx(34.0 * DEG)
    assert out["tracking"].saturated and out["tracking"].f1 == 0.0


# ----------------------------------------------------------------------------- estimator

@pytest.mark.parametrize("with_u", [False, True])
def test_estimator_is_exact_on_the_ultra_local_models(with_u):
    """z1 = V_x with dz1 = F1 + alpha1 u1 and z2 = e_y with ddz2 = F2 + alpha2 u2, inputs in the
    controller's units carried as N.m and rad by Command."""
    a1, a2, F1, F2 = 1.5, 1.95, -0.8, 0.6
    h = Harness(AlgebraicEstimator, params={"tau_long": 0.05, "tau_lat": 0.025,
                                            "alpha_long": a1, "alpha_lat": a2,
                                            "input_delay_long": 0, "input_delay_lat": 0})
    n = 60
    rng = np.random.default_rng(4)
    u1 = rng.normal(0, 1.0, n) if with_u else np.zeros(n)  # [kN.m]
    u2 = rng.normal(0, 2.0, n) if with_u else np.zeros(n)  # [deg]
    t = np.arange(n) * TS
    z1 = 20.0 + F1 * t + a1 * held_input_integral(u1, TS, 1)
    z2 = 0.1 + 0.3 * t + 0.5 * F2 * t * t + a2 * held_input_integral(u2, TS, 2)
    outs = []
    for k in range(n):
        cmd = Command(torque=1000.0 * u1[k - 1], steer=u2[k - 1] * DEG) if k else None
        m = VehicleState(x=3.0, y=z2[k], yaw=0.0, vx=z1[k])
        outs.append(h.step(measured=m, desired=Reference(x=3.0), command=cmd)["f"])
    # windows: N1 = 10, N2 = 5 samples
    assert not outs[9].valid1 and outs[10].valid1
    assert not outs[4].valid2 and outs[5].valid2
    for f in outs[12:]:
        assert f.valid1 and f.valid2
        assert f.f1 == pytest.approx(F1, abs=1e-8)
        assert f.f2 == pytest.approx(F2, abs=1e-6)
        assert f.alpha1 == a1 and f.alpha2 == a2
    assert outs[-1].z1 == pytest.approx(z1[-1]) and outs[-1].z2 == pytest.approx(z2[-1])
    assert outs[-1].u1 == pytest.approx(u1[-2]) and outs[-1].u2 == pytest.approx(u2[-2])


def test_estimator_input_delay_and_measured_source():
    h = Harness(AlgebraicEstimator, params={"input_delay_long": 1, "input_delay_lat": 0})
    d = Reference()
    h.step(measured=VehicleState(vx=1.0), desired=d, command=Command(torque=1000.0, steer=1 * DEG))
    out = h.step(measured=VehicleState(vx=1.0), desired=d, command=Command(torque=2000.0, steer=3 * DEG))
    assert out["f"].u1 == pytest.approx(1.0)  # the previous tick's command
    assert out["f"].u2 == pytest.approx(3.0)  # this tick's (no extra delay)
    h = Harness(AlgebraicEstimator, params={"input_delay_long": 0, "input_delay_lat": 2})
    outs = [h.step(measured=VehicleState(vx=1.0), desired=d,
                   command=Command(torque=1000.0 * k, steer=k * DEG))["f"] for k in range(1, 5)]
    assert [o.u1 for o in outs] == pytest.approx([1.0, 2.0, 3.0, 4.0])
    assert [o.u2 for o in outs] == pytest.approx([0.0, 0.0, 1.0, 2.0])
    h = Harness(AlgebraicEstimator, params={"input_source": "measured"})
    out = h.step(measured=VehicleState(vx=1.0, torque=500.0, steer=2 * DEG), desired=d,
                 command=Command(torque=9000.0))
    assert out["f"].u1 == pytest.approx(0.5) and out["f"].u2 == pytest.approx(2.0)
    with pytest.raises(ValueError, match="N=0"):  # at setup, where the period is known
        Harness(AlgebraicEstimator, params={"tau_lat": 0.0001})
    with pytest.raises(ParamError):
        Harness(AlgebraicEstimator, params={"input_source": "bogus"})


# ----------------------------------------------------------------------------- PID

def test_pid_controller_signs_and_first_step():
    h = Harness(PIDController)
    g = PID_RETUNED_LONGITUDINAL
    # 0.2 m/s too slow and 0.5 m left of the path: accelerate and steer right
    out = h.step(measured=VehicleState(vx=19.8, y=0.5), desired=Reference(v=20.0))
    assert out["command"].torque == pytest.approx(1000.0 * g["kp"] * 0.2)  # Kp e, no kick, I = 0
    assert out["command"].steer == pytest.approx(-PID_RETUNED_LATERAL["kp"] * 0.5 * DEG)
    out = h.step(measured=VehicleState(vx=19.8, y=0.5), desired=Reference(v=20.0))
    assert out["tracking"].u1 == pytest.approx(g["kp"] * 0.2 + g["ki"] * 0.2 * TS)  # integral of one step


def test_pid_controller_accepts_the_paper_gains():
    h = Harness(PIDController, params={"lateral": {"kp": 0.95, "ki": 46.0, "kd": 0.36}})
    assert h.component.pid_y.ki == 46.0


# ----------------------------------------------------------------------------- flatness

def _steady_turn(vx=20.0, delta=0.02, p=BicycleParams()):
    """Steady cornering of the nominal bicycle: dvy = dr = 0 and dvx = 0 (torque balances)."""
    m, lf, lr, cf, cr = p.m, p.lf, p.lr, p.cf, p.cr
    # linear in (vy, r): F_yf + F_yr = m r vx, lf F_yf = lr F_yr
    A = np.array([[-(cf + cr) / vx, (lr * cr - lf * cf) / vx - m * vx],
                  [(lr * cr - lf * cf) / vx, -(lf * lf * cf + lr * lr * cr) / vx]])
    b = -np.array([cf * delta, lf * cf * delta])
    vy, r = np.linalg.solve(A, b)
    fyf = cf * (delta - (vy + lf * r) / vx)
    torque = p.r_wheel * (fyf * delta - m * r * vy)
    assert np.allclose(bicycle3dof_derivative(0, (vx, vy, r), (torque, delta), p), 0, atol=1e-9)
    return vy, r, torque


def test_flatness_controller_reproduces_the_steady_turn_inputs():
    # the nominal model's own steady turn (its stiffnesses are not the plant's)
    vy, r, torque = _steady_turn(p=BicycleParams(cf=1.2e5, cr=1.2e5))
    h = Harness(FlatnessController, params={"limits": {"torque_rate_max": 0.0, "steer_rate_max": 0.0}})
    m = VehicleState(vx=20.0, vy=vy, yaw_rate=r)
    # on the desired point, moving along the desired course: the position loop adds nothing
    d = Reference(v=20.0, vy=vy, r=r, psi=math.atan2(vy, 20.0), dpsi=r)
    out = h.step(measured=m, desired=d)
    assert out["command"].torque == pytest.approx(torque, rel=1e-9)
    assert out["command"].steer == pytest.approx(0.02, rel=1e-9)
    assert out["tracking"].e_z2 == pytest.approx(0.0, abs=1e-9)
    # a speed deficit asks for more torque: dz1 = v1 = -k11 e1 (e1 = -0.5 m/s, first step)
    out = h.step(measured=VehicleState(vx=19.5, vy=vy, yaw_rate=r), desired=d)
    assert out["command"].torque > torque + 0.9 * 1600 * 0.3 * 4.0 * 0.5


def test_commands_are_rate_limited_like_the_actuators():
    # defaults: the plant's 50 kN.m/s and 1 rad/s; the first command is free
    h = Harness(PIDController)
    d = Reference(v=20.0)
    out = h.step(measured=VehicleState(vx=19.9), desired=d)
    t0, s0 = out["command"].torque, out["command"].steer
    out = h.step(measured=VehicleState(vx=15.0, y=-2.0), desired=d)  # asks for a big jump
    assert out["command"].torque - t0 == pytest.approx(50.0 * 1000.0 * TS)
    assert out["command"].steer - s0 == pytest.approx(1.0 * TS)
    assert out["tracking"].saturated
    # 0 switches the controller-side limit off
    h = Harness(PIDController, params={"limits": {"torque_rate_max": 0.0, "steer_rate_max": 0.0}})
    h.step(measured=VehicleState(vx=19.9), desired=d)
    out = h.step(measured=VehicleState(vx=19.5), desired=d)
    assert out["command"].torque > t0 + 2000.0
    with pytest.raises(ParamError):
        Harness(PIDController, params={"limits": {"torque_rate_max": -1.0}})


def test_flatness_position_loop_steers_back_to_the_path():
    """The outer loop: to the left of the path, less yaw rate is asked (z2 up), so the command
    steers right of the no-loop one; the z2 / r factor is the nominal bicycle's steady turn."""
    p = BicycleParams(cf=1.2e5, cr=1.2e5)
    vy, r, _ = _steady_turn(p=p)
    v = 20.0
    g = p.m * p.lf * (p.lr - p.m * p.lf * v * v / (p.wheelbase * p.cr)) - p.iz
    assert p.m * p.lf * vy - p.iz * r == pytest.approx(g * r, rel=1e-9)  # z2 = g(V) r in a steady turn
    no_lim = {"torque_rate_max": 0.0, "steer_rate_max": 0.0}
    m = VehicleState(x=0.0, y=0.5, vx=v, vy=vy, yaw_rate=r)  # 0.5 m left of the path
    d = Reference(v=v, vy=vy, r=r, psi=math.atan2(vy, v), dpsi=r)
    on = Harness(FlatnessController, params={"limits": no_lim}).step(measured=m, desired=d)
    off = Harness(FlatnessController, params={"limits": no_lim, "position": {"kp": 0.0, "kd": 0.0}}
                  ).step(measured=m, desired=d)
    assert on["tracking"].e_y == pytest.approx(0.5 * math.cos(d.psi))
    assert on["command"].steer < off["command"].steer - 1e-3
    # its z2 error is measured against the corrected reference: dr = -(kp e_y + kd de_y) / V
    dz2 = -g * (1.9 * on["tracking"].e_y + 0.5 * on["tracking"].de_y) / v
    assert on["tracking"].e_z2 - off["tracking"].e_z2 == pytest.approx(-dz2, rel=1e-6)


def test_flatness_controller_params():
    h = Harness(FlatnessController, params={"poles": {"longitudinal": 1.0, "lateral": 3.0},
                                            "vehicle": {"iz": 2500.0}})
    assert h.component.gains.k23 == pytest.approx(27.0) and h.component.bp.iz == 2500.0
    with pytest.raises(ParamError):
        Harness(FlatnessController, params={"poles": {"lateral": -1.0}})


# ----------------------------------------------------------------------------- driver

def test_pure_pursuit_geometry():
    # a target on a circle of radius R through the rear axle, tangent to the heading
    R, L = 40.0, 2.7
    th = 0.3
    d, k = pure_pursuit_steer(0.0, 0.0, 0.0, R * math.sin(th), R * (1 - math.cos(th)), L)
    assert k == pytest.approx(1.0 / R)
    assert d == pytest.approx(math.atan(L / R))


def test_driver_on_the_start_straight():
    tr = make_track()
    h = Harness(ReferenceDriver)
    v0 = float(tr.v[0])
    out = h.step(state=VehicleState(x=0.0, y=0.0, yaw=0.0, vx=v0))
    assert abs(out["command"].steer) < 1e-6  # straight ahead
    assert out["command"].torque > 0  # the profile accelerates after the start (and drag)
    # to the left of the line: steer right
    out = h.step(state=VehicleState(x=1.0, y=0.5, yaw=0.0, vx=v0))
    assert out["command"].steer < 0


# ----------------------------------------------------------------------------- closed loop

P = vm.params_array()


def _record(T):
    tr = make_track()
    x = vm.initial_state(P, vx0=float(tr.v[0]))
    h = Harness(ReferenceDriver)
    samples = []
    for k in range(int(round(T / TS))):
        m = VehicleState.from_array(vm.outputs_of(x, P))
        samples.append(Sample(k * 5_000_000, k, m))
        c = h.step(state=m)["command"]
        # as the Vehicle10DoF component over a delay-1 edge: publish, then integrate
        x = vm.vehicle_step(x, np.array([c.torque, c.steer]), P, TS, 5)
    return samples


@pytest.fixture(scope="module")
def drive():
    # 14 s: the start straight, the 150 m corner at 0.45 g, the braking into the 60 m corner
    return _record(14.0)


def _follow(cls, samples, params=None):
    traj = reference_from_states(samples)
    m0 = samples[0].value
    x = vm.initial_state(P, x0=m0.x, y0=m0.y, yaw0=m0.yaw, vx0=m0.vx)
    hc = Harness(cls, params or {})
    he = Harness(AlgebraicEstimator) if cls is ModelFreeController else None
    u_held = np.zeros(2)
    prev = None
    ey, ev = [], []
    for k in range(len(samples)):
        d = Reference(**traj.at(k * TS))
        m = VehicleState.from_array(vm.outputs_of(x, P))
        if he is not None:
            out = hc.step(measured=m, desired=d, f=he.step(measured=m, desired=d, command=prev)["f"])
        else:
            out = hc.step(measured=m, desired=d)
        prev = out["command"]
        ey.append(out["tracking"].e_y)
        ev.append(out["tracking"].e_v)
        # Vehicle10DoF semantics: the command reaches the plant over a delay-1 edge
        x = vm.vehicle_step(x, u_held, P, TS, 5)
        u_held = np.array([prev.torque, prev.steer])
    return np.abs(ey), np.abs(ev)


def test_recorded_drive_reaches_the_asked_lateral_acceleration(drive):
    ay = np.array([s.value.ay for s in drive])
    assert 0.45 * 9.81 < np.abs(ay).max() < 0.6 * 9.81  # the 0.45 g profile, corner entries overshoot
    tr = make_track()
    # the driver stays near the track centre line (pure pursuit cuts corners a little)
    off = []
    s_guess = 0.0
    for smp in drive[::20]:
        s_guess = tr.nearest(smp.value.x, smp.value.y, s_guess)
        off.append(math.hypot(smp.value.x - tr.X(s_guess), smp.value.y - tr.Y(s_guess)))
    assert max(off) < 1.5


def test_model_free_control_follows_the_rebuilt_reference(drive):
    ey, ev = _follow(ModelFreeController, drive)
    assert ey.max() < 0.1  # [m] (paper: under 10 cm; notes: 6-13 cm at tau = 25 ms)
    assert ev.max() * 3.6 < 0.5  # [km/h]


def test_pid_and_flatness_baselines_stay_on_the_road(drive):
    ey, ev = _follow(PIDController, drive)
    assert ey.max() < 2.0 and ev.max() < 1.5
    ey_f, ev_f = _follow(FlatnessController, drive)
    assert ev_f.max() < 0.3  # speed: model-based with an integral
    assert ey_f.max() < 0.5  # with the outer position loop (without it: metres, as the paper's)
    ey_m, _ = _follow(ModelFreeController, drive)
    assert ey_m.max() < 0.5 * min(ey.max(), ey_f.max())  # MFC best, as in the paper
    # the paper's flat outputs alone (no position loop) drift away from the path
    ey_np, _ = _follow(FlatnessController, drive, {"position": {"kp": 0.0, "kd": 0.0}})
    assert ey_np.max() > 3 * ey_f.max()


# ----------------------------------------------------------------------------- events

def test_param_changes_reach_the_constants_derived_at_setup():
    """What an event does (params replaced, then on_params): the per-step constants follow."""
    import dataclasses
    h = Harness(ModelFreeController, params={"limits": {"torque_rate_max": 0.0}})
    c = h.component
    m, d = VehicleState(vx=19.0), Reference(v=20.0)
    h.step(measured=m, desired=d, f=fest())
    old = c.params
    c.params = dataclasses.replace(old, longitudinal=MFCLongitudinal(kp=1.0),
                                   limits=dataclasses.replace(old.limits, torque_max=0.3))
    c.on_params(old)
    out = h.step(measured=m, desired=d, f=fest())
    assert out["tracking"].u1 == -(0.0 - 0.0 + 1.0 * (19.0 - 20.0)) / 1.5
    assert out["command"].torque == 300.0 and out["tracking"].saturated
    h = Harness(PIDController)
    old = h.component.params
    h.component.params = dataclasses.replace(old, lateral=dataclasses.replace(old.lateral, derivative="kinematic"))
    h.component.on_params(old)
    assert h.component._kinematic
