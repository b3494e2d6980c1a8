"""Nonlinear four-wheel vehicle plant: the paper's "10 DoF" Peugeot 406 simulator (pure math).

Degrees of freedom (the paper, Section "Vehicle modeling", after Menhour et al. 2013): body
longitudinal ``vx``, lateral ``vy`` and vertical (heave ``z``, ``vz``) translations, roll
(``phi``, ``p``), pitch (``theta``, ``q``) and yaw (``psi``, ``r``) rotations, and the spin of the
four wheels; plus the global position ``X``, ``Y`` of the centre of gravity (CoG).

The model (every number is in :class:`VehicleParams`):

* **Frames.**  ISO 8855: x forward, y left, z up; yaw and steer positive to the left; roll
  positive when the left side rises (the body leans right in a left turn); pitch positive nose
  down (braking).  ``vx``, ``vy`` are expressed in the horizontal, yaw-aligned frame (roll and
  pitch are small suspension motions that do not rotate the velocity); ``X``, ``Y`` are the
  global position of the CoG, ``z`` the heave of the CoG from its static ride height.
* **Planar motion** (eq. 1 of the paper, four wheels instead of two)::

      m (dvx - r vy) = sum Fx_i - F_aero,    F_aero = 1/2 rho Cd A vx |vx|
      m (dvy + r vx) = sum Fy_i
      Iz dr          = sum (x_i Fy_i - y_i Fx_i)

  with the tire forces rotated from the wheel frame by the steer angle (front wheels only,
  parallel steer: the same angle on both front wheels).
* **Suspension and normal loads** (elastic load transfer, *not* quasi-static): one linear
  spring-damper per corner plus an anti-roll bar per axle; roll and pitch axes at ground level
  (no roll-centre height, no anti-dive / anti-squat geometry), so the whole load transfer goes
  through the springs and the normal load is the static share plus the suspension force change::

      (Ix + m h^2) dp = m h ay + m g h phi + sum y_i dF_i          (roll about the ground axis)
      (Iy + m h^2) dq = -m h ax + m g h theta - sum x_i dF_i       (pitch about the ground axis)
      m dvz           = sum dF_i                                   (heave)
      dF_i = -k_i (z + y_i phi - x_i theta) - c_i (vz + y_i p - x_i q) -/+ K_arb phi / track
      Fz_i = Fz0_i + dF_i  (>= 0; a lifted wheel carries nothing)

  In steady state this gives the quasi-static transfers (m ay h / track laterally, split between
  the axles by roll stiffness; m ax h / L longitudinally) plus the roll/pitch CoG shift terms.
  Unsprung masses are lumped into the body and the tires are rigid vertically (assumptions).
* **Tires**: Dugoff with combined slip (see ``_dugoff``) at each wheel, road friction ``mu``;
  the slip stiffnesses are proportional to the normal load (``cx``, ``cy`` at the static load of
  the corner), so the axle cornering stiffness stays 2 cy under lateral load transfer and the
  saturated force is mu Fz.  The longitudinal slip is a *transient* slip with a relaxation
  length and a carcass damping ``tire_damping`` (Pacejka, Tire and Vehicle Dynamics, ch. 7-8)::

      sigma(kappa) dkappa/dt = (omega R - v_xw) - |v_xw| kappa
      sigma(kappa) = sigma_x / (1 + min(|kappa|, 1) / kappa_relax),   kappa in [-1, KAPPA_MAX]
      kappa_tire = kappa + (tire_damping / cx) (omega R - v_xw - |v_xw| kappa)

  Its steady state is the usual slip ratio (omega R - v_xw) / |v_xw| (drive > 0, locked = -1),
  but there is no division by the speed: the plant is well behaved from rest, and the wheel-spin
  mode, which with the instantaneous slip has the eigenvalue -Cx R^2 / (Iw v) (-9000/s at 1 m/s:
  unusable with explicit steps), becomes a damped mode of natural frequency
  sqrt(Cx R^2 / (Iw sigma_x)) (212 rad/s with the defaults) at every speed.  The relaxation
  length shrinks with the slip (a sliding tread stores no more carcass deflection, as in
  Pacejka's slope-dependent relaxation) so that a car braked to a stop with locked wheels rocks
  back by 2-3 cm (the carcass spring releasing) instead of driving backwards on sigma_x of
  stored "deflection".  The slip angle uses
  tan(alpha) = -v_yw / max(|v_xw|, v_min_slip) (lateral relaxation neglected).
* **Wheels**: ``Iw domega_i = T_drive_i - (T_brake_i + f_roll Fz_i R) tanh(omega_i / omega_eps) - R Fx_i``.
  The total torque input ``T`` [N.m] drives the front wheels (the 406 is front-wheel drive,
  open differential: half each) when positive, and brakes all four when negative, front/rear
  ``brake_front_share`` (0.6 / 0.4).  Brake and rolling-resistance torques oppose the wheel
  spin, regularised by tanh(omega / omega_eps) so that a braked wheel at rest holds instead of
  spinning backwards.  Rolling resistance thus appears at the road as Fx = -f_roll Fz.
* **Actuators**: the commanded torque and road-wheel steer angle are clipped to their ranges and
  rate-limited inside :func:`vehicle_step`, once per sub-step (the applied values are states
  ``ITORQUE``, ``IDELTA`` and are held over the sub-step).  :func:`vehicle_derivative` takes the
  *applied* inputs and does not limit them.
* **Integration**: classic fixed-step RK4 (:func:`vehicle_step`), ``substeps`` steps per call,
  inputs held.  With the relaxation-length tire the fastest modes are the wheel-tire mode
  (a few hundred 1/s), the relaxation of a sliding tire (|v| (1 + 1 / kappa_relax) / sigma_x,
  about 1150/s for a wheel locked at 30 m/s) and the braked wheel at rest (T_brake /
  (Iw omega_eps) = 1200/s at full brake), so RK4 is stable at the 1 ms sub-step of the SIL
  (|lambda| h <= ~1.2, the RK4 limit being 2.8); keep the sub-step <= 1-2 ms.  Everything is
  deterministic: no adaptive step, no randomness, fixed summation order (pairwise left/right,
  so a mirrored manoeuvre gives a mirrored result).

The hot path is compiled with numba (``@njit(cache=True)``): states and params are float64
arrays; :func:`params_array` packs a :class:`VehicleParams`.  Named indices: ``IX``, ``IY``, ...
for the state, ``P_MASS``, ... for the params, ``O_...`` / :data:`OUTPUT_FIELDS` for the outputs.
Units are SI throughout: m, s, kg, N, N.m, rad, rad/s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from ..jit import njit

__all__ = [
    "VehicleParams", "params_array", "initial_state", "vehicle_derivative", "vehicle_step",
    "vehicle_outputs", "outputs_of", "linear_understeer_gradient", "NX", "NU", "N_OUT", "STATE_NAMES",
    "OUTPUT_FIELDS", "WHEELS",
]

WHEELS = ("fl", "fr", "rl", "rr")

# ---------------------------------------------------------------------------------------------
# State vector
# ---------------------------------------------------------------------------------------------
IX = 0          # [m]     global X of the CoG
IY = 1          # [m]     global Y of the CoG
IZ = 2          # [m]     heave of the CoG from the static ride height, + up
IPHI = 3        # [rad]   roll angle, + left side up
ITHETA = 4      # [rad]   pitch angle, + nose down
IPSI = 5        # [rad]   yaw angle (heading), + left (counter-clockwise), not wrapped
IVX = 6         # [m/s]   longitudinal speed (yaw-aligned horizontal frame)
IVY = 7         # [m/s]   lateral speed, + left
IVZ = 8         # [m/s]   heave speed, + up
IP = 9          # [rad/s] roll rate
IQ = 10         # [rad/s] pitch rate
IR = 11         # [rad/s] yaw rate
IW_FL = 12      # [rad/s] wheel spin front left (+ rolling forward)
IW_FR = 13      # [rad/s] wheel spin front right
IW_RL = 14      # [rad/s] wheel spin rear left
IW_RR = 15      # [rad/s] wheel spin rear right
IK_FL = 16      # [-]     transient longitudinal slip front left (+ drive)
IK_FR = 17      # [-]     transient longitudinal slip front right
IK_RL = 18      # [-]     transient longitudinal slip rear left
IK_RR = 19      # [-]     transient longitudinal slip rear right
IDELTA = 20     # [rad]   applied road-wheel steer angle (after limits), + left
ITORQUE = 21    # [N.m]   applied total wheel torque (after limits), + drive / - brake
NX = 22

KAPPA_MAX = 2.0  # [-] upper bound of the transient slip state (wheel spin; Fx >= 0.98 mu Fz there)

STATE_NAMES = ("X", "Y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "p", "q", "r",
               "omega_fl", "omega_fr", "omega_rl", "omega_rr",
               "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr", "delta", "torque")

# Input vector u = [torque, steer]
UT = 0          # [N.m]   total wheel torque, + drive (front) / - brake (all four)
UD = 1          # [rad]   road-wheel steer angle, + left
NU = 2


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleParams:
    """Peugeot 406-like parameters (control-notes.md).  Sourced: wheelbase 2.70 m (= lf + lr),
    curb mass 1360 kg (the instrumented car is heavier).  Everything else is an assumption."""

    # mass and geometry
    mass: float = 1600.0            # [kg] instrumented car # assumption (curb 1360 kg sourced)
    lf: float = 1.10                # [m] CoG to front axle # assumption (lf + lr = 2.70 m sourced)
    lr: float = 1.60                # [m] CoG to rear axle # assumption
    track: float = 1.50             # [m] track width, front and rear # assumption
    h_cg: float = 0.55              # [m] CoG height above the ground # assumption
    ix: float = 550.0               # [kg.m^2] roll inertia about the CoG # assumption
    iy: float = 2600.0              # [kg.m^2] pitch inertia about the CoG # assumption
    iz: float = 2900.0              # [kg.m^2] yaw inertia about the CoG # assumption
    # wheels and tires
    r_wheel: float = 0.30           # [m] effective rolling radius # assumption
    i_wheel: float = 1.0            # [kg.m^2] spin inertia of one wheel (+ its drive line) # assumption
    cx: float = 1.0e5               # [N] longitudinal slip stiffness per tire at its static load (scales with Fz) # assumption
    cy: float = 5.0e4               # [N/rad] cornering stiffness per tire at its static load (axle 1e5) # assumption
    sigma_x: float = 0.2            # [m] longitudinal relaxation length # assumption
    tire_damping: float = 2400.0    # [N.s/m] longitudinal carcass damping (wheel mode zeta ~0.5 at rest) # assumption
    kappa_relax: float = 0.15       # [-] slip at which the relaxation length has halved (sliding tire) # assumption
    # suspension (per corner) and anti-roll bars (per axle)
    k_susp_f: float = 30.0e3        # [N/m] front spring rate at the wheel (~1.3 Hz) # assumption
    k_susp_r: float = 28.0e3        # [N/m] rear spring rate at the wheel (~1.5 Hz) # assumption
    c_susp_f: float = 2500.0        # [N.s/m] front damper at the wheel # assumption
    c_susp_r: float = 2200.0        # [N.s/m] rear damper at the wheel # assumption
    k_arb_f: float = 40.0e3         # [N.m/rad] front anti-roll bar (roll gradient ~4.3 deg/g) # assumption
    k_arb_r: float = 20.0e3         # [N.m/rad] rear anti-roll bar # assumption
    # resistances and environment
    rho_air: float = 1.225          # [kg/m^3] air density (ISA sea level) # assumption
    cd: float = 0.31                # [-] drag coefficient # assumption
    area: float = 2.1               # [m^2] frontal area # assumption
    f_roll: float = 0.012           # [-] rolling-resistance coefficient # assumption
    g: float = 9.81                 # [m/s^2] gravity
    mu: float = 1.0                 # [-] road friction coefficient (1 dry, 0.7 wet, 0.3 snow)
    # drive line and brakes
    brake_front_share: float = 0.6  # [-] share of the brake torque on the front axle # assumption
    omega_eps: float = 2.0          # [rad/s] spin below which brake / rolling torque fade (regularisation) # numerical choice
    v_min_slip: float = 1.0         # [m/s] speed floor in the slip-angle denominator (low-speed guard) # numerical choice
    # actuators (applied inside vehicle_step)
    delta_max: float = 0.6          # [rad] road-wheel steer range +/- # assumption
    delta_rate_max: float = 1.0     # [rad/s] road-wheel steer rate limit # assumption
    torque_max: float = 4000.0      # [N.m] largest drive torque (total at the wheels) # assumption
    torque_min: float = -8000.0     # [N.m] largest brake torque (negative) # assumption
    torque_rate_max: float = 5.0e4  # [N.m/s] torque rate limit (full brake in 0.16 s) # assumption
    steering_ratio: float = 16.0    # [-] steering-wheel angle / road-wheel angle (for conversions) # assumption

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v):
                raise ValueError(f"VehicleParams.{f.name} must be finite, got {v!r}")
        for name in ("mass", "lf", "lr", "track", "ix", "iy", "iz", "r_wheel", "i_wheel", "cx",
                     "cy", "sigma_x", "kappa_relax", "g", "omega_eps", "v_min_slip", "steering_ratio"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"VehicleParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.mu < 0.0:
            raise ValueError(f"VehicleParams.mu must be >= 0, got {self.mu!r}")
        if not 0.0 <= self.brake_front_share <= 1.0:
            raise ValueError("VehicleParams.brake_front_share must be in [0, 1]")
        if not (self.torque_min <= 0.0 <= self.torque_max):
            raise ValueError("VehicleParams: need torque_min <= 0 <= torque_max")
        if self.delta_max < 0.0 or self.delta_rate_max < 0.0 or self.torque_rate_max < 0.0:
            raise ValueError("VehicleParams: actuator ranges and rate limits must be >= 0")

    @property
    def wheelbase(self) -> float:
        """[m] lf + lr."""
        return self.lf + self.lr


# Param indices: the order of the dataclass fields (checked at import below).
P_MASS, P_LF, P_LR, P_TRACK, P_H, P_IX, P_IY, P_IZ = 0, 1, 2, 3, 4, 5, 6, 7
P_R, P_IW, P_CX, P_CY, P_SIGMA, P_TDAMP, P_KRELAX = 8, 9, 10, 11, 12, 13, 14
P_KF, P_KR, P_CF, P_CR, P_ARBF, P_ARBR = 15, 16, 17, 18, 19, 20
P_RHO, P_CD, P_AREA, P_FROLL, P_G, P_MU = 21, 22, 23, 24, 25, 26
P_BRAKE_F, P_OMEGA_EPS, P_VMIN = 27, 28, 29
P_DMAX, P_DRATE, P_TMAX, P_TMIN, P_TRATE, P_STEER_RATIO = 30, 31, 32, 33, 34, 35
NP = 36

_PARAM_INDEX = {
    "mass": P_MASS, "lf": P_LF, "lr": P_LR, "track": P_TRACK, "h_cg": P_H, "ix": P_IX,
    "iy": P_IY, "iz": P_IZ, "r_wheel": P_R, "i_wheel": P_IW, "cx": P_CX, "cy": P_CY,
    "sigma_x": P_SIGMA, "tire_damping": P_TDAMP, "kappa_relax": P_KRELAX, "k_susp_f": P_KF, "k_susp_r": P_KR,
    "c_susp_f": P_CF, "c_susp_r": P_CR, "k_arb_f": P_ARBF, "k_arb_r": P_ARBR, "rho_air": P_RHO,
    "cd": P_CD, "area": P_AREA, "f_roll": P_FROLL, "g": P_G, "mu": P_MU,
    "brake_front_share": P_BRAKE_F, "omega_eps": P_OMEGA_EPS, "v_min_slip": P_VMIN,
    "delta_max": P_DMAX, "delta_rate_max": P_DRATE, "torque_max": P_TMAX, "torque_min": P_TMIN,
    "torque_rate_max": P_TRATE, "steering_ratio": P_STEER_RATIO,
}
assert [f.name for f in dataclasses.fields(VehicleParams)] == sorted(_PARAM_INDEX, key=_PARAM_INDEX.get)
assert len(_PARAM_INDEX) == NP and sorted(_PARAM_INDEX.values()) == list(range(NP))


def params_array(vp: VehicleParams | None = None, **overrides: float) -> np.ndarray:
    """Pack ``vp`` (default :class:`VehicleParams`), with field overrides, into the float64 array
    the compiled functions take (indices ``P_...``)."""
    vp = VehicleParams() if vp is None else vp
    if overrides:
        vp = dataclasses.replace(vp, **overrides)
    return np.array([float(getattr(vp, f.name)) for f in dataclasses.fields(vp)], dtype=np.float64)


def initial_state(p: np.ndarray | VehicleParams | None = None, *, x0: float = 0.0, y0: float = 0.0,
                  yaw0: float = 0.0, vx0: float = 0.0) -> np.ndarray:
    """State at static equilibrium, moving straight at ``vx0`` [m/s] with free-rolling wheels
    (omega = vx0 / R, zero slip), at ``(x0, y0)`` [m] heading ``yaw0`` [rad], actuators at zero."""
    if p is None or isinstance(p, VehicleParams):
        p = params_array(p)
    x = np.zeros(NX)
    x[IX], x[IY], x[IPSI], x[IVX] = x0, y0, yaw0, vx0
    x[IW_FL:IW_RR + 1] = vx0 / p[P_R]
    return x


def linear_understeer_gradient(vp: VehicleParams | None = None) -> float:
    """K [rad/(m/s^2)] of the linear bicycle with axle stiffnesses Cf = Cr = 2 cy:
    K = m / L (lr / Cf - lf / Cr); steady yaw-rate gain r / delta = V / (L + K V^2)."""
    vp = VehicleParams() if vp is None else vp
    c_axle = 2.0 * vp.cy
    return vp.mass / vp.wheelbase * (vp.lr / c_axle - vp.lf / c_axle)


# ---------------------------------------------------------------------------------------------
# Outputs (the order of VehicleState's fields, see components/msgs.py)
# ---------------------------------------------------------------------------------------------
OUTPUT_FIELDS = (
    "x", "y", "z", "roll", "pitch", "yaw",
    "vx", "vy", "vz", "speed", "roll_rate", "pitch_rate", "yaw_rate",
    "ax", "ay", "az", "beta", "course",
    "omega_fl", "omega_fr", "omega_rl", "omega_rr",
    "fx_fl", "fx_fr", "fx_rl", "fx_rr",
    "fy_fl", "fy_fr", "fy_rl", "fy_rr",
    "fz_fl", "fz_fr", "fz_rl", "fz_rr",
    "kappa_fl", "kappa_fr", "kappa_rl", "kappa_rr",
    "alpha_fl", "alpha_fr", "alpha_rl", "alpha_rr",
    "steer", "torque", "mu",
)
N_OUT = len(OUTPUT_FIELDS)
O_X, O_Y, O_Z, O_ROLL, O_PITCH, O_YAW = 0, 1, 2, 3, 4, 5
O_VX, O_VY, O_VZ, O_SPEED, O_P, O_Q, O_R = 6, 7, 8, 9, 10, 11, 12
O_AX, O_AY, O_AZ, O_BETA, O_COURSE = 13, 14, 15, 16, 17
O_OMEGA, O_FX, O_FY, O_FZ, O_KAPPA, O_ALPHA = 18, 22, 26, 30, 34, 38   # + wheel index 0..3
O_STEER, O_TORQUE, O_MU = 42, 43, 44
assert OUTPUT_FIELDS[O_OMEGA] == "omega_fl" and OUTPUT_FIELDS[O_ALPHA + 3] == "alpha_rr"
assert OUTPUT_FIELDS[O_MU] == "mu" and N_OUT == 45


# ---------------------------------------------------------------------------------------------
# Compiled math
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _dugoff(kappa, tan_a, fz, mu, cx, cy):
    """Dugoff tire, combined slip (control-notes.md), slip ratio kappa positive in drive.

    With S = sqrt((Cx kappa)^2 + (Cy tan a)^2) and lambda = mu Fz (1 + kappa) / (2 S):
    f = lambda (2 - lambda) if lambda < 1 else 1;  Fx = Cx kappa / (1 + kappa) f,
    Fy = Cy tan(a) / (1 + kappa) f.  (The notes write it with the braking slip -kappa.)
    In the sliding branch f / (1 + kappa) = mu Fz (2 - lambda) / (2 S), evaluated in that form so
    that a locked wheel (kappa = -1) gives Fx = -mu Fz without 0/0.  |F| <= mu Fz always.
    Returns (Fx, Fy) [N] in the wheel frame."""
    if fz <= 0.0:
        return 0.0, 0.0
    if kappa < -1.0:
        kappa = -1.0            # wheel spinning backwards while moving forward: treat as locked
    sx = cx * kappa
    sy = cy * tan_a
    s = math.sqrt(sx * sx + sy * sy)
    one_k = 1.0 + kappa
    num = mu * fz * one_k        # = 2 S lambda
    if num >= 2.0 * s:           # lambda >= 1: linear (adhesion) branch; here one_k > 0 or s = 0
        if s == 0.0:
            return 0.0, 0.0
        return sx / one_k, sy / one_k
    lam = num / (2.0 * s)
    k = mu * fz * (2.0 - lam) / (2.0 * s)
    return sx * k, sy * k


@njit(cache=True)
def _wheel(xi, yi, cs, sn, vx, vy, r, omega, kap, fz, fz0, t_drive, t_brake, p):
    """One wheel at (xi, yi) [m] from the CoG, steered by the angle whose cos/sin are cs, sn,
    normal load fz [N] (static load fz0).  The slip stiffnesses are proportional to the load
    (cx, cy at the static load).
    Returns (Fx_w, Fy_w, Fx_body, Fy_body, domega, dkappa, kappa_tire, tan_alpha)."""
    rw = p[P_R]
    vxc = vx - r * yi                 # contact point velocity, body frame
    vyc = vy + r * xi
    vxw = vxc * cs + vyc * sn         # ... in the wheel frame
    vyw = vyc * cs - vxc * sn
    avx = abs(vxw)
    vmin = p[P_VMIN]
    tan_a = -vyw / (avx if avx > vmin else vmin)
    us = omega * rw - vxw             # slip velocity [m/s]
    defl_rate = us - avx * kap        # = sigma dkappa/dt  [m/s]
    # relaxation length shrinking with the slip (a sliding tread stores no more deflection),
    # the state kept in [-1, KAPPA_MAX] (locked wheel .. spinning: the force has saturated there)
    ak = abs(kap)
    dkap = defl_rate * (1.0 + (ak if ak < 1.0 else 1.0) / p[P_KRELAX]) / p[P_SIGMA]
    if (kap <= -1.0 and dkap < 0.0) or (kap >= KAPPA_MAX and dkap > 0.0):
        dkap = 0.0
    kt = kap + (p[P_TDAMP] / p[P_CX]) * defl_rate
    load = fz / fz0
    fxw, fyw = _dugoff(kt, tan_a, fz, p[P_MU], p[P_CX] * load, p[P_CY] * load)
    resist = t_brake + p[P_FROLL] * fz * rw
    domega = (t_drive - resist * math.tanh(omega / p[P_OMEGA_EPS]) - rw * fxw) / p[P_IW]
    fxb = fxw * cs - fyw * sn
    fyb = fxw * sn + fyw * cs
    return fxw, fyw, fxb, fyb, domega, dkap, kt, tan_a


@njit(cache=True)
def _eval(x, u, p, dx, out):
    """Fill dx (length NX) with the derivative and, if out has length N_OUT, the outputs."""
    m = p[P_MASS]
    lf = p[P_LF]
    lr = p[P_LR]
    ht = 0.5 * p[P_TRACK]
    h = p[P_H]
    g = p[P_G]
    rw = p[P_R]
    wb = lf + lr

    phi = x[IPHI]
    theta = x[ITHETA]
    z = x[IZ]
    vx = x[IVX]
    vy = x[IVY]
    vz = x[IVZ]
    pr = x[IP]
    qr = x[IQ]
    r = x[IR]
    psi = x[IPSI]

    torque = u[UT]
    delta = u[UD]

    # ---- normal loads: static share + suspension force change (ground-level roll/pitch axes)
    fz0f = 0.5 * m * g * lr / wb
    fz0r = 0.5 * m * g * lf / wb
    kf = p[P_KF]
    kr = p[P_KR]
    cf = p[P_CF]
    cr = p[P_CR]
    arbf = p[P_ARBF] * phi / p[P_TRACK]
    arbr = p[P_ARBR] * phi / p[P_TRACK]
    # corner deflection (up) z_i = z + y_i phi - x_i theta, and its rate
    zf = z - lf * theta
    zr = z + lr * theta
    vzf = vz - lf * qr
    vzr = vz + lr * qr
    dfl = -kf * (zf + ht * phi) - cf * (vzf + ht * pr) - arbf
    dfr = -kf * (zf - ht * phi) - cf * (vzf - ht * pr) + arbf
    drl = -kr * (zr + ht * phi) - cr * (vzr + ht * pr) - arbr
    drr = -kr * (zr - ht * phi) - cr * (vzr - ht * pr) + arbr
    if fz0f + dfl < 0.0:
        dfl = -fz0f
    if fz0f + dfr < 0.0:
        dfr = -fz0f
    if fz0r + drl < 0.0:
        drl = -fz0r
    if fz0r + drr < 0.0:
        drr = -fz0r
    fz_fl = fz0f + dfl
    fz_fr = fz0f + dfr
    fz_rl = fz0r + drl
    fz_rr = fz0r + drr

    # ---- wheel torques: drive on the front (open differential), brake on all four
    if torque >= 0.0:
        td_f = 0.5 * torque
        tb_f = 0.0
        tb_r = 0.0
    else:
        td_f = 0.0
        tb_f = -0.5 * p[P_BRAKE_F] * torque
        tb_r = -0.5 * (1.0 - p[P_BRAKE_F]) * torque

    cs = math.cos(delta)
    sn = math.sin(delta)
    fxw_fl, fyw_fl, fxb_fl, fyb_fl, dw_fl, dk_fl, kt_fl, ta_fl = _wheel(
        lf, ht, cs, sn, vx, vy, r, x[IW_FL], x[IK_FL], fz_fl, fz0f, td_f, tb_f, p)
    fxw_fr, fyw_fr, fxb_fr, fyb_fr, dw_fr, dk_fr, kt_fr, ta_fr = _wheel(
        lf, -ht, cs, sn, vx, vy, r, x[IW_FR], x[IK_FR], fz_fr, fz0f, td_f, tb_f, p)
    fxw_rl, fyw_rl, fxb_rl, fyb_rl, dw_rl, dk_rl, kt_rl, ta_rl = _wheel(
        -lr, ht, 1.0, 0.0, vx, vy, r, x[IW_RL], x[IK_RL], fz_rl, fz0r, 0.0, tb_r, p)
    fxw_rr, fyw_rr, fxb_rr, fyb_rr, dw_rr, dk_rr, kt_rr, ta_rr = _wheel(
        -lr, -ht, 1.0, 0.0, vx, vy, r, x[IW_RR], x[IK_RR], fz_rr, fz0r, 0.0, tb_r, p)

    # ---- planar dynamics (eq. 1 of the paper, four wheels)
    f_aero = 0.5 * p[P_RHO] * p[P_CD] * p[P_AREA] * vx * abs(vx)
    fx_sum = (fxb_fl + fxb_fr) + (fxb_rl + fxb_rr) - f_aero
    fy_sum = (fyb_fl + fyb_fr) + (fyb_rl + fyb_rr)
    mz = (lf * (fyb_fl + fyb_fr) - lr * (fyb_rl + fyb_rr)
          - ht * ((fxb_fl - fxb_fr) + (fxb_rl - fxb_rr)))
    ax = fx_sum / m
    ay = fy_sum / m

    # ---- suspension dynamics
    d_front = dfl + dfr
    d_rear = drl + drr
    m_roll = ht * ((dfl - dfr) + (drl - drr))
    m_pitch = lf * d_front - lr * d_rear
    az = (d_front + d_rear) / m
    dp = (m * h * ay + m * g * h * phi + m_roll) / (p[P_IX] + m * h * h)
    dq = (-m * h * ax + m * g * h * theta - m_pitch) / (p[P_IY] + m * h * h)

    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    dx[IX] = vx * cpsi - vy * spsi
    dx[IY] = vx * spsi + vy * cpsi
    dx[IZ] = vz
    dx[IPHI] = pr
    dx[ITHETA] = qr
    dx[IPSI] = r
    dx[IVX] = ax + r * vy
    dx[IVY] = ay - r * vx
    dx[IVZ] = az
    dx[IP] = dp
    dx[IQ] = dq
    dx[IR] = mz / p[P_IZ]
    dx[IW_FL] = dw_fl
    dx[IW_FR] = dw_fr
    dx[IW_RL] = dw_rl
    dx[IW_RR] = dw_rr
    dx[IK_FL] = dk_fl
    dx[IK_FR] = dk_fr
    dx[IK_RL] = dk_rl
    dx[IK_RR] = dk_rr
    dx[IDELTA] = 0.0
    dx[ITORQUE] = 0.0

    if out.shape[0] == N_OUT:
        out[O_X] = x[IX]
        out[O_Y] = x[IY]
        out[O_Z] = z
        out[O_ROLL] = phi
        out[O_PITCH] = theta
        out[O_YAW] = psi
        out[O_VX] = vx
        out[O_VY] = vy
        out[O_VZ] = vz
        out[O_SPEED] = math.sqrt(vx * vx + vy * vy)
        out[O_P] = pr
        out[O_Q] = qr
        out[O_R] = r
        out[O_AX] = ax
        out[O_AY] = ay
        out[O_AZ] = az
        beta = math.atan2(vy, vx)
        out[O_BETA] = beta
        out[O_COURSE] = psi + beta
        out[O_OMEGA + 0] = x[IW_FL]
        out[O_OMEGA + 1] = x[IW_FR]
        out[O_OMEGA + 2] = x[IW_RL]
        out[O_OMEGA + 3] = x[IW_RR]
        out[O_FX + 0] = fxw_fl
        out[O_FX + 1] = fxw_fr
        out[O_FX + 2] = fxw_rl
        out[O_FX + 3] = fxw_rr
        out[O_FY + 0] = fyw_fl
        out[O_FY + 1] = fyw_fr
        out[O_FY + 2] = fyw_rl
        out[O_FY + 3] = fyw_rr
        out[O_FZ + 0] = fz_fl
        out[O_FZ + 1] = fz_fr
        out[O_FZ + 2] = fz_rl
        out[O_FZ + 3] = fz_rr
        out[O_KAPPA + 0] = kt_fl if kt_fl > -1.0 else -1.0
        out[O_KAPPA + 1] = kt_fr if kt_fr > -1.0 else -1.0
        out[O_KAPPA + 2] = kt_rl if kt_rl > -1.0 else -1.0
        out[O_KAPPA + 3] = kt_rr if kt_rr > -1.0 else -1.0
        out[O_ALPHA + 0] = math.atan(ta_fl)
        out[O_ALPHA + 1] = math.atan(ta_fr)
        out[O_ALPHA + 2] = math.atan(ta_rl)
        out[O_ALPHA + 3] = math.atan(ta_rr)
        out[O_STEER] = delta
        out[O_TORQUE] = torque
        out[O_MU] = p[P_MU]


@njit(cache=True)
def vehicle_derivative(x, u, p):
    """dx/dt [state units / s] for state ``x`` (NX), *applied* inputs ``u`` = [torque N.m, steer
    rad] (no limits applied here) and params ``p`` (:func:`params_array`).  Time-invariant."""
    dx = np.empty(NX)
    _eval(x, u, p, dx, np.empty(0))
    return dx


@njit(cache=True)
def vehicle_outputs(x, u, p):
    """The derived outputs (:data:`OUTPUT_FIELDS`, units as in ``components.msgs.VehicleState``)
    at state ``x`` with applied inputs ``u``: body-frame accelerations of the CoG (kinematic, no
    gravity: ax = dvx - r vy, ay = dvy + r vx, az = dvz), tire forces per wheel in the wheel
    frame, normal loads, slip ratios seen by the tire (clipped to >= -1), slip angles, sideslip
    beta = atan2(vy, vx), course = yaw + beta.  For the state after :func:`vehicle_step`, pass
    ``u = x[[ITORQUE, IDELTA]]`` (see :func:`outputs_of`)."""
    dx = np.empty(NX)
    out = np.empty(N_OUT)
    _eval(x, u, p, dx, out)
    return out


@njit(cache=True)
def outputs_of(x, p):
    """:func:`vehicle_outputs` with the applied actuator values held in the state."""
    u = np.empty(NU)
    u[UT] = x[ITORQUE]
    u[UD] = x[IDELTA]
    return vehicle_outputs(x, u, p)


@njit(cache=True)
def actuator_limit(cmd, prev, lo, hi, rate_dt):
    if cmd > hi:
        cmd = hi
    elif cmd < lo:
        cmd = lo
    d = cmd - prev
    if d > rate_dt:
        d = rate_dt
    elif d < -rate_dt:
        d = -rate_dt
    return prev + d


@njit(cache=True)
def vehicle_step(x, u, p, dt, substeps):
    """Advance state ``x`` by ``dt`` [s] with ``substeps`` RK4 steps of dt / substeps under the
    *commanded* inputs ``u`` = [torque N.m, steer rad] (held over the call).  At the start of
    every sub-step the command is clipped to [torque_min, torque_max], [-delta_max, delta_max]
    and rate-limited from the applied value in the state; the applied value is then held over the
    sub-step.  Returns the new state (``x`` is not modified)."""
    n = substeps if substeps > 0 else 1
    hs = dt / n
    y = x.copy()
    ua = np.empty(NU)
    k1 = np.empty(NX)
    k2 = np.empty(NX)
    k3 = np.empty(NX)
    k4 = np.empty(NX)
    tmp = np.empty(NX)
    none = np.empty(0)
    dmax = p[P_DMAX]
    for _ in range(n):
        y[ITORQUE] = actuator_limit(u[UT], y[ITORQUE], p[P_TMIN], p[P_TMAX], p[P_TRATE] * hs)
        y[IDELTA] = actuator_limit(u[UD], y[IDELTA], -dmax, dmax, p[P_DRATE] * hs)
        ua[UT] = y[ITORQUE]
        ua[UD] = y[IDELTA]
        _eval(y, ua, p, k1, none)
        for i in range(NX):
            tmp[i] = y[i] + 0.5 * hs * k1[i]
        _eval(tmp, ua, p, k2, none)
        for i in range(NX):
            tmp[i] = y[i] + 0.5 * hs * k2[i]
        _eval(tmp, ua, p, k3, none)
        for i in range(NX):
            tmp[i] = y[i] + hs * k3[i]
        _eval(tmp, ua, p, k4, none)
        for i in range(NX):
            y[i] = y[i] + (hs / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y
