"""The car for a viewer: the vehicle state as a ROS 2 ``geometry_msgs/msg/PoseStamped`` in the
``map`` frame (global x, y; z the heave; the ISO 8855 angles as a quaternion), which Foxglove's
3D panel draws as an arrow without any setup, beside the reference's ``nav_msgs/msg/Path``.

    scene:
      type: components.viz.scene:Scene
      inputs: {state: vehicle/state}
      period: 20ms          # 50 poses a second: smooth to the eye, 4 % of a 200 Hz log's messages
"""

from __future__ import annotations

from dataclasses import dataclass

from dataflow import Component, Input, Output

from ..msgs import PoseStamped, VehicleState

__all__ = ["Scene"]


class Scene(Component):
    """Publishes ``pose``: the newest ``state`` as a stamped pose (nothing until one arrives).
    Left out of a run in which nothing reads it (``--no-record`` without a viewer)."""

    skip_when_unread = True

    @dataclass(frozen=True)
    class Params:
        frame: str = "map"   # the frame id of the poses (the reference path's too)

    state = Input(VehicleState)
    pose = Output(PoseStamped)

    def step(self, now, inputs):
        s = inputs.state
        if s is None:
            return None
        v = s.value
        return {"pose": PoseStamped.of(now, v.x, v.y, v.z, v.roll, v.pitch, v.yaw, self.params.frame)}
