"""The TS problem on the physics of docs/model.md: continuum limit, energy, integrators, events.

Reference values are derived independently: the Calkin & March continuum
solution by quadrature here, the T2 fall time by an independent numpy/scipy
implementation of the model (``tests/reference/peers.py``, LSODA).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from chaints.schema.case import Case
from chaints.solver.equilibrium import solve_equilibrium
from chaints.solver.run import run_case
from chaints.store import casefile

from reference import peers

pytestmark = pytest.mark.petsc

L, G = 1.512, 9.81
# The energy-conserving limit (docs/model.md, "Physics checks"): no dissipation, no gap,
# tiny c_c, narrow opening, NE = 100.
# Undamped axial vibrations: A-stable BDF2 at rtol 1e-4 damps them unresolved (2 s, same
# kinematics); the default BDF5 is not A-stable and has to resolve them (186k steps, 27 s).
CONSERVATIVE = dict(
    k_d=0.0,
    c_d=0.0,
    gap=0.0,
    c_c=1e-6,
    opening=0.02,
    t_end=0.6,
    stop_after_fall=0.0,
    rtol=1e-4,
    atol=1e-6,
    petsc={"ts_bdf_order": 2},
)


def continuum_time(x: float) -> float:
    """Calkin & March: v^2 = g x (2L - x) / (L - x); time to fall x (x = s^2 removes 1/sqrt)."""
    return quad(
        lambda s: 2 * s / math.sqrt(G * s * s * (2 * L - s * s) / (L - s * s)), 0, math.sqrt(x)
    )[0]


def time_to_fall(path, frac):
    a = casefile.read_arrays(path, ["t", "tip/position"])
    t, y = a["t"], a["tip/position"][:, 1]
    k = int(np.argmax(-y >= frac * L))
    return float(np.interp(frac * L, -y[k - 1 : k + 1], t[k - 1 : k + 1]))


@pytest.fixture(scope="module")
def conservative(tmp_path_factory):
    path = tmp_path_factory.mktemp("cons") / "cons.h5"
    res = run_case(Case(**CONSERVATIVE), path)
    assert res.status == "ok", res.reason
    return res, path


@pytest.mark.slow
@pytest.mark.parametrize("frac", [0.5, 0.8])
def test_energy_conserving_limit_matches_calkin_march(conservative, frac):
    _, path = conservative
    t_sim = time_to_fall(path, frac)
    assert t_sim == pytest.approx(continuum_time(frac * L), rel=0.03)


@pytest.mark.slow
def test_without_dissipation_energy_is_conserved(conservative):
    res, path = conservative
    e = casefile.read_arrays(
        path,
        ["energy/kinetic", "energy/gravity", "energy/axial", "energy/bending", "energy/dissipated"],
    )
    assert np.all(e["energy/dissipated"] == 0.0)
    # what BDF2 damps numerically at rtol 1e-4 (measured 2.2e-3 of the released energy)
    assert res.metrics["energy_error"] < 5e-3
    assert res.metrics["fall_ratio"] < 0.87  # faster than free fall, near 0.847


@pytest.mark.slow
def test_without_dissipation_energy_error_follows_the_tolerance():
    """At rtol 1e-6 the BDF resolves the axial vibrations: the ledger closes to 1e-6."""
    res = run_case(
        Case(n_elements=20, k_d=0.0, c_d=0.0, gap=0.0, opening=0.02, t_end=0.1, rtol=1e-6)
    )
    assert res.status == "ok", res.reason
    assert res.metrics["energy_error"] < 1e-6  # measured 2.4e-7


@pytest.fixture(scope="module")
def t2_small(tmp_path_factory):
    """T2 with 40 elements: the paper's dissipative model, a few seconds."""
    path = tmp_path_factory.mktemp("t2") / "t2.h5"
    res = run_case(Case(n_elements=40, t_end=0.6), path)
    assert res.status == "ok", res.reason
    return res, path


