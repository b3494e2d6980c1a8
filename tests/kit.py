"""Small components for the runtime's tests."""

from __future__ import annotations

from dataclasses import dataclass

from dataflow import Component, Input, Message, Output, Sample


class Num(Message):
    v: float = 0.0


class Other(Message):
    w: float = 0.0


class Source(Component):
    """Emits v = tick * scale, stamped now (or `lag` ticks earlier)."""

    @dataclass(frozen=True)
    class Params:
        scale: float = 1.0
        lag: int = 0
        every: int = 1          # publish only every n-th step

    out = Output(Num)

    def reset(self):
        self.k = 0

    def step(self, now, inputs):
        k = self.k
        self.k += 1
        if k % self.params.every:
            return {}
        v = Num(v=k * self.params.scale)
        if self.params.lag:
            return {"out": Sample(now - self.params.lag * self.period_ns, 0, v)}
        return {"out": v}


class Gain(Component):
    @dataclass(frozen=True)
    class Params:
        k: float = 2.0

    x = Input(Num)
    y = Output(Num)

    def step(self, now, inputs):
        x = inputs.x.value.v if inputs.x is not None else 0.0
        return {"y": Num(v=self.params.k * x)}


class Adder(Component):
    """y = a + b (latest), used for feedback loops."""

    a = Input(Num)
    b = Input(Num)
    y = Output(Num)

    def step(self, now, inputs):
        a = inputs.a.value.v if inputs.a is not None else 0.0
        b = inputs.b.value.v if inputs.b is not None else 0.0
        return {"y": Num(v=a + b)}


class OtherSink(Component):
    x = Input(Other)


class Collect(Component):
    """Remembers what each step saw (for policy tests through a whole graph)."""

    x = Input(Num, "fifo")
    n = Output(Num)

    def step(self, now, inputs):
        return {"n": Num(v=float(len(inputs.x)))}


class Boom(Component):
    """Raises at a given tick."""

    @dataclass(frozen=True)
    class Params:
        at_tick: int = 10

    x = Input(Num)
    y = Output(Num)

    def reset(self):
        self.k = 0

    def step(self, now, inputs):
        if self.k == self.params.at_tick:
            raise ZeroDivisionError("boom on purpose")
        self.k += 1
        return {"y": Num(v=1.0)}


class WrongOutput(Component):
    y = Output(Num)

    def step(self, now, inputs):
        return {"y": Other(w=1.0)}
