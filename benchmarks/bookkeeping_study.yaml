# The real study of the bookkeeping benchmark (benchmarks/bookkeeping.py --real): what a
# no-op resume, status and merge cost on a folder of 2,000 real case files at NE = 100.
# A 40 x 50 grid of openings (d_o/L about 0.02 to 0.2) and chain masses around the paper's
# 31 g, every case stopped 20 ms after the fall, at 500 fps as the other NE = 100 studies
# here record. The dissipation exponent stays n = 1: a case of n < 1 costs 3 to 15 times
# more (2 to 12 s against 0.7 s on one core), and the bookkeeping depends on the files,
# not on the physics; the grid runs in about 13 minutes on 2 ranks.
# A product, not a sample: every case file stores the study's definition (every swept value),
# 90 values here against 4,000 for a sample of 2,000 points.
# Give the output folder on the command line (the sweep's -o); without it the cases go to
# out/bookkeeping_study/ at the repository root (git ignores out/):
#   mpiexec -n 2 chaints sweep benchmarks/bookkeeping_study.yaml -o /tmp/chaints-bookkeeping/real
title: bookkeeping benchmark, 2,000 cases at NE = 100
base:
  n_elements: 100
  t_end: 0.6
  stop_after_fall: 0.02
  fps: 500
sweep:
  opening: {start: 0.03, stop: 0.3, num: 40}
  mass: {start: 0.025, stop: 0.04, num: 50}
output: ../out/bookkeeping_study
