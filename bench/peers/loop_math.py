"""The loop every peer program runs: components/demo.py's FirstOrderPlant, Setpoint and
PIController with their default parameters at a 1 ms period, as plain functions (no dataflow
import, so any interpreter with the peer installed runs it)."""

from __future__ import annotations

import math

DT = 0.001          # [s] the period


def plant(y: float, u: float, gain: float = 2.0, tau: float = 0.5) -> float:
    """tau y' = gain u - y over one period, u held (demo.first_order_step)."""
    a = math.exp(-DT / tau)
    return a * y + (1.0 - a) * gain * u


def setpoint(t: float) -> float:
    return (1.0 if t >= 0.5 else 0.0) + 0.2 * math.sin(2 * math.pi * 0.5 * t)


class PI:
    """u = kp e + ki int e, clamped, integrating only while not saturated (demo.PIController)."""

    def __init__(self, kp: float = 1.0, ki: float = 2.0, u_min: float = -10.0, u_max: float = 10.0):
        self.kp, self.ki, self.u_min, self.u_max = kp, ki, u_min, u_max
        self.integral = 0.0

    def step(self, y: float, r: float) -> float:
        e = r - y
        u_free = self.kp * e + self.ki * (self.integral + e * DT)
        u = min(max(u_free, self.u_min), self.u_max)
        if u == u_free:
            self.integral += e * DT
        return u
