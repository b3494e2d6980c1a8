"""`dataflow validate` refuses what setup would fail on: missing input files, non-finite floats,
and hostile YAML (an alias bomb, binary garbage, deep nesting) in milliseconds with one line."""

import dataclasses
import math
import pathlib
import time
from typing import Annotated

import pytest

from dataflow import AllowNonFinite, InputFile
from dataflow.cli import main
from dataflow.graph import GraphError, load_graph, load_yaml, parse_graph, parse_yaml
from dataflow.params import ParamError, build_params
from dataflow.units import parse_duration

ROOT = pathlib.Path(__file__).resolve().parents[2]

REF_GRAPH = """\
name: g
clock: {period: 5ms, duration: 1s}
record: false
components:
  reference:
    type: components.reference.recorded:RecordedReference
    params: {source: ../data/missing_drive.mcap}
"""


@dataclasses.dataclass(frozen=True)
class FileParams:
    drive: InputFile
    track: InputFile | None = None
    limit: Annotated[float, AllowNonFinite] = math.inf
    gain: float = 1.0


def _validate(capsys, argv):
    code = main(["validate", *argv])
    return code, capsys.readouterr().err.strip()


# ---------------------------------------------------------------------------- input files

def test_a_missing_input_file_is_one_line_naming_file_line_key_and_absolute_path(tmp_path, capsys):
    (tmp_path / "graphs").mkdir()
    g = tmp_path / "graphs" / "g.yaml"
    g.write_text(REF_GRAPH)
    code, err = _validate(capsys, [str(g)])
    assert code == 2
    assert err == (f"error: {g}:7: components.reference.params.source: no such file: "
                   f"{tmp_path / 'data' / 'missing_drive.mcap'}")


def test_an_input_file_resolves_against_the_graph_folder_and_then_validates(tmp_path):
    (tmp_path / "graphs").mkdir()
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "missing_drive.mcap").write_bytes(b"")
    g = load_graph(_write(tmp_path / "graphs" / "g.yaml", REF_GRAPH))
    assert g.components["reference"].params.source == tmp_path / "data" / "missing_drive.mcap"


def test_a_missing_input_file_given_by_set_names_the_set(capsys):
    code, err = _validate(capsys, [str(ROOT / "graphs" / "sil.yaml"), "--set", "reference.source=nope.mcap"])
    assert code == 2
    assert err == f"error: --set: reference.source=nope.mcap: no such file: {ROOT / 'graphs' / 'nope.mcap'}"


def test_every_shipped_file_param_is_declared_an_input_file():
    from components.reference.beacons import Beacons
    from components.reference.driver import ReferenceDriver
    from components.reference.planner import SpeedPlanner
    from components.reference.recorded import RecordedReference
    from dataflow.replay import Player
    import typing
    for cls, name in [(RecordedReference, "source"), (Beacons, "track"), (SpeedPlanner, "track"),
                      (ReferenceDriver, "track"), (Player, "log")]:
        hint = typing.get_type_hints(cls.Params, include_extras=True)[name]
        assert hint in (InputFile, InputFile | None), (cls, name, hint)


def test_input_file_params_check_existence_and_refuse_a_folder(tmp_path):
    (tmp_path / "d.mcap").write_bytes(b"x")
    p = build_params(FileParams, {"drive": "d.mcap"}, base_dir=tmp_path)
    assert p.drive == tmp_path / "d.mcap" and p.track is None
    with pytest.raises(ParamError) as ei:
        build_params(FileParams, {"drive": "d.mcap", "track": "t.yaml"}, base_dir=tmp_path)
    assert (ei.value.key, ei.value.message) == ("track", f"no such file: {tmp_path / 't.yaml'}")
    with pytest.raises(ParamError) as ei:
        build_params(FileParams, {"drive": "."}, base_dir=tmp_path)
    assert (ei.value.key, ei.value.message) == ("drive", f"a folder, not a file: {tmp_path}")


# ---------------------------------------------------------------------------- finite floats

@pytest.mark.parametrize("value, shown", [(".nan", "nan"), (".inf", "inf"), ("-.inf", "-inf")])
def test_a_non_finite_float_is_refused_by_validate(capsys, value, shown):
    code, err = _validate(capsys, [str(ROOT / "graphs" / "sil.yaml"), "--set", f"vehicle.mu={value}"])
    assert code == 2
    assert err == f"error: --set: vehicle.mu={value}: expected a finite number, got {shown}"


