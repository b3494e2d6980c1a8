# The "actual drive" the SIL reference is rebuilt from (the paper records a real car): a reference
# driver (pure pursuit + speed PI) drives the nominal plant once around the test track at mu = 1.
# Regenerate the shipped recording with
#   dataflow run graphs/record_drive.yaml --single-process --record data/reference_drive.mcap
# (and graphs/record_drive.yaml --set driver.variant=hard --record data/reference_drive_hard.mcap).
name: reference-drive
clock: {period: 5ms, duration: 54s, mode: sim}
record: {topics: [vehicle/state, driver/command]}
components:
  driver:
    type: components.driver:ReferenceDriver
    params: {variant: normal}
    inputs: {state: vehicle/state}
    process: sim
  vehicle:
    type: components.vehicle:Vehicle10DoF
    params: {mu: 1.0, substeps: 5, vx0: 26.38940454921746}   # the track's start: origin, heading 0, profile speed
    inputs:
      command: {from: driver/command, delay: 1}
    process: sim
