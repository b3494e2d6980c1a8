"""Reference rebuilt from a recorded drive (rho = a_y / V_x^2, then integrate), and its component."""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from components.msgs import Reference
from components.reference.recorded_math import rebuild_reference

TS = 0.005


def test_recovers_a_circle():
    R, V = 40.0, 15.0
    t = np.arange(0.0, 2 * math.pi * R / V, TS)  # one lap
    ref = rebuild_reference(t, np.full_like(t, V), np.full_like(t, V * V / R))
    w = V / R
    np.testing.assert_allclose(ref.kappa, 1.0 / R)
    np.testing.assert_allclose(ref.psi, w * t, atol=1e-12)
    np.testing.assert_allclose(ref.s, V * t, atol=1e-9)
    np.testing.assert_allclose(ref.x, R * np.sin(w * t), atol=2e-4)
    np.testing.assert_allclose(ref.y, R * (1 - np.cos(w * t)), atol=2e-4)
    np.testing.assert_allclose(ref.dpsi, w)
    np.testing.assert_allclose(ref.dv, 0.0, atol=1e-9)


def test_recovers_a_circle_from_an_offset_start_and_right_turn():
    R, V = 60.0, 20.0
    x0, y0, psi0 = 100.0, -20.0, 0.7
    t = np.arange(0.0, 10.0, TS)
    ref = rebuild_reference(t, np.full_like(t, V), np.full_like(t, -V * V / R), x0=x0, y0=y0,
                            psi0=psi0)
    # centre to the right of the start
    cx, cy = x0 + R * math.sin(psi0), y0 - R * math.cos(psi0)
    np.testing.assert_allclose(np.hypot(ref.x - cx, ref.y - cy), R, atol=2e-4)
    np.testing.assert_allclose(ref.psi, psi0 - V / R * t, atol=1e-12)


def test_recovers_a_clothoid_at_varying_speed():
    # kappa = c s while accelerating: V = V0 + a t, a_y = V^2 c s
    c, V0, a = 1.0 / 2000.0, 10.0, 1.5
    t = np.arange(0.0, 8.0, TS)
    V = V0 + a * t
    s = V0 * t + 0.5 * a * t * t
    ref = rebuild_reference(t, V, V * V * c * s)
    np.testing.assert_allclose(ref.s, s, atol=1e-9)
    np.testing.assert_allclose(ref.kappa, c * s, atol=1e-12)
    np.testing.assert_allclose(ref.psi, 0.5 * c * s * s, atol=1e-5)
    A = math.sqrt(math.pi / c)
    S, C = fresnel(s / A)
    np.testing.assert_allclose(ref.x, A * C, atol=1e-3)
    np.testing.assert_allclose(ref.y, A * S, atol=1e-3)
    np.testing.assert_allclose(ref.dv, a, atol=1e-9)


def test_derivatives_for_the_controllers():
    t = np.arange(0.0, 6.0, TS)
    vx = 20.0 + np.sin(0.8 * t)
    vy = 0.3 * np.sin(1.2 * t)
    r = 0.2 * np.cos(0.5 * t)
    ref = rebuild_reference(t, vx, np.zeros_like(t), vy=vy, r=r)
    inner = slice(20, -20)
    np.testing.assert_allclose(ref.dv[inner], 0.8 * np.cos(0.8 * t[inner]), atol=1e-6)
    np.testing.assert_allclose(ref.dvy[inner], 0.36 * np.cos(1.2 * t[inner]), atol=1e-6)
    np.testing.assert_allclose(ref.ddvy[inner], -0.432 * np.sin(1.2 * t[inner]), atol=1e-4)
    np.testing.assert_allclose(ref.dr[inner], -0.1 * np.sin(0.5 * t[inner]), atol=1e-6)
    np.testing.assert_allclose(ref.ddr[inner], -0.05 * np.cos(0.5 * t[inner]), atol=1e-4)
    # central differences when the Savitzky-Golay window is off
    ref2 = rebuild_reference(t, vx, np.zeros_like(t), deriv_window=0)
    np.testing.assert_allclose(ref2.dv[inner], 0.8 * np.cos(0.8 * t[inner]), atol=1e-4)


def test_at_interpolates_and_flags_the_ends():
    t = np.arange(0.0, 1.0, TS)
    ref = rebuild_reference(t, 10.0 + t, np.zeros_like(t))
    v = ref.at(0.5025)
    assert v["v"] == pytest.approx(10.5025) and v["valid"]
    end = ref.at(5.0)
    assert not end["valid"] and end["v"] == pytest.approx(10.0 + t[-1])
    msg = Reference(**ref.at(0.25))
    assert msg.v == pytest.approx(10.25) and msg.valid


def test_the_message_at_a_time_is_the_values_at_that_time_bit_for_bit():
    """The component's tick builds the Reference straight from the interpolated row: the same
    bytes as Reference(**at(t)), before, at and after the knots and outside the recording."""
    t = np.arange(0.0, 1.0, TS)
    ref = rebuild_reference(t, 10.0 + t * t, 0.3 * np.sin(t))
    for when in (-1.0, 0.0, TS, 0.5025, 0.25 + TS / 3, t[-1], t[-1] + 1e-9, 5.0):
        msg = ref.message_at(when)
        assert msg.to_bytes() == Reference(**ref.at(when)).to_bytes()
        assert msg.valid == (0.0 <= when <= t[-1])


