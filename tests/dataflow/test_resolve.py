"""Where ``type:`` (and ``report:``) look: beside the graph, in its parents, and a package's MOVED table."""

import os
import pathlib
import struct
import subprocess
import sys
import textwrap
import uuid

import pytest

from dataflow.cli import report_function
from dataflow.graph import GraphError, load_graph
from dataflow.log import raw_messages
from dataflow.resolve import MAX_MOVES, resolve_name

ROOT = pathlib.Path(__file__).resolve().parents[2]

CONTROLLER = '''\
from dataclasses import dataclass

from dataflow import Component, Input, Message, Output


class Level{u}(Message):
    v: float = 0.0


class Ramp(Component):
    out = Output(Level{u})

    def reset(self):
        self.k = 0

    def step(self, now, inputs):
        self.k += 1
        return {{"out": Level{u}(v=0.5 * self.k)}}


class MyController(Component):
    @dataclass(frozen=True)
    class Params:
        kp: float = 2.0

    measured = Input(Level{u})
    u = Output(Level{u})

    def step(self, now, inputs):
        x = inputs.measured.value.v if inputs.measured is not None else 0.0
        return {{"u": Level{u}(v=self.params.kp * x)}}
'''

GRAPH = '''\
name: beside
clock: {{period: 5ms, duration: 0.2s}}
components:
  ramp: {{type: "{mod}:Ramp"}}
  controller:
    type: {mod}:MyController
    params: {{kp: 3.0}}
    inputs: {{measured: ramp/out}}
    process: control
'''


@pytest.fixture
def isolated(monkeypatch):
    """sys.path and sys.modules as they were once the test ends (resolution adds to both)."""
    monkeypatch.setattr(sys, "path", list(sys.path))
    before = set(sys.modules)
    yield
    for name in set(sys.modules) - before:
        del sys.modules[name]


def _unique(prefix: str) -> str:
    return f"{prefix}_{uuid.uuid4().hex[:8]}"


def _project(tmp_path: pathlib.Path) -> tuple[pathlib.Path, str]:
    """A user's folder: a graph and its controller module beside it; (graph file, module name)."""
    mod = _unique("my_controller")
    folder = tmp_path / "project"
    folder.mkdir()
    (folder / f"{mod}.py").write_text(CONTROLLER.format(u=mod[-8:]))
    g = folder / "g.yaml"
    g.write_text(GRAPH.format(mod=mod))
    return g, mod


