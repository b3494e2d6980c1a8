"""The reference driver: pure pursuit on the test track plus a speed PI on its profile.

It drives the nominal plant around :func:`components.reference.track.test_track` at mu = 1 to record the
"actual drive" that stands in for the paper's recorded Peugeot 406 data; the reference generator
then rebuilds the desired trajectory from that recording.

Steering (pure pursuit about the rear axle, plus an understeer feed-forward)::

    L_d = max(lookahead_min, lookahead_time V)
    kappa_pp = 2 sin(a) / L_d          (a: bearing of the look-ahead point from the heading)
    delta = atan(L kappa_pp) + K_us V^2 kappa_pp

Speed (preview of the profile, acceleration feed-forward, drag and rolling resistance)::

    v_ref = v(s + preview_time V),  a_ff = v dv/ds at s + preview
    T = m R (a_ff + kp (v_ref - V) + ki int (v_ref - V)) + R (F_aero + f_roll m g)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from dataflow import Component, Input, InputFile, Output

from ..control.controllers_math import saturate, wrap_angle
from ..msgs import Command, VehicleState
from .track import G, test_track

__all__ = ["ReferenceDriver", "pure_pursuit_steer"]


def pure_pursuit_steer(x_r: float, y_r: float, yaw: float, x_t: float, y_t: float,
                       wheelbase: float) -> tuple[float, float]:
    """(delta [rad], kappa_pp [1/m]) steering the rear axle point (x_r, y_r) through (x_t, y_t)."""
    dx, dy = x_t - x_r, y_t - y_r
    ld = math.hypot(dx, dy)
    if ld < 1e-9:
        return 0.0, 0.0
    a = wrap_angle(math.atan2(dy, dx) - yaw)
    kappa = 2.0 * math.sin(a) / ld
    return math.atan(wheelbase * kappa), kappa


class ReferenceDriver(Component):
    """Pure pursuit + speed PI around the test track (see the module docstring)."""

    @dataclass(frozen=True)
    class Params:
        variant: Literal["normal", "hard"] = "normal"  # track speed profile (0.45 g / 0.8 g)
        track: InputFile | None = None  # a track file (components.reference.track.load_track) instead
        lookahead_min: float = 6.0  # [m]
        lookahead_time: float = 0.5  # [s]
        preview_time: float = 0.3  # [s] speed-profile preview
        understeer_gradient: float = 0.003  # [rad / (m/s^2)] K_us of the nominal plant
        kp: float = 1.0  # [1/s] speed loop
        ki: float = 0.3  # [1/s^2]
        mass: float = 1600.0  # [kg]
        lf: float = 1.10  # [m]
        lr: float = 1.60  # [m]
        r_wheel: float = 0.30  # [m]
        drag_area: float = 0.5 * 1.225 * 0.31 * 2.1  # [kg/m] 1/2 rho Cd A
        f_roll: float = 0.012  # [-]
        torque_min: float = -8000.0  # [N.m]
        torque_max: float = 4000.0  # [N.m]
        steer_max: float = 0.6  # [rad]

        def __post_init__(self):
            if self.lookahead_min <= 0 or self.lookahead_time < 0:
                raise ValueError("lookahead must be positive")

    state = Input(VehicleState, doc="vehicle state (truth or observer)")
    command = Output(Command)

    def setup(self) -> None:
        if self.params.track is not None:
            from .track import load_track
            self.track = load_track(self.params.track)
        else:
            self.track = test_track(self.params.variant)
        self.ts = self.period_ns * 1e-9

    def reset(self) -> None:
        self.s = None  # arc length of the vehicle along the track (laps accumulate)
        self.integral = 0.0

    def step(self, now, inputs):
        if inputs.state is None:
            return None
        p, tr = self.params, self.track
        m = inputs.state.value
        L = p.lf + p.lr
        self.s = tr.nearest(m.x, m.y, self.s)
        v = max(m.vx, 0.0)
        # steering about the rear axle
        x_r = m.x - p.lr * math.cos(m.yaw)
        y_r = m.y - p.lr * math.sin(m.yaw)
        ld = max(p.lookahead_min, p.lookahead_time * v)
        s_t = self.s + ld  # the track point about L_d ahead of the centre of gravity
        delta, kappa = pure_pursuit_steer(x_r, y_r, m.yaw, float(tr.X(s_t)), float(tr.Y(s_t)), L)
        delta += p.understeer_gradient * v * v * kappa
        delta = saturate(delta, -p.steer_max, p.steer_max)
        # speed
        s_p = self.s + p.preview_time * v
        v_ref = float(tr.v_at(s_p))
        a_ff = v_ref * float(tr.dv_ds_at(s_p))
        e = v_ref - m.vx
        resist = p.drag_area * m.vx * abs(m.vx) + p.f_roll * p.mass * G
        torque = p.mass * p.r_wheel * (a_ff + p.kp * e + self.integral) + p.r_wheel * resist
        t_sat = saturate(torque, p.torque_min, p.torque_max)
        if t_sat == torque or (torque > t_sat) != (e > 0):  # conditional integration
            self.integral += self.ts * p.ki * e
        return {"command": Command(torque=t_sat, steer=delta)}
