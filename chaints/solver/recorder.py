"""The TS monitor of a release: frames at the output rate, the energy ledger, running extrema.

PETSc calls a :class:`Recorder` after every accepted step. Frames at
``k / fps`` that fall inside the step are read off the integrator's own
interpolant (TSInterpolate), not forced as steps; the work dissipated over
the step is 3-point Gauss quadrature of the dissipation power on that
interpolant, so the energy ledger E(t) + W_d(t) = E(0) closes to the
integrator's accuracy (docs/model.md, "Physics checks"). Peaks of the tip
acceleration, tip speed and support force are taken over step ends and
frames; the phase events add their exact times (:mod:`chaints.solver.events`).

The recorder sees the TS only through ``interpolate(t, vec)`` and
``getPrevTime()`` and the chain only through two callables, so it is tested
with a fake TS whose interpolant is a polynomial.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..schema.case import FRAME_TOLERANCE

_GAUSS3 = (np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)]), np.array([5.0, 8.0, 5.0]) / 9.0)

#: names of :meth:`Recorder.observe`'s values, in the order ``observe(u)`` returns them
OBSERVED = ("a_tip", "v_tip", "tension", "fx", "fy")


class Recorder:
    """Frames, dissipated work and extrema of one run; the TS monitor is the instance itself.

    ``observe(u)`` returns the values named in :data:`OBSERVED`; ``power(u)``
    the dissipated power; ``scratch`` is a vector TSInterpolate can fill
    (a PETSc Vec, or anything with ``getArray``).
    """

    def __init__(
        self,
        fps: float,
        observe: Callable[[np.ndarray], tuple],
        power: Callable[[np.ndarray], float],
        scratch: Any,
    ) -> None:
        self.fps = fps
        self._observe = observe
        self._power = power
        self._scratch = scratch
        self.times: list[float] = []
        self.states: list[np.ndarray] = []
        self.work: list[float] = []  # dissipated work at each frame
        self.extrema: dict[str, tuple[float, float]] = {}
        self.work_total = 0.0  # dissipated work at the last step end
        self.t_fall = math.nan
        self.work_at_fall = math.nan
        self._t_last = -math.inf
        self._next_frame = 0

    # -- what the events tell the recorder
    def offer(self, name: str, value: float, t: float) -> None:
        """Keep (value, t) if it is the largest ``name`` so far."""
        old = self.extrema.get(name)
        if old is None or value > old[0]:
            self.extrema[name] = (float(value), float(t))

    def fall(self, t: float, tip_speed: float) -> None:
        """The tip's lowest point was located at ``t`` (the t_fall event)."""
        self.t_fall = float(t)
        self.offer("v_tip", tip_speed, t)

    @property
    def fallen(self) -> bool:
        return not math.isnan(self.t_fall)

    # -- the monitor
    def __call__(self, ts: Any, step: int, t: float, U: Any) -> None:
        u = U.getArray(readonly=True)
        if step == 0:
            self._frame(0.0, u, 0.0)
            self._next_frame = 1
            self._t_last = t
            return
        if t <= self._t_last:
            return  # the monitor runs again for a step re-taken to land on an event
        t0 = ts.getPrevTime()
        w0 = self.work_total
        while True:
            tf = self._next_frame / self.fps
            if tf > t * (1 + FRAME_TOLERANCE):
                break
            uf = u if tf >= t else self._interpolate(ts, tf).copy()
            self._frame(tf, uf, w0 + self._work(ts, t0, min(tf, t)))
            self._next_frame += 1
        self.work_total = w0 + self._work(ts, t0, t)
        if self.fallen and math.isnan(self.work_at_fall) and t >= self.t_fall:
            self.work_at_fall = self.work_total  # the event ended this step at t_fall
        self._extrema(t, u)
        self._t_last = t

    def _frame(self, tf: float, u: np.ndarray, work: float) -> None:
        self.times.append(tf)
        self.states.append(np.array(u, copy=True))
        self.work.append(work)
        self._extrema(tf, u)

    def _extrema(self, t: float, u: np.ndarray) -> None:
        a, v, tension, fx, fy = self._observe(u)
        self.offer("a_tip", a, t)
        if not self.fallen:
            self.offer("v_tip", v, t)
        self.offer("tension", tension, t)
        self.offer("fx", fx, t)
        self.offer("fy", fy, t)

    def _interpolate(self, ts: Any, t: float) -> np.ndarray:
        ts.interpolate(t, self._scratch)
        return self._scratch.getArray(readonly=True)

    def _work(self, ts: Any, a: float, b: float) -> float:
        """Dissipated work over [a, b] inside one step: 3-point Gauss on the interpolant."""
        xg, wg = _GAUSS3
        h = b - a
        return sum(
            0.5 * h * wk * self._power(self._interpolate(ts, a + 0.5 * h * (1.0 + xk)))
            for xk, wk in zip(xg, wg, strict=True)
        )
