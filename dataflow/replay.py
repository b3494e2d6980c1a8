"""Replay: a graph rewrite in which players stand in for the components whose outputs a log holds.

For every replaced component a :class:`Player` of the same name takes its place, with the same
output ports (so every topic keeps its name) and no inputs; it publishes each recorded sample
on the tick that published it (the log's ``publish_time``), with its recorded time ``t`` and
bytes.  Everything else runs live under the same clock, whose time base is the log's.

- open loop: ``--replace vehicle,observer,reference`` feeds recorded sensors to a new controller;
- closed loop: ``--replace reference`` replays the exogenous input and re-runs the plant;
- replaying a log through its own graph with ``--replace reference`` reproduces it bit for bit.
"""

from __future__ import annotations

import bisect
import dataclasses
import fnmatch
import pathlib
from typing import Any

import yaml

from .component import Component, Output
from .graph import Graph, GraphError, parse_graph, read_text
from .log import LogError, log_info, read_metadata
from .mcap_read import fast_messages, log_summary
from .message import message_type_from_schema
from .params import InputFile
from .ros2 import dataflow_topic
from .sample import Sample
from .units import parse_duration

__all__ = ["Player", "replay_graph", "graph_from_log"]


class Player(Component):
    """Publishes recorded samples of ``topics`` (port -> topic in the log) tick by tick.

    Samples are loaded a block of log time at a time through the log's chunk index, so starting
    or seeking in the middle of a long log does not read it from the start."""

    replays_log = True   # an event aimed at a replayed component is published, not applied

    seekable = True
    BLOCK_NS = 10_000_000_000        # [ns] log time loaded at once
    MAX_LATENCY_NS = 2_000_000_000   # [ns] publish_time - log_time of a late sample, at most

    @dataclasses.dataclass(frozen=True)
    class Params:
        log: InputFile   # the log to replay
        topics: dict[str, str] = dataclasses.field(default_factory=dict)   # output port -> log topic
        period_ns: int = 0        # the replay clock's period (to map publish times to ticks)
        loop_start_ns: int = 0    # --loop: the window [loop_start, loop_start + loop_ns) replays
        loop_ns: int = 0          # over and over, its times shifted by a loop span each time (0: no loop)

    @classmethod
    def ports_for(cls, params: "Player.Params") -> tuple[dict, dict]:
        info = log_info(params.log)
        outs = {}
        summary = log_summary(params.log)
        by_topic = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
        for port, topic in params.topics.items():
            if topic not in info.topics or info.topics[topic].count == 0:
                raise ValueError(f"the log {params.log} has no topic {topic!r} "
                                 f"(topics: {', '.join(sorted(info.topics))})")
            sch = by_topic[topic]
            o = Output(message_type_from_schema(sch.name, sch.data.decode()))
            o.name = port
            outs[port] = o
        return {}, outs

    def setup(self) -> None:
        self._topics = {t: p for p, t in self.params.topics.items()}
        # the players of a process read a block once for all of them, only their topics
        self._wanted = _WANTED.setdefault(str(self.params.log), set())
        self._wanted.update(self.params.topics.values())
        self._types = {p: self.outputs_spec[p].type for p in self.params.topics}
        self.reset()

    def reset(self) -> None:
        self._lo = self._hi = 0       # the loaded block of publish time: [lo, hi) (none yet)
        self._expect: int | None = None   # the next tick's time when the replay runs on
        self._cursors: list[list] = []    # [port, publish times, samples, next index] a port

    def _load(self, now: int) -> None:
        """Samples published in [now, now + BLOCK_NS), one cursor a port."""
        a, b = now, now + self.BLOCK_NS
        block = _block(self.params.log, a - self.MAX_LATENCY_NS, b, self._wanted)
        self._cursors = []
        for port, topic in self.params.topics.items():
            from_bytes = self._types[port].from_bytes
            items = sorted((pt, seq, lt, data) for lt, pt, seq, data in block.get(topic, ()) if a <= pt < b)
            self._cursors.append([port, [it[0] for it in items],
                                  [Sample(lt, seq, from_bytes(data)) for pt, seq, lt, data in items], 0])
        self._lo, self._hi = a, b

    def step(self, now: int, inputs: Any) -> dict[str, Sample]:
        p = self.params
        if p.loop_ns:
            shift = (now - p.loop_start_ns) // p.loop_ns * p.loop_ns
            out = self._step(now - shift)
            return {k: Sample(s.t + shift, s.seq, s.value) for k, s in out.items()} if shift else out
        return self._step(now)

    def _step(self, now: int) -> dict[str, Sample]:
        """The samples published at ``now`` (at most one a port): the next of each cursor, unless
        the time jumped (a seek, a loop, the start) or left the block."""
        if now != self._expect or not self._lo <= now < self._hi:
            if not self._lo <= now < self._hi:
                self._load(now)
            for c in self._cursors:
                c[3] = bisect.bisect_left(c[1], now)
        self._expect = now + self.period_ns
        out = {}
        for c in self._cursors:
            i = j = c[3]
            pts = c[1]
            n = len(pts)
            while j < n and pts[j] <= now:     # at most one a port and tick
                j += 1
            if j > i:
                out[c[0]] = c[2][j - 1]
                c[3] = j
        return out


