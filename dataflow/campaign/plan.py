"""Campaign files: YAML -> a validated plan -> the list of cases it asks for.

A campaign runs graphs many times with overrides (anything ``--set`` takes), each case with its
own seed, and scores every run with the metrics of the graph's report::

    name: wet-roads
    graphs: [graphs/sil.yaml, graphs/sil_pid.yaml]   # or graph: one; paths relative to this file
    duration: 30s                          # optional, as --duration
    factors:                               # any key --set takes
      vehicle.mu: [1.0, 0.85, 0.7]                    # a list: a grid axis
      vehicle.vehicle.mass: {uniform: [1360, 1840]}   # drawn per case
      observer.noise.position: {choice: [0.0, 0.002]}
      observer.noise: {choice: {none: {}, ins: {position: 0.01, angle: 0.001}}}   # named levels:
                                                      # the results show the name, the run gets the value
    samples: 10                            # random draws per grid point (default 1)
    seed: 7                                # every case's seed derives from it and the case index
    seeds: case                            # case (default) | graph: run each case with its
                                           # graph's own seed, as `dataflow run` would
    criteria:                              # a case passes when every one holds (report metrics)
      lat_abs_m: {below: 0.2}
      lost: {equals: false}
    keep_logs: failures                    # all | failures | none
    cases:                                 # optional explicit cases (each crossed with the factors)
      - {name: hard, graph: graphs/sil.yaml, set: {reference.source: ../data/hard.mcap}, tags: {drive: hard}}
      - name: pid                          # edit: what --set cannot change (a component's type, a
        graph: graphs/sil.yaml             #   section): dotted graph keys replaced, null removes one
        edit: {components.controller.type: "components.control.controllers:PIDController"}
        set: [*noisy, {vehicle.mu: 0.7}]   # set and edit: a mapping or a list of them, applied in
                                           #   order (*noisy: a YAML anchor set on an earlier case)
        factors: {observer.seed: [0, 1, 2]}   # grid axes crossed with this case alone (after the
                                           #   campaign's factors; not one of theirs)

A top-level key ``x-NAME`` is ignored: the place for YAML anchors (``x-noise: {ins: &ins {...}}``)
that cases share (``set: [*ins, {vehicle.mu: 0.7}]``).

Cases are numbered in a fixed order (explicit cases, then graphs, then the grid in the file's
order of factors, a case's own factors last, then samples), so a case's id, overrides and seed
never depend on how many workers run them or where.  Random factors are drawn from a generator
seeded by the campaign seed and the case index alone.  With ``seeds: graph`` every case runs with
the seed its graph file gives (``seed:``, default 0; a case's own ``set: {seed: N}`` wins), the
seed ``dataflow run`` uses: a campaign that reproduces earlier single runs gets their noise draws
bit for bit.  Every error is a one-line :class:`~dataflow.graph.GraphError` (``file:line: key:
message``), raised before anything runs or is written.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import itertools
import math
import pathlib
from typing import Any

import numpy as np

from ..graph import GraphError, parse_yaml, read_text
from ..units import parse_duration

__all__ = ["Campaign", "Case", "Criterion", "load_campaign", "parse_campaign", "case_seed", "graph_seed"]

_KEYS = {"name", "description", "graph", "graphs", "duration", "factors", "samples", "seed", "seeds",
         "criteria", "keep_logs", "cases", "metrics", "summary", "processes"}
_CASE_KEYS = {"name", "graph", "set", "edit", "tags", "factors"}
_TESTS = ("below", "above", "at_most", "at_least", "equals")
_DISTS = ("uniform", "choice", "normal", "loguniform")


@dataclasses.dataclass(frozen=True)
class Criterion:
    metric: str
    test: str          # below | above | at_most | at_least | equals
    value: Any
    line: int | None = dataclasses.field(default=None, compare=False)   # in the campaign file

    def holds(self, row: dict) -> bool:
        v = row.get(self.metric)
        if self.test == "equals":
            return v == self.value
        if v is None or (isinstance(v, float) and not math.isfinite(v)) or isinstance(v, (str, bool)):
            return False
        return {"below": v < self.value, "above": v > self.value, "at_most": v <= self.value,
                "at_least": v >= self.value}[self.test]

    def describe(self) -> str:
        word = {"below": "<", "above": ">", "at_most": "<=", "at_least": ">=", "equals": "=="}[self.test]
        return f"{self.metric} {word} {self.value}"


@dataclasses.dataclass(frozen=True)
class Case:
    """One run: a graph with overrides and a seed."""

    index: int
    id: str                         # stable, file-name safe: "00017" or "00017-hard"
    graph: str                      # path of the graph file
    sets: tuple[str, ...]           # --set items, factors included, in order
    seed: int
    factors: dict                   # factor -> value (grid and drawn), for the results table
    tags: dict                      # the explicit case's tags
    duration: str | None
    edits: tuple = ()               # (dotted graph key, value or None to remove), in order


@dataclasses.dataclass(frozen=True)
class Campaign:
    name: str
    file: str
    base_dir: pathlib.Path
    graphs: tuple[str, ...]
    duration: str | None
    grid: dict                      # factor -> list of values
    draws: dict                     # factor -> (distribution, args)
    samples: int
    seed: int
    criteria: tuple[Criterion, ...]
    keep_logs: str
    explicit: tuple[dict, ...]      # explicit cases: {name, graph, sets, edits, tags, grid}
    metrics: str | None             # module:function (log path -> dict); default: the report's
    summary: str | None             # module:function (rows -> markdown) for extra tables
    processes: str                  # single | multi
    seeds: str = "case"             # case: derived from seed and the index | graph: the graph's own
    levels: dict = dataclasses.field(default_factory=dict)   # factor -> {level name: value} (named choices)

    @property
    def factor_names(self) -> list[str]:
        own = [k for c in self.explicit for k in c.get("grid", {})]
        return list(self.grid) + list(dict.fromkeys(own)) + list(self.draws)

    def axis(self, factor: str) -> list | None:
        """A grid factor's values: the campaign's, or those of the explicit cases that have it as
        their own (in the file's order, each once); None for a drawn factor."""
        if factor in self.grid:
            return list(self.grid[factor])
        vals = [v for c in self.explicit for v in c.get("grid", {}).get(factor, [])]
        return [v for n, v in enumerate(vals) if v not in vals[:n]] if vals else None

    def cases(self) -> list[Case]:
        """Every case, numbered in a fixed order (see the module docstring)."""
        bases = ([(c["name"], c["graph"], c["sets"], c["tags"], c["edits"], {**self.grid, **c.get("grid", {})})
                  for c in self.explicit]
                 or [("", g, (), {}, (), self.grid) for g in self.graphs])
        out = []
        for name, graph, sets, tags, edits, grid in bases:
            for point in (itertools.product(*grid.values()) if grid else [()]):
                for _ in range(self.samples):
                    i = len(out)
                    factors = dict(zip(grid, point))
                    factors.update(self._draw(i))
                    items = tuple(sets) + tuple(f"{k}={_yaml_value(self.levels[k][v] if k in self.levels else v)}"
                                                for k, v in factors.items())
                    cid = f"{i:05d}" + (f"-{name}" if name else "")
                    seed = case_seed(self.seed, i) if self.seeds == "case" else graph_seed(graph, items, edits)
                    out.append(Case(i, cid, graph, items, seed, factors, dict(tags), self.duration, edits))
        return out

    def _draw(self, index: int) -> dict:
        if not self.draws:
            return {}
        rng = np.random.default_rng([self.seed, index])
        out = {}
        for k, (dist, args) in self.draws.items():   # in the file's order: the same draws every time
            if dist == "uniform":
                out[k] = float(rng.uniform(args[0], args[1]))
            elif dist == "loguniform":
                out[k] = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
            elif dist == "normal":
                out[k] = float(rng.normal(args[0], args[1]))
            else:
                out[k] = args[int(rng.integers(len(args)))]
        return out

    def passes(self, row: dict) -> bool:
        return all(c.holds(row) for c in self.criteria)


def case_seed(campaign_seed: int, index: int) -> int:
    """A case's graph seed: from the campaign's seed and the case's index only."""
    h = hashlib.sha256(f"campaign:{campaign_seed}:{index}".encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def graph_seed(graph: str, sets: tuple[str, ...] = (), edits: tuple = ()) -> int:
    """The seed a run of ``graph`` with these ``--set`` items and edits gets: the last ``seed=N``
    item, else the last edit of ``seed``, else the file's ``seed:`` (0 without one)."""
    for item in reversed(sets):
        key, _, value = item.partition("=")
        if key.strip() == "seed":
            try:
                v = parse_yaml(value, "--set")[0]
            except GraphError:
                v = None
            return v if isinstance(v, int) and not isinstance(v, bool) else 0   # the graph refuses it
    for key, v in reversed(edits):
        if key == "seed":
            return v if isinstance(v, int) and not isinstance(v, bool) else 0
    return _file_seed(graph)


def load_case_graph(case: Case, sets: list[str]) -> Any:
    """The graph a case runs: its file with the case's edits, then ``sets`` (``--set`` items),
    validated as ``dataflow run`` does (a :class:`~dataflow.graph.Graph`)."""
    from ..graph import load_graph, parse_graph
    if not case.edits:
        return load_graph(case.graph, sets)
    import yaml
    path = pathlib.Path(case.graph)
    data = parse_yaml(read_text(path, "graph"), case.graph)[0]
    label = f"{case.graph} (edited)"       # its lines are not the file's: errors name keys only
    if not isinstance(data, dict):
        raise GraphError(case.graph, None, "", "a graph file is a mapping with name, clock and components")
    for key, value in case.edits:
        _edit(data, key, value, label)
    try:
        return parse_graph(yaml.safe_dump(data, sort_keys=False), file=label, base_dir=path.resolve().parent,
                           sets=sets)
    except GraphError as exc:
        if exc.file != label:
            raise
        raise GraphError(label, None, exc.key, exc.message) from None


def _edit(data: dict, key: str, value: Any, file: str) -> None:
    """Replace (or, with None, remove) the value at a dotted key of a graph's data."""
    parts = key.split(".")
    cur = data
    for n, p in enumerate(parts[:-1]):
        nxt = cur.get(p)
        if nxt is None:
            if value is None:
                raise GraphError(file, None, key, "no such key to remove")
            nxt = cur[p] = {}
        if not isinstance(nxt, dict):
            raise GraphError(file, None, ".".join(parts[:n + 1]), f"edit {key}: not a mapping in the graph")
        cur = nxt
    if value is None:
        if parts[-1] not in cur:
            raise GraphError(file, None, key, "no such key to remove")
        del cur[parts[-1]]
    else:
        cur[parts[-1]] = copy.deepcopy(value)


@functools.lru_cache(maxsize=64)
def _file_seed(graph: str) -> int:
    data = parse_yaml(read_text(graph, "graph"), graph)[0]
    seed = data.get("seed", 0) if isinstance(data, dict) else 0
    return seed if isinstance(seed, int) and not isinstance(seed, bool) else 0


def _yaml_value(v: Any) -> str:
    """A value as ``--set`` parses it back (floats keep every bit: repr; mappings and lists in
    flow style, their numbers as numbers)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return ".nan" if v != v else (".inf" if v > 0 else "-.inf")
        r = repr(v)
        mantissa, e, exp = r.partition("e")
        return f"{mantissa}.0e{exp}" if e and "." not in mantissa else r   # YAML 1.1 reads 1e-05 as text
    if v is None:
        return "null"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_yaml_value(k)}: {_yaml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    return str(v)


def load_campaign(path: str | pathlib.Path) -> Campaign:
    p = pathlib.Path(path)
    text = read_text(p, "campaign")
    return parse_campaign(text, file=str(path), base_dir=p.resolve().parent)


class _Err:
    def __init__(self, file: str, lines: dict):
        self.file, self.lines = file, lines

    def line_of(self, path: tuple) -> int | None:
        return next((self.lines[path[:n]] for n in range(len(path), -1, -1) if path[:n] in self.lines), None)

    def __call__(self, path: tuple, message: str) -> GraphError:
        line = self.line_of(path)
        key = ".".join(str(x) if not isinstance(x, int) else f"[{x}]" for x in path).replace(".[", "[")
        return GraphError(self.file, line, key, message)


def parse_campaign(text: str, *, file: str = "<campaign>", base_dir: pathlib.Path | str | None = None) -> Campaign:
    data, lines = parse_yaml(text, file)
    err = _Err(file, lines)
    base = pathlib.Path(base_dir) if base_dir is not None else pathlib.Path.cwd()
    if not isinstance(data, dict):
        raise err((), "a campaign file is a mapping with name, graph(s), factors and criteria")
    for k in data:
        if k not in _KEYS and not (isinstance(k, str) and k.startswith("x-")):
            raise err((k,), f"unknown key (known: {', '.join(sorted(_KEYS))})")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise err(("name",), f"expected a name, got {name!r}")
    graphs = _graphs(data, base, err)
    explicit = tuple(_case(i, c, base, err) for i, c in enumerate(_list(data.get("cases", []), ("cases",), err)))
    if not graphs and not explicit:
        raise err((), "name the graph(s) to run: graph: FILE, graphs: [FILE, ...] or cases:")
    if graphs and explicit:
        raise err(("cases",), "explicit cases name their own graph: drop graph(s): or cases:")
    duration = data.get("duration")
    if duration is not None:
        try:
            parse_duration(duration)
        except ValueError as exc:
            raise err(("duration",), str(exc)) from None
        duration = str(duration)
    grid, draws, levels = _factors(data.get("factors") or {}, err)
    for i, c in enumerate(explicit):
        for k in c["grid"]:
            if k in grid or k in draws:
                raise err(("cases", i, "factors", k), "already a factor of the campaign: a case's own "
                          "factors add axes to its cases alone")
    samples = _int(data.get("samples", 1), ("samples",), err, low=1)
    seed = _int(data.get("seed", 0), ("seed",), err, low=0)
    criteria = _criteria(data.get("criteria") or {}, err)
    keep = data.get("keep_logs", "failures")
    if keep not in ("all", "failures", "none"):
        raise err(("keep_logs",), f"expected all, failures or none, got {keep!r}")
    seeds = data.get("seeds", "case")
    if seeds not in ("case", "graph"):
        raise err(("seeds",), f"expected case (each case its own seed) or graph (the graph's own), got {seeds!r}")
    procs = data.get("processes", "single")
    if procs not in ("single", "multi"):
        raise err(("processes",), f"expected single or multi, got {procs!r}")
    hooks = {}
    for k in ("metrics", "summary"):
        v = data.get(k)
        if v is not None and (not isinstance(v, str) or ":" not in v):
            raise err((k,), f"expected module:function, got {v!r}")
        hooks[k] = v
    camp = Campaign(name.strip(), file, base, graphs, duration, grid, draws, samples, seed, criteria, keep,
                    explicit, hooks["metrics"], hooks["summary"], procs, seeds, levels)
    _check_sets(camp, err)
    _check_levels(camp, err)
    return camp


def _list(v: Any, path: tuple, err: _Err) -> list:
    if not isinstance(v, list):
        raise err(path, f"expected a list, got {type(v).__name__}")
    return v


def _graph_path(v: Any, path: tuple, base: pathlib.Path, err: _Err) -> str:
    if not isinstance(v, str):
        raise err(path, f"expected a graph file, got {v!r}")
    p = (base / v).resolve()
    if not p.is_file():
        raise err(path, f"no such graph file: {p}")
    return str(p)


def _graphs(data: dict, base: pathlib.Path, err: _Err) -> tuple[str, ...]:
    if "graph" in data and "graphs" in data:
        raise err(("graphs",), "give graph: or graphs:, not both")
    if "graph" in data:
        return (_graph_path(data["graph"], ("graph",), base, err),)
    gs = _list(data.get("graphs", []), ("graphs",), err)
    return tuple(_graph_path(g, ("graphs", i), base, err) for i, g in enumerate(gs))


def _case(i: int, c: Any, base: pathlib.Path, err: _Err) -> dict:
    path = ("cases", i)
    if not isinstance(c, dict):
        raise err(path, "expected a mapping with name, graph, set, tags")
    for k in c:
        if k not in _CASE_KEYS:
            raise err(path + (k,), f"unknown key (known: {', '.join(sorted(_CASE_KEYS))})")
    name = c.get("name", "")
    if not isinstance(name, str) or not all(ch.isalnum() or ch in "_-." for ch in name):
        raise err(path + ("name",), f"expected a name of letters, digits, '_', '-' or '.', got {name!r}")
    sets = _mappings(c.get("set"), path + ("set",), err, "KEY: VALUE (any key --set takes)")
    edits = _mappings(c.get("edit"), path + ("edit",), err, "GRAPH.KEY: VALUE (null removes the key)")
    for k in edits:
        if not isinstance(k, str) or not all(k.split(".")):
            raise err(path + ("edit", k), "expected a dotted key of the graph file, e.g. components.controller.type")
    tags = c.get("tags") or {}
    if not isinstance(tags, dict) or not all(isinstance(v, (str, int, float, bool)) for v in tags.values()):
        raise err(path + ("tags",), "expected a mapping of plain values")
    return {"name": name, "graph": _graph_path(c.get("graph"), path + ("graph",), base, err),
            "sets": tuple(f"{k}={_yaml_value(v)}" for k, v in sets.items()), "edits": tuple(edits.items()),
            "tags": tags, "grid": _case_grid(c.get("factors"), path + ("factors",), err)}


def _case_grid(raw: Any, path: tuple, err: _Err) -> dict:
    """An explicit case's own factors: grid axes (KEY: [values]) crossed with this case alone."""
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise err(path, "expected a mapping KEY: [values] (grid axes crossed with this case alone)")
    grid, draws, _ = _factors(raw, err, path)
    if draws:
        raise err(path + (next(iter(draws)),), "a case's own factors are grid axes (KEY: [values]); "
                  "drawn factors go in the campaign's factors:")
    return grid


def _mappings(v: Any, path: tuple, err: _Err, what: str) -> dict:
    """A mapping, or a list of mappings merged in order (a later key wins)."""
    if v is None:
        return {}
    parts = v if isinstance(v, list) else [v]
    out: dict = {}
    for i, m in enumerate(parts):
        if not isinstance(m, dict):
            raise err(path + ((i,) if isinstance(v, list) else ()), f"expected a mapping {what}, or a list of them")
        for k, x in m.items():
            out.pop(k, None)      # a later key wins, and takes the later place
            out[k] = x
    return out


def _factors(raw: Any, err: _Err, where: tuple = ("factors",)) -> tuple[dict, dict, dict]:
    if not isinstance(raw, dict):
        raise err(where, "expected a mapping KEY: [values] or KEY: {uniform: [lo, hi]}")
    grid, draws, levels = {}, {}, {}
    for k, v in raw.items():
        path = where + (k,)
        if not isinstance(k, str) or ("." not in k and k != "seed"):
            raise err(path, "a factor is a key --set takes: COMPONENT.PARAM (or clock.KEY)")
        if isinstance(v, list):
            if not v:
                raise err(path, "a grid axis needs at least one value")
            grid[k] = v
        elif isinstance(v, dict) and len(v) == 1 and next(iter(v)) in _DISTS:
            dist, args = next(iter(v.items()))
            if dist == "choice" and isinstance(args, dict) and args:   # named levels
                if not all(isinstance(n, str) and n for n in args):
                    raise err(path + (dist,), "expected level names (strings) mapped to values")
                levels[k] = dict(args)
                args = list(args)
            draws[k] = (dist, _dist_args(dist, args, path + (dist,), err))
        else:
            raise err(path, f"expected a list of values or one of {{{', '.join(_DISTS)}: ...}}")
    return grid, draws, levels


def _dist_args(dist: str, args: Any, path: tuple, err: _Err) -> list:
    if dist == "choice":
        if not isinstance(args, list) or not args:
            raise err(path, "expected a list of values to choose from, or a mapping of named levels")
        return args
    ok = (isinstance(args, list) and len(args) == 2
          and all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a) for a in args))
    if not ok:
        raise err(path, f"expected [{'mean, std' if dist == 'normal' else 'low, high'}] (two finite numbers)")
    lo, hi = float(args[0]), float(args[1])
    if dist in ("uniform", "loguniform") and not lo < hi:
        raise err(path, f"expected low < high, got {args}")
    if dist == "loguniform" and lo <= 0:
        raise err(path, "loguniform needs low > 0")
    if dist == "normal" and hi < 0:
        raise err(path, "the standard deviation must be >= 0")
    return [lo, hi]


