"""What a ``module:name`` in a graph names (a component's ``type:``, the graph's ``report:``).

:func:`resolve_name` imports the module and walks the (dotted) name in it:

1. the module as Python finds it (``sys.path``: installed packages, the working directory when
   Python runs from there);
2. else, when the module's top-level package (or a module file) is not found, the first folder
   that holds it, ``NAME.py`` or ``NAME/``, among the graph's folder, its parents (nearest first)
   and the working directory; that folder joins ``sys.path`` (at its end: it never shadows an
   installed package), so a controller beside its graph resolves from any working directory, and
   so do its own imports of its neighbours;
3. else, or when the module has no such name, the ``MOVED`` table of the top-level package: a
   package whose modules moved declares, in its ``__init__.py``,
   ``MOVED = {"pkg.old_module:Old": "pkg.new.module:New", ...}``, and a graph or a log that names
   the old place resolves to the new one, silently (a name still found at its old place is used
   as it is; a chain of moves is followed up to ``MAX_MOVES`` steps).

Every failure is a ValueError whose text is one line naming the module and the name (and, for a
module that is not found, where it looked).  dataflow itself knows no package's names.
"""

from __future__ import annotations

import importlib
import pathlib
import sys
from typing import Any

__all__ = ["resolve_name", "search_dirs", "MAX_MOVES"]

MAX_MOVES = 8   # moves followed from one name at the most (a cycle in a MOVED table stops there)


class _NotFound(ValueError):
    """The module or the name is not there (the case a MOVED table may answer)."""


def search_dirs(base_dir: pathlib.Path | str | None) -> list[pathlib.Path]:
    """Where a module that Python does not find is looked for: ``base_dir`` (the graph's folder)
    and its parents, nearest first, then the working directory."""
    out = []
    if base_dir is not None:
        base = pathlib.Path(base_dir).resolve()
        out += [base, *base.parents]
    cwd = pathlib.Path.cwd()
    if cwd not in out:
        out.append(cwd)
    return out


def _looked(base_dir: pathlib.Path | str | None) -> str:
    where = ["on sys.path"]
    if base_dir is not None:
        base = pathlib.Path(base_dir).resolve()
        where.append(f"in {base} and its parents")
        cwd = pathlib.Path.cwd()
        if cwd != base and cwd not in base.parents:
            where.append(f"in the working directory {cwd}")
    else:
        where.append(f"in the working directory {pathlib.Path.cwd()}")
    return "looked " + ", ".join(where[:-1]) + " and " + where[-1]


def _on_the_way(missing: str | None, mod_name: str) -> bool:
    """Whether the module Python could not find is ``mod_name`` or a package above it (rather
    than something that module imports)."""
    return missing is not None and (missing == mod_name or mod_name.startswith(missing + "."))


def _import(mod_name: str, base_dir) -> Any:
    """The module ``mod_name`` (see the module docstring, steps 1 and 2)."""
    top = mod_name.split(".")[0]
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        if not _on_the_way(exc.name, mod_name):   # something the module imports is missing
            raise ValueError(f"cannot import module {mod_name!r}: {exc}") from None
        if exc.name != top:   # the package is there, a module of it is not
            raise _NotFound(f"cannot import module {mod_name!r}: {exc}") from None
    except Exception as exc:   # whatever the module raises while it loads
        raise ValueError(f"cannot import module {mod_name!r}: {type(exc).__name__}: {exc}") from None
    for d in search_dirs(base_dir):
        if (d / f"{top}.py").is_file() or (d / top).is_dir():
            if str(d) not in sys.path:
                sys.path.append(str(d))
            importlib.invalidate_caches()
            return _import_again(mod_name)
    raise _NotFound(f"cannot import module {mod_name!r}: No module named {top!r} ({_looked(base_dir)})")


def _import_again(mod_name: str) -> Any:
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        cls = _NotFound if _on_the_way(exc.name, mod_name) else ValueError
        raise cls(f"cannot import module {mod_name!r}: {exc}") from None
    except Exception as exc:
        raise ValueError(f"cannot import module {mod_name!r}: {type(exc).__name__}: {exc}") from None


def _lookup(target: str, base_dir) -> Any:
    """The object ``module:name`` names, where it names it (no MOVED table)."""
    mod_name, _, attr = target.partition(":")
    obj = _import(mod_name, base_dir)
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise _NotFound(f"module {mod_name!r} has no {attr!r}")
    return obj


def _moved_to(target: str) -> str | None:
    """The new place the top-level package's MOVED table gives ``target``, if any."""
    top = sys.modules.get(target.partition(":")[0].split(".")[0])
    moved = getattr(top, "MOVED", None)
    new = moved.get(target) if isinstance(moved, dict) else None
    return new if isinstance(new, str) else None


def _is_target(s: Any) -> bool:
    """Whether ``s`` reads ``module:name``."""
    return isinstance(s, str) and s.count(":") == 1 and all(s.partition(":")[::2])


def resolve_name(target: str, base_dir: pathlib.Path | str | None = None) -> Any:
    """The object ``module:name`` names (``name`` may be dotted: ``Class.attr``), found as the
    module docstring says; ``base_dir``: the folder of the graph that names it.  ValueError
    with a one-line reason otherwise."""
    if not _is_target(target):
        raise ValueError(f"expected module:name, got {target!r}")
    seen = [target]
    for _ in range(MAX_MOVES + 1):
        try:
            return _lookup(seen[-1], base_dir)
        except _NotFound as exc:
            why = str(exc)
        new = _moved_to(seen[-1])
        if new is None or new in seen:
            break
        if not _is_target(new):
            raise ValueError(f"{target} moved to {new!r}, which is not module:name")
        seen.append(new)
    else:
        raise ValueError(f"{target} moved more than {MAX_MOVES} times (to {seen[-1]})")
    raise ValueError(why if len(seen) == 1 else f"{target} moved to {seen[-1]}: {why}")
