import struct

import pytest

from dataflow import Message
from dataflow.message import message_type_from_schema


class Mixed(Message):
    flag: bool = False
    x: float = 0.0
    n: int = 0


class Pair(Message):
    a: float
    b: float = 2.5


def test_layout_is_xcdr1_little_endian_with_alignment():
    m = Mixed(flag=True, x=1.5, n=-3)
    raw = m.to_bytes()
    # 4-byte encapsulation header, bool, 7 bytes of padding to align the float64, then int64
    assert raw[:4] == b"\x00\x01\x00\x00"
    assert raw[4:5] == b"\x01" and raw[5:12] == bytes(7)
    assert struct.unpack_from("<dq", raw, 12) == (1.5, -3)
    assert Mixed.size == len(raw) == 28


def test_roundtrip_is_bit_exact_and_equal():
    m = Pair(a=0.1 + 0.2, b=-0.0)
    back = Pair.from_bytes(m.to_bytes())
    assert back == m and back.to_bytes() == m.to_bytes()
    assert struct.pack("<d", back.b) == struct.pack("<d", -0.0)
    assert back.a == 0.1 + 0.2


def test_schema_text_is_ros2msg():
    assert Mixed.schema_text == "bool flag\nfloat64 x\nint64 n\n"
    assert Mixed.schema_name.endswith("/msg/Mixed")


def test_errors_name_the_field():
    with pytest.raises(TypeError, match="missing field 'a'"):
        Pair()
    with pytest.raises(TypeError, match=r"unknown field\(s\) c"):
        Pair(a=1.0, c=2)
    with pytest.raises(TypeError, match=r"Mixed.n=1.5"):
        Mixed(n=1.5)
    with pytest.raises(TypeError, match=r"Mixed.x='a'"):
        Mixed(x="a")


def test_from_bytes_rejects_wrong_size_and_header():
    with pytest.raises(ValueError, match="expected 20 bytes"):
        Pair.from_bytes(b"\x00\x01\x00\x00" + bytes(8))
    with pytest.raises(ValueError):
        Pair.from_bytes(b"\xff" * 20)


def test_unsupported_field_type_is_rejected_at_definition():
    with pytest.raises(TypeError, match="not supported"):
        class Bad(Message):
            s: str = ""


def test_a_log_schema_decodes_without_the_class():
    cls = message_type_from_schema("elsewhere/msg/Thing", "float64 u\nint64 k\nbool ok\n")
    m = cls(u=2.0, k=7, ok=True)
    assert cls.from_bytes(m.to_bytes()).to_dict() == {"u": 2.0, "k": 7, "ok": True}
    assert message_type_from_schema(Pair.schema_name, Pair.schema_text) is Pair
