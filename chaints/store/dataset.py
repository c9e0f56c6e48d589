"""Case files of a study -> one CF-1.10 / ACDD-1.3 netCDF dataset, written atomically; merge.

The dataset ``<output>/<study name>.nc`` (netCDF-4):

* one dimension per swept key, named after it, with the swept values as
  coordinate (``combine: product``); or one dimension ``case`` with every
  swept key as a coordinate on it (``combine: zip``);
* ``t``, the study's frame times (:func:`frame_grid`): every case's
  ``k / fps`` up to its ``t_end``, exact. Named ``t`` as in the case files,
  not ``time``: CF tools take a coordinate named ``time`` for a calendar
  time ("<units> since <date>"), and this is seconds since release;
* every other resolved parameter as a coordinate with ``units`` (but text
  keys) and ``long_name``: scalar (0-d) when the cases share it, so that
  datasets of two studies combine (:func:`chaints.store.readers.open_study`), on
  the sweep's dimensions when it follows a swept key (``k_contact`` defaults
  to ``k_c``). A null value (``stop_after_fall``, ``max_wall``,
  ``reference_elements`` not set) is NaN, the ``petsc`` mapping its JSON text;
* every metric of :data:`chaints.schema.quantities.METRICS` (float, NaN when absent),
  ``status`` ("ok", "failed" or "missing": no valid case file) and ``reason``,
  the solver statistics (``t_reached`` among them) and the tolerances the TS ran with
  (``rtol_effective``, ...: :data:`chaints.schema.quantities.SOLVER_STATS`),
  ``petsc_options`` (the command line's PETSc options the case ran with) and
  ``case_file``;
* ``tip_y(..., t)`` and ``support_tension(..., t)``, NaN where a case wrote
  no frame (:data:`PADDING`);
* ``Conventions``, ``title``, the ACDD attributes (:func:`metadata`),
  ``history`` (the building command on top of the lines of the dataset it
  replaces), ``source``, ``references``, versions and ``study`` (the study
  file's text).

Only one case's trajectories are in memory at a time: the summary variables
go through xarray, then the time series are appended case by case with
netCDF4 into the temporary file, which is renamed into place at the end.

Every numeric array variable carries HDF5's Fletcher-32 checksum (netCDF-C,
h5py and xarray refuse damaged data); text variables and 0-d coordinates
cannot. A case whose file is damaged (:class:`chaints.store.folder.Results`) is
``missing``, its reason says why. A disk that refuses the dataset is one
:class:`chaints._util.atomicfile.WriteError`.
"""

from __future__ import annotations

import getpass
import json
import math
from bisect import bisect_left
from collections.abc import Iterable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, get_args

import netCDF4
import numpy as np
import xarray as xr

from .._util.atomicfile import atomic_path
from .._util.provenance import options_text, parse_options, prepend
from .._version import __version__
from ..schema.case import Case
from ..schema.quantities import METRICS, PARAMETERS, SOLVER_STATS
from ..schema.study import Study, StudyCase
from . import casefile
from .folder import Results, adopt_flat_layout, case_path, case_relpath, read_study
from .ledger import Entry

#: versions each case file records (:func:`chaints.solver.run.versions`); the dataset says which ran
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
#: what the NaN of the time series mean (their ``comment``, and the dataset's)
PADDING = (
    "tip_y and support_tension are NaN at the frame times a case did not write: after its "
    "t_reached (a run that stopped stop_after_fall after t_fall, or failed), between its "
    "frames where another case has a higher fps, and everywhere for status 'missing'"
)
#: (units, long_name) of the case key that PARAMETERS leaves out
PETSC_OPTIONS = ("", "PETSc options of the case (JSON mapping)")
#: the long_name of ``petsc_options``, the command line's PETSc options of each case
COMMAND_LINE_OPTIONS = (
    "PETSc options of the command line the case ran with ('unknown': not recorded)"
)
#: case keys that may be null in a resolved case (``resolved()`` fills k_contact in)
NULLABLE = tuple(
    k
    for k, f in Case.model_fields.items()
    if type(None) in get_args(f.annotation) and k != "k_contact"
)
KEYWORDS = "falling chain, folded chain, whip, discrete chain model, parameter study, PETSc"


