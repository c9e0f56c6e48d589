"""Phase metrics of a finished run (paper section 4; docs/model.md, "Phases and what to measure").

Their names and units (:data:`chaints.schema.quantities.METRICS`) are used by every
output: the case file's ``/metrics``, the sweep dataset's variables and the
figures.
"""

from __future__ import annotations

import math

import numpy as np

from ..schema.case import Case
from ..schema.quantities import METRICS
from . import buckling, kernels, wave
from .trajectory import Trajectory


def undefined() -> dict[str, float]:
    """Every metric NaN: the record of a case that produced no trajectory.

    Returns
    -------
    dict of str to float
        Each name of :data:`chaints.schema.quantities.METRICS` -> NaN.
    """
    return {k: math.nan for k in METRICS}


def _energies(case: Case, X: np.ndarray, V: np.ndarray) -> dict[str, np.ndarray]:
    return kernels.energies(
        X, V, kernels.pack(case.model_params()), kernels.lumped_masses(case.mass, case.n_elements)
    )


def frame_energies(case: Case, traj: Trajectory) -> dict[str, np.ndarray]:
    """Kinetic, gravity, axial, bending energy and dissipated work at the frames.

    Parameters
    ----------
    case
        The case that ran.
    traj
        What its release produced.

    Returns
    -------
    dict of str to numpy.ndarray
        ``kinetic``, ``gravity``, ``axial``, ``bending`` and ``dissipated``, (F,) each, J:
        the case file's ``/energy``.
    """
    out = _energies(case, traj.position, traj.velocity)
    out["dissipated"] = traj.dissipated
    return out


def potential(e: dict[str, np.ndarray]) -> np.ndarray:
    """Gravitational plus axial plus bending energy, from :func:`frame_energies`' output."""
    return e["gravity"] + e["axial"] + e["bending"]


def wave_front(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """The transverse wave's front from t_whip_start on (:func:`chaints.model.wave.front`).

    Parameters
    ----------
    traj
        What the release produced, with its whip window in ``phases``.

    Returns
    -------
    tuple of numpy.ndarray
        The front's arc length from the tip (m; the case file's ``/wave/front``) and its
        element's index, (F,) each.
    """
    ph = traj.phases
    return wave.front(traj.time, traj.position, traj.velocity, ph["t_whip_start"], ph["t_whip_end"])


def _wave_speeds(
    case: Case, traj: Trajectory, front: tuple[np.ndarray, np.ndarray]
) -> dict[str, float]:
    """Front speed and sqrt(N / mu) at the front, both over the whip window's frames."""
    position, element = front
    window = traj.phases["t_whip_start"], traj.phases["t_whip_end"]
    mu = case.mass / case.length
    return {
        "wave_speed": wave.fit_speed(traj.time, position, *window),
        "wave_speed_tension": wave.tension_speed(
            traj.time, position, element, traj.tension, mu, *window
        ),
    }


def notes(traj: Trajectory) -> list[str]:
    """What a run did not reach, for the case file: each phase the metrics leave NaN.

    Parameters
    ----------
    traj
        What the release produced.

    Returns
    -------
    list of str
        One line per phase not reached (``/metrics``'s attribute ``notes``); empty when
        the run reached them all, or produced no frames.
    """
    if traj.time.size == 0:
        return []
    end = f"by t = {traj.solver.get('t_reached', traj.time[-1]):.6g} s"
    if math.isnan(traj.t_fall):
        return [f"the tip did not reach its lowest point {end}: no phase metrics"]
    out = []
    if math.isnan(traj.phases["t_whip_start"]):
        out.append("the tip's velocity was never within 45 degrees of down before t_fall")
    if math.isnan(traj.phases["t_whip_end"]):
        out.append(f"the whip did not end (velocity 45 degrees above horizontal) {end}")
    if math.isnan(traj.phases["t_rebound_apex"]):
        out.append(f"the rebound apex was not reached {end}: t_rebound_apex, rebound_height NaN")
    return out


def compute(
    case: Case,
    traj: Trajectory,
    energy: dict[str, np.ndarray],
    front: tuple[np.ndarray, np.ndarray],
) -> dict[str, float]:
    """All :data:`chaints.schema.quantities.METRICS` of one run (docs/metrics.md).

    Parameters
    ----------
    case
        The case that ran.
    traj
        What its release produced.
    energy
        :func:`frame_energies` of ``traj`` (the case file stores it too).
    front
        :func:`wave_front` of ``traj`` (likewise).

    Returns
    -------
    dict of str to float
        Every metric, NaN where the run did not reach its phase.
    """
    nan = math.nan
    t = traj.time
    y_tip = traj.position[:, -1, 1]
    t_fall = traj.t_fall
    fell = not math.isnan(t_fall)
    ex = traj.extrema

    def best(name: str) -> tuple[float, float]:
        return ex.get(name, (nan, nan))

    v_max, t_vmax = best("v_tip")

    before = t <= t_fall if fell else np.ones_like(t, dtype=bool)
    y_ff = -0.5 * case.g * t[before] ** 2
    lead = float(np.max((y_ff - y_tip[before]) / case.length)) if before.any() else nan

    at_fall = traj.state_at_fall
    assert fell == (at_fall is not None)  # PhaseEvents sets the two together
    y_min = float(at_fall[0][-1, 1]) if at_fall is not None else float(np.min(y_tip))
    a_max, t_amax = best("a_tip")
    ten, t_ten = best("tension")
    fx, t_fx = best("fx")
    fy, t_fy = best("fy")
    ph = traj.phases

    pot = potential(energy)
    total = pot + energy["kinetic"]
    if at_fall is not None:
        released = float(pot[0] - potential(_energies(case, *at_fall)))
        w_fall = traj.dissipated_at_fall
    else:
        released = float(np.max(pot[0] - pot))
        w_fall = nan
    closure = np.abs(total + energy["dissipated"] - total[0])
    return {
        "t_fall": t_fall,
        "fall_ratio": t_fall / case.free_fall_time if fell else nan,
        "y_tip_min": y_min,
        "v_tip_max": v_max,
        "t_vmax": t_vmax,
        "a_tip_max": a_max,
        "t_amax": t_amax,
        "tension_max": ten,
        "t_tension_max": t_ten,
        "tension_ratio": ten / (case.mass * case.g),
        "fx_max": fx,
        "t_fx_max": t_fx,
        "fy_max": fy,
        "t_fy_max": t_fy,
        "t_whip_start": ph["t_whip_start"],
        "t_whip_end": ph["t_whip_end"],
        "whip_duration": ph["t_whip_end"] - ph["t_whip_start"],
        "lead_over_free_fall": lead,
        "t_rebound_apex": ph["t_rebound_apex"],
        "rebound_height": ph["y_tip_apex"] - y_min,
        # the unfolding: up to the whip, or the fall if the tip never turned 45 degrees
        **buckling.measure(t, traj.position, np.fmin(ph["t_whip_start"], t_fall)),
        **_wave_speeds(case, traj, front),
        "dissipated_fraction": w_fall / released if fell and released > 0 else nan,
        "energy_error": float(closure.max() / released) if released > 0 else nan,
    }
