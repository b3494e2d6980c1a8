# The INS-grade sensor study of docs/ins-control.md (issue 13), level 1: every condition of the
# issue's targets, with the three controllers on the filtered state (graphs/sil_ins{,_pid,_flat}.yaml:
# honest accelerometer, PathStateFilter, MFC / PID / flatness on the filtered e_y, de_y and V_x), for
# the observer's noise seeds 0..4 (the noise-free condition once): 123 runs of 48-60 simulated s,
# about 3 minutes with 2 workers on 2 cores (179 s measured):
#   dataflow campaign campaigns/ins.yaml --out logs/ins --workers 2
# OUT/tables.md holds the level-1 table of docs/ins-control.md verbatim (OUT/summary.md has it too,
# after the runner's own tables).  The numbers: components.analysis.report:log_metrics (the graphs'
# report, what `dataflow report LOG --json` prints); the table (median and worst over the seeds per
# condition and controller, MFC against the issue's targets): components.analysis.ins_study:summary,
# from the rows' tags (condition, controller) and their observer.seed.  Level 2: campaigns/ins_level2.yaml.
name: ins
description: MFC, PID and flatness on the INS state filter under the conditions of issue 13's targets, noise seeds 0..4
seeds: graph          # each run with its graph's own seed, as `dataflow run`; the noise is observer.seed's
keep_logs: none       # 8 MB a lap; a case reruns with the command OUT/summary.md gives
criteria:             # the summary's pass rates; the issue's targets are the table's
  lost: {equals: false}   # never |e_y| > 2 m nor a spin
summary: components.analysis.ins_study:summary

x-conditions:
  # the hard drive: profile 0.8 g, recorded peak 0.84 g, lap 48.5 s, start speed 30 m/s
  hard: &hard {reference.source: ../data/reference_drive_hard.mcap, vehicle.vx0: 30.0, clock.duration: 48s}
  # noise-free sensors (the filter and its tuning unchanged)
  clean: &clean {observer.noise.position: 0.0, observer.noise.angle: 0.0, observer.noise.speed: 0.0,
                 observer.noise.rate: 0.0, observer.noise.accel: 0.0}
  # sensors twice as noisy as the filter assumes
  noise2x: &noise2x {observer.noise.position: 0.02, observer.noise.angle: 0.002, observer.noise.speed: 0.02,
                     observer.noise.rate: 0.002, observer.noise.accel: 0.1}
  # dropouts: 1 % of the ticks start a 10-tick (50 ms) gap
  dropout: &dropout {observer.dropout: 0.01, observer.dropout_ticks: 10}
x-seeds: &seeds {observer.seed: [0, 1, 2, 3, 4]}   # the observer's noise draws (the graphs: 0)

cases:   # a condition per group of three, MFC first; tags: where a row goes in the table
  - {name: mu1-mfc, graph: ../graphs/sil_ins.yaml, factors: *seeds, tags: {condition: mu1, controller: mfc}}
  - {name: mu1-pid, graph: ../graphs/sil_ins_pid.yaml, factors: *seeds, tags: {condition: mu1, controller: pid}}
  - {name: mu1-flat, graph: ../graphs/sil_ins_flat.yaml, factors: *seeds, tags: {condition: mu1, controller: flat}}
  - {name: mu0.7-mfc, graph: ../graphs/sil_ins.yaml, set: {vehicle.mu: 0.7}, factors: *seeds, tags: {condition: mu0.7, controller: mfc}}
  - {name: mu0.7-pid, graph: ../graphs/sil_ins_pid.yaml, set: {vehicle.mu: 0.7}, factors: *seeds, tags: {condition: mu0.7, controller: pid}}
  - {name: mu0.7-flat, graph: ../graphs/sil_ins_flat.yaml, set: {vehicle.mu: 0.7}, factors: *seeds, tags: {condition: mu0.7, controller: flat}}
  - {name: mass1840-mfc, graph: ../graphs/sil_ins.yaml, set: {vehicle.vehicle.mass: 1840}, factors: *seeds, tags: {condition: mass1840, controller: mfc}}
  - {name: mass1840-pid, graph: ../graphs/sil_ins_pid.yaml, set: {vehicle.vehicle.mass: 1840}, factors: *seeds, tags: {condition: mass1840, controller: pid}}
  - {name: mass1840-flat, graph: ../graphs/sil_ins_flat.yaml, set: {vehicle.vehicle.mass: 1840}, factors: *seeds, tags: {condition: mass1840, controller: flat}}
  - {name: latency2-mfc, graph: ../graphs/sil_ins.yaml, set: {observer.latency: 2}, factors: *seeds, tags: {condition: latency2, controller: mfc}}
  - {name: latency2-pid, graph: ../graphs/sil_ins_pid.yaml, set: {observer.latency: 2}, factors: *seeds, tags: {condition: latency2, controller: pid}}
  - {name: latency2-flat, graph: ../graphs/sil_ins_flat.yaml, set: {observer.latency: 2}, factors: *seeds, tags: {condition: latency2, controller: flat}}
  - {name: bias0.2-mfc, graph: ../graphs/sil_ins.yaml, set: {observer.bias.accel: 0.2}, factors: *seeds, tags: {condition: bias0.2, controller: mfc}}
  - {name: bias0.2-pid, graph: ../graphs/sil_ins_pid.yaml, set: {observer.bias.accel: 0.2}, factors: *seeds, tags: {condition: bias0.2, controller: pid}}
  - {name: bias0.2-flat, graph: ../graphs/sil_ins_flat.yaml, set: {observer.bias.accel: 0.2}, factors: *seeds, tags: {condition: bias0.2, controller: flat}}
  - {name: hard-mfc, graph: ../graphs/sil_ins.yaml, set: *hard, factors: *seeds, tags: {condition: hard, controller: mfc}}
  - {name: hard-pid, graph: ../graphs/sil_ins_pid.yaml, set: *hard, factors: *seeds, tags: {condition: hard, controller: pid}}
  - {name: hard-flat, graph: ../graphs/sil_ins_flat.yaml, set: *hard, factors: *seeds, tags: {condition: hard, controller: flat}}
  # noise-free: the seed changes nothing, one run a controller
  - {name: clean-mfc, graph: ../graphs/sil_ins.yaml, set: *clean, tags: {condition: clean, controller: mfc}}
  - {name: clean-pid, graph: ../graphs/sil_ins_pid.yaml, set: *clean, tags: {condition: clean, controller: pid}}
  - {name: clean-flat, graph: ../graphs/sil_ins_flat.yaml, set: *clean, tags: {condition: clean, controller: flat}}
  - {name: noise2x-mfc, graph: ../graphs/sil_ins.yaml, set: *noise2x, factors: *seeds, tags: {condition: noise2x, controller: mfc}}
  - {name: noise2x-pid, graph: ../graphs/sil_ins_pid.yaml, set: *noise2x, factors: *seeds, tags: {condition: noise2x, controller: pid}}
  - {name: noise2x-flat, graph: ../graphs/sil_ins_flat.yaml, set: *noise2x, factors: *seeds, tags: {condition: noise2x, controller: flat}}
  - {name: dropout-mfc, graph: ../graphs/sil_ins.yaml, set: *dropout, factors: *seeds, tags: {condition: dropout, controller: mfc}}
  - {name: dropout-pid, graph: ../graphs/sil_ins_pid.yaml, set: *dropout, factors: *seeds, tags: {condition: dropout, controller: pid}}
  - {name: dropout-flat, graph: ../graphs/sil_ins_flat.yaml, set: *dropout, factors: *seeds, tags: {condition: dropout, controller: flat}}
