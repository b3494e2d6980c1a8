"""The desired trajectory rebuilt from a recorded drive, as the paper does, as a component
(the math: :mod:`components.reference.recorded_math`).

    reference:
      type: components.reference.recorded:RecordedReference
      params: {source: ../data/reference_drive.mcap, topic: vehicle/state, lead: 0.01}
"""

from __future__ import annotations

from dataclasses import dataclass

from dataflow import Component, InputFile, Output

from ..msgs import Reference

__all__ = ["RecordedReference"]


class RecordedReference(Component):
    """Publishes the desired trajectory rebuilt from a recorded drive, by time (``target``).

    The recorded topic holds ``VehicleState`` samples (the observer's or the vehicle's state of
    the "actual drive"); the reference time is ``now - time_offset`` on the recording's clock.
    Outside the recording the values are held and ``valid`` is False.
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

        def __post_init__(self):
            if self.origin not in ("recorded", "zero"):
                raise ValueError(f"origin must be 'recorded' or 'zero', got {self.origin!r}")

    target = Output(Reference)

    def setup(self) -> None:
        from dataflow import read_topic

        from .recorded_math import reference_from_states
        p = self.params
        samples = read_topic(p.source, p.topic)
        if not samples:
            raise ValueError(f"{self.name}: no samples on topic {p.topic!r} in {p.source}")
        self.traj = reference_from_states(samples, origin=p.origin, deriv_window=p.deriv_window,
                                          lead=p.lead)

    def step(self, now, inputs):
        return {"target": Reference(**self.traj.at(now * 1e-9 - self.params.time_offset))}
