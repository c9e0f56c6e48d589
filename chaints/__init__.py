"""chaints: the free-falling U-folded chain of Markou et al. (2023) on PETSc TS."""

__version__ = "0.1.0"
