"""Model kernels: analytic Jacobian against finite differences, forces against the potential."""

import numpy as np
import pytest

from chaints.model import kernels
from chaints.schema.case import Case

NE = 8
LAWS = [
    dict(),  # gap, stiffening, n = 1
    dict(gap=0.0),
    dict(axial_law="linear"),
    dict(axial_law="linear", gap=0.0),
    dict(n=0.0),
    dict(n=0.5),
    dict(n=0.5, gap=0.0, axial_law="linear"),
    dict(c_air=0.3),
]


def random_chain(case: Case, seed: int = 0, speed: float = 0.5):
    """A wiggly chain whose elements span slack, taut and contact states."""
    rng = np.random.default_rng(seed)
    l0 = case.length / case.n_elements
    ang = np.cumsum(rng.normal(0.0, 0.6, case.n_elements))
    lengths = l0 + rng.uniform(-1.3, 0.3, case.n_elements) * max(case.gap, 1e-4)
    X = np.zeros((case.n_elements + 1, 2))
    X[1:, 0] = np.cumsum(lengths * np.cos(ang))
    X[1:, 1] = np.cumsum(lengths * np.sin(ang))
    V = rng.normal(0.0, speed, X.shape)
    return X, V


def assembled(case: Case, X, V):
    p = kernels.pack(case.model_params())
    nb = kernels.n_blocks(case.n_elements)
    Kx, Kv = np.zeros((nb, 2, 2)), np.zeros((nb, 2, 2))
    kernels.force_jacobian(X, V, p, Kx, Kv)
    r, c = kernels.block_pattern(case.n_elements)
    n = 2 * (case.n_elements + 1)
    Jx, Jv = np.zeros((n, n)), np.zeros((n, n))
    for b in range(nb):
        Jx[2 * r[b] : 2 * r[b] + 2, 2 * c[b] : 2 * c[b] + 2] += Kx[b]
        Jv[2 * r[b] : 2 * r[b] + 2, 2 * c[b] : 2 * c[b] + 2] += Kv[b]
    return Jx, Jv


def forces(case: Case, X, V):
    p = kernels.pack(case.model_params())
    m = kernels.lumped_masses(case.mass, case.n_elements)
    f = np.zeros_like(X)
    kernels.total_forces(X, V, p, m, f)
    return f.ravel()


def central_difference(fun, Z, h):
    J = np.zeros((Z.size, Z.size))
    for k in range(Z.size):
        dz = np.zeros(Z.size)
        dz[k] = h
        J[:, k] = (fun(Z + dz.reshape(Z.shape)) - fun(Z - dz.reshape(Z.shape))) / (2 * h)
    return J


@pytest.mark.parametrize(
    "law", LAWS, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items()) or "default"
)
@pytest.mark.parametrize("seed", [0, 1])
def test_jacobian_matches_finite_differences(law, seed):
    case = Case(n_elements=NE, **law)
    # small rates keep the regularised dashpot (eps = 1e-3) in its steep part for n < 1
    X, V = random_chain(case, seed, speed=2e-3 if law.get("n", 1.0) < 1 else 0.5)
    Jx, Jv = assembled(case, X, V)
    l0 = case.length / NE
    FDx = central_difference(lambda Z: forces(case, Z, V), X, 1e-7 * l0)
    FDv = central_difference(lambda Z: forces(case, X, Z), V, 1e-9)
    assert np.abs(Jx - FDx).max() <= 1e-6 * np.abs(FDx).max()
    assert np.abs(Jv - FDv).max() <= 1e-6 * np.abs(FDv).max()


def test_jacobian_blocks_vanish_outside_the_band():
    r, c = kernels.block_pattern(50)
    assert np.abs(r - c).max() == 2  # bending couples i-1 with i+1


@pytest.mark.parametrize(
    "law", [dict(), dict(gap=0.0), dict(axial_law="linear"), dict(axial_law="linear", gap=0.0)]
)
def test_conservative_forces_are_minus_gradient_of_potential(law):
    case = Case(n_elements=NE, k_d=0.0, c_d=0.0, **law)
    X, _ = random_chain(case, 3)
    V = np.zeros_like(X)
    p = kernels.pack(case.model_params())
    m = kernels.lumped_masses(case.mass, NE)

    def potential(Z):
        e = kernels.energies(Z.reshape(X.shape), V, p, m)
        return e["gravity"] + e["axial"] + e["bending"]

    h = 1e-7 * case.length / NE
    grad = np.array(
        [
            (potential(X.ravel() + h * ek) - potential(X.ravel() - h * ek)) / (2 * h)
            for ek in np.eye(X.size)
        ]
    )
    f = forces(case, X, V)
    assert np.abs(f + grad).max() <= 1e-5 * np.abs(f).max()


def test_axial_energy_matches_closed_form_far_from_the_gap():
    """Deep in tension the smooth indicator is 1: U = K (S(l) - S(l_mid) H0) + const."""
    case = Case(n_elements=NE, axial_law="linear")
    p = kernels.pack(case.model_params())
    l0, gap = case.length / NE, case.gap
    l1, l2 = l0 + 3 * gap, l0 + 4 * gap
    dU = kernels.axial_energy(np.array([l2]), p) - kernels.axial_energy(np.array([l1]), p)
    exact = case.k_c * 0.5 * ((l2 - l0) ** 2 - (l1 - l0) ** 2)
    assert dU[0] == pytest.approx(exact, rel=1e-9)


def test_power_law_dashpot_limits():
    """n = 1 is viscous exactly; n = 0 tends to Coulomb: |N_d| -> k_d for |rate| >> eps."""
    for n, rate, expected in [
        (1.0, 0.37, 0.37),
        (0.0, 0.37, 1.0),
        (0.0, -2.0, -1.0),
        (0.5, 0.25, 0.5),
    ]:
        # regularisation error of S_n: about eps^2 / (2 z^2) = 4e-6 at z = 0.37
        case = Case(n_elements=100, n=n, c_d=0.0)
        p = kernels.pack(case.model_params())
        # one element in the middle of its slack range, where N_c is ~1e-6 of k_d
        X = np.array([[0.0, 0.0], [case.length / 100 - 0.5 * case.gap, 0.0]])
        V = np.array([[0.0, 0.0], [rate, 0.0]])
        f = np.zeros_like(X)
        kernels.internal_forces(X, V, p, f)
        assert f[0, 0] / case.k_d == pytest.approx(expected, rel=1e-5)


def test_dissipation_power_is_positive_and_matches_forces():
    case = Case(n_elements=NE, n=0.5, c_air=0.2)
    X, V = random_chain(case, 5)
    p = kernels.pack(case.model_params())
    P = kernels.dissipation_power(X, V, p)
    # dissipative force = total(x, v) - total(x, 0); its power is -f_d . v
    fd = forces(case, X, V) - forces(case, X, np.zeros_like(V))
    assert P > 0
    assert P == pytest.approx(-(fd * V.ravel()).sum(), rel=1e-9)
