"""Typed, frozen params built from YAML.

A component declares ``Params`` as a frozen dataclass.  :func:`build_params` turns the mapping
read from YAML into an instance, checking every key and every type; an error names the dotted
key (``longitudinal.kp``) so the graph loader can point at the line.

Two declarations refine a type (``typing.Annotated`` markers):

- :data:`InputFile` (``Annotated[pathlib.Path, MustExist]``): a file the component reads; it is
  resolved against the graph's folder and must exist when the graph is validated;
- floats are finite: ``nan`` and ``inf`` are refused unless the param is declared
  ``Annotated[float, AllowNonFinite]`` (e.g. a limit whose "none" is infinity).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import pathlib
import types
import typing
from typing import Annotated, Any, Literal, Union, get_args, get_origin

__all__ = ["ParamError", "build_params", "NoParams", "params_to_dict", "InputFile", "MustExist", "files_unchecked",
           "AllowNonFinite", "param_keys"]


class MustExist:
    """Marker: ``Annotated[pathlib.Path, MustExist]`` is an input file that must exist."""


class AllowNonFinite:
    """Marker: ``Annotated[float, AllowNonFinite]`` accepts ``.nan``, ``.inf`` and ``-.inf``."""


InputFile = Annotated[pathlib.Path, MustExist]   # a file the component reads (checked by validate)


class ParamError(ValueError):
    """A bad param; ``key`` is the dotted path inside ``params``."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key
        self.message = message


@dataclasses.dataclass(frozen=True)
class NoParams:
    """A component without params."""


def build_params(cls: type, values: dict[str, Any] | None, *, base_dir: pathlib.Path | None = None,
                 prefix: str = "") -> Any:
    """An instance of the dataclass ``cls`` from ``values`` (unknown keys and wrong types raise)."""
    values = {} if values is None else values
    if not isinstance(values, dict):
        raise ParamError(prefix.rstrip("."), f"expected a mapping, got {_kind(values)}")
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in values if k not in fields]
    if unknown:
        known = ", ".join(fields) or "none"
        raise ParamError(prefix + str(unknown[0]), f"unknown param (known: {known})")
    kwargs = {}
    for name, f in fields.items():
        key = prefix + name
        if name in values:
            kwargs[name] = _convert(hints[name], values[name], key, base_dir)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ParamError(key, "missing required param")
        elif base_dir is not None and _is_path(hints[name]) and f.default not in (None, dataclasses.MISSING):
            kwargs[name] = _convert(hints[name], str(f.default), key, base_dir)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # __post_init__ checks of the component
        raise ParamError(prefix.rstrip(".") or "params", str(exc)) from None


def params_to_dict(p: Any) -> Any:
    """Plain-data form of a params instance (for metadata)."""
    if dataclasses.is_dataclass(p):
        return {f.name: params_to_dict(getattr(p, f.name)) for f in dataclasses.fields(p)}
    if isinstance(p, tuple):
        return [params_to_dict(v) for v in p]
    if isinstance(p, pathlib.Path):
        return str(p)
    return p


def param_keys(cls: type, prefix: str = "") -> list[str]:
    """The dotted keys a ``Params`` dataclass accepts (``["mu", "vehicle.m", ...]``), for completion."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        sub = [a for a in (tp, *get_args(tp)) if dataclasses.is_dataclass(a) and isinstance(a, type)]
        out.append(prefix + f.name)
        if sub:
            out.extend(param_keys(sub[0], prefix + f.name + "."))
    return out


def _strip(tp: Any) -> tuple[Any, tuple]:
    """``Annotated[T, m...]`` -> (T, (m, ...)); any other type -> (tp, ())."""
    if get_origin(tp) is Annotated:
        return tp.__origin__, tp.__metadata__
    return tp, ()


def _is_path(tp: Any) -> bool:
    tp, _ = _strip(tp)
    if tp is pathlib.Path:
        return True
    return (get_origin(tp) in (Union, types.UnionType)
            and any(_strip(a)[0] is pathlib.Path for a in get_args(tp)))


def _resolve(p: pathlib.Path, base_dir: pathlib.Path | None) -> pathlib.Path:
    p = p.expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = (base_dir / p).resolve()
    return p


_CHECK_FILES = contextvars.ContextVar("dataflow_check_files", default=True)


@contextlib.contextmanager
def files_unchecked():
    """Build params without checking that input files exist: for the components another host
    of a distributed run hosts (the file is where its component runs)."""
    token = _CHECK_FILES.set(False)
    try:
        yield
    finally:
        _CHECK_FILES.reset(token)


def _check_input_file(p: pathlib.Path, key: str) -> None:
    if p.is_file() or not _CHECK_FILES.get():
        return
    if p.is_dir():
        raise ParamError(key, f"a folder, not a file: {p}")
    raise ParamError(key, f"no such file: {p}")


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a mapping"}.get(type(v), type(v).__name__)


def _convert(tp: Any, v: Any, key: str, base_dir: pathlib.Path | None) -> Any:
    tp, marks = _strip(tp)
    origin = get_origin(tp)
    if tp is Any:
        return v
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if v is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, v, key, base_dir)
            except ParamError as exc:
                errors.append(exc.message)
        raise ParamError(key, errors[0] if len(errors) == 1 else f"{_kind(v)} does not fit {tp}")
    if origin is Literal:
        choices = get_args(tp)
        if v not in choices:
            raise ParamError(key, f"{v!r} is not one of {', '.join(map(repr, choices))}")
        return v
    if tp is bool:
        if not isinstance(v, bool):
            raise ParamError(key, f"expected a boolean, got {_kind(v)} {v!r}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ParamError(key, f"expected an integer, got {_kind(v)} {v!r}")
        return v
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParamError(key, f"expected a number, got {_kind(v)} {v!r}")
        if not math.isfinite(v) and AllowNonFinite not in marks:
            raise ParamError(key, f"expected a finite number, got {v!r}")
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise ParamError(key, f"expected a string, got {_kind(v)} {v!r}")
        return v
    if tp is pathlib.Path:
        if not isinstance(v, str):
            raise ParamError(key, f"expected a path string, got {_kind(v)} {v!r}")
        p = _resolve(pathlib.Path(v), base_dir)
        if MustExist in marks:
            _check_input_file(p, key)
        return p
    if origin in (tuple, list) or tp in (tuple, list):
        args = get_args(tp)
        if not isinstance(v, list):
            raise ParamError(key, f"expected a list, got {_kind(v)} {v!r}")
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(v) != len(args):
                raise ParamError(key, f"expected a list of {len(args)} items, got {len(v)}")
            return tuple(_convert(a, x, f"{key}[{i}]", base_dir) for i, (a, x) in enumerate(zip(args, v)))
        item = args[0] if args else Any
        return tuple(_convert(item, x, f"{key}[{i}]", base_dir) for i, x in enumerate(v))
    if origin is dict or tp is dict:
        if not isinstance(v, dict):
            raise ParamError(key, f"expected a mapping, got {_kind(v)} {v!r}")
        kt, vt = (get_args(tp) or (Any, Any))
        return {_convert(kt, k, key, base_dir): _convert(vt, x, f"{key}.{k}", base_dir) for k, x in v.items()}
    if dataclasses.is_dataclass(tp):
        return build_params(tp, v, base_dir=base_dir, prefix=key + ".")
    raise ParamError(key, f"unsupported param type {tp!r}")
