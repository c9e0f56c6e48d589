"""The phenomenon detectors on synthetic fields with known answers (no PETSc).

A sine buckle of set amplitude and wavelength on the falling strand of a
U-chain (:mod:`chaints.model.buckling`); a transverse pulse running up a hanging
chain at a set speed (:mod:`chaints.model.wave`); the element tension against the
nodal forces (:func:`chaints.model.kernels.element_tension`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from chaints.model import buckling, kernels, wave
from chaints.schema.case import Case

# -- a U-chain whose falling strand carries a sine buckle

SPACING = 0.005  # m between nodes
HEIGHT = 0.6  # fixed strand, m
RADIUS = 0.02  # fold, m
WAVELENGTH = 0.3  # m; the strand holds three half-waves, the middle one twice as deep


def u_chain(amplitude: float) -> np.ndarray:
    """Nodes O -> fold -> tip; the falling strand is x = 2 r - a(s) sin(2 pi s / lambda)."""
    fixed = np.stack([np.zeros(121), -np.linspace(0.0, HEIGHT, 121)], axis=1)
    phi = np.linspace(math.pi, 2 * math.pi, 14)[1:]
    fold = np.stack([RADIUS + RADIUS * np.cos(phi), -HEIGHT + RADIUS * np.sin(phi)], axis=1)
    s = np.arange(1, int(round(1.5 * WAVELENGTH / SPACING)) + 1) * SPACING
    depth = np.where((s > WAVELENGTH / 2) & (s < WAVELENGTH), 1.0, 0.5) * amplitude
    strand = np.stack(
        [2 * RADIUS - depth * np.sin(2 * math.pi * s / WAVELENGTH), -HEIGHT + s], axis=1
    )
    return np.concatenate([fixed, fold, strand])


def test_a_straight_strand_has_no_bow_and_starts_where_the_fold_turns():
    x = u_chain(0.0)
    start, dev = buckling.strand_deviation(x)
    np.testing.assert_allclose(x[start], (2 * RADIUS, -HEIGHT), atol=1e-15)
    assert np.max(np.abs(dev)) < 1e-15


def test_sine_buckle_amplitude_wavelength_position_and_onset():
    time = np.linspace(0.0, 0.1, 11)
    rate = 0.1  # m/s: the buckle grows linearly, 3 mm at t = 0.03 s
    X = np.stack([u_chain(rate * t) for t in time])
    got = buckling.measure(time, X, t_stop=math.nan)
    # the middle half-wave's crest (s = 3 lambda / 4) falls on a node
    assert got["t_buckling"] == pytest.approx(buckling.THRESHOLD / rate, rel=1e-9)
    assert got["buckling_amplitude"] == pytest.approx(0.01, rel=1e-9)
    # arc lengths along the curve are longer than along the chord by the buckle's slope
    assert got["buckling_wavelength"] == pytest.approx(WAVELENGTH, rel=0.02)
    assert got["buckling_position"] == pytest.approx(0.75 * WAVELENGTH, rel=0.02)


def test_buckling_before_the_stop_time_only_and_below_the_threshold_nan():
    time = np.linspace(0.0, 0.1, 11)
    X = np.stack([u_chain(0.1 * t) for t in time])
    early = buckling.measure(time, X, t_stop=0.055)  # frames up to 0.05 s: 5 mm at most
    assert early["buckling_amplitude"] == pytest.approx(0.005, rel=1e-9)
    assert all(math.isnan(v) for v in buckling.measure(time, X, t_stop=0.025).values())
    small = buckling.measure(time, np.stack([u_chain(0.02 * t) for t in time]), math.nan)
    assert set(small) == set(buckling.NAMES) and all(math.isnan(v) for v in small.values())


def test_no_strand_once_the_fold_reaches_the_tip():
    x = u_chain(0.0)[:125]  # the chain ends inside the fold
    assert buckling.strand_deviation(x) is None and math.isnan(buckling.bow(x))


# -- a pulse running up a hanging chain

NE = 150
L0 = 0.01
SPEED = 12.0  # m/s toward O


def pulse(t: np.ndarray, amplitude=0.005, width=0.05, s0=1.2):
    """Hanging chain x = A g(s + c t - s0), y = -s (s from O); the pulse runs toward O."""
    s = np.arange(NE + 1) * L0
    z = (s[None, :] + SPEED * t[:, None] - s0) / width
    g = amplitude * np.exp(-(z**2))
    X = np.stack([g, np.broadcast_to(-s, g.shape)], axis=-1)
    V = np.stack([-2 * z * g * SPEED / width, np.zeros_like(g)], axis=-1)
    return X, V


def test_turn_rate_is_the_time_derivative_of_the_turn_and_zero_for_rigid_motion():
    t = np.array([0.01 - 1e-7, 0.01, 0.01 + 1e-7])
    X, V = pulse(t)
    a = X[:, 1:-1] - X[:, :-2]
    b = X[:, 2:] - X[:, 1:-1]
    theta = np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], np.sum(a * b, axis=-1))
    fd = (theta[2] - theta[0]) / 2e-7
    np.testing.assert_allclose(wave.turn_rate(X, V)[1], fd, rtol=1e-5, atol=1e-6)
    omega = 3.0  # the chain turning as a rigid body about O
    rigid = np.stack([-omega * X[1, :, 1], omega * X[1, :, 0]], axis=-1)
    assert np.max(np.abs(wave.turn_rate(X[1], rigid))) < 1e-12


def test_the_front_of_a_pulse_runs_at_its_speed_and_eq24_gives_it_back():
    time = np.arange(0.0, 0.02, 5e-4)
    X, V = pulse(time)
    front, element = wave.front(time, X, V, t_start=0.002, t_stop=0.018)
    assert np.isnan(front[time < 0.002]).all() and (element[time < 0.002] == -1).all()
    assert wave.fit_speed(time, front, 0.002, 0.018) == pytest.approx(SPEED, rel=5e-3)
    arc = wave.arc_from_tip(X)
    k = np.flatnonzero(time >= 0.002)
    e = element[k]
    assert np.all(arc[k, e + 1] <= front[k]) and np.all(front[k] <= arc[k, e])
    mu = 0.02
    tension = np.full((time.size, NE), mu * SPEED**2)
    got = wave.tension_speed(time, front, element, tension, mu, 0.002, 0.018)
    assert got == pytest.approx(SPEED, rel=1e-12)
    assert math.isnan(wave.fit_speed(time, front, 0.002, 0.0029))  # two frames are too few


def test_element_tension_is_the_axial_force_on_the_nodes():
    """On a straight chain moving along itself there is no bending: node j's force is
    (N_j - N_{j-1}) t, so N_e is the sum of the first e + 1 nodal forces along t."""
    case = Case(n_elements=3, opening=0.5)
    p = kernels.pack(case.model_params())
    l0 = case.length / 3
    rng = np.random.default_rng(3)
    t = np.array([0.6, -0.8])
    s = np.concatenate([[0.0], np.cumsum(l0 + rng.normal(size=3) * 1e-4)])  # some in the gap
    X = s[:, None] * t
    V = rng.normal(size=4)[:, None] * 1e-3 * t
    f = np.zeros((4, 2))
    kernels.internal_forces(X, V, p, f)
    want = np.cumsum(f[:-1] @ t)
    np.testing.assert_allclose(kernels.element_tension(X, V, p), want, rtol=1e-9)
    frames = kernels.element_tension(np.stack([X, X]), np.stack([V, 0 * V]), p)
    assert frames.shape == (2, 3)
    np.testing.assert_allclose(frames[0], want, rtol=1e-9)
    assert not np.allclose(frames[1], want)  # the dashpot part depends on the velocities
