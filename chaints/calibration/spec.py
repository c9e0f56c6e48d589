"""The fit file schema: a base case, a filmed track, the parameters to fit and their bounds.

A fit file (YAML) is a mapping::

    title: free text (optional)
    base: paper_T2.yaml              # a case file's path, or a mapping of case keys
    track: t2_track.csv              # CSV with a header row: t, y and optional x (s, m)
    fit:                             # model key (or t_offset) -> {min, max[, log]}
      c_d: {min: 1.0e-5, max: 1.0e-3, log: true}    # log: scale parameters
      n: {min: 0.0, max: 1.0}
      t_offset: {min: -0.005, max: 0.005}           # the film's time of the release, s
    window: [0.0, 0.45]              # film times to fit, s (default: the whole track)
    sigma: 1.58e-3                   # position noise, m (optional; else estimated)
    t_offset: 0.0                    # when not fitted: its fixed value (default 0)
    design: {n: 8, seed: 0}          # the Latin hypercube the fit starts from
    output: fit_t2                   # folder (default: next to the fit file, named after it)

The track is in the model's frame (:mod:`chaints.calibration.track`). Its CSV may have
``#`` comment lines and other columns (a frame number, say), which are
ignored. The case's ``t_end`` is set to cover the window for every
``t_offset`` in its bounds, and ``stop_after_fall`` is dropped. Everything is
checked before anything runs; every error is one :class:`InputError` line
naming the key, the value and what is allowed. Relative paths are taken
from the fit file's folder.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._util.yamlfile import read_yaml_text
from ..errors import InputError
from ..schema.case import Case, make_case
from ..schema.quantities import MODEL_KEYS
from ..schema.study import base_mapping, is_number, key_kind, output_folder, parse_range
from .track import Track

FIT_KEYS = ("title", "base", "track", "fit", "window", "sigma", "t_offset", "design", "output")
OFFSET = "t_offset"
#: the case keys a fit may vary: the model's real-valued parameters
FITTABLE = tuple(k for k in MODEL_KEYS if key_kind(k) == "float")
DESIGN_KEYS = ("n", "seed")
#: Latin-hypercube points per fitted parameter when ``design: n`` is not given (at least
#: 8): with 2 per parameter, a fit of c_d, n and t_offset started in a wrong valley (n = 0)
DESIGN_PER_PARAMETER = 4


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: its bounds, mapped onto [0, 1] (linearly, or linearly in log)."""

    name: str
    min: float
    max: float
    log: bool = False

    def value(self, u: float) -> float:
        """The parameter at unit coordinate ``u``."""
        if self.log:
            return math.exp(math.log(self.min) + u * math.log(self.max / self.min))
        return self.min + u * (self.max - self.min)

    def unit(self, value: float) -> float:
        """The unit coordinate of ``value``."""
        if self.log:
            return math.log(value / self.min) / math.log(self.max / self.min)
        return (value - self.min) / (self.max - self.min)

    def derivative(self, value: float) -> float:
        """d value / d u at ``value``: turns a unit-space Jacobian into one in the parameter."""
        return value * math.log(self.max / self.min) if self.log else self.max - self.min


@dataclass(frozen=True)
class FitSpec:
    """A validated fit file (see the module doc)."""

    name: str
    title: str
    source: str
    text: str
    base: Case
    track: Track  # the frames inside the window
    parameters: tuple[Parameter, ...]
    window: tuple[float, float]
    sigma: float | None
    t_offset: float  # when not fitted
    design_n: int
    design_seed: int
    output: Path

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def scale(self) -> float:
        """The residuals' unit: sigma, or 1 m when no sigma is given."""
        return self.sigma if self.sigma is not None else 1.0

    def values(self, u: Sequence[float]) -> dict[str, float]:
        """Parameter name -> value at unit coordinates ``u``."""
        return {p.name: p.value(float(x)) for p, x in zip(self.parameters, u, strict=True)}

    def unit(self, values: Mapping[str, float]) -> np.ndarray:
        """The unit coordinates of ``values``."""
        return np.array([p.unit(values[p.name]) for p in self.parameters])

    def offset(self, values: Mapping[str, float]) -> float:
        """The film's time of the release for these values."""
        return float(values.get(OFFSET, self.t_offset))

    def case(self, values: Mapping[str, float]) -> Case:
        """The base case with the fitted model keys set (InputError if the mix is invalid)."""
        return self.base.replace(**{k: v for k, v in values.items() if k != OFFSET})

    def definition(self) -> dict[str, Any]:
        """What the fit file says, resolved: stored in the report."""
        return {
            "title": self.title,
            "base": self.base.resolved(),
            "track": self.track.source,
            "fit": {p.name: {"min": p.min, "max": p.max, "log": p.log} for p in self.parameters},
            "window": list(self.window),
            "sigma": self.sigma,
            "t_offset": self.t_offset,
            "design": {"n": self.design_n, "seed": self.design_seed},
        }

    def definition_json(self) -> str:
        return json.dumps(self.definition(), sort_keys=True)