def test_with_dissipation_loss_equals_dissipated_work(t2_small):
    res, path = t2_small
    m = res.metrics
    assert 0.2 < m["dissipated_fraction"] < 0.9
    assert m["energy_error"] < 5e-4  # measured 1.7e-4 here, 3e-8 on T2 (NE = 100)
    e = casefile.read_arrays(path, ["energy/dissipated"])["energy/dissipated"]
    assert np.all(np.diff(e) >= -1e-12)


@pytest.mark.slow
def test_dissipation_slows_the_fall_toward_free_fall(t2_small, conservative):
    """Paper: T2 falls in about 0.5 s, t_fall / t_ff about 0.9; the lossless chain is faster."""
    m = t2_small[0].metrics
    assert 0.85 < m["fall_ratio"] < 0.95
    assert m["fall_ratio"] > conservative[0].metrics["fall_ratio"]
    assert m["lead_over_free_fall"] > 0.05  # the tip gets ahead of a dropped ball
    assert m["tension_ratio"] > 5  # the whip pulls hard on O
    assert m["t_whip_start"] < m["t_fall"] < m["t_whip_end"]
    assert 0.003 < m["whip_duration"] < 0.01  # 5.6 ms on T2 (NE = 100)


def test_case_file_layout(t2_small):
    res, path = t2_small
    s = casefile.read_summary(path)
    a = casefile.read_arrays(path)
    F = a["t"].size
    assert a["nodes/position"].shape == (F, 41, 2)
    for name in ("tip/position", "tip/velocity", "tip/acceleration", "support/force"):
        assert a[name].shape == (F, 2)
    assert a["elements/tension"].shape == (F, 40) and a["wave/front"].shape == (F,)
    assert np.isnan(a["wave/front"][a["t"] < s["metrics"]["t_whip_start"]]).all()
    # t_end = 0.6 s ends before the rebound's apex: NaN, and the file says why
    assert math.isnan(s["metrics"]["t_rebound_apex"]) and math.isnan(s["metrics"]["rebound_height"])
    assert s["notes"] == [
        "the rebound apex was not reached by t = 0.6 s: t_rebound_apex, rebound_height NaN"
    ]
    np.testing.assert_allclose(np.diff(a["t"]), 1 / 2000, rtol=1e-9)
    np.testing.assert_array_equal(a["tip/position"], a["nodes/position"][:, -1])
    assert s["params"]["n_elements"] == 40 and s["params"]["k_contact"] == 9.21e5
    assert s["solver"]["steps"] > 100 and s["solver"]["converged_reason"] == "CONVERGED_TIME"
    assert s["metrics"]["t_fall"] == res.metrics["t_fall"]
    # acceleration from the model forces integrates to the velocity (10 ms to 300 ms; it carries
    # bead-scale vibrations of a few m/s^2, so compare integrals, not pointwise differences)
    t = a["t"]
    sel = (t >= 0.01) & (t <= 0.3)
    dv = a["tip/velocity"][sel, 1][-1] - a["tip/velocity"][sel, 1][0]
    integral = np.trapezoid(a["tip/acceleration"][sel, 1], t[sel])
    assert integral == pytest.approx(dv, rel=0.05)  # measured 2.7 %: vibrations aliased at 2 kHz


def test_stop_after_fall_ends_the_run(t2_small):
    res = run_case(Case(n_elements=40, t_end=0.6, stop_after_fall=0.01))
    assert res.status == "ok", res.reason
    assert res.metrics["t_fall"] == pytest.approx(t2_small[0].metrics["t_fall"], rel=1e-6)
    assert res.solver["t_reached"] == pytest.approx(res.metrics["t_fall"] + 0.01, abs=1e-9)


def test_max_steps_is_a_recorded_failure(tmp_path):
    res = run_case(Case(n_elements=20, max_steps=50), tmp_path / "f.h5")
    assert res.status == "failed" and "max_steps 50 reached" in res.reason
    assert casefile.read_summary(tmp_path / "f.h5")["status"] == "failed"


