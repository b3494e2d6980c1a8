"""The desired trajectory rebuilt from a recorded drive, as the paper does, as a component
(the math: :mod:`components.reference.recorded_math`).

    reference:
      type: components.reference.recorded:RecordedReference
      params: {source: ../data/reference_drive.mcap, topic: vehicle/state, lead: 0.01}
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from dataflow import Component, InputFile, Output

from ..msgs import Path, Reference

__all__ = ["RecordedReference"]

#: the trajectories rebuilt in this process, by file (path, mtime, size) and params: a campaign's
#: worker runs hundreds of cases on the same drive and rebuilds it once (0.1-0.2 s a case)
_BUILT: dict[tuple, object] = {}
_KEEP = 8


class RecordedReference(Component):
    """Publishes the desired trajectory rebuilt from a recorded drive, by time (``target``).

    The recorded topic holds ``VehicleState`` samples (the observer's or the vehicle's state of
    the "actual drive"); the reference time is ``now - time_offset`` on the recording's clock.
    Outside the recording the values are held and ``valid`` is False.

    ``path`` is the whole desired path, one pose every ``path_spacing`` metres (a ROS 2
    ``nav_msgs/msg/Path`` that Foxglove's 3D panel draws), on the first tick and every
    ``path_period`` seconds after it (so a viewer that connects late sees it; 0: once).
    """

    @dataclass(frozen=True)
    class Params:
        source: InputFile  # MCAP log of the recorded drive (relative to the graph file)
        topic: str = "vehicle/state"
        time_offset: float = 0.0  # [s]
        origin: str = "recorded"  # "recorded" | "zero" (see reference_from_states)
        deriv_window: int = 9  # [samples] Savitzky-Golay window of the derivatives
        # [s] preview of the speed feed-forward ``dv_lead`` (only that field): a command computed
        # at t acts over [t + Ts, t + 2 Ts] (the delay-1 edge and the plant's publish-then-step),
        # so the acceleration it can produce is the recording's at about t + 1.5 Ts.
        lead: float = 0.0
        path_spacing: float = 2.0   # [m] between the poses of ``path`` (at most 600 poses: 43 kB)
        path_period: float = 5.0    # [s] of sim time between two ``path`` messages (0: the first tick only)
        frame: str = "map"          # the frame id of ``path``

        def __post_init__(self):
            if self.origin not in ("recorded", "zero"):
                raise ValueError(f"origin must be 'recorded' or 'zero', got {self.origin!r}")

    target = Output(Reference)
    path = Output(Path)

    def setup(self) -> None:
        p = self.params
        st = os.stat(p.source)
        key = (os.path.realpath(p.source), st.st_mtime_ns, st.st_size, p.topic, p.origin, p.deriv_window, p.lead)
        traj = _BUILT.get(key)
        if traj is None:
            traj = self._rebuild()
            while len(_BUILT) >= _KEEP:
                _BUILT.pop(next(iter(_BUILT)))
            _BUILT[key] = traj
        self.traj = traj
        self._path = Path.template(*_path_points(traj, p.path_spacing), frame=p.frame)

    def reset(self) -> None:
        self._next_path = 0

    def _rebuild(self):
        """The trajectory from the file, its arrays read-only (runs share it)."""
        from dataflow import read_topic

        from .recorded_math import reference_from_states
        p = self.params
        samples = read_topic(p.source, p.topic)
        if not samples:
            raise ValueError(f"{self.name}: no samples on topic {p.topic!r} in {p.source}")
        traj = reference_from_states(samples, origin=p.origin, deriv_window=p.deriv_window, lead=p.lead)
        for f in dataclasses.fields(traj):
            getattr(traj, f.name).flags.writeable = False
        return traj

    def step(self, now, inputs):
        out = {"target": self.traj.message_at(now * 1e-9 - self.params.time_offset)}
        if now >= self._next_path:
            out["path"] = self._path.at(now)
            period = int(round(self.params.path_period * 1e9))
            self._next_path = now + period if period > 0 else float("inf")
        return out


#: poses in ``path`` at most: a message under dataflow.transport.MAX_PAYLOAD (48,000 B) between processes
MAX_PATH_POSES = 600


def _path_points(traj, spacing: float):
    """(x, y, psi) of the desired path every ``spacing`` metres of arc length (wider if that
    would make more than MAX_PATH_POSES), and its end."""
    import numpy as np
    s = traj.s - traj.s[0]
    marks = np.arange(0.0, s[-1], max(spacing, s[-1] / (MAX_PATH_POSES - 1), 1e-3))
    idx = np.unique(np.append(np.searchsorted(s, marks), len(s) - 1))
    return traj.x[idx], traj.y[idx], traj.psi[idx]
