"""The netCDF-4 layout of one case (docs/case.md, its layout): write it atomically, read it back.

A case file is netCDF-4 (HDF5 underneath, written with h5netcdf): the
dimensions ``t`` (frames), ``node``, ``element`` and ``component`` (x, y)
are dimension scales with coordinate variables, attached to every array, so
netCDF-C, h5netcdf and xarray see named dimensions. The metrics, the
resolved parameters and the per-element values the kernels used are scalar
variables with ``units`` and ``long_name`` in the groups ``/metrics``,
``/parameters`` and ``/model``; the solver's statistics are ``/solver``'s
attributes. The time coordinate is ``t``, not ``time``: CF tools take a
coordinate named time for a calendar time.

A file is built in memory, then written to a temporary name in the same
folder and renamed into place after it is closed, so a file under its final
name is always complete; ``/`` carries ``complete = 1`` as the last thing
written. HDF5 itself never writes to the disk: a full or read-only disk is
one :class:`chaints._util.atomicfile.WriteError` (``cannot write <file>: No space
left on device``), never HDF5's error stack. Layout 1 files (plain HDF5,
scalars as attributes) are still read.

Every numeric array carries HDF5's Fletcher-32 checksum (chunked storage), so
any HDF5 reader (h5py, netCDF-C, xarray) refuses damaged data rather than
return it; :func:`damage` reads every array to find out (the 0-d scalars,
the attributes and the two-string ``component`` coordinate, which HDF5 cannot
filter, are not covered). Files written before the checksums are read as
they are, and checked as far as their compression allows.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5netcdf
import h5py
import numpy as np

from .._util.atomicfile import write_bytes
from .._util.provenance import history_line, prepend
from .._version import __version__
from ..schema.quantities import METRICS, PARAMETERS

#: the layout written (root attribute ``layout_version``); layout 1 is still read
LAYOUT_VERSION = 2
#: the root attribute ``Conventions``
CONVENTIONS = "CF-1.10"
#: the root attribute ``references``: the paper whose model runs
REFERENCES = "Markou et al., Int. J. Non-Linear Mech. (2023), doi:10.1016/j.ijnonlinmec.2022.104257"

#: array path -> (units, long_name, dimensions)
DATASETS = {
    "t": ("s", "time since release", ("t",)),
    "nodes/position": ("m", "node positions", ("t", "node", "component")),
    "nodes/velocity": ("m s-1", "node velocities", ("t", "node", "component")),
    "tip/position": ("m", "tip P position", ("t", "component")),
    "tip/velocity": ("m s-1", "tip P velocity", ("t", "component")),
    "tip/acceleration": ("m s-2", "tip P acceleration from the model forces", ("t", "component")),
    "support/force": ("N", "force of the chain on the support O", ("t", "component")),
    "energy/kinetic": ("J", "kinetic energy", ("t",)),
    "energy/gravity": ("J", "gravitational potential energy", ("t",)),
    "energy/axial": ("J", "axial elastic energy", ("t",)),
    "energy/bending": ("J", "bending elastic energy", ("t",)),
    "energy/dissipated": ("J", "work dissipated by dashpots and drag since release", ("t",)),
    "elements/tension": ("N", "axial force of each element, tension positive", ("t", "element")),
    "wave/front": ("m", "arc length from the tip to the transverse wave front", ("t",)),
}
#: the coordinate variables of the index dimensions -> long_name
INDEX_COORDS = {
    "node": "node index: 0 the support O, NE the tip P",
    "element": "element index: element e joins nodes e and e + 1",
}
_STRING = h5py.string_dtype()
_LAYOUT_1 = {"t": "time"}  # array paths that layout 1 named differently


@dataclass(frozen=True)
class Written:
    """A case file :func:`write` wrote: where, and the sha256 of its bytes (hex).

    The digest comes from the image in memory, so it costs no read; the ledger keeps
    it and ``chaints verify`` compares the file with it (:func:`damage`).
    """

    path: Path
    digest: str


def digest_of(data: bytes | memoryview) -> str:
    """The sha256 (hex) of a case file's bytes, as :class:`Written` and the ledger keep it."""
    return hashlib.sha256(data).hexdigest()


def encode_attr(value: Any) -> Any:
    """A value as an HDF5/netCDF attribute: None -> "none", bool -> 0/1, containers -> JSON.

    Parameters
    ----------
    value
        A case key's value, a solver statistic or a root attribute.

    Returns
    -------
    Any
        ``value`` itself when HDF5 stores it as it is (numbers, text).
    """
    if value is None:
        return "none"
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True)
    return value


