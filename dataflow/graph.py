"""Graph files: YAML -> validated, frozen objects.

Every error is a :class:`GraphError` whose text is one line naming the file, the line and the
key: ``graphs/sil.yaml:14: components.controller.params.kpp: unknown param (known: kp, ki)``.
Nothing runs and nothing is written before a graph validates.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import math
import pathlib
import re
from typing import Any

import yaml

from .component import POLICIES, Component, Input
from .message import same_schema
from .events import EVENTS, Event, EventSource, EventSpec, get_path
from .params import ParamError, build_params, files_unchecked, param_keys
from .resolve import resolve_name
from .units import parse_duration

__all__ = ["GraphError", "Graph", "ComponentSpec", "EdgeSpec", "ClockSpec", "RecordSpec", "load_graph",
           "parse_graph", "parse_set", "RECORDER", "read_text", "settable_keys", "parse_yaml", "load_yaml", "MAX_YAML_NODES",
           "MAX_YAML_DEPTH"]

RECORDER = "recorder"
VIEWER = "viewer"      # the live view ``--live`` adds (dataflow.live); never in the graph's text
ROS2 = "ros2"          # the ROS 2 bridge ``--ros2`` adds (dataflow.ros2_live); never in the graph's text


def _viewer_class() -> type:
    from .live import LiveView
    return LiveView


def _ros2_class() -> type:
    from .ros2_live import Ros2Bridge
    return Ros2Bridge


#: the taps a command adds beside the recorder (Graph.with_tap), by their reserved names
_TAPS = {VIEWER: _viewer_class, ROS2: _ros2_class}
TAPS = tuple(_TAPS)
_FLOAT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_TOP_KEYS = {"name", "description", "seed", "clock", "record", "components", "report", "hosts", "clock_host",
             "cpus", "events", "ros2"}
_CLOCK_KEYS = {"period", "duration", "mode", "speed", "window", "start"}
_RECORD_KEYS = {"topics", "exclude", "process", "host", "compression", "chunk_size", "chunk_duration",
                "ros2_names"}
_COMP_KEYS = {"type", "params", "inputs", "period", "process", "host", "description"}
_INPUT_KEYS = {"from", "delay", "policy", "tolerance"}
_EVENT_KEYS = {"name", "at", "when", "set", "description"}
_WHEN_KEYS = {"topic", "field", "above", "below"}


class GraphError(ValueError):
    """A graph that cannot run; ``str()`` is one line: ``file:line: key: message``."""

    def __init__(self, file: str, line: int | None, key: str, message: str):
        where = f"{file}:{line}" if line else file
        super().__init__(f"{where}: {key}: {message}" if key else f"{where}: {message}")
        self.file, self.line, self.key, self.message = file, line, key, message

    def __reduce__(self):   # crosses process boundaries (a pool of runs)
        return (GraphError, (self.file, self.line, self.key, self.message))


@dataclasses.dataclass(frozen=True)
class ClockSpec:
    period_ns: int = 5_000_000
    duration_ns: int = 10_000_000_000
    mode: str = "sim"            # sim | realtime
    speed: float = 1.0
    window: int = 256            # sim mode: how many ticks a process may run ahead of the slowest
    start_ns: int = 0            # simulation time of tick 0 (a replay starts at the log's time base)

    @property
    def n_ticks(self) -> int:
        return -(-self.duration_ns // self.period_ns)


@dataclasses.dataclass(frozen=True)
class EdgeSpec:
    port: str                    # consumer input port
    src: str                     # producer component
    src_port: str
    delay: int = 0
    policy: str = "latest"
    tolerance_ns: int = 0

    @property
    def topic(self) -> str:
        return f"{self.src}/{self.src_port}"


@dataclasses.dataclass(frozen=True)
class ComponentSpec:
    name: str
    type: str                    # module:Class
    cls: type
    params: Any                  # frozen params instance
    raw_params: dict
    inputs: tuple[EdgeSpec, ...]
    period: int                  # in ticks
    process: str
    host: str | None
    seed: int
    outputs: dict = dataclasses.field(default_factory=dict)   # port -> Output (class's, or per params)
    input_ports: dict = dataclasses.field(default_factory=dict)  # port -> Input
    events: dict = dataclasses.field(default_factory=dict)  # _event_<name> port -> ((param path, value), ...)


@dataclasses.dataclass(frozen=True)
class RecordSpec:
    topics: tuple[str, ...] = ("*",)
    exclude: tuple[str, ...] = ()
    compression: str = "zstd"
    chunk_size: int = 1 << 20
    chunk_duration: int | None = 1_000_000_000   # [ns] of sim time a chunk spans at most (None: no bound);
    # so a killed recorder loses about that much of the run (the chunk it was building)
    ros2_names: bool = False     # channels named as ROS 2 topics: /component/port (dataflow.ros2)


@dataclasses.dataclass(frozen=True)
class HostSpec:
    """A machine of a distributed run: where its zenoh session listens and whom it dials."""

    name: str
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    zenoh_config: pathlib.Path | None = None   # a zenoh config file (TLS, authentication, ...)


@dataclasses.dataclass(frozen=True)
class Graph:
    name: str
    file: str                    # where it was read from (for messages)
    base_dir: pathlib.Path       # relative data paths resolve against this folder
    seed: int
    clock: ClockSpec
    record: RecordSpec | None
    components: dict[str, ComponentSpec]   # in topological order (delayed edges cut)
    text: str                    # the YAML as run (after --set)
    data: dict                   # the plain data as run
    report: str | None = None
    cpus: dict = dataclasses.field(default_factory=dict)   # process -> CPU list (affinity)
    hosts: dict = dataclasses.field(default_factory=dict)  # name -> HostSpec
    clock_host: str | None = None                          # the host that keeps the clock

    def host_of(self, process: str) -> str | None:
        """The host a placement group runs on (the clock host when it names none)."""
        for c in self.components.values():
            if c.process == process:
                return c.host or self.clock_host
        return self.clock_host

    @property
    def topics(self) -> dict[str, type]:
        return {f"{c.name}/{p}": o.type for c in self.components.values() for p, o in c.outputs.items()
                if c.name != RECORDER and c.name not in _TAPS}

    def without_recorder(self) -> "Graph":
        """The same graph with its recorder left out (``--no-record``)."""
        if self.record is None:
            return self
        data = dict(self.data)
        data["record"] = False
        return dataclasses.replace(self, record=None, data=data,
                                   text=yaml.safe_dump(data, sort_keys=False),
                                   components={n: c for n, c in self.components.items() if n != RECORDER})

    def without_unread(self) -> "Graph":
        """The graph without its components marked ``skip_when_unread`` whose outputs no component
        reads (repeated: one left out may leave another unread).  A graph on several hosts is
        kept whole: each host reads its own copy of the file."""
        comps = dict(self.components)
        while not self.hosts:
            read = {e.src for c in comps.values() for e in c.inputs}
            unread = [n for n, c in comps.items()
                      if getattr(c.cls, "skip_when_unread", False) and c.outputs and n not in read]
            if not unread:
                break
            for n in unread:
                del comps[n]
        if len(comps) == len(self.components):
            return self
        data = dict(self.data)
        data["components"] = {n: v for n, v in (data.get("components") or {}).items() if n in comps}
        return dataclasses.replace(self, components=comps, data=data, text=yaml.safe_dump(data, sort_keys=False))

    def with_tap(self, name: str, params: Any, in_process: str | None = None) -> "Graph":
        """The same graph with a tap beside its recorder: the live view (``viewer``, ``--live``,
        :mod:`dataflow.live`) or the ROS 2 bridge (``ros2``, ``--ros2``, :mod:`dataflow.ros2_live`),
        wired to the topics the recorder records (every topic without one), in its placement group
        (one of its own, named after it, without one).  The graph's text and data do not change:
        the log cannot tell."""
        cls = _TAPS[name]()
        if name in self.components:
            raise GraphError(self.file, None, f"components.{name}",
                             f"the name is reserved for the {cls.role} that {cls.flag} adds: rename the component")
        rec = self.components.get(RECORDER)
        if rec is not None:
            edges, process, host = rec.inputs, rec.process, rec.host
        else:
            edges = tuple(EdgeSpec(t, *t.split("/"), delay=0, policy="fifo") for t in sorted(self.topics))
            process, host = name, None
        process = in_process or process   # a worker is told where the supervisor put it
        period = cls.thinning(params, self.clock)   # ticks between its steps; 0: every tick, every sample
        policy = "latest" if period else "fifo"
        edges = tuple(dataclasses.replace(e, policy=policy) for e in edges)
        spec = ComponentSpec(name, f"{cls.__module__}:{cls.__name__}", cls, params, {}, edges, period or 1, process,
                             host, derive_seed(self.seed, name), {}, {e.port: Input(None, policy) for e in edges})
        return dataclasses.replace(self, components={**self.components, name: spec})

    def processes(self) -> dict[str, list[str]]:
        groups: dict[str, list[str]] = {}
        for c in self.components.values():
            groups.setdefault(c.process, []).append(c.name)
        return groups


# ---------------------------------------------------------------------------------------------
# YAML with line numbers, guarded: a bounded number of nodes after alias expansion, a bounded
# nesting depth, UTF-8 text; every failure is one GraphError line

MAX_YAML_NODES = 100_000   # nodes of the plain data, aliases expanded (an alias bomb stops here)
MAX_YAML_DEPTH = 100       # nesting levels (PyYAML's composer recurses: 5,000 "[" overflow it)


class _Loader(yaml.SafeLoader):
    """The safe loader, refusing to compose deeper than ``max_depth`` levels."""

    def __init__(self, stream: str, file: str, max_depth: int):
        super().__init__(stream)
        self._file, self._depth, self._max_depth = file, 0, max_depth

    def fetch_flow_collection_start(self, token_class):
        # the scanner looks up to 1024 characters ahead at every level of a flow collection
        # ([[[[...), quadratic in the depth: stop it before the composer would
        if self.flow_level >= self._max_depth:
            raise GraphError(self._file, self.get_mark().line + 1, "",
                             f"YAML nested deeper than {self._max_depth} levels")
        super().fetch_flow_collection_start(token_class)

    def compose_node(self, parent, index):
        if self._depth >= self._max_depth:
            line = self.peek_event().start_mark.line + 1
            raise GraphError(self._file, line, "", f"YAML nested deeper than {self._max_depth} levels")
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _Walk:
    """Node tree -> plain data and {key path: line} (after :func:`_check_expansion`)."""

    def __init__(self, file: str):
        self.file = file
        self.lines: dict = {}

    def data(self, node: yaml.Node, path: tuple) -> Any:
        self.lines.setdefault(path, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            out: dict = {}
            for knode, vnode in node.value:
                key = _scalar(knode, self.file)
                if key in out:
                    raise GraphError(self.file, knode.start_mark.line + 1, _dotted(path + (key,)), "duplicate key")
                self.lines[path + (key,)] = knode.start_mark.line + 1
                out[key] = self.data(vnode, path + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.data(v, path + (i,)) for i, v in enumerate(node.value)]
        return _scalar(node, self.file)


def _check_expansion(root: yaml.Node, file: str, max_nodes: int, max_depth: int) -> None:
    """Refuse a tree whose aliases expand beyond ``max_nodes`` nodes or ``max_depth`` levels, or
    refer to themselves, in time linear in the distinct nodes (an explicit stack, sizes memoized
    per node: a 400-byte alias bomb of 10^9 nodes is refused at once)."""
    size: dict[int, int] = {}       # id(node) -> nodes once expanded
    height: dict[int, int] = {}     # id(node) -> levels once expanded
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        kids = _children(node)
        if done:
            open_.discard(id(node))
            size[id(node)] = 1 + sum(size[id(k)] for k in kids)
            height[id(node)] = 1 + max((height[id(k)] for k in kids), default=0)
            if size[id(node)] > max_nodes:
                raise GraphError(file, node.start_mark.line + 1, "",
                                 f"the YAML expands to more than {max_nodes} nodes (aliases included)")
            if height[id(node)] > max_depth + 1:
                raise GraphError(file, node.start_mark.line + 1, "",
                                 f"YAML nested deeper than {max_depth} levels (aliases included)")
            continue
        if id(node) in size:
            continue
        if id(node) in open_:
            raise GraphError(file, node.start_mark.line + 1, "", "a YAML alias refers to itself")
        open_.add(id(node))
        stack.append((node, True))
        stack.extend((k, False) for k in kids if id(k) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for kv in node.value for n in kv]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


_SCALARS = yaml.SafeLoader("")


def _scalar(node: yaml.Node, file: str) -> Any:
    if not isinstance(node, yaml.ScalarNode):
        raise GraphError(file, node.start_mark.line + 1, "", "a mapping key must be a plain value")
    try:
        return _SCALARS.construct_object(node, deep=True)
    except yaml.YAMLError as exc:    # an unknown tag (!foo), a bad !!int ...
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise GraphError(file, node.start_mark.line + 1, "", f"invalid YAML: {problem}") from None


def read_text(path: str | pathlib.Path, what: str = "file") -> str:
    """The UTF-8 text of a file (a BOM is dropped); a one-line GraphError naming the file and,
    for bytes that are not UTF-8, the line and byte offset."""
    try:
        raw = pathlib.Path(path).read_bytes()
    except OSError as exc:
        raise GraphError(str(path), None, "", f"cannot read {what}: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise GraphError(str(path), line, "", f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start} (a binary file?)") from None


def parse_yaml(text: str, file: str = "<yaml>", *, max_nodes: int = MAX_YAML_NODES,
               max_depth: int = MAX_YAML_DEPTH) -> tuple[Any, dict]:
    """Plain data (dicts, lists, scalars) and ``{key path: line}`` from one YAML document.

    Refused with a one-line :class:`GraphError` (``file:line: message``): invalid YAML, more than
    ``max_nodes`` nodes once aliases are expanded (an alias bomb), nesting deeper than
    ``max_depth``, a mapping key that is not a scalar, a duplicate key, an unknown tag."""
    try:
        loader = _Loader(text, file, max_depth)
    except yaml.reader.ReaderError as exc:    # a control character (NUL ...): a binary file?
        line = text.count("\n", 0, exc.position) + 1
        raise GraphError(file, line, "", f"invalid YAML: character #x{exc.character:04x} at offset "
                         f"{exc.position} is not allowed (a binary file?)") from None
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise GraphError(file, line, "", f"invalid YAML: {problem}") from None
    finally:
        loader.dispose()
    if node is None:
        return None, {}
    _check_expansion(node, file, max_nodes, max_depth)
    walk = _Walk(file)
    return walk.data(node, ()), walk.lines


def load_yaml(path: str | pathlib.Path, what: str = "file", **limits: int) -> Any:
    """:func:`read_text` then :func:`parse_yaml`: the plain data of a YAML file (campaigns, tracks)."""
    return parse_yaml(read_text(path, what), str(path), **limits)[0]


def _dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


# ---------------------------------------------------------------------------------------------
# --set


def parse_set(items: list[str] | None) -> list[tuple[list[str], Any, str]]:
    """``["controller.kp=2.0"]`` -> ``[(["controller", "kp"], 2.0, "controller.kp=2.0")]``."""
    out = []
    for item in items or []:
        if "=" not in item:
            raise GraphError("--set", None, item, "expected COMPONENT.PARAM=VALUE")
        key, _, raw = item.partition("=")
        parts = key.strip().split(".")
        if (len(parts) < 2 and parts != ["seed"]) or not all(parts):
            raise GraphError("--set", None, item, "expected COMPONENT.PARAM=VALUE (or seed=N)")
        try:
            value = parse_yaml(raw, "--set")[0] if raw.strip() else ""
        except GraphError as exc:
            why = " is not valid YAML" if exc.message.startswith("invalid YAML") else f": {exc.message}"
            raise GraphError("--set", None, item, f"value {raw!r}{why}") from None
        if isinstance(value, str):   # YAML 1.1 reads 1e5 as a string; on a command line it is a number
            try:
                value = float(value) if _FLOAT.match(value) else value
            except ValueError:
                pass
        out.append((parts, value, item))
    return out


def _apply_sets(data: dict, sets: list[tuple[list[str], Any, str]], ctx: "_Ctx") -> None:
    comps = data.get("components")
    for parts, value, item in sets:
        name = parts[0]
        if parts == ["seed"]:          # the run's seed (the components' seeds derive from it)
            data["seed"] = value
            ctx.set_keys[("seed",)] = item
            continue
        if name == "clock":
            clock = data.setdefault("clock", {})
            if not isinstance(clock, dict) or len(parts) != 2:
                raise GraphError("--set", None, item, "expected clock.KEY=VALUE")
            clock[parts[1]] = value
            ctx.set_keys[("clock", parts[1])] = item
            continue
        if not isinstance(comps, dict) or name not in comps:
            known = ", ".join(comps) if isinstance(comps, dict) else "none"
            raise GraphError("--set", None, item, f"no component {name!r} (components: {known})")
        spec = comps[name]
        params = spec.setdefault("params", {}) if isinstance(spec, dict) else None
        if params is None:
            params = spec["params"] = {}
        cur = params
        for p in parts[1:-1]:
            nxt = cur.get(p)
            if not isinstance(nxt, dict):
                nxt = cur[p] = {}
            cur = nxt
        cur[parts[-1]] = value
        ctx.set_keys[("components", name, "params", *parts[1:])] = item


# ---------------------------------------------------------------------------------------------


class _Ctx:
    def __init__(self, file: str, lines: dict):
        self.file = file
        self.lines = lines
        self.set_keys: dict[tuple, str] = {}

    def err(self, path: tuple, message: str) -> GraphError:
        for n in range(len(path), 0, -1):
            if path[:n] in self.set_keys:
                return GraphError("--set", None, self.set_keys[path[:n]], message)
        line = None
        for n in range(len(path), -1, -1):
            if path[:n] in self.lines:
                line = self.lines[path[:n]]
                break
        return GraphError(self.file, line, _dotted(path), message)

    def check_keys(self, raw: dict, known: set[str], path: tuple) -> None:
        """The error for the first key of the mapping at ``path`` that is not in ``known``."""
        for k in raw:
            if k not in known:
                raise self.err(path + (k,), f"unknown key (known: {', '.join(sorted(known))})")


def load_graph(path: str | pathlib.Path, sets: list[str] | None = None, *, host: str | None = None,
               ros2_names: bool = False) -> Graph:
    """Read and validate a graph file; ``sets`` are ``--set C.P=V`` overrides; with ``host``,
    input files are checked only for the components that host runs; ``ros2_names`` turns the
    record: section's ``ros2_names`` on (``--ros2-names``)."""
    p = pathlib.Path(path)
    text = read_text(p, "graph")
    return parse_graph(text, file=str(path), base_dir=p.resolve().parent, sets=sets, host=host,
                       ros2_names=ros2_names)


