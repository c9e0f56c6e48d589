"""The initial U: static equilibrium with O and P pinned (docs/model.md, "Initial state").

Newton from a poor guess fails (slack elements have no axial stiffness), so:
guess two vertical strands joined by a half circle of diameter d_o (or the
catenary for wide openings), solve the gap-free chain, then the full model
from that solution, each with PETSc SNES (line-search Newton) on the analytic
tangent stiffness, and pseudo-transient continuation (TSPSEUDO) where Newton
stalls, finished by Newton from TSPSEUDO's result. Where that fails, a
continuation in the axial stiffness and the play (:func:`_continuation`), and
last the play closed in the compressed elements of the gap-free shape
(:func:`closed_play`).
"""

from __future__ import annotations

import math

import numpy as np
from petsc4py import PETSc
from scipy.optimize import brentq

from ..model import kernels
from ..schema.case import Case
from .reasons import SNES_REASONS, TS_REASONS, code_of

# The `type: ignore[arg-type]` below are gaps in petsc4py's stubs (3.26): they type array
# arguments as Sequence, which a numpy array is not, and enum arguments as the class of the
# named ints instead of int.

RESIDUAL_TOL = 1e-8  # N, max-norm
#: the residual's rounding floor is about K eps_mach ``|x|`` (an element length rounded to one
#: ulp of the node positions, times the stiffest wall K): 1.7e-8 N measured at k_c = 1e8 N/m,
#: L = 1.512 m; this many times K eps_mach L is accepted where it exceeds RESIDUAL_TOL
ROUNDING = 8.0
#: but never more than this fraction of a bead's weight m g: beyond it (k_c = 1e30: 1e15 N)
#: the chain is too stiff for double precision and the case fails, saying so
MAX_IMBALANCE = 1e-3
#: axial stiffness (N/m, per element) of the continuation's first chain (solve_equilibrium)
SOFT_STIFFNESS = 1e5
#: fractions of the play the continuation solves on the way to the full play
GAP_STEPS = (0.01, 0.1, 0.3)
#: Newton steps, and relative misfit at P, of :func:`closed_play`'s rotations (2 reach it)
CLOSURE_ITERATIONS = 10
CLOSURE_TOL = 1e-15


class EquilibriumError(RuntimeError):
    """The static solve did not reach its tolerance (:func:`residual_tolerance`)."""


def residual_tolerance(case: Case) -> float:
    """The rest shape's target residual (N, max norm): RESIDUAL_TOL, or the rounding floor.

    The floor ROUNDING eps_mach K L (K the stiffer wall, per element as the kernels
    use it) exceeds 1e-8 N above k_c of about 4e6 N/m; a chain whose floor is more
    than MAX_IMBALANCE of a bead's weight is refused with an EquilibriumError.
    """
    params = case.model_params()
    stiff = max(params["k_c"], params["k_contact"])
    floor = ROUNDING * np.finfo(float).eps * stiff * case.length
    weight = case.mass / case.n_elements * case.g
    if floor > MAX_IMBALANCE * weight:
        raise EquilibriumError(
            f"static equilibrium not attempted: the axial stiffness {stiff:.3g} N/m per "
            f"element puts the residual's rounding floor at {floor:.3g} N, more than "
            f"{MAX_IMBALANCE:g} of a bead's weight ({weight:.3g} N) in double precision; "
            'lower k_c (k_contact) (docs/model.md, "Parameter box")'
        )
    return max(RESIDUAL_TOL, floor)


def initial_guess(case: Case) -> np.ndarray:
    """Nodes (NE+1, 2) at arc-length spacing l0 on the U (d_o <= L/2) or the catenary."""
    L, d, ne = case.length, case.opening, case.n_elements
    s = np.linspace(0.0, L, ne + 1)
    if d <= 0.5 * L:
        r = 0.5 * d
        h = 0.5 * (L - math.pi * r)
        X = np.empty((ne + 1, 2))
        down, arc = s <= h, (s > h) & (s < h + math.pi * r)
        up = s >= h + math.pi * r
        X[down] = np.column_stack([np.zeros(down.sum()), -s[down]])
        phi = math.pi + (s[arc] - h) / r
        X[arc] = np.column_stack([r + r * np.cos(phi), -h + r * np.sin(phi)])
        X[up] = np.column_stack([np.full(up.sum(), d), -h + (s[up] - h - math.pi * r)])
        return X
    # catenary y = a cosh((x - d/2)/a) - a cosh(d/(2a)) of length L
    a = brentq(lambda a: 2 * a * math.sinh(d / (2 * a)) - L, d * 1e-3, 1e6 * L)
    c = 0.5 * d
    x = c + a * np.arcsinh(s / a + math.sinh(-c / a))
    y = a * np.cosh((x - c) / a) - a * math.cosh(c / a)
    return np.column_stack([x, y])


