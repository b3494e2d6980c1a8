# The INS-grade sensor study of docs/ins-control.md (issue 13), level 2: MFC on the filtered state
# on the multi-body car and the Satory-like road, the planner told mu (graphs/sil_ins_level2.yaml),
# at mu = 1 and 0.5, for the observer's noise seeds 0..4: 10 runs of 190-240 simulated s, about
# 1.5 minutes with 2 workers on 2 cores (76 s measured):
#   dataflow campaign campaigns/ins_level2.yaml --out logs/ins-l2 --workers 2
# OUT/tables.md holds the level-2 table of docs/ins-control.md (components.analysis.ins_study:summary,
# as campaigns/ins.yaml).
name: ins-level2
description: MFC on the INS state filter, multi-body car, Satory-like road, mu 1 and 0.5, noise seeds 0..4
seeds: graph          # each run with its graph's own seed, as `dataflow run`; the noise is observer.seed's
keep_logs: none
criteria:
  lost: {equals: false}
summary: components.analysis.ins_study:summary
factors:
  observer.seed: [0, 1, 2, 3, 4]   # the observer's noise draws (the graph: 0)
cases:
  - {name: l2_mu1, graph: ../graphs/sil_ins_level2.yaml, tags: {condition: l2_mu1, controller: mfc}}
  - {name: l2_mu0.5, graph: ../graphs/sil_ins_level2.yaml, set: {vehicle.mu: 0.5, reference.mu: 0.5, clock.duration: 240s},
     tags: {condition: l2_mu0.5, controller: mfc}}