def test_diverged_step_reports_petsc_reason():
    from petsc4py import PETSc

    opts = PETSc.Options()
    opts["ts_max_step_rejections"] = 0  # the first rejected step ends the run
    opts["ts_time_step"] = 1e-2  # far too long a first step after the release
    try:
        res = run_case(Case(n_elements=20, t_end=0.3))
    finally:
        opts.delValue("ts_max_step_rejections")
        opts.delValue("ts_time_step")
    assert res.status == "failed"
    assert res.reason.startswith("TS DIVERGED_STEP_REJECTED at t = 0 s"), res.reason


@pytest.mark.slow
def test_t2_fall_time_agrees_with_an_independent_implementation():
    """T2 (NE = 100): BDF and ARKIMEX at rtol 1e-6 locate the fall time of an independent
    numpy model integrated by LSODA (tests/reference/peers.py; only the rest shape is shared).
    Measured (chaints 0.1.0, PETSc 3.26.1): BDF 1.3e-7 relative from LSODA, ARKIMEX 1.6e-6."""
    case = Case(opening=0.045, t_end=0.51, stop_after_fall=0.0, rtol=1e-6)
    peer = peers.run_odeint(case, solve_equilibrium(case)[0], case.t_end)
    bdf = run_case(case)
    ark = run_case(case.replace(ts_type="arkimex"))
    assert bdf.status == ark.status == "ok"
    assert bdf.solver["ts_type"] == "bdf" and ark.solver["ts_type"] == "arkimex"
    assert bdf.metrics["t_fall"] == pytest.approx(peer.t_fall, rel=1e-6)
    assert ark.metrics["t_fall"] == pytest.approx(peer.t_fall, rel=1e-4)
    assert 0.85 < bdf.metrics["fall_ratio"] < 0.95  # the paper: about 0.5 s, ratio about 0.9


def _tip_error_to_fall(run, ref) -> float:
    """Largest tip distance between two runs' frames up to ``ref``'s t_fall (m)."""
    k = min(len(run.tip["t"]), len(ref.tip["t"]))
    upto = ref.tip["t"][:k] <= ref.metrics["t_fall"]
    return float(np.hypot(*(run.tip["position"][:k][upto] - ref.tip["position"][:k][upto]).T).max())


@pytest.mark.slow
@pytest.mark.parametrize("opening", [0.045, 0.087, 0.128], ids=["T2", "T4", "T5"])
def test_tight_runs_complete_for_every_law(opening):
    """rtol 1e-10 completes at n = 0, 0.5 and 1 through the whip (NE = 30; NE = 100 in
    benchmarks/n_cost.py), and the shipped tolerances' frames agree with it to the fall.
    Before the floors under the velocities' atol and the step (chaints.solver.problem), T2 at
    n = 0 ended DIVERGED_STEP_REJECTED (NaN) at t = 0.4888 s, in the whip. Measured at
    NE = 30: shipped vs tight tip 3.3e-7-1.0e-6 m (n = 0), 8.5e-8-1.1e-7 m (n = 0.5),
    4.0e-8-4.6e-8 m (n = 1); t_fall equal to 1e-7."""
    for n, tip_tol in ((0.0, 3e-6), (0.5, 3e-7), (1.0, 1e-7)):
        shipped = Case(n_elements=30, opening=opening, n=n, t_end=0.7)
        tight = run_case(shipped.replace(rtol=1e-10, atol=1e-12))
        assert tight.status == "ok", (n, tight.reason)
        run = run_case(shipped)
        assert _tip_error_to_fall(run, tight) < tip_tol, n
        assert run.metrics["t_fall"] == pytest.approx(tight.metrics["t_fall"], rel=1e-6)


