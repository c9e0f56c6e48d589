"""Load case files (chaints.store.casefile layout) and sweep datasets (netCDF) for plotting.

Every failure a user can cause (missing file, a file of the wrong kind, a
dataset without the variable or dimension a figure needs) is raised as
:class:`chaints.errors.InputError` with a one-line message, which the CLI
turns into exit status 2.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..errors import InputError
from ..schema.quantities import METRICS, PARAMETERS
from ..store import casefile
from ..store.folder import check_intact

#: case-file datasets the figures use
_CASE_ARRAYS = (
    "t",
    "nodes/position",
    "nodes/velocity",
    "tip/position",
    "tip/velocity",
    "tip/acceleration",
    "support/force",
    "energy/kinetic",
    "energy/gravity",
    "energy/axial",
    "energy/bending",
    "energy/dissipated",
    "elements/tension",
    "wave/front",
)


@dataclass
class CaseData:
    """One case file, read whole: arrays by layout name plus parameters and metrics;
    ``notes`` say which phases the run did not reach."""

    path: Path
    arrays: dict[str, np.ndarray]
    params: dict[str, Any]
    metrics: dict[str, float]
    status: str
    reason: str
    label: str = ""
    attrs: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise InputError(f"{self.path}: case file has no dataset '/{name}'") from None

    @property
    def time(self) -> np.ndarray:
        """The frame times (the array ``t``)."""
        return self["t"]

    def param(self, key: str) -> float:
        try:
            return float(self.params[key])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{self.path}: case file has no numeric attribute '{key}'") from None

    @property
    def length(self) -> float:
        return self.param("length")

    @property
    def g(self) -> float:
        return self.param("g")

    @property
    def mass(self) -> float:
        return self.param("mass")

    @property
    def opening(self) -> float:
        return self.param("opening")

    @property
    def t_ff(self) -> float:
        """Free-fall time over L, sqrt(2 L / g)."""
        return math.sqrt(2.0 * self.length / self.g)

    def metric(self, name: str) -> float:
        return float(self.metrics.get(name, math.nan))


def _check_exists(path: Path) -> None:
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(
            f"{path}: is a folder, expected a case file (.h5) or a sweep dataset (.nc)"
        )


def kind_of(path: str | Path) -> str:
    """'case' for a chaints case file, 'dataset' for a sweep dataset (netCDF); else InputError."""
    path = Path(path)
    _check_exists(path)
    try:
        with h5py.File(path, "r") as h5:
            if "metrics" in h5:  # a group of every case file, failed ones too
                return "case"
            if "_NCProperties" in h5.attrs or path.suffix == ".nc":
                return "dataset"
    except OSError:
        if path.suffix == ".nc":  # netCDF classic (not HDF5-based)
            return "dataset"
        raise InputError(f"{path}: not an HDF5 case file nor a netCDF sweep dataset") from None
    raise InputError(
        f"{path}: HDF5 file is neither a chaints case file (no /metrics) nor a netCDF sweep dataset"
    )


def load_case(path: str | Path) -> CaseData:
    """Read one case file; InputError when it is missing, incomplete or not a case file."""
    path = Path(path)
    if kind_of(path) != "case":
        raise InputError(f"{path}: is a sweep dataset; this figure needs case files (.h5)")
    check_intact(path)  # a damaged file is refused, not drawn
    try:
        summary = casefile.read_summary(path)
        arrays = casefile.read_arrays(path, list(_CASE_ARRAYS))
    except (OSError, KeyError) as err:
        raise InputError(f"{path}: cannot read case file: {err}") from None
    if "t" not in arrays or "nodes/position" not in arrays:
        raise InputError(f"{path}: case file has no /t or /nodes/position")
    if int(summary["attrs"].get("complete", 0)) != 1:
        raise InputError(f"{path}: case file is incomplete (still being written or interrupted)")
    return CaseData(
        path=path,
        arrays=arrays,
        params=summary["params"],
        metrics=summary["metrics"],
        status=str(summary["status"]),
        reason=str(summary["reason"]),
        attrs=summary["attrs"],
        notes=summary["notes"],
    )


def load_cases(paths: Sequence[str | Path], labels: Sequence[str] | None = None) -> list[CaseData]:
    """Read several case files and give each a legend label (see :func:`case_labels`)."""
    if not paths:
        raise InputError("no input files given")
    cases = [load_case(p) for p in paths]
    if labels:
        if len(labels) != len(cases):
            raise InputError(f"--label given {len(labels)} times for {len(cases)} inputs")
        for c, lab in zip(cases, labels, strict=True):
            c.label = lab
    else:
        for c, lab in zip(cases, case_labels(cases), strict=True):
            c.label = lab
    return cases


def format_value(key: str, value: Any) -> str:
    """'opening = 0.045 m' style text for a case key or a metric."""
    units = PARAMETERS.get(key, METRICS.get(key, ("", "")))[0]
    if isinstance(value, float):
        shown = f"{value:.4g}"
    else:
        shown = str(value)
    symbol = SYMBOLS.get(key, key)
    return f"{symbol} = {shown}" + (f" {units_text(units)}" if units and units != "1" else "")


#: short symbols used in labels (paper notation)
SYMBOLS = {
    "opening": "$d_o$",
    "n": "$n$",
    "n_elements": "NE",
    "length": "$L$",
    "mass": "$M$",
    "gap": "$d_{max}$",
    "k_d": "$k_d$",
    "c_c": "$c_c$",
    "c_d": "$c_d$",
    "g": "$g$",
}


def units_text(units: str) -> str:
    """CF units ('m s-2') as matplotlib text ('m s$^{-2}$'); '1' means dimensionless."""
    if units in ("", "1"):
        return ""
    out = []
    for part in units.split():
        base = part.rstrip("-0123456789")
        power = part[len(base) :]
        out.append(f"{base}$^{{{power}}}$" if power else base)
    return " ".join(out)


def case_labels(cases: Sequence[CaseData]) -> list[str]:
    """Labels naming the case keys that differ between ``cases`` (file stem if none do)."""
    if len(cases) == 1:
        c = cases[0]
        coords = c.attrs.get("sweep_coords")  # a case file of a sweep: its swept values
        if isinstance(coords, str) and coords.startswith("{"):
            try:
                return [", ".join(format_value(k, v) for k, v in json.loads(coords).items())]
            except (ValueError, AttributeError):
                pass
        return [
            f"{c.path.stem} ({format_value('opening', c.params.get('opening'))})"
            if "opening" in c.params
            else c.path.stem
        ]
    differing = [
        k
        for k in PARAMETERS
        if k not in ("fps", "t_end", "max_wall", "max_steps")
        and len({repr(c.params.get(k)) for c in cases}) > 1
    ]
    if not differing:
        return [c.path.stem for c in cases]
    return [", ".join(format_value(k, c.params.get(k)) for k in differing) for c in cases]


# ---------------------------------------------------------------- sweep datasets


def load_dataset(path: str | Path):
    """Open a sweep dataset (netCDF) as an :class:`xarray.Dataset`, loaded into memory."""
    import xarray as xr

    path = Path(path)
    if kind_of(path) != "dataset":
        raise InputError(f"{path}: is a case file; this figure needs a sweep dataset (.nc)")
    try:
        with xr.open_dataset(path) as ds:
            return ds.load()
    except (OSError, ValueError) as err:
        raise InputError(f"{path}: cannot read sweep dataset: {str(err).splitlines()[0]}") from None


def require_var(ds, name: str, path: str | Path = "dataset"):
    """``ds[name]``, or InputError naming the variables the dataset does have."""
    if name not in ds.data_vars:
        have = ", ".join(sorted(str(v) for v in ds.data_vars)) or "none"
        raise InputError(f"{path}: dataset has no variable '{name}' (it has: {have})")
    return ds[name]


def swept_dims(da) -> list[str]:
    """The swept dimensions of a metric variable (every dimension but 't')."""
    return [str(d) for d in da.dims if d != "t"]


def select(ds, selections: dict[str, str] | None, path: str | Path = "dataset"):
    """Reduce ``ds`` with KEY=VALUE selections (nearest coordinate value)."""
    for key, text in (selections or {}).items():
        if key not in ds.dims:
            raise InputError(
                f"{path}: --select {key}=...: dataset has no dimension '{key}' "
                f"(it has: {', '.join(map(str, ds.dims))})"
            )
        coord = ds[key]
        try:
            value: Any = float(text) if coord.dtype.kind in "fiu" else text
        except ValueError:
            raise InputError(f"--select {key}={text}: value must be a number") from None
        ds = ds.sel({key: value}, method="nearest" if coord.dtype.kind in "fiu" else None)
    return ds


def param_float(ds, key: str) -> float | None:
    """A parameter the cases share (a scalar coordinate) as a float; None when it is
    swept, varies with a swept key, is absent or is not a number."""
    if key not in ds.coords or ds[key].ndim or ds[key].dtype.kind not in "fiu":
        return None
    return float(ds[key])


#: short axis texts for the keys and metrics most often plotted (long_name otherwise)
SHORT = {
    "fall_ratio": "fall ratio $t_{fall}/t_{ff}$",
    "t_fall": "fall time $t_{fall}$",
    "t_vmax": "time of peak tip speed",
    "v_tip_max": "peak tip speed",
    "tension_max": "peak support force $|F_O|$",
    "tension_ratio": "peak $|F_O|/(Mg)$",
    "t_whip_start": "whip start $t_{whip,start}$",
    "t_whip_end": "whip end $t_{whip,end}$",
    "whip_duration": "whip duration $t_{whip,end}-t_{whip,start}$",
    "a_tip_max": "peak tip acceleration",
    "lead_over_free_fall": "lead over free fall / L",
    "t_rebound_apex": "time of the rebound apex",
    "rebound_height": "rebound height",
    "t_buckling": "buckling onset $t_{buckling}$",
    "buckling_position": "buckle position from the tip",
    "buckling_amplitude": "buckle amplitude",
    "buckling_wavelength": "buckle wavelength",
    "wave_speed": "wave front speed $c$",
    "wave_speed_tension": "wave speed $\\sqrt{N/\\mu}$ (eq. 24)",
    "dissipated_fraction": "dissipated fraction at $t_{fall}$",
    "energy_error": "energy closure error",
    "y_tip_min": "lowest tip height",
    "opening": "opening $d_o$",
    "n": "dissipation exponent $n$",
    "n_elements": "number of elements NE",
    "gap": "gap $d_{max}$",
    "length": "length $L$",
    "k_d": "axial dashpot $k_d$",
    "c_c": "bending stiffness $c_c$",
    "c_d": "rotational dashpot $c_d$",
}


def axis_label(ds_or_da, key: str) -> str:
    """'short name [units]' for a coordinate or variable, falling back on long_name."""
    known = key in getattr(ds_or_da, "coords", {}) or key in getattr(ds_or_da, "data_vars", {})
    obj = ds_or_da[key] if known else None
    units = None
    long_name = None
    if obj is not None:
        units = obj.attrs.get("units")
        long_name = obj.attrs.get("long_name")
    table = PARAMETERS.get(key) or METRICS.get(key) or ("", key)
    units = table[0] if units is None else units
    long_name = SHORT.get(key) or long_name or table[1] or key
    u = units_text(str(units))
    return f"{long_name} [{u}]" if u else f"{long_name} [–]"
