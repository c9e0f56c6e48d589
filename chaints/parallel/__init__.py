"""Many cases on MPI: the task queue, the collective steps, a study's sweep.

The dynamic queue over a communicator (:mod:`~chaints.parallel.queue`), the
collective scaffold the sweep and the fit share (:mod:`~chaints.parallel.collective`:
the run's communicator and stop handlers, decisions on rank 0, the agreed stop,
the abort), the batch job's end (:mod:`~chaints.parallel.batchjob`), progress
lines (:mod:`~chaints.parallel.progress`) and the sweep (:mod:`~chaints.parallel.sweep`).
Importing this package starts nothing; its modules import mpi4py.
"""
