"""The case schema: the model's parameters and the solver keys, with defaults and checks.

A case file is a flat YAML mapping of these keys; omitted keys take the
defaults below (paper Table 2 where it gives a value, our choice otherwise:
docs/model.md, "Parameters"). Units are in :data:`chaints.schema.quantities.PARAMETERS`.
Every error names the key, the value and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .._util.yamlfile import read_yaml
from ..errors import InputError
from .quantities import MODEL_KEYS

#: a frame at k / fps is written while k / fps <= t_end (1 + FRAME_TOLERANCE) (solver.recorder)
FRAME_TOLERANCE = 1e-12
#: most frames a case may write (t_end fps + 1): each holds every node's state
MAX_FRAMES = 10**6
#: m/s: the velocities' absolute tolerance never goes below this unless ``atol_velocity`` says
#: so. At n < 1 the stuck axial dashpots (slope k_d eps^(n-1) / v_ref, 1e10 N s/m at n = 0)
#: fix the velocities only to about 1e-8 m/s in double precision; tighter, the error
#: estimate sees rounding and the steps shrink without end (benchmarks/README.md, issue 13)
VELOCITY_ATOL_FLOOR = 1e-8
#: per-element keys that reference_elements scales by s = NE / N_ref (Case.model_params) ...
SCALED_BY_S = ("k_c", "k_contact", "c_c")
#: ... and by 1 / s
SCALED_BY_INVERSE_S = ("gap", "v_ref", "omega_ref", "c_air")
#: what an empty case file is told
EMPTY_CASE = "empty case file: give at least one key, e.g. opening: 0.045"


class Case(BaseModel):
    """One simulation: the model's parameters (paper Table 2, docs/model.md), solver settings.

    Solver defaults were chosen by measurement on T2 (benchmarks/README.md):
    BDF of order 5 (PETSc's default is 2) with step-controller safety 0.3, a
    1 us first step after events, a direct LU in natural ordering and a step
    floor of 1e-12 s (``chaints.solver.problem.SOLVER_DEFAULTS``, ``BDF_DEFAULTS``).
    ``atol`` is the positions' (m); the
    velocities' is :meth:`velocity_atol` (m/s). At rtol 1e-6,
    atol 1e-8 the frames of T2, T4 and T5 match a tight run (rtol 1e-10) to
    2e-8 m in tip position and 1e-9 s in t_fall (the limit is 0.1 %), better
    than LSODA at the same tolerances, in half of BDF2's steps. BDF5 is not A-stable:
    for a chain without dissipation (k_d = c_d = 0) it must resolve the axial
    vibrations; ``petsc: {ts_bdf_order: 2}`` damps them instead.
    """

    # allow_inf_nan=False: .inf and .nan are refused for every float key (and petsc: values)
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)

    length: float = Field(1.512, gt=0)
    mass: float = Field(0.031, gt=0)
    n_elements: int = Field(100, ge=3, le=100000)
    k_c: float = Field(9.21e5, gt=0)
    k_contact: float | None = Field(None, gt=0, description="defaults to k_c")
    axial_law: Literal["linear", "stiffening"] = "stiffening"
    gap: float = Field(1.0e-3, ge=0)
    c1: float = Field(10.0, gt=0)
    k_d: float = Field(10.5e6, ge=0)
    v_ref: float = Field(1.0, gt=0)
    c_c: float = Field(0.789e-3, gt=0)
    c_d: float = Field(0.79e-4, ge=0)
    n: float = Field(1.0, ge=0, le=1)
    eps: float = Field(1e-3, gt=0)
    c_air: float = Field(0.0, ge=0)
    g: float = Field(9.81, gt=0)
    opening: float = Field(0.045, gt=0)
    reference_elements: int | None = Field(None, ge=1)

    t_end: float = Field(0.7, gt=0)
    stop_after_fall: float | None = Field(None, ge=0)
    fps: float = Field(2000.0, gt=0)
    ts_type: str = Field("bdf", min_length=1)
    rtol: float = Field(1e-6, gt=0)
    atol: float = Field(1e-8, gt=0)
    atol_velocity: float | None = Field(
        None, gt=0, description="defaults to max(atol, VELOCITY_ATOL_FLOOR)"
    )
    max_steps: int = Field(500000, gt=0)
    max_wall: float | None = Field(None, gt=0)
    petsc: dict[str, str | int | float | bool] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _geometry(self) -> Case:
        if not self.opening < self.length:
            raise ValueError(
                f"opening: value {self.opening!r} is not allowed: "
                f"must be in (0, length) = (0, {self.length!r}) m"
            )
        frames = math.floor(self.t_end * (1 + FRAME_TOLERANCE) * self.fps) + 1
        if frames > MAX_FRAMES:
            raise ValueError(
                f"fps: value {self.fps!r} is not allowed: with t_end {self.t_end!r} s it makes "
                f"{frames} frames, more than {MAX_FRAMES}: lower fps or t_end"
            )
        ref = self.reference_elements or self.n_elements
        l0 = self.length / ref
        if not self.gap < l0:
            raise ValueError(
                f"gap: value {self.gap!r} is not allowed: must be in "
                f"[0, l0) = [0, {l0:.6g}) m with l0 = length / "
                + ("reference_elements" if self.reference_elements else "n_elements")
            )
        return self

    def model_params(self) -> dict[str, Any]:
        """The per-element parameters the kernels use, the model's keys plus ``omega_ref``.

        With ``reference_elements`` = N_ref the given values are those of a chain
        of N_ref elements, and for NE elements (s = NE / N_ref) they are scaled so
        that the continuum chain stays the same: axial stiffness k l0 (k_c,
        k_contact times s), play per length gap / l0 (gap / s), bending
        stiffness c_c l0 (c_c times s), the dashpots' force at a given strain
        rate and moment at a given curvature rate (v_ref and omega_ref / s, as
        element rates scale with l0), drag per length (c_air / s). This makes
        NE a discretisation parameter: the metrics converge as NE grows.
        Without it (the default) the values are per element, as in Table 2.
        """
        out = {k: getattr(self, k) for k in MODEL_KEYS}
        if out["k_contact"] is None:
            out["k_contact"] = self.k_c
        out["omega_ref"] = 1.0
        if self.reference_elements is not None:
            s = self.n_elements / self.reference_elements
            for key in SCALED_BY_S:
                out[key] *= s
            for key in SCALED_BY_INVERSE_S:
                out[key] /= s
        return out

    def resolved(self) -> dict[str, Any]:
        """Every key with the value given or defaulted (``k_contact`` resolved).

        ``atol_velocity`` is left out when not given, so that the case hashes
        of studies from before the key (:func:`chaints.schema.study.case_hash`) stay
        the same; its value is :meth:`velocity_atol`.
        ``Case(**case.resolved())`` is the same case; the values the kernels
        use are :meth:`model_params`.
        """
        out = self.model_dump()
        if out["k_contact"] is None:
            out["k_contact"] = self.k_c
        if out["atol_velocity"] is None:
            del out["atol_velocity"]
        return out

    def velocity_atol(self, atol: float | None = None) -> float:
        """Absolute tolerance of the velocities (m/s): ``atol_velocity`` if given, else
        max(atol, :data:`VELOCITY_ATOL_FLOOR`), ``atol`` the positions' (m; the case's
        unless the solver was given another, e.g. ``-ts_atol``)."""
        if self.atol_velocity is not None:
            return self.atol_velocity
        return max(self.atol if atol is None else atol, VELOCITY_ATOL_FLOOR)

    def replace(self, **changes: Any) -> Case:
        """This case with ``changes`` applied, validated like a case file (errors: InputError)."""
        return make_case({**self.model_dump(), **changes}, source="Case.replace")

    def frame_times(self) -> np.ndarray:
        """The frame times k / fps, k = 0, 1, ..., K, of a run that reaches ``t_end``.

        K is the last k with k / fps <= t_end (1 + :data:`FRAME_TOLERANCE`), the
        recorder's rule, and each time is the same correctly rounded division
        the recorder does, so equal times of different ``fps`` are bitwise equal.
        A run stopped early (``stop_after_fall``, a failure) writes a prefix.
        """
        bound = self.t_end * (1 + FRAME_TOLERANCE)
        t = np.arange(math.floor(bound * self.fps) + 2) / self.fps
        return t[t <= bound]

    @property
    def element_length(self) -> float:
        """l0 = length / n_elements (m), an element's rest length in the kernels."""
        return self.length / self.n_elements

    @property
    def free_fall_time(self) -> float:
        """t_ff = sqrt(2 L / g)."""
        return math.sqrt(2.0 * self.length / self.g)


