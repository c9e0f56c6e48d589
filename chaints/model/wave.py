"""The upward transverse wave the whip sends up the chain (paper section 4, Fig. 14b-d, eq. 24).

A transverse wave bends the chain where it passes and leaves rigid motion
(the hanging chain's slow swing) alone, so it is tracked by the bending rate
thetadot of eq. 21, which rigid motion does not change. The **front** at a
frame is the node nearest the support O whose ``|thetadot|`` is at least
:data:`FRONT_FRACTION` of the largest ``|thetadot|`` during the whip: the leading
edge of the kink itself (fainter precursors run ahead of it, the lower the
threshold the faster: 12, 23, 37 m/s on T2 at 0.1, 0.03, 0.01). Its position
is the arc length from the tip P, refined between nodes on ``log |thetadot|``. The front is
tracked from ``t_whip_start`` on, and its speed is the least-squares slope
over the frames of the whip window: the paper read c off the image sequence
of the whip (its Fig. 14b) and tied it to the tension by eq. 24,
c = sqrt(T / mu), so :func:`tension_speed` evaluates sqrt(N / mu) with the
element tension at the front over the same frames (docs/model.md, "Phases
and what to measure").
"""

from __future__ import annotations

import math

import numpy as np

#: the front is where ``|thetadot|`` falls below this fraction of its peak over the whip
FRONT_FRACTION = 0.1
#: a speed needs at least this many frames with a front in the window (3 at 500 fps on a
#: 30-element chain gave a front running down the chain)
MIN_FRAMES = 5


def turn_rate(X: np.ndarray, V: np.ndarray) -> np.ndarray:
    """The bending rate thetadot at the interior nodes 1 ... NE-1 (eq. 21).

    Parameters
    ----------
    X, V
        Node positions (m) and velocities (m/s), (..., NE+1, 2): one frame or many.

    Returns
    -------
    numpy.ndarray
        thetadot (rad/s), (..., NE-1): node i in column i-1.
    """
    a = X[..., 1:-1, :] - X[..., :-2, :]
    b = X[..., 2:, :] - X[..., 1:-1, :]
    da = V[..., :-2, :] - V[..., 1:-1, :]
    db = V[..., 2:, :] - V[..., 1:-1, :]
    # dtheta/dx_{i-1} = perp(a) / |a|^2 and dtheta/dx_{i+1} = perp(b) / |b|^2 (docs/model.md)
    return (a[..., 0] * da[..., 1] - a[..., 1] * da[..., 0]) / np.sum(a * a, axis=-1) + (
        b[..., 0] * db[..., 1] - b[..., 1] * db[..., 0]
    ) / np.sum(b * b, axis=-1)


def arc_from_tip(X: np.ndarray) -> np.ndarray:
    """Arc length from the tip to every node.

    Parameters
    ----------
    X
        Node positions, (..., NE+1, 2), m.

    Returns
    -------
    numpy.ndarray
        Arc length (m), (..., NE+1): the chain's length at node 0, 0 at the tip.
    """
    seg = np.linalg.norm(np.diff(X, axis=-2), axis=-1)
    rev = np.cumsum(seg[..., ::-1], axis=-1)[..., ::-1]
    return np.concatenate([rev, np.zeros(rev.shape[:-1] + (1,))], axis=-1)


def front(
    time: np.ndarray, X: np.ndarray, V: np.ndarray, t_start: float, t_stop: float
) -> tuple[np.ndarray, np.ndarray]:
    """Front position (m from the tip) and the index of its element at every frame.

    The threshold is :data:`FRONT_FRACTION` of the largest ``|thetadot|`` over the
    frames in [t_start, t_stop].

    Parameters
    ----------
    time
        Frame times, (F,), s.
    X, V
        Node positions (m) and velocities (m/s) at the frames, (F, NE+1, 2).
    t_start, t_stop
        The whip window (``t_whip_start``, ``t_whip_end``); all frames from ``t_start``
        when ``t_stop`` is NaN.

    Returns
    -------
    tuple of numpy.ndarray
        The front's arc length from the tip (m) and its element's index, (F,) each: NaN
        and -1 before ``t_start``, and everywhere when ``t_start`` is NaN.
    """
    out = np.full(time.shape, math.nan)
    element = np.full(time.shape, -1, dtype=int)
    frames = np.flatnonzero(time >= t_start)  # empty when t_start is NaN
    if frames.size == 0:
        return out, element
    rate = np.abs(turn_rate(X[frames], V[frames]))  # (k, NE-1), node i in column i-1
    window = time[frames] <= t_stop if not math.isnan(t_stop) else np.ones(frames.size, bool)
    peak = rate[window].max() if window.any() else rate.max()
    if not peak > 0:
        return out, element
    thr = FRONT_FRACTION * peak
    above = rate >= thr
    has = above.any(axis=1)
    first = np.argmax(above, axis=1)  # column of the node nearest O above the threshold
    node = first + 1
    rows = np.arange(frames.size)
    arc = arc_from_tip(X[frames])
    s_node = arc[rows, node]
    # refine toward node - 1 (below the threshold), linear in log |thetadot|
    log_in = np.log(rate[rows, first])
    prev = np.where(first > 0, rate[rows, np.maximum(first - 1, 0)], 0.0)
    log_out = np.log(np.maximum(prev, 1e-300))
    frac = np.clip((log_in - math.log(thr)) / np.maximum(log_in - log_out, 1e-300), 0.0, 1.0)
    s = s_node + frac * (arc[rows, node - 1] - s_node)
    out[frames[has]] = s[has]
    element[frames[has]] = node[has] - 1  # the element between node - 1 and node
    return out, element


def fit_speed(time: np.ndarray, position: np.ndarray, t0: float, t1: float) -> float:
    """Least-squares d(position)/dt over the frames in [t0, t1] with a front.

    Parameters
    ----------
    time
        Frame times, (F,), s.
    position
        The front's arc length from the tip, (F,), m (NaN without a front).
    t0, t1
        The window, s.

    Returns
    -------
    float
        The speed (m/s), positive up the chain; NaN with fewer than :data:`MIN_FRAMES`
        frames with a front in the window.
    """
    sel = (time >= t0) & (time <= t1) & np.isfinite(position)
    if sel.sum() < MIN_FRAMES:
        return math.nan
    return float(np.polyfit(time[sel], position[sel], 1)[0])


def tension_speed(
    time: np.ndarray,
    position: np.ndarray,
    element: np.ndarray,
    tension: np.ndarray,
    mu: float,
    t0: float,
    t1: float,
) -> float:
    """Mean sqrt(N / mu) (eq. 24) with N the tension of the front's element, frames in [t0, t1].

    Compressed elements (N <= 0) carry no transverse wave and count as 0.

    Parameters
    ----------
    time
        Frame times, (F,), s.
    position, element
        The front's arc length (m, NaN without a front) and its element, (F,) each
        (:func:`front`).
    tension
        Axial force of every element at the frames, (F, NE), N.
    mu
        Mass per length M / L, kg/m.
    t0, t1
        The window, s.

    Returns
    -------
    float
        The speed (m/s); NaN with fewer than :data:`MIN_FRAMES` frames with a front.
    """
    sel = (time >= t0) & (time <= t1) & np.isfinite(position)
    if sel.sum() < MIN_FRAMES:
        return math.nan
    n = tension[np.flatnonzero(sel), element[sel]]
    return float(np.mean(np.sqrt(np.maximum(n, 0.0) / mu)))
