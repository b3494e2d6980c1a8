"""Every message type of the components, with its fields' units (``dataflow types components.msgs``).

- :class:`Command`: the actuator command (plant input);
- :class:`VehicleState`: the plant's ground truth and the observer's measurement of it;
- :class:`Reference`: the desired trajectory at one time;
- :class:`FEstimate`: the algebraic estimates of F of the ultra-local models;
- :class:`Tracking`: a controller's errors and internals at one tick;
- :class:`PathState`: the state filter's estimate of the path-frame errors and the speed;
- :class:`SpeedLimit`: what a road-side beacon broadcasts;
- :class:`Scalar`: one number (the demo loop);
- :class:`PoseStamped`, :class:`Path`: ROS 2's ``geometry_msgs/msg/PoseStamped`` and
  ``nav_msgs/msg/Path`` (the car and its reference path, which Foxglove's 3D panel draws as they
  are), encoded here (:meth:`PoseStamped.of`, :meth:`Path.of`).

``VehicleState`` is both the plant's ground truth (``components.plant.vehicle:Vehicle10DoF``) and what
pro-SiVIC's observer sensor publishes (``components.sensors.observer:Observer``, with optional noise,
bias, dropouts and latency).  Frames (ISO 8855): x forward, y left, z up; angles positive
counter-clockwise seen along the axis (yaw / steer to the left, roll with the left side up, pitch
nose down).  Its fields are, in order, the plants' output vector (``OUTPUT_FIELDS`` of the
10-DoF model), so a plant builds it with ``VehicleState.from_array``.
"""

from __future__ import annotations

import math
import struct

import numpy as np

from dataflow import Message
from dataflow.message import Encoded

__all__ = ["Command", "VehicleState", "Reference", "FEstimate", "Tracking", "PathState", "SpeedLimit",
           "Scalar", "PoseStamped", "Path"]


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


class Reference(Message):
    """The desired trajectory at one time (all SI)."""

    s: float = 0.0  # [m] path length coordinate s_d = int V_x dt
    x: float = 0.0  # [m] desired position x_d
    y: float = 0.0  # [m] desired position y_d
    psi: float = 0.0  # [rad] desired heading psi_d (a course angle), unwrapped
    kappa: float = 0.0  # [1/m] curvature rho_d = a_y / V_x^2
    dpsi: float = 0.0  # [rad/s] d psi_d / dt = rho_d V_x
    v: float = 0.0  # [m/s] desired longitudinal speed V_x
    dv: float = 0.0  # [m/s^2] dV_x,d / dt
    dv_lead: float = 0.0  # [m/s^2] dV_x,d / dt at t + lead (feed-forward preview, see RecordedReference)
    ax: float = 0.0  # [m/s^2] recorded longitudinal acceleration
    ay: float = 0.0  # [m/s^2] recorded lateral acceleration
    vy: float = 0.0  # [m/s] recorded lateral speed V_y (flatness reference)
    dvy: float = 0.0  # [m/s^2] dV_y / dt
    ddvy: float = 0.0  # [m/s^3] d^2 V_y / dt^2
    r: float = 0.0  # [rad/s] recorded yaw rate
    dr: float = 0.0  # [rad/s^2]
    ddr: float = 0.0  # [rad/s^3]
    x_rec: float = 0.0  # [m] recorded position (the "actual" drive, for reports)
    y_rec: float = 0.0  # [m]
    yaw_rec: float = 0.0  # [rad] recorded yaw
    torque_rec: float = 0.0  # [N.m] recorded driver torque
    steer_rec: float = 0.0  # [rad] recorded road-wheel angle
    valid: bool = True  # False outside the recording (values held at the nearest end)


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
    valid2: bool = False  # window full (N2 + 1 samples)