def _describe(err: Mapping[str, Any]) -> str:
    """One line for one pydantic error: key, value, what is allowed."""
    loc = ".".join(str(x) for x in err["loc"])
    kind = err["type"]
    value = err.get("input")
    ctx = err.get("ctx") or {}
    if err["loc"][:1] == ("petsc",) and len(err["loc"]) >= 2:
        # a value of the petsc: mapping fails every member of its union: one rule for all
        loc = f"petsc.{err['loc'][1]}"
        return (
            f"key '{loc}': value {value!r} is not allowed: must be text, an integer, "
            "a finite number or true/false"
        )
    if kind == "finite_number":
        finite = "must be a finite number (not .inf or .nan)"
        return f"key '{loc}': value {value!r} is not allowed: {finite}"
    if kind == "extra_forbidden":
        return f"key '{loc}': unknown key (value {value!r}); allowed keys: " + ", ".join(
            Case.model_fields
        )
    if kind == "value_error":
        # our own validators already say key, value and the rule
        return str(ctx.get("error", err["msg"]))
    bounds = {
        "greater_than": "> {gt}",
        "greater_than_equal": ">= {ge}",
        "less_than": "< {lt}",
        "less_than_equal": "<= {le}",
    }
    if kind in bounds:
        allowed = "must be " + bounds[kind].format(**ctx)
    elif kind == "literal_error":
        allowed = "must be one of " + str(ctx.get("expected"))
    else:
        allowed = err["msg"][0].lower() + err["msg"][1:]
    return f"key '{loc}': value {value!r} is not allowed: {allowed}"


def make_case(values: Mapping[str, Any], source: str = "case") -> Case:
    """Validate a mapping into a :class:`Case`; errors become one-line :class:`InputError`."""
    if not isinstance(values, Mapping):
        raise InputError(
            f"{source}: expected a mapping of keys to values, got {type(values).__name__}"
        )
    try:
        return Case(**values)
    except ValidationError as err:
        raise InputError(f"{source}: {_describe(err.errors()[0])}") from None


def load_case(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Case:
    """Read and validate a case file; ``overrides`` win over the file's keys."""
    values = read_yaml(path)
    if values is None or (isinstance(values, Mapping) and not values):
        raise InputError(f"{path}: {EMPTY_CASE}")
    if not isinstance(values, Mapping):
        raise InputError(
            f"{path}: expected a mapping of keys to values, got {type(values).__name__}"
        )
    return make_case({**values, **(overrides or {})}, source=str(path))
