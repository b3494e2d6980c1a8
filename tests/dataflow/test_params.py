import pathlib
from dataclasses import dataclass, field
from typing import Literal

import pytest

from dataflow.params import ParamError, build_params


@dataclass(frozen=True)
class Loop:
    alpha: float = 1.5
    kp: float = 2.0


@dataclass(frozen=True)
class P:
    n: int = 3
    x: float = 1.0
    on: bool = False
    mode: Literal["a", "b"] = "a"
    gains: tuple[float, ...] = (1.0, 2.0)
    loop: Loop = field(default_factory=Loop)
    source: pathlib.Path | None = None


def test_defaults_and_conversion():
    p = build_params(P, {"x": 2, "loop": {"kp": 3}, "gains": [1, 2.5]})
    assert p.x == 2.0 and isinstance(p.x, float)
    assert p.loop == Loop(1.5, 3.0) and p.gains == (1.0, 2.5)
    with pytest.raises(Exception):
        p.x = 3.0  # frozen


@pytest.mark.parametrize("values, key, message", [
    ({"nn": 1}, "nn", "unknown param (known: n, x, on, mode, gains, loop, source)"),
    ({"n": 1.5}, "n", "expected an integer, got a number 1.5"),
    ({"x": "fast"}, "x", "expected a number, got a string 'fast'"),
    ({"on": 1}, "on", "expected a boolean, got an integer 1"),
    ({"mode": "c"}, "mode", "'c' is not one of 'a', 'b'"),
    ({"loop": {"kd": 1}}, "loop.kd", "unknown param (known: alpha, kp)"),
    ({"gains": [1, "x"]}, "gains[1]", "expected a number, got a string 'x'"),
])
def test_errors_name_the_key(values, key, message):
    with pytest.raises(ParamError) as ei:
        build_params(P, values)
    assert ei.value.key == key and ei.value.message == message


def test_paths_resolve_against_the_graph_folder(tmp_path):
    p = build_params(P, {"source": "../data/drive.mcap"}, base_dir=tmp_path / "graphs")
    assert p.source == (tmp_path / "data" / "drive.mcap").resolve()
    assert build_params(P, {"source": "/abs/x"}, base_dir=tmp_path).source == pathlib.Path("/abs/x")


def test_param_keys_list_every_dotted_key_for_completion():
    from dataflow.params import param_keys
    assert param_keys(P) == ["n", "x", "on", "mode", "gains", "loop", "loop.alpha", "loop.kp", "source"]


def test_markers_hold_inside_containers(tmp_path):
    import math
    from typing import Annotated
    from dataflow import AllowNonFinite, InputFile

    @dataclass(frozen=True)
    class C:
        files: tuple[InputFile, ...] = ()
        limits: dict[str, Annotated[float, AllowNonFinite]] = field(default_factory=dict)
        gains: dict[str, float] = field(default_factory=dict)

    (tmp_path / "a").write_text("")
    c = build_params(C, {"files": ["a"], "limits": {"hi": float("inf")}}, base_dir=tmp_path)
    assert c.files == (tmp_path / "a",) and c.limits == {"hi": math.inf}
    with pytest.raises(ParamError) as ei:
        build_params(C, {"files": ["a", "b"]}, base_dir=tmp_path)
    assert (ei.value.key, ei.value.message) == ("files[1]", f"no such file: {tmp_path / 'b'}")
    with pytest.raises(ParamError) as ei:
        build_params(C, {"gains": {"kp": float("nan")}}, base_dir=tmp_path)
    assert (ei.value.key, ei.value.message) == ("gains.kp", "expected a finite number, got nan")
