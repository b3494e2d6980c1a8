"""Message types: fixed-layout records with a schema.

A message type is a class whose annotated fields are ``float`` (IEEE-754 binary64), ``int``
(signed 64-bit) or ``bool``::

    class Command(Message):
        torque: float = 0.0      # [N.m]
        steer: float = 0.0       # [rad]

An instance *is* its encoded bytes: the constructor packs the fields once into the wire layout,
attributes decode lazily.  So a sample handed to a component in the same process and one that
crossed the network are the same bytes, which is what makes a multi-process run bit-identical to
a single-process one.

The wire layout is XCDR1 little-endian (the 4-byte encapsulation header ``00 01 00 00`` followed
by the fields, each aligned to its size), and the schema is the matching ``ros2msg`` text.  That
is what ROS 2 and Foxglove read from an MCAP file, so a recorded log opens in Foxglove as is.
The comment on a field's line (its unit and meaning: ``torque: float = 0.0  # [N.m] total
wheel torque``) goes into the schema text too (``float64 torque  # [N.m] total wheel torque``), so
a log says what its numbers mean; two schemas with the same fields are the same type whatever
their comments (:attr:`Message.schema_fields`).

Per-step speed (one copy of every law means components read attributes and build messages with
keyword arguments, so those are the fast path): each type gets a generated keyword-only
``__init__`` that packs its arguments with one ``struct`` call; a field read decodes the whole
message once (one ``struct`` call) and then indexes the decoded tuple.  All-float64 types (wide
state vectors) also convert from and to a numpy array in field order (:meth:`Message.from_array`,
:meth:`Message.to_array`), for components whose math works on vectors.

A type with no field is written as ROS 2 writes one: the header and one zero byte (the
``structure_needs_at_least_one_member`` of ROS 2's IDL).  The schema name is
``pkg/msg/ClassName`` with ``pkg`` the top-level module made a valid ROS 2 package name
(``__main__`` -> ``main``).

:meth:`Message.from_bytes` also reads what other writers produce: up to 3 bytes of trailing
padding (ROS 2's serializers pad a message to a multiple of 4 bytes), any encapsulation options,
and the 4-byte form of a fieldless message that dataflow wrote before 0.2; the decoded message
holds the canonical bytes.
"""

from __future__ import annotations

import re
import struct
from typing import Any, ClassVar

__all__ = ["Message", "Encoded", "SchemaError", "message_type_from_schema", "message_types", "package_name",
           "same_schema"]

_CDR_HEADER = b"\x00\x01\x00\x00"
_CDR_LE = b"\x00\x01"          # the encapsulation kind: plain CDR, little-endian
_new_object = object.__new__
_MAX_PAD = 3                    # trailing pad bytes accepted: XCDR's 2-bit padding count

# python annotation -> (struct code, alignment, ros2msg type name)
_FIELD_TYPES: dict[Any, tuple[str, int, str]] = {
    float: ("d", 8, "float64"),
    int: ("q", 8, "int64"),
    bool: ("?", 1, "bool"),
    "float": ("d", 8, "float64"),
    "int": ("q", 8, "int64"),
    "bool": ("?", 1, "bool"),
}

_REGISTRY: dict[str, type["Message"]] = {}