def dataset_path(study: Study) -> Path:
    """Where the study's dataset goes: ``<output>/<study name>.nc``."""
    return study.output / f"{study.name}.nc"


def build(
    study: Study,
    *,
    history: str,
    path: str | Path | None = None,
    compact: bool = False,
    results: Results | None = None,
) -> Path:
    """Write the study's dataset from its output folder; returns its path.

    Each case comes from the ledger when it holds a record of the case file
    on disk (:class:`chaints.store.folder.Results`), else from the case file. The
    time series are written one ledger file (or case file) at a time, so
    memory does not grow with the number of cases. A case without a valid file
    is ``missing``, with NaN metrics.

    Parameters
    ----------
    study
        The study whose output folder holds the cases.
    history
        The newest line of the dataset's ``history``: the command that builds it
        (:func:`chaints._util.provenance.history_line`). The lines of the dataset it
        replaces stay below it.
    path
        Where to write the dataset (default :func:`dataset_path`).
    compact
        Then replace the folder's ledger files by one (:meth:`Results.compact`), as
        ``chaints merge`` does.
    results
        The folder's :class:`Results`, when the caller has read them and nothing changed
        since (a resume that ran nothing); default: read now.

    Returns
    -------
    pathlib.Path
        The dataset written, complete (it appears under its name only at the end).

    Raises
    ------
    chaints._util.atomicfile.WriteError
        The disk refused the dataset.
    """
    out = Path(path) if path is not None else dataset_path(study)
    if results is None:
        results = Results(study, damaged_action="left out of the dataset (status missing)")
    found = {sc.index: results.locate(sc) for sc in study.cases}
    times = frame_grid(study)
    history = prepend(history, casefile.stored_history(out))
    ds = _summary_dataset(study, results, found, times, history, results.damaged)
    # a refused write (netCDF-C's "HDF error" included) is atomic_path's WriteError
    with atomic_path(out) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=cf_encoding(ds))
        coordinates = " ".join(str(k) for k in ds.coords if k not in ds.dims)
        _append_series(tmp, study, results, found, times, coordinates)
    if compact:
        results.compact()
    return out