def test_bad_inputs():
    with pytest.raises(ValueError):
        rebuild_reference([0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        rebuild_reference([0.0], [1.0], [0.0])
    # standstill: no curvature from a_y / V^2
    t = np.arange(0.0, 1.0, TS)
    ref = rebuild_reference(t, np.zeros_like(t), np.ones_like(t))
    assert np.all(ref.kappa == 0.0) and np.all(ref.x == 0.0)


# ----------------------------------------------------------------------------- the component

def _write_drive(path, topic="vehicle/state", R=50.0, V=20.0, T=3.0):
    """An MCAP log of a steady circle drive, as the recorder writes it (ros2msg schema, CDR)."""
    from mcap.writer import Writer

    from components.msgs import VehicleState

    w = V / R
    x0, y0, yaw0 = 10.0, 5.0, 0.4
    with open(path, "wb") as f:
        wr = Writer(f)
        wr.start(profile="ros2", library="test")
        sid = wr.register_schema(name=VehicleState.schema_name, encoding="ros2msg",
                                 data=VehicleState.schema_text.encode())
        cid = wr.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        for k in range(int(round(T / TS)) + 1):
            t = k * TS
            psi = yaw0 + w * t
            x = x0 + R * (math.sin(psi) - math.sin(yaw0))
            y = y0 - R * (math.cos(psi) - math.cos(yaw0))
            m = VehicleState(x=x, y=y, yaw=psi, vx=V, ay=V * V / R, yaw_rate=w, speed=V,
                             course=psi, torque=123.0, steer=0.01)
            wr.add_message(cid, log_time=k * 5_000_000, data=m.to_bytes(),
                           publish_time=k * 5_000_000, sequence=k)
        wr.finish()
    return x0, y0, yaw0, w


def test_recorded_reference_component(tmp_path):
    from dataflow.testing import Harness

    from components.reference.recorded import RecordedReference

    log = tmp_path / "drive.mcap"
    R, V = 50.0, 20.0
    x0, y0, yaw0, w = _write_drive(log, R=R, V=V)
    # a relative source resolves against the graph file's folder (base_dir)
    h = Harness(RecordedReference, params={"source": "drive.mcap"}, base_dir=tmp_path)
    outs = [h.step()["target"] for _ in range(400)]
    for k in (0, 100, 399):
        o, t = outs[k], k * TS
        psi = yaw0 + w * t
        assert o.valid
        assert o.psi == pytest.approx(psi, abs=1e-9)
        assert o.x == pytest.approx(x0 + R * (math.sin(psi) - math.sin(yaw0)), abs=1e-4)
        assert o.y == pytest.approx(y0 - R * (math.cos(psi) - math.cos(yaw0)), abs=1e-4)
        assert o.v == V and o.kappa == pytest.approx(1 / R) and o.dpsi == pytest.approx(w)
        assert o.x_rec == pytest.approx(o.x, abs=1e-4) and o.torque_rec == 123.0
        assert o.r == pytest.approx(w) and o.dr == pytest.approx(0.0, abs=1e-9)
    # time offset, and beyond the end of the recording
    h = Harness(RecordedReference, params={"source": str(log), "time_offset": -2.9})
    h.step()
    assert h.step()["target"].valid
    for _ in range(30):
        last = h.step()["target"]
    assert not last.valid and last.s == pytest.approx(V * 3.0)


def test_recorded_reference_errors(tmp_path):
    from dataflow.testing import Harness

    from components.reference.recorded import RecordedReference

    from dataflow import ParamError
    with pytest.raises(ParamError, match=f"^no such file: {tmp_path / 'none.mcap'}$"):   # an InputFile: checked when built
        Harness(RecordedReference, params={"source": str(tmp_path / "none.mcap")})
    log = tmp_path / "drive.mcap"
    _write_drive(log, topic="observer/state")
    with pytest.raises(Exception, match="vehicle/state"):
        Harness(RecordedReference, params={"source": str(log)})
    h = Harness(RecordedReference, params={"source": str(log), "topic": "observer/state",
                                           "origin": "zero"})
    o = h.step()["target"]
    assert o.x == 0.0 and o.y == 0.0 and o.psi == 0.0
    with pytest.raises(ParamError):
        Harness(RecordedReference, params={"source": str(log), "origin": "nowhere"})
    with pytest.raises(ParamError):
        Harness(RecordedReference, params={})


def test_speed_feed_forward_preview():
    # V_x = 20 + sin(t): dv = cos(t); dv_lead is dv read `lead` seconds ahead, held at the end
    t = np.arange(0.0, 10.0, 0.005)
    vx = 20.0 + np.sin(t)
    tr0 = rebuild_reference(t, vx, np.zeros_like(t))
    np.testing.assert_array_equal(tr0.dv_lead, tr0.dv)  # no lead: the same signal
    tr = rebuild_reference(t, vx, np.zeros_like(t), lead=0.01)
    inner = slice(10, -10)
    np.testing.assert_allclose(tr.dv_lead[inner], np.cos(t + 0.01)[inner], atol=1e-6)
    np.testing.assert_allclose(tr.dv[inner], np.cos(t)[inner], atol=1e-6)
    assert tr.dv_lead[-1] == tr.dv[-1]
    assert tr.at(5.0)["dv_lead"] == pytest.approx(math.cos(5.01), abs=1e-6)
