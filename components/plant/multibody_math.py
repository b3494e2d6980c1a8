"""The CommonRoad multi-body (MB) vehicle model, compiled with numba (pure math; the level-2 plant).

Origin and license.  :func:`library_derivative` is a line-by-line transcription of
``vehiclemodels.vehicle_dynamics_mb`` and of the PAC2002 tire functions of
``vehiclemodels.utils.tire_model`` from commonroad-vehicle-models 3.0.2 (PyPI; M. Althoff,
G. Wuersching, "CommonRoad: Vehicle Models", 2020; the equations after the US DOT's multi-body
model), which is distributed under the BSD 3-Clause License:

    Copyright 2020 Technical University of Munich, Professorship of Cyber-Physical Systems.
    Redistribution and use in source and binary forms, with or without modification, are
    permitted provided that the following conditions are met: (1) redistributions of source
    code must retain the above copyright notice, this list of conditions and the following
    disclaimer; (2) redistributions in binary form must reproduce the above copyright notice,
    this list of conditions and the following disclaimer in the documentation and/or other
    materials provided with the distribution; (3) neither the name of the copyright holder nor
    the names of its contributors may be used to endorse or promote products derived from this
    software without specific prior written permission.  THIS SOFTWARE IS PROVIDED BY THE
    COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS" AND ANY EXPRESS OR IMPLIED WARRANTIES, INCLUDING,
    BUT NOT LIMITED TO, THE IMPLIED WARRANTIES OF MERCHANTABILITY AND FITNESS FOR A PARTICULAR
    PURPOSE ARE DISCLAIMED. IN NO EVENT SHALL THE COPYRIGHT HOLDER OR CONTRIBUTORS BE LIABLE FOR
    ANY DIRECT, INDIRECT, INCIDENTAL, SPECIAL, EXEMPLARY, OR CONSEQUENTIAL DAMAGES ARISING IN ANY
    WAY OUT OF THE USE OF THIS SOFTWARE, EVEN IF ADVISED OF THE POSSIBILITY OF SUCH DAMAGE.

The parameter sets themselves are read from the installed library (:func:`library_params`); only
the equations are transcribed, because the pure-Python derivative costs about 90 us a call (1.7 ms
per 5 ms tick with RK4 and 5 sub-steps), the compiled one about 1 us.  ``tests`` check the port
against the library at random states and inputs.

The model.  29 states (``STATE_NAMES``): global position, steer angle, yaw and yaw rate of the
whole car; roll, pitch, lateral and vertical motion of the sprung mass; roll, lateral and
vertical motion of the front and rear unsprung masses (axles); the four wheel spins; two
compliant-joint lateral deflections.  PAC2002 (magic formula) tires, pure slip then combined
slip, camber from roll and suspension travel.  Its inputs are the steering *rate* and a
longitudinal *acceleration*, which it turns into engine / brake torque ``m R_w a`` split by
``T_se`` / ``T_sb``; below |vx| = 0.1 m/s it switches to a kinematic single-track model.

Frames.  The model is written in SAE axes: x forward, **y right, z down**, yaw and steer positive
to the right (clockwise seen from above), roll positive with the right side down (= left side up,
as ISO 8855), pitch positive nose up; its "left" wheels are at y = -T/2, i.e. really on the left.
The checks: the left wheels' speed is ``vx + T/2 r``; a forward force on a left wheel gives a
positive (clockwise) yaw moment; the vertical accelerations are ``g - F/m``; ``p_ky1 < 0`` gives a
force towards -y for a positive slip angle.  :func:`vehicle_outputs` converts to the ISO 8855
frames of ``components.msgs.VehicleState`` (y, yaw, steer, vy, yaw rate, lateral forces, z, pitch
change sign; roll, the slip angles as "+ gives a force to the left", and the wheel labels stay).
Inside this module every state is in the model's own axes.

Quirks of the library found while porting (kept in :func:`library_derivative`, handled in
:func:`mb_derivative`, the wrapper's derivative):

* Inputs: steering rate, clipped to +-0.4 rad/s and to +-1.07 rad; acceleration, clipped to
  +-11.5 m/s^2 and to a power limit ``a_max v_switch / v`` (4.2 m/s^2 at 20 m/s for set 2).
  ``mb_derivative`` takes the steering rate unclipped (the wrapper rate-limits the *angle* to its
  own actuator limits) and the four wheel torques directly (so the drive axle is the command's,
  front, not the set's: set 2, a BMW 320i, is rear-wheel drive).
* No aerodynamic drag and no rolling resistance: added (``P_KAERO`` on the whole-car vx equation,
  acting at the sprung mass's CoG so without pitch moment; ``P_FROLL`` as a wheel torque
  ``f_roll Fz R_w`` against the spin).
* Wheel-speed sign: negative wheel spin is "forbidden" by setting the *caller's* state to 0 and
  the derivative to 0 only when the spin is already negative (inside an RK4 stage that does not
  stop the step from ending below zero); the brake torque is a constant torque, not one that
  opposes the spin.  ``mb_derivative`` uses max(omega, 0) in the slip and zeroes a negative
  derivative at omega <= 0; :func:`mb_step` projects the spins to >= 0 after every sub-step.
  Together they make a locked wheel exact Coulomb friction (held at 0 while the road torque is
  below the brake torque), which matters at low mu where braking locks the wheels.
* Low speed: the longitudinal slip is ``1 - R omega / u_w`` with the wheel's forward speed
  ``u_w`` clipped at 0 (a division by zero when a wheel's speed is <= 0 above 0.1 m/s: a slow
  tight turn) and the wheel-spin mode's eigenvalue is about ``-R^2 Kx / (Iw u_w)`` (-7000/s at
  1 m/s): stiff.  Below |vx| = 0.1 m/s the library switches to a kinematic single-track model
  for the whole-car states (vx' = the acceleration input) but keeps integrating the body and
  axles with zero tire forces: braked to a stop (a = -6 m/s^2, RK4 at 0.5 ms) it goes through
  that band into reverse (its acceleration limit only stops at v_min = -13.9 m/s) and divides
  by zero at vx = -0.1 m/s; at rest nothing holds the car sideways (a first wrapper that kept
  the branch drifted by 2 m/s of vy in 3 s at rest), and the wheels spin freely under torque.
  ``mb_derivative`` never switches: it uses the dynamic model at every speed with signed
  wheel speeds and the slip denominators floored at
  ``P_VSLIP`` (1 m/s, as level 1's slip angle): slip ratio ``(u - R omega) / max(|u|, v)``, slip
  angle ``atan(v_yw / max(|v_xw|, v))`` in the wheel frame (equal to the library's
  ``atan(N / D) - delta`` wherever D > 0), position rate ``vx cos psi - vy sin psi`` (equal to
  ``vel cos(beta + psi)`` for vx > 0).  At rest the tire forces are then viscous, a braked car
  stops and stays, and nothing drifts; :func:`substeps_for` takes more sub-steps where the wheel
  mode is fast (up to 40 per 5 ms tick at rest).  What is left: the tire's zero-slip offsets
  (``p_hx1``, ``S_vx``) make a car at rest creep by about 1 mm/s.
* Load sensitivity: the library's tire simplifies PAC2002's cornering stiffness to
  ``K_y = p_ky1 Fz`` (no saturation with load), so the axle forces do not feel the lateral load
  transfer and the car steers nearly neutrally (understeer gradient 1e-4 rad/(m/s^2) for set 2,
  level 1's is 3.0e-3): at 20 m/s its yaw-rate gain is about 1.5 times level 1's.
* No bump stops and soft roll (about 9 deg/g with set 2): the inner wheels lift near 0.9 g and
  the car rolls over near 1.1 g at mu = 1 (the tires give 1.05-1.17 g); beyond 90 deg of roll
  the equations divide by cos(roll).  The wrapper stops with an error when the roll passes 1 rad.
* Negative normal loads (a lifted wheel) enter the tire formulas with the wrong sign (and 0 gives
  0/0): ``mb_derivative`` clips them at 0, and a wheel without load has no tire force.
* ``init_mb`` is not a static equilibrium: it puts the sprung mass at z = 0 while the axles sit
  at their tire deflection (1.8 cm), so every suspension starts stretched and the car drops and
  pitches at t = 0.  :func:`initial_state` settles the sprung mass instead (``settle=False``
  gives ``init_mb``), and the outputs' z and pitch are measured from that static attitude.
* In ``formula_longitudinal`` the vertical shift ``S_vx = p_vx1 Fz`` (a force) is added
  *inside* the sine, as a phase in radians that grows with the load (-0.026 rad at 2900 N,
  -0.038 at 4300 N): the force at zero slip is -7 N / -73 N where PAC2002 (the shift outside)
  would give about +80 N / +120 N; in ``formula_lateral`` the shifts are
  ``sign(gamma) (p_hy1 + p_hy3 |gamma|)``, so the lateral force jumps by about 2 x 0.037 Fz when
  the camber crosses zero.  Both are kept (they are the model).

Units SI (m, s, kg, N, N.m, rad).  Named indices: ``X_...`` states, ``P_...`` params.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from ..jit import njit

from .vehicle_math import actuator_limit  # the actuator's range and rate limit: level 1's, shared

__all__ = [
    "library_params", "params_array", "initial_state", "static_attitude", "library_derivative", "mb_derivative",
    "mb_step", "vehicle_outputs", "outputs_of", "wheel_stiffness_rate", "NX", "NX_MODEL",
    "STATE_NAMES", "PARAM_NAMES", "G",
]

G = 9.81  # [m/s^2] gravity (the library's constant)

# ---------------------------------------------------------------------------------------------
# State vector (the library's order; its comments number them x1..x29)
# ---------------------------------------------------------------------------------------------
STATE_NAMES = (
    "sx", "sy", "delta", "vx", "psi", "r",                 # whole car: position, steer, speed, yaw
    "phi", "phi_rate", "theta", "theta_rate", "vy", "z", "vz",   # sprung mass
    "phi_f", "phi_f_rate", "vy_f", "z_f", "vz_f",           # unsprung mass front
    "phi_r", "phi_r_rate", "vy_r", "z_r", "vz_r",           # unsprung mass rear
    "omega_lf", "omega_rf", "omega_lr", "omega_rr",         # wheel spins
    "dy_f", "dy_r",                                         # compliant joint deflections
)
(X_SX, X_SY, X_DELTA, X_VX, X_PSI, X_R, X_PHI, X_PHID, X_THETA, X_THETAD, X_VY, X_Z, X_VZ,
 X_PHIF, X_PHIFD, X_VYF, X_ZF, X_VZF, X_PHIR, X_PHIRD, X_VYR, X_ZR, X_VZR,
 X_WLF, X_WRF, X_WLR, X_WRR, X_DYF, X_DYR) = range(29)
NX_MODEL = 29
X_TORQUE = 29   # [N.m] applied total wheel torque (the wrapper's actuator state)
NX = 30         # the wrapper's state: the model's 29 + the applied torque

# ---------------------------------------------------------------------------------------------
# Parameters: the library's fields (vehicle, steering, longitudinal, tire), then the wrapper's
# ---------------------------------------------------------------------------------------------
_VEHICLE_FIELDS = ("m", "m_s", "m_uf", "m_ur", "a", "b", "I_Phi_s", "I_y_s", "I_z", "I_xz_s",
                   "K_sf", "K_sdf", "K_sr", "K_sdr", "T_f", "T_r", "K_ras", "K_tsf", "K_tsr",
                   "K_rad", "K_zt", "h_cg", "h_raf", "h_rar", "h_s", "I_uf", "I_ur", "I_y_w",
                   "K_lt", "R_w", "T_sb", "T_se", "D_f", "D_r", "E_f", "E_r")
_STEERING_FIELDS = ("min", "max", "v_min", "v_max")
_LONGITUDINAL_FIELDS = ("v_min", "v_max", "v_switch", "a_max")
_TIRE_FIELDS = ("p_cx1", "p_dx1", "p_dx3", "p_ex1", "p_kx1", "p_hx1", "p_vx1", "r_bx1", "r_bx2",
                "r_cx1", "r_ex1", "r_hx1", "p_cy1", "p_dy1", "p_dy3", "p_ey1", "p_ky1", "p_hy1",
                "p_hy3", "p_vy1", "p_vy3", "r_by1", "r_by2", "r_by3", "r_cy1", "r_ey1", "r_hy1",
                "r_vy1", "r_vy3", "r_vy4", "r_vy5", "r_vy6")
_WRAPPER_FIELDS = (
    "k_aero",        # [kg/m] 1/2 rho cd A: drag force k_aero vx |vx|
    "f_roll",        # [-] rolling-resistance coefficient
    "drive_front",   # [-] share of a drive torque on the front axle
    "brake_front",   # [-] share of a brake torque on the front axle
    "v_slip",        # [m/s] floor of the slip denominators
    "mu",            # [-] road friction (already folded into p_dx1, p_dy1; kept for the outputs)
    "delta_max", "delta_rate_max", "torque_max", "torque_min", "torque_rate_max",   # actuators
)
PARAM_NAMES = (_VEHICLE_FIELDS + tuple("steer_" + f for f in _STEERING_FIELDS)
               + tuple("long_" + f for f in _LONGITUDINAL_FIELDS) + _TIRE_FIELDS + _WRAPPER_FIELDS)
(P_M, P_MS, P_MUF, P_MUR, P_A, P_B, P_IPHIS, P_IYS, P_IZ, P_IXZS,
 P_KSF, P_KSDF, P_KSR, P_KSDR, P_TF, P_TR, P_KRAS, P_KTSF, P_KTSR,
 P_KRAD, P_KZT, P_HCG, P_HRAF, P_HRAR, P_HS, P_IUF, P_IUR, P_IYW,
 P_KLT, P_RW, P_TSB, P_TSE, P_DF, P_DR, P_EF, P_ER,
 P_SMIN, P_SMAX, P_SVMIN, P_SVMAX,
 P_LVMIN, P_LVMAX, P_LVSW, P_LAMAX,
 T_PCX1, T_PDX1, T_PDX3, T_PEX1, T_PKX1, T_PHX1, T_PVX1, T_RBX1, T_RBX2,
 T_RCX1, T_REX1, T_RHX1, T_PCY1, T_PDY1, T_PDY3, T_PEY1, T_PKY1, T_PHY1,
 T_PHY3, T_PVY1, T_PVY3, T_RBY1, T_RBY2, T_RBY3, T_RCY1, T_REY1, T_RHY1,
 T_RVY1, T_RVY3, T_RVY4, T_RVY5, T_RVY6,
 P_KAERO, P_FROLL, P_DRIVE_F, P_BRAKE_F, P_VSLIP, P_MU,
 P_DMAX, P_DRATE, P_TMAX, P_TMIN, P_TRATE) = range(len(PARAM_NAMES))
NP = len(PARAM_NAMES)
assert NP == P_TRATE + 1

# masses and inertias scale with the mass override; so do the rates they sit on (see params_array)
_SCALE_WITH_MASS = ("m", "m_s", "m_uf", "m_ur", "I_Phi_s", "I_y_s", "I_z", "I_xz_s", "I_uf",
                    "I_ur", "K_sf", "K_sdf", "K_sr", "K_sdr", "K_ras", "K_tsf", "K_tsr", "K_rad",
                    "K_zt")


@functools.lru_cache(maxsize=None)
def library_params(vehicle_set: int = 2):
    """The library's parameter object (``vehiclemodels`` ``VehicleParameters``) of CommonRoad
    vehicle ``vehicle_set``: 1 Ford Escort, 2 BMW 320i, 3 VW Vanagon (4 is a truck without the
    multi-body data).  Cached; do not modify it."""
    if vehicle_set not in (1, 2, 3):
        raise ValueError(f"vehicle_set must be 1, 2 or 3 (the sets with multi-body data), got {vehicle_set!r}")
    from vehiclemodels.vehicle_parameters import setup_vehicle_parameters
    return setup_vehicle_parameters(vehicle_id=vehicle_set)


def params_array(lib=None, *, mu: float = 1.0, mass: float | None = None,
                 cornering_stiffness_scale: float = 1.0, longitudinal_stiffness_scale: float = 1.0,
                 rho_air: float = 0.0, cd: float = 0.0, area: float = 0.0, f_roll: float = 0.0,
                 drive_front_share: float | None = None, brake_front_share: float | None = None,
                 v_slip_min: float = 1.0,
                 delta_max: float | None = None, delta_rate_max: float | None = None,
                 torque_max: float = 4000.0, torque_min: float = -8000.0,
                 torque_rate_max: float = 5.0e4) -> np.ndarray:
    """Pack the library's parameter object ``lib`` (default: set 2) with the wrapper's choices
    into the float64 array the compiled functions take (indices ``P_...``, ``T_...``).

    * ``mu`` multiplies the tire's peak friction coefficients ``p_dx1`` and ``p_dy1`` (1.17 and
      1.05 on the sets' dry road) and, as PAC2002's friction scaling factors lambda_mu do, the
      vertical shifts ``p_vx1``, ``p_vy1``, ``p_vy3`` (which would otherwise be 12 % of the peak
      at mu = 0.3); the slip stiffnesses stay, so B = K / (C D) grows.
    * ``mass`` [kg] (None: the set's) scales the whole car by k = mass / m: every mass and
      inertia and every spring, damper and tire vertical rate (``_SCALE_WITH_MASS``; ``K_lt``, a
      compliance, by 1 / k).  The geometry and the wheels' spin inertia stay, and so do the
      natural frequencies, damping ratios, roll and pitch gradients, static deflections and
      tire loads per unit mass: the set's car, heavier.  A state at equilibrium stays there when
      the mass changes.
    * ``cornering_stiffness_scale`` / ``longitudinal_stiffness_scale`` multiply ``p_ky1`` /
      ``p_kx1`` (slip stiffness per unit load; the peak force stays).
    * ``rho_air`` [kg/m^3], ``cd``, ``area`` [m^2]: drag; ``f_roll``: rolling resistance (the
      library has neither: zero by default here).  Shares of drive / brake torque on the front
      axle (None: the set's ``T_se`` / ``T_sb``), slip-denominator floor ``v_slip_min`` [m/s],
      actuator limits (None: the set's steering range / rate).
    """
    lib = library_params(2) if lib is None else lib
    k = 1.0 if mass is None else float(mass) / float(lib.m)
    vals = []
    for f in _VEHICLE_FIELDS:
        v = float(getattr(lib, f))
        if f in _SCALE_WITH_MASS:
            v *= k
        elif f == "K_lt":
            v /= k
        vals.append(v)
    vals += [float(getattr(lib.steering, f)) for f in _STEERING_FIELDS]
    vals += [float(getattr(lib.longitudinal, f)) for f in _LONGITUDINAL_FIELDS]
    tire = {f: float(getattr(lib.tire, f)) for f in _TIRE_FIELDS}
    for f in ("p_dx1", "p_dy1", "p_vx1", "p_vy1", "p_vy3"):   # PAC2002's lambda_mu: peaks and vertical shifts
        tire[f] *= mu
    tire["p_ky1"] *= cornering_stiffness_scale
    tire["p_kx1"] *= longitudinal_stiffness_scale
    vals += [tire[f] for f in _TIRE_FIELDS]
    vals += [0.5 * rho_air * cd * area, f_roll,
             float(lib.T_se) if drive_front_share is None else drive_front_share,
             float(lib.T_sb) if brake_front_share is None else brake_front_share,
             v_slip_min, mu,
             float(lib.steering.max) if delta_max is None else delta_max,
             float(lib.steering.v_max) if delta_rate_max is None else delta_rate_max,
             torque_max, torque_min, torque_rate_max]
    p = np.array(vals, dtype=np.float64)
    assert p.shape == (NP,)
    return p


@njit(cache=True)
def static_attitude(p):
    """(z [m], theta [rad]) of the sprung mass at static equilibrium, model axes (z down, theta
    nose up): the tires deflected by their static loads, every suspension at its preload
    (deflections z_S = 0): z = z_f + a theta, theta = (z_r - z_f) / (a + b)."""
    l_wb = p[P_A] + p[P_B]
    z_f = (p[P_MS] * G * p[P_B] / l_wb + p[P_MUF] * G) / (2.0 * p[P_KZT])
    z_r = (p[P_MS] * G * p[P_A] / l_wb + p[P_MUR] * G) / (2.0 * p[P_KZT])
    theta = (z_r - z_f) / l_wb
    return z_f + p[P_A] * theta, theta


def initial_state(p: np.ndarray, *, x0: float = 0.0, y0: float = 0.0, yaw0: float = 0.0,
                  vx0: float = 0.0, delta0: float = 0.0, yaw_rate0: float = 0.0,
                  beta0: float = 0.0, settle: bool = True) -> np.ndarray:
    """The library's ``init_mb`` in the model's own axes, plus the applied torque 0 (length
    :data:`NX`), wheels rolling freely.  ``init_mb`` leaves the sprung mass at z = 0 while the
    axles sit at their tire deflection (about 1.8 cm), so every suspension starts stretched and
    the car drops and pitches at t = 0; with ``settle`` (default) the sprung mass starts at its
    static attitude instead (:func:`static_attitude`), a true equilibrium at rest."""
    g = G
    f0_z_f = p[P_MS] * g * p[P_B] / (p[P_A] + p[P_B]) + p[P_MUF] * g
    f0_z_r = p[P_MS] * g * p[P_A] / (p[P_A] + p[P_B]) + p[P_MUR] * g
    x = np.zeros(NX)
    x[X_SX], x[X_SY], x[X_DELTA] = x0, y0, delta0
    x[X_VX] = math.cos(beta0) * vx0
    x[X_PSI], x[X_R] = yaw0, yaw_rate0
    x[X_VY] = math.sin(beta0) * vx0
    x[X_VYF] = math.sin(beta0) * vx0 + p[P_A] * yaw_rate0
    x[X_ZF] = f0_z_f / (2.0 * p[P_KZT])
    x[X_VYR] = math.sin(beta0) * vx0 - p[P_B] * yaw_rate0
    x[X_ZR] = f0_z_r / (2.0 * p[P_KZT])
    x[X_WLF:X_WRR + 1] = x[X_VX] / p[P_RW]
    if settle:
        x[X_Z], x[X_THETA] = static_attitude(p)
    return x


# ---------------------------------------------------------------------------------------------
# PAC2002 tire (vehiclemodels.utils.tire_model), p = the params array
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _sign(v):
    if v > 0.0:
        return 1.0
    elif v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def _formula_longitudinal(kappa, gamma, f_z, p):
    kappa = -kappa                                   # coordinate system transformation
    s_hx = p[T_PHX1]
    s_vx = f_z * p[T_PVX1]
    kappa_x = kappa + s_hx
    mu_x = p[T_PDX1] * (1.0 - p[T_PDX3] * gamma ** 2)
    c_x = p[T_PCX1]
    d_x = mu_x * f_z
    e_x = p[T_PEX1]
    k_x = f_z * p[T_PKX1]
    b_x = k_x / (c_x * d_x)
    # (sic) S_vx inside the sine, as in the library
    return d_x * math.sin(c_x * math.atan(b_x * kappa_x - e_x * (b_x * kappa_x - math.atan(b_x * kappa_x))) + s_vx)


@njit(cache=True)
def _formula_lateral(alpha, gamma, f_z, p):
    s_hy = _sign(gamma) * (p[T_PHY1] + p[T_PHY3] * abs(gamma))
    s_vy = _sign(gamma) * f_z * (p[T_PVY1] + p[T_PVY3] * abs(gamma))
    alpha_y = alpha + s_hy
    mu_y = p[T_PDY1] * (1.0 - p[T_PDY3] * gamma ** 2)
    c_y = p[T_PCY1]
    d_y = mu_y * f_z
    e_y = p[T_PEY1]
    k_y = f_z * p[T_PKY1]
    b_y = k_y / (c_y * d_y)
    f_y = d_y * math.sin(c_y * math.atan(b_y * alpha_y - e_y * (b_y * alpha_y - math.atan(b_y * alpha_y)))) + s_vy
    return f_y, mu_y


@njit(cache=True)
def _formula_longitudinal_comb(kappa, alpha, f0_x, p):
    s_hxalpha = p[T_RHX1]
    alpha_s = alpha + s_hxalpha
    b_xalpha = p[T_RBX1] * math.cos(math.atan(p[T_RBX2] * kappa))
    c_xalpha = p[T_RCX1]
    e_xalpha = p[T_REX1]
    d_xalpha = f0_x / (math.cos(c_xalpha * math.atan(
        b_xalpha * s_hxalpha - e_xalpha * (b_xalpha * s_hxalpha - math.atan(b_xalpha * s_hxalpha)))))
    return d_xalpha * math.cos(
        c_xalpha * math.atan(b_xalpha * alpha_s - e_xalpha * (b_xalpha * alpha_s - math.atan(b_xalpha * alpha_s))))


@njit(cache=True)
def _formula_lateral_comb(kappa, alpha, gamma, mu_y, f_z, f0_y, p):
    s_hykappa = p[T_RHY1]
    kappa_s = kappa + s_hykappa
    b_ykappa = p[T_RBY1] * math.cos(math.atan(p[T_RBY2] * (alpha - p[T_RBY3])))
    c_ykappa = p[T_RCY1]
    e_ykappa = p[T_REY1]
    d_ykappa = f0_y / (math.cos(c_ykappa * math.atan(
        b_ykappa * s_hykappa - e_ykappa * (b_ykappa * s_hykappa - math.atan(b_ykappa * s_hykappa)))))
    d_vykappa = mu_y * f_z * (p[T_RVY1] + p[T_RVY3] * gamma) * math.cos(math.atan(p[T_RVY4] * alpha))
    s_vykappa = d_vykappa * math.sin(p[T_RVY5] * math.atan(p[T_RVY6] * kappa))
    return d_ykappa * math.cos(c_ykappa * math.atan(
        b_ykappa * kappa_s - e_ykappa * (b_ykappa * kappa_s - math.atan(b_ykappa * kappa_s)))) + s_vykappa


@njit(cache=True)
def _tire(s, alpha, gamma, f_z, p, ext):
    """Combined-slip forces (Fx, Fy) [N] of one tire, model axes; slip s braking-positive."""
    if ext and f_z <= 0.0:
        return 0.0, 0.0
    f0_x = _formula_longitudinal(s, gamma, f_z, p)
    f0_y, mu_y = _formula_lateral(alpha, gamma, f_z, p)
    f_x = _formula_longitudinal_comb(s, alpha, f0_x, p)
    f_y = _formula_lateral_comb(s, alpha, gamma, mu_y, f_z, f0_y, p)
    return f_x, f_y


@njit(cache=True)
def _steering_constraints(steering_angle, steering_velocity, p):
    if (steering_angle <= p[P_SMIN] and steering_velocity <= 0.0) or (
            steering_angle >= p[P_SMAX] and steering_velocity >= 0.0):
        steering_velocity = 0.0
    elif steering_velocity <= p[P_SVMIN]:
        steering_velocity = p[P_SVMIN]
    elif steering_velocity >= p[P_SVMAX]:
        steering_velocity = p[P_SVMAX]
    return steering_velocity


@njit(cache=True)
def _acceleration_constraints(velocity, acceleration, p):
    if velocity > p[P_LVSW]:
        pos_limit = p[P_LAMAX] * p[P_LVSW] / velocity
    else:
        pos_limit = p[P_LAMAX]
    if (velocity <= p[P_LVMIN] and acceleration <= 0.0) or (velocity >= p[P_LVMAX] and acceleration >= 0.0):
        acceleration = 0.0
    elif acceleration <= -p[P_LAMAX]:
        acceleration = -p[P_LAMAX]
    elif acceleration >= pos_limit:
        acceleration = pos_limit
    return acceleration


# ---------------------------------------------------------------------------------------------
# The derivative (vehiclemodels.vehicle_dynamics_mb), library mode and wrapper mode
# ---------------------------------------------------------------------------------------------
# aux outputs of _eval (model axes): tire forces, loads, slips, slip angles, sums
A_FX, A_FY, A_FZ, A_S, A_ALPHA = 0, 4, 8, 12, 16     # + wheel 0..3 (lf, rf, lr, rr)
A_AX, A_AY, A_AZ = 20, 21, 22                        # [m/s^2] whole-car ax, sprung ay, sprung az (model axes)
N_AUX = 23


@njit(cache=True)
def _eval(x, u0_in, u1_in, tq, p, mode, f, aux):
    """Fill f (29) with the model's derivative; aux (N_AUX, or length 0) with tire quantities.

    ext False: the library's vehicle_dynamics_mb, inputs u0_in = steering rate [rad/s] and
    u1_in = acceleration [m/s^2] (tq unused).  ext True: the wrapper's model, inputs u0_in =
    steering rate (unclipped), tq = the four wheel torques [N.m] (lf, rf, lr, rr; + drive,
    - brake), u1_in unused; adds drag, rolling resistance and the low-speed guards (module doc).
    ``mode`` is 0.0 (library) or 1.0 (wrapper): a float, so that numba compiles this function
    once rather than once per literal bool (4 s each).
    """
    ext = mode > 0.5
    g = G
    a = p[P_A]
    b = p[P_B]
    t_f = p[P_TF]
    t_r = p[P_TR]
    r_w = p[P_RW]
    k_zt = p[P_KZT]
    h_s = p[P_HS]
    h_raf = p[P_HRAF]
    h_rar = p[P_HRAR]

    u1 = 0.0
    if ext:
        u0 = u0_in
    else:
        u0 = _steering_constraints(x[2], u0_in, p)
        u1 = _acceleration_constraints(x[3], u1_in, p)

    if ext or abs(x[3]) < 0.1:
        beta = 0.0
    else:
        beta = math.atan(x[10] / x[3])
    vel = math.sqrt(x[3] ** 2 + x[10] ** 2)

    # vertical tire forces
    f_z_lf = (x[16] + r_w * (math.cos(x[13]) - 1.0) - 0.5 * t_f * math.sin(x[13])) * k_zt
    f_z_rf = (x[16] + r_w * (math.cos(x[13]) - 1.0) + 0.5 * t_f * math.sin(x[13])) * k_zt
    f_z_lr = (x[21] + r_w * (math.cos(x[18]) - 1.0) - 0.5 * t_r * math.sin(x[18])) * k_zt
    f_z_rr = (x[21] + r_w * (math.cos(x[18]) - 1.0) + 0.5 * t_r * math.sin(x[18])) * k_zt
    if ext:
        f_z_lf = max(f_z_lf, 0.0)
        f_z_rf = max(f_z_rf, 0.0)
        f_z_lr = max(f_z_lr, 0.0)
        f_z_rr = max(f_z_rr, 0.0)

    # individual tire speeds
    u_w_lf = (x[3] + 0.5 * t_f * x[5]) * math.cos(x[2]) + (x[10] + a * x[5]) * math.sin(x[2])
    u_w_rf = (x[3] - 0.5 * t_f * x[5]) * math.cos(x[2]) + (x[10] + a * x[5]) * math.sin(x[2])
    u_w_lr = x[3] + 0.5 * t_r * x[5]
    u_w_rr = x[3] - 0.5 * t_r * x[5]
    # negative wheel spin forbidden
    if u_w_lf < 0.0:
        u_w_lf = 0.0
    if u_w_rf < 0.0:
        u_w_rf = 0.0
    if u_w_lr < 0.0:
        u_w_lr = 0.0
    if u_w_rr < 0.0:
        u_w_rr = 0.0

    # the library switches to a kinematic model below 0.1 m/s; the wrapper's mode never does
    kinematic = (not ext) and abs(x[3]) < 0.1
    if ext:
        # Same slips as the library's wherever the wheel moves forward faster than v_slip, but
        # with signed speeds and the denominators floored there: slip ratio (u - R omega) /
        # max(|u|, v_slip) with omega >= 0, slip angle in the wheel frame atan(v_yw / max(|v_xw|,
        # v_slip)) (= atan(N / D) - delta for D > 0), so the tire forces become viscous at rest.
        vfl = p[P_VSLIP]
        ush_lf = (x[3] + 0.5 * t_f * x[5]) * math.cos(x[2]) + (x[10] + a * x[5]) * math.sin(x[2])
        ush_rf = (x[3] - 0.5 * t_f * x[5]) * math.cos(x[2]) + (x[10] + a * x[5]) * math.sin(x[2])
        ush_lr = x[3] + 0.5 * t_r * x[5]
        ush_rr = x[3] - 0.5 * t_r * x[5]
        s_lf = (ush_lf - r_w * max(x[23], 0.0)) / max(abs(ush_lf), vfl)
        s_rf = (ush_rf - r_w * max(x[24], 0.0)) / max(abs(ush_rf), vfl)
        s_lr = (ush_lr - r_w * max(x[25], 0.0)) / max(abs(ush_lr), vfl)
        s_rr = (ush_rr - r_w * max(x[26], 0.0)) / max(abs(ush_rr), vfl)
        cdl = math.cos(x[2])
        sdl = math.sin(x[2])
        ny_f = x[10] + a * x[5] - x[14] * (r_w - x[16])
        ny_r = x[10] - b * x[5] - x[19] * (r_w - x[21])
        nx = x[3] + 0.5 * t_f * x[5]
        alpha_lf = math.atan((ny_f * cdl - nx * sdl) / max(abs(nx * cdl + ny_f * sdl), vfl))
        nx = x[3] - 0.5 * t_f * x[5]
        alpha_rf = math.atan((ny_f * cdl - nx * sdl) / max(abs(nx * cdl + ny_f * sdl), vfl))
        alpha_lr = math.atan(ny_r / max(abs(ush_lr), vfl))
        alpha_rr = math.atan(ny_r / max(abs(ush_rr), vfl))
    elif kinematic:
        s_lf = 0.0
        s_rf = 0.0
        s_lr = 0.0
        s_rr = 0.0
        alpha_lf = 0.0
        alpha_rf = 0.0
        alpha_lr = 0.0
        alpha_rr = 0.0
    else:
        # longitudinal slip
        s_lf = 1.0 - r_w * x[23] / u_w_lf
        s_rf = 1.0 - r_w * x[24] / u_w_rf
        s_lr = 1.0 - r_w * x[25] / u_w_lr
        s_rr = 1.0 - r_w * x[26] / u_w_rr
        # lateral slip angles
        alpha_lf = math.atan((x[10] + a * x[5] - x[14] * (r_w - x[16])) / (x[3] + 0.5 * t_f * x[5])) - x[2]
        alpha_rf = math.atan((x[10] + a * x[5] - x[14] * (r_w - x[16])) / (x[3] - 0.5 * t_f * x[5])) - x[2]
        alpha_lr = math.atan((x[10] - b * x[5] - x[19] * (r_w - x[21])) / (x[3] + 0.5 * t_r * x[5]))
        alpha_rr = math.atan((x[10] - b * x[5] - x[19] * (r_w - x[21])) / (x[3] - 0.5 * t_r * x[5]))

    # auxiliary suspension movement
    cphi = math.cos(x[6])
    sphi = math.sin(x[6])
    z_slf = (h_s - r_w + x[16] - x[11]) / cphi - h_s + r_w + a * x[8] + 0.5 * (x[6] - x[13]) * t_f
    z_srf = (h_s - r_w + x[16] - x[11]) / cphi - h_s + r_w + a * x[8] - 0.5 * (x[6] - x[13]) * t_f
    z_slr = (h_s - r_w + x[21] - x[11]) / cphi - h_s + r_w - b * x[8] + 0.5 * (x[6] - x[18]) * t_r
    z_srr = (h_s - r_w + x[21] - x[11]) / cphi - h_s + r_w - b * x[8] - 0.5 * (x[6] - x[18]) * t_r

    dz_slf = x[17] - x[12] + a * x[9] + 0.5 * (x[7] - x[14]) * t_f
    dz_srf = x[17] - x[12] + a * x[9] - 0.5 * (x[7] - x[14]) * t_f
    dz_slr = x[22] - x[12] - b * x[9] + 0.5 * (x[7] - x[19]) * t_r
    dz_srr = x[22] - x[12] - b * x[9] - 0.5 * (x[7] - x[19]) * t_r

    # camber angles
    gamma_lf = x[6] + p[P_DF] * z_slf + p[P_EF] * z_slf ** 2
    gamma_rf = x[6] - p[P_DF] * z_srf - p[P_EF] * z_srf ** 2
    gamma_lr = x[6] + p[P_DR] * z_slr + p[P_ER] * z_slr ** 2
    gamma_rr = x[6] - p[P_DR] * z_srr - p[P_ER] * z_srr ** 2

    # tire forces: magic formula, pure then combined slip
    f_x_lf, f_y_lf = _tire(s_lf, alpha_lf, gamma_lf, f_z_lf, p, ext)
    f_x_rf, f_y_rf = _tire(s_rf, alpha_rf, gamma_rf, f_z_rf, p, ext)
    f_x_lr, f_y_lr = _tire(s_lr, alpha_lr, gamma_lr, f_z_lr, p, ext)
    f_x_rr, f_y_rr = _tire(s_rr, alpha_rr, gamma_rr, f_z_rr, p, ext)

    # auxiliary movements for compliant joint equations
    delta_z_f = h_s - r_w + x[16] - x[11]
    delta_z_r = h_s - r_w + x[21] - x[11]
    delta_phi_f = x[6] - x[13]
    delta_phi_r = x[6] - x[18]
    dot_delta_phi_f = x[7] - x[14]
    dot_delta_phi_r = x[7] - x[19]
    dot_delta_z_f = x[17] - x[12]
    dot_delta_z_r = x[22] - x[12]
    dot_delta_y_f = x[10] + a * x[5] - x[15]
    dot_delta_y_r = x[10] - b * x[5] - x[20]

    delta_f = delta_z_f * sphi - x[27] * cphi - (h_raf - r_w) * math.sin(delta_phi_f)
    delta_r = delta_z_r * sphi - x[28] * cphi - (h_rar - r_w) * math.sin(delta_phi_r)
    dot_delta_f = ((delta_z_f * cphi + x[27] * sphi) * x[7] + dot_delta_z_f * sphi - dot_delta_y_f * cphi
                   - (h_raf - r_w) * math.cos(delta_phi_f) * dot_delta_phi_f)
    dot_delta_r = ((delta_z_r * cphi + x[28] * sphi) * x[7] + dot_delta_z_r * sphi - dot_delta_y_r * cphi
                   - (h_rar - r_w) * math.cos(delta_phi_r) * dot_delta_phi_r)

    # compliant joint forces
    f_raf = delta_f * p[P_KRAS] + dot_delta_f * p[P_KRAD]
    f_rar = delta_r * p[P_KRAS] + dot_delta_r * p[P_KRAD]

    # suspension forces (bump stop and squat / lift forces neglected)
    l_wb = a + b
    f_slf = (p[P_MS] * g * b / (2.0 * l_wb) - z_slf * p[P_KSF] - dz_slf * p[P_KSDF]
             + (x[6] - x[13]) * p[P_KTSF] / t_f)
    f_srf = (p[P_MS] * g * b / (2.0 * l_wb) - z_srf * p[P_KSF] - dz_srf * p[P_KSDF]
             - (x[6] - x[13]) * p[P_KTSF] / t_f)
    f_slr = (p[P_MS] * g * a / (2.0 * l_wb) - z_slr * p[P_KSR] - dz_slr * p[P_KSDR]
             + (x[6] - x[18]) * p[P_KTSR] / t_r)
    f_srr = (p[P_MS] * g * a / (2.0 * l_wb) - z_srr * p[P_KSR] - dz_srr * p[P_KSDR]
             - (x[6] - x[18]) * p[P_KTSR] / t_r)

    cd_ = math.cos(x[2])
    sd_ = math.sin(x[2])
    # sprung mass sums
    sum_x = f_x_lr + f_x_rr + (f_x_lf + f_x_rf) * cd_ - (f_y_lf + f_y_rf) * sd_
    sum_n = ((f_y_lf + f_y_rf) * a * cd_ + (f_x_lf + f_x_rf) * a * sd_
             + (f_y_rf - f_y_lf) * 0.5 * t_f * sd_ + (f_x_lf - f_x_rf) * 0.5 * t_f * cd_
             + (f_x_lr - f_x_rr) * 0.5 * t_r - (f_y_lr + f_y_rr) * b)
    sum_y_s = (f_raf + f_rar) * cphi + (f_slf + f_slr + f_srf + f_srr) * sphi
    sum_l = (0.5 * f_slf * t_f + 0.5 * f_slr * t_r - 0.5 * f_srf * t_f - 0.5 * f_srr * t_r
             - f_raf / cphi * (h_s - x[11] - r_w + x[16] - (h_raf - r_w) * math.cos(x[13]))
             - f_rar / cphi * (h_s - x[11] - r_w + x[21] - (h_rar - r_w) * math.cos(x[18])))
    sum_z_s = (f_slf + f_slr + f_srf + f_srr) * cphi - (f_raf + f_rar) * sphi
    sum_m_s = (a * (f_slf + f_srf) - b * (f_slr + f_srr)
               + ((f_x_lf + f_x_rf) * cd_ - (f_y_lf + f_y_rf) * sd_ + f_x_lr + f_x_rr) * (h_s - x[11]))

    # unsprung mass sums
    sum_l_uf = (0.5 * f_srf * t_f - 0.5 * f_slf * t_f - f_raf * (h_raf - r_w)
                + f_z_lf * (r_w * math.sin(x[13]) + 0.5 * t_f * math.cos(x[13]) - p[P_KLT] * f_y_lf)
                - f_z_rf * (-r_w * math.sin(x[13]) + 0.5 * t_f * math.cos(x[13]) + p[P_KLT] * f_y_rf)
                - ((f_y_lf + f_y_rf) * cd_ + (f_x_lf + f_x_rf) * sd_) * (r_w - x[16]))
    sum_l_ur = (0.5 * f_srr * t_r - 0.5 * f_slr * t_r - f_rar * (h_rar - r_w)
                + f_z_lr * (r_w * math.sin(x[18]) + 0.5 * t_r * math.cos(x[18]) - p[P_KLT] * f_y_lr)
                - f_z_rr * (-r_w * math.sin(x[18]) + 0.5 * t_r * math.cos(x[18]) + p[P_KLT] * f_y_rr)
                - (f_y_lr + f_y_rr) * (r_w - x[21]))
    sum_z_uf = f_z_lf + f_z_rf + f_raf * sphi - (f_slf + f_srf) * cphi
    sum_z_ur = f_z_lr + f_z_rr + f_rar * sphi - (f_slr + f_srr) * cphi
    sum_y_uf = ((f_y_lf + f_y_rf) * cd_ + (f_x_lf + f_x_rf) * sd_
                - f_raf * cphi - (f_slf + f_srf) * sphi)
    sum_y_ur = (f_y_lr + f_y_rr) - f_rar * cphi - (f_slr + f_srr) * sphi

    # wheel torques, resistances, and the kinematic branch's acceleration
    if ext:
        f_aero = p[P_KAERO] * x[3] * abs(x[3])
        t_lf, t_rf, t_lr, t_rr = tq[0], tq[1], tq[2], tq[3]
        fr = p[P_FROLL] * r_w
        t_lf -= fr * f_z_lf
        t_rf -= fr * f_z_rf
        t_lr -= fr * f_z_lr
        t_rr -= fr * f_z_rr
    else:
        f_aero = 0.0
        if u1 > 0.0:
            t_b = 0.0
            t_e = p[P_M] * r_w * u1
        else:
            t_b = p[P_M] * r_w * u1
            t_e = 0.0
        t_lf = 0.5 * p[P_TSB] * t_b + 0.5 * p[P_TSE] * t_e
        t_rf = t_lf
        t_lr = 0.5 * (1.0 - p[P_TSB]) * t_b + 0.5 * (1.0 - p[P_TSE]) * t_e
        t_rr = t_lr

    # dynamics common with the single-track model
    if kinematic:
        # kinematic single-track model, reference point at the centre of mass
        lwb = a + b
        beta_ks = math.atan(math.tan(x[2]) * b / lwb)
        f[0] = x[3] * math.cos(beta_ks + x[4])
        f[1] = x[3] * math.sin(beta_ks + x[4])
        f[2] = u0
        f[3] = u1
        f[4] = x[3] * math.cos(beta_ks) * math.tan(x[2]) / lwb
        d_beta = (b * u0) / (lwb * math.cos(x[2]) ** 2 * (1.0 + (math.tan(x[2]) ** 2 * b / lwb) ** 2))
        f[5] = 1.0 / lwb * (u1 * math.cos(x[6]) * math.tan(x[2])
                            - x[3] * math.sin(x[6]) * d_beta * math.tan(x[2])
                            + x[3] * math.cos(x[6]) * u0 / math.cos(x[2]) ** 2)
    else:
        if ext:     # = cos(beta + psi) vel for vx > 0, and defined at every speed
            f[0] = x[3] * math.cos(x[4]) - x[10] * math.sin(x[4])
            f[1] = x[3] * math.sin(x[4]) + x[10] * math.cos(x[4])
        else:
            f[0] = math.cos(beta + x[4]) * vel
            f[1] = math.sin(beta + x[4]) * vel
        f[2] = u0
        f[3] = 1.0 / p[P_M] * (sum_x - f_aero) + x[5] * x[10]
        f[4] = x[5]
        f[5] = 1.0 / (p[P_IZ] - p[P_IXZS] ** 2 / p[P_IPHIS]) * (sum_n + p[P_IXZS] / p[P_IPHIS] * sum_l)

    # remaining sprung mass dynamics
    f[6] = x[7]
    f[7] = 1.0 / (p[P_IPHIS] - p[P_IXZS] ** 2 / p[P_IZ]) * (p[P_IXZS] / p[P_IZ] * sum_n + sum_l)
    f[8] = x[9]
    f[9] = 1.0 / p[P_IYS] * sum_m_s
    f[10] = 1.0 / p[P_MS] * sum_y_s - x[5] * x[3]
    f[11] = x[12]
    f[12] = g - 1.0 / p[P_MS] * sum_z_s
    # unsprung mass dynamics (front)
    f[13] = x[14]
    f[14] = 1.0 / p[P_IUF] * sum_l_uf
    f[15] = 1.0 / p[P_MUF] * sum_y_uf - x[5] * x[3]
    f[16] = x[17]
    f[17] = g - 1.0 / p[P_MUF] * sum_z_uf
    # unsprung mass dynamics (rear)
    f[18] = x[19]
    f[19] = 1.0 / p[P_IUR] * sum_l_ur
    f[20] = 1.0 / p[P_MUR] * sum_y_ur - x[5] * x[3]
    f[21] = x[22]
    f[22] = g - 1.0 / p[P_MUR] * sum_z_ur

    # wheel dynamics
    iw = p[P_IYW]
    f[23] = 1.0 / iw * (-r_w * f_x_lf + t_lf)
    f[24] = 1.0 / iw * (-r_w * f_x_rf + t_rf)
    f[25] = 1.0 / iw * (-r_w * f_x_lr + t_lr)
    f[26] = 1.0 / iw * (-r_w * f_x_rr + t_rr)
    if ext:
        for i in range(23, 27):
            if x[i] <= 0.0 and f[i] < 0.0:
                f[i] = 0.0
    else:
        for i in range(23, 27):
            if x[i] < 0.0:
                f[i] = 0.0       # (the library also sets the caller's x[i] to 0)

    # compliant joint equations
    f[27] = dot_delta_y_f
    f[28] = dot_delta_y_r

    if aux.shape[0] == N_AUX:
        aux[A_FX + 0] = f_x_lf
        aux[A_FX + 1] = f_x_rf
        aux[A_FX + 2] = f_x_lr
        aux[A_FX + 3] = f_x_rr
        aux[A_FY + 0] = f_y_lf
        aux[A_FY + 1] = f_y_rf
        aux[A_FY + 2] = f_y_lr
        aux[A_FY + 3] = f_y_rr
        aux[A_FZ + 0] = f_z_lf
        aux[A_FZ + 1] = f_z_rf
        aux[A_FZ + 2] = f_z_lr
        aux[A_FZ + 3] = f_z_rr
        aux[A_S + 0] = s_lf
        aux[A_S + 1] = s_rf
        aux[A_S + 2] = s_lr
        aux[A_S + 3] = s_rr
        aux[A_ALPHA + 0] = alpha_lf
        aux[A_ALPHA + 1] = alpha_rf
        aux[A_ALPHA + 2] = alpha_lr
        aux[A_ALPHA + 3] = alpha_rr
        aux[A_AX] = f[3] - x[5] * x[10]
        aux[A_AY] = f[10] + x[5] * x[3]
        aux[A_AZ] = f[12]


@njit(cache=True)
def library_derivative(x, u, p):
    """``vehiclemodels.vehicle_dynamics_mb(x, u, p)``: x the 29 model states, u = [steering rate
    rad/s, acceleration m/s^2] (the library's constraints applied), p :func:`params_array` of
    the same set.  Returns the 29 derivatives (the library's wheel-spin clamp zeroes the
    derivative of a negative spin; unlike the library, ``x`` is not modified)."""
    f = np.empty(NX_MODEL)
    _eval(x, u[0], u[1], np.zeros(4), p, 0.0, f, np.empty(0))
    return f


@njit(cache=True)
def mb_derivative(x, steer_rate, torques, p):
    """The wrapper's model: d/dt of the 29 model states (``x`` may carry more entries) at
    steering rate ``steer_rate`` [rad/s, model axes, not clipped] and wheel torques
    ``torques`` [N.m] (lf, rf, lr, rr; + drive, - brake), with drag, rolling resistance and the
    low-speed guards of the module doc."""
    f = np.empty(NX_MODEL)
    _eval(x, steer_rate, 0.0, torques, p, 1.0, f, np.empty(0))
    return f


@njit(cache=True)
def _wheel_torques(torque, p, tq):
    """Split a total wheel torque [N.m] (+ drive / - brake) over the four wheels."""
    if torque >= 0.0:
        front = 0.5 * p[P_DRIVE_F] * torque
        rear = 0.5 * (1.0 - p[P_DRIVE_F]) * torque
    else:
        front = 0.5 * p[P_BRAKE_F] * torque
        rear = 0.5 * (1.0 - p[P_BRAKE_F]) * torque
    tq[0] = front
    tq[1] = front
    tq[2] = rear
    tq[3] = rear


@njit(cache=True)
def wheel_stiffness_rate(x, p):
    """[1/s] the fastest wheel-spin eigenvalue estimate R^2 Kx / (Iw max(u_w, v_slip)) over the
    wheels, Kx = p_kx1 Fz at the present load (+20 % margin): what sets the explicit step."""
    r_w = p[P_RW]
    lam = 0.0
    for i in range(4):
        front = i < 2
        zt = x[16] if front else x[21]
        fz = 1.2 * max(zt, 0.0) * p[P_KZT] + 1.0
        tr = p[P_TF] if front else p[P_TR]
        side = 0.5 if (i % 2) == 0 else -0.5
        u = abs(x[3] + side * tr * x[5])
        if u < p[P_VSLIP]:
            u = p[P_VSLIP]
        li = r_w * r_w * abs(p[T_PKX1]) * fz / (p[P_IYW] * u)
        if li > lam:
            lam = li
    return lam


@njit(cache=True)
def substeps_for(x, p, dt, substeps, max_substeps, lam_h):
    """Sub-steps for a step of dt [s]: at least ``substeps``, enough for |lambda| h <= lam_h on
    the wheel mode (:func:`wheel_stiffness_rate`), at most ``max_substeps``."""
    n = substeps if substeps > 0 else 1
    need = int(math.ceil(dt * wheel_stiffness_rate(x, p) / lam_h))
    if need > n:
        n = need
    if n > max_substeps:
        n = max_substeps
    return n


@njit(cache=True)
def mb_step(x, torque_cmd, steer_cmd, p, dt, n):
    """Advance the wrapper's state ``x`` (:data:`NX`) by ``dt`` [s] in ``n`` RK4 sub-steps under
    the commanded total wheel torque [N.m] and road-wheel steer angle [rad, *model* axes, + right]
    held over the call.  Each sub-step: the torque is clipped to [torque_min, torque_max] and
    rate-limited (held over the sub-step, state ``X_TORQUE``); the steer target is clipped to
    +-delta_max and the steering-rate input is (target - delta) / h clipped to +-delta_rate_max,
    so the model's steering state reaches the target within the sub-step when the rate allows;
    after the sub-step the wheel spins are projected to >= 0.  Returns the new state."""
    if n < 1:
        n = 1
    hs = dt / n
    y = x.copy()
    tq = np.empty(4)
    k1 = np.empty(NX_MODEL)
    k2 = np.empty(NX_MODEL)
    k3 = np.empty(NX_MODEL)
    k4 = np.empty(NX_MODEL)
    tmp = np.empty(NX_MODEL)
    none = np.empty(0)
    dmax = p[P_DMAX]
    drate = p[P_DRATE]
    for _ in range(n):
        y[X_TORQUE] = actuator_limit(torque_cmd, y[X_TORQUE], p[P_TMIN], p[P_TMAX], p[P_TRATE] * hs)
        _wheel_torques(y[X_TORQUE], p, tq)
        target = steer_cmd
        if target > dmax:
            target = dmax
        elif target < -dmax:
            target = -dmax
        sr = (target - y[X_DELTA]) / hs
        if sr > drate:
            sr = drate
        elif sr < -drate:
            sr = -drate
        _eval(y, sr, 0.0, tq, p, 1.0, k1, none)
        for i in range(NX_MODEL):
            tmp[i] = y[i] + 0.5 * hs * k1[i]
        _eval(tmp, sr, 0.0, tq, p, 1.0, k2, none)
        for i in range(NX_MODEL):
            tmp[i] = y[i] + 0.5 * hs * k2[i]
        _eval(tmp, sr, 0.0, tq, p, 1.0, k3, none)
        for i in range(NX_MODEL):
            tmp[i] = y[i] + hs * k3[i]
        _eval(tmp, sr, 0.0, tq, p, 1.0, k4, none)
        for i in range(NX_MODEL):
            y[i] = y[i] + (hs / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if abs(y[X_DELTA] - target) < 1e-12:
            y[X_DELTA] = target          # land exactly on the target (RK4 of a constant rate)
        for i in range(X_WLF, X_WRR + 1):
            if y[i] < 0.0:
                y[i] = 0.0
    return y


# ---------------------------------------------------------------------------------------------
# Outputs in ISO 8855 (components.msgs.VehicleState field order, components.plant.vehicle_math.OUTPUT_FIELDS)
# ---------------------------------------------------------------------------------------------
N_OUT = 45


@njit(cache=True)
def vehicle_outputs(x, p):
    """The 45 ``VehicleState`` fields (ISO 8855: y left, z up; see the module doc) of the
    wrapper's state ``x`` with its applied torque and steer:

    x, y (= -sy), z (= -z of the sprung mass, from its static attitude), roll (= phi), pitch
    (= -theta from the static attitude, + nose down), yaw (= -psi); vx, vy (= -vy), vz (= -vz of
    the sprung mass), speed,
    roll_rate, pitch_rate (= -theta'), yaw_rate (= -r); ax (whole car, dvx - r vy), ay (sprung
    mass, dvy + r vx, sign changed), az (sprung mass, sign changed); beta = atan2(vy, vx),
    course = yaw + beta; per wheel (fl fr rl rr = the model's lf rf lr rr): spin, Fx (wheel
    frame, + forward), Fy (wheel frame, + left = -the model's), Fz, slip ratio (= -s: + drive,
    -1 locked), slip angle (the model's, whose positive
    value gives a force to the left); steer (= -delta), applied torque, mu.
    Fields the model lacks: none of them is missing, but position, speeds and yaw are those of
    the whole car while z, vz, ay, az and roll / pitch are the sprung mass's (the model's
    split); there is no separate CoG heave of the whole car."""
    f = np.empty(NX_MODEL)
    aux = np.empty(N_AUX)
    tq = np.empty(4)
    _wheel_torques(x[X_TORQUE], p, tq)
    _eval(x, 0.0, 0.0, tq, p, 1.0, f, aux)
    out = np.empty(N_OUT)
    z0, theta0 = static_attitude(p)
    # (0.0 - v rather than -v: a zero stays +0.0)
    vx = x[X_VX]
    vy = 0.0 - x[X_VY]
    yaw = 0.0 - x[X_PSI]
    out[0] = x[X_SX]
    out[1] = 0.0 - x[X_SY]
    out[2] = z0 - x[X_Z]
    out[3] = x[X_PHI]
    out[4] = theta0 - x[X_THETA]
    out[5] = yaw
    out[6] = vx
    out[7] = vy
    out[8] = 0.0 - x[X_VZ]
    out[9] = math.sqrt(vx * vx + vy * vy)
    out[10] = x[X_PHID]
    out[11] = 0.0 - x[X_THETAD]
    out[12] = 0.0 - x[X_R]
    out[13] = aux[A_AX]
    out[14] = 0.0 - aux[A_AY]
    out[15] = 0.0 - aux[A_AZ]
    beta = math.atan2(vy, vx)
    out[16] = beta
    out[17] = yaw + beta
    for i in range(4):
        out[18 + i] = x[X_WLF + i]
        out[22 + i] = aux[A_FX + i]
        out[26 + i] = 0.0 - aux[A_FY + i]
        out[30 + i] = aux[A_FZ + i]
        out[34 + i] = 0.0 - aux[A_S + i]
        out[38 + i] = aux[A_ALPHA + i]
    out[42] = 0.0 - x[X_DELTA]
    out[43] = x[X_TORQUE]
    out[44] = p[P_MU]
    return out


def outputs_of(x, p):
    """Alias of :func:`vehicle_outputs` (the level-1 module's name)."""
    return vehicle_outputs(x, p)
