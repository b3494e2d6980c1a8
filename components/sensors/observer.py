"""pro-SiVIC's observer sensor: the vehicle state as measured, with optional imperfections.

    observer:
      type: components.sensors.observer:Observer
      params: {noise: {position: 0.01, rate: 0.001}, bias: {angle: 0.002}, dropout: 0.01, latency: 2}
      inputs: {truth: vehicle/state}

Sensor faults (issue 6): ``drift`` (a bias that grows by ``drift`` per second), ``frozen`` (the
sensor keeps sending its last value), dropouts in bursts of ``dropout_ticks``, and ``latency``.
All are tunable, so a graph's ``events:`` section switches a fault on and off mid-run::

    events:
      - {name: freeze, at: 60s, set: {observer.frozen: true}}
      - {name: thaw, at: 61s, set: {observer.frozen: false}}

The accelerometer (issue 13): with ``accelerometer: specific_force`` the ``ax``, ``ay``, ``az``
fields are what a strapdown accelerometer at the CoG reads, the specific force in the body frame
(gravity included, turned by the true roll and pitch: :func:`components.sensors.imu_math.specific_force`;
at rest on a flat road az = +g), before the accel group's bias, drift and noise.  The default,
``kinematic``, passes the plant's gravity-free accelerations of the yaw-aligned frame, as before.

Everything is off by default, and then the observer is the identity: it republishes the truth
sample it holds, bit for bit, stamped with the truth's time.  Otherwise, each tick:

1. the held truth sample is measured: for each group of :data:`NOISE_GROUPS`
   (position [m], angle [rad], speed [m/s], rate [rad/s], accel [m/s^2]) every field of the
   group gets ``bias + drift_integral + std * N(0, 1)``, independent per field and per tick
   (derived fields such as ``speed`` or ``course`` are not recomputed from noisy parts); forces,
   slips, actuator values and mu pass untouched.  ``drift_integral`` is 0 at the start and grows
   by ``drift * period`` after every step;
2. the measurement joins a delay line of ``latency`` ticks: what is published at tick k is the
   measurement taken at tick k - latency, as ``Sample(t = its truth time, ...)`` (nothing during
   the first ``latency`` ticks);
3. while ``frozen``, the published value is the last one published before the freeze (a stuck
   sensor: fresh time stamps, stale values; nothing if nothing was published yet);
4. a dropout starts with probability ``dropout`` on a tick not already in one, and lasts
   ``dropout_ticks`` ticks (nothing published).

The observer measures whatever truth it holds each tick it runs: if the plant publishes less
often than the observer steps, a held truth sample is measured again (fresh noise, same ``t``).

Random numbers come from two numpy Generators (noise, dropouts) seeded once in ``reset`` from
the runtime's ``self.seed`` and the ``seed`` param, so a run is reproducible and the noise
sequence does not change when dropouts are switched on.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from dataflow import Component, Input, Output, Sample

from ..msgs import VehicleState
from .imu_math import G, specific_force

__all__ = ["Observer", "Groups", "NOISE_GROUPS"]

#: The observer's noise / bias groups: which VehicleState fields each one applies to.  Forces,
#: slips, actuator values and mu are passed through untouched.
NOISE_GROUPS: dict[str, tuple[str, ...]] = {
    "position": ("x", "y", "z"),                                          # [m]
    "angle": ("roll", "pitch", "yaw", "beta", "course"),                  # [rad]
    "speed": ("vx", "vy", "vz", "speed"),                                 # [m/s]
    "rate": ("roll_rate", "pitch_rate", "yaw_rate",
             "omega_fl", "omega_fr", "omega_rl", "omega_rr"),             # [rad/s]
    "accel": ("ax", "ay", "az"),                                          # [m/s^2]
}

# where each field sits in VehicleState's array form (VehicleState.to_array / from_array)
_INDEX = {n: i for i, n in enumerate(VehicleState.fields)}
_AX, _AZ = _INDEX["ax"], _INDEX["az"]
assert (_INDEX["ay"], _AZ) == (_AX + 1, _AX + 2)


@dataclass(frozen=True)
class Groups:
    """One value per measurement group (see :data:`NOISE_GROUPS`)."""

    position: float = 0.0   # [m]
    angle: float = 0.0      # [rad]
    speed: float = 0.0      # [m/s]
    rate: float = 0.0       # [rad/s]
    accel: float = 0.0      # [m/s^2]

    def __post_init__(self) -> None:
        for f in fields(self):
            if not math.isfinite(getattr(self, f.name)):
                raise ValueError(f"{f.name} must be finite")


class Observer(Component):
    """The observer sensor (see the module docstring)."""

    @dataclass(frozen=True)
    class Params:
        noise: Groups = field(default_factory=Groups)   # Gaussian noise std per group
        bias: Groups = field(default_factory=Groups)    # constant bias per group
        drift: Groups = field(default_factory=Groups)   # bias growth per group, per second
        dropout: float = 0.0     # [-] probability that a dropout starts on a tick
        dropout_ticks: int = 1   # [ticks] how long a dropout lasts
        latency: int = 0         # [ticks] publish the measurement of this many ticks ago
        frozen: bool = False     # the sensor repeats its last published value
        seed: int = 0            # combined with the runtime's seed for this component
        accelerometer: Literal["kinematic", "specific_force"] = "kinematic"   # ax, ay, az: see above
        gravity: float = G       # [m/s^2] for the specific force (the plants' g)

        def __post_init__(self) -> None:
            for f in fields(self.noise):
                if getattr(self.noise, f.name) < 0.0:
                    raise ValueError(f"noise.{f.name} must be >= 0")
            if not 0.0 <= self.dropout <= 1.0:
                raise ValueError(f"dropout must be in [0, 1], got {self.dropout}")
            if self.latency < 0:
                raise ValueError(f"latency must be >= 0, got {self.latency}")
            if self.dropout_ticks < 1:
                raise ValueError(f"dropout_ticks must be >= 1, got {self.dropout_ticks}")
            if self.seed < 0:
                raise ValueError(f"seed must be >= 0, got {self.seed}")
            if not (math.isfinite(self.gravity) and self.gravity > 0.0):
                raise ValueError(f"gravity must be a positive finite number, got {self.gravity}")

    tunable = frozenset({"noise", "bias", "drift", "dropout", "dropout_ticks", "latency", "frozen"})

    truth = Input(VehicleState, doc="the plant's ground truth")
    state = Output(VehicleState, doc="the measured state, stamped with the truth's time")

    def setup(self) -> None:
        pr = self.params
        # noise is drawn for the fields of the groups with a std or a bias (one draw per field)
        idx, std = [], []
        self._bias = np.zeros(len(_INDEX))
        self._drift = np.zeros(len(_INDEX))
        dt = self.period_ns * 1e-9
        for group, names in NOISE_GROUPS.items():
            sd, b, d = getattr(pr.noise, group), getattr(pr.bias, group), getattr(pr.drift, group)
            for n in names:
                if sd != 0.0 or b != 0.0:
                    idx.append(_INDEX[n])
                    std.append(sd)
                self._bias[_INDEX[n]] = b
                self._drift[_INDEX[n]] = d * dt
        self._idx = np.array(idx, dtype=np.intp)
        self._std = np.array(std)
        self._noisy = bool(idx)
        self._drifts = bool(self._drift.any())   # (known here: ndarray.any() a tick cost ~6 % of a SIL tick)
        self._imu = pr.accelerometer == "specific_force"

    def reset(self) -> None:
        seq = np.random.SeedSequence([int(self.seed) & 0xFFFF_FFFF_FFFF_FFFF, self.params.seed])
        noise_seq, drop_seq = seq.spawn(2)
        self._noise_rng = np.random.Generator(np.random.PCG64(noise_seq))
        self._drop_rng = np.random.Generator(np.random.PCG64(drop_seq))
        self._line: deque = deque()
        self._drifted = np.zeros(len(_INDEX))
        self._drifting = False
        self._last = None        # the last published value (what a frozen sensor repeats)
        self._drop_left = 0

    def on_params(self, old) -> None:
        self.setup()             # the arrays of the groups; the drift so far, the delay line and
        # the random streams carry on
    def _measure(self, value: VehicleState) -> VehicleState:
        if not (self._noisy or self._drifting or self._imu):
            return value
        v = value.to_array().copy()
        if self._imu:
            v[_AX:_AZ + 1] = specific_force(value.ax, value.ay, value.az, value.roll, value.pitch,
                                            self.params.gravity)
        if self._noisy:   # (bias + noise) in one sum, as before drift existed: same bits
            v[self._idx] += self._bias[self._idx] + self._std * self._noise_rng.standard_normal(self._idx.size)
        if self._drifting:
            v += self._drifted
        return VehicleState.from_array(v)

    def step(self, now, inputs):
        s = inputs.truth
        pr = self.params
        measured = None if s is None else (s.t, self._measure(s.value))
        if self._drifts:
            self._drifted += self._drift
            self._drifting = True
        if pr.latency or self._line:
            self._line.append(measured)
            if len(self._line) <= pr.latency:
                return None
            while len(self._line) > pr.latency + 1:   # the latency was lowered mid-run
                self._line.popleft()
            measured = self._line.popleft()
        if measured is None:
            return None
        if self._drop_left > 0:
            self._drop_left -= 1
            return None
        if pr.dropout > 0.0 and self._drop_rng.random() < pr.dropout:
            self._drop_left = pr.dropout_ticks - 1
            return None
        t, value = measured
        if pr.frozen:
            if self._last is None:
                return None
            value = self._last
        self._last = value
        return {"state": Sample(t, 0, value)}
