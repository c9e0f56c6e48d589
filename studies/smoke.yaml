# Does the whole pipeline work (README demo, CI)? Four cheap cases, a few
# seconds in all: a coarse chain (NE = 30), viscous and intermediate (n = 0.5)
# dissipation, T2's and T4's openings; the run stops 0.02 s after the fall.
#   mpiexec -n 2 chaints sweep studies/smoke.yaml   ->  studies/smoke/smoke.nc
title: smoke test of the sweep (coarse chain, 4 cases)
base:
  n_elements: 30
  t_end: 0.6
  stop_after_fall: 0.02
  fps: 500
sweep:
  n: [0.5, 1]
  opening: [0.045, 0.087]
