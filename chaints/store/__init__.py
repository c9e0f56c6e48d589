"""What is kept on disk: case files, a study's output folder and ledger, the dataset.

The netCDF-4 case-file layout (:mod:`~chaints.store.casefile`), the ranks'
ledger (:mod:`~chaints.store.ledger`), the output folder
(:mod:`~chaints.store.folder`), the CF/ACDD dataset of a study
(:mod:`~chaints.store.dataset`) and the xarray readers
(:mod:`~chaints.store.readers`). Needs neither PETSc nor MPI: outputs are
read, merged and plotted on any machine.
"""
