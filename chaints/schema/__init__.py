"""What a user writes: the case, study and parameter-box schemas, and the names of quantities.

Pydantic models validate case, study and fit files (:mod:`chaints.schema.inputs`
reads a file into one); every error is one :class:`~chaints.errors.InputError`
line naming the key, the value and what is allowed. Needs neither PETSc nor MPI.
"""