class Tracking(Message):
    """Tracking errors and controller internals at one tick."""

    e_y: float = 0.0  # [m] lateral deviation in the path frame (+ left of the path)
    de_y: float = 0.0  # [m/s]
    e_long: float = 0.0  # [m] along-path deviation (+ ahead)
    e_psi: float = 0.0  # [rad] yaw - psi_d
    e_course: float = 0.0  # [rad] course - psi_d
    e_v: float = 0.0  # [m/s] V_x - V_x,d
    e_z2: float = 0.0  # [kg.m^2/s] flatness: z2 - z2_ref (0 for the others)
    u1: float = 0.0  # [kN.m] torque before saturation (flatness: also kN.m)
    u2: float = 0.0  # [deg] road-wheel angle before saturation
    f1: float = 0.0  # [m/s^2] F1 used (model-free only)
    f2: float = 0.0  # [m/s^2] F2 used (model-free only)
    saturated: bool = False  # the command was range or rate limited


class PathState(Message):
    """The state filter's estimate (``components.control.state_filter:PathStateFilter``)."""

    e_y: float = 0.0       # [m] lateral deviation in the path frame, filtered, at the publish time
    de_y: float = 0.0      # [m/s] its rate, filtered, at the publish time
    vx: float = 0.0        # [m/s] longitudinal speed, filtered, at the publish time
    z_lat: float = 0.0     # [m/s] filtered de_y at the measurement time (an F estimator's z)
    z_long: float = 0.0    # [m/s] filtered V_x at the measurement time (an F estimator's z)
    vi_lat: float = 0.0    # [m/s] inertial de_y: dde_y from the accelerometer, bias removed, integrated (drifts)
    vi_long: float = 0.0   # [m/s] inertial V_x: the same for dV_x
    a_lat: float = 0.0     # [m/s^2] dde_y from the accelerometer, bias removed
    a_long: float = 0.0    # [m/s^2] dV_x from the accelerometer, bias removed
    bias_lat: float = 0.0  # [m/s^2] estimated bias of the path-frame lateral acceleration
    bias_long: float = 0.0  # [m/s^2] estimated bias of the longitudinal acceleration
    e_y_meas: float = 0.0  # [m] e_y from the measured position at the measurement time
    de_y_meas: float = 0.0  # [m/s] de_y from the measured velocities and heading at that time
    std_e_y: float = 0.0   # [m] filter standard deviation of e_y at the measurement time
    std_de_y: float = 0.0  # [m/s] of de_y
    std_vx: float = 0.0    # [m/s] of V_x
    lag: float = 0.0       # [s] publish time - measurement time (the sensor's latency)
    fresh: bool = False    # a new measurement entered the filter this tick (False: predicted only)
    valid: bool = False    # False until the first measurement


class SpeedLimit(Message):
    """What a road-side beacon broadcasts."""

    beacon: int = 0        # index in the track file's beacons: list
    limit: float = 0.0     # [m/s] the speed limit
    start: float = 0.0     # [m] the zone it applies to: arc lengths along the track
    end: float = 0.0       # [m]
    distance: float = 0.0  # [m] from the vehicle to the beacon when heard


class Scalar(Message):
    """One number."""

    value: float = 0.0  # [-] the number (unit: what the graph says)


# ------------------------------------------------------------------ ROS 2 types for the viewers
# Nested ROS 2 types dataflow does not lay out itself: their CDR bytes are built here (XCDR1
# little-endian, each primitive aligned to its size from the byte after the 4-byte header, as
# ROS 2's serializers write them) and moved as they are (``dataflow.message.Encoded``).

_SEP = "=" * 80 + "\n"
_MSGDEFS = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
}


def _msgdef(top: str, deps: list[str]) -> str:
    """A type's ``ros2msg`` text as rosbag2 stores it: its fields, then each dependency after a
    separator line and ``MSG: pkg/Type``."""
    return _MSGDEFS[top] + "".join(f"{_SEP}MSG: {d}\n{_MSGDEFS[d]}" for d in deps)


_STAMP_FRAME = struct.Struct("<iII")   # sec, nanosec, the frame id's length (with its NUL)
_POSE = struct.Struct("<7d")           # position x y z, orientation x y z w


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation yaw about z, then pitch about y, then roll about x (ISO 8855
    angles: roll + left side up, pitch + nose down, yaw + left)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _header(buf: bytearray, t_ns: int, frame: bytes) -> int:
    """Append a std_msgs/Header; return the offset of its stamp."""
    buf += b"\0" * ((-(len(buf) - 4)) % 4)
    at = len(buf)
    buf += _STAMP_FRAME.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000, len(frame) + 1) + frame + b"\0"
    return at


