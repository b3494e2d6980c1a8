# The "actual drive" the SIL reference is rebuilt from (the paper records a real car): a reference
# driver (pure pursuit + speed PI) drives the nominal plant once around the test track at mu = 1.
# Regenerate the shipped recordings with
#   dataflow run graphs/record_drive.yaml --single-process --record data/reference_drive.mcap
#   dataflow run graphs/record_drive.yaml --single-process --record data/reference_drive_hard.mcap \
#       --set driver.variant=hard --set vehicle.vx0=30.0 --set clock.duration=50s
# normal: profile 0.45 g, recorded peak 0.51 g, lap 60.3 s; hard: profile 0.8 g, peak 0.84 g, lap 48.5 s.
# vx0 is the profile's speed at the start line (components.reference.track.test_track(variant).v[0]).
name: reference-drive
clock: {period: 5ms, duration: 62s, mode: sim}
record: {topics: [vehicle/state, driver/command]}
components:
  driver:
    type: components.reference.driver:ReferenceDriver
    params: {variant: normal}
    inputs: {state: vehicle/state}
    process: sim
  vehicle:
    type: components.plant.vehicle:Vehicle10DoF
    params: {mu: 1.0, substeps: 5, vx0: 23.422026814797103}   # the track's start: origin, heading 0, profile speed
    inputs:
      command: {from: driver/command, delay: 1}
    process: sim
