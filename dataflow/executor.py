"""Runs the components of one process, tick by tick, in lockstep with the rest of the graph.

There is no barrier per tick.  The tick rides on the data: every component, on every tick it is
due, publishes each of its outputs stamped with the tick (a sample, or a "nothing this tick"
marker), and steps as soon as every input it depends on for that tick has arrived (a delayed edge
depends on an earlier tick).  The order of work inside a tick follows the graph, and a step's
outputs depend only on its params and its inputs, so the run is deterministic whatever the
arrival order or the placement of components in processes.

The only thing this module hears from the clock is the *horizon*: the last tick it may run.  In
``sim`` mode the horizon runs a window ahead of the slowest process (flow control); in
``realtime`` mode it is released tick by tick at the wall-clock pace.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Callable

from .component import Component, Inputs
from .message import Message, same_schema
from .sample import Sample

__all__ = ["Node", "InBuffer", "OutPort", "Executor", "StepError", "Watchdog", "describe_exception"]


class PublishError(ValueError):
    """An output that cannot be sent where it must go (a sample too big for a zenoh hop)."""


class StepError(RuntimeError):
    """A component raised, or returned something the runtime cannot publish."""

    def __init__(self, component: str, tick: int, t: int, message: str):
        super().__init__(f"component {component!r} failed at tick {tick} (t={t / 1e9:.3f} s): {message}")
        self.component = component
        self.tick = tick
        self.t = t
        self.detail = message


class InBuffer:
    """One input port of one component: the queue of (producer tick, sample or None) entries."""

    __slots__ = ("port", "topic", "policy", "holds", "tolerance", "delay", "src_period", "queue", "received",
                 "held", "pending", "event", "bit")

    def __init__(self, port: str, topic: str, policy: str, *, delay: int = 0, src_period: int = 1,
                 tolerance: int = 0):
        self.port = port
        self.topic = topic
        self.policy = policy
        self.holds = policy in ("latest", "trigger")   # the step sees the newest sample, held
        self.tolerance = tolerance
        self.delay = delay
        self.src_period = src_period
        self.queue: deque = deque()
        self.received = -1          # newest producer tick received (sample or marker)
        self.held: Sample | None = None
        self.pending: deque = deque()  # sync: samples not matched yet
        self.event = None              # an events: input: the changes it applies
        self.bit = 0                   # its bit in the node's mask of inputs new this tick

    def required(self, tick: int) -> int:
        """The producer tick this input must have received before the consumer runs ``tick``."""
        j = tick - self.delay
        if j < 0:
            return -1
        p = self.src_period
        return j - j % p

    def push(self, tick: int, sample: Sample | None) -> None:
        self.queue.append((tick, sample))
        self.received = tick


class OutPort:
    """One output port: its consumers in this process, and an optional remote sink."""

    __slots__ = ("name", "type", "topic", "seq", "local", "remote")

    def __init__(self, name: str, type: type[Message], topic: str):
        self.name = name
        self.type = type
        self.topic = topic
        self.seq = 0
        self.local: list[InBuffer] = []
        self.remote: Callable[[int, Sample | None], None] | None = None


class Node:
    """A component with its input buffers and output ports, as the executor runs it."""

    def __init__(self, comp: Component, period: int, inputs: list[InBuffer], n_ticks: int,
                 tick_ns: int, start_ns: int = 0, events: dict | None = None):
        self.comp = comp
        self.events = events or {}    # _event_<name> port -> ((param path, value), ...)
        self.start_ns = start_ns
        self.name = comp.name
        self.period = period
        self.tick_ns = tick_ns
        self.inputs = inputs
        self.outputs: dict[str, OutPort] = {
            name: OutPort(name, o.type, f"{comp.name}/{name}") for name, o in comp.outputs_spec.items()}
        self.out_list = list(self.outputs.values())
        self._out_names = frozenset(self.outputs)
        for i, b in enumerate(inputs):   # an event's input applies its changes instead of feeding the step
            b.event = self.events.get(b.port)
            b.bit = 1 << i
        self._new_sets = _PortSets(b.port for b in inputs)
        self.next_tick = 0
        self.n_ticks = n_ticks
        self.trigger_mask = sum(b.bit for b in inputs if b.policy == "trigger")
        self.syncs = [b for b in inputs if b.policy == "sync"]
        self.steps = 0
        self.failed = False       # a node that raised never steps again (the run is ending)
        self.rebases: list[tuple[int, int]] = []   # (from tick, start_ns): a seek changes the time base
        self.fed_remotely = False   # an input comes from another process (set by the worker)

    @property
    def done(self) -> bool:
        return self.next_tick >= self.n_ticks

    def ready(self) -> bool:
        """Every input has what ``next_tick`` needs (:meth:`InBuffer.required`, inlined; an
        input that has ``next_tick`` itself has everything it can need)."""
        k = self.next_tick
        for b in self.inputs:
            if b.received < k:
                j = k - b.delay
                if j >= 0 and b.received < j - j % b.src_period:
                    return False
        return True

    def run_tick(self) -> None:
        """Gather the inputs of ``next_tick``, step (or not, by policy), publish, advance.

        The hot path: each input pops its entries up to :meth:`InBuffer.required` (``latest`` and
        ``trigger`` keep the newest sample, no list); the step's :class:`Inputs` takes the dict
        built here, in the component's input order (the recorder's), as its namespace."""
        k = self.next_tick
        if self.rebases and k >= self.rebases[0][0]:
            self.start_ns = self.rebases.pop(0)[1]
        now = self.start_ns + k * self.tick_ns
        values: dict[str, Any] = {}
        new = 0   # the bits of the inputs that brought a sample
        for b in self.inputs:
            q = b.queue
            held = b.holds
            if q:
                j = k - b.delay   # (j < 0: req < 0, older than every tick)
                req = j - j % b.src_period
                if q[0][0] <= req:
                    if held:
                        last = None
                        while q and q[0][0] <= req:
                            smp = q.popleft()[1]
                            if smp is not None:
                                last = smp
                        got = last is not None
                        if got and b.event is None:
                            b.held = last
                    else:
                        last = []
                        while q and q[0][0] <= req:
                            smp = q.popleft()[1]
                            if smp is not None:
                                last.append(smp)
                        got = bool(last)
                    if b.event is not None:
                        if got:
                            self._apply_event(k, now, b.event)
                        continue
                    if got:
                        new |= b.bit
                    if held:
                        values[b.port] = b.held
                    elif b.policy == "fifo":
                        values[b.port] = last
                    else:
                        b.pending.extend(last)
                    continue
            if b.event is not None:
                continue
            if held:
                values[b.port] = b.held
            elif b.policy == "fifo":
                values[b.port] = []
        run = True
        if self.trigger_mask:
            run = new & self.trigger_mask
        if run and self.syncs:
            matched = _match(self.syncs)
            if matched is None:
                run = False
            else:
                values.update(matched)
        result = None
        if run:
            inputs = _new_inputs(Inputs)
            values["new"] = self._new_sets[new]
            inputs.__dict__ = values
            try:
                result = self.comp.step(now, inputs)
            except BaseException as exc:   # SystemExit and KeyboardInterrupt from a step too
                self.failed = True
                raise StepError(self.name, k, now, describe_exception(exc)) from exc
            self.steps += 1
        try:
            self.publish(k, now, result)
        except StepError:
            self.failed = True
            raise
        self.next_tick = k + self.period

    def _apply_event(self, k: int, now: int, changes: tuple) -> None:
        from .events import replace_path
        comp = self.comp
        old = comp.params
        try:
            new = old
            for path, value in changes:
                new = replace_path(new, path, value)
            comp.params = new
            comp.on_params(old)
        except BaseException as exc:
            self.failed = True
            raise StepError(self.name, k, now, f"event: {describe_exception(exc)}") from exc

    def publish(self, k: int, now: int, result: dict | None) -> None:
        """Send each output's sample of tick ``k`` (or its "nothing this tick" marker) to the
        inputs of this process that read it (:meth:`InBuffer.push`, inlined) and to its remote
        sink."""
        if not result:
            entry = (k, None)
            for out in self.out_list:
                for b in out.local:
                    b.queue.append(entry)
                    b.received = k
                if out.remote is not None:   # a marker: far below any payload limit
                    out.remote(k, None)
            return
        if type(result) is not dict and not isinstance(result, dict):
            raise StepError(self.name, k, now, f"step returned {type(result).__name__}; expected a dict "
                            f"{{output port: message}} or None (outputs: {', '.join(self.outputs) or 'none'})")
        if not self._out_names.issuperset(result):
            extra = set(result) - self.outputs.keys()
            raise StepError(self.name, k, now, f"step returned unknown output port(s) {sorted(extra)}"
                            f" (declared: {', '.join(self.outputs) or 'none'})")
        get = result.get
        for out in self.out_list:
            v = get(out.name)
            s: Sample | None = None
            if v is not None:
                if type(v) is out.type:       # the usual case: a message of the port's own type
                    t, msg = now, v
                else:
                    if isinstance(v, Sample):
                        t, msg = int(v.t), v.value
                    else:
                        t, msg = now, v
                    if type(msg) is not out.type and not same_schema(type(msg), out.type):
                        raise StepError(self.name, k, now, f"output {out.name!r} expects {out.type.__name__}, "
                                        f"got {type(msg).__name__}")
                s = _new_sample(Sample, (t, out.seq, msg))
                out.seq += 1
            entry = (k, s)
            for b in out.local:
                b.queue.append(entry)
                b.received = k
            if out.remote is not None:
                try:
                    out.remote(k, s)
                except PublishError as exc:
                    raise StepError(self.name, k, now, str(exc)) from None


_new_inputs = object.__new__
_new_sample = tuple.__new__


class _PortSets(dict):
    """``inputs.new`` for a mask of input bits: the frozenset of those ports, built once a mask
    (at most ``KEEP`` masks are kept: inputs that arrive in ever new combinations are rare)."""

    KEEP = 1024

    def __init__(self, ports: Any):
        super().__init__()
        self.ports = tuple(ports)

    def __missing__(self, mask: int) -> frozenset:
        got = frozenset(p for i, p in enumerate(self.ports) if mask >> i & 1)
        if len(self) < self.KEEP:
            self[mask] = got
        return got


def describe_exception(exc: BaseException) -> str:
    """``Type: message`` on one line (``SystemExit: 5``, ``OSError: [Errno 28] No space left on device``)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__




