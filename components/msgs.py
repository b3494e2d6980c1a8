"""Message types of the SIL platform's vehicle side: the actuator command and the vehicle state.

``VehicleState`` is both the plant's ground truth (``components.vehicle:Vehicle10DoF``) and what
pro-SiVIC's observer sensor publishes (``components.observer:Observer``, with optional noise,
bias, dropouts and latency).  Frames (ISO 8855): x forward, y left, z up; angles positive
counter-clockwise seen along the axis (yaw / steer to the left, roll with the left side up, pitch
nose down).  Its fields are, in order, ``components.vehicle_model.OUTPUT_FIELDS``.
"""

from __future__ import annotations

from dataflow import Message

__all__ = ["Command", "VehicleState", "NOISE_GROUPS"]


class Command(Message):
    """Actuator command."""

    torque: float = 0.0   # [N.m] total wheel torque, + drive (front wheels) / - brake (all four)
    steer: float = 0.0    # [rad] road-wheel steering angle, + left


class VehicleState(Message):
    """Full vehicle state (ground truth, or the observer's measurement of it)."""

    # pose
    x: float = 0.0          # [m] global X of the centre of gravity
    y: float = 0.0          # [m] global Y of the centre of gravity
    z: float = 0.0          # [m] heave of the CoG from the static ride height, + up
    roll: float = 0.0       # [rad] roll angle, + left side up
    pitch: float = 0.0      # [rad] pitch angle, + nose down
    yaw: float = 0.0        # [rad] heading, + left, continuous (not wrapped)
    # velocities (body, yaw-aligned frame)
    vx: float = 0.0         # [m/s] longitudinal speed
    vy: float = 0.0         # [m/s] lateral speed, + left
    vz: float = 0.0         # [m/s] heave speed, + up
    speed: float = 0.0      # [m/s] horizontal speed sqrt(vx^2 + vy^2)
    roll_rate: float = 0.0  # [rad/s]
    pitch_rate: float = 0.0  # [rad/s]
    yaw_rate: float = 0.0   # [rad/s] + left
    # accelerations of the CoG (body frame, kinematic: no gravity)
    ax: float = 0.0         # [m/s^2] dvx - yaw_rate vy
    ay: float = 0.0         # [m/s^2] dvy + yaw_rate vx, + left
    az: float = 0.0         # [m/s^2] dvz, + up
    beta: float = 0.0       # [rad] sideslip at the CoG, atan2(vy, vx)
    course: float = 0.0     # [rad] direction of the velocity, yaw + beta
    # wheels (fl, fr, rl, rr)
    omega_fl: float = 0.0   # [rad/s] wheel spin, + rolling forward
    omega_fr: float = 0.0   # [rad/s]
    omega_rl: float = 0.0   # [rad/s]
    omega_rr: float = 0.0   # [rad/s]
    fx_fl: float = 0.0      # [N] longitudinal tire force, wheel frame, + forward
    fx_fr: float = 0.0      # [N]
    fx_rl: float = 0.0      # [N]
    fx_rr: float = 0.0      # [N]
    fy_fl: float = 0.0      # [N] lateral tire force, wheel frame, + left
    fy_fr: float = 0.0      # [N]
    fy_rl: float = 0.0      # [N]
    fy_rr: float = 0.0      # [N]
    fz_fl: float = 0.0      # [N] normal load
    fz_fr: float = 0.0      # [N]
    fz_rl: float = 0.0      # [N]
    fz_rr: float = 0.0      # [N]
    kappa_fl: float = 0.0   # [-] longitudinal slip ratio seen by the tire, + drive, -1 locked
    kappa_fr: float = 0.0   # [-]
    kappa_rl: float = 0.0   # [-]
    kappa_rr: float = 0.0   # [-]
    alpha_fl: float = 0.0   # [rad] tire slip angle (+ gives a force to the left)
    alpha_fr: float = 0.0   # [rad]
    alpha_rl: float = 0.0   # [rad]
    alpha_rr: float = 0.0   # [rad]
    # actuators and road
    steer: float = 0.0      # [rad] applied road-wheel angle (after range and rate limits)
    torque: float = 0.0     # [N.m] applied total wheel torque (after range and rate limits)
    mu: float = 0.0         # [-] road friction coefficient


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
