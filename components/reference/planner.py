"""The second level's reference: a speed planner that generates the desired trajectory in real
time along a known track, from the friction it is told about, the road-side beacons' limits and
obstacles announced by events (the paper's pro-SiVIC stage generates its reference this way).

    reference:
      type: components.reference.planner:SpeedPlanner
      params: {track: ../data/satory_routiere.yaml, mu: 0.5, v0: 15.0}
      inputs: {limits: beacons/limit}

It publishes the same :class:`components.msgs.Reference` as the recorded reference, so every
controller runs on it unchanged.  The desired point moves along the track's centre line: at tick
k it is at arc length s_k with speed v_k, and

    a_lat  = grip mu g                                   (lateral budget)
    a_brk  = min(ax_brake, brake_grip mu g)              (planned braking)
    v_lim(s) = min(v_max, sqrt(a_lat / |kappa(s)|), the beacons' zone limits, 0 past a stop point)
    v_env(s) = min over s' in [s, s + horizon] of sqrt(v_lim(s')^2 + 2 a_brk (s' - s))
    e_k = v_env(s_k + v_k T_l) - v_k,        T_l = Ts + (a_{k-1} + a_brk)^2 / (2 jerk a_brk)
    a_k = min(e_k / Ts, a_acc sqrt(1 - (kappa v_k^2 / a_lat)^2), sqrt(2 jerk e_k))   if e_k >= 0
          max(-a_brk + catch_up e_k, -a_emg)                         otherwise
          then limited to a_{k-1} +- jerk Ts
    v_{k+1} = max(v_k + a_k Ts, 0),   s_{k+1} = s_k + (v_k + v_{k+1}) Ts / 2

with a_acc = min(ax_accel, accel_grip mu g) and a_emg = max(a_brk, emergency_grip mu g) (what it
may brake when a limit is heard late or the friction drops: within the friction ellipse,
sqrt(a_emg^2 - a_y^2), and at least 0.1 mu g).  T_l looks ahead by what the jerk-limited onset of
braking from the current acceleration loses.  ``grip`` 0.5 and ``brake_grip`` 0.4 keep the combined
demand (about 0.64 mu g at most) inside this plant's effective grip of about 0.82 mu g: a run at
mu = 0.5 or 0.3 asks for no more grip than the road has.  At mu = 1 the profile is the reference
driver's (0.5 g, 4 m/s^2, 2 m/s^2 on this track).

The reference's derivatives are exact for this motion: dv = (v_{k+1} - v_k) / Ts, dpsi = kappa v,
r = kappa v, dr = kappa' v^2 + kappa dv.  The lateral speed (for the flatness controller's z2) is a
linear bicycle's in steady cornering, V_y = r (L_r - m L_f V^2 / (L C_r)), with its time
derivative; the second derivatives of V_y and r are left at 0.  ``yaw_rec`` (the yaw the reports
compare with) is the path's heading minus that sideslip.
With ``geometry: car`` the path's geometry is taken at the point nearest to the measured car
(``measured``) instead of at s_d: e_y becomes the cross-track error, so a car that lags the
desired point (a biased speed sensor, a stop) is not steered towards a point ahead of it.
Tunable during a run (``events:``): ``mu`` (told a new friction), ``stop_ahead`` (an obstacle
appears that many metres ahead of the desired point: stop ``stop_margin`` before it; 0 clears it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from typing import Literal

from dataflow import Component, Input, InputFile, Output

from ..msgs import Reference, SpeedLimit, VehicleState
from .track import G, load_track

__all__ = ["SpeedPlanner"]


class SpeedPlanner(Component):
    """Friction-aware, beacon-aware real-time reference on a known track (module docstring)."""

    @dataclass(frozen=True)
    class Params:
        track: InputFile             # the track file (components.reference.track.load_track)
        mu: float = 1.0              # [-] the friction the planner is told about
        grip: float = 0.5            # [-] lateral demand / (mu g)
        brake_grip: float = 0.4      # [-] planned braking / (mu g), capped by the track's ax_brake
        accel_grip: float = 0.2      # [-] acceleration / (mu g), capped by the track's ax_accel
        emergency_grip: float = 0.7  # [-] the hardest braking it asks for when a limit comes late
        v_max: float = 0.0           # [m/s] speed cap; 0: the track's v_max
        v0: float = 0.0              # [m/s] desired speed at the start
        s0: float = 0.0              # [m] where the desired point starts
        horizon: float = 250.0       # [m] look-ahead of the braking envelope
        stop_ahead: float = 0.0      # [m] an obstacle this far ahead (0: none); set by an event
        stop_margin: float = 5.0     # [m] stop this far before the obstacle
        jerk: float = 10.0           # [m/s^3] how fast the desired acceleration may change
        catch_up: float = 5.0        # [1/s] extra braking per m/s above the envelope
        # the lateral-speed reference of a linear bicycle in steady cornering (for the flatness
        # controller's z2 = m L_f V_y - I_z r); the defaults are that controller's nominal car
        # (the flatness controller's nominal BicycleParams); sideslip: false gives V_y = 0
        sideslip: bool = True
        nominal_mass: float = 1600.0   # [kg]
        nominal_lf: float = 1.10       # [m]
        nominal_lr: float = 1.60       # [m]
        nominal_cr: float = 1.2e5      # [N/rad] rear axle cornering stiffness
        ds: float = 0.25             # [m] planning grid
        # where the path's geometry (x, y, heading, curvature) is taken: "time", the paper's way, at
        # the desired point s_d(t); "car", at the point of the path nearest to the measured car, so
        # that e_y is the cross-track error whatever the car's lag along the path (the speed
        # reference still comes from s_d(t))
        geometry: Literal["time", "car"] = "time"

        def __post_init__(self):
            for k in ("mu", "grip", "brake_grip", "accel_grip", "emergency_grip", "horizon", "ds", "jerk"):
                if getattr(self, k) <= 0.0:
                    raise ValueError(f"{k} must be positive, got {getattr(self, k)}")
            for k in ("v_max", "v0", "stop_ahead", "stop_margin"):
                if getattr(self, k) < 0.0:
                    raise ValueError(f"{k} must be >= 0, got {getattr(self, k)}")

    tunable = frozenset({"mu", "stop_ahead", "v_max", "grip"})

    limits = Input(SpeedLimit, "fifo", doc="what the road-side beacons broadcast (Beacons)")
    measured = Input(VehicleState, doc="the observer's state (used with geometry: car)")
    target = Output(Reference)

    def setup(self) -> None:
        self.track = load_track(self.params.track, ds=self.params.ds)
        tr = self.track
        self._n = len(tr.s) - 1
        self._kappa = tr.kappa[:-1].copy() if tr.closed else tr.kappa.copy()
        # one row per grid point: x, y, psi, kappa, dkappa/ds (linear interpolation per tick)
        self._table = np.column_stack([tr.x, tr.y, tr.psi, tr.kappa, np.gradient(tr.kappa, tr.s)])
        self._turn = float(tr.psi[-1] - tr.psi[0]) if tr.closed else 0.0
        self._window = int(math.ceil(self.params.horizon / tr.ds)) + 1
        self._offsets = np.arange(self._window) * tr.ds
        self._derive()

    def _derive(self) -> None:
        """The constants that depend on the tunable params."""
        p, prof = self.params, self.track.profile
        mu_g = p.mu * G
        self.a_lat = p.grip * mu_g
        self.a_brk = min(prof["ax_brake"], p.brake_grip * mu_g)
        self.a_acc = min(prof["ax_accel"], p.accel_grip * mu_g)
        self.a_emg = max(self.a_brk, p.emergency_grip * mu_g)
        self.a_floor = 0.1 * mu_g    # the least braking it may ask for over the envelope
        v_max = p.v_max or prof["v_max"]
        with np.errstate(divide="ignore"):
            self._v_curv = np.minimum(v_max, np.sqrt(self.a_lat / np.maximum(np.abs(self._kappa), 1e-12)))
        self._v_curv_sq = self._v_curv ** 2
        L = p.nominal_lf + p.nominal_lr
        self._k_us = p.nominal_mass * p.nominal_lf / (L * p.nominal_cr) if p.sideslip else 0.0
        self._lr = p.nominal_lr if p.sideslip else 0.0

    def reset(self) -> None:
        p = self.params
        self.s = float(p.s0)
        self.v = float(p.v0)
        self.zones: dict[tuple[int, float], tuple[float, float, float]] = {}
        self.s_stop = self.s + p.stop_ahead - p.stop_margin if p.stop_ahead > 0 else None
        self._ts = self.period_ns * 1e-9
        self.a = 0.0
        self.s_car: float | None = None

    def on_params(self, old) -> None:
        p = self.params
        self._derive()
        if p.stop_ahead != old.stop_ahead:
            self.s_stop = self.s + p.stop_ahead - p.stop_margin if p.stop_ahead > 0 else None

    # ----- the envelope
    def _grid(self, s: float) -> np.ndarray:
        i0 = int(s // self.track.ds)
        idx = i0 + np.arange(self._window)
        return np.mod(idx, self._n) if self.track.closed else np.clip(idx, 0, self._n)

    def envelope(self, s: float) -> float:
        """[m/s] the highest speed at s from which every limit ahead can be met braking at a_brk."""
        ds = self.track.ds
        s_abs = (s // ds) * ds + self._offsets
        v2 = self._v_curv_sq[self._grid(s)].copy()
        for a, b, lim in self.zones.values():
            m = (s_abs >= a - ds) & (s_abs <= b)
            if m.any():
                np.minimum(v2, lim * lim, out=v2, where=m)
        if self.s_stop is not None:
            v2[s_abs >= self.s_stop] = 0.0
        dist = np.maximum(s_abs - s, 0.0)
        return float(np.sqrt(np.min(v2 + 2.0 * self.a_brk * dist)))

    def geometry(self, s: float) -> tuple[float, float, float, float, float]:
        """(x, y, psi, kappa, dkappa/ds) of the centre line at arc length s (psi over laps)."""
        tr = self.track
        laps = math.floor(s / tr.length) if tr.closed else 0
        u = min(max((s - laps * tr.length) / tr.ds, 0.0), float(self._n))
        i = min(int(u), self._n - 1)
        w = u - i
        a, b = self._table[i], self._table[i + 1]
        x, y, psi, k, dk = (a + w * (b - a)).tolist()
        return x, y, psi + laps * self._turn, k, dk

    def _hear(self, lim: SpeedLimit) -> None:
        L = self.track.length
        base = math.floor(self.s / L) * L if self.track.closed else 0.0
        a, b = base + lim.start, base + lim.end
        if b < self.s - 1.0 and self.track.closed:   # heard just before the lap wraps
            a, b = a + L, b + L
        self.zones[(lim.beacon, round(a, 3))] = (a, b, lim.limit)

    def step(self, now, inputs):
        for smp in inputs.limits:
            self._hear(smp.value)
        s, v, ts = self.s, self.v, self._ts
        self.zones = {k: z for k, z in self.zones.items() if z[1] >= s}
        x, y, psi, kappa, dkappa = self.geometry(s)
        r = min(1.0, kappa * kappa * v ** 4 / (self.a_lat * self.a_lat))
        a_up = self.a_acc * math.sqrt(1.0 - r)
        # the envelope a little ahead: ramping from a to -a_brk at the jerk limit loses
        # (a + a_brk)^2 / (2 jerk) of speed, which the envelope falls by in that lead time
        a_b, jerk = self.a_brk, self.params.jerk
        lead = ts + max(self.a + a_b, 0.0) ** 2 / (2.0 * jerk * a_b)
        v_env = self.envelope(s + v * lead)
        if v <= v_env:    # under the envelope: close the gap, as fast as the road allows, and
            # no faster than the jerk limit can bring the acceleration back to 0 by the envelope
            a_free = min((v_env - v) / ts, a_up, math.sqrt(2.0 * jerk * (v_env - v)))
        else:             # over it (the jerk-limited onset, a late limit): brake and close the gap,
            # within what the friction ellipse leaves beside the bend's lateral acceleration
            ay = kappa * v * v
            a_max = max(math.sqrt(max(self.a_emg ** 2 - ay * ay, 0.0)), self.a_floor)
            a_free = max(-self.a_brk - self.params.catch_up * (v - v_env), -a_max)
        da = self.params.jerk * ts
        a = min(max(a_free, self.a - da), self.a + da)
        v_next = max(v + a * ts, 0.0)
        dv = (v_next - v) / ts
        self.a = dv
        r_d = kappa * v
        dr_d = dkappa * v * v + kappa * dv
        gain = self._lr - self._k_us * v * v          # V_y = r (L_r - m L_f V^2 / (L C_r))
        vy = r_d * gain
        dvy = dr_d * gain - 2.0 * self._k_us * r_d * v * dv
        if self.params.geometry == "car" and inputs.measured is not None:
            m = inputs.measured.value
            s0 = self.track.nearest(m.x, m.y, self.s_car if self.s_car is not None else s)
            for _ in range(2):   # refine the grid point: Newton steps on the tangent's projection
                x0, y0, p0, _, _ = self.geometry(s0)
                s0 += (m.x - x0) * math.cos(p0) + (m.y - y0) * math.sin(p0)
            self.s_car = s0
            x, y, psi, kappa, dkappa = self.geometry(s0)
            r_d = kappa * v
            dr_d = dkappa * v * v + kappa * dv
            vy = r_d * gain
            dvy = dr_d * gain - 2.0 * self._k_us * r_d * v * dv
        ref = Reference(s=s, x=x, y=y, psi=psi, kappa=kappa, dpsi=r_d, v=v, dv=dv, dv_lead=dv,
                        ax=dv, ay=kappa * v * v, vy=vy, dvy=dvy, r=r_d, dr=dr_d,
                        x_rec=x, y_rec=y, yaw_rec=psi - math.atan2(vy, v) if v > 0.5 else psi, valid=True)
        self.s = s + 0.5 * (v + v_next) * ts
        self.v = v_next
        return {"target": ref}
