"""The 10-DoF vehicle plant as a component (a thin adapter over ``components.plant.vehicle_math``).

    vehicle:
      type: components.plant.vehicle:Vehicle10DoF
      params: {mu: 0.7, substeps: 5, vx0: 20.0, vehicle: {mass: 1700.0, delta_max: 0.5}}
      inputs:
        command: {from: controller/command, delay: 1}

Each tick at time ``now`` the component publishes the state *at* ``now`` (stamped ``now``), then
advances the plant to ``now + period`` with the command it holds (``latest``; zero torque and
steer before the first one), in ``substeps`` fixed RK4 steps of period / substeps.  So the
output never depends on the same tick's command, and the state published at tick k+1 is
``vehicle_step(state_k, command_k)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from dataflow import Component, Input, Output

from . import vehicle_math as vm
from ..msgs import Command, VehicleState

__all__ = ["Vehicle10DoF"]

_MAX_SUBSTEP_NS = 2_000_000   # [ns] longest RK4 sub-step the plant is stable with (see vehicle_model)

# VehicleState's fields are the model's output vector, in order (VehicleState.from_array)
assert VehicleState.fields == vm.OUTPUT_FIELDS


def check_substeps(name: str, period_ns: int, substeps: int, max_ns: int) -> None:
    """Raise a one-line ValueError when period / substeps exceeds the plant's stable sub-step."""
    sub_ns = period_ns / substeps
    if sub_ns > max_ns:
        raise ValueError(f"{name}: sub-step of {sub_ns / 1e6:g} ms (period {period_ns / 1e6:g} ms / {substeps} "
                         f"substeps) is longer than the plant's stable {max_ns / 1e6:g} ms: raise substeps")


class Vehicle10DoF(Component):
    """Nonlinear four-wheel plant (the paper's 10-DoF Peugeot 406 model): Dugoff tires with
    combined slip, elastic load transfer, aerodynamic drag, rolling resistance, actuator range
    and rate limits.  See ``components/vehicle_model.py`` for the equations and units."""

    @dataclass(frozen=True)
    class Params:
        mu: float = 1.0          # [-] road friction coefficient
        substeps: int = 5        # RK4 steps per tick (5 ms tick -> 1 kHz plant)
        x0: float = 0.0          # [m] initial global X of the CoG
        y0: float = 0.0          # [m] initial global Y of the CoG
        yaw0: float = 0.0        # [rad] initial heading
        vx0: float = 0.0         # [m/s] initial speed (straight, wheels rolling freely)
        vehicle: vm.VehicleParams = field(default_factory=vm.VehicleParams)  # car, tires, actuator limits

        def __post_init__(self) -> None:
            if self.substeps < 1:
                raise ValueError(f"substeps must be >= 1, got {self.substeps}")
            if self.mu < 0.0:
                raise ValueError(f"mu must be >= 0, got {self.mu}")
            if self.vehicle.mu != vm.VehicleParams.mu:
                raise ValueError("set the road friction with `mu`, not `vehicle.mu`")

    #: an ``events:`` entry may change the road friction and the car (mass, tires, ...) mid-run:
    #: ``setup`` only derives the parameter vector, so the default ``on_params`` keeps the state
    tunable = frozenset({"mu", "vehicle"})

    command = Input(Command, doc="torque [N.m] and road-wheel steer [rad], usually over a delay-1 edge")
    state = Output(VehicleState, doc="ground truth at the tick's time")

    def setup(self) -> None:
        pr = self.params
        check_substeps(self.name, self.period_ns, pr.substeps, _MAX_SUBSTEP_NS)
        self.vehicle_params = dataclasses.replace(pr.vehicle, mu=pr.mu)
        self._p = vm.params_array(self.vehicle_params)
        self._dt = self.period_ns * 1e-9
        self._n = int(pr.substeps)
        # the compiled kernels load now rather than at tick 0 (numba reads its cache at a first call)
        x0 = vm.initial_state(self._p, vx0=pr.vx0)
        vm.outputs_of(vm.vehicle_step(x0, np.zeros(vm.NU), self._p, self._dt, self._n), self._p)

    def reset(self) -> None:
        pr = self.params
        self.x = vm.initial_state(self._p, x0=pr.x0, y0=pr.y0, yaw0=pr.yaw0, vx0=pr.vx0)
        self._u = np.zeros(vm.NU)

    def step(self, now, inputs):
        s = inputs.command
        if s is not None:
            c = s.value
            self._u[vm.UT] = c.torque
            self._u[vm.UD] = c.steer
        msg = VehicleState.from_array(vm.outputs_of(self.x, self._p))
        self.x = vm.vehicle_step(self.x, self._u, self._p, self._dt, self._n)
        return {"state": msg}
