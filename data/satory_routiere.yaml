# A Satory-like "routiere" track: the paper's second simulation level drives pro-SiVIC's model of
# the Satory (Versailles) road circuit, 3.4 km of national-road bends with very strong curvatures.
# Not the real circuit's geometry (not published): a closed road of the same length and character,
# 12 corners of radius 22-300 m (four below 30 m), clothoid entries and exits, straights of 84-467 m.
# Read by components.reference.track.load_track; the two closing straights (after the 22 m and 80 m corners)
# were solved so that the circuit closes in position to below a millimetre (tests/components/reference/test_satory.py).
# Angles in degrees (+ left), lengths and radii in metres.
name: satory-routiere
closed: true
start: {x: 0.0, y: 0.0, heading: 0.0}
segments:
  - {straight: 120}
  - {corner: {radius: 200, angle: 30, clothoid: 40}}
  - {straight: 156}
  - {corner: {radius: 25, angle: 100, clothoid: 15}}
  - {straight: 90}
  - {corner: {radius: 60, angle: -70, clothoid: 25}}
  - {straight: 108}
  - {corner: {radius: 120, angle: 60, clothoid: 35}}
  - {straight: 132}
  - {corner: {radius: 30, angle: 60, clothoid: 15}}
  - {straight: 84}
  - {corner: {radius: 45, angle: -80, clothoid: 20}}
  - {straight: 120}
  - {corner: {radius: 300, angle: 40, clothoid: 50}}
  - {straight: 180}
  - {corner: {radius: 22, angle: 90, clothoid: 12}}
  - {straight: 296.366}
  - {corner: {radius: 80, angle: 70, clothoid: 30}}
  - {straight: 466.623}
  - {corner: {radius: 35, angle: -60, clothoid: 15}}
  - {straight: 90}
  - {corner: {radius: 150, angle: 50, clothoid: 40}}
  - {straight: 144}
  - {corner: {radius: 28, angle: 70, clothoid: 15}}
  - {straight: 120}
# The reference driver's speed profile on a dry road (mu = 1): friction ellipse at 0.5 g laterally,
# 2 m/s^2 accelerating, 4 m/s^2 braking, 90 km/h national-road limit; ~162 s a lap.
profile: {ay_max: 4.905, ax_accel: 2.0, ax_brake: 4.0, v_max: 25.0, v_min: 5.0}
# Road-side beacons (pro-SiVIC's speed-limit beacons): a beacon at arc length s, `side` metres left
# of the centre line, broadcasts to a vehicle within `range` metres "limit km/h from zone[0] to
# zone[1]" (arc lengths along the track).
beacons:
  - {name: school, s: 280.0, side: 5.0, range: 100.0, zone: [300.0, 400.0], limit: 30.0}
  - {name: works, s: 1900.0, side: 5.0, range: 100.0, zone: [1950.0, 2120.0], limit: 60.0}
  - {name: village, s: 2330.0, side: 5.0, range: 120.0, zone: [2400.0, 2700.0], limit: 50.0}
