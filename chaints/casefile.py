"""The HDF5 layout of one case (README, 'Case file layout'): write it atomically, read it back.

A file is written to a temporary name in the same folder and renamed into
place after it is closed, so a file under its final name is always
complete; ``/`` carries ``complete = 1`` as the last thing written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .atomicfile import atomic_path
from .quantities import METRICS, PARAMETERS

LAYOUT_VERSION = 1

#: dataset path -> (units, long_name)
DATASETS = {
    "time": ("s", "time since release"),
    "nodes/position": ("m", "node positions (frame, node, [x, y])"),
    "nodes/velocity": ("m s-1", "node velocities (frame, node, [x, y])"),
    "tip/position": ("m", "tip P position"),
    "tip/velocity": ("m s-1", "tip P velocity"),
    "tip/acceleration": ("m s-2", "tip P acceleration from the model forces"),
    "support/force": ("N", "force of the chain on the support O"),
    "energy/kinetic": ("J", "kinetic energy"),
    "energy/gravity": ("J", "gravitational potential energy"),
    "energy/axial": ("J", "axial elastic energy"),
    "energy/bending": ("J", "bending elastic energy"),
    "energy/dissipated": ("J", "work dissipated by dashpots and drag since release"),
    "elements/tension": ("N", "axial force of each element (frame, element), tension positive"),
    "wave/front": ("m", "arc length from the tip to the transverse wave front, from t_whip_start"),
}


def encode_attr(value: Any) -> Any:
    """A value as an HDF5/netCDF attribute: None -> "none", bool -> 0/1, containers -> JSON."""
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
) -> Path:
    """Write one case file; ``arrays`` maps dataset names of the layout to arrays.

    ``params`` (the case as given) go to ``/``'s attributes, ``effective`` (the
    per-element values the kernels used, ``Case.model_params()``) to ``/model``'s;
    ``notes`` (what the run did not reach) to ``/metrics``' attribute ``notes``.
    """
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        h5.attrs["layout_version"] = LAYOUT_VERSION
        for key, value in {**params, **(extra_attrs or {})}.items():
            h5.attrs[key] = encode_attr(value)
        h5.attrs["status"] = status
        h5.attrs["reason"] = reason
        for name, data in arrays.items():
            ds = h5.create_dataset(
                name,
                data=np.asarray(data, dtype=float),
                compression="gzip" if np.size(data) > 4096 else None,
            )
            ds.attrs["units"], ds.attrs["long_name"] = DATASETS[name]
        if effective:
            h5.create_group("model").attrs.update({k: encode_attr(v) for k, v in effective.items()})
        h5.create_group("solver").attrs.update({k: encode_attr(v) for k, v in solver.items()})
        mg = h5.create_group("metrics")
        for name, value in metrics.items():
            mg.attrs[name] = float(value)
        mg.attrs["units"] = json.dumps({k: METRICS[k][0] for k in metrics})
        mg.attrs["notes"] = "\n".join(notes or [])
        h5.attrs["complete"] = 1
    return path


def complete_summary(path: str | Path) -> dict[str, Any] | None:
    """:func:`read_summary` of a case file closed after writing; None if absent or unreadable."""
    try:
        s = read_summary(path)
    except (OSError, KeyError, ValueError):
        return None
    return s if int(s["attrs"].get("complete", 0)) == 1 else None


def read_summary(path: str | Path) -> dict[str, Any]:
    """Parameters, status, reason, metrics and solver statistics; no trajectories."""
    with h5py.File(path, "r") as h5:
        attrs = {k: _plain(v) for k, v in h5.attrs.items()}
        metrics = {
            k: float(v) for k, v in h5["metrics"].attrs.items() if k not in ("units", "notes")
        }
        notes = _plain(h5["metrics"].attrs.get("notes", ""))
        solver = {k: _plain(v) for k, v in h5["solver"].attrs.items()}
    return {
        "params": {k: attrs[k] for k in PARAMETERS if k in attrs},
        "status": attrs.get("status", "unknown"),
        "reason": attrs.get("reason", ""),
        "metrics": metrics,
        "solver": solver,
        "notes": [line for line in notes.split("\n") if line],
        "attrs": attrs,
    }


def read_arrays(path: str | Path, names: list[str] | None = None) -> dict[str, np.ndarray]:
    """Datasets of the layout by name (all when ``names`` is None); names absent from the
    file (a failed case has no trajectories) are left out."""
    with h5py.File(path, "r") as h5:
        return {n: h5[n][()] for n in (names or DATASETS) if n in h5}


def _plain(value: Any) -> Any:
    """The inverse of :func:`encode_attr` for scalars (JSON strings stay strings)."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    if value == "none":
        return None
    if isinstance(value, float) and math.isnan(value):
        return value
    return value
