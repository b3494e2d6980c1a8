"""A test track defined by curvature segments, and its friction-ellipse speed profile (pure math).

The paper's reference is a recorded drive of a real car on a race track; without that data the
project drives the nominal plant around this track (``components/driver.py``), records the drive
and rebuilds the reference from the recording as the paper does (``components/reference.py``).

Geometry: a closed circuit of straights, clothoids (curvature linear in arc length) and arcs,
about 1.3 km, radii 40-150 m, curvature continuous (every corner is clothoid - arc - clothoid).
Heading is exact (piecewise quadratic in s); X, Y are integrated with Simpson's rule per grid step
(error O(ds^5) per step), so the circuit closes to better than a millimetre.

Speed profile: v_lim = min(v_max, sqrt(ay_max / |kappa|)), then a forward pass (acceleration
limited by ax_accel sqrt(1 - (ay / ay_max)^2)) and a backward pass (braking limited by
ax_brake sqrt(1 - (ay / ay_max)^2)): the friction ellipse (ax / ax_lim)^2 + (ay / ay_max)^2 <= 1.
On a closed track the passes run over three laps and the middle one is kept (periodic profile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G = 9.81  # [m/s^2]

__all__ = ["Segment", "straight", "arc", "clothoid", "corner", "Track", "speed_profile",
           "test_track", "G", "Beacon", "load_track", "zone_limits"]


@dataclass(frozen=True)
class Segment:
    """Curvature linear in arc length over the segment: kappa(s) = k0 + (k1 - k0) s / length."""

    kind: str  # "straight" | "clothoid" | "arc"
    length: float  # [m]
    k0: float = 0.0  # [1/m] curvature at the start (positive: turning left)
    k1: float = 0.0  # [1/m] curvature at the end

    def __post_init__(self):
        if self.length <= 0.0:
            raise ValueError(f"segment length must be positive, got {self.length}")

    @property
    def heading_change(self) -> float:
        """[rad] int kappa ds = (k0 + k1) L / 2."""
        return 0.5 * (self.k0 + self.k1) * self.length


def straight(length: float) -> Segment:
    return Segment("straight", length, 0.0, 0.0)


def arc(length: float, radius: float) -> Segment:
    """Arc of signed radius (positive: left turn)."""
    return Segment("arc", length, 1.0 / radius, 1.0 / radius)


def clothoid(length: float, k0: float, k1: float) -> Segment:
    return Segment("clothoid", length, k0, k1)


def corner(radius: float, angle_deg: float, clothoid_length: float) -> list[Segment]:
    """Clothoid in, arc, clothoid out turning by angle_deg (sign: left positive) at |radius|.

    The clothoids each turn by L_c / (2 R), so the arc length is |angle| R - L_c.
    """
    theta = math.radians(abs(angle_deg))
    r = abs(radius)
    la = theta * r - clothoid_length
    if la <= 0.0:
        raise ValueError("clothoids longer than the corner")
    k = math.copysign(1.0 / r, angle_deg)
    return [clothoid(clothoid_length, 0.0, k), Segment("arc", la, k, k),
            clothoid(clothoid_length, k, 0.0)]


def _heading_in_segment(seg: Segment, u: np.ndarray) -> np.ndarray:
    """Heading change from the segment start at local arc length u."""
    return seg.k0 * u + 0.5 * (seg.k1 - seg.k0) * u * u / seg.length


@dataclass
class Track:
    """Geometry sampled every ``ds`` metres; ``closed`` tracks wrap the arc length.

    Attributes (arrays on the grid): s, x, y, psi (heading), kappa; plus v (speed profile) when a
    profile was computed.  Functions of arc length: :meth:`X`, :meth:`Y`, :meth:`psi_at`,
    :meth:`v_at`.
    """

    segments: list[Segment]
    ds: float = 0.1
    x0: float = 0.0
    y0: float = 0.0
    psi0: float = 0.0
    closed: bool = True
    v: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        lengths = np.array([s.length for s in self.segments])
        self.seg_start = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length = float(self.seg_start[-1])
        n = max(2, int(math.ceil(self.length / self.ds)))
        self.s = np.linspace(0.0, self.length, n + 1)
        self.ds = self.length / n
        self.psi = self._psi_exact(self.s)
        self.kappa = self._kappa_exact(self.s)
        # Simpson per step with the exact heading at both ends and the midpoint
        mid = self._psi_exact(0.5 * (self.s[:-1] + self.s[1:]))
        h = self.ds / 6.0
        dx = h * (np.cos(self.psi[:-1]) + 4.0 * np.cos(mid) + np.cos(self.psi[1:]))
        dy = h * (np.sin(self.psi[:-1]) + 4.0 * np.sin(mid) + np.sin(self.psi[1:]))
        self.x = self.x0 + np.concatenate([[0.0], np.cumsum(dx)])
        self.y = self.y0 + np.concatenate([[0.0], np.cumsum(dy)])

    # ----- exact heading and curvature
    def _locate(self, s: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.seg_start, s, side="right") - 1
        return np.clip(idx, 0, len(self.segments) - 1)

    def _psi_exact(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        start_psi = self.psi0 + np.concatenate(
            [[0.0], np.cumsum([seg.heading_change for seg in self.segments])])
        idx = self._locate(s)
        out = np.empty_like(s)
        for i, seg in enumerate(self.segments):
            m = idx == i
            if np.any(m):
                out[m] = start_psi[i] + _heading_in_segment(seg, s[m] - self.seg_start[i])
        return out

    def _kappa_exact(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        idx = self._locate(s)
        k0 = np.array([seg.k0 for seg in self.segments])[idx]
        k1 = np.array([seg.k1 for seg in self.segments])[idx]
        ln = np.array([seg.length for seg in self.segments])[idx]
        u = s - self.seg_start[idx]
        return k0 + (k1 - k0) * u / ln

    # ----- functions of arc length
    def _wrap(self, s):
        s = np.asarray(s, dtype=float)
        return np.mod(s, self.length) if self.closed else np.clip(s, 0.0, self.length)

    def X(self, s):
        return np.interp(self._wrap(s), self.s, self.x)

    def Y(self, s):
        return np.interp(self._wrap(s), self.s, self.y)

    def psi_at(self, s):
        """Heading [rad], continuous over laps on a closed track (adds 2 pi k per lap)."""
        s = np.asarray(s, dtype=float)
        laps = np.floor(s / self.length) if self.closed else 0.0
        total = self.psi[-1] - self.psi[0]
        return self._psi_exact(self._wrap(s)) + laps * total

    def v_at(self, s):
        if self.v is None:
            raise ValueError("no speed profile: call speed_profile(track, ...) first")
        return np.interp(self._wrap(s), self.s, self.v)

    def dv_ds_at(self, s):
        """dv/ds of the profile [1/s] (finite differences on the grid)."""
        if self.v is None:
            raise ValueError("no speed profile")
        cached = self.__dict__.get("_dv_ds")
        if cached is None or cached[0] is not self.v:   # once per speed profile
            cached = self.__dict__["_dv_ds"] = (self.v, np.gradient(self.v, self.s))
        return np.interp(self._wrap(s), self.s, cached[1])

    @property
    def closure_error(self) -> float:
        """[m] distance between the end and the start of the curve."""
        return float(math.hypot(self.x[-1] - self.x[0], self.y[-1] - self.y[0]))

    def lap_time(self) -> float:
        """[s] int ds / v over one lap."""
        v = self.v
        return float(np.sum(self.ds * 2.0 / (v[:-1] + v[1:])))

    def nearest(self, x: float, y: float, s_guess: float | None = None, window: float = 30.0) -> float:
        """Arc length of the grid point nearest to (x, y); searched in +-window around s_guess."""
        if s_guess is None:
            i = int(np.argmin((self.x - x) ** 2 + (self.y - y) ** 2))
            return float(self.s[i])
        n = len(self.s) - 1
        i0 = int(round(self._wrap(s_guess) / self.ds))
        w = int(math.ceil(window / self.ds))
        idx = np.arange(i0 - w, i0 + w + 1)
        idx_w = np.mod(idx, n) if self.closed else np.clip(idx, 0, n)
        d = (self.x[idx_w] - x) ** 2 + (self.y[idx_w] - y) ** 2
        j = int(np.argmin(d))
        # keep the lap count of s_guess
        return float(s_guess + (idx[j] - i0) * self.ds + (i0 * self.ds - self._wrap(s_guess)))


def zone_limits(s: np.ndarray, zones) -> np.ndarray:
    """Speed cap [m/s] on the arc lengths ``s`` from ``zones`` = [(s_start, s_end, v), ...]."""
    cap = np.full(np.shape(s), np.inf)
    for a, b, v in zones:
        cap[(s >= a) & (s <= b)] = np.minimum(cap[(s >= a) & (s <= b)], v)
    return cap


def speed_profile(track: Track, ay_max: float, ax_accel: float, ax_brake: float,
                  v_max: float, v_min: float = 0.0, zones=()) -> np.ndarray:
    """Friction-ellipse speed profile [m/s] on the track grid (stored in ``track.v``, returned).

    ay_max: lateral limit [m/s^2]; ax_accel / ax_brake: longitudinal limits [m/s^2] (positive);
    zones: speed-limit zones [(s_start, s_end, v [m/s]), ...] (the road-side beacons' limits).
    """
    kappa = np.abs(track.kappa)
    with np.errstate(divide="ignore"):
        v_lim = np.minimum(v_max, np.sqrt(ay_max / np.maximum(kappa, 1e-12)))
    v_lim = np.maximum(v_lim, v_min)
    v_lim = np.minimum(v_lim, zone_limits(track.s, zones))
    laps = 3 if track.closed else 1
    n = len(v_lim) - 1
    vl = np.concatenate([v_lim[:-1]] * laps + [v_lim[-1:]]) if track.closed else v_lim.copy()
    kk = np.concatenate([kappa[:-1]] * laps + [kappa[-1:]]) if track.closed else kappa
    ds = track.ds
    v = vl.copy()

    def avail(vi, ki, a_lim):
        r = vi * vi * ki / ay_max
        return a_lim * math.sqrt(max(0.0, 1.0 - r * r))

    for i in range(len(v) - 1):  # forward: acceleration
        cap = math.sqrt(v[i] ** 2 + 2.0 * avail(v[i], kk[i], ax_accel) * ds)
        if v[i + 1] > cap:
            v[i + 1] = cap
    for i in range(len(v) - 2, -1, -1):  # backward: braking
        cap = math.sqrt(v[i + 1] ** 2 + 2.0 * avail(v[i + 1], kk[i + 1], ax_brake) * ds)
        if v[i] > cap:
            v[i] = cap
    if track.closed:
        v = v[n:2 * n + 1].copy()
    track.v = v
    return v


# ----------------------------------------------------------------------------- the test track

#: (radius [m], turn [deg], clothoid length [m]) of the five corners; signs: left positive.
CORNERS = [
    (150.0, 90.0, 40.0),
    (60.0, 120.0, 30.0),
    (40.0, -60.0, 25.0),
    (80.0, 120.0, 30.0),
    (100.0, 90.0, 35.0),
]


def _layout(a: float, b: float, c: float) -> list[Segment]:
    """Straights a (start), b and c are solved for closure; the others are fixed."""
    fixed = [90.0, None, 50.0, None]
    segs = [straight(a)]
    for i, (r, ang, lc) in enumerate(CORNERS):
        segs += corner(r, ang, lc)
        if i == 0:
            segs.append(straight(fixed[0]))
        elif i == 1:
            segs.append(straight(b))
        elif i == 2:
            segs.append(straight(fixed[2]))
        elif i == 3:
            segs.append(straight(c))
    return segs


def _solve_closure() -> list[Segment]:
    """Straight lengths b and c close the circuit in position (heading closes by construction:
    the corners turn by 360 degrees in total); a is set for a ~1.3 km lap."""
    from scipy.optimize import fsolve

    a = 90.0

    def resid(bc):
        tr = Track(_layout(a, abs(bc[0]) + 1.0, abs(bc[1]) + 1.0), ds=1.0)
        return [tr.x[-1] - tr.x[0], tr.y[-1] - tr.y[0]]

    sol = fsolve(resid, [100.0, 100.0], xtol=1e-13)
    return _layout(a, abs(sol[0]) + 1.0, abs(sol[1]) + 1.0)


_SEGMENTS: list[Segment] | None = None

#: Profiles: lateral limit, acceleration and braking limits [m/s^2], speed limits [m/s].
#: "normal" asks for 0.45 g (the reference driver's drive of it peaks at 0.51 g: corner entries
#: overshoot the profile by ~13 %), below the plant's ~0.82 mu g at mu = 0.7 (0.57 g), so that the
#: paper's wet-road runs are feasible; the paper's drive is "near 0.6 g" in spirit, lowered so that
#: mu = 0.7 keeps a margin.  Speeds 13.3-30 m/s (0.45 g at the 40 m radius is 13.3 m/s).
#: "hard" asks for 0.8 g (recorded peak 0.84 g, at the plant's grip limit at mu = 1): the second case.
VARIANTS = {
    "normal": dict(ay_max=0.45 * G, ax_accel=2.0, ax_brake=4.0, v_max=30.0, v_min=12.0),
    "hard": dict(ay_max=0.8 * G, ax_accel=2.5, ax_brake=6.0, v_max=30.0, v_min=15.0),
}


def test_track(variant: str = "normal", ds: float = 0.1) -> Track:
    """The closed test track with its speed profile ("normal": 0.45 g profile, "hard": 0.8 g)."""
    global _SEGMENTS
    if variant not in VARIANTS:
        raise ValueError(f"unknown track variant {variant!r} (known: {', '.join(VARIANTS)})")
    if _SEGMENTS is None:
        _SEGMENTS = _solve_closure()
    tr = Track(list(_SEGMENTS), ds=ds)
    speed_profile(tr, **VARIANTS[variant])
    return tr


test_track.__test__ = False  # not a pytest test


# ----------------------------------------------------------------------------- tracks from files

@dataclass(frozen=True)
class Beacon:
    """A road-side speed-limit beacon (pro-SiVIC): at arc length ``s``, ``side`` metres left of the
    centre line, heard within ``range`` metres; announces ``limit`` [m/s] over ``zone``."""

    name: str
    s: float          # [m]
    x: float          # [m] its position
    y: float          # [m]
    range: float      # [m]
    start: float      # [m] the zone it announces, arc lengths
    end: float        # [m]
    limit: float      # [m/s]


_TRACK_KEYS = {"name", "closed", "start", "segments", "profile", "beacons"}
_PROFILE_KEYS = {"ay_max", "ax_accel", "ax_brake", "v_max", "v_min"}
_BEACON_KEYS = {"name", "s", "side", "range", "zone", "limit"}


def load_track(path, ds: float = 0.1) -> Track:
    """A track from a YAML file (``data/satory_routiere.yaml`` shows the format).

    The returned :class:`Track` also has ``name``, ``beacons`` (a list of :class:`Beacon`),
    ``profile`` (the reference driver's limits, a dict for :func:`speed_profile`) and its speed
    profile computed with the beacons' zones.  A bad file raises ValueError naming the file and key.
    """
    import pathlib

    import yaml

    p = pathlib.Path(path)

    def bad(key: str, msg: str) -> ValueError:
        return ValueError(f"{p}: {key}: {msg}")

    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ValueError(f"{p}: cannot read track: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{p}: invalid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: a track file is a mapping with name, segments, profile")
    for k in data:
        if k not in _TRACK_KEYS:
            raise bad(k, f"unknown key (known: {', '.join(sorted(_TRACK_KEYS))})")

    def num(v, key, positive=False):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad(key, f"expected a number, got {v!r}")
        if positive and v <= 0:
            raise bad(key, f"must be positive, got {v!r}")
        return float(v)

    segs: list[Segment] = []
    raw = data.get("segments")
    if not isinstance(raw, list) or not raw:
        raise bad("segments", "expected a list of {straight: L}, {corner: {radius, angle, clothoid}}, "
                  "{arc: {radius, length}} or {clothoid: {length, k0, k1}}")
    for i, item in enumerate(raw):
        key = f"segments[{i}]"
        if not isinstance(item, dict) or len(item) != 1:
            raise bad(key, "expected one of straight, corner, arc, clothoid")
        kind, v = next(iter(item.items()))
        try:
            if kind == "straight":
                segs.append(straight(num(v, key + ".straight", positive=True)))
            elif kind == "corner":
                segs += corner(num(v["radius"], key + ".radius", True), num(v["angle"], key + ".angle"),
                               num(v["clothoid"], key + ".clothoid", True))
            elif kind == "arc":
                segs.append(arc(num(v["length"], key + ".length", True), num(v["radius"], key + ".radius")))
            elif kind == "clothoid":
                segs.append(clothoid(num(v["length"], key + ".length", True), num(v["k0"], key + ".k0"),
                                     num(v["k1"], key + ".k1")))
            else:
                raise bad(key, f"unknown segment {kind!r} (known: arc, clothoid, corner, straight)")
        except (KeyError, TypeError) as exc:
            raise bad(f"{key}.{kind}", f"missing or bad field {exc}") from None
        except ValueError as exc:
            if str(exc).startswith(str(p)):
                raise
            raise bad(key, str(exc)) from None
    start = data.get("start") or {}
    closed = data.get("closed", True)
    if not isinstance(closed, bool):
        raise bad("closed", f"expected true or false, got {closed!r}")
    tr = Track(segs, ds=ds, x0=num(start.get("x", 0.0), "start.x"), y0=num(start.get("y", 0.0), "start.y"),
               psi0=math.radians(num(start.get("heading", 0.0), "start.heading")), closed=closed)
    prof = data.get("profile")
    if not isinstance(prof, dict):
        raise bad("profile", "expected {ay_max, ax_accel, ax_brake, v_max, v_min}")
    for k in prof:
        if k not in _PROFILE_KEYS:
            raise bad(f"profile.{k}", f"unknown key (known: {', '.join(sorted(_PROFILE_KEYS))})")
    profile = {k: num(prof[k], f"profile.{k}", positive=k != "v_min") for k in _PROFILE_KEYS if k in prof}
    for k in ("ay_max", "ax_accel", "ax_brake", "v_max"):
        if k not in profile:
            raise bad("profile", f"missing {k}")
    beacons = []
    for i, b in enumerate(data.get("beacons") or []):
        key = f"beacons[{i}]"
        if not isinstance(b, dict):
            raise bad(key, "expected {name, s, side, range, zone: [start, end], limit}")
        for k in b:
            if k not in _BEACON_KEYS:
                raise bad(f"{key}.{k}", f"unknown key (known: {', '.join(sorted(_BEACON_KEYS))})")
        zone = b.get("zone")
        if not (isinstance(zone, list) and len(zone) == 2):
            raise bad(f"{key}.zone", f"expected [start, end] arc lengths, got {zone!r}")
        z0, z1 = num(zone[0], f"{key}.zone"), num(zone[1], f"{key}.zone")
        if not 0.0 <= z0 < z1 <= tr.length:
            raise bad(f"{key}.zone", f"expected 0 <= start < end <= {tr.length:.1f}, got {zone!r}")
        s_b = num(b.get("s"), f"{key}.s")
        side = num(b.get("side", 0.0), f"{key}.side")
        psi = float(tr.psi_at(s_b))
        beacons.append(Beacon(str(b.get("name", f"b{i}")), s_b,
                              float(tr.X(s_b)) - side * math.sin(psi), float(tr.Y(s_b)) + side * math.cos(psi),
                              num(b.get("range"), f"{key}.range", True), z0, z1,
                              num(b.get("limit"), f"{key}.limit", True) / 3.6))
    tr.name = str(data.get("name", p.stem))
    tr.beacons = beacons
    tr.profile = profile
    speed_profile(tr, **profile, zones=[(b.start, b.end, b.limit) for b in beacons])
    return tr