def write(
    path: str | Path,
    *,
    params: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    metrics: Mapping[str, float],
    solver: Mapping[str, Any],
    status: str,
    reason: str,
    extra_attrs: Mapping[str, Any] | None = None,
    effective: Mapping[str, Any] | None = None,
    notes: list[str] | None = None,
    history: str | None = None,
) -> Written:
    """Write one case file, atomically: under its final name only when complete.

    The root attribute ``history`` is ``history`` on top of the lines of the file it
    replaces (:func:`stored_history`): a recomputed case keeps its audit trail.

    Parameters
    ----------
    path
        The case file to write; its folder must exist.
    params
        The resolved case (``Case.resolved()``), to ``/parameters``.
    arrays
        Array path of :data:`DATASETS` -> array (``t`` first; empty for a run without
        frames). The dimensions' sizes come from ``t`` and ``params["n_elements"]``.
    metrics
        Metric name -> value (:data:`chaints.schema.quantities.METRICS`), to ``/metrics``.
    solver
        Solver statistics and reasons, to ``/solver``'s attributes.
    status, reason
        ``"ok"`` or ``"failed"``, and why; root attributes.
    extra_attrs
        More root attributes (versions, the case hash, a sweep's bookkeeping).
    effective
        The per-element values the kernels used (``Case.model_params()``), to ``/model``.
    notes
        The phases the run did not reach, ``/metrics``'s attribute ``notes``.
    history
        The newest line of ``history``: the command that ran the case
        (:func:`chaints._util.provenance.history_line`, its default).

    Returns
    -------
    Written
        ``path`` and the sha256 of the bytes written there.

    Raises
    ------
    chaints._util.atomicfile.WriteError
        The disk refused the file (full, read-only); nothing is left under ``path``.
    """
    path = Path(path)
    lines = prepend(history or history_line(), stored_history(path))
    buf = io.BytesIO()
    with h5netcdf.File(buf, "w") as nc:
        nc.attrs.update(
            {
                "Conventions": CONVENTIONS,
                "title": _title(params),
                "history": lines,
                "source": f"chaints {__version__}",
                "references": REFERENCES,
                "layout_version": LAYOUT_VERSION,
                **{k: encode_attr(v) for k, v in (extra_attrs or {}).items()},
                "status": status,
                "reason": reason,
            }
        )
        if arrays:
            _write_arrays(nc, arrays, int(params["n_elements"]))
        _write_scalars(nc, "parameters", params, PARAMETERS)
        if effective:
            _write_scalars(nc, "model", effective, PARAMETERS)
        mg = _write_scalars(nc, "metrics", {k: float(v) for k, v in metrics.items()}, METRICS)
        mg.attrs["notes"] = "\n".join(notes or [])
        nc.create_group("solver").attrs.update({k: encode_attr(v) for k, v in solver.items()})
        nc.attrs["complete"] = 1
    image = buf.getbuffer()
    return Written(write_bytes(path, image), digest_of(image))


def stored_history(path: str | Path) -> str | None:
    """The ``history`` attribute of the netCDF-4 (HDF5) file at ``path``: a case file, a
    dataset or a fit's report; None when there is no file, or it cannot be read.

    Parameters
    ----------
    path
        The file about to be replaced.

    Returns
    -------
    str or None
        Its history lines, newest first.
    """
    if not Path(path).exists():
        return None
    try:
        with h5py.File(path, "r") as h5:
            value = _plain(h5.attrs.get("history"))
    except (OSError, ValueError, KeyError, RuntimeError):
        return None  # damaged: what it said is lost with it
    return value if isinstance(value, str) and value else None


def _title(params: Mapping[str, Any]) -> str:
    keys = ("opening", "n", "n_elements")
    return "chaints case: " + ", ".join(f"{k} = {params[k]:g}" for k in keys if k in params)


def _write_arrays(nc: h5netcdf.File, arrays: Mapping[str, np.ndarray], ne: int) -> None:
    frames = len(arrays["t"])
    nc.dimensions.update({"t": frames, "node": ne + 1, "element": ne, "component": 2})
    for dim, long_name in INDEX_COORDS.items():
        size = nc.dimensions[dim].size
        v = nc.create_variable(dim, (dim,), "i4", data=np.arange(size), fletcher32=True)
        v.attrs.update({"long_name": long_name, "units": "1"})
    v = nc.create_variable(
        "component", ("component",), _STRING, data=np.array(["x", "y"], dtype=object)
    )
    v.attrs["long_name"] = "vector component: x horizontal, y up"
    for name, data in arrays.items():
        units, long_name, dims = DATASETS[name]
        data = np.asarray(data, dtype=float)
        v = nc.create_variable(
            name,
            dims,
            float,
            data=data,
            compression="gzip" if data.size > 4096 else None,
            fletcher32=True,
        )
        v.attrs.update({"units": units, "long_name": long_name})