class SchemaError(ValueError):
    """A ``ros2msg`` schema that dataflow cannot turn into a message type (``reason`` says why)."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"schema {name}: {reason}")
        self.reason = reason


def package_name(module: str) -> str:
    """A valid ROS 2 package name (lower-case letters, digits and single underscores, starting with
    a letter, not ending with an underscore) from a module's top-level name: ``__main__`` -> ``main``;
    a valid name is returned as is."""
    s = re.sub(r"[^a-z0-9]+", "_", module.split(".")[0].lower())
    s = re.sub(r"^[^a-z]+", "", s).rstrip("_")
    return s or "dataflow"


def message_types() -> list[type["Message"]]:
    """Every message type defined so far (imported modules), by schema name."""
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]


def same_schema(a: type, b: type) -> bool:
    """The same message type: the same schema name and fields (comments aside), as a type built
    from a log's schema and the component's own class are."""
    return (getattr(a, "schema_name", None), getattr(a, "schema_fields", None)) == \
           (getattr(b, "schema_name", None), getattr(b, "schema_fields", None))


class _MessageType(type):
    """Gives every message type ``__slots__ = ()``: an instance is its bytes and their decoded
    tuple, with no per-instance dict (smaller, and faster to build)."""

    def __new__(mcls, name, bases, ns, **kw):
        ns.setdefault("__slots__", ())
        return super().__new__(mcls, name, bases, ns, **kw)


class Message(metaclass=_MessageType):
    """Base class of fixed-layout messages (see the module docstring)."""

    __slots__ = ("_raw", "_vals")

    fields: ClassVar[tuple[str, ...]] = ()
    field_types: ClassVar[tuple[str, ...]] = ()  # ros2msg type names, one per field
    defaults: ClassVar[dict[str, Any]] = {}
    schema_name: ClassVar[str] = ""
    schema_text: ClassVar[str] = ""       # ros2msg, with each field's comment
    schema_fields: ClassVar[str] = ""     # ros2msg without comments: what makes two types the same
    comments: ClassVar[dict[str, str]] = {}   # field -> the comment on its line (unit, meaning)
    size: ClassVar[int] = 4
    _struct: ClassVar[struct.Struct]
    _index: ClassVar[dict[str, int]]

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        if getattr(cls, "_opaque", False):   # Encoded, or a type of it
            if not cls.__dict__.get("_opaque"):
                _init_encoded(cls)
            return
        ann = cls.__dict__.get("__annotations__", {})
        names: list[str] = []
        types: list[str] = []
        fmt = "<"
        offset = 0  # CDR alignment is relative to the byte after the encapsulation header
        defaults: dict[str, Any] = {}
        for base in reversed(cls.__mro__[1:]):
            if issubclass(base, Message) and base is not Message:
                raise TypeError(f"{cls.__name__}: message types cannot inherit from another message type")
        for name, annotation in ann.items():
            if name.startswith("_") or annotation in ("ClassVar",) or str(annotation).startswith("ClassVar"):
                continue
            spec = _FIELD_TYPES.get(annotation)
            if spec is None:
                raise TypeError(
                    f"{cls.__name__}.{name}: field type {annotation!r} is not supported "
                    "(use float, int or bool)")
            code, align, rosname = spec
            pad = (-offset) % align
            if pad:
                fmt += f"{pad}x"
                offset += pad
            fmt += code
            offset += struct.calcsize(code)
            names.append(name)
            types.append(rosname)
            if name in cls.__dict__:
                default = cls.__dict__[name]
                defaults[name] = default
                delattr(cls, name)
        if not names:
            fmt += "x"      # ROS 2's structure_needs_at_least_one_member: one zero byte
        cls.fields = tuple(names)
        cls.field_types = tuple(types)
        cls.defaults = defaults
        cls._struct = struct.Struct(fmt)
        cls.size = 4 + cls._struct.size
        cls._index = {n: i for i, n in enumerate(names)}
        cls._all_float = bool(names) and all(t == "float64" for t in types)
        pkg = package_name(cls.__module__)
        cls.schema_name = cls.__dict__.get("_schema_name") or f"{pkg}/msg/{cls.__name__}"
        cls.comments = cls.__dict__.get("_comments") or _field_comments(cls, names)
        cls.schema_fields = "".join(f"{t} {n}\n" for t, n in zip(types, names))
        cls.schema_text = "".join(f"{t} {n}" + (f"  # {cls.comments[n]}" if n in cls.comments else "") + "\n"
                                  for t, n in zip(types, names))
        for i, n in enumerate(names):
            doc = f"{n} ({types[i]})" + (f": {cls.comments[n]}" if n in cls.comments else "")
            setattr(cls, n, property(_getter(i), doc=doc))
        cls.__init__ = _make_init(cls)
        other = _REGISTRY.get(cls.schema_name)
        if other is not None and other.schema_fields != cls.schema_fields:
            raise TypeError(f"message type {cls.schema_name} is defined twice with different fields")
        _REGISTRY[cls.schema_name] = cls

    def __init__(self, **values: Any) -> None:   # replaced per type by _make_init
        raise TypeError("Message is a base class: define a type with fields")

    # -- codec ------------------------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The encoded message (XCDR1 little-endian)."""
        return self._raw

    @classmethod
    def from_bytes(cls, data: bytes | bytearray | memoryview) -> "Message":
        """Decode bytes produced by :meth:`to_bytes` or by another CDR writer (see the module
        docstring); raises ValueError on a wrong size or header."""
        # the usual case (a log's or another process's bytes, exactly to_bytes's) costs three
        # checks and no copy: it is on the path of every replayed or received sample
        if type(data) is not bytes or len(data) != cls.size or not data.startswith(_CDR_HEADER):
            data = cls._canonical(data)
        self = _new_object(cls)
        self._raw = data
        self._vals = None
        return self

    @classmethod
    def _canonical(cls, data: bytes | bytearray | memoryview) -> bytes:
        """The canonical encoding of CDR bytes that are not exactly :meth:`to_bytes`'s."""
        n, size = len(data), cls.size
        if bytes(data[:2]) != _CDR_LE or n < 4:
            raise ValueError(f"{cls.schema_name}: expected {size} bytes with a CDR header, got {n} "
                             f"starting {bytes(data[:4]).hex(' ') or 'with nothing'}")
        if size <= n <= size + _MAX_PAD:        # trailing padding, options: drop them
            return _CDR_HEADER + bytes(data[4:size])
        if n == 4 and not cls.fields:           # a fieldless message without its pad byte
            return _CDR_HEADER + b"\x00"
        raise ValueError(f"{cls.schema_name}: expected {size} bytes with a CDR header, got {n}")

    @classmethod
    def from_values(cls, values: Any) -> "Message":
        """The message whose fields, in :attr:`fields` order, are ``values`` (a sequence)."""
        try:
            raw = _CDR_HEADER + cls._struct.pack(*values)
        except struct.error as exc:
            raise TypeError(f"{cls.__name__}.{_first_bad_field(cls, list(values))}: {exc}") from None
        self = _new_object(cls)
        self._raw = raw
        self._vals = None
        return self

    @classmethod
    def from_array(cls, array: Any) -> "Message":
        """An all-float64 type from a numpy array of its fields in :attr:`fields` order: one
        copy of the array's bytes (the fast path for wide state vectors)."""
        import numpy as np
        a = np.asarray(array, dtype="<f8")
        if not cls._all_float or a.shape != (len(cls.fields),):
            raise TypeError(f"{cls.__name__}.from_array: expected {len(cls.fields)} float64 values "
                            f"(all-float64 types only), got shape {a.shape}")
        self = _new_object(cls)
        self._raw = _CDR_HEADER + a.tobytes()
        self._vals = None
        return self

    def to_array(self) -> Any:
        """The fields of an all-float64 message as a read-only numpy array, in :attr:`fields`
        order (a view of its bytes: no copy)."""
        import numpy as np
        if not type(self)._all_float:
            raise TypeError(f"{type(self).__name__}.to_array: all-float64 types only")
        return np.frombuffer(self._raw, dtype="<f8", offset=4)

    def values(self) -> tuple:
        v = self._vals
        if v is None:
            v = self._vals = type(self)._struct.unpack_from(self._raw, 4)
        return v

    def to_dict(self) -> dict[str, Any]:
        return dict(zip(type(self).fields, self.values()))

    def replace(self, **changes: Any) -> "Message":
        d = self.to_dict()
        d.update(changes)
        return type(self)(**d)

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other._raw == self._raw  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self), self._raw))

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items())
        return f"{type(self).__name__}({body})"

    def __reduce__(self):
        return (type(self).from_bytes, (self._raw,))


