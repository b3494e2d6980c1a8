"""The component base class and its ports.

A component is a small class: typed ports declared as class attributes, frozen params, and a
``step`` the runtime calls with ``now`` (integer ns) and the inputs of the tick::

    class PI(Component):
        @dataclass(frozen=True)
        class Params:
            kp: float = 1.0
            ki: float = 0.0

        measured = Input(Scalar)
        setpoint = Input(Scalar)
        command = Output(Scalar)

        def reset(self):
            self.integral = 0.0

        def step(self, now, inputs):
            e = inputs.setpoint.value.value - inputs.measured.value.value
            ...
            return {"command": Scalar(value=u)}

A component never reads a wall clock, sleeps or opens a socket: the runtime owns the loop.
"""

from __future__ import annotations

from typing import Any, ClassVar, Iterable, Literal

from .message import Message
from .params import NoParams
from .sample import Sample

__all__ = ["Component", "Input", "Output", "Inputs", "POLICIES"]

Policy = Literal["latest", "fifo", "trigger", "sync"]
POLICIES: tuple[str, ...] = ("latest", "fifo", "trigger", "sync")


class Input:
    """An input port.

    ``policy`` is the default reading policy (the graph may override it):

    - ``latest``: the step sees the newest sample received so far (sample-and-hold), or None;
    - ``fifo``: the step sees the list of every sample received since its previous step;
    - ``trigger``: like ``latest``, but the component steps only on ticks where a trigger input
      brought a new sample (RTMaps' reactive reading);
    - ``sync``: the component steps only when every sync input holds a sample of the same time
      ``t`` (within ``tolerance`` ns); the step sees those matched samples (a resynchronizer).

    ``type`` is a :class:`Message` subclass, or None for "any type" (the recorder).
    """

    __slots__ = ("type", "policy", "tolerance", "name", "doc")

    def __init__(self, type: type[Message] | None, policy: Policy = "latest", *,
                 tolerance: int = 0, doc: str = ""):
        if policy not in POLICIES:
            raise ValueError(f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")
        self.type = type
        self.policy = policy
        self.tolerance = int(tolerance)
        self.name = ""
        self.doc = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        t = self.type.__name__ if self.type else "Any"
        return f"Input({t}, policy={self.policy!r})"


class Output:
    """An output port carrying messages of one type."""

    __slots__ = ("type", "name", "doc")

    def __init__(self, type: type[Message], *, doc: str = ""):
        self.type = type
        self.name = ""
        self.doc = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Output({self.type.__name__})"


class Inputs:
    """What a step receives: one attribute per input port (also readable as ``inputs["port"]``).

    The value is a :class:`Sample` or None for ``latest``/``trigger``/``sync`` inputs and a list of
    samples for ``fifo`` inputs.  ``inputs.new`` is the set of port names that brought a new sample
    since the previous step.
    """

    def __init__(self, values: dict[str, Any], new: Iterable[str] = ()):
        self.__dict__.update(values)
        self.__dict__["new"] = frozenset(new)

    def __getitem__(self, name: str) -> Any:
        return self.__dict__[name]

    def __contains__(self, name: str) -> bool:
        return name in self.__dict__ and name != "new"

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self.__dict__.items() if k != "new")
        return f"Inputs({body})"


class Component:
    """Base class of every component (see the module docstring).

    Set by the runtime before :meth:`setup`: ``self.name`` (the graph's name for this instance),
    ``self.params`` (the frozen params), ``self.period_ns`` (time between two of its steps) and
    ``self.seed`` (an integer derived from the run's seed and the component's name).
    """

    Params: ClassVar[type] = NoParams
    #: params a graph's ``events:`` section may change during a run (see :meth:`on_params`)
    tunable: ClassVar[frozenset[str]] = frozenset()
    #: True for a component that exists only for others to read (a viewer's pose): the runtime
    #: leaves it out of a run in which nothing reads any of its outputs (``--no-record``, no viewer)
    skip_when_unread: ClassVar[bool] = False
    inputs_spec: ClassVar[dict[str, Input]] = {}
    outputs_spec: ClassVar[dict[str, Output]] = {}

    name: str
    params: Any
    period_ns: int
    seed: int

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        ins: dict[str, Input] = {}
        outs: dict[str, Output] = {}
        for klass in reversed(cls.__mro__):
            for k, v in vars(klass).items():
                if isinstance(v, Input):
                    ins[k] = v
                elif isinstance(v, Output):
                    outs[k] = v
        clash = set(ins) & set(outs)
        if clash:
            raise TypeError(f"{cls.__name__}: port name(s) used for input and output: {sorted(clash)}")
        cls.inputs_spec = ins
        cls.outputs_spec = outs

    def __init__(self, name: str = "", params: Any = None, *, period_ns: int = 1, seed: int = 0):
        self.name = name
        self.params = self.Params() if params is None else params
        self.period_ns = period_ns
        self.seed = seed

    # ----- lifecycle (override what you need) -----------------------------------------------
    def setup(self) -> None:
        """Acquire what the component needs (read files, build tables). Called once."""

    def reset(self) -> None:
        """Return to the initial state. Called after setup, before tick 0 (and on a replay restart)."""

    def step(self, now: int, inputs: Inputs) -> dict[str, Message | Sample] | None:
        """One step at simulation time ``now`` [ns]. Return ``{port: message}``; a missing port
        means "nothing this tick"."""
        return None

    def teardown(self) -> None:
        """Release what setup acquired. Called once, on every way out of a run."""

    def on_params(self, old: Any) -> None:
        """An event changed ``self.params`` (was ``old``) just before this tick's step.  Re-derive
        what depends on them and keep the dynamic state.  The default calls :meth:`setup` again,
        which suits components whose setup only derives constants from their params."""
        self.setup()

    # ----- optional hooks for runtime-provided components ------------------------------------
    def run_info(self, info: dict[str, Any]) -> None:
        """Receives the run's description (run id, graph text, seeds) before setup."""

    def run_event(self, kind: str, data: dict[str, Any]) -> None:
        """Receives run-level events (clock overruns, the end-of-run summary) before teardown."""