def _write_scalars(
    nc: h5netcdf.File, group: str, values: Mapping[str, Any], table: Mapping[str, tuple[str, str]]
) -> h5netcdf.Group:
    """0-d variables, each with units and long_name; strings (and None as "none") as text."""
    g = nc.create_group(group)
    for key, value in values.items():
        value = encode_attr(value)
        if isinstance(value, str):
            v = g.create_variable(key, (), _STRING, data=np.array(value, dtype=object))
        else:
            v = g.create_variable(key, (), np.asarray(value).dtype, data=value)
        units, long_name = table.get(key, ("", key))
        if units:
            v.attrs["units"] = units
        v.attrs["long_name"] = long_name
    return g


def complete_summary(path: str | Path) -> dict[str, Any] | None:
    """:func:`read_summary` of a case file closed after writing; None if absent or unreadable.

    Parameters
    ----------
    path
        A case file.

    Returns
    -------
    dict or None
        As :func:`read_summary`, or None when the file is missing, unreadable or lacks
        ``complete = 1``.
    """
    try:
        s = read_summary(path)
    except (OSError, KeyError, ValueError):
        return None
    return s if int(s["attrs"].get("complete", 0)) == 1 else None


def damage(path: str | Path, digest: str | None = None) -> str | None:
    """Why the case file at ``path`` cannot be trusted, or None when it is intact.

    Verifies the Fletcher-32 checksum of every stored chunk of every array
    against the chunk's bytes as stored (:func:`fletcher32`; no inflating, so
    a case file of NE = 100 takes milliseconds), and with ``digest`` the sha256
    of the whole file, which covers what Fletcher-32 cannot (the 0-d metrics and
    parameters, the attributes). Arrays without the checksum (files written
    before it) cannot be verified and are taken as they are.

    Parameters
    ----------
    path
        A case file.
    digest
        The sha256 (hex) the file had when written (:class:`Written`, the ledger's
        record), if known.

    Returns
    -------
    str or None
        ``"digest"`` when the file's bytes are not those written, ``"checksum"`` when a
        chunk fails its checksum, ``"incomplete"`` when
        ``complete`` is not 1, ``"unreadable: ..."`` when HDF5 cannot open the file or its
        structure, ``"missing"`` when it is absent; None when it is intact.
    """
    path = Path(path)
    if not path.exists():
        return "missing"
    try:
        with h5py.File(path, "r") as h5:
            if _plain(h5.attrs.get("complete", 0)) != 1:
                return "incomplete"
            # the arrays by name: walking every object (the scalars too) costs more
            names = (*DATASETS, *INDEX_COORDS, *_LAYOUT_1.values())
            datasets = [h5[n] for n in names if n in h5 and _is_array(h5[n])]
            chunks = []
            for ds in datasets:
                if ds.fletcher32:
                    dcpl = ds.id.get_create_plist()
                    filters = [dcpl.get_filter(i)[0] for i in range(dcpl.get_nfilters())]
                    bit = 1 << filters.index(h5py.h5z.FILTER_FLETCHER32)  # set: chunk skipped it
                    ds.id.chunk_iter(lambda info, bit=bit: chunks.append((bit, info)))
            if "component" in h5 and [_plain(c) for c in h5["component"][()]] != ["x", "y"]:
                return "unreadable data in /component"
        with open(path, "rb") as fh:
            data = fh.read()
        if digest and digest_of(data) != digest:
            return "digest"
        for bit, info in chunks:
            raw = memoryview(data)[info.byte_offset : info.byte_offset + info.size]
            if len(raw) != info.size or (not info.filter_mask & bit and not fletcher32(raw)):
                return "checksum"
    except (OSError, ValueError, RuntimeError, KeyError) as err:
        return f"unreadable: {_first_line(err)}"
    return None


def fletcher32(raw: bytes | memoryview) -> bool:
    """True when the last 4 bytes of the stored chunk ``raw`` are the Fletcher-32 checksum
    of the rest, as HDF5's filter computes it (16-bit big-endian words, sums modulo
    65535, stored little-endian; also HDF5's old byte-swapped form).

    Parameters
    ----------
    raw
        One chunk as stored in the file, its checksum last.

    Returns
    -------
    bool
        Whether the checksum matches.
    """
    if len(raw) < 4:
        return False
    body, stored = raw[:-4], int.from_bytes(raw[-4:], "little")
    n = len(body)
    words = np.frombuffer(body[: n - n % 2], dtype=">u2").astype(float)
    if n % 2:
        words = np.append(words, float(body[-1] << 8))
    # sum1 = sum w_i, sum2 = sum (m - i) w_i, in blocks whose float sums stay exact (< 2**53)
    sum1 = sum2 = 0
    for start in range(0, words.size, _BLOCK):
        w = words[start : start + _BLOCK]
        s1 = int(w.sum())
        s2 = w.size * s1 - int((_INDEX[: w.size] * w).sum())  # (BLAS dot: slower, threads)
        sum2 += s2 + s1 * (words.size - start - w.size)
        sum1 += s1
    sum1, sum2 = sum1 % 65535, sum2 % 65535
    for value in (stored, _swap16(stored)):  # HDF5 < 1.6.5 wrote the bytes of each half swapped
        if (value & 0xFFFF) % 65535 == sum1 and (value >> 16) % 65535 == sum2:
            return True
    return False


