"""Events: scheduled changes of the scene during a run (pro-SiVIC's events mechanism).

A graph's ``events:`` section lists changes that happen at a time or when a recorded signal
crosses a threshold::

    events:
      - name: rain                                  # its topic: events/rain
        at: 20s                                     # simulation time (a run starts at 0)
        set: {vehicle.mu: 0.5}
      - name: heavier
        when: {topic: reference/target, field: s, above: 1500.0}   # or below:
        set: {vehicle.vehicle.mass: 1700.0, reference.mass: 1700.0}

The loader turns the section into one more component, ``events``
(:class:`EventSource`), with one output per event (``events/<name>``, recorded like any other
topic) and one ``when`` input per condition, read over a delay-1 edge (the condition seen at tick
k is the signal of tick k - 1, so an event never closes an algebraic loop).  Every component an
event changes gets an input ``_event_<name>`` from that topic; the executor applies the change to
the component's params just before its step of the tick the event fires on, then calls the
component's :meth:`~dataflow.Component.on_params`.  Only the params a component class lists in
``tunable`` may change; the loader checks each change like a ``--set`` (known key, right type,
valid value), so a bad event fails before anything runs.

An event fires once: a time event on the first tick at or after its simulation time (so a replay
that starts mid-log fires it when the recording did), a condition event on the first tick its
condition holds.  An event without ``set`` changes nothing: a marker, recorded on its topic.  A
replay publishes every event but does not apply a change to a component it replaces by a player
(its outputs come from the log, which already holds the change's effect).  The published :class:`Event` carries its index in the
section and the first value it sets (for plots); the section itself is in the log's metadata.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from .component import Component, Input, Output
from .message import Message

__all__ = ["Event", "EventSpec", "EventSource", "EVENTS", "replace_path"]

EVENTS = "events"   # the reserved component name


class Event(Message):
    """One event that fired (see the graph's ``events:`` section for what it changed)."""

    index: int = 0        # position in the graph's events: list
    value: float = 0.0    # the first value it sets (NaN when not a number)


@dataclass(frozen=True)
class EventSpec:
    name: str
    index: int
    at_ns: int | None                        # simulation time [ns], or None
    topic: str | None = None                 # condition: topic, field, comparison, threshold
    field: str | None = None
    above: bool = True
    threshold: float = 0.0
    changes: tuple = ()                      # ((component, (param, sub...), typed value), ...)

    @property
    def value(self) -> float:
        for _, _, v in self.changes:
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v)
        return math.nan


def replace_path(params: Any, path: tuple[str, ...], value: Any) -> Any:
    """``params`` with the (nested) field at ``path`` set to ``value`` (frozen dataclasses)."""
    head = path[0]
    if len(path) == 1:
        return dataclasses.replace(params, **{head: value})
    return dataclasses.replace(params, **{head: replace_path(getattr(params, head), path[1:], value)})


def get_path(params: Any, path: tuple[str, ...]) -> Any:
    for p in path:
        params = getattr(params, p)
    return params


class EventSource(Component):
    """Publishes each event of the schedule on its own output, on the tick it fires."""

    @dataclass(frozen=True)
    class Params:
        schedule: tuple = ()      # EventSpec, in the graph's order

    @classmethod
    def ports_for(cls, params: "EventSource.Params"):
        ins = {f"when_{e.name}": Input(None, "latest") for e in params.schedule if e.topic}
        outs = {e.name: Output(Event) for e in params.schedule}
        return ins, outs

    def reset(self) -> None:
        self._fired: set[str] = set()

    def step(self, now, inputs):
        out = {}
        for e in self.params.schedule:
            if e.name in self._fired:
                continue
            if e.at_ns is not None:
                hit = now >= e.at_ns
            else:
                s = inputs[f"when_{e.name}"]
                if s is None:
                    continue
                v = float(getattr(s.value, e.field))
                hit = v > e.threshold if e.above else v < e.threshold
            if hit:
                self._fired.add(e.name)
                out[e.name] = Event(index=e.index, value=e.value)
        return out or None
