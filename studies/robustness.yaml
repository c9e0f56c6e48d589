# Does every case in the documented parameter box end ok, at what cost (issue 15)?
# A Latin hypercube over the whole box (docs/model.md, "Parameter box"): NE,
# the opening, the dissipation law (n, eps), the play, bending and the axial
# stiffness and dashpot over their decades, per element (the box checks the
# rescaled keys per element, so reference_elements maps onto the same box).
# Each run stops 20 ms after the fall, at 500 fps: about a minute on 2 ranks (34 s here).
#   mpiexec -n 2 chaints sweep studies/robustness.yaml  ->  studies/robustness/robustness.nc
title: robustness over the parameter box (64 cases)
base:
  t_end: 0.8
  stop_after_fall: 0.02
  fps: 500
sample:
  method: lhs
  n: 64
  seed: 15
  ranges:
    n_elements: {min: 6, max: 400, log: true}
    opening: {min: 0.00756, max: 1.4364, log: true}
    n: {min: 0.0, max: 1.0}
    eps: {min: 1.0e-4, max: 0.1, log: true}
    gap: {min: 1.0e-5, max: 3.0e-3, log: true}
    c_c: {min: 3.0e-4, max: 0.1, log: true}
    c_d: {min: 1.0e-5, max: 1.0e-2, log: true}
    k_d: {min: 1.0e4, max: 1.0e8, log: true}
    k_c: {min: 1.0e3, max: 1.0e8, log: true}
