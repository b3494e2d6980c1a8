import io
import re
import struct

import pytest

from dataflow import Message
from dataflow.message import message_type_from_schema, message_types, package_name, same_schema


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
    assert Mixed.schema_text == Mixed.schema_fields == "bool flag\nfloat64 x\nint64 n\n"
    assert Mixed.schema_name.endswith("/msg/Mixed")


class Annotated(Message):
    """A type whose fields carry their units."""

    speed: float = 0.0     # [m/s] along the path
    n: int = 0             # [-] laps
    ok: bool = True
    # a comment line of its own is not a field's


def test_the_comment_on_a_field_line_goes_into_the_schema_and_the_type_stays_the_same():
    assert Annotated.schema_text == ("float64 speed  # [m/s] along the path\nint64 n  # [-] laps\nbool ok\n")
    assert Annotated.schema_fields == "float64 speed\nint64 n\nbool ok\n"
    assert Annotated.comments == {"speed": "[m/s] along the path", "n": "[-] laps"}
    # a log written before the units were in the schema decodes into the same class
    assert message_type_from_schema(Annotated.schema_name, Annotated.schema_fields) is Annotated
    assert message_type_from_schema(Annotated.schema_name, Annotated.schema_text) is Annotated
    other = message_type_from_schema("elsewhere/msg/Annotated", Annotated.schema_text)
    assert other.comments == Annotated.comments and other.schema_text == Annotated.schema_text
    assert same_schema(other, message_type_from_schema("elsewhere/msg/Annotated", Annotated.schema_fields))
    assert not same_schema(other, Annotated)        # another name
    assert Annotated in message_types()


class Vec3(Message):
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0


def test_an_all_float_type_converts_from_and_to_an_array_in_field_order():
    import numpy as np
    m = Vec3.from_array(np.array([1.0, -2.5, 3.0]))
    assert m == Vec3(a=1.0, b=-2.5, c=3.0)
    v = m.to_array()
    assert v.tolist() == [1.0, -2.5, 3.0] and not v.flags.writeable
    assert Vec3.from_values((1.0, -2.5, 3.0)) == m
    with pytest.raises(TypeError, match=r"Vec3.from_array: expected 3 float64 values .*got shape \(2,\)"):
        Vec3.from_array([1.0, 2.0])
    with pytest.raises(TypeError, match="all-float64 types only"):
        Mixed().to_array()
    with pytest.raises(TypeError, match=r"Mixed.n=1.5"):
        Mixed.from_values((True, 1.0, 1.5))


def test_errors_name_the_field():
    with pytest.raises(TypeError, match=r"^Pair.__init__\(\) missing 1 required keyword-only argument: 'a'$"):
        Pair()
    with pytest.raises(TypeError, match=r"^Pair.__init__\(\) got an unexpected keyword argument 'c'$"):
        Pair(a=1.0, c=2)
    with pytest.raises(TypeError, match=r"takes 1 positional argument but 2 were given"):
        Pair(1.0)
    with pytest.raises(TypeError, match=r"Mixed.n=1.5"):
        Mixed(n=1.5)
    with pytest.raises(TypeError, match=r"Mixed.x='a'"):
        Mixed(x="a")


def test_from_bytes_rejects_wrong_size_and_header():
    with pytest.raises(ValueError, match="expected 20 bytes"):
        Pair.from_bytes(b"\x00\x01\x00\x00" + bytes(8))
    with pytest.raises(ValueError):
        Pair.from_bytes(b"\xff" * 20)


def test_from_bytes_keeps_bytes_as_they_are_and_copies_any_other_buffer():
    """The fast path (exactly to_bytes's bytes) holds the caller's object; a bytearray or a
    memoryview is copied into bytes, so changing the buffer later does not change the message."""
    m = Pair(a=1.25, b=-7)
    raw = m.to_bytes()
    assert Pair.from_bytes(raw).to_bytes() is raw
    for buf in (bytearray(raw), memoryview(bytearray(raw))):
        got = Pair.from_bytes(buf)
        assert type(got.to_bytes()) is bytes and got == m
        buf[4:12] = bytes(8)                     # the caller reuses its buffer
        assert got == m and got.a == 1.25
    with pytest.raises(ValueError, match="expected 20 bytes"):
        Pair.from_bytes(memoryview(raw)[:12])