def closed_play(X: np.ndarray, p_free: np.ndarray, gap: float) -> np.ndarray:
    """The gap-free rest shape ``X`` with the play closed where an element is in compression.

    Each element in compression under ``p_free`` (the gap-free parameters) is shortened
    by ``gap``, onto the contact wall; the others keep their length. The chain is closed
    onto P again by the least-squares rotations of its elements, so that no element
    leaves its wall: spread over the lengths, the misfit (4e-4 m at NE = 152: 2.6e-6 m
    an element) would push the tensioned elements at the bottom past the taut wall's
    foot (0.064 delta inside the play, 2e-6 m) into the play.
    """
    d = np.diff(X, axis=0)
    tension = kernels.element_tension(X, np.zeros_like(X), p_free)
    lengths = np.linalg.norm(d, axis=1) - np.where(tension < 0.0, gap, 0.0)
    angles = np.arctan2(d[:, 1], d[:, 0])
    span = X[-1] - X[0]
    for _ in range(CLOSURE_ITERATIONS):
        t = np.column_stack([np.cos(angles), np.sin(angles)])
        miss = (lengths[:, None] * t).sum(axis=0) - span
        if np.abs(miss).max() <= CLOSURE_TOL * lengths.sum():
            break
        # d(end)/d(angle_e) = l_e perp(t_e): the minimum-norm rotations that close the chain
        A = (lengths[:, None] * np.column_stack([-t[:, 1], t[:, 0]])).T
        angles -= A.T @ np.linalg.solve(A @ A.T, miss)
    t = np.column_stack([np.cos(angles), np.sin(angles)])
    Y = X[0] + np.vstack([np.zeros(2), np.cumsum(lengths[:, None] * t, axis=0)])
    Y[0], Y[-1] = X[0], X[-1]
    return Y


class _Statics:
    """Residual -f(x, 0) and tangent -df/dx on the positions of nodes 1..NE-1."""

    def __init__(self, case: Case, p: np.ndarray, X: np.ndarray, tol: float) -> None:
        self.ne = ne = case.n_elements
        self.tol = tol
        self.p = p
        self.m = kernels.lumped_masses(case.mass, ne)
        self.X = X.copy()
        self.V = np.zeros_like(X)
        self.f = np.zeros_like(X)
        nb = kernels.n_blocks(ne)
        self.Kx = np.zeros((nb, 2, 2))
        self.Kv = np.zeros((nb, 2, 2))
        br, bc = kernels.block_pattern(ne)
        free_r = (br >= 1) & (br <= ne - 1)
        free_c = (bc >= 1) & (bc <= ne - 1)
        rr = np.where(free_r & free_c, 2 * (br - 1), -1)[:, None] + np.array([0, 0, 1, 1])
        cc = np.where(free_r & free_c, 2 * (bc - 1), -1)[:, None] + np.array([0, 1, 0, 1])
        keep = (free_r & free_c)[:, None]
        self.rows = np.where(keep, rr, -1).ravel().astype(PETSc.IntType)
        self.cols = np.where(keep, cc, -1).ravel().astype(PETSc.IntType)

    def set_free(self, u: np.ndarray) -> None:
        self.X[1:-1] = u.reshape(-1, 2)

    def residual(self, snes: PETSc.SNES | None, U: PETSc.Vec, R: PETSc.Vec) -> None:
        self.set_free(U.getArray(readonly=True))
        kernels.total_forces(self.X, self.V, self.p, self.m, self.f)
        R.setArray(-self.f[1:-1].ravel())  # type: ignore[arg-type]

    def jacobian(self, snes: PETSc.SNES | None, U: PETSc.Vec, J: PETSc.Mat, P: PETSc.Mat) -> None:
        self.set_free(U.getArray(readonly=True))
        kernels.force_jacobian(self.X, self.V, self.p, self.Kx, self.Kv)
        P.setValuesCOO(-self.Kx.ravel(), addv=PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]
        if J != P:
            J.assemble()

    def max_residual(self) -> float:
        kernels.total_forces(self.X, self.V, self.p, self.m, self.f)
        return float(np.abs(self.f[1:-1]).max())