class Encoded(Message):
    """A message whose CDR bytes another encoder made: any size, any ROS 2 type (nested types,
    strings, sequences), given by its schema name and full ``ros2msg`` text (the dependent types
    after ``MSG:`` separators, as ROS 2 writes them).  It has no fields here: the runtime moves,
    records and replays its bytes as they are, and the log's readers of fields pass it by.  Build
    one with :meth:`from_bytes`; a subclass sets ``_schema_name`` and ``_schema_text``::

        class PoseStamped(Encoded):
            _schema_name = "geometry_msgs/msg/PoseStamped"
            _schema_text = POSE_STAMPED_MSGDEF
    """

    _opaque: ClassVar[bool] = True
    size: ClassVar[int] = 0   # variable

    @classmethod
    def _canonical(cls, data: bytes | bytearray | memoryview) -> bytes:
        if len(data) < 4 or bytes(data[:2]) != _CDR_LE:
            raise ValueError(f"{cls.schema_name}: expected CDR bytes (little-endian header), got "
                             f"{len(data)} bytes starting {bytes(data[:4]).hex(' ') or 'with nothing'}")
        return bytes(data)

    def values(self) -> tuple:
        return ()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(<{len(self._raw)} CDR bytes>)"


def _init_encoded(cls: type) -> None:
    name, text = cls.__dict__.get("_schema_name"), cls.__dict__.get("_schema_text")
    if not name or not text:
        raise TypeError(f"{cls.__name__}: an Encoded type sets _schema_name and _schema_text")
    cls.schema_name, cls.schema_text = name, text
    cls.schema_fields = _without_comments(text)
    cls.fields, cls.field_types, cls.defaults, cls.comments = (), (), {}, {}
    cls._index = {}
    cls._all_float = False
    other = _REGISTRY.get(name)
    if other is not None and other.schema_fields != cls.schema_fields:
        raise TypeError(f"message type {name} is defined twice with different fields")
    _REGISTRY[name] = cls


