"""Test track: segment geometry in closed form, circuit closure, friction-ellipse speed profile."""

import math

import numpy as np
import pytest
from scipy.special import fresnel

from components.reference.track import (
    G,
    VARIANTS,
    Track,
    arc,
    clothoid,
    corner,
    speed_profile,
    straight,
    test_track as make_track,
)


def test_arc_heading_change_and_radius():
    R, L = 40.0, 100.0
    tr = Track([arc(L, R)], ds=0.5, closed=False)
    assert tr.psi[-1] - tr.psi[0] == pytest.approx(L / R, rel=1e-12)
    # every point at distance R from the centre (0, R) (start at the origin heading +x)
    np.testing.assert_allclose(np.hypot(tr.x, tr.y - R), R, atol=1e-9)
    # right turn
    tr = Track([arc(L, -R)], ds=0.5, closed=False)
    assert tr.psi[-1] == pytest.approx(-L / R)


def test_clothoid_curvature_linear_and_fresnel_position():
    L, k1 = 60.0, 1.0 / 50.0
    tr = Track([clothoid(L, 0.0, k1)], ds=0.1, closed=False)
    s = tr.s
    np.testing.assert_allclose(tr.kappa, k1 * s / L, atol=1e-12)
    assert np.allclose(np.diff(tr.kappa, 2), 0.0, atol=1e-12)  # linear in s
    np.testing.assert_allclose(tr.psi, k1 * s**2 / (2 * L), atol=1e-12)
    # x + i y = int exp(i c s^2 / 2), c = k1 / L: Fresnel integrals
    c = k1 / L
    a = math.sqrt(math.pi / c)
    S, C = fresnel(s / a)
    np.testing.assert_allclose(tr.x, a * C, atol=1e-9)
    np.testing.assert_allclose(tr.y, a * S, atol=1e-9)


def test_corner_turns_by_its_angle_with_continuous_curvature():
    segs = [straight(10.0)] + corner(60.0, -75.0, 20.0) + [straight(10.0)]
    tr = Track(segs, ds=0.05, closed=False)
    assert tr.psi[-1] == pytest.approx(math.radians(-75.0), abs=1e-12)
    assert np.max(np.abs(np.diff(tr.kappa))) < 1.2 * tr.ds / 20.0 / 60.0  # no curvature jumps
    with pytest.raises(ValueError):
        corner(40.0, 10.0, 30.0)  # clothoids longer than the corner


def test_test_track_is_a_closed_circuit_of_the_asked_size():
    tr = make_track()
    assert 1200.0 < tr.length < 1400.0
    assert tr.closure_error < 1e-4
    assert tr.psi[-1] - tr.psi[0] == pytest.approx(2 * math.pi, abs=1e-12)
    radii = 1.0 / np.abs(tr.kappa[np.abs(tr.kappa) > 1e-9])
    assert radii.min() == pytest.approx(40.0) and radii.max() > 1e3  # clothoids reach straights
    arcs = [abs(1 / s.k0) for s in tr.segments if s.kind == "arc"]
    assert min(arcs) == pytest.approx(40.0) and max(arcs) == pytest.approx(150.0)
    # functions of arc length wrap around the lap
    assert tr.X(tr.length + 5.0) == pytest.approx(tr.X(5.0))
    assert tr.psi_at(tr.length + 5.0) == pytest.approx(tr.psi_at(5.0) + 2 * math.pi)
    # the circuit does not cross itself: points more than 60 m apart along it stay > 20 m apart
    x, y, s = tr.x[::50], tr.y[::50], tr.s[::50]
    d = np.hypot(x[:, None] - x[None], y[:, None] - y[None])
    sep = np.abs(s[:, None] - s[None])
    sep = np.minimum(sep, tr.length - sep)
    assert d[sep > 60.0].min() > 20.0


@pytest.mark.parametrize("variant,g_peak,v_low", [("normal", 0.45, 13.2), ("hard", 0.8, 15.0)])
def test_speed_profile_peak_lateral_acceleration_and_ellipse(variant, g_peak, v_low):
    tr = make_track(variant)
    v = tr.v
    ay = v**2 * np.abs(tr.kappa)
    assert ay.max() / G == pytest.approx(g_peak, rel=1e-6)
    assert v.min() >= v_low - 1e-9 and v.max() <= 30.0 + 1e-9
    assert v.max() == pytest.approx(30.0)
    assert v[0] == pytest.approx(v[-1], abs=1e-9)  # periodic over the lap
    # friction ellipse (ax / ax_lim)^2 + (ay / ay_max)^2 <= 1 (up to the grid discretisation)
    lim = VARIANTS[variant]
    ax = 0.5 * np.diff(v**2) / tr.ds
    aym = 0.5 * (ay[:-1] + ay[1:])
    ax_lim = np.where(ax > 0, lim["ax_accel"], lim["ax_brake"])
    use = (ax / ax_lim) ** 2 + (aym / lim["ay_max"]) ** 2
    assert use.max() < 1.02
    # the profile uses the grip: somewhere both accelerating and braking reach their limits
    assert ax.max() == pytest.approx(lim["ax_accel"], rel=0.02)
    assert ax.min() == pytest.approx(-lim["ax_brake"], rel=0.02)
    assert 40.0 < tr.lap_time() < 70.0


def test_speed_profile_on_an_open_track_brakes_before_the_corner():
    tr = Track([straight(200.0), arc(50.0, 40.0), straight(200.0)], ds=0.5, closed=False)
    v = speed_profile(tr, ay_max=0.6 * G, ax_accel=2.0, ax_brake=4.0, v_max=30.0)
    v_arc = math.sqrt(0.6 * G * 40.0)
    i_arc = np.searchsorted(tr.s, 210.0)
    assert v[i_arc] == pytest.approx(v_arc)
    # braking at 4 m/s^2 from 30 m/s to v_arc needs (900 - v_arc^2) / 8 m before the corner
    d_brake = (30.0**2 - v_arc**2) / (2 * 4.0)
    i0 = np.searchsorted(tr.s, 200.0 - d_brake - 2.0)
    assert v[i0] == pytest.approx(30.0)


def test_nearest_point():
    tr = make_track()
    s0 = 400.0
    x, y = float(tr.X(s0)), float(tr.Y(s0))
    psi = float(tr.psi_at(s0))
    # 1.5 m to the side of the track
    x += -1.5 * math.sin(psi)
    y += 1.5 * math.cos(psi)
    assert tr.nearest(x, y) == pytest.approx(s0, abs=tr.ds)
    assert tr.nearest(x, y, s_guess=s0 + 10.0) == pytest.approx(s0, abs=tr.ds)
    # with a guess on the second lap, the lap count is kept
    assert tr.nearest(x, y, s_guess=tr.length + s0 + 3.0) == pytest.approx(tr.length + s0, abs=tr.ds)
