# The robustness study (robustness.yaml) with reference_elements (issue 15): the
# stiffness, play and dashpot values are given for a chain of 100 elements and
# rescaled for NE 6 to 400 (docs/model.md, "Parameters"), so the sampled ranges are
# those whose per-element values stay inside the box (docs/model.md, "Parameter
# box") at every NE: k_c x NE/100 in [1e3, 1e8], c_c x NE/100 in [3e-4, 0.1], the
# play under 0.8 l0 (per l0 it does not change with NE), v_ref x 100/NE in [0.1, 10].
#   mpiexec -n 2 chaints sweep studies/robustness_reference.yaml
title: robustness over the parameter box, with reference_elements (32 cases)
base:
  reference_elements: 100
  v_ref: 0.5
  t_end: 0.8
  stop_after_fall: 0.02
  fps: 500
sample:
  method: lhs
  n: 32
  seed: 15
  ranges:
    n_elements: {min: 6, max: 400, log: true}
    opening: {min: 0.00756, max: 1.4364, log: true}
    n: {min: 0.0, max: 1.0}
    eps: {min: 1.0e-4, max: 0.1, log: true}
    gap: {min: 1.0e-5, max: 1.2e-2, log: true}
    c_c: {min: 5.0e-3, max: 2.5e-2, log: true}
    c_d: {min: 1.0e-5, max: 1.0e-2, log: true}
    k_d: {min: 1.0e4, max: 1.0e8, log: true}
    k_c: {min: 1.7e4, max: 2.5e7, log: true}