def test_a_non_finite_float_in_a_nested_param_names_the_line(tmp_path):
    text = (ROOT / "graphs" / "sil.yaml").read_text().replace("substeps: 5,", "substeps: 5, vehicle: {mass: .nan},")
    with pytest.raises(GraphError) as ei:
        parse_graph(text, file="sil.yaml", base_dir=ROOT / "graphs")
    assert str(ei.value) == "sil.yaml:18: components.vehicle.params.vehicle.mass: expected a finite number, got nan"


def test_allow_non_finite_lets_a_declared_float_take_infinity(tmp_path):
    (tmp_path / "d").write_bytes(b"")
    p = build_params(FileParams, {"drive": "d", "limit": float("-inf")}, base_dir=tmp_path)
    assert p.limit == -math.inf
    assert math.isnan(build_params(FileParams, {"drive": "d", "limit": float("nan")}, base_dir=tmp_path).limit)
    with pytest.raises(ParamError) as ei:
        build_params(FileParams, {"drive": "d", "gain": float("inf")}, base_dir=tmp_path)
    assert (ei.value.key, ei.value.message) == ("gain", "expected a finite number, got inf")


def test_non_finite_durations_and_speeds_are_refused():
    for v in (float("nan"), float("inf"), 1e300, "1e400s"):
        with pytest.raises(ValueError, match="finite duration"):
            parse_duration(v)
    assert parse_duration(10 ** 12) == 10 ** 21     # an integer stays exact
    good = (ROOT / "graphs" / "demo.yaml")
    with pytest.raises(GraphError) as ei:
        load_graph(good, ["clock.speed=.nan"])
    assert str(ei.value) == "--set: clock.speed=.nan: expected a positive number, got nan"
    with pytest.raises(GraphError) as ei:
        load_graph(good, ["clock.duration=.inf"])
    assert str(ei.value) == "--set: clock.duration=.inf: expected a finite duration such as 5ms or 60s, got inf"


# ---------------------------------------------------------------------------- hostile YAML

def _write(p: pathlib.Path, data) -> pathlib.Path:
    (p.write_bytes if isinstance(data, bytes) else p.write_text)(data)
    return p


def _bomb() -> str:
    """The billion laughs: 9 levels of 9 aliases, 9^9 = 387,420,489 strings from < 400 bytes."""
    s = 'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    for prev, n in zip("abcdefgh", "bcdefghi"):
        s += f"{n}: &{n} [" + ",".join([f"*{prev}"] * 9) + "]\n"
    return s


def _refused(path: pathlib.Path) -> tuple[str, float]:
    t0 = time.perf_counter()
    with pytest.raises(GraphError) as ei:
        load_graph(path)
    return str(ei.value), time.perf_counter() - t0


def test_an_alias_bomb_is_refused_at_once(tmp_path):
    p = _write(tmp_path / "bomb.yaml", _bomb())
    assert p.stat().st_size < 400
    msg, dt = _refused(p)
    assert msg == f"{p}:6: the YAML expands to more than 100000 nodes (aliases included)"
    assert dt < 0.5     # was 30 s and 2.5 GB; the check is linear in the distinct nodes


def test_an_alias_that_contains_itself_is_refused(tmp_path):
    msg, _ = _refused(_write(tmp_path / "rec.yaml", "a: &x [1, *x]\n"))
    assert msg == f"{tmp_path / 'rec.yaml'}:1: a YAML alias refers to itself"


def test_plain_aliases_still_expand():
    data, lines = parse_yaml("a: &x {k: 1}\nb: *x\nc: [*x, *x]\n", "g.yaml")
    assert data == {"a": {"k": 1}, "b": {"k": 1}, "c": [{"k": 1}, {"k": 1}]}
    assert lines[("b",)] == 2
    with pytest.raises(GraphError, match=r"^g.yaml:1: the YAML expands to more than 9 nodes"):
        parse_yaml("a: &x [1]\nb: [*x, *x]\n", "g.yaml", max_nodes=9)   # 10 nodes, keys included
    assert parse_yaml("a: &x [1]\nb: [*x, *x]\n", "g.yaml", max_nodes=10)[0] == {"a": [1], "b": [[1], [1]]}


