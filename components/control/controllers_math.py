"""Control laws (pure math, no runtime): iP / iPD model-free control, PID, flatness-based control.

Units inside the model-free and PID controllers (chosen so that the paper's numbers stay
meaningful, see ``shared/reference/control-notes.md``):

- longitudinal input u1: wheel torque in kN.m (plant gain dV_x/dT about 1/(m R) = 2.1 per kN.m);
- lateral input u2: road-wheel steering angle in degrees (instantaneous gain of the lateral
  acceleration about C_f / m = 1.1 m/s^2 per degree);
- outputs z1 = V_x [m/s], z2 = e_y [m] (lateral deviation in the path frame, desired value 0).

The messages carry SI units (torque [N.m], road-wheel angle [rad]); convert at the output with
:func:`to_command_units`.  The flatness controller works in SI throughout (it is model based).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import atan2, cos, sin
from typing import NamedTuple

import numpy as np
from ..jit import fma as _fma_intrinsic
from ..jit import njit

# ----------------------------------------------------------------------------- units

NM_PER_KNM = 1000.0  # [N.m / kN.m]
RAD_PER_DEG = math.pi / 180.0
DEG_PER_RAD = 180.0 / math.pi


def to_command_units(torque_knm: float, steer_deg: float) -> tuple[float, float]:
    """(kN.m, deg) controller units -> (N.m, rad) message units."""
    return torque_knm * NM_PER_KNM, steer_deg * RAD_PER_DEG


def from_command_units(torque_nm: float, steer_rad: float) -> tuple[float, float]:
    """(N.m, rad) message units -> (kN.m, deg) controller units."""
    return torque_nm / NM_PER_KNM, steer_rad * DEG_PER_RAD


def saturate(u: float, lo: float, hi: float) -> float:
    return lo if u < lo else hi if u > hi else u


_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + _PI) % _TWO_PI - _PI


# ----------------------------------------------------------------------------- paper gains

#: Model-free control, Table "Model-Free Control parameters" (units: kN.m and degrees, see above).
MFC_LONGITUDINAL = {"alpha": 1.5, "kp": 2.0}
MFC_LATERAL = {"alpha": 1.95, "kp": 1.9, "kd": 0.5}
#: PID of the paper's appendix (tuned near 20 m/s by the oscillation method).
PID_PAPER_LONGITUDINAL = {"kp": 1.51, "ki": 0.75, "kd": 0.52}
#: Unstable on any double-integrator-like lateral model with gain b < Ki / (Kp Kd) = 134 per unit.
PID_PAPER_LATERAL = {"kp": 0.95, "ki": 46.0, "kd": 0.36}


# ----------------------------------------------------------------------------- iP / iPD

def ip_control(f_est: float, dz_d: float, e: float, alpha: float, kp: float) -> float:
    """Intelligent proportional (nu = 1), eq. 'ip' of the paper: u = -(F - dz_d + Kp e) / alpha.

    With dz = F + alpha u this gives de = -Kp e + (F - F_est).
    """
    return -(f_est - dz_d + kp * e) / alpha


def ipd_control(f_est: float, ddz_d: float, e: float, de: float, alpha: float, kp: float,
                kd: float) -> float:
    """Intelligent PD (nu = 2), eq. 'iPD_c': u = -(F - ddz_d + Kp e + Kd de) / alpha.

    With ddz = F + alpha u this gives dde + Kd de + Kp e = F - F_est.
    """
    return -(f_est - ddz_d + kp * e + kd * de) / alpha


# ----------------------------------------------------------------------------- PID

class PID:
    """Discrete PID: u = Kp e + Ki int e + Kd s / (Tf s + 1) e, output saturated to [u_min, u_max].

    - derivative: first-order filtered (time constant ``tf`` [s]), backward Euler
      D_k = (Tf D_{k-1} + Kd (e_k - e_{k-1})) / (Tf + Ts); no kick at the first step; if ``de`` is
      given to :meth:`step` (a measured error rate), it is filtered instead of the difference;
    - integral: forward Euler, with anti-windup ``"clamp"`` (conditional integration: stop
      integrating while saturated and the error pushes further into saturation), ``"backcalc"``
      (I += Ts (Ki e + (u_sat - u) / Tt), Tt = ``tt`` or sqrt(Ti Td), Ti = Kp / Ki, Td = Kd / Kp)
      or ``"none"``.
    """

    def __init__(self, kp: float, ki: float, kd: float, ts: float, tf: float = 0.05,
                 u_min: float = -math.inf, u_max: float = math.inf,
                 antiwindup: str = "clamp", tt: float | None = None):
        if antiwindup not in ("clamp", "backcalc", "none"):
            raise ValueError(f"antiwindup must be clamp, backcalc or none, got {antiwindup!r}")
        if u_min > u_max:
            raise ValueError("u_min > u_max")
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.ts, self.tf = float(ts), float(tf)
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.antiwindup = antiwindup
        if tt is None:
            if self.ki != 0.0 and self.kp != 0.0:
                ti = self.kp / self.ki
                td = self.kd / self.kp
                tt = math.sqrt(ti * td) if td > 0.0 else 0.5 * ti
            else:
                tt = 1.0
        self.tt = float(tt)
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0  # Ki int e (in output units)
        self.deriv = 0.0
        self._e_prev: float | None = None
        self.u_unsat = 0.0

    def step(self, e: float, de: float | None = None) -> float:
        ts, tf = self.ts, self.tf
        if de is not None:
            self.deriv = (tf * self.deriv + ts * self.kd * de) / (tf + ts)
        elif self._e_prev is not None:
            self.deriv = (tf * self.deriv + self.kd * (e - self._e_prev)) / (tf + ts)
        self._e_prev = e
        u = self.kp * e + self.integral + self.deriv
        lo, hi = self.u_min, self.u_max
        u_sat = lo if u < lo else hi if u > hi else u   # saturate(u, lo, hi)
        self.u_unsat = u
        # integral update for the next step
        di = ts * self.ki * e
        aw = self.antiwindup
        if aw == "clamp":
            if (u > hi and di > 0.0) or (u < lo and di < 0.0):
                di = 0.0
        elif aw == "backcalc":
            di += ts * (u_sat - u) / self.tt
        self.integral += di
        return u_sat


# ----------------------------------------------------------------------------- path errors

class PathErrors(NamedTuple):
    """Errors of the vehicle against the desired point (see :func:`path_errors`)."""

    e_y: float  # [m] lateral deviation in the path frame, positive left of the path
    de_y: float  # [m/s] its time derivative (kinematic, from measured velocities)
    e_long: float  # [m] along-path deviation (ahead positive)
    e_psi: float  # [rad] yaw - psi_d (psi_d is the course of the reference)
    e_course: float  # [rad] course - psi_d


_new_errors = tuple.__new__


def lateral_error(x: float, y: float, x_d: float, y_d: float, psi_d: float) -> float:
    """e_y = -sin(psi_d) (X - X_d) + cos(psi_d) (Y - Y_d) [m] (control-notes, "Reference
    trajectory"): the estimator's z2 and the controllers' e_y are this one number."""
    return _lateral(sin(psi_d), cos(psi_d), x - x_d, y - y_d)


def _lateral(s: float, c: float, dx: float, dy: float) -> float:
    """e_y from sin(psi_d), cos(psi_d) and the offsets X - X_d, Y - Y_d (:func:`lateral_error`)."""
    return -s * dx + c * dy


def path_errors(x: float, y: float, yaw: float, vx: float, vy: float,
                x_d: float, y_d: float, psi_d: float, dpsi_d: float) -> PathErrors:
    """Errors of the vehicle (X, Y, yaw, body velocities vx, vy) against the desired point.

    e_y: :func:`lateral_error`.  de_y = -sin(psi_d) Xdot + cos(psi_d) Ydot - dpsi_d e_long: the
    desired point moves along psi_d, so its own velocity drops out; Xdot, Ydot from body
    velocities rotated by the yaw.  Angles wrapped to [-pi, pi) as :func:`wrap_angle` does.
    """
    s, c = sin(psi_d), cos(psi_d)
    dx, dy = x - x_d, y - y_d
    e_long = c * dx + s * dy
    cy, sy = cos(yaw), sin(yaw)
    course = yaw + atan2(vy, vx) if (vx != 0.0 or vy != 0.0) else yaw   # yaw + beta
    return _new_errors(PathErrors, (
        _lateral(s, c, dx, dy),
        -s * (vx * cy - vy * sy) + c * (vx * sy + vy * cy) - dpsi_d * e_long,
        e_long,
        (yaw - psi_d + _PI) % _TWO_PI - _PI,
        (course - psi_d + _PI) % _TWO_PI - _PI))


def errors_of(state, ref) -> PathErrors:
    """:func:`path_errors` of a ``VehicleState``-like state (x, y, yaw, vx, vy) against a
    ``Reference``-like desired point (x, y, psi, dpsi)."""
    return path_errors(state.x, state.y, state.yaw, state.vx, state.vy,
                       ref.x, ref.y, ref.psi, ref.dpsi)


# ----------------------------------------------------------------------------- command limits

class CommandLimiter:
    """Range, then rate limits of a (torque [kN.m], steer [deg]) command, from the previous one.

    The first command is only range limited; a rate of ``None`` is no rate limit.  With the
    plant's own limits equal, the command is what the plant applies, so the F estimator, which
    reads the command, sees the applied input."""

    def __init__(self, torque_min: float, torque_max: float, steer_max: float,
                 torque_step: float | None, steer_step: float | None):
        self.bounds = (torque_min, torque_max, -steer_max, steer_max)
        self.torque_step, self.steer_step = torque_step, steer_step
        self.reset()

    def reset(self) -> None:
        self.prev: tuple[float, float] | None = None

    def limit(self, u1: float, u2: float) -> tuple[float, float]:
        t_lo, t_hi, s_lo, s_hi = self.bounds
        t = t_lo if u1 < t_lo else t_hi if u1 > t_hi else u1        # saturate, written out: per step
        s = s_lo if u2 < s_lo else s_hi if u2 > s_hi else u2
        prev = self.prev
        if prev is not None:
            if self.torque_step is not None:
                lo, hi = prev[0] - self.torque_step, prev[0] + self.torque_step
                t = lo if t < lo else hi if t > hi else t
            if self.steer_step is not None:
                lo, hi = prev[1] - self.steer_step, prev[1] + self.steer_step
                s = lo if s < lo else hi if s > hi else s
        self.prev = (t, s)
        return t, s


# ----------------------------------------------------------------------------- flatness

@dataclass(frozen=True)
class BicycleParams:
    """Nominal 3-DoF bicycle with linear tires (Peugeot 406-like).

    Sourced: wheelbase 2.70 m.  Assumed (control-notes): instrumented mass 1600 kg, Lf 1.10 m,
    Lr 1.60 m, Iz 2900 kg.m^2, axle cornering stiffness 1e5 N/rad, wheel radius 0.30 m.
    """

    m: float = 1600.0  # [kg]
    lf: float = 1.10  # [m]
    lr: float = 1.60  # [m]
    iz: float = 2900.0  # [kg.m^2]
    cf: float = 1.0e5  # [N/rad] front axle
    cr: float = 1.0e5  # [N/rad] rear axle
    r_wheel: float = 0.30  # [m]

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr

    @property
    def a(self) -> float:
        """A = L C_r [N/rad . m]."""
        return self.wheelbase * self.cr


def bicycle3dof_derivative(t: float, state, u, p: BicycleParams = BicycleParams()) -> np.ndarray:
    """d/dt [V_x, V_y, r] of the nominal bicycle (appendix; control-notes "Flatness").

    state = (V_x [m/s], V_y [m/s], r [rad/s]); u = (T [N.m] total wheel torque, delta [rad]).
    F_yf = C_f (delta - (V_y + L_f r) / V_x), F_yr = C_r (L_r r - V_y) / V_x;
    m (dV_x - r V_y) = T / R - F_yf delta  (the full F_yf delta term, C_f delta^2 included);
    m (dV_y + r V_x) = F_yf + F_yr;  I_z dr = L_f F_yf - L_r F_yr.
    """
    vx, vy, r = state
    torque, delta = u
    fyf = p.cf * (delta - (vy + p.lf * r) / vx)
    fyr = p.cr * (p.lr * r - vy) / vx
    dvx = r * vy + (torque / p.r_wheel - fyf * delta) / p.m
    dvy = -r * vx + (fyf + fyr) / p.m
    dr = (p.lf * fyf - p.lr * fyr) / p.iz
    return np.array([dvx, dvy, dr])


def flat_outputs(vx: float, vy: float, r: float, p: BicycleParams = BicycleParams()):
    """(z1, z2, dz2): z1 = V_x, z2 = m L_f V_y - I_z r, dz2 = A (L_r r - V_y) / V_x - m L_f V_x r.

    dz2 is exact on the model (the front axle force cancels), so it needs no differentiation.
    """
    z2 = p.m * p.lf * vy - p.iz * r
    dz2 = p.a * (p.lr * r - vy) / vx - p.m * p.lf * vx * r
    return vx, z2, dz2


def _phi_delta_scalars(vx: float, vy: float, r: float, m: float, lf: float, lr: float, iz: float,
                       cf: float, cr: float, a: float):
    """(phi0, phi1, d00, d01, d10, d11) of :func:`flatness_phi_delta` as floats (same operations)."""
    fyr = cr * (lr * r - vy) / vx
    fx = r * vy
    bx = (cf / m) * (vy + lf * r) / vx
    fy = -r * vx + (-cf * (vy + lf * r) / vx + fyr) / m
    fr = (-lf * cf * (vy + lf * r) / vx - lr * fyr) / iz
    c_x = -m * lf * r - a * (lr * r - vy) / vx**2
    c_y = -a / vx
    c_r = a * lr / vx - m * lf * vx
    return (fx, c_x * fx + c_y * fy + c_r * fr,
            1.0, bx, c_x, c_x * bx + c_y * cf / m + c_r * lf * cf / iz)


def flatness_phi_delta(vx: float, vy: float, r: float, p: BicycleParams = BicycleParams()):
    """Phi (2,) and Delta (2, 2) with [dz1; ddz2] = Phi + Delta [xi; delta], exact on the model.

    xi = T / (m R) - (C_f / m) delta^2 is the longitudinal input with the C_f delta^2 term folded
    in, so nothing is dropped; the notes' Delta in (T, delta) after dropping C_f delta^2 is this
    one with its first column divided by m R (checked symbolically in the tests).

    With fx = r V_y, bx = (C_f / m)(V_y + L_f r) / V_x (dV_x = fx + xi + bx delta),
    dV_y = fy + (C_f / m) delta, dr = fr + (L_f C_f / I_z) delta and
    ddz2 = cX dV_x + cY dV_y + cR dr with cX = -m L_f r - A (L_r r - V_y) / V_x^2,
    cY = -A / V_x, cR = A L_r / V_x - m L_f V_x:
        Phi = [fx, cX fx + cY fy + cR fr]
        Delta = [[1, bx], [cX, cX bx + cY C_f / m + cR L_f C_f / I_z]]
    """
    phi0, phi1, d00, d01, d10, d11 = _phi_delta_scalars(vx, vy, r, p.m, p.lf, p.lr, p.iz, p.cf,
                                                        p.cr, p.a)
    return np.array([phi0, phi1]), np.array([[d00, d01], [d10, d11]])


# A 2x2 np.linalg.solve costs microseconds of NumPy overhead.  Its LAPACK (OpenBLAS dgesv:
# getf2 + two trsv) does, for [[a00, a01], [a10, a11]] x = b: swap the rows when
# |a10| > |a00|; l = a10 * (1 / a00); u11 = a11 - l a01; y1 = b1 - l b0 and
# x0 = (b0 - a01 x1) / a00 with the product fused into the difference (axpy kernels: an FMA on
# AVX2 / AVX-512 cores), x1 = y1 / u11.  _solve2_kernel does exactly that; whether it matches the
# local np.linalg.solve bit for bit is checked once on random systems (solve2_exact), and
# the kernel hands anything unusual (a pivot below the smallest normal, a singular or
# non-finite system) back to np.linalg.solve, which then raises or returns as before.

_SFMIN = 2.2250738585072014e-308  # smallest normal double (LAPACK's sfmin)


@njit("UniTuple(float64, 2)(float64, float64, float64, float64, float64, float64)", cache=True)
def _solve2_kernel(a00, a01, a10, a11, b0, b1):
    if abs(a10) > abs(a00):
        a00, a01, a10, a11 = a10, a11, a00, a01
        b0, b1 = b1, b0
    if not abs(a00) >= _SFMIN:
        return np.nan, np.nan
    l10 = a10 * (1.0 / a00)
    u11 = a11 - l10 * a01
    if u11 == 0.0:
        return np.nan, np.nan
    x1 = _fma_intrinsic(-l10, b0, b1) / u11
    x0 = _fma_intrinsic(-a01, x1, b0) / a00
    return x0, x1


def _probe_solve2() -> bool:
    rng = np.random.default_rng(20261212)
    for k in range(400):
        a = rng.standard_normal(4) * 10.0 ** rng.integers(-3, 4, 4)
        if k % 4 == 0:
            a[0] = 1.0     # the flatness Delta: [[1, bx], [cX, ..]], both pivot branches
        b = rng.standard_normal(2) * 10.0 ** rng.integers(-3, 4, 2)
        want = np.linalg.solve(a.reshape(2, 2), b)
        got = _solve2_kernel(*a.tolist(), *b.tolist())
        if (float(want[0]), float(want[1])) != got:
            return False
    return True


_SOLVE2_EXACT: list[bool] = []


def solve2_exact() -> bool:
    """True when :func:`solve2` reproduces the local np.linalg.solve on 2x2 systems (else it
    calls it); probed once, on the first solve."""
    if not _SOLVE2_EXACT:
        _SOLVE2_EXACT.append(_probe_solve2())
    return _SOLVE2_EXACT[0]


def solve2(a00: float, a01: float, a10: float, a11: float, b0: float, b1: float) -> tuple[float, float]:
    """x of [[a00, a01], [a10, a11]] x = [b0, b1]: the floats np.linalg.solve gives, faster."""
    if _SOLVE2_EXACT[0] if _SOLVE2_EXACT else solve2_exact():
        x0, x1 = _solve2_kernel(a00, a01, a10, a11, b0, b1)
        if x0 - x0 == 0.0 and x1 - x1 == 0.0:   # both finite
            return x0, x1
    x = np.linalg.solve(np.array([[a00, a01], [a10, a11]]), np.array([b0, b1]))
    return float(x[0]), float(x[1])


def flatness_det(vx: float, p: BicycleParams = BicycleParams()) -> float:
    """det Delta = C_f / (m I_z V_x) (A m L_f L_r - A I_z - m^2 L_f^2 V_x^2); independent of V_y, r."""
    return p.cf / (p.m * p.iz * vx) * (
        p.a * p.m * p.lf * p.lr - p.a * p.iz - (p.m * p.lf * vx) ** 2)


def flatness_singular_speed(p: BicycleParams = BicycleParams()) -> float | None:
    """Speed [m/s] where det Delta vanishes: V_x^2 = A (m L_f L_r - I_z) / (m^2 L_f^2).

    None when I_z >= m L_f L_r (no singular speed: the default parameters, 2900 > 2816 kg.m^2).
    """
    num = p.a * (p.m * p.lf * p.lr - p.iz)
    if num <= 0.0:
        return None
    return math.sqrt(num) / (p.m * p.lf)


@dataclass(frozen=True)
class FlatnessGains:
    """Error dynamics (paper eq. 'lin_contro', notes' signs with e = z - z_ref).

    z1: s^2 + k11 s + k12, default double pole at -2 rad/s (k11 = 4, k12 = 4).
    z2: s^3 + k21 s^2 + k22 s + k23, default triple pole at -4 rad/s (12, 48, 64).
    """

    k11: float = 4.0
    k12: float = 4.0
    k21: float = 12.0
    k22: float = 48.0
    k23: float = 64.0

    @staticmethod
    def from_poles(p1: float = 2.0, p2: float = 4.0) -> "FlatnessGains":
        """Double pole at -p1 (longitudinal), triple pole at -p2 (lateral)."""
        return FlatnessGains(2 * p1, p1 * p1, 3 * p2, 3 * p2 * p2, p2**3)


def flatness_constants(gains: FlatnessGains = FlatnessGains(), p: BicycleParams = BicycleParams()) -> tuple:
    """The constants :func:`flatness_law` reads, computed once (a controller's setup)."""
    return (p.m, p.lf, p.lr, p.iz, p.cf, p.cr, p.a, p.m * p.lf, p.m * p.r_wheel,
            gains.k11, gains.k12, gains.k21, gains.k22, gains.k23)


def flatness_law(k: tuple, vx: float, vy: float, r: float,
                 z1_ref: float, dz1_ref: float, z2_ref: float, dz2_ref: float, ddz2_ref: float,
                 int_e1: float, int_e2: float) -> tuple[float, float, float]:
    """:func:`flatness_control` with the constants of :func:`flatness_constants`:
    (T [N.m], delta [rad], z2 of :func:`flat_outputs`)."""
    m, lf, lr, iz, cf, cr, a, mlf, mrw, k11, k12, k21, k22, k23 = k
    # flat_outputs
    z2 = mlf * vy - iz * r
    dz2 = a * (lr * r - vy) / vx - mlf * vx * r
    e1 = vx - z1_ref
    e2 = z2 - z2_ref
    v1 = dz1_ref - k11 * e1 - k12 * int_e1
    v2 = ddz2_ref - k21 * (dz2 - dz2_ref) - k22 * e2 - k23 * int_e2
    phi0, phi1, d00, d01, d10, d11 = _phi_delta_scalars(vx, vy, r, m, lf, lr, iz, cf, cr, a)
    xi, delta = solve2(d00, d01, d10, d11, v1 - phi0, v2 - phi1)
    return mrw * (xi + cf * delta * delta / m), delta, z2


def flatness_position_loop(z2_ref: float, dz2_ref: float, vx: float, e_y: float, de_y: float,
                           kp: float, kd: float, mlf: float, lr: float, iz: float, a: float
                           ) -> tuple[float, float]:
    """The outer lateral-position loop of the flatness controller (not in the paper): the z2
    reference corrected so that dde_y = -kp e_y - kd de_y.  With the yaw-rate correction
    dr = -(kp e_y + kd de_y) / V_x and the steady bicycle turn's ratio
    g(V) = m L_f (L_r - m L_f V^2 / A) - I_z (V_y / r, A = L C_r):
    z2_ref + g dr and dz2_ref - g kp de_y / V_x (mlf = m L_f)."""
    g = mlf * (lr - mlf * vx * vx / a) - iz
    return z2_ref + -g * (kp * e_y + kd * de_y) / vx, dz2_ref + -g * kp * de_y / vx


def flatness_control(vx: float, vy: float, r: float,
                     z1_ref: float, dz1_ref: float,
                     z2_ref: float, dz2_ref: float, ddz2_ref: float,
                     int_e1: float, int_e2: float,
                     gains: FlatnessGains = FlatnessGains(),
                     p: BicycleParams = BicycleParams()) -> tuple[float, float]:
    """Flatness-based control (appendix eqs. 'u_B_y1...' and 'lin_contro'): returns (T [N.m], delta [rad]).

    v1 = dz1_ref - k11 e1 - k12 int e1;  v2 = ddz2_ref - k21 (dz2 - dz2_ref) - k22 e2 - k23 int e2
    (e = z - z_ref), [xi; delta] = Delta^-1 (v - Phi), T = m R (xi + C_f delta^2 / m).
    """
    torque, delta, _ = flatness_law(flatness_constants(gains, p), vx, vy, r, z1_ref, dz1_ref,
                                    z2_ref, dz2_ref, ddz2_ref, int_e1, int_e2)
    return float(torque), float(delta)
