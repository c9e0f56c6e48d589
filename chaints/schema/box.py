"""The parameter box: for every numeric case key, the range in which chaints promises a result.

Pure data and checks (docs/model.md, "Parameter box"). The schema
(:mod:`chaints.schema.case`) keeps its hard limits; a value outside the box is still
run, but the user is told (:func:`outside_box` for one case, :func:`box_summary`
for a study). The bounds were found by running cases at the corners and by
``studies/robustness.yaml`` (every case of it ends ok); each says why.

The keys the kernels rescale with ``reference_elements`` (``Case.model_params``:
k_c, k_contact, c_c, gap, v_ref, c_air) are checked at their per-element
values, as the kernels use them: the numerics depend on those alone.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .case import SCALED_BY_INVERSE_S, SCALED_BY_S, Case

if TYPE_CHECKING:
    from .study import StudyCase


@dataclass(frozen=True)
class Bound:
    """A documented range [low, high] (in units of ``scale`` times the key's, if given)."""

    low: float
    high: float
    units: str
    why_low: str
    why_high: str
    scale: str | None = None  # the bounds are fractions of this Case attribute (opening: length)


#: the box; every bound measured at NE = 100 unless it says otherwise (corner runs: CHANGELOG)
BOX: dict[str, Bound] = {
    "length": Bound(0.5, 3.0, "m", "shortest chain run (t_fall 0.31 s)", "longest chain run"),
    "mass": Bound(0.003, 0.3, "kg", "a tenth of the paper's chain", "ten times the paper's"),
    "n_elements": Bound(
        6,
        400,
        "",
        "fewer elements hardly make a U (the fold is one element)",
        "cost grows as NE^1.5, n = 0 at NE = 400 is already the slowest corner",
    ),
    "k_c": Bound(
        1e3,
        1e8,
        "N/m",
        "at 1e2 the rest shape's Newton and TSPSEUDO stall at 2e-5 N",
        "the rest shape's rounding floor 8 eps K L, accepted above 1e-8 N, nears 1e-3 of a "
        "bead's weight at 1e9; 1e30 is refused",
    ),
    "k_contact": Bound(
        1e3,
        1e8,
        "N/m",
        "as k_c",
        "as k_c (the rounding floor takes the stiffer wall)",
    ),
    "gap": Bound(
        0.0,
        0.8,
        "m",
        "no play (the continuum test's chain)",
        "run at NE = 400 (3 mm); the schema's gap < l0 still applies",
        scale="element_length",
    ),
    "c1": Bound(1.0, 100.0, "", "run (soft walls)", "run (sharp walls)"),
    "k_d": Bound(
        1e4,
        1e8,
        "N",
        "below, the axial modes are under-damped and BDF5 resolves them "
        "(k_d 10 with k_c 3e7: 245,000 steps; k_d 0: the lossless corner)",
        "run; the elements' lengths are frozen already at the paper's 1.05e7",
    ),
    "v_ref": Bound(
        0.1,
        10.0,
        "m/s",
        "run at 0.01; k_d / v_ref is the axial damping",
        "k_d / v_ref at the box's k_d floor stays above critical damping",
    ),
    "c_c": Bound(
        3e-4,
        0.1,
        "N m/rad",
        "below, the lock 2 c_c tan(theta/2) may not stop a whipping end element within "
        "double precision: the bend passes through pi and the run fails, saying so "
        "(7 of 24 sampled cases with c_c 1.5e-5 to 1.7e-4 failed)",
        "run (a stiff rod, fall_ratio 0.84)",
    ),
    "c_d": Bound(
        1e-5,
        1e-2,
        "N m",
        "as c_c: the bending dashpot takes the whip's energy off the lock (NE 33, c_c "
        "4.0e-4, c_d 1.1e-6: the bend passed through pi; c_d 0 runs at the paper's c_c)",
        "run (no fall before 0.6 s)",
    ),
    "n": Bound(0.0, 1.0, "", "Coulomb-like stick-slip, the slowest law", "viscous"),
    "eps": Bound(
        1e-4,
        0.1,
        "",
        "below, the stick-slip switch of width eps v_ref is resolved step by step "
        "(n = 0, eps 1e-5: t = 0.076 s after 40 s; 1e-6: stalls at 0.6 ms)",
        "above, S_n departs from the power law over the whole range of the rates",
    ),
    "c_air": Bound(0.0, 1.0, "kg/m", "no drag (the default)", "run (drag stops the fall)"),
    "g": Bound(1.0, 30.0, "m/s^2", "run", "run"),
    "opening": Bound(
        0.005,
        0.95,
        "m",
        "narrow U, two strands 0.2 element apart at NE = 6",
        "near the free fall of a body (Tomaszewski et al.)",
        scale="length",
    ),
    "reference_elements": Bound(
        6,
        400,
        "",
        "as n_elements",
        "as n_elements (the rescaled keys are checked per element)",
    ),
    "rtol": Bound(
        1e-10, 1e-4, "", "the reference runs' tolerance", "the continuum test's (BDF2, rtol 1e-4)"
    ),
    "atol": Bound(1e-12, 1e-6, "m", "rtol / 100 at rtol 1e-10", "rtol / 100 at rtol 1e-4"),
    "atol_velocity": Bound(
        1e-8,
        1e-6,
        "m/s",
        "the precision of the velocities at n < 1 (below it the steps shrink without end)",
        "rtol / 100 at rtol 1e-4",
    ),
}

#: numeric keys that control the run, not its result: any value the schema takes
RUN_CONTROL = ("t_end", "stop_after_fall", "fps", "max_steps", "max_wall")
#: keys checked at their per-element value (Case.model_params) when reference_elements is set
PER_ELEMENT = tuple(k for k in SCALED_BY_S + SCALED_BY_INVERSE_S if k in Case.model_fields)
NOT_PROMISED = 'results there are not promised (docs/model.md, "Parameter box")'


def value(case: Case, key: str) -> Any:
    """The value the box checks: as given (``k_contact`` unset: ``k_c``), per element where
    ``reference_elements`` rescales it (the kernels' value, ``Case.model_params``)."""
    v = getattr(case, key)  # None: k_contact (it is k_c, checked as k_c) or reference_elements
    if v is not None and case.reference_elements is not None and key in PER_ELEMENT:
        v = case.model_params()[key]
    return v


def interval(case: Case, key: str) -> tuple[float, float]:
    """The box of ``key`` for ``case`` (opening: in units of its length)."""
    b = BOX[key]
    s = 1.0 if b.scale is None else getattr(case, b.scale)
    return b.low * s, b.high * s


def _range_text(key: str, lo: float, hi: float) -> str:
    b = BOX[key]
    if b.scale is not None:
        return f"[{b.low:g}, {b.high:g}] x {b.scale} = [{lo:.4g}, {hi:.4g}]"
    return f"[{lo:g}, {hi:g}]" + (f" {b.units}" if b.units else "")


def _name(case: Case, key: str) -> str:
    if case.reference_elements is not None and key in PER_ELEMENT:
        return f"key '{key}' (per element, rescaled by reference_elements)"
    return f"key '{key}'"


def _outside(case: Case, key: str) -> tuple[Any, float, float] | None:
    v = value(case, key)
    if v is None:  # reference_elements unset
        return None
    lo, hi = interval(case, key)
    return None if lo <= v <= hi else (v, lo, hi)


def outside_box(case: Case) -> list[str]:
    """One line per key of ``case`` outside :data:`BOX`: key, value, range, why; still run."""
    lines = []
    for key, b in BOX.items():
        if (out := _outside(case, key)) is None:
            continue
        v, lo, hi = out
        why = b.why_low if v < lo else b.why_high
        lines.append(
            f"{_name(case, key)}: value {v!r} is outside the documented box "
            f"{_range_text(key, lo, hi)}: {why}; {NOT_PROMISED}"
        )
    return lines


def box_summary(cases: Sequence[StudyCase], swept: Iterable[str]) -> list[str]:
    """One line per box key that some of ``cases`` leave: how many, the range of their values.

    A key whose value cannot vary over the study (neither it nor what it
    depends on is ``swept``) is checked on the first case only, so a study of
    10^5 cases costs one attribute look-up per case and swept key.
    """
    if not cases:
        return []
    swept = set(swept)
    first = cases[0].case
    lines = []
    for key, b in BOX.items():
        deps = {key, b.scale}
        if key in PER_ELEMENT:
            deps |= {"n_elements", "reference_elements"}
        checked = [sc.case for sc in cases] if swept & deps else [first]
        out = [o for c in checked if (o := _outside(c, key)) is not None]
        if not out:
            continue
        n = len(out) if len(checked) > 1 else len(cases)
        low, high = min(o[0] for o in out), max(o[0] for o in out)
        shown = f"value {low!r}" if low == high else f"values {low!r} to {high!r}"
        lo, hi = out[0][1:]
        box = (
            _range_text(key, lo, hi) if b.scale is None else f"[{b.low:g}, {b.high:g}] x {b.scale}"
        )
        lines.append(
            f"{n} of {len(cases)} cases have {_name(first, key)} outside the documented "
            f"box {box} ({shown}); {NOT_PROMISED}"
        )
    return lines