_BLOCKS: dict = {}
_WANTED: dict[str, set[str]] = {}   # log -> the topics its players in this process replay


def _block(log: pathlib.Path, start: int, end: int, topics: set[str]) -> dict:
    """The messages of ``topics`` in a window of log time, shared by the players of a process
    (one read of the file per block, not one per player); a log rewritten since is read again."""
    st = log.stat()
    key = (str(log), st.st_mtime_ns, st.st_size, start, end, frozenset(topics))
    got = _BLOCKS.get(key)
    if got is None:
        if len(_BLOCKS) >= 4:
            _BLOCKS.clear()
        got = _BLOCKS[key] = fast_messages(log, sorted(topics), start, end)
    return got


def graph_from_log(log: str | pathlib.Path) -> tuple[str, pathlib.Path, dict]:
    """The graph text a log was recorded from, the folder its paths resolve against, metadata."""
    meta = read_metadata(log).get("dataflow.run")
    if not meta or "graph" not in meta:
        raise LogError(f"{log}: no dataflow.run metadata (was it recorded by dataflow?)")
    return meta["graph"], pathlib.Path(meta.get("graph_dir") or "."), meta


def replay_graph(log: str | pathlib.Path, *, through: str | pathlib.Path | None = None,
                 replace: list[str], start: str | float | None = None, end: str | float | None = None,
                 topics: list[str] | None = None, remap: list[str] | None = None,
                 sets: list[str] | None = None, mode: str | None = None, speed: float | None = None,
                 loop: bool = False, duration: str | None = None, ros2_names: bool = False) -> Graph:
    """The rewritten graph: players for ``replace``, the rest of ``through`` (or the log's graph);
    ``ros2_names``: its log's channels get ROS 2 names (``--ros2-names``)."""
    log = pathlib.Path(log).resolve()
    info = log_info(log)
    if through is not None:
        p = pathlib.Path(through)
        text = read_text(p, "graph")
        file, base = str(through), p.resolve().parent
    else:
        text, base, _ = graph_from_log(log)
        file = f"{log} (recorded graph)"
    first = parse_graph(text, file=file, base_dir=base, sets=sets, ros2_names=ros2_names)   # validates the original
    data = first.data
    comps = data["components"]
    for name in replace:
        if name not in comps:
            raise GraphError("--replace", None, name, f"no component {name!r} in the graph "
                             f"(components: {', '.join(comps)})")
    remaps = {}
    for item in remap or []:
        a, sep, b = item.partition("=")
        a, b = dataflow_topic(a), dataflow_topic(b)    # /vehicle/state (a ROS 2 name) is vehicle/state
        if not sep or a.count("/") != 1 or b.count("/") != 1:
            raise GraphError("--remap", None, item, "expected LOG_TOPIC=GRAPH_TOPIC (component/port each)")
        remaps[b] = a
    if info.start is None:
        raise LogError(f"{log}: the log holds no messages")
    t_start = info.start if start is None else _time(start, "--start")
    t_end = info.end if end is None else _time(end, "--end")
    if not (info.start <= t_start <= info.end) or not (info.start <= t_end <= info.end) or t_end < t_start:
        raise GraphError("--start/--end", None, f"{t_start / 1e9:g}..{t_end / 1e9:g} s",
                         f"outside the log's time span {info.start / 1e9:g}..{info.end / 1e9:g} s")
    period = first.clock.period_ns
    t_start -= (t_start - first.clock.start_ns) % period     # on the graph's tick grid
    for name in replace:
        spec = first.components[name]
        ports = {}
        for port in spec.outputs:
            topic = f"{name}/{port}"
            if topics and not any(fnmatch.fnmatchcase(topic, pat) for pat in topics):
                continue
            ports[port] = remaps.get(topic, topic)
        if not ports and spec.outputs:
            raise GraphError("--topics", None, name, f"the topic filter leaves no topic of {name!r} to replay")
        new = {"type": "dataflow.replay:Player",
               "params": {"log": str(log), "topics": ports, "period_ns": period}}
        if loop:
            new["params"].update(loop_start_ns=t_start, loop_ns=t_end - t_start + period)
        if "process" in comps[name]:
            new["process"] = comps[name]["process"]
        if "host" in comps[name]:
            new["host"] = comps[name]["host"]
        comps[name] = new
    clock = dict(data.get("clock") or {})
    clock["start"] = f"{t_start}ns"
    clock["duration"] = f"{t_end - t_start + period}ns"
    if duration is not None:
        clock["duration"] = duration
    elif loop:
        clock["duration"] = "1000000h"   # until stopped (Ctrl-C, SIGTERM) or --duration
    if mode:
        clock["mode"] = mode
    if speed:
        clock["speed"] = speed
    data["clock"] = clock
    new_text = yaml.safe_dump(data, sort_keys=False)
    return parse_graph(new_text, file=f"{file} (replay)", base_dir=base)


def _time(v: str | float, what: str) -> int:
    try:
        return parse_duration(v)
    except ValueError as exc:
        raise GraphError(what, None, str(v), str(exc)) from None
