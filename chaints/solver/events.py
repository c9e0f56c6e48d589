"""The phase events of a release, located by TSEvent (paper section 4).

The tip P's velocity (vx, vy) turns from straight down, through horizontal,
to up; the paper's whipping phase is where "the direction of the vertical
motion of the tip changes sign" (docs/model.md, "Phases and what to
measure"). The indicators, by slot:

* slot 0, ``t_fall``: vy crosses upward, the end of the unfolding;
* slot 1, speed peaks of the tip: ``d|v|/dt = v . a / |v|`` crosses downward, so the peak
  tip speed before t_fall is a located value, not a sample;
* slots 2 and 3, ``t_whip_start``: ``vy + |vx|`` crosses upward, the velocity turning to
  45 degrees below horizontal; the last such crossing before t_fall counts,
  a downward crossing (slot 3) withdraws an earlier one;
* slot 4, ``t_whip_end``: ``vy - |vx|`` crosses upward after t_fall, 45 degrees above;
* slot 5, ``t_rebound_apex``: vy crosses downward after t_fall, the top of the rebound.

Every indicator is held at a constant sign while it is off: until the tip has
first fallen 1 % of L (so that the rest state at t = 0 is never taken for a
crossing), after the fall for slots 1-3, before it and once fired for 4 and
5. The events only observe: their times go to the
:class:`~chaints.solver.recorder.Recorder` and :attr:`PhaseEvents.phases`, and
``stop_after_fall`` moves the TS's end time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from ..model.state import ChainState
from .recorder import Recorder

ARMED_DEPTH = 0.01  # of L: the tip must have fallen this far before an event can fire
_ORDER = (1, 2, 3, 0, 4, 5)


class PhaseEvents:
    """Indicator and post-event functions for ``TS.setEventHandler``."""

    #: +1: only upward crossings; -1: only downward (slots in the module docstring)
    directions = (1, -1, 1, -1, 1, -1)
    terminate = (False,) * 6
    #: velocities to 1e-7 m/s; v . a to 1e-3 m^2/s^3 (its scale is ``|v| |a|`` ~ 1e5)
    tolerances = (1e-7, 1e-3, 1e-7, 1e-7, 1e-7, 1e-7)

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
        self._turn_down = math.nan  # the latest 45-degree crossing before the fall
        self.phases = dict.fromkeys(
            ("t_whip_start", "t_whip_end", "t_rebound_apex", "y_tip_apex"), math.nan
        )

    def indicator(self, ts: Any, t: float, U: Any, fvalue: np.ndarray) -> None:
        X, V = self.chain.nodes(U.getArray(readonly=True))
        vx, vy = V[-1]
        fell = not math.isnan(self.t_fall)
        if not fell and not X[-1, 1] < self.armed_below:
            fvalue[:] = (-1.0, 1.0, -1.0, -1.0, -1.0, 1.0)
        elif not fell:
            ax, ay = self.chain.tip_acceleration(X, V)
            fvalue[:] = (vy, vx * ax + vy * ay, vy + abs(vx), vy + abs(vx), -1.0, 1.0)
        else:
            done_end = not math.isnan(self.phases["t_whip_end"])
            done_apex = not math.isnan(self.phases["t_rebound_apex"])
            fvalue[:] = (
                1.0,
                1.0,
                1.0,
                1.0,
                1.0 if done_end else vy - abs(vx),
                -1.0 if done_apex else vy,
            )

    def postevent(self, ts: Any, events: Iterable[int], t: float, U: Any, forward: bool) -> None:
        X, V = self.chain.nodes(U.getArray(readonly=True))
        speed = float(np.hypot(*V[-1]))
        t = float(t)
        for ev in sorted(events, key=_ORDER.index):  # the fall after the slots it ends
            fell = not math.isnan(self.t_fall)
            if ev == 0 and not fell:
                self.t_fall = t
                self.state_at_fall = (X.copy(), V.copy())
                self.phases["t_whip_start"] = self._turn_down
                self.recorder.fall(t, speed)
                if self.stop_after_fall is not None:
                    ts.setMaxTime(min(self.t_end, t + self.stop_after_fall))
            elif ev == 1 and not fell:
                self.recorder.offer("v_tip", speed, t)
            elif ev == 2 and not fell:
                self._turn_down = t
            elif ev == 3 and not fell:
                self._turn_down = math.nan
            elif ev == 4 and fell and math.isnan(self.phases["t_whip_end"]):
                self.phases["t_whip_end"] = t
            elif ev == 5 and fell and math.isnan(self.phases["t_rebound_apex"]):
                self.phases["t_rebound_apex"] = t
                self.phases["y_tip_apex"] = float(X[-1, 1])