def _without_comments(text: str) -> str:
    """A ``ros2msg`` text without its comments and blank lines: what makes two schemas the same."""
    lines = (raw.partition("#")[0].rstrip() if not raw.startswith("=") else raw.strip() for raw in text.splitlines())
    return "".join(f"{line}\n" for line in lines if line.strip())


def _is_flat(text: str) -> bool:
    """Every line a float64, int64 or bool field (or a comment): a type dataflow lays out itself."""
    for raw in text.splitlines():
        parts = raw.partition("#")[0].split()
        if parts and (len(parts) != 2 or parts[0] not in _ROS_TO_PY):
            return False
    return True


_ROS_TO_PY = {"float64": "float", "int64": "int", "bool": "bool"}
_PY_TO_ROS = {v: k for k, v in _ROS_TO_PY.items()}


def message_type_from_schema(name: str, text: str) -> type[Message]:
    """The message class for a ``ros2msg`` schema from a log: the registered one when its fields
    match, else a class built from the schema text (so a log decodes without its components)."""
    known = _REGISTRY.get(name)
    if not _is_flat(text):   # a ROS 2 type of nested fields: its bytes, as they are
        if known is not None and getattr(known, "_opaque", False) and known.schema_fields == _without_comments(text):
            return known
        ns = {"_schema_name": name, "_schema_text": text, "__module__": name.split("/")[0]}
        saved = _REGISTRY.get(name)
        try:
            return type(name.rsplit("/", 1)[-1], (Encoded,), ns)
        finally:
            if saved is not None:
                _REGISTRY[name] = saved
    ann: dict[str, str] = {}
    comments: dict[str, str] = {}
    for raw in text.splitlines():
        line, _, comment = raw.partition("#")
        line = line.strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2 or parts[0] not in _ROS_TO_PY:
            raise SchemaError(name, f"unsupported line {line!r}")
        ann[parts[1]] = _ROS_TO_PY[parts[0]]
        if comment.strip():
            comments[parts[1]] = comment.strip()
    fields = "".join(f"{t} {n}\n" for n, t in ((n, _PY_TO_ROS[p]) for n, p in ann.items()))
    if known is not None and known.schema_fields == fields:
        return known
    ns = {"__annotations__": ann, "_schema_name": name, "_comments": comments, "__module__": name.split("/")[0]}
    if known is not None:  # same name, other fields: do not overwrite the registered class
        saved = _REGISTRY.pop(name)
        try:
            return type(name.rsplit("/", 1)[-1], (Message,), ns)
        finally:
            _REGISTRY[name] = saved
    return type(name.rsplit("/", 1)[-1], (Message,), ns)


