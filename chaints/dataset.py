"""Case files of a study -> one xarray Dataset with CF attributes, written atomically; merge.

The dataset ``<output>/<study name>.nc`` (netCDF4):

* one dimension per swept key, named after it, with the swept values as
  coordinate (``combine: product``); or one dimension ``case`` with every
  swept key as a coordinate on it (``combine: zip``);
* every metric of :data:`chaints.quantities.METRICS` (float, NaN when absent),
  ``status`` ("ok", "failed" or "missing": no valid case file) and ``reason``,
  the solver statistics and ``case_file`` (the case's HDF5 file name);
* ``tip_y(..., time)`` and ``support_tension(..., time)`` on the union of
  the frame times, NaN after a case ends;
* the resolved parameters that are not swept as global attributes named
  after the key, and ``Conventions``, ``title``, ``history``, versions and
  ``study`` (the study file's text).

Only one case's trajectories are in memory at a time: the summary variables
go through xarray, then the time series are appended case by case with
netCDF4 into the temporary file, which is renamed into place at the end.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import netCDF4
import numpy as np
import xarray as xr

from . import __version__, casefile
from .atomicfile import atomic_path
from .errors import InputError
from .quantities import METRICS, PARAMETERS, SOLVER_STATS
from .store import case_path, done_summary
from .study import Study, from_definition, load_study

#: versions each case file records (:func:`chaints.run.versions`); the dataset says which ran
VERSION_KEYS = (
    "chaints_version",
    "petsc_version",
    "petsc4py_version",
    "mpi_library",
    "mpi4py_version",
)
#: time series on the common frame times -> (units, long_name)
SERIES: dict[str, tuple[str, str]] = {
    "tip_y": ("m", "vertical position of the tip P"),
    "support_tension": ("N", "tension at the fixed end |F_O|"),
}
TIME_DECIMALS = 12  # frame times of different cases are matched after rounding


def dataset_path(study: Study) -> Path:
    return study.output / f"{study.name}.nc"


def build(
    study: Study,
    *,
    history: str,
    petsc_options: list[str] | None = None,
    path: str | Path | None = None,
) -> Path:
    """Write the study's dataset from its case files; returns its path."""
    out = Path(path) if path is not None else dataset_path(study)
    dims, shape = study.dims, study.shape
    cases = study.cases
    flat = {
        sc.index: (sc.sweep_index if study.combine == "product" else (sc.index,)) for sc in cases
    }

    # 1. summaries (small) and the union of frame times
    summaries: dict[int, dict | None] = {}
    times = np.zeros(0)
    for sc in cases:
        s = done_summary(study, sc)
        summaries[sc.index] = s
        if s is not None:
            t = casefile.read_arrays(case_path(study, sc), ["time"]).get("time")
            if t is not None and t.size:
                times = np.union1d(times, np.round(t, TIME_DECIMALS))

    def grid(fill, dtype):
        return np.full(shape, fill, dtype=dtype)

    data: dict[str, np.ndarray] = {k: grid(np.nan, float) for k in (*METRICS, *SOLVER_STATS)}
    status = grid("missing", object)
    reason = grid("no complete case file", object)
    files = grid("", object)
    for sc in cases:
        at = flat[sc.index]
        files[at] = sc.filename
        s = summaries[sc.index]
        if s is None:
            continue
        status[at], reason[at] = s["status"], s["reason"]
        for k in METRICS:
            data[k][at] = s["metrics"].get(k, math.nan)
        for k in SOLVER_STATS:
            v = s["solver"].get(k)
            data[k][at] = float(v) if isinstance(v, (int, float)) else math.nan

    coords: dict[str, Any] = {}
    for key, values in study.sweep.items():
        units, long_name = PARAMETERS[key]
        dim = key if study.combine == "product" else "case"
        arr = np.array(values, dtype=object if isinstance(values[0], str) else None)
        coords[key] = xr.Variable(dim, arr, {"units": units, "long_name": long_name})
    if study.combine == "zip":
        coords["case"] = xr.Variable(
            "case", np.arange(len(cases)), {"long_name": "case number in the study"}
        )
    coords["time"] = xr.Variable(
        "time", times, {"units": "s", "long_name": "time since release", "axis": "T"}
    )

    vars_: dict[str, Any] = {}
    for k, (units, long_name) in METRICS.items():
        vars_[k] = xr.Variable(dims, data[k], {"units": units, "long_name": long_name})
    vars_["status"] = xr.Variable(dims, status, {"long_name": "case status: ok, failed or missing"})
    vars_["reason"] = xr.Variable(dims, reason, {"long_name": "why a case failed"})
    for k, (units, long_name) in SOLVER_STATS.items():
        vars_[k] = xr.Variable(dims, data[k], {"units": units, "long_name": long_name})
    vars_["case_file"] = xr.Variable(
        dims, files, {"long_name": "case file (HDF5) in the output folder"}
    )

    # resolved parameters that are not swept: global attributes when constant
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.10",
        "title": study.title,
        "history": history,
        "source": f"chaints {__version__}",
        "references": "Markou et al., Int. J. Non-Linear Mech. (2023), "
        "doi:10.1016/j.ijnonlinmec.2022.104257",
        **_versions(summaries.values()),
        "study_name": study.name,
        "combine": study.combine,
        "petsc_options": json.dumps(list(petsc_options or [])),
        "study": study.text,
    }
    resolved = [sc.case.resolved() for sc in cases]
    for key in resolved[0]:
        if key in study.sweep:
            continue
        vals = [r[key] for r in resolved]
        if all(v == vals[0] for v in vals):
            attrs[key] = casefile.encode_attr(vals[0])
        else:  # follows a swept key (k_contact defaults to k_c): a variable
            arr = grid(np.nan, float)
            for sc, v in zip(cases, vals, strict=True):
                arr[flat[sc.index]] = math.nan if v is None else v
            units, long_name = PARAMETERS.get(key, ("", key))
            vars_[key] = xr.Variable(dims, arr, {"units": units, "long_name": long_name})

    ds = xr.Dataset(vars_, coords=coords, attrs=attrs)
    with atomic_path(out) as tmp:
        encoding = {k: {"_FillValue": None} for k in coords}
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)
        _append_series(tmp, study, flat, summaries, times)
    return out