@pytest.mark.slow
def test_tight_coulomb_run_through_the_lock_completes():
    """The case that ended DIVERGED_STEP_REJECTED (last SNES DIVERGED_FUNCTION_NANORINF) at
    t = 0.478795 s at -ts_rtol 1e-9 -ts_atol 1e-11: its tip element bounces off the lock
    1.9e-9 rad short of pi, and the velocities were asked for more than rounding allows."""
    from petsc4py import PETSc

    opts = PETSc.Options()
    opts["ts_rtol"], opts["ts_atol"] = 1e-9, 1e-11
    try:
        res = run_case(Case(n_elements=60, opening=0.07, n=0.0, t_end=0.7))
    finally:
        opts.delValue("ts_rtol")
        opts.delValue("ts_atol")
    assert res.status == "ok", res.reason
    assert res.solver["t_reached"] == pytest.approx(0.7)


def test_a_bend_folding_through_pi_is_a_recorded_failure(tmp_path):
    """A lock far too weak for its whip (c_c 1.4e-5, c_d 5.9e-6, NE = 6: below the box) lets
    the tip's bend pass through pi; with the 1e-12 s step floor the TS would go on with a
    folded chain and end "ok". The step guard ends it as failed, frames kept."""
    case = Case(
        n_elements=6,
        opening=0.0537591192028,
        n=0.608074388868,
        eps=0.0023375250053,
        gap=0.00027136735724,
        c_c=1.44910866711e-05,
        c_d=5.9315834364e-06,
        k_d=73845.7227156,
        k_c=1457213.24245,
        t_end=0.8,
        fps=500,
    )
    res = run_case(case, tmp_path / "fold.h5")
    assert res.status == "failed"
    assert res.reason.startswith("the bend at node 4 passed through pi at t = 0.4278"), res.reason
    assert "raise c_c or c_d" in res.reason
    assert len(res.tip["t"]) == 214  # the frames up to the fold, 500 fps
    # a lock that holds (the paper's c_c and c_d) runs the same chain through its whip
    assert run_case(case.replace(c_c=0.789e-3, c_d=0.79e-4)).status == "ok"


def test_velocities_get_their_own_absolute_tolerance():
    """atol on the positions, max(atol, 1e-8 m/s) on the velocities unless atol_velocity says
    otherwise; -ts_atol sets the positions' atol. At the defaults the atol is one number."""
    from petsc4py import PETSc

    from chaints.solver import problem

    def tolerances(case):
        before = problem.push_options(case)
        try:
            rtol, atol = problem.create_ts(case, problem.ChainProblem(case)).getTolerances()
        finally:
            problem.restore_options(before)
        return rtol, atol if isinstance(atol, float) else atol.getArray().reshape(-1, 4)

    assert tolerances(Case(n_elements=5)) == (1e-6, 1e-8)
    rtol, atol = tolerances(Case(n_elements=5, rtol=1e-10, atol=1e-12))
    assert rtol == 1e-10 and atol.shape == (5, 4)
    assert np.all(atol[:, :2] == 1e-12) and np.all(atol[:, 2:] == 1e-8)
    _, atol = tolerances(Case(n_elements=5, atol=1e-12, atol_velocity=1e-10))
    assert np.all(atol[:, 2:] == 1e-10)
    opts = PETSc.Options()
    opts["ts_atol"] = 1e-11
    try:
        _, atol = tolerances(Case(n_elements=5))
    finally:
        opts.delValue("ts_atol")
    assert np.all(atol[:, :2] == 1e-11) and np.all(atol[:, 2:] == 1e-8)


def test_case_petsc_mapping_reaches_the_ts():
    res = run_case(
        Case(
            n_elements=20,
            t_end=0.3,
            stop_after_fall=0.0,
            petsc={"ts_bdf_order": 3, "ts_adapt_type": "basic"},
        )
    )
    assert res.status == "ok", res.reason
    from petsc4py import PETSc

    assert not PETSc.Options().hasName("ts_bdf_order")  # removed after the run
    assert (
        res.solver["steps"]
        != run_case(Case(n_elements=20, t_end=0.3, stop_after_fall=0.0)).solver["steps"]
    )


