"""A filmed tip track against the model's tip: the model at the film's times, the residuals.

The track is in the model's frame (docs/model.md, "Setting and geometry"): metres, the
fixed end at the origin, y up, the free end released from (d_o, 0) at the
model's t = 0. The film's clock may start elsewhere: film time t is model
time t - t_offset, so ``t_offset`` is the film's time of the release.
Before the release the model's tip is at rest where it starts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicHermiteSpline


@dataclass(frozen=True)
class Track:
    """Tip positions per film frame: times ``t`` (s, increasing), ``y`` and optional ``x`` (m)."""

    t: np.ndarray
    y: np.ndarray
    x: np.ndarray | None = None
    source: str = ""

    @property
    def components(self) -> tuple[str, ...]:
        """The measured coordinates, in the order of :func:`residuals`: y, then x if given."""
        return ("y",) if self.x is None else ("y", "x")

    def window(self, start: float, end: float) -> Track:
        """The frames with ``start <= t <= end``."""
        keep = (self.t >= start) & (self.t <= end)
        return Track(
            self.t[keep], self.y[keep], None if self.x is None else self.x[keep], self.source
        )

    def __len__(self) -> int:
        return len(self.t)


def tip_at(
    times: np.ndarray, frame_t: np.ndarray, position: np.ndarray, velocity: np.ndarray
) -> np.ndarray:
    """The model's tip (x, y) at model ``times``, shape (len(times), 2).

    Cubic Hermite interpolation between frames of position and velocity (the
    error is fourth order in the frame spacing, not second as linear
    interpolation of positions would be). Times before 0 give the rest
    position; times past the last frame give NaN.
    """
    times = np.asarray(times, dtype=float)
    out = np.full((len(times), 2), np.nan)
    before = times < frame_t[0]
    out[before] = position[0]
    inside = ~before & (times <= frame_t[-1])
    if len(frame_t) >= 2 and inside.any():
        out[inside] = CubicHermiteSpline(frame_t, position, velocity, axis=0)(times[inside])
    elif inside.any():
        out[inside] = position[0]
    return out


def residuals(
    track: Track,
    frame_t: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    t_offset: float = 0.0,
    scale: float = 1.0,
) -> np.ndarray:
    """(model - film) / ``scale`` at every frame of ``track``: the y misses, then the x misses.

    ``scale`` is the position noise (one pixel, say) for residuals in units
    of it, 1 m for residuals in metres. NaN where the model's run ended
    before the frame's time.
    """
    tip = tip_at(track.t - t_offset, frame_t, position, velocity)
    parts = [tip[:, 1] - track.y]
    if track.x is not None:
        parts.append(tip[:, 0] - track.x)
    return np.concatenate(parts) / scale
