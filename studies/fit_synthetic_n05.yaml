# Does a fit tell the dissipation exponent n from the dashpot constant c_d? A synthetic
# film of the model with n = 0.5, c_d = 2e-4, released at film time 0.002 s, one pixel
# of noise (its header says how it was made). c_d and n trade off along a valley;
# the 12-point design starts TAO in the right one. About 40 runs, 20 s on one rank:
#   mpiexec -n 2 chaints fit studies/fit_synthetic_n05.yaml
title: synthetic film of a chain with n = 0.5 (NE = 30, T2's opening)
base: {n_elements: 30, opening: 0.045}
track: fit_synthetic_n05_track.csv
fit:
  c_d: {min: 1.0e-5, max: 1.0e-3, log: true}
  n: {min: 0.0, max: 1.0}
  t_offset: {min: -0.005, max: 0.005}
window: [0.0, 0.6]
sigma: 1.58e-3