_BLOCK = 1 << 17  # words: 65535 * BLOCK**2 / 2 < 2**53
_INDEX = np.arange(_BLOCK, dtype=float)


def _swap16(value: int) -> int:
    b = value.to_bytes(4, "little")
    return int.from_bytes(bytes([b[1], b[0], b[3], b[2]]), "little")


def _is_array(obj: Any) -> bool:
    return isinstance(obj, h5py.Dataset) and obj.ndim > 0


def _first_line(err: BaseException) -> str:
    return (str(err).splitlines() or [type(err).__name__])[0]


def read_summary(path: str | Path) -> dict[str, Any]:
    """Parameters, status, reason, metrics, solver statistics, notes; no trajectories.

    Parameters
    ----------
    path
        A case file, of layout 2 or 1.

    Returns
    -------
    dict
        ``params`` (case key -> value, None for unset), ``status``, ``reason``,
        ``metrics`` (name -> float), ``solver`` (statistic -> value), ``notes`` (list of
        str) and ``attrs`` (the root attributes).

    Raises
    ------
    OSError, KeyError
        The file is missing, not HDF5, or lacks a group of the layout.
    """
    with h5py.File(path, "r") as h5:
        attrs = {k: _plain(v) for k, v in h5.attrs.items() if not k.startswith("_")}
        metrics = {k: float(v) for k, v in _scalars(h5["metrics"]).items()}
        params = _scalars(h5["parameters"]) if "parameters" in h5 else attrs  # layout 1
        notes = _plain(h5["metrics"].attrs.get("notes", ""))
        solver = {k: _plain(v) for k, v in h5["solver"].attrs.items()}
    return {
        "params": {k: params[k] for k in PARAMETERS if k in params},
        "status": attrs.get("status", "unknown"),
        "reason": attrs.get("reason", ""),
        "metrics": metrics,
        "solver": solver,
        "notes": [line for line in notes.split("\n") if line],
        "attrs": attrs,
    }


def read_arrays(path: str | Path, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Arrays of the layout by path; paths absent from the file are left out.

    Parameters
    ----------
    path
        A case file, of layout 2 or 1.
    names
        Array paths of :data:`DATASETS` (all when None).

    Returns
    -------
    dict of str to numpy.ndarray
        Array path -> array; a failed case without frames has none.
    """
    with h5py.File(path, "r") as h5:
        found = {n: _LAYOUT_1.get(n, n) if n not in h5 else n for n in (names or DATASETS)}
        return {n: h5[p][()] for n, p in found.items() if p in h5}


#: the arrays :func:`series` is made from
SERIES_ARRAYS = ("t", "tip/position", "support/force")


def series(arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The time series a sweep's ledger and dataset carry, from a case's arrays.

    Parameters
    ----------
    arrays
        Array path -> array, as :func:`read_arrays` gives them (:data:`SERIES_ARRAYS`).

    Returns
    -------
    dict of str to numpy.ndarray
        ``time`` (always; empty without frames), ``tip_y`` and ``support_tension``
        (``|F_O|``); those whose arrays are absent are left out.
    """
    out = {"time": np.asarray(arrays.get("t", np.zeros(0)))}
    if "tip/position" in arrays:
        out["tip_y"] = arrays["tip/position"][:, 1]
    if "support/force" in arrays:
        force = arrays["support/force"]
        out["support_tension"] = np.hypot(force[:, 0], force[:, 1])
    return out


def _scalars(group: h5py.Group) -> dict[str, Any]:
    """A group's scalar variables (layout 2) and attributes (layout 1) by name."""
    out = {k: _plain(v) for k, v in group.attrs.items() if k not in ("units", "notes")}
    out.update(
        {k: _plain(v[()]) for k, v in group.items() if isinstance(v, h5py.Dataset) and v.ndim == 0}
    )
    return out


def _plain(value: Any) -> Any:
    """The inverse of :func:`encode_attr` for scalars (JSON strings stay strings)."""
    if isinstance(value, np.ndarray) and value.size == 1:  # netCDF attributes are vectors
        value = value.reshape(())[()]
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    if value == "none":
        return None
    if isinstance(value, float) and math.isnan(value):
        return value
    return value
