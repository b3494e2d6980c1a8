"""The desired trajectory rebuilt from a recorded drive, as the paper does (section "Lateral
deviation calculation", eqs. 'corbure' and 'Model_trajectory') (pure math; the component
is :mod:`components.reference.recorded`).

    s = int V_x dt,  rho_d = a_y / V_x^2,  psi_d = psi_0 + int rho_d ds,
    x_d = x_0 + int cos(psi_d) ds,  y_d = y_0 + int sin(psi_d) ds,

indexed by the recording's time.  psi_d is a course angle (yaw differs from it by the sideslip),
and the rebuilt path is not exactly the recorded one (it misses the -a_x sin(beta) / V^2 term of
the curvature and drifts by about 1 m per km on a gentle drive): controllers track the rebuilt
reference; the recorded x, y, yaw ride along for reporting.

Integration: cumulative trapezoid on the recording's samples (second order; at 5 ms and 20 m/s the
error on a 40 m circle is below 1e-4 m per lap).  Derivatives of the recorded signals (dV_d/dt,
and V_y, r with their first and second derivatives for the flatness controller's z2 reference)
by Savitzky-Golay differentiation (``deriv_window`` samples, polynomial order 3), or central
differences when ``deriv_window`` < 5.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from ..msgs import Reference
from ..signal_math import savgol_filter

__all__ = ["ReferenceTrajectory", "rebuild_reference", "reference_from_states"]


_SIGNALS = [f for f in Reference.fields if f != "valid"]


def _deriv(y: np.ndarray, dt: float, order: int, window: int) -> np.ndarray:
    if len(y) < 3:
        return np.zeros_like(y)
    if window >= 5 and len(y) >= window:
        w = window if window % 2 == 1 else window + 1
        return savgol_filter(y, w, 3, deriv=order, delta=dt)
    d = np.gradient(y, dt)
    return d if order == 1 else np.gradient(d, dt)


def _cumtrapz(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))
    return out


@dataclass
class ReferenceTrajectory:
    """Arrays on the recording's time grid (t in seconds); :meth:`at` interpolates."""

    t: np.ndarray
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    dpsi: np.ndarray
    v: np.ndarray
    dv: np.ndarray
    dv_lead: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    vy: np.ndarray
    dvy: np.ndarray
    ddvy: np.ndarray
    r: np.ndarray
    dr: np.ndarray
    ddr: np.ndarray
    x_rec: np.ndarray
    y_rec: np.ndarray
    yaw_rec: np.ndarray
    torque_rec: np.ndarray
    steer_rec: np.ndarray

    def __post_init__(self) -> None:
        # one (n, signals) array: one interpolation weight for all signals (built here, not on
        # the first tick: a realtime run's tick 0 would pay its milliseconds)
        self._table = np.column_stack([getattr(self, n) for n in _SIGNALS])
        self._times = self.t.tolist()   # (bisect on floats: numpy's searchsorted wrapper was ~2 % of a SIL tick)

    def at(self, t: float) -> dict[str, float]:
        """Values at time t [s] (linear interpolation; held at the ends; 'valid' says which)."""
        row, valid = self._row(t)
        out = dict(zip(_SIGNALS, row))
        out["valid"] = valid
        return out

    def message_at(self, t: float) -> Reference:
        """:meth:`at` as a :class:`Reference` (a component's tick: no dict of 22 values)."""
        row, valid = self._row(t)
        row.append(valid)
        return Reference.from_values(row)

    def _row(self, t: float) -> tuple[list[float], bool]:
        """The signals at t [s], in :data:`_SIGNALS` order, and whether t is inside the recording."""
        table = self._table
        tt = self.t
        n = len(tt)
        if t <= tt[0]:
            row = table[0]
        elif t >= tt[-1]:
            row = table[-1]
        else:
            i = bisect.bisect_right(self._times, t) - 1   # = searchsorted(tt, t, side="right") - 1
            i = min(max(i, 0), n - 2)
            w = (t - tt[i]) / (tt[i + 1] - tt[i])
            row = table[i] if w == 0.0 else table[i] + w * (table[i + 1] - table[i])
        return row.tolist(), bool(tt[0] <= t <= tt[-1])