@pytest.mark.slow
def test_fall_ratio_converges_in_ne_with_reference_scaling():
    """With the per-element parameters rescaled from NE = 100 (continuum chain fixed), the fall
    ratio converges: measured 0.89913, 0.89638, 0.89573 for NE = 50, 100, 200 (about 4x per
    doubling); without the scaling each NE is another chain (0.906, 0.896, 0.888)."""
    base = dict(t_end=0.6, stop_after_fall=0.0)
    f = {
        ne: run_case(Case(n_elements=ne, reference_elements=100, **base)).metrics["fall_ratio"]
        for ne in (50, 100, 200)
    }
    assert abs(f[200] - f[100]) < 0.4 * abs(f[100] - f[50])
    assert abs(f[200] - f[100]) < 1e-3
    # at NE = 100 the scaling is the identity: the same run as without it
    assert f[100] == run_case(Case(n_elements=100, **base)).metrics["fall_ratio"]


def test_reference_scaling_keeps_the_continuum_chain():
    base = Case(n_elements=100).model_params()
    assert Case(n_elements=100, reference_elements=100).model_params() == base
    fine = Case(n_elements=400, reference_elements=100).model_params()
    assert fine["k_c"] == 4 * base["k_c"] and fine["k_contact"] == 4 * base["k_contact"]
    assert fine["c_c"] == 4 * base["c_c"]
    assert fine["gap"] == base["gap"] / 4 and fine["v_ref"] == base["v_ref"] / 4
    assert fine["omega_ref"] == 0.25 and base["omega_ref"] == 1.0
    assert fine["k_d"] == base["k_d"] and fine["c_d"] == base["c_d"]
    # the given values stay the case's own: it can be rebuilt from resolved()
    c = Case(n_elements=400, reference_elements=100)
    again = Case(**c.resolved())
    assert again.resolved() == c.resolved() and again.model_params() == c.model_params()


def test_max_wall_keeps_its_reason_and_the_frames(tmp_path):
    """A run over max_wall stops cleanly: a recorded failure with the frames so far."""
    res = run_case(Case(n_elements=40, n=0.0, t_end=0.6, max_wall=0.3), tmp_path / "w.h5")
    assert res.status == "failed"
    assert res.reason.startswith("max_wall 0.3 s exceeded at t = "), res.reason
    t_stop = float(res.reason.split("t = ")[1].split()[0])
    assert 0 < t_stop < 0.6 and res.solver["t_reached"] == pytest.approx(t_stop, rel=1e-5)
    t = casefile.read_arrays(tmp_path / "w.h5", ["t"])["t"]
    # every frame up to where the wall clock stopped it, however far the machine's load let
    # it get, and none past it
    frames = Case(n_elements=40, n=0.0, t_end=0.6).frame_times()
    assert 1 <= t.size < frames.size and np.array_equal(t, frames[: t.size])
    assert t[-1] <= res.solver["t_reached"] < frames[t.size]
    assert casefile.read_summary(tmp_path / "w.h5")["reason"] == res.reason


class EllipticTip:
    """A 'chain' whose tip runs the ellipse x = a cos(w t), y = -b sin(w t), as the
    :class:`~chaints.solver.events.PhaseEvents` see it: u = (x, y, vx, vy), a = -w^2 x."""

    a, b, w = 0.5, 0.3, 2 * math.pi

    def nodes(self, u):
        X = np.array([[0.0, 0.0], [u[0], u[1]]])
        V = np.array([[0.0, 0.0], [u[2], u[3]]])
        return X, V

    def tip_acceleration(self, X, V):
        return tuple(-(self.w**2) * X[-1])


