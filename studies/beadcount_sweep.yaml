# Is the discretisation converged? The T2 case with NE = 25 .. 400 elements:
# the metrics (t_fall, tension_max, ...) should settle as NE grows; the paper
# uses NE = 100. Table 2's parameters are per element of a 100-element chain;
# reference_elements: 100 rescales them with NE so that the continuum chain
# (axial and bending stiffness, play per length, dashpot laws) stays the same
# (Case.model_params). Without it, each NE would be a different chain. The
# costliest case (NE = 400) is run first.
title: convergence of the T2 case in the number of elements NE
base:
  opening: 0.045
  t_end: 0.7
  reference_elements: 100
sweep:
  n_elements: [25, 50, 100, 200, 400]
