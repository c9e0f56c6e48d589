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
checked before anything runs (:class:`FitFile`, a pydantic model); every error
is one :class:`~chaints.errors.InputError` line naming the key, the value and
what is allowed (:mod:`chaints.schema.inputs`). Relative paths are taken from
the fit file's folder.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import (
    BeforeValidator,
    Field,
    PlainValidator,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from ..errors import InputError
from ..schema.case import Case
from ..schema.inputs import InputModel, describe, nested, refuse, unknown
from ..schema.quantities import MODEL_KEYS
from ..schema.study import InputFile, Range, is_number, key_kind
from .track import Track

OFFSET = "t_offset"
#: the case keys a fit may vary: the model's real-valued parameters
FITTABLE = tuple(k for k in MODEL_KEYS if key_kind(k) == "float")
#: Latin-hypercube points per fitted parameter when ``design: n`` is not given (at least
#: 8): with 2 per parameter, a fit of c_d, n and t_offset started in a wrong valley (n = 0)
DESIGN_PER_PARAMETER = 4


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: its bounds, mapped onto [0, 1] (linearly, or linearly in log).

    Attributes
    ----------
    name
        A real-valued model key, or ``t_offset``.
    min, max
        The bounds.
    log
        Map them linearly in log (``min > 0``).
    """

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
    """A validated fit file (see the module doc), as the fit runs it (:meth:`FitFile.spec`).

    Attributes
    ----------
    name, title, source, text
        The fit file's stem, title (default: the stem), path and text.
    base
        The case the fitted values are set on (``t_end`` covering the window for
        every ``t_offset`` in its bounds, no ``stop_after_fall``).
    track
        The frames inside the window.
    parameters
        The fitted parameters, in the file's order.
    window
        Film times fitted (s).
    sigma
        Position noise (m); None: estimated from the residuals.
    t_offset
        The film's time of the release, when it is not fitted (s).
    design_n, design_seed
        The Latin hypercube the fit starts from.
    output
        The output folder.
    """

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

    def values(self, u: Iterable[float]) -> dict[str, float]:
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


def _track(value: Any, info: ValidationInfo) -> Track:
    """A fit file's ``track:``, the CSV file's path (from ``base_dir``), read."""
    if not isinstance(value, str):
        raise refuse("must be a CSV file's path")
    # an InputError is a ValueError: its line (the CSV's path and what is wrong) is passed on
    return read_track(Path((info.context or {}).get("base_dir", ".")) / value)


def _fit_keys(value: Any) -> Any:
    """A fit file's ``fit:`` maps real-valued model keys (or t_offset) to their bounds."""
    if not isinstance(value, Mapping) or not value:
        raise refuse(
            "must map parameters to {min, max[, log]}, "
            "e.g. fit: {c_d: {min: 1.0e-5, max: 1.0e-3, log: true}}"
        )
    allowed = (*FITTABLE, OFFSET)
    for key, bounds in value.items():
        if key not in allowed:
            why = "not a real-valued model key" if key in Case.model_fields else "unknown key"
            raise unknown(key, bounds, allowed, why)
    return dict(value)


def _window(value: Any) -> list[float]:
    """A fit file's ``window:``: [start, end] in s, finite, start < end."""
    if (
        isinstance(value, list)
        and len(value) == 2
        and all(is_number(w) and math.isfinite(w) for w in value)
        and value[0] < value[1]
    ):
        return value
    raise refuse("must be [start, end] in s, start < end")


class Design(InputModel):
    """The Latin hypercube a fit starts from: ``n`` points drawn with ``seed``.

    ``n`` defaults to max(8, :data:`DESIGN_PER_PARAMETER` k) for k fitted parameters.
    """

    n: int = Field(default=8, ge=1)  # when not given: FitFile.spec
    seed: int = Field(default=0, ge=0)