def _match(syncs: list[InBuffer]) -> dict[str, Sample] | None:
    """Newest time present on every sync input (within tolerance); drops what is older."""
    first = syncs[0]
    for cand in reversed(first.pending):
        t = cand.t
        picked = {first.port: cand}
        for b in syncs[1:]:
            hit = None
            for s in reversed(b.pending):
                if abs(s.t - t) <= max(b.tolerance, first.tolerance):
                    hit = s
                    break
            if hit is None:
                break
            picked[b.port] = hit
        else:
            for b in syncs:
                lim = picked[b.port].t
                while b.pending and b.pending[0].t <= lim:
                    b.pending.popleft()
            return picked
    return None


class Executor:
    """The nodes of one process in topological order, and the topic routing into them."""

    def __init__(self, nodes: list[Node], n_ticks: int):
        self.nodes = nodes
        self.n_ticks = n_ticks
        self.current: Node | None = None   # the node inside a step (or setup/reset/teardown) now
        self.phase = "step"                # what ``current`` is doing
        self.stop = False                  # set from another thread: run no further step
        self.flush: list[Callable[[], None]] = []   # send what the links batched (a worker's)
        self.by_topic: dict[str, list[InBuffer]] = {}
        for n in nodes:
            for b in n.inputs:
                self.by_topic.setdefault(b.topic, []).append(b)

    def connect_local(self) -> None:
        """Wire outputs to the inputs of this process that read them."""
        for n in self.nodes:
            for out in n.out_list:
                out.local = self.by_topic.get(out.topic, [])

    def remote_topics(self) -> list[str]:
        local = {o.topic for n in self.nodes for o in n.out_list}
        return sorted(t for t in self.by_topic if t not in local)

    @property
    def progress(self) -> int:
        """The last tick every node of this process has completed (-1 before tick 0)."""
        m = self.n_ticks          # (a loop, not min() over a generator: it runs after every hop)
        for n in self.nodes:
            if n.next_tick < m:
                m = n.next_tick
        return m - 1

    @property
    def done(self) -> bool:
        return all(n.done for n in self.nodes)

    def run_ready(self, horizon: int) -> int:
        """Run every step that is ready and within ``horizon``; return how many ran."""
        ran = 0
        nodes = self.nodes
        self.phase = "step"
        try:
            while not self.stop:
                before = ran
                urgent = False
                for n in nodes:
                    if n.next_tick <= horizon and n.next_tick < n.n_ticks and not n.failed and n.ready():
                        if self.stop:
                            break
                        self.current = n
                        n.run_tick()
                        ran += 1
                        urgent = urgent or n.fed_remotely
                if ran == before:
                    break
                if urgent:   # a sweep that answered other processes: send it now (one put a
                    for flush in self.flush:   # process); what runs ahead of them rides with
                        flush()                # the next such sweep or the pass's end (the worker)
        finally:
            self.current = None
        return ran

    def rebase(self, from_tick: int, start_ns: int) -> None:
        for n in self.nodes:
            n.rebases.append((from_tick, start_ns))

    def drain(self, horizon: int) -> None:
        """After a failure: run what can still run (so the recorder logs every tick completed before
        it), ignoring further errors."""
        for _ in range(len(self.nodes) + 1):
            try:
                self.run_ready(horizon)
                return
            except StepError:
                continue

    def stalled_report(self) -> str:
        parts = []
        for n in self.nodes:
            if n.done:
                continue
            waiting = [b.topic for b in n.inputs if b.received < b.required(n.next_tick)]
            parts.append(f"{n.name} at tick {n.next_tick} waits for {', '.join(waiting) or 'the clock'}")
        return "; ".join(parts)

    def busy(self) -> tuple[Node, str, int] | None:
        """(node, phase, tick) of the call running now, or None when waiting for inputs."""
        n = self.current
        return None if n is None else (n, self.phase, n.next_tick)


class Watchdog:
    """Names a component whose call (step, setup, reset) has not returned for ``timeout_s``.

    ``check()`` is called from another thread now and then; it compares what the executor is busy
    with against the previous look, so the executor itself pays two attribute writes a step."""

    def __init__(self, ex: Executor, timeout_s: float | None, now_ns: Callable[[], int]):
        self.ex = ex
        self.timeout_ns = None if not timeout_s else int(timeout_s * 1e9)
        self.now_ns = now_ns
        self._seen: tuple | None = None
        self._since = 0

    def check(self) -> str | None:
        """A one-line description of the stuck call, or None."""
        busy = self.ex.busy()
        if busy is None or self.timeout_ns is None:
            self._seen = None
            return None
        node, phase, tick = busy
        key = (id(node), phase, tick, node.steps)
        now = self.now_ns()
        if key != self._seen:
            self._seen, self._since = key, now
            return None
        if now - self._since < self.timeout_ns:
            return None
        where = (f"its step at tick {tick} (t={(node.start_ns + tick * node.tick_ns) / 1e9:.3f} s)"
                 if phase == "step" else phase)
        return (f"component {node.name!r} did not return from {where} within "
                f"{self.timeout_ns / 1e9:g} s (--tick-timeout)")