def _matrix(st: _Statics) -> PETSc.Mat:
    J = PETSc.Mat().create(comm=PETSc.COMM_SELF)
    J.setSizes(2 * (st.ne - 1))
    J.setType(PETSc.Mat.Type.SEQAIJ)
    J.setPreallocationCOO(st.rows, st.cols)  # type: ignore[arg-type]
    return J


def newton_solver() -> PETSc.SNES:
    """The rest shape's Newton (prefix ``eq_``): line search, direct LU; no callbacks yet."""
    snes = PETSc.SNES().create(comm=PETSc.COMM_SELF)
    snes.setOptionsPrefix("eq_")
    snes.setType("newtonls")
    snes.getKSP().setType("preonly")
    snes.getKSP().getPC().setType("lu")
    return snes


def pseudo_solver() -> PETSc.TS:
    """The rest shape's TSPSEUDO (prefix ``eq_``), direct LU; no callbacks yet."""
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setOptionsPrefix("eq_")
    ts.setType(PETSc.TS.Type.PSEUDO)
    ts.getSNES().getKSP().setType("preonly")
    ts.getSNES().getKSP().getPC().setType("lu")
    return ts


def _newton(st: _Statics, X: np.ndarray) -> tuple[int, int]:
    """Line-search Newton on the analytic tangent; returns (SNES reason, iterations)."""
    n = 2 * (st.ne - 1)
    J = _matrix(st)
    snes = newton_solver()
    snes.setFunction(st.residual, PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF))
    snes.setJacobian(st.jacobian, J, J)
    snes.setTolerances(rtol=0.0, atol=0.1 * st.tol, stol=0.0, max_it=100)
    snes.setFromOptions()
    U = PETSc.Vec().createWithArray(X[1:-1].ravel().copy(), comm=PETSc.COMM_SELF)
    snes.solve(None, U)
    st.set_free(U.getArray(readonly=True))
    return code_of(snes), snes.getIterationNumber()


def _pseudo(st: _Statics, X: np.ndarray) -> tuple[int, int]:
    """Pseudo-transient continuation (TSPSEUDO) on u' = f(u): robust where Newton stalls."""
    n = 2 * (st.ne - 1)
    J = _matrix(st)
    ts = pseudo_solver()

    def ifunction(ts_: PETSc.TS, t: float, U: PETSc.Vec, Udot: PETSc.Vec, F: PETSc.Vec) -> None:
        st.residual(None, U, F)
        F.axpy(1.0, Udot)

    def ijacobian(
        ts_: PETSc.TS,
        t: float,
        U: PETSc.Vec,
        Udot: PETSc.Vec,
        shift: float,
        A: PETSc.Mat,
        P: PETSc.Mat,
    ) -> None:
        st.jacobian(None, U, A, P)
        P.shift(shift)

    def monitor(ts_: PETSc.TS, step: int, t: float, U: PETSc.Vec) -> None:
        st.set_free(U.getArray(readonly=True))
        if st.max_residual() <= 0.1 * st.tol:
            ts_.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)  # type: ignore[arg-type]

    ts.setIFunction(ifunction, PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF))
    ts.setIJacobian(ijacobian, J, J)
    ts.setMonitor(monitor)
    ts.setTimeStep(1e-6)
    ts.setMaxTime(1e30)
    ts.setMaxSteps(5000)
    # a failed step ends the solve with a reason (not PETSc error 91, "not converged")
    ts.setMaxSNESFailures(-1)
    ts.setErrorIfStepFails(False)
    ts.setFromOptions()
    U = PETSc.Vec().createWithArray(X[1:-1].ravel().copy(), comm=PETSc.COMM_SELF)
    ts.solve(U)
    st.set_free(U.getArray(readonly=True))
    return code_of(ts), ts.getStepNumber()


def _solve(case: Case, p: np.ndarray, X: np.ndarray, tol: float) -> tuple[np.ndarray, dict]:
    """Newton from ``X``; where it fails, TSPSEUDO, then Newton again from where TSPSEUDO
    stopped: TSPSEUDO ends on its own relative criterion, at times just above
    the tolerance (1.02e-8 N at NE = 8, d_o = 0.087 m), from where Newton converges."""
    tried = []
    start = X
    for name, method, names in (
        ("newtonls", _newton, SNES_REASONS),
        ("pseudo", _pseudo, TS_REASONS),
        ("pseudo+newtonls", _newton, SNES_REASONS),
    ):
        st = _Statics(case, p, start, tol)
        code, its = method(st, start)
        reason = names.get(code, str(code))
        res = st.max_residual()
        info = {"method": name, "iterations": its, "residual": res, "reason": reason}
        finite = bool(np.all(np.isfinite(st.X)))
        if res <= tol and finite:
            return st.X.copy(), info
        tried.append(f"{name}: reason {reason}, max residual {res:.3g} N after {its} iterations")
        if name == "pseudo":
            if not finite:
                break
            start = st.X.copy()
    raise EquilibriumError("static equilibrium not found: " + "; ".join(tried))


