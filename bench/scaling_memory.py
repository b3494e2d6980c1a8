"""Where a worker's memory goes (bench/scaling.py's (d)): what a worker process does, phase by
phase in this one process, with the resident set (VmRSS) after each phase and the peak (VmHWM).

    python bench/scaling_memory.py sil graphs/sil.yaml sim      # the SIL's 'sim' placement group
    python bench/scaling_memory.py trivial 200 1                # a chain of 200 trivial components, K topics
    python bench/scaling_memory.py zenoh 2000                   # per declared publisher, subscriber, token
    python bench/scaling_memory.py window chain 10 2 50 1400 256 64 16   # a receiving worker's peak by clock.window

``sil``: import the runtime (dataflow.worker), load the graph (imports every component module),
build the group's nodes, import numba (when a component module of the group uses
components.jit), set each component up and reset it, open a zenoh session and declare what the
worker declares (a publisher and a subscriber a link to each other process, or in older trees one
an output and one an input topic; a liveliness token per component).  The recorder is left out.  ``trivial``: the same for a generated chain, then 1,000
ticks in this process (the executor of a worker, without zenoh) with tracemalloc's count of
the Python memory the ticks hold.  ``zenoh``: a bare session, N publishers, N subscribers, N
liveliness tokens.  ``window``: a generated graph (bench/scaling.py's shape, n, workers, K) run
for TICKS ticks with each ``clock.window`` given: the wall time a tick and each worker's peak
RSS (a worker that receives samples from another process holds zenoh's 48 KiB receive buffer of
each sample not yet taken by its Python callback, and the window bounds how many ticks, so how
many samples, may be in flight).  Last line: one JSON object, MB (``*_kb``: kB an item).
"""

from __future__ import annotations

import json
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def status() -> dict[str, float]:
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                out[line.split(":")[0]] = int(line.split()[1]) / 1024
    return out


class Phases:
    def __init__(self):
        self.last = status()["VmRSS"]
        self.out: dict[str, float] = {"python": round(self.last, 1)}

    def mark(self, name: str) -> None:
        now = status()["VmRSS"]
        self.out[name] = round(now - self.last, 2)
        self.last = now

    def result(self) -> dict:
        s = status()
        return dict(self.out, rss=round(s["VmRSS"], 1), hwm=round(s["VmHWM"], 1))


def _session():
    from dataflow.transport import free_port, open_session
    return open_session(listen=[f"tcp/127.0.0.1:{free_port()}"])


def sil(graph_path: str, process: str) -> dict:
    ph = Phases()
    import dataflow.worker  # noqa: F401
    from dataflow.graph import load_graph
    from dataflow.runtime import build_nodes
    from dataflow import transport
    from dataflow.transport import live_key, publisher
    ph.mark("import_runtime")
    g = load_graph(graph_path)
    ph.mark("load_graph_and_component_modules")
    names = [c.name for c in g.components.values() if c.process == process and c.name != "recorder"]
    nodes = build_nodes(g, names)
    ph.mark("build_nodes")
    if "components.jit" in sys.modules:
        import numba  # noqa: F401
        ph.mark("import_numba")
    for n in nodes:
        t = time.perf_counter()
        n.comp.setup()
        n.comp.reset()
        ph.mark(f"setup_{n.name}")
        ph.out[f"setup_{n.name}_s"] = round(time.perf_counter() - t, 2)
    s = _session()
    ph.mark("zenoh_session")
    if hasattr(transport, "link_key"):   # a publisher and a subscriber a pair of processes (links)
        peers = sorted({c.process for c in g.components.values()} - {process})
        decl = [publisher(s, transport.link_key("x", process, p)) for p in peers]
        decl += [s.declare_subscriber(transport.link_key("x", p, process), lambda zs: None) for p in peers]
    else:                                 # older trees: a publisher an output, a subscriber an input
        decl = [publisher(s, transport.data_key("x", o.topic)) for n in nodes for o in n.out_list]
        decl += [s.declare_subscriber(transport.data_key("x", b.topic), lambda zs: None)
                 for n in nodes for b in n.inputs]
    decl += [s.liveliness().declare_token(live_key("x", process, n.name)) for n in nodes]
    ph.mark("zenoh_declarations")
    out = ph.result()
    out["components"] = names
    for d in decl:
        d.undeclare()
    s.close()
    return out