def _pose(buf: bytearray, x: float, y: float, z: float, q: tuple) -> None:
    buf += b"\0" * ((-(len(buf) - 4)) % 8)
    buf += _POSE.pack(x, y, z, *q)


_POSE_STAMPED: dict[str, tuple] = {}


def _pose_stamped_packer(frame: str) -> tuple:
    """(pack, frame id with its NUL) of a PoseStamped in ``frame``: header, stamp, the frame id,
    the pad to the doubles' 8-byte alignment (from the byte after the 4-byte header), the pose."""
    f = frame.encode() + b"\0"
    pad = (-(12 + len(f))) % 8
    _POSE_STAMPED[frame] = got = (struct.Struct(f"<4siII{len(f)}s{pad}x7d").pack, f)
    return got


class PoseStamped(Encoded):
    """ROS 2 ``geometry_msgs/msg/PoseStamped``: a pose in a frame at a time (the car's CoG)."""

    _schema_name = "geometry_msgs/msg/PoseStamped"
    _schema_text = _msgdef("geometry_msgs/PoseStamped", ["std_msgs/Header", "builtin_interfaces/Time",
                                                         "geometry_msgs/Pose", "geometry_msgs/Point",
                                                         "geometry_msgs/Quaternion"])

    @classmethod
    def of(cls, t_ns: int, x: float, y: float, z: float, roll: float, pitch: float, yaw: float,
           frame: str = "map") -> "PoseStamped":
        """The pose at (x, y, z) [m] with the ISO 8855 angles [rad], stamped ``t_ns`` (one
        struct call: the layout of a frame id's length is built once)."""
        packer, f = _POSE_STAMPED.get(frame) or _pose_stamped_packer(frame)
        raw = packer(b"\x00\x01\x00\x00", t_ns // 1_000_000_000, t_ns % 1_000_000_000, len(f), f,
                     x, y, z, *quaternion(roll, pitch, yaw))
        self = cls.__new__(cls)
        self._raw, self._vals = raw, None
        return self


class Path(Encoded):
    """ROS 2 ``nav_msgs/msg/Path``: poses along a path (the reference), in a frame."""

    _schema_name = "nav_msgs/msg/Path"
    _schema_text = _msgdef("nav_msgs/Path", ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseStamped",
                                             "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion"])

    @classmethod
    def of(cls, t_ns: int, xs, ys, yaws, frame: str = "map") -> "Path":
        """The path through the points (xs, ys) [m] (z 0) with headings ``yaws`` [rad], each pose
        stamped ``t_ns`` too."""
        return cls.template(xs, ys, yaws, frame).at(t_ns)

    @classmethod
    def template(cls, xs, ys, yaws, frame: str = "map") -> "PathTemplate":
        """The path's bytes built once (a Python loop: milliseconds for 600 poses); its
        :meth:`PathTemplate.at` stamps a copy (microseconds), for a component that publishes the
        same path again and again."""
        return PathTemplate(cls, xs, ys, yaws, frame)


class PathTemplate:
    """A :class:`Path`'s CDR bytes with every stamp at a known offset."""

    def __init__(self, cls: type[Path], xs, ys, yaws, frame: str):
        f = frame.encode()
        buf = bytearray(b"\x00\x01\x00\x00")
        stamps = [_header(buf, 0, f)]
        buf += struct.pack("<I", len(xs))
        for x, y, yaw in zip(xs, ys, yaws):
            stamps.append(_header(buf, 0, f))
            _pose(buf, float(x), float(y), 0.0, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))
        self.cls = cls
        self.raw = bytes(buf)
        at = np.asarray(stamps, dtype=np.intp) // 4     # stamps are 4-aligned: indexes of uint32 words
        self._sec, self._nsec = at, at + 1

    def at(self, t_ns: int) -> Path:
        buf = bytearray(self.raw)
        words = np.frombuffer(buf, dtype="<u4")
        words[self._sec] = np.int32(t_ns // 1_000_000_000).view(np.uint32)
        words[self._nsec] = t_ns % 1_000_000_000
        m = self.cls.__new__(self.cls)
        m._raw, m._vals = bytes(buf), None
        return m
