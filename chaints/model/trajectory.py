"""What one run of the TS produced: frames, events, extrema, solver statistics (pure data)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Trajectory:
    """Frames at the output rate, the phase events and running extrema of one release.

    ``extrema`` maps a name (``a_tip``, ``v_tip``, ``tension``, ``fx``, ``fy``)
    to its largest (value, time) over every accepted step, every frame and the
    event times (:class:`chaints.solver.recorder.Recorder`). ``phases`` holds the
    event-located ``t_whip_start``, ``t_whip_end``, ``t_rebound_apex`` and the
    tip height ``y_tip_apex`` there, NaN when not reached
    (:class:`chaints.solver.events.PhaseEvents`).
    """

    time: np.ndarray  # (F,), frame times k / fps
    position: np.ndarray  # (F, NE+1, 2)
    velocity: np.ndarray  # (F, NE+1, 2)
    tip_acceleration: np.ndarray  # (F, 2), from the model forces
    support_force: np.ndarray  # (F, 2)
    tension: np.ndarray  # (F, NE), axial force of each element
    dissipated: np.ndarray  # (F,), work done by the dashpots and drag since release
    t_fall: float
    dissipated_at_fall: float
    state_at_fall: tuple[np.ndarray, np.ndarray] | None  # (X, V) at t_fall
    extrema: dict[str, tuple[float, float]]
    phases: dict[str, float]
    solver: dict[str, float | int | str]
    status: str
    reason: str