def trivial(n: int, k: int) -> dict:
    import tracemalloc
    from scaling import Case
    ph = Phases()
    import dataflow.worker  # noqa: F401
    from dataflow.executor import Executor
    from dataflow.graph import parse_graph
    from dataflow.runtime import build_nodes
    from dataflow.transport import live_key
    ph.mark("import_runtime")
    text = Case("chain", n, 1, k).graph(300)
    tracemalloc.start()
    g = parse_graph(text, file="trivial.yaml", base_dir=ROOT)
    _, parse_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    ph.mark("parse_graph")
    ph.out["parse_graph_python_peak"] = round(parse_peak / 2**20, 2)
    ph.out["graph_text_kb"] = round(len(text) / 1024, 1)
    nodes = build_nodes(g)
    ex = Executor(nodes, g.clock.n_ticks)
    ex.connect_local()
    ph.mark("build_nodes")
    for nd in nodes:
        nd.comp.setup()
        nd.comp.reset()
    ph.mark("setup_reset")
    ex.run_ready(g.clock.n_ticks)
    ph.mark("300_ticks")
    s = _session()
    ph.mark("zenoh_session")
    toks = [s.liveliness().declare_token(live_key("x", "g0", nd.name)) for nd in nodes]
    ph.mark("zenoh_tokens")
    out = ph.result()
    out["n"], out["topics"] = n, k
    for t in toks:
        t.undeclare()
    s.close()
    return out


def zenoh(n: int) -> dict:
    ph = Phases()
    from dataflow.transport import publisher
    s = _session()
    ph.mark("session")
    pubs = [publisher(s, f"bench/mem/p{i}") for i in range(n)]
    ph.mark("publishers")
    subs = [s.declare_subscriber(f"bench/mem/s{i}", lambda zs: None) for i in range(n)]
    ph.mark("subscribers")
    toks = [s.liveliness().declare_token(f"bench/mem/t{i}") for i in range(n)]
    ph.mark("tokens")
    out = ph.result()
    for key in ("publishers", "subscribers", "tokens"):
        out[f"{key}_kb"] = round(out[key] * 1024 / n, 2)
    out["n"] = n
    for d in pubs + subs + toks:
        d.undeclare()
    s.close()
    return out


def window(shape: str, n: int, procs: int, k: int, ticks: int, windows: list[int]) -> dict:
    import scaling as S
    import tempfile
    c = S.Case(shape, n, procs, k)
    out = {"case": c.name, "ticks": ticks}
    with tempfile.TemporaryDirectory() as d:
        g = pathlib.Path(d) / "window.yaml"
        for w in windows:
            g.write_text(c.graph(ticks).replace("mode: sim}", f"mode: sim, window: {w}}}"))
            r = S.run_graph([g, "--no-record"], workers=procs)
            one = {"us_per_tick": round(r.wall_s / r.ticks * 1e6, 1),
                   "rss_mb": {p: round(v, 1) for p, v in sorted(r.rss_mb.items())}}
            out.setdefault(f"window_{w}", []).append(one)      # a window given twice: both runs
            print(json.dumps({w: one}), file=sys.stderr, flush=True)
    return out


def main(argv: list[str]) -> int:
    kind, *rest = argv
    if kind == "sil":
        out = sil(rest[0], rest[1])
    elif kind == "trivial":
        out = trivial(int(rest[0]), int(rest[1]))
    elif kind == "zenoh":
        out = zenoh(int(rest[0]))
    elif kind == "window":
        out = window(rest[0], *map(int, rest[1:5]), [int(w) for w in rest[5:]])
    else:
        raise SystemExit(f"unknown kind {kind!r}: sil GRAPH PROCESS | trivial N K | zenoh N | "
                         "window SHAPE N WORKERS K TICKS W ...")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    import os
    code = main(sys.argv[1:])
    sys.stdout.flush()
    os._exit(code)     # do not wait for zenoh's threads
