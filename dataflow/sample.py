"""The time-stamped sample that travels on every edge."""

from __future__ import annotations

from typing import Any, NamedTuple

__all__ = ["Sample"]


class Sample(NamedTuple):
    """A value with its time of validity.

    ``t`` is simulation time in integer nanoseconds (the time the data is valid for, RTMaps'
    timestamp); ``seq`` counts the samples of one port from 0.  A component may return a
    ``Sample`` instead of a bare message to stamp an earlier time (a sensor with latency); the
    runtime fills in ``seq``.
    """

    t: int
    seq: int
    value: Any
