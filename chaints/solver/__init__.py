"""One case on PETSc: the rest shape (SNES), the release (TS), its events and recorder.

The PETSc layer (petsc4py): options and start-up (:mod:`~chaints.solver.options`),
the static equilibrium (:mod:`~chaints.solver.equilibrium`), the TS problem
with its analytic banded Jacobian (:mod:`~chaints.solver.problem`), and one
case end to end into its file (:mod:`~chaints.solver.run`). Importing this
package starts nothing; its modules import petsc4py.
"""
