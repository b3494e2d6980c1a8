"""A small closed loop to show the runtime: a first-order plant driven by a PI controller that
tracks a step and a sine.

    y' = (K u - y) / tau                      (the plant, integrated exactly for a held u)
    u  = kp e + ki int e,  e = r - y          (the controller, with clamping anti-windup)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dataflow import Component, Input, Output

from .msgs import Scalar


def first_order_step(y: float, u: float, gain: float, tau: float, dt: float) -> float:
    """Exact zero-order-hold discretisation of tau y' = K u - y over dt [s]."""
    a = math.exp(-dt / tau)
    return a * y + (1.0 - a) * gain * u


class FirstOrderPlant(Component):
    """y' = (gain u - y) / tau; publishes y at the start of each tick, then integrates over it."""

    tunable = frozenset({"gain", "tau"})   # an event may change them mid-run (the state stays)

    @dataclass(frozen=True)
    class Params:
        gain: float = 2.0      # [-]
        tau: float = 0.5       # [s]
        y0: float = 0.0

        def __post_init__(self) -> None:
            if self.tau <= 0:
                raise ValueError(f"tau must be positive, got {self.tau}")

    u = Input(Scalar)
    y = Output(Scalar)

    def reset(self) -> None:
        self.state = self.params.y0

    def step(self, now, inputs):
        u = inputs.u.value.value if inputs.u is not None else 0.0
        out = Scalar(value=self.state)
        self.state = first_order_step(self.state, u, self.params.gain, self.params.tau, self.period_ns / 1e9)
        return {"y": out}


class Setpoint(Component):
    """r(t) = step * [t >= t_step] + amplitude sin(2 pi f t)."""

    @dataclass(frozen=True)
    class Params:
        step: float = 1.0
        t_step: float = 0.5          # [s]
        amplitude: float = 0.2
        frequency: float = 0.5       # [Hz]

    r = Output(Scalar)

    def step(self, now, inputs):
        p = self.params
        t = now / 1e9
        r = (p.step if t >= p.t_step else 0.0) + p.amplitude * math.sin(2 * math.pi * p.frequency * t)
        return {"r": Scalar(value=r)}


class PIController(Component):
    """u = kp e + ki int e with output limits and clamping anti-windup."""

    kind = "pi"
    tunable = frozenset({"kp", "ki"})

    @dataclass(frozen=True)
    class Params:
        kp: float = 1.0
        ki: float = 2.0
        u_min: float = -10.0
        u_max: float = 10.0

    measured = Input(Scalar)
    setpoint = Input(Scalar)
    u = Output(Scalar)

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, now, inputs):
        p = self.params
        if inputs.measured is None or inputs.setpoint is None:
            return {"u": Scalar(value=0.0)}
        e = inputs.setpoint.value.value - inputs.measured.value.value
        dt = self.period_ns / 1e9
        u_free = p.kp * e + p.ki * (self.integral + e * dt)
        u = min(max(u_free, p.u_min), p.u_max)
        if u == u_free:          # integrate only while not saturated
            self.integral += e * dt
        return {"u": Scalar(value=u)}
