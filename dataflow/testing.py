"""Drive one component with scripted inputs, without a graph, a clock or a network.

    h = Harness(PI, params={"kp": 2.0}, period="5ms")
    out = h.step(measured=Scalar(value=1.0), setpoint=Scalar(value=2.0))
    out["command"].value

The harness applies the same reading policies and the same output checks as the runtime (it runs
the component through the executor's own :class:`~dataflow.executor.Node`), so a component that
passes here behaves the same in a graph.
"""

from __future__ import annotations

import pathlib
from typing import Any, Iterable

from .component import Component
from .executor import InBuffer, Node
from .message import Message
from .params import build_params
from .sample import Sample
from .units import parse_duration

__all__ = ["Harness", "drive"]


class Harness:
    """One component, stepped one tick at a time.

    ``params`` is the mapping a graph would give (checked the same way); ``policies`` overrides
    the reading policy of some inputs, as a graph's ``policy:`` would.  ``seed`` is the value the
    runtime would derive for the component.
    """

    def __init__(self, cls: type[Component], params: dict[str, Any] | None = None, *,
                 period: str | int = "5ms", name: str = "dut", seed: int = 0,
                 policies: dict[str, str] | None = None, base_dir: str | pathlib.Path | None = None,
                 setup: bool = True):
        self.period_ns = parse_duration(period) if isinstance(period, str) else int(period)
        p = build_params(cls.Params, params or {}, base_dir=pathlib.Path(base_dir) if base_dir else None)
        self.component = cls(name, p, period_ns=self.period_ns, seed=seed)
        policies = policies or {}
        unknown = set(policies) - set(cls.inputs_spec)
        if unknown:
            raise KeyError(f"{cls.__name__} has no input(s) {sorted(unknown)}")
        bufs = [InBuffer(port, f"script/{port}", policies.get(port, spec.policy), tolerance=spec.tolerance)
                for port, spec in self.component.inputs_spec.items()]
        self.node = Node(self.component, 1, bufs, n_ticks=1 << 62, tick_ns=self.period_ns)
        self._bufs = {b.port: b for b in bufs}
        self._last: dict[str, Sample | None] = {}
        for out in self.node.out_list:
            out.remote = self._capture(out.name)
        if setup:
            self.component.setup()
            self.component.reset()

    def _capture(self, port: str):
        def sink(tick: int, s: Sample | None) -> None:
            self._last[port] = s
        return sink

    @property
    def tick(self) -> int:
        return self.node.next_tick

    @property
    def now(self) -> int:
        """Simulation time of the next step [ns]."""
        return self.node.next_tick * self.period_ns

    def step(self, **inputs: Message | Sample | list | None) -> dict[str, Message | None]:
        """Run one tick. Each keyword is an input port: a message (stamped with this tick's time),
        a Sample, a list of them (several samples in the tick), or None (nothing new).
        Returns ``{output port: message or None}``."""
        samples = self.step_samples(**inputs)
        return {k: (s.value if s is not None else None) for k, s in samples.items()}

    def step_samples(self, **inputs: Any) -> dict[str, Sample | None]:
        """Like :meth:`step`, returning the output Samples (with their ``t`` and ``seq``)."""
        unknown = set(inputs) - set(self._bufs)
        if unknown:
            raise KeyError(f"{type(self.component).__name__} has no input(s) {sorted(unknown)}")
        k = self.node.next_tick
        for port, b in self._bufs.items():
            v = inputs.get(port)
            items = v if isinstance(v, list) else ([] if v is None else [v])
            for i, item in enumerate(items):
                s = item if isinstance(item, Sample) else Sample(self.now, i, item)
                b.push(k, s)
            if not items:
                b.push(k, None)
        self._last = {}
        self.node.run_tick()
        return {o.name: self._last.get(o.name) for o in self.node.out_list}

    def close(self) -> None:
        self.component.teardown()

    def __enter__(self) -> "Harness":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def drive(cls: type[Component], inputs: dict[str, Iterable[Any]], ticks: int, *,
          params: dict[str, Any] | None = None, period: str | int = "5ms", **kw: Any
          ) -> dict[str, list[Sample | None]]:
    """Run ``ticks`` steps; ``inputs[port]`` is a sequence with one entry per tick (see
    :meth:`Harness.step`; shorter sequences mean nothing new afterwards).  Returns, per output
    port, the list of Samples (None where nothing was published)."""
    h = Harness(cls, params, period=period, **kw)
    iters = {k: iter(v) for k, v in inputs.items()}
    out: dict[str, list[Sample | None]] = {o: [] for o in cls.outputs_spec}
    try:
        for _ in range(ticks):
            step_in = {k: next(it, None) for k, it in iters.items()}
            for k, s in h.step_samples(**step_in).items():
                out[k].append(s)
    finally:
        h.close()
    return out
