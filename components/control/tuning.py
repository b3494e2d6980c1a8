"""Offline design of the PID baselines (no per-step law needs this): the linear lateral bicycle,
its discrete closed loop under the PID, pole placement, robust stability checks, and the retuned
gains the PID controller's params default to.  ``scipy.signal`` loads only to discretise the
bicycle (:func:`lateral_pid_spectral_radius`)."""

from __future__ import annotations

import numpy as np

from .controllers_math import RAD_PER_DEG, BicycleParams

__all__ = ["lateral_bicycle_ss", "lateral_pid_spectral_radius", "p_only_lateral_is_unstable",
           "pole_placement_pid", "pid_stable_on_bicycle", "pole_placement_speed_pid",
           "PID_SLOW_LATERAL", "PID_RETUNED_LATERAL", "PID_RETUNED_LONGITUDINAL"]


def lateral_bicycle_ss(v: float, p: BicycleParams = BicycleParams()):
    """Linear lateral bicycle on a straight path at speed v, input road-wheel angle in DEGREES.

    States [V_y, r, e_psi, e_y]; output e_y [m].  Returns (A, B, C).
    """
    m, lf, lr, iz, cf, cr = p.m, p.lf, p.lr, p.iz, p.cf, p.cr
    a = np.array([
        [-(cf + cr) / (m * v), (lr * cr - lf * cf) / (m * v) - v, 0.0, 0.0],
        [(lr * cr - lf * cf) / (iz * v), -(lf * lf * cf + lr * lr * cr) / (iz * v), 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [1.0, 0.0, v, 0.0],
    ])
    b = np.array([[cf / m], [lf * cf / iz], [0.0], [0.0]]) * RAD_PER_DEG
    c = np.array([[0.0, 0.0, 0.0, 1.0]])
    return a, b, c


def _discrete_loop(v: float, ts: float, p: BicycleParams, delay: int):
    """ZOH discretisation of the lateral model with ``delay`` samples of input delay."""
    from scipy.signal import cont2discrete

    a, b, c = lateral_bicycle_ss(v, p)
    ad, bd, cd, _, _ = cont2discrete((a, b, c, np.zeros((1, 1))), ts, method="zoh")
    n = ad.shape[0]
    # augment with a delay chain u_{k-1}, ..., u_{k-delay}
    na = n + delay
    A = np.zeros((na, na))
    A[:n, :n] = ad
    B = np.zeros((na, 1))
    if delay == 0:
        B[:n] = bd
    else:
        A[:n, n + delay - 1:n + delay] = bd
        B[n, 0] = 1.0
        for i in range(1, delay):
            A[n + i, n + i - 1] = 1.0
    C = np.zeros((1, na))
    C[0, :n] = cd[0]
    return A, B, C


def lateral_pid_spectral_radius(v: float, kp: float, ki: float, kd: float, tf: float = 0.05,
                                ts: float = 0.005, delay: int = 1,
                                p: BicycleParams = BicycleParams()) -> float:
    """Spectral radius of the discrete closed loop: linear lateral bicycle at speed v (ZOH,
    ``delay`` samples of input delay, as the delay-1 feedback edge) under the :class:`PID` law
    u [deg] = Kp e + Ki int e + filtered Kd de with e = -e_y.  Stable iff < 1.
    """
    A, B, C = _discrete_loop(v, ts, p, delay)
    n = A.shape[0]
    N = n + 3  # plant, integral I (I_{k+1} = I_k + Ki Ts e_k), D_{k-1}, e_{k-1}
    a = tf / (tf + ts)
    g = kd / (tf + ts)
    ek = np.zeros(N)
    ek[:n] = -C[0]
    dk = np.zeros(N)  # D_k = a D_{k-1} + g (e_k - e_{k-1})
    dk[:n] = -g * C[0]
    dk[n + 1] = a
    dk[n + 2] = -g
    uk = kp * ek + dk
    uk[n] += 1.0
    M = np.zeros((N, N))
    M[:n, :n] = A
    M[:n, :] += B @ uk[None, :]
    M[n, :] = ki * ts * ek
    M[n, n] += 1.0
    M[n + 1, :] = dk
    M[n + 2, :] = ek
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def p_only_lateral_is_unstable(v: float = 20.0, gains=np.geomspace(0.01, 100.0, 41),
                               ts: float = 0.005, p: BicycleParams = BicycleParams()) -> bool:
    """True when the P-only loop u = -K e_y is unstable for every K in ``gains``: then the
    Ziegler-Nichols oscillation method has no critical gain to start from (the plant phase from
    steering to e_y lies below -180 degrees at low frequency: double integrator + tire lag)."""
    return all(lateral_pid_spectral_radius(v, k, 0.0, 0.0, ts=ts, p=p) > 1.0 for k in gains)


def pole_placement_pid(b: float, wn: float, zeta: float, p_int: float) -> dict[str, float]:
    """PID gains for e'' = -b u (u = Kp e + Ki int e + Kd de): closed loop
    (s^2 + 2 zeta wn s + wn^2)(s + p_int) = s^3 + b Kd s^2 + b Kp s + b Ki."""
    a2 = 2.0 * zeta * wn + p_int
    a1 = wn * wn + 2.0 * zeta * wn * p_int
    a0 = wn * wn * p_int
    return {"kp": a1 / b, "ki": a0 / b, "kd": a2 / b}


#: First retune of the lateral PID (kept for reference): wn = 1.4 rad/s (the MFC's), zeta = 0.7,
#: integral pole -0.3 rad/s: Kp 2.34, Ki 0.54, Kd 2.07.  Stable, but on the test track it lets
#: e_y reach about 2 m: the path curvature is a lateral-acceleration disturbance V^2 kappa of up to
#: 5 m/s^2 that only the feedback can fight, e ~ V^2 kappa / (b Kp).
PID_SLOW_LATERAL = {k: round(v, 3) for k, v in pole_placement_pid(
    1.0e5 / 1600.0 * RAD_PER_DEG, 1.4, 0.7, 0.3).items()}


def pid_stable_on_bicycle(kp: float, ki: float, kd: float, tf: float = 0.02,
                          speeds=(10.0, 15.0, 20.0, 25.0, 30.0),
                          stiffness_scale=(0.7, 1.0, 1.3), ts: float = 0.005) -> bool:
    """The lateral PID is stable on the linear bicycle at every speed and axle cornering
    stiffness (x 0.7, 1, 1.3 of 1e5 N/rad) given, with the loop's 1-tick delay."""
    for c in stiffness_scale:
        p = BicycleParams(cf=1.0e5 * c, cr=1.0e5 * c)
        for v in speeds:
            if lateral_pid_spectral_radius(v, kp, ki, kd, tf=tf, ts=ts, p=p) >= 1.0:
                return False
    return True


#: Retuned baseline lateral PID [deg/m, deg/(m.s), deg.s/m] (e = -e_y, steer in degrees,
#: filtered derivative tf = 20 ms).  Ziegler-Nichols' oscillation method has no critical gain on
#: this plant (P-only on e_y is unstable at every gain, see :func:`p_only_lateral_is_unstable`),
#: so the gains come from pole placement on the double-integrator approximation near 20 m/s,
#: b = C_f / m = 1.09 m/s^2 per degree, (s^2 + 2 zeta wn s + wn^2)(s + p_i), wn = 5 rad/s,
#: zeta = 2, p_i = 0.5 rad/s: Kp = 32.09, Ki = 11.46, Kd = 18.79.  Why these: the real poles
#: -1.34 and -18.7 rad/s put the dominant closed-loop pole at the MFC's natural frequency
#: (1.38 rad/s; the fast one is the derivative action), so the baseline is asked for the MFC's
#: bandwidth; and it is the lowest-gain zeta = 2 design that stays stable on the linear bicycle
#: (:func:`pid_stable_on_bicycle`: 10-30 m/s, cornering stiffness +-30 %, 1-tick delay; wn = 4
#: is not: at 30 m/s the yaw mode needs the derivative gain).  Higher gains are stable too and
#: track better on a noise-free plant (docs/results.md), at the price of steering on position
#: noise (Kp = 32 deg/m already turns 1 cm into 0.32 deg).  A baseline, not a straw man: e_y
#: about 12 cm on the 0.51 g drive, against 2 m for the slow retune above.
PID_RETUNED_LATERAL = {k: round(v, 3) for k, v in pole_placement_pid(
    1.0e5 / 1600.0 * RAD_PER_DEG, 5.0, 2.0, 0.5).items()}


def pole_placement_speed_pid(b: float, wn: float, zeta: float, kd: float) -> dict[str, float]:
    """Speed PID for V' = b u (+ disturbance), u = Kp e + Ki int e + Kd de: closed loop
    (1 + b Kd) s^2 + b Kp s + b Ki = (1 + b Kd)(s^2 + 2 zeta wn s + wn^2)."""
    c = 1.0 + b * kd
    return {"kp": c * 2.0 * zeta * wn / b, "ki": c * wn * wn / b, "kd": kd}


#: Retuned longitudinal PID [kN.m per m/s ...].  The paper's speed gains (Kp 1.51, Ki 0.75,
#: Kd 0.52) are stable (poles -0.75 +- 0.42j rad/s) but slow: without feed-forward they lag the
#: recorded drive by 4.8 km/h through its 2-4 m/s^2 accelerations.  Retuned by pole placement on
#: V' = b u, b = 2.03 m/s^2 per kN.m (1 / (m R) with the wheels' inertia): double pole at
#: wn = 6 rad/s, zeta = 1, Kd = 0.1 (derivative filter 20 ms): Kp = 7.11, Ki = 21.33, Kd = 0.1;
#: about 1.1 km/h of peak error (the paper's PID: 0.93 %, about 1 km/h).
PID_RETUNED_LONGITUDINAL = {k: round(v, 3) for k, v in pole_placement_speed_pid(
    2.03, 6.0, 1.0, 0.1).items()}