def _versions(summaries) -> dict[str, str]:
    """Each of :data:`VERSION_KEYS` over the cases' files ("; "-joined when they differ)."""
    seen: dict[str, set[str]] = {k: set() for k in VERSION_KEYS}
    for s in summaries:
        for k in VERSION_KEYS:
            if s is not None and s["attrs"].get(k) is not None:
                seen[k].add(str(s["attrs"][k]))
    return {k: "; ".join(sorted(v)) or "unknown" for k, v in seen.items()}


def _append_series(tmp: str, study: Study, flat: dict, summaries: dict, times: np.ndarray) -> None:
    """Add ``tip_y`` and ``support_tension`` case by case (one trajectory in memory at a time)."""
    with netCDF4.Dataset(tmp, "a") as nc:
        dims = (*study.dims, "time")
        chunks = [1] * len(study.dims) + [max(1, len(times))]
        var = {}
        for name, (units, long_name) in SERIES.items():
            v = nc.createVariable(
                name,
                "f8",
                dims,
                fill_value=np.nan,
                zlib=True,
                complevel=4,
                chunksizes=chunks if len(times) else None,
            )
            v.units, v.long_name = units, long_name
            var[name] = v
        for sc in study.cases:
            if summaries[sc.index] is None or not len(times):
                continue
            arr = casefile.read_arrays(
                case_path(study, sc), ["time", "tip/position", "support/force"]
            )
            if "time" not in arr or not arr["time"].size:
                continue
            pos = np.searchsorted(times, np.round(arr["time"], TIME_DECIMALS))
            at = tuple(flat[sc.index])
            for name, values in (
                ("tip_y", arr.get("tip/position")),
                ("support_tension", arr.get("support/force")),
            ):
                if values is None:
                    continue
                values = values[:, 1] if name == "tip_y" else np.hypot(values[:, 0], values[:, 1])
                row = np.full(len(times), np.nan)
                row[pos] = values
                var[name][at] = row


def merge(
    output_dir: str | Path, *, history: str, study_file: str | Path | None = None
) -> tuple[Path, Study]:
    """Rebuild the dataset of the study in ``output_dir`` from its case files alone.

    The study is the one stored in the most recently written complete case
    file (``study_definition`` and ``study`` attributes), unless
    ``study_file`` names it.
    """
    output_dir = Path(output_dir)
    if not output_dir.is_dir():
        raise InputError(f"{output_dir}: no such folder")
    if study_file is not None:
        study = load_study(study_file, output=output_dir)
    else:
        newest = None
        for p in output_dir.glob("case-*.h5"):
            if not casefile.is_complete(p):
                continue
            try:
                attrs = casefile.read_summary(p)["attrs"]
            except (OSError, KeyError, ValueError):
                continue
            if "study_definition" not in attrs:
                continue
            key = p.stat().st_mtime
            if newest is None or key > newest[0]:
                newest = (key, attrs)
        if newest is None:
            raise InputError(
                f"{output_dir}: no complete case file of a chaints sweep "
                "(case-*.h5 with a study_definition attribute)"
            )
        attrs = newest[1]
        study = from_definition(
            json.loads(attrs["study_definition"]),
            output=output_dir,
            text=attrs.get("study", ""),
            source=str(output_dir),
        )
    return build(study, history=history), study