def _int(v: Any, path: tuple, err: _Err, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise err(path, f"expected an integer >= {low}, got {v!r}")
    return v


def _criteria(raw: Any, err: _Err) -> tuple[Criterion, ...]:
    if not isinstance(raw, dict):
        raise err(("criteria",), "expected a mapping METRIC: {below: X} (or above, at_most, at_least, equals)")
    out = []
    for metric, test in raw.items():
        path = ("criteria", metric)
        if not isinstance(test, dict) or len(test) != 1 or next(iter(test)) not in _TESTS:
            raise err(path, f"expected one of {{{', '.join(_TESTS)}: VALUE}}")
        kind, value = next(iter(test.items()))
        if kind != "equals" and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise err(path + (kind,), f"expected a number, got {value!r}")
        out.append(Criterion(str(metric), kind, value, err.line_of(path)))
    return tuple(out)


def _check_sets(camp: Campaign, err: _Err) -> None:
    """Every graph with the first case's overrides (every factor's first value): a bad key or
    value is caught now, named by the campaign's line, not at case 517."""
    seen = set()
    for n, case in enumerate(_firsts(camp)):      # with explicit cases: one a case, in order
        if case.graph in seen and not camp.explicit:
            continue
        seen.add(case.graph)
        sets = list(case.sets) + ([f"clock.duration={case.duration}"] if case.duration else [])
        try:
            load_case_graph(case, sets)
        except GraphError as exc:
            where = _where(exc, camp, n if camp.explicit else None)
            raise err(where, f"{pathlib.Path(case.graph).name}: {exc.message if exc.file == '--set' else exc}") from None


def _check_levels(camp: Campaign, err: _Err) -> None:
    """Every other level of every factor (the grid's values, the choices, a range's ends) with
    the first case's other overrides: a bad value is caught now too, named by its line."""
    from ..graph import load_graph
    levels: dict[str, list[tuple[tuple, Any]]] = {
        k: [(("factors", k, i), v) for i, v in enumerate(vs) if i > 0] for k, vs in camp.grid.items()}
    for k, (dist, args) in camp.draws.items():
        ends = [] if dist == "normal" else args
        named = camp.levels.get(k, {})   # a named choice: the run gets the value, not the name
        levels[k] = [(("factors", k, dist, i), named[v] if named else v) for i, v in enumerate(ends)]
    seen = set()
    for n, case in enumerate(_firsts(camp)):      # with explicit cases: one a case, in order
        if case.graph in seen and not camp.explicit:
            continue
        seen.add(case.graph)
        tail = [f"clock.duration={case.duration}"] if case.duration else []
        own = camp.explicit[n]["grid"] if camp.explicit else {}
        mine = {**levels, **{k: [(("cases", n, "factors", k, i), v) for i, v in enumerate(vs) if i > 0]
                             for k, vs in own.items()}}
        for k, vals in mine.items():
            for path, v in vals:
                item = f"{k}={_yaml_value(v)}"
                sets = [item if s.partition("=")[0] == k else s for s in case.sets] + tail
                try:
                    load_graph(case.graph, sets)
                except GraphError as exc:
                    msg = exc.message if exc.file == "--set" else str(exc)
                    raise err(path, f"{pathlib.Path(case.graph).name}: {msg}") from None


def _firsts(camp: Campaign) -> list[Case]:
    """One case a base (explicit case or graph), with each factor at its first value (draws:
    their first draw)."""
    one = dataclasses.replace(camp, samples=1, grid={k: v[:1] for k, v in camp.grid.items()},
                              explicit=tuple({**c, "grid": {k: v[:1] for k, v in c["grid"].items()}}
                                             for c in camp.explicit))
    return one.cases()


def _where(exc: GraphError, camp: Campaign, explicit: int | None = None) -> tuple:
    """The campaign key a graph error comes from: the factor or case override it names, else the
    explicit case's edit (or the case)."""
    item = exc.key if exc.file == "--set" else ""
    key = item.partition("=")[0]
    if key in camp.grid or key in camp.draws:
        return ("factors", key)
    if key == "clock.duration":
        return ("duration",)
    if explicit is not None and key in camp.explicit[explicit]["grid"]:
        return ("cases", explicit, "factors", key)
    for i, c in enumerate(camp.explicit):
        if any(s.partition("=")[0] == key for s in c["sets"]):
            return ("cases", i, "set", key)
    if explicit is not None:
        c = camp.explicit[explicit]
        edited = [k for k, _ in c["edits"]]
        hit = next((k for k in edited if exc.key == k or exc.key.startswith(k + ".")), None)
        return ("cases", explicit) + (("edit", hit) if hit else ("edit",) if edited else ())
    return ("graphs",) if camp.graphs else ("cases",)
