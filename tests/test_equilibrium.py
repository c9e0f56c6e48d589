"""The initial U: static residual and the reference shape of docs/model.md ("Initial state")."""

import numpy as np
import pytest

from chaints import model
from chaints.case import Case
from chaints.equilibrium import RESIDUAL_TOL, EquilibriumError, initial_guess, solve_equilibrium

pytestmark = pytest.mark.petsc


def residual(case, X):
    f = np.zeros_like(X)
    model.total_forces(
        X,
        np.zeros_like(X),
        model.pack(case.model_params()),
        model.lumped_masses(case.mass, case.n_elements),
        f,
    )
    return np.abs(f[1:-1]).max()


def test_reference_shape_for_t2():
    """docs/model.md: d_o = 0.045 m, NE = 100 -> lowest node near -0.736 m, x in [-0.018, 0.063]."""
    case = Case()
    X, info = solve_equilibrium(case)
    assert residual(case, X) <= RESIDUAL_TOL
    assert X[:, 1].min() == pytest.approx(-0.736, abs=2e-3)
    assert X[:, 0].min() == pytest.approx(-0.018, abs=1.5e-3)
    assert X[:, 0].max() == pytest.approx(0.063, abs=1.5e-3)
    np.testing.assert_array_equal(X[0], [0.0, 0.0])
    np.testing.assert_allclose(X[-1], [case.opening, 0.0], atol=0)
    assert info["full"]["residual"] <= RESIDUAL_TOL


@pytest.mark.parametrize(
    "kw",
    [
        dict(opening=0.128),
        dict(opening=1.0),
        dict(n_elements=40, gap=0.0),
        dict(c_c=1e-6, gap=0.0, opening=0.02),
        dict(axial_law="linear"),
    ],
)
def test_residual_below_tolerance(kw):
    case = Case(**kw)
    X, _ = solve_equilibrium(case)
    assert residual(case, X) <= RESIDUAL_TOL
    # statics: the support forces carry the weight
    f = np.zeros_like(X)
    model.internal_forces(X, np.zeros_like(X), model.pack(case.model_params()), f)
    assert -(f[0, 1] + f[-1, 1]) == pytest.approx(
        case.mass * case.g * (1 - 1 / case.n_elements), rel=1e-6
    )


def test_guess_is_on_the_chain_length():
    for d in (0.045, 0.5, 1.2):
        X = initial_guess(Case(opening=d))
        arc = np.linalg.norm(np.diff(X, axis=0), axis=1).sum()
        assert arc <= 1.512 + 1e-12 and arc > 0.99 * 1.512
        np.testing.assert_allclose(X[-1], [d, 0.0], atol=1e-9)


def test_clear_error_when_it_cannot_converge():
    # the equilibrium solvers get one step each: no way to reach 1e-8 N
    from petsc4py import PETSc

    opts = PETSc.Options()
    opts["eq_snes_max_it"] = 1
    opts["eq_ts_max_steps"] = 1
    try:
        with pytest.raises(
            EquilibriumError, match="static equilibrium not found: newtonls.*pseudo"
        ):
            solve_equilibrium(Case(n_elements=30))
    finally:
        opts.delValue("eq_snes_max_it")
        opts.delValue("eq_ts_max_steps")


#: openings at which TSPSEUDO stopped on its relative criterion just above RESIDUAL_TOL
#: (1.02e-8 to 1.4e-8 N, in the gap-free stage) and the case was lost, before Newton
#: finished from there
PSEUDO_STOPPED_SHORT = [
    0.0872936468234117,
    0.09049123589693109,
    0.10736368184092046,
    0.11739869934967484,
    0.128024012006003,
    0.13510755377688843,
    0.1492746373186593,
    0.16049024512256127,
    0.19236618309154577,
    0.20653326663331664,
]


def test_coarse_chain_rest_shape_over_the_openings_that_were_lost():
    """NE = 8 at openings 0.08-0.22 m (every mm, and the ten that failed)."""
    methods = set()
    for d in [*PSEUDO_STOPPED_SHORT, *np.linspace(0.08, 0.22, 141)]:
        case = Case(n_elements=8, opening=float(d))
        X, info = solve_equilibrium(case)
        assert residual(case, X) <= RESIDUAL_TOL, d
        methods.update(stage["method"] for stage in info.values())
    assert "pseudo+newtonls" in methods  # the finishing Newton is what saves them