class FitFile(InputFile):
    """A fit file (see the module doc), validated with its track; :meth:`spec` is what runs.

    Besides each key's type and rule: ``t_offset`` is fixed or fitted, not
    both; the window holds more residuals than there are parameters and ends
    after the release; the base case covers the window; and every corner of
    the box (each fitted key at its min and at its max) is a valid case.

    Raises
    ------
    InputError
        From :meth:`~chaints.schema.inputs.InputModel.read` and
        :meth:`~chaints.schema.inputs.InputModel.parse`: the first error in one line,
        e.g. ``f.yaml: key 'fit.n.max': value 1.5 is not allowed: it gives an invalid
        case: key 'n': value 1.5 is not allowed: must be <= 1.0``.
    """

    kind: ClassVar[str] = "fit"
    needs: ClassVar[str] = (
        "a fit file needs track (the CSV) and fit (the parameters with their bounds)"
    )

    track: Annotated[Track, PlainValidator(_track)]
    fit: Annotated[dict[str, Range], BeforeValidator(_fit_keys)]
    window: Annotated[list[float], PlainValidator(_window)] = Field(default_factory=list)
    sigma: float | None = Field(None, gt=0)  # the position noise, m; None: estimated
    t_offset: float = 0.0
    design: Design = Design()

    # what the validation made of it
    _case: Case = PrivateAttr()
    _parameters: tuple[Parameter, ...] = PrivateAttr()
    _inside: Track = PrivateAttr()
    _window: tuple[float, float] = PrivateAttr()

    @model_validator(mode="after")
    def _runs(self) -> FitFile:
        params = tuple(Parameter(k, float(r.min), float(r.max), r.log) for k, r in self.fit.items())
        if OFFSET in self.fit and OFFSET in self.model_fields_set:
            raise refuse(
                "it is fitted too (fit: t_offset): give it either as a fixed value or under "
                "fit with bounds, not both",
                key=OFFSET,
                value=self.t_offset,
            )
        track = self.track
        window = self.window or [float(track.t[0]), float(track.t[-1])]
        inside = track.window(*window)
        need = len(params) + 1
        if len(inside) * len(inside.components) < need:
            raise refuse(
                f"it holds {len(inside)} frame(s) of the track ({track.t[0]:.6g} to "
                f"{track.t[-1]:.6g} s): a fit of {len(params)} parameter(s) needs at least "
                f"{need} residuals",
                key="window",
                value=window,
            )
        offsets = [self.t_offset]
        if OFFSET in self.fit:
            fitted = next(p for p in params if p.name == OFFSET)
            offsets = [fitted.min, fitted.max]
        # frames up to the latest model time the window asks for (one frame past it)
        t_end = float(window[1]) - min(offsets)
        if t_end <= 0:
            raise refuse(
                f"it ends before the release (t_offset {max(offsets):.6g} s): nothing to fit",
                key="window",
                value=window,
            )
        fps = self.base.get("fps", Case.model_fields["fps"].default)
        base = nested(Case, {**self.base, "t_end": t_end + 1.0 / fps}, key="base")
        base = base.replace(stop_after_fall=None)
        for p in params:  # the corners of the box must be valid cases
            if p.name == OFFSET:
                continue
            for bound in ("min", "max"):
                value = getattr(p, bound)
                try:
                    Case.model_validate({**base.model_dump(), p.name: value})
                except ValidationError as err:
                    raise refuse(
                        f"it gives an invalid case: {describe(err, Case)}",
                        key=f"fit.{p.name}.{bound}",
                        value=value,
                    ) from None
        self._case, self._parameters, self._inside = base, params, inside
        self._window = (float(window[0]), float(window[1]))
        return self

    def spec(self) -> FitSpec:
        """The fit as it runs.

        Returns
        -------
        FitSpec
            Named, titled and placed as the validation context says.
        """
        k = len(self._parameters)
        given = self.design.model_fields_set
        return FitSpec(
            name=self._name,
            title=self._title,
            source=self._source,
            text=self._text,
            base=self._case,
            track=self._inside,
            parameters=self._parameters,
            window=self._window,
            sigma=self.sigma,
            t_offset=self.t_offset,
            design_n=self.design.n if "n" in given else max(8, DESIGN_PER_PARAMETER * k),
            design_seed=self.design.seed,
            output=self._output,
        )


def load_fit(path: str | Path, output: str | Path | None = None) -> FitSpec:
    """Read and validate a fit file and its track (nothing runs).

    Parameters
    ----------
    path
        The fit file (YAML, see the module doc); its relative paths (the track,
        a base case file, the output folder) are taken from its folder.
    output
        The output folder, instead of the file's ``output:``.

    Returns
    -------
    FitSpec
        The fit, with the track inside its window.

    Raises
    ------
    InputError
        Anything wrong with the file or its track, in one line starting with the path.
    """
    return FitFile.read(path, output=output).spec()