def test_unsupported_field_type_is_rejected_at_definition():
    with pytest.raises(TypeError, match="not supported"):
        class Bad(Message):
            s: str = ""


def test_a_log_schema_decodes_without_the_class():
    cls = message_type_from_schema("elsewhere/msg/Thing", "float64 u\nint64 k\nbool ok\n")
    m = cls(u=2.0, k=7, ok=True)
    assert cls.from_bytes(m.to_bytes()).to_dict() == {"u": 2.0, "k": 7, "ok": True}
    assert message_type_from_schema(Pair.schema_name, Pair.schema_text) is Pair


class Empty(Message):
    pass


class Trio(Message):
    a: float = 0.0
    b: float = 0.0
    ok: bool = False


def test_a_fieldless_message_is_written_as_ros2_writes_it_and_read_in_both_forms():
    assert Empty().to_bytes() == b"\x00\x01\x00\x00\x00" and Empty.size == 5   # the pad byte
    assert Empty.schema_text == "" and Empty().to_dict() == {}
    old = Empty.from_bytes(b"\x00\x01\x00\x00")                                 # dataflow 0.1.0's form
    assert old == Empty() and old.to_bytes() == Empty().to_bytes()
    with pytest.raises(ValueError, match="expected 5 bytes"):
        Empty.from_bytes(b"\x00\x01\x00")


def test_from_bytes_accepts_trailing_padding_and_keeps_the_canonical_bytes():
    m = Trio(a=1.5, b=-2.0, ok=True)
    raw = m.to_bytes()
    assert len(raw) == Trio.size == 21
    for pad in (1, 2, 3):                        # ROS 2 pads to a multiple of 4: 24 bytes
        back = Trio.from_bytes(raw + b"\x00" * pad)
        assert back == m and back.to_bytes() == raw
    assert Trio.from_bytes(b"\x00\x01\x00\x03" + raw[4:] + bytes(3)).to_bytes() == raw   # options: 3 pads
    with pytest.raises(ValueError, match="tests/msg/Trio: expected 21 bytes with a CDR header, got 25"):
        Trio.from_bytes(raw + bytes(4))
    with pytest.raises(ValueError, match="got 21 starting 00 00 00 00"):      # big-endian CDR
        Trio.from_bytes(b"\x00\x00\x00\x00" + raw[4:])


ROS2_PACKAGE = re.compile(r"^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$")   # rosidl_adapter's pattern


@pytest.mark.parametrize("module, pkg", [
    ("__main__", "main"), ("components.plant.vehicle", "components"), ("tests", "tests"), ("My-Pkg.x", "my_pkg"),
    ("_a__b_", "a_b"), ("9lives", "lives"), ("__", "dataflow"),
])
def test_the_schema_package_is_a_valid_ros2_package_name(module, pkg):
    assert package_name(module) == pkg and ROS2_PACKAGE.match(pkg)


def test_a_type_defined_in_main_gets_a_valid_schema_name():
    cls = type("MainThing", (Message,), {"__annotations__": {"x": "float"}, "__module__": "__main__"})
    assert cls.schema_name == "main/msg/MainThing"


def test_foxglove_s_ros2_decoder_reads_these_messages():
    mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")
    from mcap.reader import make_reader

    from dataflow.mcap_writer import McapWriter
    main_type = type("MainPoint", (Message,), {"__annotations__": {"x": "float", "n": "int"}, "__module__": "__main__"})
    msgs = {"e": Empty(), "t": Trio(a=0.5, b=2.0, ok=True), "m": main_type(x=3.0, n=-4)}
    b = io.BytesIO()
    w = McapWriter(b, profile="ros2")
    for topic, m in msgs.items():
        sid = w.register_schema(type(m).schema_name, "ros2msg", type(m).schema_text.encode())
        w.add_message(w.register_channel(topic, "cdr", sid), 1, m.to_bytes(), 1)
    w.finish()
    b.seek(0)
    got = {ch.topic: d for _, ch, _, d in make_reader(b, decoder_factories=[mcap_ros2.DecoderFactory()])
           .iter_decoded_messages()}
    assert (got["t"].a, got["t"].b, got["t"].ok) == (0.5, 2.0, True)
    assert (got["m"].x, got["m"].n) == (3.0, -4)
    assert type(got["e"]).__name__ == "Empty"
