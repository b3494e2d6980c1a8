"""Durations in YAML: ``5ms``, ``60s``, ``1.5 min``, or a bare number of seconds."""

from __future__ import annotations

import math
import re

__all__ = ["parse_duration"]

_UNITS = {"ns": 1, "us": 1_000, "ms": 1_000_000, "s": 1_000_000_000, "min": 60_000_000_000,
          "h": 3_600_000_000_000}
_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(ns|us|ms|s|min|h)?\s*$")


def parse_duration(v: object) -> int:
    """Integer nanoseconds from ``'5ms'``, ``'60s'`` or a number of seconds; ValueError otherwise."""
    if isinstance(v, bool):
        raise ValueError(f"expected a duration such as 5ms or 60s, got {v!r}")
    if isinstance(v, int):
        ns = v * 1_000_000_000
    elif isinstance(v, float):
        if not math.isfinite(v * 1e9):
            raise ValueError(f"expected a finite duration such as 5ms or 60s, got {v!r}")
        ns = round(v * 1e9)
    elif isinstance(v, str):
        m = _RE.match(v)
        if not m:
            raise ValueError(f"expected a duration such as 5ms or 60s, got {v!r}")
        num, unit = m.group(1), m.group(2) or "s"
        scale = _UNITS[unit]
        if "." in num or "e" in num.lower():
            x = float(num) * scale
            if not math.isfinite(x):
                raise ValueError(f"expected a finite duration such as 5ms or 60s, got {v!r}")
            ns = round(x)
        else:
            ns = int(num) * scale
    else:
        raise ValueError(f"expected a duration such as 5ms or 60s, got {v!r}")
    if ns < 0:
        raise ValueError(f"duration must not be negative, got {v!r}")
    return int(ns)

