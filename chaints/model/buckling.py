"""Local buckling of the falling strand during the unfolding (paper section 4, Fig. 14a).

The falling strand runs from the end of the fold's turn to the tip P: going
up the falling side from the chain's lowest node, the turn is complete at the
first element whose tangent no longer points away from the fixed strand
(the bulb of the fold is widest there); if no element does, at the element
that has turned most. A straight strand lies on its chord (start to tip);
the strand's **bow** is its largest lateral distance from that chord. The
rest shape already has a bow (3.8 mm on T2: the fold's bulb is wider than the
opening), so a buckle is what the fall adds to it:

* ``t_buckling``: the first time the bow exceeds the rest shape's by
  :data:`THRESHOLD` (two pixels of the paper's film), interpolated between
  frames;
* ``buckling_amplitude``: the largest such excess before the whip;
* at the frame of that largest excess, ``buckling_position`` (arc length from
  the tip to the strand's farthest node from the chord) and
  ``buckling_wavelength`` (twice the arc length between the chord crossings
  that bracket it).

All four are NaN when the excess never reaches the threshold.
"""

from __future__ import annotations

import math

import numpy as np

from .wave import arc_from_tip

#: growth of the bow (m) that counts as buckling: 2 pixels at 1.58 mm/pixel
THRESHOLD = 3e-3
#: a strand needs this many nodes to have a shape
MIN_NODES = 4

#: the metrics :func:`measure` gives
NAMES = ("t_buckling", "buckling_position", "buckling_amplitude", "buckling_wavelength")


def strand_deviation(x: np.ndarray) -> tuple[int, np.ndarray] | None:
    """The falling strand of one frame and its nodes' signed distances from its chord.

    Parameters
    ----------
    x
        Node positions of one frame, (NE+1, 2), m.

    Returns
    -------
    tuple of (int, numpy.ndarray) or None
        The strand's first node and the signed distances (m) of its nodes, first to tip,
        from the chord; None when the fold has reached the tip (fewer than
        :data:`MIN_NODES` nodes left).
    """
    bottom = int(np.argmin(x[:, 1]))
    if x.shape[0] - bottom < MIN_NODES:
        return None
    tangent = np.diff(x[bottom:], axis=0)
    away = tangent[:, 0] * np.sign(tangent[0, 0]) / np.linalg.norm(tangent, axis=1)
    turned = np.flatnonzero(away <= 0.0)
    start = bottom + int(turned[0] if turned.size else np.argmin(away))
    s = x[start:]
    if s.shape[0] < MIN_NODES:
        return None
    chord = s[-1] - s[0]
    normal = np.array([-chord[1], chord[0]]) / np.hypot(*chord)
    dev = (s - s[0]) @ normal
    dev[-1] = 0.0  # on the chord by construction; rounding must not hide the last crossing
    return start, dev


def bow(x: np.ndarray) -> float:
    """The bow of one frame: the falling strand's largest distance from its chord.

    Parameters
    ----------
    x
        Node positions of one frame, (NE+1, 2), m.

    Returns
    -------
    float
        The bow (m); NaN when there is no falling strand (:func:`strand_deviation`).
    """
    r = strand_deviation(x)
    return math.nan if r is None else float(np.max(np.abs(r[1])))


def measure(time: np.ndarray, X: np.ndarray, t_stop: float) -> dict[str, float]:
    """The four buckling metrics (the module's docstring) over the frames before ``t_stop``.

    Parameters
    ----------
    time
        Frame times, (F,), s.
    X
        Node positions at the frames, (F, NE+1, 2), m.
    t_stop
        The whip's start: frames from it on are not looked at (all frames when NaN).

    Returns
    -------
    dict of str to float
        ``t_buckling`` (s), ``buckling_position``, ``buckling_amplitude`` and
        ``buckling_wavelength`` (m); all NaN when the bow never grows by :data:`THRESHOLD`.
    """
    nan = dict.fromkeys(NAMES, math.nan)
    frames = np.flatnonzero(time < t_stop) if not math.isnan(t_stop) else np.arange(time.size)
    if frames.size < 2:
        return nan
    bows = np.array([bow(X[k]) for k in frames])
    rest = 0.0 if math.isnan(bows[0]) else bows[0]
    excess = np.where(np.isnan(bows), -math.inf, bows - rest)
    peak = int(np.argmax(excess))
    if excess[peak] < THRESHOLD:
        return nan
    k = int(np.argmax(excess >= THRESHOLD))
    t0, t1 = time[frames[k - 1]], time[frames[k]]
    e0, e1 = max(excess[k - 1], 0.0), excess[k]
    onset = t1 - (e1 - THRESHOLD) * (t1 - t0) / (e1 - e0)
    found = strand_deviation(X[frames[peak]])
    assert found is not None  # bows[peak] is finite: that frame has a falling strand
    start, dev = found
    s = arc_from_tip(X[frames[peak], start:])
    far = int(np.argmax(np.abs(dev)))
    return {
        "t_buckling": float(onset),
        "buckling_position": float(s[far]),
        "buckling_amplitude": float(excess[peak]),
        "buckling_wavelength": 2.0 * _half_wave(s, dev, far),
    }


def _half_wave(s: np.ndarray, dev: np.ndarray, far: int) -> float:
    """Arc length between the chord crossings on either side of node ``far``.

    The strand's ends lie on the chord (dev = 0), so both crossings exist.
    """
    sign = np.sign(dev)
    change = np.flatnonzero(sign[:-1] != sign[1:])
    i = change[change < far][-1], change[change >= far][0]
    at = [s[j] + (s[j + 1] - s[j]) * dev[j] / (dev[j] - dev[j + 1]) for j in i]
    return float(abs(at[0] - at[1]))