def test_a_module_beside_the_graph_resolves_from_another_working_directory(tmp_path, monkeypatch, isolated):
    g, mod = _project(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    graph = load_graph(g)
    cls = graph.components["controller"].cls
    assert (cls.__name__, cls.__module__) == ("MyController", mod)
    assert pathlib.Path(sys.modules[mod].__file__) == g.parent / f"{mod}.py"
    assert graph.components["controller"].params.kp == 3.0


def test_a_dotted_package_resolves_from_a_parent_of_the_graphs_folder(tmp_path, monkeypatch, isolated):
    pkg = _unique("userpkg")
    (tmp_path / pkg / "controllers").mkdir(parents=True)
    (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / pkg / "controllers" / "__init__.py").write_text("")
    (tmp_path / pkg / "controllers" / "mine.py").write_text(CONTROLLER.format(u=pkg[-8:]))
    graphs = tmp_path / "work" / "graphs"
    graphs.mkdir(parents=True)
    (graphs / "g.yaml").write_text(GRAPH.format(mod=f"{pkg}.controllers.mine"))
    monkeypatch.chdir(tmp_path / "work")
    graph = load_graph(graphs / "g.yaml")
    assert graph.components["ramp"].cls.__module__ == f"{pkg}.controllers.mine"


def test_a_module_found_nowhere_is_one_line_saying_where_it_looked(tmp_path, monkeypatch, isolated):
    graphs = tmp_path / "graphs"
    graphs.mkdir()
    (graphs / "g.yaml").write_text(GRAPH.format(mod="nosuchpkg.mod"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    with pytest.raises(GraphError) as ei:
        load_graph(graphs / "g.yaml")
    assert str(ei.value) == (
        f"{graphs / 'g.yaml'}:4: components.ramp.type: cannot import module 'nosuchpkg.mod': No module named "
        f"'nosuchpkg' (looked on sys.path, in {graphs} and its parents and in the working directory {elsewhere})")
    monkeypatch.chdir(graphs)
    with pytest.raises(ValueError) as ei:
        resolve_name("nosuchpkg.mod:Ramp", graphs)
    assert str(ei.value) == ("cannot import module 'nosuchpkg.mod': No module named 'nosuchpkg' "
                             f"(looked on sys.path and in {graphs} and its parents)")


def test_a_module_that_imports_something_missing_names_what_is_missing(tmp_path, isolated):
    mod = _unique("needs_missing")
    (tmp_path / f"{mod}.py").write_text("import nosuchdependency\n")
    with pytest.raises(ValueError) as ei:
        resolve_name(f"{mod}:Thing", tmp_path)
    assert str(ei.value) == f"cannot import module {mod!r}: No module named 'nosuchdependency'"


@pytest.mark.parametrize("target", ["nocolon", "a:b:c", ":Cls", "mod:", 3])
def test_a_target_that_is_not_module_colon_name_is_refused(target):
    with pytest.raises(ValueError) as ei:
        resolve_name(target)
    assert str(ei.value) == f"expected module:name, got {target!r}"


def _run_cli(args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "dataflow", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def test_a_controller_beside_its_graph_runs_from_any_directory_in_one_process_and_many(tmp_path):
    g, mod = _project(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    logs = {}
    for mode in ("single", "multi"):
        logs[mode] = elsewhere / f"{mode}.mcap"
        r = _run_cli(["run", str(g), "--processes", mode, "--record", str(logs[mode])], elsewhere)
        assert r.returncode == 0, r.stderr
    assert " 3 process(es)" in r.stdout     # ramp, control, recorder: the workers found the module too
    a, b = ([(t, m.log_time, m.data) for t, _, m in raw_messages(logs[m])] for m in ("single", "multi"))
    assert len(a) == 2 * 40 and a == b
    # the controller's own law, kp * ramp, at every tick k: 3.0 * 0.5 * (k + 1)
    u = [d for t, _, d in a if t == "controller/u"]
    assert u == [b"\x00\x01\x00\x00" + struct.pack("<d", 3.0 * 0.5 * (k + 1)) for k in range(40)]


# ------------------------------------------------------------------------------ MOVED

def _moved_package(tmp_path: pathlib.Path) -> str:
    """A package whose modules moved: ``legacy`` and ``old_reports`` are gone, ``kept`` is not."""
    pkg = _unique("fakepkg")
    root = tmp_path / pkg
    (root / "new").mkdir(parents=True)
    (root / "__init__.py").write_text(textwrap.dedent(f'''\
        MOVED = {{
            "{pkg}.legacy:Ramp": "{pkg}.new.mod:Ramp",
            "{pkg}.legacy:MyController": "{pkg}.new.mod:MyController",
            "{pkg}.old_reports:report": "{pkg}.new.mod:report",
            "{pkg}.kept:Ramp": "{pkg}.new.mod:MyController",
            "{pkg}.new.mod:OldName": "{pkg}.new.mod:Ramp",
            "{pkg}.hop0:X": "{pkg}.hop1:X",
            "{pkg}.hop1:X": "{pkg}.new.mod:Ramp",
            "{pkg}.gone:Thing": "{pkg}.new.mod:Nothing",
            "{pkg}.loop_a:X": "{pkg}.loop_b:X",
            "{pkg}.loop_b:X": "{pkg}.loop_a:X",
            "{pkg}.bad:X": "{pkg}.new.mod",
            **{{f"{pkg}.c{{i}}:X": f"{pkg}.c{{i + 1}}:X" for i in range({MAX_MOVES + 1})}},
            "{pkg}.c{MAX_MOVES + 1}:X": "{pkg}.new.mod:Ramp",
        }}
        '''))
    (root / "new" / "__init__.py").write_text("")
    (root / "new" / "mod.py").write_text(CONTROLLER.format(u=pkg[-8:]) + textwrap.dedent('''
        def report(logs, out=None, as_json=False):
            return 0
        '''))
    (root / "kept.py").write_text(f"from {pkg}.new.mod import Ramp\n")
    sys.path.append(str(tmp_path))
    return pkg


def test_an_old_name_resolves_to_its_new_place_silently(tmp_path, isolated, capsys):
    pkg = _moved_package(tmp_path)
    new = resolve_name(f"{pkg}.new.mod:Ramp")
    assert resolve_name(f"{pkg}.legacy:Ramp") is new                   # its module is gone
    assert resolve_name(f"{pkg}.new.mod:OldName") is new               # its module is there, the name not
    assert resolve_name(f"{pkg}.hop0:X") is new                        # moved twice
    assert capsys.readouterr() == ("", "")


def test_a_name_still_found_at_its_old_place_is_used_as_it_is(tmp_path, isolated):
    pkg = _moved_package(tmp_path)
    assert resolve_name(f"{pkg}.kept:Ramp") is resolve_name(f"{pkg}.new.mod:Ramp")   # not MyController


@pytest.mark.parametrize("old, message", [
    ("{pkg}.legacy:Unknown", "cannot import module '{pkg}.legacy': No module named '{pkg}.legacy'"),
    ("{pkg}.new.mod:Unknown", "module '{pkg}.new.mod' has no 'Unknown'"),
    ("{pkg}.gone:Thing", "{pkg}.gone:Thing moved to {pkg}.new.mod:Nothing: module '{pkg}.new.mod' has no 'Nothing'"),
    ("{pkg}.loop_a:X", "{pkg}.loop_a:X moved to {pkg}.loop_b:X: cannot import module '{pkg}.loop_b': "
                       "No module named '{pkg}.loop_b'"),
    ("{pkg}.bad:X", "{pkg}.bad:X moved to '{pkg}.new.mod', which is not module:name"),
    ("{pkg}.c0:X", f"{{pkg}}.c0:X moved more than {MAX_MOVES} times (to {{pkg}}.c{MAX_MOVES + 1}:X)"),
])
def test_a_name_neither_found_nor_moved_somewhere_real_is_one_line_naming_it(tmp_path, isolated, old, message):
    pkg = _moved_package(tmp_path)
    with pytest.raises(ValueError) as ei:
        resolve_name(old.format(pkg=pkg))
    assert str(ei.value) == message.format(pkg=pkg)


def test_a_graph_and_its_report_with_old_names_resolve_to_the_new_ones(tmp_path, isolated):
    pkg = _moved_package(tmp_path)
    g = tmp_path / "old.yaml"
    g.write_text(GRAPH.format(mod=f"{pkg}.legacy") + f"report: {pkg}.old_reports:report\n")
    graph = load_graph(g)
    assert graph.components["controller"].cls is resolve_name(f"{pkg}.new.mod:MyController")
    assert graph.components["controller"].type == f"{pkg}.legacy:MyController"   # as the graph says
    assert report_function(graph.report, "report", base_dir=graph.base_dir) is resolve_name(f"{pkg}.new.mod:report")


def test_a_logs_report_function_beside_its_graph_is_found_from_another_directory(tmp_path, monkeypatch,
                                                                                 isolated, capsys):
    from dataflow.cli import main
    from dataflow.single import run_single
    mod = _unique("my_reports")
    folder = tmp_path / "project"
    folder.mkdir()
    (folder / f"{mod}.py").write_text("def report(logs, out=None, as_json=False):\n"
                                      "    print('reported', [p.name for p in logs], as_json)\n")
    g = folder / "g.yaml"
    g.write_text("name: r\nclock: {period: 5ms, duration: 20ms}\n"
                 f"components: {{src: {{type: tests.kit:Source}}}}\nreport: {mod}:report\n")
    log = tmp_path / "r.mcap"
    assert run_single(load_graph(g), record_path=log, progress=False).status == "completed"
    assert str(folder) not in sys.path
    monkeypatch.chdir(tmp_path)
    assert main(["report", str(log), "--json"]) == 0
    assert capsys.readouterr().out == "reported ['r.mcap'] True\n"