def rebuild_reference(t, vx, ay, *, x0: float = 0.0, y0: float = 0.0, psi0: float = 0.0,
                      ax=None, vy=None, r=None, x_rec=None, y_rec=None, yaw_rec=None,
                      torque_rec=None, steer_rec=None, deriv_window: int = 9,
                      v_min: float = 0.5, lead: float = 0.0) -> ReferenceTrajectory:
    """The paper's reference from recorded V_x [m/s] and a_y [m/s^2] sampled at times t [s].

    x0, y0, psi0: initial position and course (the paper's s_0 initial condition; use the
    recording's first position and course to compare in the recording's frame).  Curvature is set
    to 0 where V_x < v_min (standstill: a_y / V_x^2 undefined).  ``dv_lead`` is dV_x,d/dt read
    ``lead`` seconds ahead (held at the end).
    """
    t = np.asarray(t, dtype=float)
    vx = np.asarray(vx, dtype=float)
    ay = np.asarray(ay, dtype=float)
    n = len(t)
    if n < 2 or vx.shape != t.shape or ay.shape != t.shape:
        raise ValueError("t, vx and ay must be arrays of one length >= 2")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t must increase strictly")
    dt = float(np.median(np.diff(t)))

    def opt(a):
        return np.zeros(n) if a is None else np.asarray(a, dtype=float)

    s = _cumtrapz(vx, t)
    moving = np.abs(vx) >= v_min
    kappa = np.where(moving, ay / np.where(moving, vx * vx, 1.0), 0.0)  # eq. 'corbure'
    psi = psi0 + _cumtrapz(kappa, s)  # eq. 'Model_trajectory'
    x = x0 + _cumtrapz(np.cos(psi), s)
    y = y0 + _cumtrapz(np.sin(psi), s)
    vy_a, r_a = opt(vy), opt(r)
    dv = _deriv(vx, dt, 1, deriv_window)
    return ReferenceTrajectory(
        t=t, s=s, x=x, y=y, psi=psi, kappa=kappa, dpsi=kappa * vx, v=vx,
        dv=dv, dv_lead=np.interp(t + lead, t, dv), ax=opt(ax), ay=ay,
        vy=vy_a, dvy=_deriv(vy_a, dt, 1, deriv_window), ddvy=_deriv(vy_a, dt, 2, deriv_window),
        r=r_a, dr=_deriv(r_a, dt, 1, deriv_window), ddr=_deriv(r_a, dt, 2, deriv_window),
        x_rec=opt(x_rec), y_rec=opt(y_rec), yaw_rec=opt(yaw_rec),
        torque_rec=opt(torque_rec), steer_rec=opt(steer_rec),
    )


def reference_from_states(samples, *, origin: str = "recorded", deriv_window: int = 9,
                          lead: float = 0.0) -> ReferenceTrajectory:
    """The reference rebuilt from recorded ``VehicleState`` samples (t in ns, as a log gives).

    origin "recorded": start at the recording's first position and course (compare in its
    frame); "zero": the paper's s_0 convention, x_d = y_d = psi_d = 0 at the start.
    """
    if len(samples) < 2:
        raise ValueError(f"a recorded drive needs at least 2 samples, got {len(samples)}")
    t = np.array([s.t for s in samples], dtype=float) * 1e-9
    v = [s.value for s in samples]
    col = lambda name: np.array([getattr(m, name) for m in v], dtype=float)  # noqa: E731
    if origin == "recorded":
        x0, y0 = v[0].x, v[0].y
        psi0 = v[0].yaw + (math.atan2(v[0].vy, v[0].vx) if v[0].vx > 0.5 else 0.0)
    elif origin == "zero":
        x0 = y0 = psi0 = 0.0
    else:
        raise ValueError(f"origin must be 'recorded' or 'zero', got {origin!r}")
    return rebuild_reference(
        t, col("vx"), col("ay"), x0=x0, y0=y0, psi0=psi0, ax=col("ax"), vy=col("vy"),
        r=col("yaw_rate"), x_rec=col("x"), y_rec=col("y"), yaw_rec=col("yaw"),
        torque_rec=col("torque"), steer_rec=col("steer"), deriv_window=deriv_window, lead=lead)
