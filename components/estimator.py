"""The algebraic estimator of F1 (longitudinal, nu = 1) and F2 (lateral, nu = 2) as a component.

Ultra-local models (paper eqs. 'MFC_LLVC2_1' and 'MFC_LLVC2_2'), in the controllers' units:

    dz1  = F1 + alpha1 u1,   z1 = V_x [m/s],  u1 = wheel torque [kN.m]
    ddz2 = F2 + alpha2 u2,   z2 = e_y [m],    u2 = road-wheel angle [deg]

The math is :class:`components.estimation.RecursiveFEstimator` (exact for zero-order-held inputs;
window tau -> N = round(tau / Ts) samples).  Per tick k the estimator takes z_k from the measured
state and the desired reference (e_y is computed exactly as the controller does: the same
float operations as :func:`components.control.path_errors`), and the input held over
[t_{k-1}, t_k]:

- ``input_source: command`` (default): the controller's command that arrives here over a delay-1
  edge, i.e. u_{k-1}, optionally delayed by ``input_delay_long`` / ``input_delay_lat`` more ticks;
- ``input_source: measured``: the applied actuator values that the state reports (``torque``,
  ``steer`` fields of ``VehicleState``: after the plant's clipping and rate limits).

Alignment note: ``Vehicle10DoF`` publishes its state, then integrates over its tick with the
command it holds (u_{k-1} over [t_k, t_{k+1}]), so the input truly held over [t_{k-1}, t_k] is
u_{k-2} (delay 1, or ``input_source: measured``).  Measured on the 10-DoF plant over the 1.3 km
drive at mu = 1 (paper gains): laterally the unaligned u_{k-1} is better (11.6 cm against 15.8 cm
on the 0.66 g drive; the one-tick lead acts like a prediction over the loop's transport delay);
longitudinally the aligned u_{k-2} is better (the torque ramps at the actuator's rate limit through
brake / drive transitions, and a one-tick misalignment of a ramp reads as a jump of F): with the
10 ms speed preview of the reference, 0.091 against 0.100 km/h of peak speed error at
tau_long = 25 ms, 0.091 against 0.22 km/h at 15 ms.  Hence the defaults ``input_delay_long: 1``,
``input_delay_lat: 0``.

The alphas must be the controller's (the controller checks and fails on a mismatch).

Per-step cost: the fields used are unpacked from the input messages' bytes in one go each
(:func:`field_reader`), the
two estimator updates run in one compiled kernel call each (bit-identical to the NumPy form, see
:mod:`components.estimation`) and the output message is packed directly (:func:`message_maker`).
"""

from __future__ import annotations

import struct
from collections import deque
from math import cos, sin
from dataclasses import dataclass
from typing import Any, Callable, Literal

from dataflow import Component, Input, Message, Output

from .control import DEG_PER_RAD, NM_PER_KNM
from .estimation import RecursiveFEstimator, _update_kernel
from .msgs import Command, VehicleState
from .reference import Reference

__all__ = ["FEstimate", "AlgebraicEstimator", "message_maker", "field_reader"]


class FEstimate(Message):
    """Estimates of F for both ultra-local models, with what they were computed from."""

    f1: float = 0.0  # [m/s^2] F1 of dz1 = F1 + alpha1 u1 (u1 in kN.m)
    f2: float = 0.0  # [m/s^2] F2 of ddz2 = F2 + alpha2 u2 (u2 in deg)
    z1: float = 0.0  # [m/s] V_x used
    z2: float = 0.0  # [m] e_y used
    u1: float = 0.0  # [kN.m] input held over the last interval
    u2: float = 0.0  # [deg] input held over the last interval
    alpha1: float = 0.0  # [m/s^2 per kN.m]
    alpha2: float = 0.0  # [m/s^2 per deg]
    valid1: bool = False  # window full (N1 + 1 samples)
    valid2: bool = False


