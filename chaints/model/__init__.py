"""The chain model: compiled force and Jacobian kernels, the TS state, the phase metrics.

The discrete Hencky-type bead model of docs/model.md (the paper's eqs. 1-23)
as numba kernels (:mod:`~chaints.model.kernels`), its node-interleaved state
(:mod:`~chaints.model.state`), and what is measured on a finished run
(:mod:`~chaints.model.metrics`, :mod:`~chaints.model.wave`,
:mod:`~chaints.model.buckling`). Needs neither PETSc nor MPI.
"""