def _getter(i: int):
    def get(self: Message) -> Any:
        v = self._vals
        if v is None:
            v = self._vals = type(self)._struct.unpack_from(self._raw, 4)
        return v[i]
    return get


def _first_bad_field(cls: type[Message], vals: list[Any]) -> str:
    for name, t, v in zip(cls.fields, cls.field_types, vals):
        code = {"float64": "<d", "int64": "<q", "bool": "<?"}[t]
        try:
            struct.pack(code, v)
        except struct.error:
            return f"{name}={v!r}"
    return "?"


def _make_init(cls: type[Message]):
    """``__init__(self, *, a=default, b=default, ...)`` for ``cls``: its fields as keyword-only
    arguments, packed with one struct call (a missing field without a default is a TypeError)."""
    names = cls.fields
    args = ", ".join(f"{n}=_d[{n!r}]" if n in cls.defaults else n for n in names)
    src = (f"def __init__(self{', *, ' + args if names else ''}):\n"
           f"    try:\n"
           f"        self._raw = _pack(_h{''.join(', ' + n for n in names)})\n"
           f"    except _error as exc:\n"
           f"        raise TypeError(f'{{_cls.__name__}}.{{_bad(_cls, [{', '.join(names)}])}}: {{exc}}') from None\n"
           f"    self._vals = None\n")
    # the header and the fields in one pack: no concatenation
    env = {"_d": dict(cls.defaults), "_h": _CDR_HEADER, "_pack": struct.Struct("<4s" + cls._struct.format[1:]).pack,
           "_error": struct.error,
           "_cls": cls, "_bad": _first_bad_field}
    exec(compile(src, f"<{cls.__name__}.__init__>", "exec"), env)
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = f"{cls.__name__}({', '.join(names)}): every field by keyword."
    return init


_FIELD_LINE = re.compile(r"^\s+([A-Za-z]\w*)\s*:\s*(?:float|int|bool)\b[^#]*#\s?(.*?)\s*$")


def _field_comments(cls: type, names: list[str]) -> dict[str, str]:
    """The comment on each field's line of the class source (its unit and meaning), if the
    source is at hand (the class's block: from its ``class`` line to the next line indented as
    little)."""
    import linecache
    import sys
    mod = sys.modules.get(cls.__module__)
    file = getattr(mod, "__file__", None)
    lines = linecache.getlines(file) if file else []
    head = re.compile(rf"^(\s*)class\s+{re.escape(cls.__name__)}\b")
    out: dict[str, str] = {}
    for i, line in enumerate(lines):
        m = head.match(line)
        if not m:
            continue
        indent = len(m.group(1))
        for body in lines[i + 1:]:
            if body.strip() and len(body) - len(body.lstrip()) <= indent:
                break
            f = _FIELD_LINE.match(body)
            if f and f.group(1) in names and f.group(2):
                out.setdefault(f.group(1), f.group(2))
        break
    return out
