"""The TS monitor and the phase events on a fake TS whose interpolant is a polynomial.

No PETSc: :class:`chaints.recorder.Recorder` sees the TS only through
``interpolate``/``getPrevTime`` and the chain through two callables, so the
frame interpolation and the Gauss quadrature of the dissipated work can be
checked against exact answers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from chaints.case import Case
from chaints.events import PhaseEvents
from chaints.recorder import Recorder
from chaints.state import ChainState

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
    """(a_tip, v_tip, tension, fx, fy, y_tip) as simple functions of the state."""
    return (abs(u[3]), abs(u[2]), u[0] ** 2, abs(u[0]), abs(u[1]), u[1])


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
    assert "y_after_fall" not in rec.extrema and math.isnan(rec.work_at_fall)


def test_fall_splits_the_extrema_and_marks_the_work():
    rec = Recorder(FPS, observe, power, scratch=FakeVec(np.zeros(4)))
    ts = PolyTS(STEPS)

    def monitor(ts_, step, t, U):
        if t == 0.0125 and not rec.fallen:  # the event handler runs before the monitor
            rec.fall(t, tip_speed=123.0, y_tip=-5.0)
        rec(ts_, step, t, U)

    ts.run(monitor)
    assert rec.t_fall == 0.0125
    assert rec.work_at_fall == pytest.approx(exact_work(0.0125), rel=1e-13)
    assert rec.extrema["v_tip"] == (123.0, 0.0125)  # speeds after the fall are ignored
    after = [t for t in sorted(set(STEPS) | set(rec.times)) if t >= 0.0125]
    ys = [u_of(t)[1] for t in after]
    best = int(np.argmax(ys))
    assert rec.extrema["y_after_fall"] == pytest.approx((ys[best], after[best]), rel=1e-14)


class Held:
    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def getArray(self, readonly: bool = False) -> np.ndarray:
        return self.u


def test_phase_events_are_armed_by_depth_and_stop_after_the_fall():
    case = Case(n_elements=4, opening=0.1)
    chain = ChainState(case)
    rec = Recorder(FPS, observe, power, scratch=None)
    ev = PhaseEvents(chain, rec, case.length, stop_after_fall=0.02, t_end=0.7)
    X = np.zeros((5, 2))
    V = np.zeros((5, 2))
    X[1:, 0] = np.linspace(0.01, 0.1, 4)
    X[1:, 1] = [-0.3, -0.6, -0.6, -0.3]
    V[-1] = (0.5, -2.0)
    fvalue = np.zeros(2)

    X[-1, 1] = -0.01 * case.length + 1e-6  # not yet 1 % of L down: held
    ev.indicator(None, 0.1, Held(chain.pack(X, V)), fvalue)
    assert list(fvalue) == [-1.0, 1.0]

    X[-1, 1] = -0.3  # armed: vy and v . a
    ev.indicator(None, 0.2, Held(chain.pack(X, V)), fvalue)
    ax, ay = chain.tip_acceleration(X, V)
    assert fvalue[0] == -2.0 and fvalue[1] == pytest.approx(0.5 * ax - 2.0 * ay, rel=1e-14)

    ts = PolyTS([0.0])
    ev.postevent(ts, [1], 0.25, Held(chain.pack(X, V)), True)
    assert rec.extrema["v_tip"] == pytest.approx((math.hypot(0.5, 2.0), 0.25))
    V[-1] = (0.0, 0.0)
    ev.postevent(ts, [0], 0.3, Held(chain.pack(X, V)), True)
    assert ev.t_fall == rec.t_fall == 0.3 and ts.max_time == pytest.approx(0.32)
    np.testing.assert_array_equal(ev.state_at_fall[0], X)
    ev.indicator(None, 0.31, Held(chain.pack(X, V)), fvalue)
    assert fvalue[1] == 1.0  # the speed event is off after the fall
