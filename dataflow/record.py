"""The recorder: a component that writes every sample it is wired to into an MCAP file.

One channel per topic (``component/port``), ``log_time`` = the sample's time ``t`` [ns],
``publish_time`` = the simulation time of the tick that published it (they differ for a sensor
with latency; replay uses it to publish the sample on the same tick), the sample's ``seq`` as
the MCAP sequence, one ``ros2msg`` schema per message type and ``cdr``
message encoding (the wire bytes as they are, which Foxglove and ROS 2 tools read).  The file is
chunked (zstd by default) and indexed, so a time window reads without scanning; in realtime mode
a closed chunk is compressed and written by the writer's thread, off the tick's path.  A chunk is
written when it holds ``chunk_size`` bytes (1 MiB: about 4 s of the SIL graphs) or, with
``chunk_duration`` (the graph's ``record: {chunk_duration: 1s}``), when it spans that much sim
time: a killed recorder loses the chunk it was building (at most that much) and, in realtime
mode, the closed chunks its writer thread had not written yet (milliseconds of wall time; at
most :data:`~dataflow.mcap_writer.QUEUE`).  Metadata
``dataflow.run`` holds the graph as run, the run id, the seeds and the package versions;
``dataflow.summary`` (written on every way out, normal or not) says how the run ended.

Each channel carries the metadata rosbag2 writes (so ``ros2 bag play`` and rosbags read the log
as a ROS 2 bag): ``offered_qos_profiles`` (:data:`dataflow.ros2.DEFAULT_QOS`: reliable, keep last
10, volatile) and ``topic_type_hash`` (the type's RIHS01 hash, :func:`dataflow.ros2.type_hash`),
computed once per channel when the file is opened.  With ``ros2_names`` (the graph's ``record:
{ros2_names: true}``, ``--ros2-names``) channels are named as ROS 2 topics, absolute:
``/vehicle/state`` for the topic ``vehicle/state``; dataflow's readers map them back.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from typing import Any

from .component import Component
from .message import Message

__all__ = ["Recorder", "Overrun"]


class Overrun(Message):
    """A realtime tick that finished after its deadline."""

    tick: int = 0
    late_ns: int = 0     # [ns] how late the tick finished


OVERRUN_TOPIC = "clock/overrun"


class Recorder(Component):
    """Writes its (fifo) inputs to MCAP; the graph loader wires one input per recorded topic."""

    @dataclasses.dataclass(frozen=True)
    class Params:
        path: pathlib.Path | None = None
        compression: str = "zstd"
        chunk_size: int = 1 << 20              # [bytes] of uncompressed records a chunk holds at most
        chunk_duration: int | None = None      # [ns] of sim time (publish time) a chunk spans at most
        ros2_names: bool = False               # channel /component/port (a ROS 2 name), not component/port

    def __init__(self, *a: Any, **kw: Any):
        super().__init__(*a, **kw)
        self.info: dict[str, Any] = {}
        self.writer = None
        self._file = None
        self.written = 0
        self.overruns_logged = 0
        self._channels: dict[str, int] = {}
        self._summary_written = False
        self._pending: dict[str, Any] | None = None

    def run_info(self, info: dict[str, Any]) -> None:
        self.info = info

    def setup(self) -> None:
        from .mcap_writer import McapWriter
        path = self.params.path
        if path is None:
            raise ValueError("recorder: no output path")
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        # unbuffered: each chunk reaches the file once it is compressed (inline, or by the writer
        # thread in realtime mode), so a killed process loses only the chunks not written yet
        # (see `dataflow recover`)
        self._file = open(path, "wb", buffering=0)
        w = McapWriter(self._file, chunk_size=self.params.chunk_size, compression=self.params.compression,
                       profile="ros2", library=f"dataflow {self.info.get('version', '')}".strip(),
                       chunk_duration=self.params.chunk_duration,
                       # realtime: chunks written off the tick's path (deadlines); sim: inline, as
                       # the thread's GIL hand-offs cost a single-process run ~10 % (measured)
                       background=self.info.get("mode") == "realtime")
        self.writer = w
        schemas: dict[str, int] = {}
        topics: dict[str, type[Message]] = {t: m for t, m in self.info.get("topics", {}).items()
                                            if t in self.inputs_spec}
        if self.info.get("mode") == "realtime":
            topics[OVERRUN_TOPIC] = Overrun
        from .ros2 import DEFAULT_QOS, ros2_topic, type_hash
        for topic in sorted(topics):
            t = topics[topic]
            sid = schemas.get(t.schema_name)
            if sid is None:
                sid = schemas[t.schema_name] = w.register_schema(
                    name=t.schema_name, encoding="ros2msg", data=t.schema_text.encode())
            try:
                rihs = type_hash(t)
            except ValueError:   # a schema ROS 2 cannot hash (a foreign log's, replayed): none, as rosbag2
                rihs = ""        # writes for a type it has no description of
            meta = {"offered_qos_profiles": DEFAULT_QOS, "topic_type_hash": rihs}
            name = ros2_topic(topic) if self.params.ros2_names else topic
            self._channels[topic] = w.register_channel(topic=name, message_encoding="cdr", schema_id=sid,
                                                       metadata=meta)
        meta = {k: (v if isinstance(v, str) else json.dumps(v, sort_keys=True))
                for k, v in self.info.get("metadata", {}).items()}
        w.add_metadata("dataflow.run", meta)

    def step(self, now: int, inputs: Any) -> None:
        w = self.writer
        w.check()          # a chunk the writer thread could not write (a full disk) fails this tick
        add = w.add_message
        ch = self._channels
        n = 0
        for topic, samples in inputs.__dict__.items():
            if topic == "new" or not samples:
                continue
            cid = ch[topic]
            for s in samples:
                add(cid, s.t, s.value._raw, now, s.seq)
            n += len(samples)
        self.written += n
        return None

    def run_event(self, kind: str, data: dict[str, Any]) -> None:
        if self.writer is None:
            if kind == "summary":   # the run ended before the file was open: say so when it is
                self._pending = data
            return
        if kind == "overrun":
            cid = self._channels.get(OVERRUN_TOPIC)
            if cid is not None:
                m = Overrun(tick=int(data["tick"]), late_ns=int(data["late_ns"]))
                t = int(data["t"])
                self.writer.add_message(cid, t, m._raw, t, int(data.get("seq", 0)))
                self.overruns_logged += 1
        elif kind == "summary":
            self._write_summary(data)

    def _write_summary(self, data: dict[str, Any]) -> None:
        if self._summary_written or self.writer is None:
            return
        self._summary_written = True
        d = dict(data)
        d.setdefault("messages", self.written)
        self.writer.add_metadata("dataflow.summary", {k: (v if isinstance(v, str) else json.dumps(v))
                                                      for k, v in d.items()})

    def teardown(self) -> None:
        if self.writer is not None:
            try:
                self._write_summary(self._pending or {"status": "aborted"})
                self.writer.finish()
            finally:
                self.writer = None
                if self._file is not None:
                    self._file.close()
                    self._file = None
