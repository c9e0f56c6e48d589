# Can chaints fit recover known parameters from a film? (README demo, tests/test_fit.py)
# The track is a synthetic film of the model itself (its header says how it was made):
# c_d = 2e-4, c_c = 0.789e-3 (Table 2), the release at film time 0.002 s, one
# pixel of noise. About 35 runs of a coarse chain, 6 s on one rank:
#   chaints fit studies/fit_synthetic.yaml        ->  studies/fit_synthetic/fit.nc, best.h5
#   chaints plot fit studies/fit_synthetic        ->  studies/fit_synthetic/fit.png
# A film of your own: the tip in the model's frame (m, the fixed end at the origin,
# y up), its times in s; see docs/fit.md.
title: synthetic film of a viscous chain (NE = 30, T2's opening)
base: {n_elements: 30, opening: 0.045}
track: fit_synthetic_track.csv
fit:
  c_d: {min: 1.0e-5, max: 1.0e-3, log: true}
  c_c: {min: 1.0e-4, max: 3.0e-3, log: true}
  t_offset: {min: -0.005, max: 0.005}
window: [0.0, 0.6]
sigma: 1.58e-3