def message_maker(cls: type[Message]) -> Callable[..., Message]:
    """``make(*values)``: the message of type ``cls`` with these field values (all of them, in
    field order), equal to ``cls(**dict(zip(cls.fields, values)))`` without its per-call keyword
    handling.  The values must have the fields' Python types (float / int / bool): the decoded
    values are primed with them, so a consumer's first field access does not unpack the bytes.
    Checked against the regular constructor once; if the message internals ever differ, it is
    the regular constructor."""
    fields = cls.fields
    header = cls().to_bytes()[:4]
    pack = cls._struct.pack
    new = object.__new__

    def make(*vals: Any) -> Message:
        m = new(cls)
        m._raw = header + pack(*vals)
        m._vals = vals
        return m

    def slow(*vals: Any) -> Message:
        return cls(**dict(zip(fields, vals)))

    probe = tuple({"float64": -1.25, "int64": 3, "bool": True}[t] for t in cls.field_types)
    try:
        a, b = make(*probe), slow(*probe)
        ok = a == b and a.to_bytes() == b.to_bytes() and a.values() == type(b).from_bytes(b.to_bytes()).values()
    except Exception:
        ok = False
    return make if ok else slow


_CODES = {"float64": ("d", 8), "int64": ("q", 8), "bool": ("?", 1)}


def field_reader(cls: type[Message], names: tuple[str, ...]) -> Callable[[Message], tuple]:
    """``read(msg)``: the tuple of the named fields (in field order) of a ``cls`` message, unpacked
    straight from its fixed-layout bytes (XCDR1: 4-byte header, each field aligned to its size)
    with one struct that skips the others: cheaper than decoding all the fields of a wide
    message (``VehicleState`` has 45) to read five.  Checked against attribute access once; if
    the layout ever differs, it reads the attributes."""
    offsets, off = {}, 0
    for n, t in zip(cls.fields, cls.field_types):
        code, size = _CODES[t]
        off += (-off) % size
        offsets[n] = (off, code, size)
        off += size
    if list(names) != sorted(names, key=lambda n: offsets[n][0]):
        raise ValueError(f"{cls.__name__}: fields {names} not in field order")
    fmt, cur = "<4x", 0
    for n in names:
        o, code, size = offsets[n]
        fmt += (f"{o - cur}x" if o > cur else "") + code
        cur = o + size
    unpack = struct.Struct(fmt).unpack_from

    def read(msg: Message) -> tuple:
        return unpack(msg.to_bytes())

    def slow(msg: Message) -> tuple:
        return tuple(getattr(msg, n) for n in names)

    probe = cls(**{n: {"float64": 0.5 + i, "int64": i, "bool": i % 2 == 1}[t]
                   for i, (n, t) in enumerate(zip(cls.fields, cls.field_types))})
    try:
        ok = read(probe) == slow(probe)
    except Exception:
        ok = False
    return read if ok else slow


_fe = message_maker(FEstimate)
_read_state = field_reader(VehicleState, ("x", "y", "vx", "steer", "torque"))
_read_ref = field_reader(Reference, ("x", "y", "psi"))
_CT, _CS = (Command.fields.index(n) for n in ("torque", "steer"))


