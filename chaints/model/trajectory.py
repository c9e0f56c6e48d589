"""What one run of the TS produced: frames, events, extrema, solver statistics (pure data)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Trajectory:
    """Frames at the output rate, the phase events and running extrema of one release.

    Attributes
    ----------
    time : numpy.ndarray
        (F,), the frame times k / fps, s.
    position, velocity : numpy.ndarray
        (F, NE+1, 2), every node's, m and m/s.
    tip_acceleration : numpy.ndarray
        (F, 2), the tip's, from the model forces (f/m), m/s².
    support_force : numpy.ndarray
        (F, 2), the force of the chain on O, N.
    tension : numpy.ndarray
        (F, NE), the axial force of each element, tension positive, N.
    dissipated : numpy.ndarray
        (F,), the work done by the dashpots and drag since release, J.
    t_fall : float
        The event-located fall time, s; NaN when not reached.
    dissipated_at_fall : float
        The dissipated work at ``t_fall``, J.
    state_at_fall : tuple of numpy.ndarray or None
        (X, V) at ``t_fall``.
    extrema : dict of str to (float, float)
        A name (``a_tip``, ``v_tip``, ``tension``, ``fx``, ``fy``) -> its largest
        (value, time) over every accepted step, every frame and the event times
        (:class:`chaints.solver.recorder.Recorder`).
    phases : dict of str to float
        The event-located ``t_whip_start``, ``t_whip_end``, ``t_rebound_apex`` and the
        tip height ``y_tip_apex`` there, NaN when not reached
        (:class:`chaints.solver.events.PhaseEvents`).
    solver : dict
        The solver's statistics and converged reason.
    status, reason : str
        ``"ok"``, ``"failed"`` or ``"interrupted"``, and why.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    tip_acceleration: np.ndarray
    support_force: np.ndarray
    tension: np.ndarray
    dissipated: np.ndarray
    t_fall: float
    dissipated_at_fall: float
    state_at_fall: tuple[np.ndarray, np.ndarray] | None
    extrema: dict[str, tuple[float, float]]
    phases: dict[str, float]
    solver: dict[str, float | int | str]
    status: str
    reason: str
