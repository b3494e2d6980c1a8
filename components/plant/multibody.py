"""The CommonRoad multi-body plant behind the ports of ``vehicle`` (the paper's second simulation
level; a thin adapter over ``components.plant.multibody_math``).

    vehicle:
      type: components.plant.multibody:VehicleMB
      params: {mu: 0.7, vx0: 20.0, vehicle_set: 2, mass: 1600.0}
      inputs:
        command: {from: controller/command, delay: 1}

The model is commonroad-vehicle-models' ``vehicle_dynamics_mb`` (BSD-3-Clause, TU Munich; 29
states: sprung mass with roll, pitch, heave and lateral motion, two unsprung axles with roll,
heave and lateral motion, compliant joints, four wheel spins; PAC2002 tires with combined slip
and camber), transcribed to numba and checked against the library (see the model module for the
license, the frames and the quirks).  Timing as ``components.plant.vehicle:Vehicle10DoF``: each tick at
``now`` the component publishes the state *at* ``now``, then advances the plant to
``now + period`` with the command it holds (``latest``; zero before the first one).

The wrapper, around the library's inputs (steering *rate*, longitudinal *acceleration*):

* Steering: the commanded road-wheel angle [rad, ISO + left] is clipped to +-``delta_max`` and
  reached at ``delta_rate_max`` (level 1's actuator); every RK4 sub-step feeds the model the
  steering rate (target - delta) / h, within that rate, so the model's steering state lands on
  the command as fast as the actuator allows.  The library's own +-0.4 rad/s limit is not used.
* Torque: the total wheel torque [N.m] is clipped and rate-limited as in level 1 and applied as
  wheel torques in the model's wheel equations (instead of its ``m R_w a`` conversion and its
  acceleration limits): a drive torque on the front wheels (``drive_front_share``, the Command's
  contract; set 2 itself is rear-wheel drive), a brake torque on all four (``brake_front_share``,
  default the set's ``T_sb``).  Plus aerodynamic drag and rolling resistance (level 1's values),
  which the library lacks.
* Low speed and the wheel-spin sign: locked wheels are held at zero spin (Coulomb); instead of
  the library's switch to a kinematic model below 0.1 m/s (which brakes through zero into
  reverse and divides by zero there), the dynamic model runs at every speed with the slip
  denominators floored at ``v_slip_min``, so a braked car stops and stays stopped; the number
  of sub-steps grows where the wheel mode is stiff (about 1/speed), from ``substeps`` up to
  ``max_substeps``, chosen from the state at the start of each tick (deterministic).
* Roll-over: the model has no bump stops and rolls over near 1.1 g at mu = 1 (its tires give
  more than that); the step raises ``RuntimeError`` when the roll passes 1 rad or the state is
  not finite, rather than publishing NaN.

Every ``VehicleState`` field is filled (``vehicle_mb_model.vehicle_outputs``): pose, speeds and
yaw of the whole car; z, vz, roll, pitch and ay, az of the sprung mass (the model has no separate
heave of the whole car's CoG); per wheel spin, tire forces in the wheel frame, normal load, slip
ratio and slip angle; applied steer and torque; mu.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dataflow import Component, Input, Output

from . import multibody_math as mm
from ..msgs import Command, VehicleState
from .vehicle import check_substeps
from .vehicle_math import OUTPUT_FIELDS

__all__ = ["VehicleMB"]

_MAX_SUBSTEP_NS = 2_000_000   # [ns] longest RK4 sub-step (mu = 0.3 hard braking wants 1-2 ms)
LAMBDA_H = 1.0                # |lambda| h the adaptive sub-steps keep on the wheel-spin mode
ROLLOVER_ROLL = 1.0           # [rad] roll beyond which the step stops the run (the car is on its side)

# vehicle_outputs fills VehicleState's fields in order (level 1's OUTPUT_FIELDS)
assert VehicleState.fields == OUTPUT_FIELDS and len(OUTPUT_FIELDS) == mm.N_OUT


class VehicleMB(Component):
    """CommonRoad multi-body plant (29 states, PAC2002 tires) with the ports of Vehicle10DoF.

    Parameter set: CommonRoad vehicle 2 (BMW 320i) by default, the closest of the three to the
    paper's Peugeot 406 (a mid-size saloon) where the plant's response depends on it: wheelbase
    2.58 m (406: 2.70; Ford Escort 2.39, VW Vanagon 2.47), which sets the yaw-rate gain of this
    nearly neutral-steering model (V / L), length 4.51 m (4.555), CoG height 0.57 m (0.55
    assumed; the Vanagon's 0.75 is a van's).  Set 1 (Ford Escort) is closer in layout: front
    drive and 63 % of the load on the front axle (406 assumed: 59 %; set 2: 55 %), CoG 0.56 m;
    but its wheelbase is 11 % short; it is one param away (``vehicle_set: 1``).  The set's own
    mass, 1093 kg, is overridden by the level-1 1600 kg (``mass``), which scales the whole car
    (masses, inertias, suspension and tire vertical rates: the set's frequencies, damping and
    roll gradient at 1600 kg).  Its rear-wheel drive is replaced by the Command's front drive."""

    #: params a graph event may change mid-run (the dynamic state stays, see :meth:`on_params`)
    tunable = frozenset({"mu", "mass", "cornering_stiffness_scale"})

    @dataclass(frozen=True)
    class Params:
        mu: float = 1.0                 # [-] road friction: multiplies the tires' p_dx1, p_dy1 (peak 1.17 / 1.05 at mu = 1)
        substeps: int = 5               # RK4 steps per tick at least (5 ms tick -> 1 ms)
        max_substeps: int = 64          # cap of the adaptive sub-steps at low speed
        x0: float = 0.0                 # [m] initial global X of the CoG
        y0: float = 0.0                 # [m] initial global Y of the CoG
        yaw0: float = 0.0               # [rad] initial heading (ISO, + left)
        vx0: float = 0.0                # [m/s] initial speed (straight, wheels rolling freely)
        vehicle_set: int = 2            # CommonRoad set: 1 Ford Escort, 2 BMW 320i, 3 VW Vanagon
        mass: float | None = 1600.0     # [kg] total mass (the set scaled to it); null: the set's own
        cornering_stiffness_scale: float = 1.0     # [-] x p_ky1 (cornering stiffness per unit load)
        longitudinal_stiffness_scale: float = 1.0  # [-] x p_kx1 (slip stiffness per unit load)
        rho_air: float = 1.225          # [kg/m^3] air density (level 1)
        cd: float = 0.31                # [-] drag coefficient (level 1)
        area: float = 2.1               # [m^2] frontal area (level 1)
        f_roll: float = 0.012           # [-] rolling-resistance coefficient (level 1)
        drive_front_share: float = 1.0  # [-] drive torque on the front axle (the Command: front drive)
        brake_front_share: float | None = None   # [-] brake torque on the front axle; null: the set's T_sb
        delta_max: float = 0.6          # [rad] road-wheel steer range +/- (level 1)
        delta_rate_max: float = 1.0     # [rad/s] road-wheel steer rate limit (level 1)
        torque_max: float = 4000.0      # [N.m] largest drive torque (level 1)
        torque_min: float = -8000.0     # [N.m] largest brake torque, negative (level 1)
        torque_rate_max: float = 5.0e4  # [N.m/s] torque rate limit (level 1)
        v_slip_min: float = 1.0         # [m/s] floor of the slip denominators (low-speed guard)

        def __post_init__(self) -> None:
            if self.substeps < 1 or self.max_substeps < self.substeps:
                raise ValueError(f"need 1 <= substeps <= max_substeps, got {self.substeps}, {self.max_substeps}")
            if self.vehicle_set not in (1, 2, 3):
                raise ValueError(f"vehicle_set must be 1, 2 or 3 (the sets with multi-body data), got {self.vehicle_set}")
            if not self.mu > 0.0:
                raise ValueError(f"mu must be > 0 (the tire's B = K / (C mu D)), got {self.mu}")
            if self.mass is not None and not self.mass > 0.0:
                raise ValueError(f"mass must be > 0 or null, got {self.mass}")
            for name in ("cornering_stiffness_scale", "longitudinal_stiffness_scale", "v_slip_min"):
                if not getattr(self, name) > 0.0:
                    raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
            for name in ("rho_air", "cd", "area", "f_roll", "delta_max", "delta_rate_max", "torque_rate_max"):
                if not getattr(self, name) >= 0.0:
                    raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
            for name in ("drive_front_share", "brake_front_share"):
                v = getattr(self, name)
                if v is not None and not 0.0 <= v <= 1.0:
                    raise ValueError(f"{name} must be in [0, 1], got {v}")
            if not self.torque_min <= 0.0 <= self.torque_max:
                raise ValueError("need torque_min <= 0 <= torque_max")

    command = Input(Command, doc="torque [N.m] and road-wheel steer [rad], usually over a delay-1 edge")
    state = Output(VehicleState, doc="ground truth at the tick's time")

    def setup(self) -> None:
        pr = self.params
        check_substeps(self.name, self.period_ns, pr.substeps, _MAX_SUBSTEP_NS)
        self._dt = self.period_ns * 1e-9
        self._derive()
        # the compiled kernels load now rather than at tick 0 (numba reads its cache at a first call)
        x0 = mm.initial_state(self._p, vx0=pr.vx0)
        n = mm.substeps_for(x0, self._p, self._dt, pr.substeps, pr.max_substeps, LAMBDA_H)
        mm.vehicle_outputs(mm.mb_step(x0, 0.0, 0.0, self._p, self._dt, n), self._p)

    def _derive(self) -> None:
        """The model constants from ``self.params`` (setup, and after an event)."""
        pr = self.params
        self.library_params = mm.library_params(pr.vehicle_set)
        self._p = mm.params_array(
            self.library_params, mu=pr.mu, mass=pr.mass,
            cornering_stiffness_scale=pr.cornering_stiffness_scale,
            longitudinal_stiffness_scale=pr.longitudinal_stiffness_scale,
            rho_air=pr.rho_air, cd=pr.cd, area=pr.area, f_roll=pr.f_roll,
            drive_front_share=pr.drive_front_share, brake_front_share=pr.brake_front_share,
            v_slip_min=pr.v_slip_min, delta_max=pr.delta_max, delta_rate_max=pr.delta_rate_max,
            torque_max=pr.torque_max, torque_min=pr.torque_min, torque_rate_max=pr.torque_rate_max)

    def on_params(self, old) -> None:
        """An event replaced ``self.params`` (``mu``, ``mass``, ``cornering_stiffness_scale``):
        re-derive the model constants, keep the state (a mass change keeps the car at its
        equilibrium deflections, since the rates scale with it)."""
        self._derive()

    def reset(self) -> None:
        pr = self.params
        # ISO (y left, yaw + left) -> the model's SAE axes (y right, yaw + right)
        self.x = mm.initial_state(self._p, x0=pr.x0, y0=0.0 - pr.y0, yaw0=0.0 - pr.yaw0, vx0=pr.vx0)
        self._torque = 0.0
        self._steer = 0.0
        self.last_substeps = pr.substeps

    def step(self, now, inputs):
        s = inputs.command
        if s is not None:
            self._torque = float(s.value.torque)
            self._steer = 0.0 - float(s.value.steer)     # ISO + left -> model + right
        msg = VehicleState.from_array(mm.vehicle_outputs(self.x, self._p))
        pr = self.params
        n = mm.substeps_for(self.x, self._p, self._dt, pr.substeps, pr.max_substeps, LAMBDA_H)
        self.last_substeps = n
        x = mm.mb_step(self.x, self._torque, self._steer, self._p, self._dt, n)
        if not (abs(x[mm.X_PHI]) < ROLLOVER_ROLL and np.all(np.isfinite(x))):
            raise RuntimeError(f"{self.name}: the car rolled over or diverged between t = {now / 1e9:.3f} s and "
                               f"the next tick (roll {x[mm.X_PHI]:.2f} rad, mu {pr.mu:g}); the multi-body model has "
                               f"no bump stops and tips near 1.1 g")
        self.x = x
        return {"state": msg}