def read_track(path: str | Path) -> Track:
    """Read a track CSV: a header row naming t and y (and x), one row per frame."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if not ln.lstrip().startswith("#")]
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read: {err}") from None
    rows = [r for r in csv.reader(lines) if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{path}: empty: needs a header row naming t and y (x optional)")
    header = [c.strip() for c in rows[0]]
    for need in ("t", "y"):
        if need not in header:
            raise InputError(
                f"{path}: no column '{need}' in the header {header!r}: the columns are "
                "t (s), y (m) and optional x (m), named in the first row"
            )
    cols = {name: header.index(name) for name in ("t", "y", "x") if name in header}
    data = {name: np.empty(len(rows) - 1) for name in cols}
    for i, row in enumerate(rows[1:]):
        for name, j in cols.items():
            try:
                data[name][i] = float(row[j])
            except (IndexError, ValueError):
                cell = row[j] if j < len(row) else ""
                raise InputError(
                    f"{path}: row {i + 2}, column {name}: value {cell!r} is not a number"
                ) from None
            if not math.isfinite(data[name][i]):
                raise InputError(
                    f"{path}: row {i + 2}, column {name}: value {row[j]!r} is not finite"
                )
    t = data["t"]
    if len(t) < 2:
        raise InputError(f"{path}: {len(t)} data row(s): a track needs at least 2 frames")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"{path}: row {i + 2}: t = {float(t[i])!r} s after {float(t[i - 1])!r} s: "
            "times must increase"
        )
    return Track(t=t, y=data["y"], x=data.get("x"), source=str(path))


def write_track(path: str | Path, track: Track, comment: str = "") -> Path:
    """Write ``track`` as a CSV :func:`read_track` reads (``comment``: ``#`` lines on top)."""
    path = Path(path)
    cols = [("t", track.t), ("y", track.y)] + ([("x", track.x)] if track.x is not None else [])
    lines = [f"# {c}" if c else "#" for c in comment.splitlines()]
    lines.append(",".join(n for n, _ in cols))
    lines += [",".join(f"{v[i]:.9g}" for _, v in cols) for i in range(len(track))]
    path.write_text("\n".join(lines) + "\n")
    return path


def load_fit(path: str | Path, output: str | Path | None = None) -> FitSpec:
    """Read and validate a fit file and its track (nothing runs)."""
    path = Path(path)
    data, text = read_yaml_text(path)
    return make_fit(
        data, source=str(path), base_dir=path.parent, name=path.stem, text=text, output=output
    )


def make_fit(
    data: Any,
    *,
    source: str = "fit",
    base_dir: str | Path = ".",
    name: str = "fit",
    text: str = "",
    output: str | Path | None = None,
) -> FitSpec:
    """Validate a fit mapping (see the module doc) into a :class:`FitSpec`."""
    src, base_dir = source, Path(base_dir)
    _check_keys(src, data, FIT_KEYS)
    for key in ("track", "fit"):
        if key not in data:
            raise InputError(
                f"{src}: missing '{key}': a fit file needs track (the CSV) and fit "
                "(the parameters with their bounds)"
            )
    title = data.get("title", name)
    if not isinstance(title, str):
        raise InputError(f"{src}: title: value {title!r} is not allowed: must be text")
    base = base_mapping(src, data.get("base"), base_dir)

    if not isinstance(data["track"], str):
        raise InputError(
            f"{src}: track: value {data['track']!r} is not allowed: must be a CSV file's path"
        )
    try:
        track = read_track(base_dir / data["track"])
    except InputError as err:
        raise InputError(f"{src}: track: {err}") from None

    parameters = _parameters(src, data["fit"])
    names = [p.name for p in parameters]
    t_offset = data.get(OFFSET, 0.0)
    if OFFSET in data and OFFSET in names:
        raise InputError(
            f"{src}: t_offset: give it either as a fixed value (t_offset: ...) or under fit "
            "with bounds, not both"
        )
    if not is_number(t_offset) or not math.isfinite(t_offset):
        raise InputError(f"{src}: t_offset: value {t_offset!r} is not allowed: must be a number")

    window = data.get("window", [float(track.t[0]), float(track.t[-1])])
    if (
        not isinstance(window, list)
        or len(window) != 2
        or not all(is_number(w) and math.isfinite(w) for w in window)
        or not window[0] < window[1]
    ):
        raise InputError(
            f"{src}: window: value {window!r} is not allowed: must be [start, end] in s, "
            "start < end"
        )
    inside = track.window(*window)
    need = len(parameters) + 1
    if len(inside) * len(inside.components) < need:
        raise InputError(
            f"{src}: window: {window!r} holds {len(inside)} frame(s) of the track "
            f"({track.t[0]:.6g} to {track.t[-1]:.6g} s): a fit of {len(parameters)} "
            f"parameter(s) needs at least {need} residuals"
        )

    sigma = data.get("sigma")
    if sigma is not None and (not is_number(sigma) or not math.isfinite(sigma) or sigma <= 0):
        raise InputError(
            f"{src}: sigma: value {sigma!r} is not allowed: must be a position noise in m, > 0"
        )

    design_n, design_seed = _design(src, data.get("design"), len(parameters))

    offsets = [t_offset]
    if OFFSET in names:
        p = parameters[names.index(OFFSET)]
        offsets = [p.min, p.max]
    # frames up to the latest model time the window asks for (one frame past it)
    t_end = float(window[1]) - min(offsets)
    if t_end <= 0:
        raise InputError(
            f"{src}: window: {window!r} ends before the release (t_offset "
            f"{max(offsets):.6g} s): nothing to fit"
        )
    base = make_case(
        {**base, "t_end": t_end + 1.0 / base.get("fps", Case.model_fields["fps"].default)},
        source=f"{src}: base",
    )
    base = base.replace(stop_after_fall=None)
    for p in parameters:  # the corners of the box must be valid cases
        if p.name == OFFSET:
            continue
        for bound in ("min", "max"):
            try:
                base.replace(**{p.name: getattr(p, bound)})
            except InputError as err:
                raise InputError(
                    f"{src}: fit.{p.name}.{bound}: value {getattr(p, bound)!r} gives an "
                    f"invalid case: {str(err).split(': ', 1)[-1]}"
                ) from None

    out = output_folder(src, data.get("output", name), base_dir, output)
    return FitSpec(
        name=name,
        title=title,
        source=src,
        text=text,
        base=base,
        track=inside,
        parameters=tuple(parameters),
        window=(float(window[0]), float(window[1])),
        sigma=None if sigma is None else float(sigma),
        t_offset=float(t_offset),
        design_n=design_n,
        design_seed=design_seed,
        output=out,
    )


def _parameters(src: str, spec: Any) -> list[Parameter]:
    allowed = ", ".join((*FITTABLE, OFFSET))
    if not isinstance(spec, Mapping) or not spec:
        raise InputError(
            f"{src}: fit: value {spec!r} is not allowed: must map parameters to "
            "{min, max[, log]}, e.g. fit: {c_d: {min: 1.0e-5, max: 1.0e-3, log: true}}"
        )
    out = []
    for key, bounds in spec.items():
        if key not in FITTABLE and key != OFFSET:
            why = "not a real-valued model key" if key in Case.model_fields else "unknown key"
            raise InputError(f"{src}: fit: '{key}': {why}; allowed: {allowed}")
        r = parse_range(f"{src}: fit.{key}", bounds, key=key)
        out.append(Parameter(key, float(r["min"]), float(r["max"]), r["log"]))
    return out


def _check_keys(where: str, data: Any, allowed: Sequence[str]) -> None:
    """``data`` is a mapping of ``allowed`` keys only."""
    if not isinstance(data, Mapping):
        raise InputError(
            f"{where}: value {data!r} is not allowed: must be a mapping with keys "
            + ", ".join(allowed)
        )
    for key in data:
        if key not in allowed:
            raise InputError(f"{where}: unknown key '{key}'; allowed keys: {', '.join(allowed)}")


def _design(src: str, spec: Any, k: int) -> tuple[int, int]:
    spec = {} if spec is None else spec
    _check_keys(f"{src}: design", spec, DESIGN_KEYS)
    n = spec.get("n", max(8, DESIGN_PER_PARAMETER * k))
    seed = spec.get("seed", 0)
    for key, v in (("n", n), ("seed", seed)):
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if key == "n" else 0):
            raise InputError(
                f"{src}: design.{key}: value {v!r} is not allowed: must be an integer "
                + (">= 1" if key == "n" else ">= 0")
            )
    return n, seed
