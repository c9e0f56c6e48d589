"""The initial U: static residual and the reference shape of docs/model.md ("Initial state")."""

import numpy as np
import pytest

from chaints.model import kernels
from chaints.schema.case import Case
from chaints.solver.equilibrium import (
    MAX_IMBALANCE,
    RESIDUAL_TOL,
    EquilibriumError,
    initial_guess,
    residual_tolerance,
    solve_equilibrium,
)

pytestmark = pytest.mark.petsc


def residual(case, X):
    f = np.zeros_like(X)
    kernels.total_forces(
        X,
        np.zeros_like(X),
        kernels.pack(case.model_params()),
        kernels.lumped_masses(case.mass, case.n_elements),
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
    kernels.internal_forces(X, np.zeros_like(X), kernels.pack(case.model_params()), f)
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


@pytest.mark.slow
def test_coarse_chain_rest_shape_over_the_openings_that_were_lost():
    """NE = 8 at openings 0.08-0.22 m (every mm, and the ten that failed)."""
    methods = set()
    for d in [*PSEUDO_STOPPED_SHORT, *np.linspace(0.08, 0.22, 141)]:
        case = Case(n_elements=8, opening=float(d))
        X, info = solve_equilibrium(case)
        assert residual(case, X) <= RESIDUAL_TOL, d
        methods.update(stage["method"] for stage in info.values())
    assert "pseudo+newtonls" in methods  # the finishing Newton is what saves them


def test_a_stiff_chain_is_solved_to_its_rounding_floor():
    """k_c 1e8 N/m: the residual cannot go below about K eps_mach |x| = 1.7e-8 N."""
    case = Case(k_c=1e8)
    tol = residual_tolerance(case)
    assert RESIDUAL_TOL < tol < MAX_IMBALANCE * case.mass / case.n_elements * case.g
    X, _ = solve_equilibrium(case)
    assert residual(case, X) <= tol
    assert residual_tolerance(Case()) == RESIDUAL_TOL  # the paper's chain: 1e-8 N


def test_a_chain_too_stiff_for_double_precision_fails_with_one_line():
    """k_c 1e30 ended with PETSc's bare "error code 91" from TSPSEUDO's failed step."""
    with pytest.raises(EquilibriumError) as err:
        solve_equilibrium(Case(k_c=1e30))
    message = str(err.value)
    assert "\n" not in message and "error code" not in message
    assert "axial stiffness 1e+30 N/m" in message and "lower k_c" in message


#: rest shapes the stages from the guess lose and the continuation finds (studies/robustness.yaml)
CONTINUED = [
    # a coarse chain, a narrow opening, stiff walls: the guess's chords across the fold
    dict(
        n_elements=9,
        opening=0.0154561527121,
        gap=0.00211536160882,
        c_c=0.0484919574039,
        c_d=0.00016037609872,
        k_d=5016338.01153,
        k_c=27490538.6313,
    ),
    dict(
        n_elements=8,
        opening=0.0880546754792,
        gap=0.000124741971288,
        c_c=0.0189686613508,
        c_d=0.00965163208016,
        k_d=13173156.904,
        k_c=31108464.4692,
    ),
    # a soft chain with a small play and stiff bending: the play ramped
    dict(
        n_elements=37,
        opening=0.0399916029894,
        gap=7.22119406815e-05,
        c_c=0.0720966945641,
        c_d=0.00398109141196,
        k_d=207290.937228,
        k_c=27484.5234314,
    ),
]


@pytest.mark.parametrize("values", CONTINUED, ids=["NE9", "NE8", "NE37"])
def test_continuation_finds_the_rest_shapes_the_stages_lose(values):
    case = Case(**values)
    X, info = solve_equilibrium(case)
    assert residual(case, X) <= RESIDUAL_TOL
    assert "gap*0.01" in info and info["full"]["residual"] <= RESIDUAL_TOL


#: stiff bending, soft walls, small play: the bottom of the U is in compression beyond what
#: the taut wall holds inside the play, and only the closed-play start finds the rest shape
CLOSED_PLAY = [
    # the case that failed (studies' sampling, rounded to 6 digits)
    dict(
        n_elements=152,
        opening=0.158646,
        n=0.146737,
        eps=0.0018678,
        gap=3.3385e-05,
        c_c=0.037007,
        c_d=1.16939e-06,
        k_d=5.60745e07,
        k_c=8594.55,
    ),
    dict(n_elements=400, opening=0.158646, gap=3.3385e-05, c_c=0.1, k_c=8594.55),
    dict(n_elements=400, opening=0.158646, gap=3.3385e-05, c_c=0.037007, k_c=1000.0),
    # a narrow opening
    dict(n_elements=378, opening=0.0102223, gap=3.58485e-05, c_c=0.0243843, k_c=4771.79),
]


@pytest.mark.parametrize("values", CLOSED_PLAY, ids=["NE152", "cc0.1", "kc1e3", "narrow"])
@pytest.mark.slow
def test_closed_play_finds_the_compressed_u(values):
    case = Case(**values)
    X, info = solve_equilibrium(case)
    assert residual(case, X) <= RESIDUAL_TOL
    assert info["full"]["method"].startswith("closed+")
    np.testing.assert_array_equal(X[0], [0.0, 0.0])
    np.testing.assert_allclose(X[-1], [case.opening, 0.0], rtol=0, atol=1e-15)
    assert X[1:-1, 1].max() < 0.0
    # no element through the contact wall (its smoothed foot: delta / c1), none stretched
    # past what the chain's whole weight would stretch it
    lengths = np.linalg.norm(np.diff(X, axis=0), axis=1)
    l0 = case.length / case.n_elements
    assert lengths.min() > l0 - case.gap * (1 + 2 / case.c1)
    assert lengths.max() < l0 + case.mass * case.g / case.k_c
