# How does the dissipation law shape the fall? Exponent n of the dashpots
# (0 Coulomb-like, 1 viscous; paper eq. 12, docs/model.md) against the three openings of
# the paper's tests T2, T4, T5 (Markou et al. 2023, Table 1). Everything else
# is paper_T2.yaml (Table 2 values, NE = 100, 2000 fps, t_end = 1.0 s: past the rebound apex).
#   mpiexec -n 2 chaints sweep studies/n_sweep.yaml   ->  studies/n_sweep/n_sweep.nc
title: fall of the U-folded chain against dissipation exponent n and opening d_o
base: paper_T2.yaml
sweep:
  n: [0, 0.25, 0.5, 0.75, 1]
  opening: [0.045, 0.087, 0.128]     # T2, T4, T5
combine: product