class AlgebraicEstimator(Component):
    """F1 and F2 by the algebraic estimators of the paper (signs of the control notes)."""

    @dataclass(frozen=True)
    class Params:
        tau_long: float = 0.025  # [s] window of the nu = 1 estimator (docs/results.md: tau sweep)
        tau_lat: float = 0.015  # [s] window of the nu = 2 estimator (noise-free best; noise gain vs lag)
        alpha_long: float = 1.5  # [m/s^2 per kN.m] must equal the controller's
        alpha_lat: float = 1.95  # [m/s^2 per deg] must equal the controller's
        input_source: Literal["command", "measured"] = "command"
        input_delay_long: int = 1  # [ticks] extra delay of the torque command (input_source: command)
        input_delay_lat: int = 0  # [ticks] extra delay of the steering command (input_source: command)
        rebase_every: int = 64  # [steps] re-basing of the held-input integrals

        def __post_init__(self):
            if self.tau_long <= 0 or self.tau_lat <= 0:
                raise ValueError("tau_long and tau_lat must be positive [s]")
            if self.alpha_long == 0 or self.alpha_lat == 0:
                raise ValueError("alphas must be non-zero")
            if self.input_delay_long < 0 or self.input_delay_lat < 0:
                raise ValueError("input_delay_long and input_delay_lat must be >= 0")

    measured = Input(VehicleState, doc="observed vehicle state")
    desired = Input(Reference, doc="desired trajectory (for z2 = e_y)")
    command = Input(Command, doc="the controller's command, over a delay-1 edge")
    f = Output(FEstimate)

    def setup(self) -> None:
        p = self.params
        self.ts = self.period_ns * 1e-9
        # fail early on a window shorter than the polynomial order
        RecursiveFEstimator(1, self.ts, p.tau_long, p.alpha_long)
        RecursiveFEstimator(2, self.ts, p.tau_lat, p.alpha_lat)
        self._alphas = (float(p.alpha_long), float(p.alpha_lat))
        self._measured_input = p.input_source == "measured"

    def reset(self) -> None:
        p = self.params
        self.est1 = RecursiveFEstimator(1, self.ts, p.tau_long, p.alpha_long, p.rebase_every)
        self.est2 = RecursiveFEstimator(2, self.ts, p.tau_lat, p.alpha_lat, p.rebase_every)
        self._cmd1: deque = deque([0.0] * p.input_delay_long, maxlen=p.input_delay_long + 1)
        self._cmd2: deque = deque([0.0] * p.input_delay_lat, maxlen=p.input_delay_lat + 1)

    def _held_input(self, inputs, m: tuple) -> tuple[float, float]:
        """(u1 [kN.m], u2 [deg]) held over the last interval (m: x, y, vx, steer, torque of the
        measured state)."""
        if self._measured_input:
            return m[4] / NM_PER_KNM, m[3] * DEG_PER_RAD
        c = inputs.command
        if c is not None:
            cv = c.value.values()
            u1, u2 = cv[_CT] / NM_PER_KNM, cv[_CS] * DEG_PER_RAD
        else:
            u1 = u2 = 0.0
        q = self._cmd1
        if q.maxlen > 1:
            q.append(u1)
            u1 = q[0]
        q = self._cmd2
        if q.maxlen > 1:
            q.append(u2)
            u2 = q[0]
        return u1, u2

    def step(self, now, inputs):
        ms, ds = inputs.measured, inputs.desired
        if ms is None or ds is None:
            return None
        m, d = _read_state(ms.value), _read_ref(ds.value)
        # z2 = e_y exactly as components.control.path_errors computes it (the controller's)
        psi = d[2]
        z2 = -sin(psi) * (m[0] - d[0]) + cos(psi) * (m[1] - d[1])
        z1 = m[2]
        u1, u2 = self._held_input(inputs, m)
        e1, e2 = self.est1, self.est2
        f1 = _update_kernel(e1._st, z1, u1)
        if f1 != f1:          # not ready, re-basing, or NaN (see RecursiveFEstimator.update)
            f1 = e1._finish(f1)
        e1.last = f1
        f2 = _update_kernel(e2._st, z2, u2)
        if f2 != f2:
            f2 = e2._finish(f2)
        e2.last = f2
        a1, a2 = self._alphas
        if f1 is None or f2 is None:
            return {"f": _fe(0.0 if f1 is None else f1, 0.0 if f2 is None else f2, z1, z2, u1, u2,
                             a1, a2, f1 is not None, f2 is not None)}
        return {"f": _fe(f1, f2, z1, z2, u1, u2, a1, a2, True, True)}