def solve_equilibrium(case: Case) -> tuple[np.ndarray, dict]:
    """Rest shape (NE+1, 2) with O at (0, 0) and P at (d_o, 0); residual <= 1e-8 N
    (or the rounding floor of a stiff chain: :func:`residual_tolerance`).

    Where the stages from the guess fail, a continuation takes over
    (:func:`_continuation`, last its closed-play start); cases the stages solve
    are not touched by it.
    """
    params = case.model_params()
    tol = residual_tolerance(case)
    X = initial_guess(case)
    try:
        stages: dict = {}
        if params["gap"] > 0.0:
            X, stages["gap_free"] = _solve(case, kernels.pack({**params, "gap": 0.0}), X, tol)
        X, stages["full"] = _solve(case, kernels.pack(params), X, tol)
        return X, stages
    except EquilibriumError as err:
        direct = err
    try:
        return _continuation(case, params, initial_guess(case), tol)
    except EquilibriumError as err:
        raise EquilibriumError(f"{direct}; by continuation: {err}") from None


def _continuation(case: Case, params: dict, X: np.ndarray, tol: float) -> tuple[np.ndarray, dict]:
    """The rest shape by stiffness and play continuation, each stage from the last.

    1. ``soft``: walls at :data:`SOFT_STIFFNESS` (if stiffer), no play. On a coarse
       chain with a narrow opening the guess's elements across the fold are chords
       far shorter than l0 (0.09 l0 at NE = 9, d_o = 0.015 m), and a stiff wall
       (k_c 2.7e7 N/m) pushes them apart with forces Newton cannot follow.
    2. ``gap_free``: the real walls, no play.
    3. ``gap*F``: the play ramped by :data:`GAP_STEPS`, then ``full``. A soft chain
       (k_c 2.7e4 N/m) whose stretch is a tenth of a small play (7e-5 m) sits near
       the double well's barrier, and the full play at once sends Newton and
       TSPSEUDO to the other well (NE = 37, c_c 0.072).
    4. Where the ramp fails, ``full`` from the gap-free shape with the play closed
       in its compressed elements (:func:`closed_play`; method ``closed+...``). Stiff
       bending compresses the bottom of the U (11 mN at c_c 0.037, NE = 152), more
       than the taut wall's smoothed foot holds inside the play (0.014 K delta at
       c1 = 10: 4 mN at k_c 8.6e3 N/m, delta 3.3e-5 m). Such an element must cross the play to
       the contact wall, through lengths where dN/dl is -0.1 K: Newton, from either
       side, stops at the foot (residual 2e-3 N); TSPSEUDO crosses but its growing
       steps, undamped Newton steps across walls delta / c1 wide, then throw the
       chain about (residual 1e3 N). Closed at the start, it is 3 Newton steps.
    """
    stages = {}
    if max(params["k_c"], params["k_contact"]) > SOFT_STIFFNESS:
        soft = {**params, "gap": 0.0, "k_c": SOFT_STIFFNESS, "k_contact": SOFT_STIFFNESS}
        X, stages["soft"] = _solve(case, kernels.pack(soft), X, tol)
    free = kernels.pack({**params, "gap": 0.0})
    X, stages["gap_free"] = _solve(case, free, X, tol)
    if params["gap"] == 0.0:
        stages["full"] = stages.pop("gap_free")
        return X, stages
    ramp = dict(stages)
    try:
        Y = X
        for f in GAP_STEPS:
            gap = {**params, "gap": f * params["gap"]}
            Y, ramp[f"gap*{f:g}"] = _solve(case, kernels.pack(gap), Y, tol)
        Y, ramp["full"] = _solve(case, kernels.pack(params), Y, tol)
        return Y, ramp
    except EquilibriumError as err:
        ramped = err
    start = closed_play(X, free, params["gap"])
    try:
        X, info = _solve(case, kernels.pack(params), start, tol)
    except EquilibriumError as err:
        raise EquilibriumError(f"{ramped}; from the closed play: {err}") from None
    stages["full"] = {**info, "method": "closed+" + info["method"]}
    return X, stages
