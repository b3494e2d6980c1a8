"""Components for the loop benchmarks (a ping-pong pair doing nothing but the hop), and the
per-component tick timer the step-cost benchmarks share."""

from __future__ import annotations

from dataflow import Component, Input, Message, Output


class Count(Message):
    n: int = 0


class Ping(Component):
    """Publishes n+1 of what pong echoed on the previous tick (the loop's delayed edge)."""

    back = Input(Count)
    out = Output(Count)

    def step(self, now, inputs):
        b = inputs.back
        return {"out": Count(n=(b.value.n + 1) if b is not None else 0)}


class Pong(Component):
    inp = Input(Count)
    out = Output(Count)

    def step(self, now, inputs):
        return {"out": inputs.inp.value}


class Burst(Component):
    """Many outputs per tick, for recorder throughput."""

    o0 = Output(Count)
    o1 = Output(Count)
    o2 = Output(Count)
    o3 = Output(Count)
    o4 = Output(Count)
    o5 = Output(Count)
    o6 = Output(Count)
    o7 = Output(Count)

    def reset(self):
        self.k = 0
        self.msgs = [Count(n=i) for i in range(8)]

    def step(self, now, inputs):
        m = self.msgs
        return {"o0": m[0], "o1": m[1], "o2": m[2], "o3": m[3], "o4": m[4], "o5": m[5], "o6": m[6], "o7": m[7]}


def run_tick_ns(nodes, ex) -> dict[str, list[int]]:
    """Run an in-process executor to the end, timing each ``Node.run_tick``: name -> [ns, ...]."""
    import time
    cost = {n.name: [] for n in nodes}
    clock = time.perf_counter_ns
    while not ex.done:
        ran = 0
        for n in nodes:
            if n.ready() and not n.done:
                t0 = clock()
                n.run_tick()
                cost[n.name].append(clock() - t0)
                ran += 1
        if not ran:
            raise RuntimeError(f"stalled: {ex.stalled_report()}")
    return cost