def test_binary_garbage_names_the_file_and_the_byte_offset(tmp_path):
    msg, dt = _refused(_write(tmp_path / "g.yaml", b"name: g\nclock: \xff\xfe\x00junk"))
    assert msg == f"{tmp_path / 'g.yaml'}:2: not UTF-8 text: byte 0xff at offset 15 (a binary file?)"
    msg, _ = _refused(_write(tmp_path / "n.yaml", b"name: g\nx: a\x00b\n"))
    assert msg == f"{tmp_path / 'n.yaml'}:2: invalid YAML: character #x0000 at offset 12 is not allowed (a binary file?)"


@pytest.mark.parametrize("text, line", [
    ("name: " + "[" * 5000 + "]" * 5000 + "\n", 1),                      # flow nesting
    ("name: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n", 1),
    ("".join(" " * i + "a:\n" for i in range(300)), 100),                # block nesting
    ("a: &a " + "[" * 60 + "]" * 60 + "\nb: " + "[" * 60 + "*a" + "]" * 60 + "\n", 2),  # via an alias
], ids=["flow-lists", "flow-maps", "block", "alias"])
def test_deep_nesting_is_refused_without_a_recursion_error(tmp_path, text, line):
    p = _write(tmp_path / "deep.yaml", text)
    msg, dt = _refused(p)
    assert msg.startswith(f"{p}:{line}: YAML nested deeper than 100 levels"), msg
    assert dt < 0.5


def test_unknown_tags_and_bad_scalars_are_one_line(tmp_path):
    msg, _ = _refused(_write(tmp_path / "t.yaml", "name: g\nx: !foo bar\n"))
    assert msg == f"{tmp_path / 't.yaml'}:2: invalid YAML: could not determine a constructor for the tag '!foo'"


def test_a_deep_set_value_is_refused_naming_the_set(tmp_path):
    with pytest.raises(GraphError) as ei:
        load_graph(ROOT / "graphs" / "demo.yaml", ["plant.k=" + "[" * 200 + "]" * 200])
    assert str(ei.value).startswith("--set: plant.k=[[[")
    assert str(ei.value).endswith(": YAML nested deeper than 100 levels")


def test_load_yaml_is_the_same_guard_for_other_files(tmp_path):
    assert load_yaml(_write(tmp_path / "c.yaml", "runs: [{mu: 0.7}, {mu: 1.0}]\n")) == {"runs": [{"mu": 0.7}, {"mu": 1.0}]}
    with pytest.raises(GraphError) as ei:
        load_yaml(_write(tmp_path / "b.yaml", _bomb()), "campaign")
    assert str(ei.value) == f"{tmp_path / 'b.yaml'}:6: the YAML expands to more than 100000 nodes (aliases included)"
    with pytest.raises(GraphError) as ei:
        load_yaml(tmp_path / "none.yaml", "campaign")
    assert str(ei.value) == f"{tmp_path / 'none.yaml'}: cannot read campaign: No such file or directory"


def test_the_cli_refuses_hostile_yaml_with_one_line_and_status_2(tmp_path, capsys):
    for name, data in [("bomb.yaml", _bomb()), ("bin.yaml", bytes(range(256))),
                       ("deep.yaml", "[" * 5000 + "]" * 5000)]:
        code, err = _validate(capsys, [str(_write(tmp_path / name, data))])
        assert code == 2 and len(err.splitlines()) == 1 and err.startswith(f"error: {tmp_path / name}:"), err


def test_a_host_checks_the_input_files_of_its_own_components_only(tmp_path):
    """In a distributed run a file is where its component runs: the host that does not run the
    reference does not ask for its recorded drive; the host that does still refuses a missing one."""
    text = f"""\
name: twohost
clock: {{period: 5ms, duration: 1s}}
hosts: {{sim: {{}}, ctl: {{}}}}
clock_host: sim
components:
  reference: {{type: components.reference.recorded:RecordedReference, params: {{source: nowhere.mcap}}, host: ctl}}
"""
    g = tmp_path / "g.yaml"
    g.write_text(text)
    assert load_graph(g, host="sim").components["reference"].params.source == tmp_path / "nowhere.mcap"
    with pytest.raises(GraphError, match=r"g.yaml:6: components.reference.params.source: no such file: "):
        load_graph(g, host="ctl")
    with pytest.raises(GraphError, match="no such file"):
        load_graph(g)
