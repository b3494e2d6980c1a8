"""pro-SiVIC's road-side beacons: positions along the track that broadcast a speed limit to a
vehicle in range.

    beacons:
      type: components.reference.beacons:Beacons
      params: {track: ../data/satory_routiere.yaml}
      inputs: {state: observer/state}

The beacons are the track file's ``beacons:`` list (see ``data/satory_routiere.yaml``).  Each tick
the component looks at the vehicle's position; when it is within a beacon's range (Euclidean
distance to the beacon, which stands beside the road) it publishes what that beacon says: the
speed limit and the zone of the track it applies to.  Within range of several beacons, the
nearest speaks.  Out of range, nothing is published (a real receiver hears nothing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dataflow import Component, Input, InputFile, Output

from ..msgs import SpeedLimit, VehicleState

__all__ = ["Beacons"]


class Beacons(Component):
    """The track's speed-limit beacons (see the module docstring)."""

    @dataclass(frozen=True)
    class Params:
        track: InputFile              # the track file that lists the beacons
        range_scale: float = 1.0      # [-] multiplies every beacon's range (a weaker receiver: < 1)

        def __post_init__(self):
            if self.range_scale <= 0.0:
                raise ValueError(f"range_scale must be positive, got {self.range_scale}")

    state = Input(VehicleState, doc="where the vehicle is (the observer's x, y)")
    limit = Output(SpeedLimit)

    def setup(self) -> None:
        from .track import load_track
        self.beacons = load_track(self.params.track, ds=1.0).beacons
        if not self.beacons:
            raise ValueError(f"{self.name}: the track {self.params.track} has no beacons")

    def step(self, now, inputs):
        if inputs.state is None:
            return None
        m = inputs.state.value
        best = None
        for i, b in enumerate(self.beacons):
            d = math.hypot(m.x - b.x, m.y - b.y)
            if d <= b.range * self.params.range_scale and (best is None or d < best[0]):
                best = (d, i, b)
        if best is None:
            return None
        d, i, b = best
        return {"limit": SpeedLimit(beacon=i, limit=b.limit, start=b.start, end=b.end, distance=d)}
