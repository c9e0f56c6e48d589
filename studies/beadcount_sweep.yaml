# Is the discretisation converged? The T2 case with NE = 25 .. 400 elements:
# the metrics (t_fall, tension_max, ...) should settle as NE grows; the paper
# uses NE = 100. The costliest sweep here (NE = 400 takes the longest: it is
# run first).
title: convergence of the T2 case in the number of elements NE
base: paper_T2.yaml
sweep:
  n_elements: [25, 50, 100, 200, 400]
