"""The TS monitor and the phase events on a fake TS whose interpolant is a polynomial.

No PETSc: :class:`chaints.solver.recorder.Recorder` sees the TS only through
``interpolate``/``getPrevTime`` and the chain through two callables, so the
frame interpolation and the Gauss quadrature of the dissipated work can be
checked against exact answers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from chaints.model.state import ChainState
from chaints.schema.case import Case
from chaints.solver.events import PhaseEvents
from chaints.solver.recorder import Recorder

# u(t) = 4 components, each a polynomial (coefficients in increasing powers)
COEFFS = np.array(
    [
        [0.1, -2.0, 3.0],  # quadratic
        [1.0, 0.5, -4.0],  # quadratic
        [0.0, 1.0, 0.0, -7.0],  # cubic
        [2.0],
    ],
    dtype=object,
)


def u_of(t: float) -> np.ndarray:
    return np.array([P.polyval(t, c) for c in COEFFS])


class FakeVec:
    def __init__(self, a: np.ndarray) -> None:
        self.a = np.array(a, dtype=float)

    def getArray(self, readonly: bool = False) -> np.ndarray:
        return self.a


class PolyTS:
    """Steps through ``times``; its interpolant is exactly :func:`u_of`."""

    def __init__(self, times) -> None:
        self.times = list(times)
        self.prev = 0.0
        self.max_time = math.inf

    def interpolate(self, t: float, vec: FakeVec) -> None:
        assert self.prev - 1e-15 <= t <= self.now + 1e-15, "interpolation outside the step"
        vec.a[:] = u_of(t)

    def getPrevTime(self) -> float:
        return self.prev

    def setMaxTime(self, t: float) -> None:
        self.max_time = t

    def run(self, monitor, repeat_at=()) -> None:
        self.now = 0.0
        monitor(self, 0, 0.0, FakeVec(u_of(0.0)))
        for k in range(1, len(self.times)):
            self.prev, self.now = self.times[k - 1], self.times[k]
            monitor(self, k, self.now, FakeVec(u_of(self.now)))
            if k in repeat_at:  # TSEvent re-runs the monitor for a re-taken step
                monitor(self, k, self.now, FakeVec(u_of(self.now)))


def power(u: np.ndarray) -> float:
    """Product of two quadratics: degree 4 in t, which 3-point Gauss integrates exactly."""
    return u[0] * u[1]


def exact_work(t: float) -> float:
    return P.polyval(t, P.polyint(P.polymul(COEFFS[0], COEFFS[1])))


def observe(u: np.ndarray) -> tuple:
    """(a_tip, v_tip, tension, fx, fy) as simple functions of the state."""
    return (abs(u[3]), abs(u[2]), u[0] ** 2, abs(u[0]), abs(u[1]))


# irregular steps; 0.0125 ends exactly on a frame, some steps hold no frame, one holds many
STEPS = [0.0, 0.0007, 0.0012, 0.0125, 0.01254, 0.0126, 0.031, 0.0437, 0.05]
FPS = 400.0


@pytest.fixture
def recorded():
    rec = Recorder(FPS, observe, power, scratch=FakeVec(np.zeros(4)))
    PolyTS(STEPS).run(rec, repeat_at={3, 6})
    return rec


def test_frames_are_the_interpolant_at_k_over_fps(recorded):
    rec = recorded
    n = int(STEPS[-1] * FPS) + 1
    assert rec.times == [k / FPS for k in range(n)]  # exactly k / fps, every frame once
    want = np.array([u_of(k / FPS) for k in range(n)])
    np.testing.assert_allclose(np.array(rec.states), want, rtol=1e-14, atol=1e-15)


def test_dissipated_work_is_exact_for_a_degree_4_power(recorded):
    rec = recorded
    for t, w in zip(rec.times, rec.work, strict=True):
        assert w == pytest.approx(exact_work(t), rel=1e-13, abs=1e-16)
    assert rec.work_total == pytest.approx(exact_work(STEPS[-1]), rel=1e-13)


def test_extrema_over_steps_and_frames(recorded):
    rec = recorded
    samples = sorted(set(STEPS) | set(rec.times))
    for name, k in (("a_tip", 0), ("tension", 2), ("fx", 3), ("fy", 4)):
        values = [observe(u_of(t))[k] for t in samples]
        best = int(np.argmax(values))
        assert rec.extrema[name] == pytest.approx((values[best], samples[best]), rel=1e-14)
    assert math.isnan(rec.work_at_fall)


def test_fall_splits_the_extrema_and_marks_the_work():
    rec = Recorder(FPS, observe, power, scratch=FakeVec(np.zeros(4)))
    ts = PolyTS(STEPS)

    def monitor(ts_, step, t, U):
        if t == 0.0125 and not rec.fallen:  # the event handler runs before the monitor
            rec.fall(t, tip_speed=123.0)
        rec(ts_, step, t, U)

    ts.run(monitor)
    assert rec.t_fall == 0.0125
    assert rec.work_at_fall == pytest.approx(exact_work(0.0125), rel=1e-13)
    assert rec.extrema["v_tip"] == (123.0, 0.0125)  # speeds after the fall are ignored


class Held:
    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def getArray(self, readonly: bool = False) -> np.ndarray:
        return self.u


def test_phase_events_are_armed_by_depth_and_switch_at_the_fall():
    case = Case(n_elements=4, opening=0.1)
    chain = ChainState(case)
    rec = Recorder(FPS, observe, power, scratch=None)
    ev = PhaseEvents(chain, rec, case.length, stop_after_fall=0.02, t_end=0.7)
    X = np.zeros((5, 2))
    V = np.zeros((5, 2))
    X[1:, 0] = np.linspace(0.01, 0.1, 4)
    X[1:, 1] = [-0.3, -0.6, -0.6, -0.3]
    V[-1] = (0.5, -2.0)
    fvalue = np.zeros(6)

    def indicate(t):
        ev.indicator(None, t, Held(chain.pack(X, V)), fvalue)
        return list(fvalue)

    X[-1, 1] = -0.01 * case.length + 1e-6  # not yet 1 % of L down: every slot held
    assert indicate(0.1) == [-1.0, 1.0, -1.0, -1.0, -1.0, 1.0]

    X[-1, 1] = -0.3  # armed: vy, v . a, vy + |vx| twice; whip end and apex wait for the fall
    ax, ay = chain.tip_acceleration(X, V)
    got = indicate(0.2)
    assert got[0] == -2.0 and got[1] == pytest.approx(0.5 * ax - 2.0 * ay, rel=1e-14)
    assert got[2:] == [-1.5, -1.5, -1.0, 1.0]

    ts = PolyTS([0.0])
    ev.postevent(ts, [1], 0.25, Held(chain.pack(X, V)), True)
    assert rec.extrema["v_tip"] == pytest.approx((math.hypot(0.5, 2.0), 0.25))
    ev.postevent(ts, [2], 0.26, Held(chain.pack(X, V)), True)  # turned to 45 degrees ...
    ev.postevent(ts, [3], 0.27, Held(chain.pack(X, V)), True)  # ... and back: withdrawn
    ev.postevent(ts, [2], 0.28, Held(chain.pack(X, V)), True)
    V[-1] = (-1.0, 0.0)
    ev.postevent(ts, [0], 0.3, Held(chain.pack(X, V)), True)
    assert ev.t_fall == rec.t_fall == 0.3 and ts.max_time == pytest.approx(0.32)
    assert ev.phases["t_whip_start"] == 0.28
    np.testing.assert_array_equal(ev.state_at_fall[0], X)

    V[-1] = (-1.0, 0.4)
    assert indicate(0.31) == [1.0, 1.0, 1.0, 1.0, -0.6, 0.4]  # speed and start slots off
    ev.postevent(ts, [4], 0.31, Held(chain.pack(X, V)), True)
    X[-1, 1] = -0.1
    ev.postevent(ts, [5], 0.4, Held(chain.pack(X, V)), True)
    ev.postevent(ts, [5], 0.5, Held(chain.pack(X, V)), True)  # only the first apex counts
    assert ev.phases == {
        "t_whip_start": 0.28,
        "t_whip_end": 0.31,
        "t_rebound_apex": 0.4,
        "y_tip_apex": -0.1,
    }
    assert indicate(0.41) == [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]  # fired slots held past zero
