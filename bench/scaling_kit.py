"""Trivial components for bench/scaling.py: a source with K outputs and a relay with K inputs
and K outputs (K = 1, 10, 50), whose steps return a dict built once (so the step itself costs a
call and nothing that grows with K: what grows is the runtime's)."""

from __future__ import annotations

from dataflow import Component, Input, Message, Output

__all__ = ["Count", "TOPICS", "source_class", "relay_class"]

TOPICS = (1, 10, 50)


class Count(Message):
    n: int = 0


def _reset(self):
    self.out = {name: Count(n=i) for i, name in enumerate(self.outputs_spec)}


def _step(self, now, inputs):
    return self.out


def _make(kind: str, k: int) -> type:
    ns = {"__module__": __name__, "reset": _reset, "step": _step,
          "__doc__": f"{'A source' if kind == 'Source' else 'A relay'} with {k} output(s)"
                     + ("" if kind == "Source" else f" and {k} input(s)") + "."}
    for j in range(k):
        ns[f"o{j}"] = Output(Count)
        if kind == "Relay":
            ns[f"i{j}"] = Input(Count)
    return type(f"{kind}{k}", (Component,), ns)


for _k in TOPICS:
    for _kind in ("Source", "Relay"):
        globals()[f"{_kind}{_k}"] = _make(_kind, _k)


def source_class(k: int) -> str:
    return f"bench.scaling_kit:Source{k}"


def relay_class(k: int) -> str:
    return f"bench.scaling_kit:Relay{k}"
