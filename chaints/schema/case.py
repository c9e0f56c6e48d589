"""The case schema: the model's parameters and the solver keys, with defaults and checks.

A case file is a flat YAML mapping of these keys; omitted keys take the
defaults below (paper Table 2 where it gives a value, our choice otherwise:
docs/model.md, "Parameters"). Units are in :data:`chaints.schema.quantities.PARAMETERS`.
Every error is one line naming the key, the value and what is allowed
(:mod:`chaints.schema.inputs`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, PlainValidator, model_validator

from .inputs import InputModel, refuse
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


def _petsc_value(value: Any) -> str | int | float | bool:
    """A value of the ``petsc:`` mapping, as given: text, an integer, a finite number, a bool."""
    if isinstance(value, (str, int)) or (isinstance(value, float) and math.isfinite(value)):
        return value  # bool is an int
    raise refuse("must be text, an integer, a finite number or true/false")


#: a PETSc option's value (one rule for every type it may have)
PetscValue = Annotated[str | int | float | bool, PlainValidator(_petsc_value)]


class Case(InputModel):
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

    Every key is optional (the defaults below); the model is strict, frozen,
    refuses unknown keys and ``.inf``/``.nan`` (:class:`~chaints.schema.inputs.InputModel`).
    :meth:`~chaints.schema.inputs.InputModel.parse` validates a mapping,
    :func:`load_case` a file, :meth:`replace` a changed copy; ``Case(**values)``
    raises pydantic's ``ValidationError`` instead of the one-line
    :class:`~chaints.errors.InputError`.

    Raises
    ------
    InputError
        From ``parse``, ``read`` and ``replace``: the first bad key, its value and what is
        allowed, e.g. ``case: key 'n': value 1.5 is not allowed: must be <= 1``.
    """

    kind: ClassVar[str] = "case"
    needs: ClassVar[str] = "give at least one key, e.g. opening: 0.045"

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
    petsc: dict[str, PetscValue] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _geometry(self) -> Case:
        if not self.opening < self.length:
            raise refuse(
                f"must be in (0, length) = (0, {self.length!r}) m",
                key="opening",
                value=self.opening,
            )
        frames = math.floor(self.t_end * (1 + FRAME_TOLERANCE) * self.fps) + 1
        if frames > MAX_FRAMES:
            raise refuse(
                f"with t_end {self.t_end!r} s it makes {frames} frames, more than {MAX_FRAMES}: "
                "lower fps or t_end",
                key="fps",
                value=self.fps,
            )
        ref = self.reference_elements or self.n_elements
        l0 = self.length / ref
        if not self.gap < l0:
            raise refuse(
                f"must be in [0, l0) = [0, {l0:.6g}) m with l0 = length / "
                + ("reference_elements" if self.reference_elements else "n_elements"),
                key="gap",
                value=self.gap,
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
        """This case with ``changes`` applied, validated like a case file.

        Parameters
        ----------
        **changes
            Case keys and their new values.

        Returns
        -------
        Case
            A new case; this one is unchanged.

        Raises
        ------
        InputError
            A change that makes no valid case: ``Case.replace: key 'n': value 2 is not
            allowed: must be <= 1``.
        """
        return Case.parse({**self.model_dump(), **changes}, source="Case.replace")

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


def load_case(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Case:
    """Read and validate a case file (a flat YAML mapping of case keys).

    Parameters
    ----------
    path
        The case file.
    overrides
        Case keys that win over the file's.

    Returns
    -------
    Case
        The validated case.

    Raises
    ------
    InputError
        A file that cannot be read, is not YAML, is empty or holds a bad key or
        value: one line starting with the path.
    """
    return Case.read(path, overrides=overrides)
