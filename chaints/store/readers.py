"""Open chaints' outputs with xarray: a sweep's dataset, one case file.

Both are plain netCDF-4, so ``xr.open_dataset`` and ``xr.open_datatree``
read them without help; these add what combining studies needs::

    a = open_study("n_045/n_045.nc", promote=["opening"])   # n swept, opening 0.045
    b = open_study("n_087/n_087.nc", promote=["opening"])   # n swept, opening 0.087
    ds = xr.combine_by_coords([a, b], join="outer", combine_attrs="drop_conflicts")
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import xarray as xr

from ..errors import InputError
from .folder import check_intact


def open_study(path: str | Path, promote: str | Iterable[str] = (), **kwargs: Any) -> xr.Dataset:
    """The sweep dataset at ``path`` (lazily, as ``xr.open_dataset(path, **kwargs)``).

    Parameters
    ----------
    path
        A study's dataset, ``<output>/<study name>.nc`` (``chaints sweep``, ``chaints merge``).
    promote
        Scalar parameters (0-d coordinates, e.g. ``opening`` in a study that does not sweep
        it) to become length-1 dimensions of every variable: ``xr.combine_by_coords``
        orders datasets along dimensions only, so two studies then combine into one.
    **kwargs
        Passed to ``xarray.open_dataset``.

    Returns
    -------
    xarray.Dataset
        The metrics, status, reason, solver statistics and ``case_file`` over the swept keys,
        ``tip_y`` and ``support_tension`` over them and ``t``; opened lazily.

    Raises
    ------
    chaints.errors.InputError
        A key of ``promote`` that is not a scalar parameter of the dataset (the line names
        the scalar ones).
    """
    keys = [promote] if isinstance(promote, str) else list(promote)
    ds = xr.open_dataset(path, **kwargs)
    for key in keys:
        if key not in ds.coords or ds[key].ndim:
            ds.close()
            scalars = ", ".join(str(k) for k in ds.coords if not ds[k].ndim)
            raise InputError(
                f"{path}: promote: '{key}' is not a scalar parameter of the dataset "
                f"(scalar: {scalars or 'none'})"
            )
    return ds.expand_dims(keys) if keys else ds


def open_case(path: str | Path, *, verify: bool = True, **kwargs: Any) -> xr.DataTree:
    """The whole case file at ``path`` as a tree of datasets (its groups), lazily.

    Parameters
    ----------
    path
        A case file (``chaints run -o``, or ``cases/<h>/case-<hash>.h5`` in a study's folder).
    verify
        First read the file in full and check it (:func:`chaints.store.folder.check_intact`:
        its arrays' checksums, and in a study's folder the sha256 its ledger record keeps),
        so that a damaged file is refused rather than read.
    **kwargs
        Passed to ``xarray.open_datatree``; the engine is ``h5netcdf`` unless given.

    Returns
    -------
    xarray.DataTree
        One node per group of the layout (``tip``, ``nodes``, ``energy``, ``metrics``, ...),
        with the named dimensions ``t``, ``node``, ``element`` and ``component``.

    Raises
    ------
    chaints.errors.InputError
        With ``verify``: the file is damaged.
    """
    if verify:
        check_intact(path)
    return xr.open_datatree(path, **{"engine": "h5netcdf", **kwargs})
