"""The phase events of a release, located by TSEvent (paper section 4).

0. ``t_fall``: the tip's vertical velocity turns from negative to positive,
   the end of the unfolding (docs/model.md, "Phases").
1. speed peaks of the tip: d|v|/dt = v . a / |v| turns negative, so the peak
   tip speed before t_fall is a located value, not a sample.

Both indicators are held at a constant sign until the tip has fallen 1 % of
L, so the rest state at t = 0 is never taken for a crossing; the speed
event is switched off after t_fall. The events only observe: their times go
to the :class:`~chaints.recorder.Recorder`, and ``stop_after_fall`` moves
the TS's end time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .recorder import Recorder
from .state import ChainState

ARMED_DEPTH = 0.01  # of L: the tip must have fallen this far before an event can fire


class PhaseEvents:
    """Indicator and post-event functions for ``TS.setEventHandler``."""

    #: +1: only upward crossings (vy - to +); -1: only downward (v . a + to -)
    directions = (1, -1)
    terminate = (False, False)
    #: vy to 1e-7 m/s; v . a to 1e-3 m^2/s^3 (its scale is |v| |a| ~ 1e5)
    tolerances = (1e-7, 1e-3)

    def __init__(
        self,
        chain: ChainState,
        recorder: Recorder,
        length: float,
        stop_after_fall: float | None,
        t_end: float,
    ) -> None:
        self.chain = chain
        self.recorder = recorder
        self.armed_below = -ARMED_DEPTH * length
        self.stop_after_fall = stop_after_fall
        self.t_end = t_end
        self.t_fall = math.nan
        self.state_at_fall: tuple[np.ndarray, np.ndarray] | None = None

    def indicator(self, ts: Any, t: float, U: Any, fvalue: np.ndarray) -> None:
        X, V = self.chain.nodes(U.getArray(readonly=True))
        armed = X[-1, 1] < self.armed_below
        fvalue[0] = V[-1, 1] if armed else -1.0
        if armed and math.isnan(self.t_fall):
            ax, ay = self.chain.tip_acceleration(X, V)
            fvalue[1] = V[-1, 0] * ax + V[-1, 1] * ay
        else:
            fvalue[1] = 1.0

    def postevent(self, ts: Any, events: list[int], t: float, U: Any, forward: bool) -> None:
        X, V = self.chain.nodes(U.getArray(readonly=True))
        speed = float(np.hypot(*V[-1]))
        for ev in events:
            if ev == 0 and math.isnan(self.t_fall):
                self.t_fall = float(t)
                self.state_at_fall = (X.copy(), V.copy())
                self.recorder.fall(t, speed, float(X[-1, 1]))
                if self.stop_after_fall is not None:
                    ts.setMaxTime(min(self.t_end, t + self.stop_after_fall))
            elif ev == 1:
                self.recorder.offer("v_tip", speed, t)