def cf_encoding(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    """The ``encoding`` of ``ds.to_netcdf`` for the sweep's dataset and a fit's report.

    Fletcher-32 on every numeric array variable (chunked); no ``_FillValue`` on
    coordinates (CF 2.5.1; xarray gives float variables one).

    Parameters
    ----------
    ds
        The dataset about to be written.

    Returns
    -------
    dict
        Variable name -> its encoding.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        enc: dict[str, Any] = {"_FillValue": None} if name in ds.coords else {}
        if var.ndim and var.dtype.kind in "biuf":
            enc["fletcher32"] = True
        out[str(name)] = enc
    return out


def frame_grid(study: Study) -> np.ndarray:
    """The dataset's ``t``: the union of every case's :meth:`chaints.schema.case.Case.frame_times`.

    From the study alone (``fps`` and ``t_end``), so it is the full grid
    whatever ran; equal times of different ``fps`` are bitwise equal, so the
    union needs no rounding.

    Parameters
    ----------
    study
        The study.

    Returns
    -------
    numpy.ndarray
        The sorted frame times, s.
    """
    grids = {(sc.case.fps, sc.case.t_end): sc.case for sc in study.cases}
    return np.unique(np.concatenate([c.frame_times() for c in grids.values()]))


def _position(study: Study, sc: StudyCase) -> tuple[int, ...]:
    return sc.sweep_index if study.combine == "product" else (sc.index,)


def _file_series(study: Study, sc: StudyCase) -> dict[str, np.ndarray]:
    """The ledger's series (time, tip_y, support_tension) of one case, from its file."""
    return casefile.series(casefile.read_arrays(case_path(study, sc), list(casefile.SERIES_ARRAYS)))


def _summary_dataset(
    study: Study,
    results: Results,
    found: dict[int, Entry | dict[str, Any] | None],
    times: np.ndarray,
    history: str,
    damaged: dict[int, str] | None = None,
) -> xr.Dataset:
    """Every variable but the time series, with CF attributes; ``found``: what
    :meth:`Results.locate` says of each case (by index); ``damaged``: the reason (by case
    index) of the cases whose file is damaged."""
    dims, shape, cases = study.dims, study.shape, study.cases

    def grid(fill: object, dtype: type) -> np.ndarray:
        return np.full(shape, fill, dtype=dtype)

    data: dict[str, np.ndarray] = {k: grid(np.nan, float) for k in (*METRICS, *SOLVER_STATS)}
    status = grid("missing", object)
    reason = grid("no complete case file", object)
    options = grid("", object)
    flat = {name: a.reshape(-1) for name, a in data.items()}  # views: written through
    flat_status, flat_reason, flat_options = (a.reshape(-1) for a in (status, reason, options))
    where = _flats(study)
    flat_files = np.empty(len(cases), dtype=object)
    flat_files[where] = [case_relpath(sc) for sc in cases]
    files = flat_files.reshape(shape)
    entries = [(i, x) for i, sc in enumerate(cases) if isinstance(x := found[sc.index], Entry)]
    # the ledger's records, a ledger file at a time (no Python per record)
    got = results.ledger.gather([e for _, e in entries])
    at = where[[i for i, _ in entries]]
    flat_status[at], flat_reason[at] = got["status"], got["reason"]
    for j, k in enumerate(METRICS):
        flat[k][at] = got["metrics"][:, j]
    for j, k in enumerate(SOLVER_STATS):
        flat[k][at] = got["stats"][:, j]
    versions = {v: json.loads(v) for v in set(got["versions"].tolist())}
    options_of = {v: _command_line(d.get("petsc_options")) for v, d in versions.items()}
    flat_options[at] = [options_of[v] for v in got["versions"].tolist()]
    # the case files read (cases without a record), and the damaged ones
    summaries = list(versions.values())
    for i, sc in enumerate(cases):
        s = found[sc.index]
        if isinstance(s, Entry):
            continue
        if s is None:
            if damaged and sc.index in damaged:
                flat_reason[where[i]] = f"damaged case file ({damaged[sc.index]})"
            continue
        flat_status[where[i]], flat_reason[where[i]] = s["status"], s["reason"]
        flat_options[where[i]] = _command_line(s["versions"].get("petsc_options"))
        summaries.append(s["versions"])
        for k in METRICS:
            flat[k][where[i]] = s["metrics"].get(k, math.nan)
        for k in SOLVER_STATS:  # absent from older records and case files: NaN
            v = s["solver"].get(k)
            flat[k][where[i]] = float(v) if isinstance(v, (int, float)) else math.nan

    coords: dict[str, Any] = {}
    for key, values in study.sweep.items():
        dim = key if study.combine == "product" else "case"
        arr = np.array(values, dtype=object if isinstance(values[0], str) else None)
        coords[key] = xr.Variable(dim, arr, parameter_attrs(key))
    if study.combine == "zip":
        coords["case"] = xr.Variable(
            "case", np.arange(len(cases)), {"long_name": "case number in the study"}
        )
    coords["t"] = xr.Variable(
        "t",
        times,
        {
            "units": "s",
            "long_name": "time since release",
            "comment": "k / fps up to t_end of every case, the union over the study",
        },
    )
    # the other resolved parameters: scalar when constant, else over the sweep's dimensions
    resolved = [sc.case.resolved() for sc in cases]
    for key in dict.fromkeys(k for r in resolved for k in r):  # atol_velocity: where given
        if key in study.sweep:
            continue
        vals = [r.get(key) for r in resolved]
        if vals.count(vals[0]) == len(vals):  # (count compares in C: 10^5 cases)
            coords[key] = xr.Variable((), _parameter_value(vals[0]), parameter_attrs(key))
        else:  # follows a swept key (k_contact defaults to k_c)
            arr = np.empty(shape, dtype=object)
            for sc, v in zip(cases, vals, strict=True):
                arr[_position(study, sc)] = _parameter_value(v)
            coords[key] = xr.Variable(dims, np.array(arr.tolist()), parameter_attrs(key))

    vars_: dict[str, Any] = {}
    for k, (units, long_name) in METRICS.items():
        vars_[k] = xr.Variable(dims, data[k], {"units": units, "long_name": long_name})
    vars_["status"] = xr.Variable(dims, status, {"long_name": "case status: ok, failed or missing"})
    vars_["reason"] = xr.Variable(dims, reason, {"long_name": "why a case failed"})
    for k, (units, long_name) in SOLVER_STATS.items():
        vars_[k] = xr.Variable(dims, data[k], {"units": units, "long_name": long_name})
    vars_["petsc_options"] = xr.Variable(dims, options, {"long_name": COMMAND_LINE_OPTIONS})
    vars_["case_file"] = xr.Variable(
        dims, files, {"long_name": "case file (netCDF-4), relative to the output folder"}
    )

    attrs: dict[str, Any] = {
        "Conventions": "CF-1.10, ACDD-1.3",
        "title": study.title,
        **metadata(study),
        "date_created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "history": history,
        "source": f"chaints {__version__}",
        "references": casefile.REFERENCES,
        "comment": PADDING,
        **_versions(summaries),
        "study_name": study.name,
        "combine": study.combine,
        "study": study.text,
    }
    return xr.Dataset(vars_, coords=coords, attrs=attrs)


def _command_line(stored: Any) -> str:
    """A case's recorded ``petsc_options`` as text; chaints 0.2.0's JSON list of arguments
    too, and ``"unknown"`` for a record that has none."""
    if not isinstance(stored, str):
        return "unknown"
    return options_text(parse_options(stored)) if stored.startswith("[") else stored


def parameter_attrs(key: str) -> dict[str, str]:
    """The netCDF attributes of a case key's variable in the dataset.

    Parameters
    ----------
    key
        A case key (:data:`chaints.schema.quantities.PARAMETERS`, or ``petsc``).

    Returns
    -------
    dict of str to str
        ``long_name``, ``units`` (text keys have none) and, for a key that may be null,
        a ``comment`` that NaN means null.
    """
    units, long_name = PETSC_OPTIONS if key == "petsc" else PARAMETERS[key]
    attrs = {"units": units, "long_name": long_name} if units else {"long_name": long_name}
    if key in NULLABLE:
        attrs["comment"] = "NaN: not set (null in the case)"
    return attrs


def _parameter_value(value: Any) -> Any:
    """A resolved case value as a netCDF value: None -> NaN, the petsc mapping -> JSON."""
    if value is None:
        return math.nan
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return value


def metadata(study: Study) -> dict[str, str]:
    """The dataset's ACDD attributes: the study's ``metadata:`` over the defaults.

    Parameters
    ----------
    study
        The study.

    Returns
    -------
    dict of str to str
        Defaults for ``summary`` (the study described), ``keywords``, ``license`` (not
        specified) and ``creator_name`` (the login name), overridden and extended by the
        study's ``metadata:``.
    """
    swept = (" x " if study.combine == "product" else ", ").join(study.sweep)
    try:
        login = getpass.getuser()
    except (KeyError, OSError):  # no user name in the environment nor the password database
        login = "unknown"
    defaults = {
        "summary": (
            "Phase metrics (fall time, whip, rebound, buckling, support force, wave speed), "
            "tip height and support tension against time of the free-falling U-folded chain "
            f"(discrete bead model of Markou et al. 2023): {len(study.cases)} cases over "
            f"{swept}, simulated with chaints on PETSc TS"
        ),
        "keywords": KEYWORDS,
        "license": "not specified (the study file's metadata: license: sets it)",
        "creator_name": login,
    }
    return {**defaults, **study.metadata}


def _versions(versions: Iterable[Mapping[str, Any]]) -> dict[str, str]:
    """Each of :data:`VERSION_KEYS` over the cases' versions ("; "-joined when they differ)."""
    seen: dict[str, set[str]] = {k: set() for k in VERSION_KEYS}
    for v in versions:
        for k in VERSION_KEYS:
            if v.get(k) is not None:
                seen[k].add(str(v[k]))
    return {k: "; ".join(sorted(v)) or "unknown" for k, v in seen.items()}


def _append_series(
    tmp: Path,
    study: Study,
    results: Results,
    found: dict,
    times: np.ndarray,
    coordinates: str,
) -> None:
    """Add ``tip_y`` and ``support_tension``, from the ledger and the case files.

    Each case's frames go to the grid times they equal exactly (:func:`frame_grid`). The
    arrays are chunked :data:`CASE_CHUNK` cases at a time and written a block of cases at
    a time (at most :data:`SERIES_BYTES` in memory): one compressed chunk per
    :data:`CASE_CHUNK` cases, not one per case, which made the dataset ten times slower.
    """
    shape = study.shape
    with netCDF4.Dataset(tmp, "a") as nc:
        chunks = [1] * (len(shape) - 1) + [min(CASE_CHUNK, shape[-1]), len(times)]
        var = {}
        for name, (units, long_name) in SERIES.items():
            v = nc.createVariable(
                name,
                "f8",
                (*study.dims, "t"),
                fill_value=np.nan,
                zlib=True,
                complevel=4,
                fletcher32=True,
                chunksizes=chunks,
            )
            v.units, v.long_name, v.comment = units, long_name, PADDING
            if coordinates:  # the scalar parameters apply to the series too (CF 5.7)
                v.coordinates = coordinates
            var[name] = v
        where = _flats(study).tolist()
        done = sorted(
            (where[i], sc) for i, sc in enumerate(study.cases) if found[sc.index] is not None
        )
        # blocks of whole rows of the trailing dimensions (one slab a write) when they fit
        row = math.prod(shape[1:])
        per_block = max(1, SERIES_BYTES // (8 * len(times) * len(SERIES)))
        unit = row if row <= per_block else CASE_CHUNK
        per_block = max(unit, per_block - per_block % unit)
        flats = [f for f, _ in done]
        for first in range(0, math.prod(shape), per_block):
            a, b = bisect_left(flats, first), bisect_left(flats, first + per_block)
            block = done[a:b]
            if block:
                size = min(per_block, math.prod(shape) - first)
                rows = _series_block(study, results, found, times, block, first, size)
                for name in SERIES:
                    _write_flat(var[name], shape, first, rows[name])


#: cases per chunk of the dataset's series (along the last dimension of the cases)
CASE_CHUNK = 64
#: bytes of series a dataset build holds in memory
SERIES_BYTES = 256 * 2**20


def _flats(study: Study) -> np.ndarray:
    """Each case's position in the dataset's arrays, flattened (C order), in case order."""
    if study.combine != "product":
        return np.arange(len(study.cases), dtype=np.int64)
    index = np.array([sc.sweep_index for sc in study.cases], dtype=np.int64).reshape(
        len(study.cases), len(study.shape)
    )
    return np.ravel_multi_index(tuple(index.T), study.shape).astype(np.int64)


def _series_block(
    study: Study,
    results: Results,
    found: dict,
    times: np.ndarray,
    block: list[tuple[int, StudyCase]],
    first: int,
    size: int,
) -> dict[str, np.ndarray]:
    """The series of the cases at flat positions ``first .. first + size`` (``block``: the
    done ones), NaN where a case has no frame: from the ledger, a file at a time, and from
    the case files of the cases it has no record of."""
    rows = {name: np.full((size, len(times)), np.nan) for name in SERIES}
    by_entry = [(f, sc, found[sc.index]) for f, sc in block if isinstance(found[sc.index], Entry)]
    for f, sc in block:
        if not isinstance(found[sc.index], Entry):
            data = _file_series(study, sc)
            if data["time"].size:
                pos = _grid_index(study, times, data["time"], [sc], [data["time"].size])
                for name in SERIES:
                    if name in data:
                        rows[name][f - first, pos] = data[name]
    entries = [e for _, _, e in by_entry]
    for which, lengths, data in results.ledger.gather_series(entries):
        if not lengths.sum():
            continue
        cases = [by_entry[i][1] for i in which]
        pos = _grid_index(study, times, data["time"], cases, lengths)
        at = np.repeat(np.array([by_entry[i][0] for i in which]) - first, lengths)
        for name in SERIES:
            rows[name][at, pos] = data[name]
    return rows


def _grid_index(
    study: Study,
    times: np.ndarray,
    t: np.ndarray,
    cases: list[StudyCase],
    lengths: Iterable[int],
) -> np.ndarray:
    """Where the frame times ``t`` (of ``cases``, ``lengths`` each) are in ``times``;
    ValueError naming the first case whose times are not on the grid."""
    pos = np.searchsorted(times, t)
    bad = pos >= len(times)
    bad[~bad] = times[pos[~bad]] != t[~bad]
    if bad.any():
        owner = np.repeat(np.arange(len(cases)), np.asarray(list(lengths)))
        sc = cases[int(owner[np.argmax(bad)])]
        raise ValueError(
            f"{case_path(study, sc)}: frame times are not k / fps up to t_end "
            f"(fps {sc.case.fps!r}, t_end {sc.case.t_end!r})"
        )
    return pos


def _write_flat(var: Any, shape: tuple[int, ...], first: int, rows: np.ndarray) -> None:
    """Write ``rows`` (one per case, flat positions ``first ..``) into ``var``: one slab when
    they are whole rows of the trailing dimensions, else one per run of cases that share
    their leading indices."""
    row = math.prod(shape[1:])
    if first % row == 0 and len(rows) % row == 0:
        lead = first // row
        var[lead : lead + len(rows) // row] = rows.reshape(-1, *shape[1:], rows.shape[-1])
        return
    last, i, end = shape[-1], first, first + len(rows)
    while i < end:
        lead, j = divmod(i, last)
        k = min(last - j, end - i)
        head = tuple(int(h) for h in np.unravel_index(lead, shape[:-1])) if len(shape) > 1 else ()
        var[head + (slice(j, j + k), slice(None))] = rows[i - first : i - first + k]
        i += k


def merge(
    output_dir: str | Path, *, history: str, study_file: str | Path | None = None
) -> tuple[Path, Study]:
    """Rebuild the dataset of the study in ``output_dir`` from its records and case files.

    What ``chaints merge`` does, after the slices of a job array or to refresh a dataset.
    Case files of chaints 0.1.0's flat layout are first moved into ``cases/<h>/``; the
    ledger is compacted afterwards (one file of the newest records, :meth:`Results.compact`).

    Parameters
    ----------
    output_dir
        A study's output folder.
    history
        The newest line of the dataset's ``history`` (the command,
        :func:`chaints._util.provenance.history_line`), on top of the replaced dataset's.
    study_file
        The study file; default: the one the folder stores, ``study.json``
        (:func:`chaints.store.folder.read_study`).

    Returns
    -------
    tuple of (pathlib.Path, chaints.schema.study.Study)
        The dataset written (:func:`build`) and the study it is of.

    Raises
    ------
    chaints.errors.InputError
        ``output_dir`` is not a study's output folder, or the study file is bad.
    chaints._util.atomicfile.WriteError
        The disk refused the dataset.
    """
    adopt_flat_layout(output_dir)
    study = read_study(output_dir, study_file)
    return build(study, history=history, compact=True), study
