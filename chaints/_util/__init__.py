"""Private helpers below every layer: files written whole, YAML read safely, paths, signals.

Nothing here knows the chain, a case or PETSc; every layer may use it.
"""
