# The "actual drive" of the paper's second level: the reference driver (pure pursuit + speed PI on
# the track's profile, obeying the road-side beacons' limits) drives one lap of the Satory-like
# road circuit (data/satory_routiere.yaml, 3.4 km, radii down to 22 m) at mu = 1, with the second
# level's car (the CommonRoad multi-body model; it steers almost neutrally, hence the driver's
# small understeer gradient).
# Regenerate the shipped recording with
#   dataflow run graphs/record_drive_satory.yaml --single-process --record data/satory_drive.mcap
name: reference-drive-satory
clock: {period: 5ms, duration: 190s, mode: sim}
record: {topics: [vehicle/state, driver/command]}
components:
  driver:
    type: components.reference.driver:ReferenceDriver
    params: {track: ../data/satory_routiere.yaml, understeer_gradient: 0.0001}
    inputs: {state: vehicle/state}
    process: sim
  vehicle:
    type: components.plant.multibody:VehicleMB
    params: {mu: 1.0, vx0: 25.0}   # the track's start: origin, heading 0, profile speed
    inputs:
      command: {from: driver/command, delay: 1}
    process: sim