def parse_graph(text: str, *, file: str = "<graph>", base_dir: pathlib.Path | str | None = None,
                sets: list[str] | None = None, host: str | None = None, ros2_names: bool = False) -> Graph:
    data, lines = parse_yaml(text, file)
    ctx = _Ctx(file, lines)
    if not isinstance(data, dict):
        raise ctx.err((), "a graph file is a mapping with name, clock and components")
    parsed_sets = parse_set(sets)
    _apply_sets(data, parsed_sets, ctx)
    changed = bool(parsed_sets)   # then the text as run is the data's, not the file's
    if ros2_names:   # --ros2-names: as if the graph said record: {ros2_names: true}
        rec = data.get("record", {})
        if rec is False or rec is None:
            raise GraphError("--ros2-names", None, "", f"{file} records nothing (record: {rec})")
        if isinstance(rec, dict) and rec.get("ros2_names") is not True:
            data["record"] = {**rec, "ros2_names": True}
            changed = True
    base = pathlib.Path(base_dir) if base_dir is not None else pathlib.Path.cwd()
    ctx.check_keys(data, _TOP_KEYS, ())
    name = data.get("name")
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", name or ""):
        raise ctx.err(("name",), f"expected a name of letters, digits, '_', '-' or '.', got {name!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ctx.err(("seed",), f"expected a non-negative integer, got {seed!r}")
    clock = _clock(data.get("clock", {}), ctx)
    record = _record(data.get("record", {"topics": ["*"]}), ctx)
    comps_raw = data.get("components")
    if not isinstance(comps_raw, dict) or not comps_raw:
        raise ctx.err(("components",), "expected a mapping of at least one component")
    specs: dict[str, ComponentSpec] = {}
    for cname, craw in comps_raw.items():
        if cname == EVENTS:
            raise ctx.err(("components", cname), "the name 'events' is reserved for the events: section's source")
        with _files_here(data, craw, host):
            specs[cname] = _component(cname, craw, clock, seed, base, ctx, record is not None)
    if data.get("events") is not None:
        _events(data["events"], specs, clock, seed, base, ctx)
    _check_edges(specs, ctx)
    if record is not None:
        rec = _recorder_spec(data.get("record") or {}, record, specs, clock, seed, ctx)
        specs[RECORDER] = rec
    order = _topo_order(specs, ctx)
    report = data.get("report")
    if report is not None and (not isinstance(report, str) or ":" not in report):
        raise ctx.err(("report",), f"expected module:function, got {report!r}")
    cpus = _cpus(data.get("cpus"), specs, ctx)
    hosts, clock_host = _hosts(data.get("hosts"), data.get("clock_host"), specs, base, ctx)
    text_as_run = yaml.safe_dump(data, sort_keys=False) if changed else text
    g = Graph(name=name, file=file, base_dir=base, seed=seed, clock=clock, record=record,
              components={n: specs[n] for n in order}, text=text_as_run, data=data, report=report,
              cpus=cpus, hosts=hosts, clock_host=clock_host)
    if data.get("ros2") is not None:   # the ROS 2 bridge the graph asks for (as --ros2 does)
        g = g.with_tap(ROS2, _ros2_params(data["ros2"], ctx))
    return g


_ROS2_KEYS = {"domain", "namespace", "connect"}


def _ros2_params(raw: Any, ctx: _Ctx) -> Any:
    """``ros2: {domain: 0, namespace: /dataflow/sil, connect: [tcp/127.0.0.1:7447]}`` (each optional)."""
    from .ros2 import ros2_name_error
    from .ros2_live import DEFAULT_ROUTER, Ros2Bridge
    if raw is True:
        raw = {}
    if not isinstance(raw, dict):
        raise ctx.err(("ros2",), "expected a mapping with domain, namespace, connect (or true)")
    ctx.check_keys(raw, _ROS2_KEYS, ("ros2",))
    domain = raw.get("domain", 0)
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= 232:
        raise ctx.err(("ros2", "domain"), f"a ROS 2 domain id is 0 to 232, got {domain!r}")
    ns = raw.get("namespace", "")
    if ns:
        why = ros2_name_error(ns, namespace=True) if isinstance(ns, str) else "not a string"
        if why:
            raise ctx.err(("ros2", "namespace"), f"{ns!r} is not a ROS 2 namespace: {why}")
    connect = raw.get("connect", [DEFAULT_ROUTER])
    if isinstance(connect, str):
        connect = [connect]
    if not isinstance(connect, list) or not all(isinstance(c, str) for c in connect):
        raise ctx.err(("ros2", "connect"), f"expected a list of zenoh endpoints, got {connect!r}")
    return Ros2Bridge.Params(domain=domain, namespace=ns, connect=tuple(connect))


_HOST_KEYS = {"listen", "connect", "zenoh_config"}


def _hosts(raw: Any, clock_host: Any, specs: dict[str, ComponentSpec], base: pathlib.Path, ctx: _Ctx
           ) -> tuple[dict[str, HostSpec], str | None]:
    """``hosts: {name: {listen: [...], connect: [...], zenoh_config: file}}`` and ``clock_host``."""
    used = {c.host for c in specs.values() if c.host}
    if raw is None:
        if used:
            c = next(c for c in specs.values() if c.host)
            raise ctx.err(("components", c.name, "host"), "a component names a host, but the graph has no hosts: section")
        if clock_host is not None:
            raise ctx.err(("clock_host",), "clock_host needs a hosts: section")
        return {}, None
    if not isinstance(raw, dict) or not raw:
        raise ctx.err(("hosts",), "expected a mapping host: {listen: [...], connect: [...]}")
    out = {}
    for name, h in raw.items():
        path = ("hosts", name)
        if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
            raise ctx.err(path, "host names are letters, digits, '_', '-' or '.'")
        h = h or {}
        if not isinstance(h, dict):
            raise ctx.err(path, "expected a mapping with listen, connect, zenoh_config")
        ctx.check_keys(h, _HOST_KEYS, path)
        eps = {}
        for k in ("listen", "connect"):
            v = h.get(k, [])
            v = [v] if isinstance(v, str) else v
            if not isinstance(v, list) or not all(isinstance(e, str) and "/" in e for e in v):
                raise ctx.err(path + (k,), f"expected a list of zenoh endpoints such as tcp/127.0.0.1:7447, got {v!r}")
            eps[k] = tuple(v)
        zc = h.get("zenoh_config")
        if zc is not None:
            if not isinstance(zc, str):
                raise ctx.err(path + ("zenoh_config",), f"expected a file name, got {zc!r}")
            zc = (base / zc).resolve()
            if not zc.exists():
                raise ctx.err(path + ("zenoh_config",), f"no such file: {zc}")
        out[name] = HostSpec(name, eps["listen"], eps["connect"], zc)
    for c in specs.values():
        if c.host is not None and c.host not in out:
            raise ctx.err(("components", c.name, "host"), f"no host {c.host!r} (hosts: {', '.join(out)})")
    if clock_host is None:
        clock_host = next(iter(out))
    if clock_host not in out:
        raise ctx.err(("clock_host",), f"no host {clock_host!r} (hosts: {', '.join(out)})")
    by_proc: dict[str, set] = {}
    for c in specs.values():
        by_proc.setdefault(c.process, set()).add(c.host or clock_host)
    for proc, hs in by_proc.items():
        if len(hs) > 1:
            c = next(c for c in specs.values() if c.process == proc)
            raise ctx.err(("components", c.name, "process"),
                          f"process {proc!r} spans hosts {', '.join(sorted(hs))}: a process runs on one host")
    return out, clock_host


def _cpus(raw: Any, specs: dict[str, ComponentSpec], ctx: _Ctx) -> dict[str, tuple[int, ...]]:
    """``cpus: {process: [0, 1]}``: the CPUs each placement group's worker may run on."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ctx.err(("cpus",), "expected a mapping process: [cpu, ...]")
    procs = {c.process for c in specs.values()}
    import os
    n = os.cpu_count() or 1
    out = {}
    for proc, v in raw.items():
        if proc not in procs:
            raise ctx.err(("cpus", proc), f"no process {proc!r} (processes: {', '.join(sorted(procs))})")
        v = [v] if isinstance(v, int) and not isinstance(v, bool) else v
        if (not isinstance(v, list) or not v
                or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < n for c in v)):
            raise ctx.err(("cpus", proc), f"expected CPU numbers between 0 and {n - 1}, got {v!r}")
        out[proc] = tuple(v)
    return out


def _duration(v: Any, path: tuple, ctx: _Ctx, *, positive: bool = True) -> int:
    try:
        ns = parse_duration(v)
    except ValueError as exc:
        raise ctx.err(path, str(exc)) from None
    if positive and ns <= 0:
        raise ctx.err(path, f"must be positive, got {v!r}")
    return ns


def _clock(raw: Any, ctx: _Ctx) -> ClockSpec:
    if not isinstance(raw, dict):
        raise ctx.err(("clock",), "expected a mapping with period, duration, mode")
    ctx.check_keys(raw, _CLOCK_KEYS, ("clock",))
    period = _duration(raw.get("period", "5ms"), ("clock", "period"), ctx)
    duration = _duration(raw.get("duration", "10s"), ("clock", "duration"), ctx)
    mode = raw.get("mode", "sim")
    if mode not in ("sim", "realtime"):
        raise ctx.err(("clock", "mode"), f"expected sim or realtime, got {mode!r}")
    speed = raw.get("speed", 1.0)
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0 < speed < math.inf:
        raise ctx.err(("clock", "speed"), f"expected a positive number, got {speed!r}")
    window = raw.get("window", 256)
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ctx.err(("clock", "window"), f"expected a positive integer, got {window!r}")
    start = _duration(raw.get("start", 0), ("clock", "start"), ctx, positive=False)
    return ClockSpec(period, duration, mode, float(speed), window, start)


def _record(raw: Any, ctx: _Ctx) -> RecordSpec | None:
    if raw is False or raw is None:
        return None
    if not isinstance(raw, dict):
        raise ctx.err(("record",), "expected a mapping (topics, exclude, process) or false")
    ctx.check_keys(raw, _RECORD_KEYS, ("record",))
    pats = []
    for key in ("topics", "exclude"):
        v = raw.get(key, ["*"] if key == "topics" else [])
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ctx.err(("record", key), "expected a list of topic patterns such as vehicle/*")
        pats.append(tuple(v))
    comp = raw.get("compression", "zstd")
    if comp not in ("zstd", "lz4", "none"):
        raise ctx.err(("record", "compression"), f"expected zstd, lz4 or none, got {comp!r}")
    chunk = raw.get("chunk_size", 1 << 20)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1024:
        raise ctx.err(("record", "chunk_size"), f"expected an integer >= 1024 (bytes), got {chunk!r}")
    dur = raw.get("chunk_duration", "1s")     # null: only chunk_size bounds a chunk
    if dur is not None:
        try:
            dur = parse_duration(dur)
            if dur <= 0:
                raise ValueError(f"expected a duration > 0 such as 1s, got {raw['chunk_duration']!r}")
        except ValueError as exc:
            raise ctx.err(("record", "chunk_duration"), str(exc)) from None
    ros2 = raw.get("ros2_names", False)
    if not isinstance(ros2, bool):
        raise ctx.err(("record", "ros2_names"), f"expected true or false, got {ros2!r}")
    return RecordSpec(pats[0], pats[1], comp, chunk, dur, ros2)


def resolve_type(type_name: str, base_dir: pathlib.Path | None = None) -> type:
    """The Component class ``module:Class`` names (found as :func:`dataflow.resolve.resolve_name`
    says: on sys.path, beside the graph in ``base_dir`` or its parents, or through its package's
    MOVED table); raises ValueError with a one-line reason."""
    if not isinstance(type_name, str) or ":" not in type_name:
        raise ValueError(f"expected module:Class, got {type_name!r}")
    obj = resolve_name(type_name, base_dir)
    if not (isinstance(obj, type) and issubclass(obj, Component)):
        raise ValueError(f"{type_name} is not a dataflow Component class")
    return obj


def settable_keys(path: str | pathlib.Path) -> list[str]:
    """The ``--set`` keys of a graph file (``clock.duration``, ``vehicle.mu``, ``vehicle.vehicle.mass``
    ...), read from its components' ``Params`` without validating the graph (for completion)."""
    p = pathlib.Path(path)
    data = load_yaml(p, "graph")
    keys = [f"clock.{k}" for k in sorted(_CLOCK_KEYS)]
    comps = data.get("components") if isinstance(data, dict) else None
    for name, raw in (comps or {}).items() if isinstance(comps, dict) else ():
        try:
            cls = resolve_type(raw.get("type"), p.resolve().parent)
        except (ValueError, AttributeError):
            continue
        keys += [f"{name}.{k}" for k in param_keys(cls.Params)]
    return keys


def derive_seed(seed: int, name: str) -> int:
    """A per-component seed from the run's seed and the component's name (stable across runs)."""
    import hashlib
    h = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def _files_here(data: dict, raw: Any, host: str | None):
    """Check a component's input files unless ``host`` is given and another host runs it."""
    hosts = data.get("hosts")
    if host is None or not isinstance(hosts, dict) or not hosts or not isinstance(raw, dict):
        return contextlib.nullcontext()
    runs_on = raw.get("host") or data.get("clock_host") or next(iter(hosts))
    return contextlib.nullcontext() if runs_on == host else files_unchecked()


def _component(name: Any, raw: Any, clock: ClockSpec, seed: int, base: pathlib.Path, ctx: _Ctx,
               recording: bool) -> ComponentSpec:
    path = ("components", name)
    if not isinstance(name, str) or not _NAME.match(name):
        raise ctx.err(path, "component names are lower-case identifiers (a-z, 0-9, _)")
    if name == RECORDER and recording:
        raise ctx.err(path, "the name 'recorder' is reserved for the recorder the record: section adds")
    if not isinstance(raw, dict):
        raise ctx.err(path, "expected a mapping with type, params, inputs")
    ctx.check_keys(raw, _COMP_KEYS, path)
    if "type" not in raw:
        raise ctx.err(path, "missing key 'type' (module:Class)")
    try:
        cls = resolve_type(raw["type"], base)
    except ValueError as exc:
        raise ctx.err(path + ("type",), str(exc)) from None
    raw_params = raw.get("params") or {}
    try:
        params = build_params(cls.Params, raw_params, base_dir=base)
    except ParamError as exc:
        keypath = tuple(exc.key.replace("[", ".").replace("]", "").split(".")) if exc.key else ()
        keypath = tuple(int(k) if k.isdigit() else k for k in keypath if k != "")
        if keypath[:1] == ("params",):   # a check of the whole params (a __post_init__): the key is params
            keypath = keypath[1:]
        raise ctx.err(path + ("params",) + keypath, exc.message) from None
    declared, outputs = cls.inputs_spec, cls.outputs_spec
    ports_for = getattr(cls, "ports_for", None)
    if ports_for is not None:   # ports that depend on params (the replay player)
        try:
            declared, outputs = ports_for(params)
        except (ValueError, OSError) as exc:
            raise ctx.err(path + ("params",), str(exc)) from None
    period = 1
    if "period" in raw:
        pns = _duration(raw["period"], path + ("period",), ctx)
        if pns % clock.period_ns:
            raise ctx.err(path + ("period",), f"{raw['period']} is not a multiple of the clock period "
                          f"({clock.period_ns / 1e6:g} ms)")
        period = pns // clock.period_ns
    process = raw.get("process", name)
    if not isinstance(process, str) or not re.match(r"^[A-Za-z0-9_.-]+$", process):
        raise ctx.err(path + ("process",), f"expected a process name, got {process!r}")
    host = raw.get("host")
    if host is not None and not isinstance(host, str):
        raise ctx.err(path + ("host",), f"expected a host name, got {host!r}")
    inputs_raw = raw.get("inputs") or {}
    if not isinstance(inputs_raw, dict):
        raise ctx.err(path + ("inputs",), "expected a mapping port: producer/port")
    edges = []
    for port, e in inputs_raw.items():
        ipath = path + ("inputs", port)
        if port not in declared:
            raise ctx.err(ipath, f"{cls.__name__} has no input {port!r} (inputs: {', '.join(declared) or 'none'})")
        edges.append(_edge(port, e, declared[port], ipath, ctx))
    for port in declared:
        if port not in inputs_raw:
            raise ctx.err(path + ("inputs",), f"input {port!r} is not connected")
    return ComponentSpec(name, raw["type"], cls, params, raw_params, tuple(edges), period, process, host,
                         derive_seed(seed, name), dict(outputs), dict(declared))


def _events(raw: Any, specs: dict[str, ComponentSpec], clock: ClockSpec, seed: int, base: pathlib.Path,
            ctx: _Ctx) -> None:
    """The ``events:`` section -> an ``events`` source component, and one input per target."""
    if not isinstance(raw, list) or not raw:
        raise ctx.err(("events",), "expected a list of events, each with at or when, and set")
    schedule: list[EventSpec] = []
    targets: dict[str, dict] = {}        # component -> {port: changes}
    for i, ev in enumerate(raw):
        path = ("events", i)
        if not isinstance(ev, dict):
            raise ctx.err(path, "expected a mapping with name, at or when, and set")
        ctx.check_keys(ev, _EVENT_KEYS, path)
        name = ev.get("name", f"e{i}")
        if not isinstance(name, str) or not _NAME.match(name):
            raise ctx.err(path + ("name",), "event names are lower-case identifiers (a-z, 0-9, _)")
        if any(e.name == name for e in schedule):
            raise ctx.err(path + ("name",), f"two events are named {name!r}")
        if ("at" in ev) == ("when" in ev):
            raise ctx.err(path, "an event has exactly one of at (a time) or when (a condition)")
        at_ns, cond = None, {}
        if "at" in ev:
            at_ns = _duration(ev["at"], path + ("at",), ctx, positive=False)
        else:
            cond = _when(ev["when"], specs, path + ("when",), ctx)
        changes = _event_changes(ev.get("set"), specs, base, path + ("set",), ctx)
        spec = EventSpec(name, i, at_ns, changes=tuple(changes), **cond)
        schedule.append(spec)
        for comp, ppath, value in changes:
            if not getattr(specs[comp].cls, "replays_log", False):
                targets.setdefault(comp, {}).setdefault(f"_event_{name}", []).append((ppath, value))
    # the source runs beside the first component an event changes (or the first component)
    aimed = [c for e in schedule for c, _, _ in e.changes]
    first = specs[aimed[0]] if aimed else next(iter(specs.values()))
    params = EventSource.Params(schedule=tuple(schedule))
    ins, outs = EventSource.ports_for(params)
    edges = tuple(EdgeSpec(f"when_{e.name}", *e.topic.split("/"), delay=1, policy="latest")
                  for e in schedule if e.topic)
    specs[EVENTS] = ComponentSpec(EVENTS, "dataflow.events:EventSource", EventSource, params, {}, edges, 1,
                                  first.process, first.host, derive_seed(seed, EVENTS), outs, ins)
    for comp, ports in targets.items():
        c = specs[comp]
        extra = tuple(EdgeSpec(port, EVENTS, port[len("_event_"):], 0, "fifo") for port in ports)
        specs[comp] = dataclasses.replace(
            c, inputs=c.inputs + extra,
            input_ports={**c.input_ports, **{port: Input(Event, "fifo") for port in ports}},
            events={port: tuple(ch) for port, ch in ports.items()})


def _when(raw: Any, specs: dict[str, ComponentSpec], path: tuple, ctx: _Ctx) -> dict:
    if not isinstance(raw, dict):
        raise ctx.err(path, "expected {topic: component/port, field: NAME, above: X} (or below: X)")
    ctx.check_keys(raw, _WHEN_KEYS, path)
    topic = raw.get("topic")
    src, port = _topic_of(topic, path + ("topic",), ctx)
    if src not in specs or port not in specs[src].outputs:
        known = sorted(f"{c.name}/{p}" for c in specs.values() for p in c.outputs)
        raise ctx.err(path + ("topic",), f"no topic {topic!r} (topics: {', '.join(known)})")
    mtype = specs[src].outputs[port].type
    fld = raw.get("field")
    numeric = [f for f, t in zip(mtype.fields, mtype.field_types) if t != "bool"]
    if fld not in numeric:
        raise ctx.err(path + ("field",), f"{topic} ({mtype.__name__}) has no numeric field {fld!r} "
                      f"(fields: {', '.join(numeric)})")
    if ("above" in raw) == ("below" in raw):
        raise ctx.err(path, "a condition has exactly one of above: X or below: X")
    key = "above" if "above" in raw else "below"
    thr = raw[key]
    if isinstance(thr, bool) or not isinstance(thr, (int, float)) or not math.isfinite(thr):
        raise ctx.err(path + (key,), f"expected a number, got {thr!r}")
    return {"topic": topic, "field": fld, "above": key == "above", "threshold": float(thr)}


def _event_changes(raw: Any, specs: dict[str, ComponentSpec], base: pathlib.Path, path: tuple,
                   ctx: _Ctx) -> list:
    import copy
    if raw is None:     # a marker: recorded on its topic, changes nothing
        return []
    if not isinstance(raw, dict):
        raise ctx.err(path, "expected a mapping COMPONENT.PARAM: VALUE")
    out = []
    for key, value in raw.items():
        kpath = path + (key,)
        parts = str(key).split(".")
        if len(parts) < 2 or not all(parts):
            raise ctx.err(kpath, "expected COMPONENT.PARAM")
        comp, ppath = parts[0], tuple(parts[1:])
        c = specs.get(comp)
        if c is None or comp == RECORDER:
            raise ctx.err(kpath, f"no component {comp!r} (components: {', '.join(n for n in specs if n != RECORDER)})")
        if getattr(c.cls, "replays_log", False):
            # a replay's player: its outputs come from the log, which holds the change's effect;
            # the event is still published (same value), the player is left alone
            out.append((comp, ppath, value))
            continue
        tunable = getattr(c.cls, "tunable", frozenset())
        if ppath[0] not in tunable:
            raise ctx.err(kpath, f"{c.cls.__name__}.{ppath[0]} cannot change during a run "
                          f"(tunable: {', '.join(sorted(tunable)) or 'none'})")
        raw_params = copy.deepcopy(c.raw_params)
        cur = raw_params
        for p in ppath[:-1]:
            nxt = cur.get(p)
            if not isinstance(nxt, dict):
                nxt = cur[p] = {}
            cur = nxt
        cur[ppath[-1]] = value
        try:
            built = build_params(c.cls.Params, raw_params, base_dir=base)
        except ParamError as exc:
            inner = exc.key not in ("", "params", ".".join(ppath))
            raise ctx.err(kpath, f"{exc.key}: {exc.message}" if inner else exc.message) from None
        out.append((comp, ppath, get_path(built, ppath)))
    return out


def _edge(port: str, e: Any, spec: Input, ipath: tuple, ctx: _Ctx) -> EdgeSpec:
    if isinstance(e, str):
        e = {"from": e}
    if not isinstance(e, dict):
        raise ctx.err(ipath, "expected producer/port or a mapping with from, delay, policy")
    ctx.check_keys(e, _INPUT_KEYS, ipath)
    src, src_port = _topic_of(e.get("from"), ipath + ("from",), ctx)
    delay = e.get("delay", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ctx.err(ipath + ("delay",), f"expected a number of ticks >= 0, got {delay!r}")
    policy = e.get("policy", spec.policy)
    if policy not in POLICIES:
        raise ctx.err(ipath + ("policy",), f"unknown policy {policy!r} (known: {', '.join(POLICIES)})")
    tol = spec.tolerance
    if "tolerance" in e:
        tol = _duration(e["tolerance"], ipath + ("tolerance",), ctx, positive=False)
    return EdgeSpec(port, src, src_port, delay, policy, tol)


def _topic_of(v: Any, path: tuple, ctx: _Ctx) -> tuple[str, str]:
    """(component, port) of a ``component/port`` value."""
    if not isinstance(v, str) or v.count("/") != 1:
        raise ctx.err(path, f"expected component/port, got {v!r}")
    src, port = v.split("/")
    return src, port


def _check_edges(specs: dict[str, ComponentSpec], ctx: _Ctx) -> None:
    for c in specs.values():
        for e in c.inputs:
            ipath = ("components", c.name, "inputs", e.port)
            src = specs.get(e.src)
            if src is None:
                raise ctx.err(ipath + ("from",) if (ipath + ("from",)) in ctx.lines else ipath,
                              f"no component {e.src!r} (components: {', '.join(specs)})")
            out = src.outputs.get(e.src_port)
            if out is None:
                raise ctx.err(ipath + ("from",) if (ipath + ("from",)) in ctx.lines else ipath,
                              f"{e.src} ({src.cls.__name__}) has no output {e.src_port!r} "
                              f"(outputs: {', '.join(src.outputs) or 'none'})")
            want = c.input_ports[e.port].type
            # the same schema is the same type (a replay's player builds its port types from the
            # log's schemas, possibly before the component's module is imported)
            if want is not None and not same_schema(out.type, want):
                raise ctx.err(ipath, f"type mismatch: {e.topic} carries {out.type.schema_name}, "
                              f"{c.name}.{e.port} expects {want.schema_name}")


def _recorder_spec(raw: dict, rec: RecordSpec, specs: dict[str, ComponentSpec], clock: ClockSpec,
                   seed: int, ctx: _Ctx) -> ComponentSpec:
    from .record import Recorder
    topics = sorted(f"{c.name}/{p}" for c in specs.values() for p in c.outputs)
    for pat in rec.topics:
        if not any(fnmatch.fnmatchcase(t, pat) for t in topics):
            raise ctx.err(("record", "topics"), f"pattern {pat!r} matches no topic (topics: {', '.join(topics)})")
    chosen = [t for t in topics if any(fnmatch.fnmatchcase(t, p) for p in rec.topics)
              and not any(fnmatch.fnmatchcase(t, p) for p in rec.exclude)]
    if rec.ros2_names:
        _check_ros2_names(chosen, specs, ctx)
    edges = tuple(EdgeSpec(t, *t.split("/"), delay=0, policy="fifo") for t in chosen)
    params = Recorder.Params(compression=rec.compression, chunk_size=rec.chunk_size,
                             chunk_duration=rec.chunk_duration, ros2_names=rec.ros2_names)
    process = raw.get("process", RECORDER)
    if not isinstance(process, str) or not re.match(r"^[A-Za-z0-9_.-]+$", process):
        raise ctx.err(("record", "process"), f"expected a process name, got {process!r}")
    host = raw.get("host")
    ports = {t: Input(None, "fifo") for t in chosen}
    return ComponentSpec(RECORDER, "dataflow.record:Recorder", Recorder, params, {}, edges, 1, process,
                         host, derive_seed(seed, RECORDER), {}, ports)


def _check_ros2_names(topics: list[str], specs: dict[str, ComponentSpec], ctx: _Ctx) -> None:
    """record: {ros2_names: true}: each recorded topic's absolute name (/component/port) must be a
    ROS 2 name; the error names the key of the component (or event) whose name breaks the rules."""
    from .ros2 import ros2_name_error, ros2_topic
    for t in topics:
        name = ros2_topic(t)
        why = ros2_name_error(name)
        if why is None:
            continue
        comp, port = t.split("/")
        path: tuple = ("components", comp)
        what = f"component {comp!r}"
        if ros2_name_error(comp) is None:      # the port breaks the rules, not the component
            what = f"output {port!r} of {comp!r}"
            if comp == EVENTS:                 # an event's output: its name
                at = [e.index for e in specs[EVENTS].params.schedule if e.name == port]
                path, what = (("events", at[0], "name"), f"event {port!r}") if at else (path, what)
        raise ctx.err(path, f"{name} (the topic of {what}) is not a ROS 2 topic name: {why} "
                      "(record: ros2_names needs ROS 2 names: rename it, or record without)")


def _topo_order(specs: dict[str, ComponentSpec], ctx: _Ctx) -> list[str]:
    """Kahn's order over undelayed edges (ties by name); a leftover cycle is an algebraic loop."""
    deps = {n: {e.src for e in c.inputs if e.delay == 0} for n, c in specs.items()}
    order: list[str] = []
    left = dict(deps)
    while left:
        free = sorted(n for n, d in left.items() if not (d & left.keys()))
        if not free:
            cycle = _find_cycle({n: d & left.keys() for n, d in left.items()})
            first = cycle[0]
            nxt = cycle[1] if len(cycle) > 1 else first
            port = next(e.port for e in specs[nxt].inputs if e.src == first and e.delay == 0)
            raise ctx.err(("components", nxt, "inputs", port),
                          f"algebraic loop {' -> '.join(cycle + [first])}: "
                          "put delay: 1 on one edge of the cycle")
        # producers first; the recorder last among equals so it sees every topic of the tick
        order.extend(free)
        for n in free:
            del left[n]
    return order


def _find_cycle(deps: dict[str, set[str]]) -> list[str]:
    # walk producer links from any node until one repeats
    start = sorted(deps)[0]
    seen: list[str] = []
    n = start
    while n not in seen:
        seen.append(n)
        n = sorted(deps[n])[0]
    cyc = seen[seen.index(n):]
    cyc.reverse()   # producer -> consumer order
    return cyc


def tap_params(name: str, d: dict) -> Any:
    """A tap's params from their JSON form (a worker's spec): lists back to tuples."""
    cls = _TAPS[name]()
    return cls.Params(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})
