"""Control laws: iP / iPD closed loops, PID with filtered derivative and anti-windup, path errors,
flatness-based control on the nominal bicycle (with a symbolic check of Phi and Delta)."""

import math

import numpy as np
import pytest

from components.control.controllers_math import (
    PID,
    PID_PAPER_LATERAL,
    PID_PAPER_LONGITUDINAL,
    BicycleParams,
    FlatnessGains,
    bicycle3dof_derivative,
    flat_outputs,
    flatness_control,
    flatness_det,
    flatness_phi_delta,
    flatness_singular_speed,
    from_command_units,
    ip_control,
    ipd_control,
    path_errors,
    to_command_units,
    wrap_angle,
)
from components.control.tuning import PID_RETUNED_LATERAL, PID_RETUNED_LONGITUDINAL, PID_SLOW_LATERAL, lateral_pid_spectral_radius, p_only_lateral_is_unstable, pid_stable_on_bicycle, pole_placement_pid, pole_placement_speed_pid
from components.control.estimator_math import RecursiveFEstimator

TS = 0.005


# ----------------------------------------------------------------------------- iP / iPD

def sim_ip(ratio, alpha=1.5, kp=2.0, tau=0.05, T=30.0, use_f=True):
    """z' = F(t) + b u, b = ratio alpha, F unknown to the controller; u held over each step and
    the plant integrated exactly.  Returns max |e| over the last two thirds (inf if diverged)."""
    b = ratio * alpha
    G = lambda t: t - 4 * np.cos(0.5 * t) + 0.5 / 1.3 * np.sin(1.3 * t)  # int of F  # noqa: E731
    est = RecursiveFEstimator(1, TS, tau, alpha)
    z, u_prev, es = 19.0, None, []
    for k in range(int(T / TS)):
        t = k * TS
        zd, dzd = 20 + 2 * np.sin(0.3 * t), 0.6 * np.cos(0.3 * t)
        f = est.update(z, u_prev)
        f = 0.0 if (f is None or not use_f) else f
        u = ip_control(f, dzd, z - zd, alpha, kp)
        es.append(z - zd)
        z = z + G(t + TS) - G(t) + b * TS * u
        u_prev = u
        if not abs(z) < 1e6:
            return math.inf
    es = np.array(es)
    return float(np.max(np.abs(es[len(es) // 3:])))


def sim_ipd(ratio, alpha=1.95, kp=1.9, kd=0.5, tau=0.05, T=30.0, use_f=True):
    """z'' = F(t) + b u with F = 3 sin(0.4 t) + 1 unknown; exact integration for held u."""
    b = ratio * alpha
    G1 = lambda t: -3 / 0.4 * np.cos(0.4 * t) + t  # noqa: E731
    G2 = lambda t: -3 / 0.16 * np.sin(0.4 * t) + t * t / 2  # noqa: E731
    est = RecursiveFEstimator(2, TS, tau, alpha)
    z, dz, u_prev, es = 0.5, 0.0, None, []
    for k in range(int(T / TS)):
        t = k * TS
        zd, dzd, ddzd = np.sin(0.5 * t), 0.5 * np.cos(0.5 * t), -0.25 * np.sin(0.5 * t)
        f = est.update(z, u_prev)
        f = 0.0 if (f is None or not use_f) else f
        u = ipd_control(f, ddzd, z - zd, dz - dzd, alpha, kp, kd)
        es.append(z - zd)
        t1 = t + TS
        z = z + dz * TS + (G2(t1) - G2(t) - G1(t) * TS) + 0.5 * b * TS * TS * u
        dz = dz + G1(t1) - G1(t) + b * TS * u
        u_prev = u
        if not abs(z) < 1e6:
            return math.inf
    es = np.array(es)
    return float(np.max(np.abs(es[len(es) // 3:])))


def test_ip_and_ipd_laws_give_the_notes_error_dynamics():
    # z' = F + alpha u with u = ip(...): de = -Kp e + (F - F_est)
    F, Fe, alpha, kp, e, dzd = 3.0, 2.5, 1.5, 2.0, 0.4, 0.2
    u = ip_control(Fe, dzd, e, alpha, kp)
    assert (F + alpha * u) - dzd == pytest.approx(-kp * e + (F - Fe))
    kd, de, ddzd = 0.5, -0.3, 0.1
    u = ipd_control(Fe, ddzd, e, de, alpha, 1.9, kd)
    dde = (F + alpha * u) - ddzd
    assert dde + kd * de + 1.9 * e == pytest.approx(F - Fe)


@pytest.mark.parametrize("ratio", [0.5, 1.0, 3.0])
def test_ip_closed_loop_converges_and_cancels_F(ratio):
    err = sim_ip(ratio)
    assert err < 0.05
    assert sim_ip(ratio, use_f=False) > 20 * err  # without F_est the error is F / Kp


@pytest.mark.parametrize("ratio", [0.5, 1.0, 3.0])
def test_ipd_closed_loop_converges_and_cancels_F(ratio):
    err = sim_ipd(ratio)
    assert err < 0.08
    assert sim_ipd(ratio, use_f=False) > 20 * err


def test_alpha_ten_times_too_small_diverges():
    assert sim_ip(10.0, T=5.0) == math.inf
    assert sim_ipd(10.0, T=5.0) == math.inf


# ----------------------------------------------------------------------------- PID

def test_pid_filtered_derivative_on_a_ramp():
    # e = c t: D_k -> Kd c with the backward-Euler first-order filter; no kick at the first step
    kd, tf, c = 0.5, 0.05, 2.0
    pid = PID(0.0, 0.0, kd, TS, tf=tf)
    assert pid.step(0.0) == 0.0
    d1 = pid.step(c * TS)
    assert d1 == pytest.approx(kd * c * TS / (tf + TS))
    for k in range(2, 400):
        d = pid.step(c * k * TS)
    assert d == pytest.approx(kd * c, rel=1e-9)
    # the filter's step response: D_k = Kd c (1 - (tf / (tf + Ts))^k)
    pid.reset()
    pid.step(0.0)
    out = [pid.step(c * k * TS) for k in range(1, 30)]
    a = tf / (tf + TS)
    np.testing.assert_allclose(out, kd * c * (1 - a ** np.arange(1, 30)), rtol=1e-12)


def _servo(antiwindup, T=20.0):
    """z' = u, |u| <= 1, set point step 10: the integrator winds up while saturated."""
    pid = PID(1.0, 0.5, 0.0, TS, u_min=-1.0, u_max=1.0, antiwindup=antiwindup)
    z, zs, integrals = 0.0, [], []
    for _ in range(int(T / TS)):
        u = pid.step(10.0 - z)
        z += TS * u
        zs.append(z)
        integrals.append(pid.integral)
    return np.array(zs), np.array(integrals)


def test_pid_anti_windup_limits_overshoot():
    z_none, i_none = _servo("none")
    z_clamp, i_clamp = _servo("clamp")
    z_back, _ = _servo("backcalc")
    over = lambda z: z.max() - 10.0  # noqa: E731
    assert over(z_none) > 5.0  # wound up: about 40 units of integral while saturated 10 s
    assert over(z_clamp) < 0.5 and over(z_back) < 1.0
    assert i_none.max() > 20.0
    # conditional integration: the integral does not grow while saturated in the error's direction
    assert i_clamp[int(5.0 / TS)] == 0.0
    for z in (z_clamp, z_back):
        assert abs(z[-1] - 10.0) < 0.05


def test_pid_output_saturation_and_validation():
    pid = PID(100.0, 0.0, 0.0, TS, u_min=-2.0, u_max=3.0)
    assert pid.step(1.0) == 3.0 and pid.step(-1.0) == -2.0
    assert pid.u_unsat == -100.0
    with pytest.raises(ValueError):
        PID(1, 1, 1, TS, antiwindup="bogus")


def _lateral_double_integrator(gains, b=1.1, T=20.0):
    """e_y'' = b u (u in degrees, b about 1.1 per degree), PID on e = -e_y, u through the
    controller's 1-tick delay; returns |e_y| history."""
    pid = PID(gains["kp"], gains["ki"], gains["kd"], TS, tf=0.05, antiwindup="none")
    y, dy, u_prev, hist = 0.5, 0.0, 0.0, []
    for _ in range(int(T / TS)):
        u = pid.step(-y)
        y += dy * TS + 0.5 * b * u_prev * TS * TS
        dy += b * u_prev * TS
        u_prev = u
        hist.append(abs(y))
        if hist[-1] > 1e6:
            break
    return np.array(hist)


def test_paper_lateral_pid_diverges_and_retuned_one_converges():
    # for e'' = b u a PID is stable only if b Kp Kd > Ki: 1.1 * 0.95 * 0.36 = 0.38 << 46
    p = PID_PAPER_LATERAL
    assert 1.1 * p["kp"] * p["kd"] < p["ki"]
    h = _lateral_double_integrator(p)
    assert h[-1] > 1e3 * h[0]
    r = PID_RETUNED_LATERAL
    assert 1.1 * r["kp"] * r["kd"] > r["ki"]
    h = _lateral_double_integrator(r)
    assert h[-1] < 0.01 * h[0]


def test_lateral_pid_stability_on_the_linear_bicycle():
    for v in (10.0, 20.0, 30.0):
        assert lateral_pid_spectral_radius(v, **PID_PAPER_LATERAL) > 1.0
        assert lateral_pid_spectral_radius(v, **PID_RETUNED_LATERAL) < 1.0
    # no critical gain for Ziegler-Nichols: P-only on e_y is unstable at every gain tried
    assert p_only_lateral_is_unstable(20.0)


def test_retuned_lateral_pid_is_the_slowest_robustly_stable_design_of_its_family():
    b = 1.0e5 / 1600.0 * math.pi / 180.0
    assert PID_RETUNED_LATERAL == pytest.approx(pole_placement_pid(b, 5.0, 2.0, 0.5), abs=1e-3)
    # (s^2 + 2 zeta wn s + wn^2)(s + p) = s^3 + b Kd s^2 + b Kp s + b Ki
    g = PID_RETUNED_LATERAL
    np.testing.assert_allclose(np.sort(np.roots([1.0, b * g["kd"], b * g["kp"], b * g["ki"]]).real),
                               np.sort([-10 - math.sqrt(75), -10 + math.sqrt(75), -0.5]), rtol=1e-3)
    # stable on the linear bicycle 10-30 m/s, cornering stiffness +-30 %, 1-tick delay
    assert pid_stable_on_bicycle(**PID_RETUNED_LATERAL, tf=0.02)
    assert pid_stable_on_bicycle(**PID_SLOW_LATERAL, tf=0.05)
    # a slower one of the same damping is not (the yaw mode at 30 m/s needs the derivative gain)
    assert not pid_stable_on_bicycle(**pole_placement_pid(b, 4.0, 2.0, 0.5), tf=0.02)


def test_retuned_speed_pid_places_a_double_pole():
    b = 2.03
    g = PID_RETUNED_LONGITUDINAL
    assert g == pytest.approx(pole_placement_speed_pid(b, 6.0, 1.0, 0.1), abs=1e-3)
    roots = np.roots([1 + b * g["kd"], b * g["kp"], b * g["ki"]])
    np.testing.assert_allclose(roots, [-6.0, -6.0], atol=0.1)  # a double root: rounding splits it


def test_paper_longitudinal_pid_is_stable_on_the_speed_loop():
    # V' = b u, b = 1 / (m R) per kN.m, ideal derivative: (1 + b Kd) s^2 + b Kp s + b Ki
    b = 1000.0 / (1600 * 0.3)
    g = PID_PAPER_LONGITUDINAL
    roots = np.roots([1 + b * g["kd"], b * g["kp"], b * g["ki"]])
    assert np.all(roots.real < 0)


# ----------------------------------------------------------------------------- units, errors

def test_units_round_trip():
    t, d = to_command_units(1.5, 2.0)
    assert t == 1500.0 and d == pytest.approx(math.radians(2.0))
    assert from_command_units(t, d) == pytest.approx((1.5, 2.0))
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(0.1 - 2 * math.pi) == pytest.approx(0.1)


def test_path_errors_geometry_and_rate():
    psi_d = math.radians(30.0)
    xd, yd = 10.0, -4.0
    # 0.7 m left of the path and 2 m ahead, yaw 5 deg above the path heading
    n = (-math.sin(psi_d), math.cos(psi_d))
    tvec = (math.cos(psi_d), math.sin(psi_d))
    x = xd + 0.7 * n[0] + 2.0 * tvec[0]
    y = yd + 0.7 * n[1] + 2.0 * tvec[1]
    pe = path_errors(x, y, psi_d + math.radians(5), 20.0, 0.0, xd, yd, psi_d, 0.0)
    assert pe.e_y == pytest.approx(0.7)
    assert pe.e_long == pytest.approx(2.0)
    assert pe.e_psi == pytest.approx(math.radians(5))
    assert pe.e_course == pytest.approx(math.radians(5))
    # de_y against a finite difference: reference on a circle, vehicle on a drifting line
    R, V = 50.0, 15.0
    ref = lambda t: (R * math.sin(V * t / R), R * (1 - math.cos(V * t / R)), V * t / R)  # noqa: E731
    yaw, vx, vy = 0.2, 16.0, 0.5
    veh = lambda t: (1.0 + (vx * math.cos(yaw) - vy * math.sin(yaw)) * t,  # noqa: E731
                     -0.5 + (vx * math.sin(yaw) + vy * math.cos(yaw)) * t)
    def ey(t):
        xr, yr, pr = ref(t)
        xv, yv = veh(t)
        return path_errors(xv, yv, yaw, vx, vy, xr, yr, pr, V / R)
    h = 1e-6
    fd = (ey(0.3 + h).e_y - ey(0.3 - h).e_y) / (2 * h)
    assert ey(0.3).de_y == pytest.approx(fd, rel=1e-6)
    assert ey(0.3).e_course == pytest.approx(wrap_angle(yaw + math.atan2(vy, vx) - ref(0.3)[2]))


# ----------------------------------------------------------------------------- flatness

P = BicycleParams()


def test_flatness_phi_delta_symbolic():
    sp = pytest.importorskip("sympy")
    vx, vy, r, T, d, xi = sp.symbols("V_x V_y r T delta xi", real=True)
    m, lf, lr, iz, cf, cr, R = sp.symbols("m L_f L_r I_z C_f C_r R", positive=True)
    fyf = cf * (d - (vy + lf * r) / vx)
    fyr = cr * (lr * r - vy) / vx
    f = sp.Matrix([r * vy + (T / R - fyf * d) / m, -r * vx + (fyf + fyr) / m,
                   (lf * fyf - lr * fyr) / iz])
    X = sp.Matrix([vx, vy, r])
    z2 = m * lf * vy - iz * r
    dz2 = (sp.Matrix([z2]).jacobian(X) * f)[0]
    # dz2 = L F_yr - m L_f V_x r exactly (the front axle force cancels)
    assert sp.simplify(dz2 - ((lf + lr) * fyr - m * lf * vx * r)) == 0
    dz2_state = (lf + lr) * fyr - m * lf * vx * r
    ddz2 = (sp.Matrix([dz2_state]).jacobian(X) * f)[0]
    dz1 = f[0]
    # substitute T = m R (xi + C_f delta^2 / m): both become affine in (xi, delta)
    sub = {T: m * R * (xi + cf * d**2 / m)}
    e1 = sp.expand(dz1.subs(sub))
    e2 = sp.expand(ddz2.subs(sub))
    for e in (e1, e2):
        assert sp.simplify(sp.diff(e, d, 2)) == 0
        assert sp.simplify(sp.diff(e, xi, 2)) == 0 and sp.simplify(sp.diff(e, xi, d)) == 0
    Delta = sp.Matrix([[sp.diff(e1, xi), sp.diff(e1, d)], [sp.diff(e2, xi), sp.diff(e2, d)]])
    Phi = sp.Matrix([e1.subs({xi: 0, d: 0}), e2.subs({xi: 0, d: 0})])
    # the notes' Delta in (T, delta) after dropping the C_f delta^2 term
    # (the C_f delta^2 term is the only delta^2 term; its derivative vanishes at delta = 0)
    J = sp.Matrix([dz1, ddz2]).jacobian([T, d]).subs(d, 0)
    assert sp.simplify(J[:, 0] - Delta[:, 0] / (m * R)) == sp.zeros(2, 1)
    assert sp.simplify(J[:, 1] - Delta[:, 1]) == sp.zeros(2, 1)
    # det Delta closed form and its zero
    det = sp.simplify(Delta.det())
    L = lf + lr
    A = L * cr
    closed = cf / (m * iz * vx) * (A * m * lf * lr - A * iz - m**2 * lf**2 * vx**2)
    assert sp.simplify(det - closed) == 0
    # numeric comparison with the hand-written closed forms at random points
    vals = {m: P.m, lf: P.lf, lr: P.lr, iz: P.iz, cf: P.cf, cr: P.cr, R: P.r_wheel}
    f_phi = sp.lambdify((vx, vy, r), Phi.subs(vals), "numpy")
    f_del = sp.lambdify((vx, vy, r), Delta.subs(vals), "numpy")
    rng = np.random.default_rng(0)
    for _ in range(20):
        s = (rng.uniform(5, 40), rng.uniform(-2, 2), rng.uniform(-0.8, 0.8))
        phi, dl = flatness_phi_delta(*s, P)
        np.testing.assert_allclose(phi, np.asarray(f_phi(*s), float).ravel(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(dl, np.asarray(f_del(*s), float), rtol=1e-9, atol=1e-9)
        assert np.linalg.det(dl) == pytest.approx(flatness_det(s[0], P), rel=1e-9)


def test_flatness_singularity():
    # default parameters: I_z = 2900 > m L_f L_r = 2816 -> det Delta < 0 at every speed
    assert P.iz > P.m * P.lf * P.lr
    assert flatness_singular_speed(P) is None
    assert all(flatness_det(v, P) < 0 for v in np.linspace(1, 60, 60))
    # with I_z < m L_f L_r the determinant vanishes at V^2 = A (m Lf Lr - Iz) / (m^2 Lf^2)
    q = BicycleParams(iz=2000.0)
    vs = flatness_singular_speed(q)
    assert vs == pytest.approx(math.sqrt(q.a * (q.m * q.lf * q.lr - q.iz)) / (q.m * q.lf))
    assert abs(flatness_det(vs, q)) < 1e-9 * abs(flatness_det(2 * vs, q))
    assert flatness_det(0.5 * vs, q) * flatness_det(2 * vs, q) < 0


def test_flatness_gains_from_poles():
    g = FlatnessGains.from_poles(2.0, 4.0)
    assert g == FlatnessGains()
    assert np.allclose(np.roots([1, g.k11, g.k12]), -2.0, atol=1e-6)
    assert np.allclose(np.roots([1, g.k21, g.k22, g.k23]).real, -4.0, atol=1e-3)


def _reference_run(T=10.0):
    """Open-loop drive of the nominal model: the reference the controller must follow."""
    from scipy.integrate import solve_ivp

    tq = lambda t: 400.0 + 300.0 * math.sin(0.5 * t)  # noqa: E731
    dl = lambda t: 0.03 * math.sin(0.4 * t) + 0.01 * math.sin(1.1 * t)  # noqa: E731
    sol = solve_ivp(lambda t, x: bicycle3dof_derivative(t, x, (tq(t), dl(t)), P), (0, T),
                    [20.0, 0.0, 0.0], rtol=1e-11, atol=1e-11, dense_output=True, method="DOP853")

    def ref(t):
        x = sol.sol(t)
        z1, z2, dz2 = flat_outputs(*x, P)
        phi, dm = flatness_phi_delta(*x, P)
        d = dl(t)
        xi = tq(t) / (P.m * P.r_wheel) - P.cf * d * d / P.m
        dz1, ddz2 = phi + dm @ np.array([xi, d])
        return z1, dz1, z2, dz2, ddz2
    return ref


def test_flatness_tracks_exactly_on_the_nominal_model_continuous():
    from scipy.integrate import solve_ivp

    ref = _reference_run()
    g = FlatnessGains()

    def rhs(t, s):
        vx, vy, r, i1, i2 = s
        z1r, dz1r, z2r, dz2r, ddz2r = ref(t)
        u = flatness_control(vx, vy, r, z1r, dz1r, z2r, dz2r, ddz2r, i1, i2, g, P)
        _, z2, _ = flat_outputs(vx, vy, r, P)
        return [*bicycle3dof_derivative(t, (vx, vy, r), u, P), vx - z1r, z2 - z2r]

    sol = solve_ivp(rhs, (0, 10.0), [21.0, 0.3, 0.05, 0.0, 0.0], rtol=1e-10, atol=1e-10,
                    method="DOP853", t_eval=[0.0, 10.0])
    vx, vy, r = sol.y[:3, -1]
    z1r, _, z2r, dz2r, _ = ref(10.0)
    z1, z2, dz2 = flat_outputs(vx, vy, r, P)
    e0 = abs(flat_outputs(21.0, 0.3, 0.05, P)[1] - ref(0.0)[2])
    assert abs(z1 - z1r) < 1e-5  # from 1 m/s
    assert abs(z2 - z2r) < 1e-5 * e0
    assert abs(dz2 - dz2r) < 1e-4 * e0


def test_flatness_tracks_on_the_nominal_model_at_200hz():
    ref = _reference_run()
    g = FlatnessGains()
    x = np.array([21.0, 0.3, 0.05])
    i1 = i2 = 0.0
    errs = []
    for k in range(int(10.0 / TS)):
        t = k * TS
        z1r, dz1r, z2r, dz2r, ddz2r = ref(t)
        u = flatness_control(*x, z1r, dz1r, z2r, dz2r, ddz2r, i1, i2, g, P)
        z1, z2, _ = flat_outputs(*x, P)
        errs.append((z1 - z1r, z2 - z2r))
        i1 += TS * (z1 - z1r)
        i2 += TS * (z2 - z2r)
        h = TS / 4  # RK4 sub-steps with the held input
        for _ in range(4):
            k1 = bicycle3dof_derivative(t, x, u, P)
            k2 = bicycle3dof_derivative(t, x + h / 2 * k1, u, P)
            k3 = bicycle3dof_derivative(t, x + h / 2 * k2, u, P)
            k4 = bicycle3dof_derivative(t, x + h * k3, u, P)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    errs = np.abs(np.array(errs))
    # the zero-order hold leaves an O(Ts) residual (a few 1e-3 of the initial error on z2)
    assert errs[-400:, 0].max() < 1e-3 * errs[0, 0]
    assert errs[-400:, 1].max() < 5e-3 * errs[0, 1]


def _ipd_noisy(tau, noise, T=20.0, alpha=1.95, kp=1.9, kd=0.5, seed=0):
    """iPD on z'' = F(t) + alpha u with white noise on the measured z: (RMS error, RMS du)."""
    rng = np.random.default_rng(seed)
    G1 = lambda t: -3 / 0.4 * np.cos(0.4 * t) + t  # noqa: E731
    G2 = lambda t: -3 / 0.16 * np.sin(0.4 * t) + t * t / 2  # noqa: E731
    est = RecursiveFEstimator(2, TS, tau, alpha)
    z = dz = 0.0
    u_prev, es, us = None, [], []
    for k in range(int(T / TS)):
        t = k * TS
        zm = z + noise * rng.normal()
        f = est.update(zm, u_prev)
        u = ipd_control(0.0 if f is None else f, 0.0, zm, dz, alpha, kp, kd)
        es.append(z)
        us.append(u)
        t1 = t + TS
        z = z + dz * TS + (G2(t1) - G2(t) - G1(t) * TS) + 0.5 * alpha * TS * TS * u
        dz = dz + G1(t1) - G1(t) + alpha * TS * u
        u_prev = u
    es, us = np.array(es[len(es) // 3:]), np.array(us[len(us) // 3:])
    return float(np.sqrt(np.mean(es**2))), float(np.sqrt(np.mean(np.diff(us) ** 2)))


def test_window_trade_off_lag_against_noise():
    # lag: noise-free tracking error grows about linearly with tau (dF/dt tau / (2 Kp))
    taus = (0.025, 0.05, 0.1, 0.25)
    lag = [_ipd_noisy(t, 0.0)[0] for t in taus]
    assert all(a < b for a, b in zip(lag, lag[1:]))
    assert lag[-1] / lag[0] == pytest.approx(10.0, rel=0.3)
    # noise: with 1 cm of white noise on z the input chatter falls steeply with tau (at least as
    # fast as the estimator's noise gain, 2.7e3 -> 534 from N = 5 to N = 20 ... )
    chatter = [_ipd_noisy(t, 0.01)[1] for t in taus]
    assert all(a > b for a, b in zip(chatter, chatter[1:]))
    from components.control.estimator_math import noise_gain
    assert chatter[0] / chatter[2] > 0.8 * noise_gain(0.025, TS, 2) / noise_gain(0.1, TS, 2)


# ----------------------------------------------------------------------------- compiled kernels against numpy

def _systems(rng, n):
    for k in range(n):
        a = rng.standard_normal(4) * 10.0 ** rng.integers(-4, 5, 4)
        if k % 3 == 0:
            a[0] = 1.0                   # the flatness Delta [[1, bx], [cX, ..]]
        if k % 7 == 0:
            a[2] = -a[0]                 # a pivot tie: no row swap (first maximum)
        b = rng.standard_normal(2) * 10.0 ** rng.integers(-4, 5, 2)
        yield [float(v) for v in a], [float(v) for v in b]


def test_solve2_is_np_linalg_solve_bit_for_bit():
    from components.control.controllers_math import solve2, solve2_exact
    rng = np.random.default_rng(8)
    for a, b in _systems(rng, 5000):
        want = np.linalg.solve(np.array(a).reshape(2, 2), np.array(b))
        assert solve2(*a, *b) == (float(want[0]), float(want[1]))
    # what the kernel hands back to numpy: the same error, the same NaN
    with pytest.raises(np.linalg.LinAlgError):
        solve2(1.0, 2.0, 2.0, 4.0, 1.0, 1.0)
    with pytest.raises(np.linalg.LinAlgError):
        solve2(0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
    x = solve2(float("nan"), 1.0, 2.0, 3.0, 1.0, 1.0)
    want = np.linalg.solve(np.array([[np.nan, 1.0], [2.0, 3.0]]), np.array([1.0, 1.0]))
    assert np.array_equal(np.array(x), want, equal_nan=True)
    assert isinstance(solve2_exact(), bool)


