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
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import netCDF4
import numpy as np
import xarray as xr

from . import __version__, casefile
from .atomicfile import atomic_path
from .ledger import SERIES as LEDGER_SERIES
from .ledger import Entry
from .quantities import METRICS, PARAMETERS, SOLVER_STATS
from .store import Results, adopt_flat_layout, case_path, read_study
from .study import Study, StudyCase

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
    """Write the study's dataset from its output folder; returns its path.

    Each case comes from the ledger when it holds a record of the case file
    on disk (:class:`chaints.store.Results`), else from the case file. The
    time series are written one ledger file (or case file) at a time, so
    memory does not grow with the number of cases.
    """
    out = Path(path) if path is not None else dataset_path(study)
    results = Results(study)
    found = {sc.index: results.lookup(sc) for sc in study.cases}
    times = _frame_times(study, results, found)
    ds = _summary_dataset(study, found, times, history, petsc_options)
    with atomic_path(out) as tmp:
        encoding = {k: {"_FillValue": None} for k in ds.coords}
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)
        _append_series(tmp, study, results, found, times)
    return out


def _position(study: Study, sc: StudyCase) -> tuple[int, ...]:
    return sc.sweep_index if study.combine == "product" else (sc.index,)


def _file_series(study: Study, sc: StudyCase, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    """``fields`` (of time, tip_y, support_tension) of one case file."""
    names = {"time": "time", "tip_y": "tip/position", "support_tension": "support/force"}
    a = casefile.read_arrays(case_path(study, sc), [names[f] for f in fields])
    out = {"time": a.get("time", np.zeros(0))}
    if "tip/position" in a:
        out["tip_y"] = a["tip/position"][:, 1]
    if "support/force" in a:
        out["support_tension"] = np.hypot(a["support/force"][:, 0], a["support/force"][:, 1])
    return out


def _series(
    study: Study, results: Results, found: dict, fields: tuple[str, ...] = LEDGER_SERIES
) -> Iterator[tuple[StudyCase, dict[str, np.ndarray]]]:
    """(study case, its ``fields``) of every done case: from case files, then the ledger."""
    by_entry: dict[Entry, StudyCase] = {}
    for sc in study.cases:
        entry, summary = found[sc.index]
        if entry is not None:
            by_entry[entry] = sc
        elif summary is not None:
            yield sc, _file_series(study, sc, fields)
    for entry, data in results.ledger.series(list(by_entry), fields):
        yield by_entry[entry], data


def _frame_times(study: Study, results: Results, found: dict) -> np.ndarray:
    """The union of every done case's frame times (rounded to match across cases)."""
    times = np.zeros(0)
    pending: list[np.ndarray] = []
    for _, data in _series(study, results, found, ("time",)):  # the grid only: time is enough
        if data["time"].size:
            pending.append(np.round(data["time"], TIME_DECIMALS))
        if len(pending) >= 256:
            times = np.union1d(times, np.concatenate(pending))
            pending = []
    return np.union1d(times, np.concatenate(pending)) if pending else times


def _summary_dataset(
    study: Study, found: dict, times: np.ndarray, history: str, petsc_options: list[str] | None
) -> xr.Dataset:
    """Every variable but the time series, with CF attributes."""
    dims, shape, cases = study.dims, study.shape, study.cases

    def grid(fill, dtype):
        return np.full(shape, fill, dtype=dtype)

    data: dict[str, np.ndarray] = {k: grid(np.nan, float) for k in (*METRICS, *SOLVER_STATS)}
    status = grid("missing", object)
    reason = grid("no complete case file", object)
    files = grid("", object)
    for sc in cases:
        at = _position(study, sc)
        files[at] = case_path(study, sc).relative_to(study.output).as_posix()
        s = found[sc.index][1]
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
        dims, files, {"long_name": "case file (HDF5), relative to the output folder"}
    )

    # resolved parameters that are not swept: global attributes when constant
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.10",
        "title": study.title,
        "history": history,
        "source": f"chaints {__version__}",
        "references": "Markou et al., Int. J. Non-Linear Mech. (2023), "
        "doi:10.1016/j.ijnonlinmec.2022.104257",
        **_versions(s for _, s in found.values()),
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
                arr[_position(study, sc)] = math.nan if v is None else v
            units, long_name = PARAMETERS.get(key, ("", key))
            vars_[key] = xr.Variable(dims, arr, {"units": units, "long_name": long_name})
    return xr.Dataset(vars_, coords=coords, attrs=attrs)


def _versions(summaries) -> dict[str, str]:
    """Each of :data:`VERSION_KEYS` over the cases ("; "-joined when they differ)."""
    seen: dict[str, set[str]] = {k: set() for k in VERSION_KEYS}
    for s in summaries:
        for k in VERSION_KEYS:
            if s is not None and s["versions"].get(k) is not None:
                seen[k].add(str(s["versions"][k]))
    return {k: "; ".join(sorted(v)) or "unknown" for k, v in seen.items()}


def _append_series(
    tmp: Path, study: Study, results: Results, found: dict, times: np.ndarray
) -> None:
    """Add ``tip_y`` and ``support_tension``, streamed from the ledger and the case files."""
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
        if not len(times):
            return
        for sc, data in _series(study, results, found):
            if not data["time"].size:
                continue
            pos = np.searchsorted(times, np.round(data["time"], TIME_DECIMALS))
            at = _position(study, sc)
            for name in SERIES:
                if name in data:
                    row = np.full(len(times), np.nan)
                    row[pos] = data[name]
                    var[name][at] = row


def merge(
    output_dir: str | Path, *, history: str, study_file: str | Path | None = None
) -> tuple[Path, Study]:
    """Rebuild the dataset of the study in ``output_dir`` from its records and case files.

    The study is ``study_file`` if given, else the one the folder stores
    (:func:`chaints.store.read_study`).
    """
    adopt_flat_layout(output_dir)
    study = read_study(output_dir, study_file)
    return build(study, history=history), study