def test_phase_events_under_a_real_ts_on_an_elliptic_tip_track():
    """Lowest point at w t = pi/2, 45-degree turns at tan(w t) = b/a before it and
    -b/a after it, apex at 3 pi/2 with a rise of 2 b: all located to 1e-7 s."""
    from petsc4py import PETSc

    from chaints.solver.events import PhaseEvents
    from chaints.solver.recorder import Recorder

    tip = EllipticTip()
    w = tip.w

    def rhs(ts, t, U, F):
        u = U.getArray(readonly=True)
        F.setArray([u[2], u[3], -(w**2) * u[0], -(w**2) * u[1]])

    rec = Recorder(100.0, lambda u: (0.0,) * 5, lambda u: 0.0, scratch=None)
    ev = PhaseEvents(tip, rec, length=1.0, stop_after_fall=None, t_end=1.0)
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setType(PETSc.TS.Type.RK)
    ts.setRKType("5dp")
    ts.setRHSFunction(rhs, PETSc.Vec().createSeq(4, comm=PETSc.COMM_SELF))
    ts.setTolerances(rtol=1e-10, atol=1e-12)
    ts.setTimeStep(1e-4)
    ts.setMaxTime(1.0)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setEventHandler(list(ev.directions), list(ev.terminate), ev.indicator, ev.postevent)
    ts.setEventTolerances(vtol=list(ev.tolerances))
    U = PETSc.Vec().createWithArray(np.array([tip.a, 0.0, 0.0, -tip.b * w]))
    ts.solve(U)
    turn = math.atan(tip.b / tip.a)
    assert ev.t_fall == pytest.approx(0.25, abs=1e-7)
    assert ev.phases["t_whip_start"] == pytest.approx(turn / w, abs=1e-7)
    assert ev.phases["t_whip_end"] == pytest.approx((math.pi - turn) / w, abs=1e-7)
    assert ev.phases["t_rebound_apex"] == pytest.approx(0.75, abs=1e-7)
    assert ev.phases["y_tip_apex"] - ev.state_at_fall[0][-1, 1] == pytest.approx(2 * tip.b)


@pytest.fixture(scope="module")
def t2_phases(tmp_path_factory):
    """Paper test T2 (NE = 100) to t_end = 1.0 s at 2000 fps and to 0.9 s at 500 fps."""
    base = Case(opening=0.045)
    out = {}
    for t_end, fps in ((1.0, 2000.0), (0.9, 500.0)):
        res = run_case(base.replace(t_end=t_end, fps=fps))
        assert res.status == "ok", res.reason
        out[t_end] = res.metrics
    return out


@pytest.mark.slow
def test_t2_phase_times_do_not_depend_on_t_end_once_reached(t2_phases):
    long, short = t2_phases[1.0], t2_phases[0.9]
    assert long["t_rebound_apex"] < 0.9
    for k in ("t_fall", "t_whip_start", "t_whip_end", "t_rebound_apex", "rebound_height"):
        assert short[k] == pytest.approx(long[k], rel=1e-9, abs=1e-12), k


@pytest.mark.slow
def test_t2_phases_and_phenomena(t2_phases):
    """The measured values of docs/model.md, "Measured metrics of T2, T4 and T5"."""
    m = t2_phases[1.0]
    assert m["t_vmax"] < m["t_whip_start"] < m["t_fall"] < m["t_whip_end"]
    assert m["whip_duration"] == pytest.approx(5.56e-3, rel=0.02)
    assert m["t_rebound_apex"] == pytest.approx(0.823, rel=0.01)
    assert m["rebound_height"] == pytest.approx(0.755, rel=0.01)
    # the fall's whip: a buckle of about 26 mm grows on the falling strand, onset ~60 ms
    assert m["buckling_amplitude"] == pytest.approx(0.0263, rel=0.05)
    assert 0.03 < m["t_buckling"] < 0.1
    assert 0.0 < m["buckling_position"] < 0.76 and m["buckling_wavelength"] > 0.1
    # eq. 24 holds in the model: front speed and sqrt(N / mu) at the front agree
    assert m["wave_speed"] == pytest.approx(m["wave_speed_tension"], rel=0.05)
    assert 8.0 < m["wave_speed"] < 16.0
