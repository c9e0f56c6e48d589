"""The chain ODE (paper eqs. 2, 6, 7) as a PETSc TS problem.

Unknowns are interleaved node by node, ``[x, y, vx, vy]`` for nodes 1..NE,
so the Jacobian is banded (half-bandwidth 11). The implicit form

    F(t, u, udot) = [xdot - v ; M vdot - f(x, v)] = 0

has the Jacobian ``shift * diag(I, M) - [[0, I], [df/dx, df/dv]]``, assembled
through PETSc's COO interface from the model's 2x2 blocks: the pattern is
fixed once (exact preallocation) and each evaluation hands one value array.

Events (TSEvent) locate t_fall (the tip's vy turns positive) and the tip's
speed maxima (v . a turns negative); frames at ``fps`` are interpolated from
the TS (TSInterpolate), and the dissipated work is integrated over each step
by Gauss quadrature of the interpolant, so that the energy ledger closes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np
from petsc4py import PETSc

from . import model
from .case import Case

_GAUSS3 = (np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)]), np.array([5.0, 8.0, 5.0]) / 9.0)


class WallTimeExceeded(RuntimeError):
    """Raised from the TS monitor when the run is over ``max_wall``."""


def _reason_names(enum: type) -> dict[int, str]:
    return {v: k for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, int)}


TS_REASONS = _reason_names(PETSc.TS.ConvergedReason)
SNES_REASONS = _reason_names(PETSc.SNES.ConvergedReason)


@dataclass
class Trajectory:
    """What one TS run produced: frames, tracked extrema, events and solver statistics."""

    time: np.ndarray
    position: np.ndarray          # (F, NE+1, 2)
    velocity: np.ndarray          # (F, NE+1, 2)
    tip_acceleration: np.ndarray  # (F, 2), from the model forces
    support_force: np.ndarray     # (F, 2)
    dissipated: np.ndarray        # (F,), work done by the dashpots and drag
    t_fall: float
    dissipated_at_fall: float
    state_at_fall: tuple[np.ndarray, np.ndarray] | None   # (X, V) at t_fall
    extrema: dict[str, tuple[float, float]]   # name -> (value, time), over steps and frames
    solver: dict[str, float | int | str]
    status: str
    reason: str


@dataclass
class _Tracker:
    """Running maxima over every accepted step and frame."""

    best: dict[str, tuple[float, float]] = field(default_factory=dict)

    def offer(self, name: str, value: float, t: float) -> None:
        old = self.best.get(name)
        if old is None or value > old[0]:
            self.best[name] = (float(value), float(t))


class ChainProblem:
    """IFunction/IJacobian of the free chain (node 0 pinned at O, nodes 1..NE free)."""

    def __init__(self, case: Case) -> None:
        self.case = case
        self.ne = ne = case.n_elements
        self.p = model.pack(case.model_params())
        self.m = model.lumped_masses(case.mass, ne)
        self.X = np.zeros((ne + 1, 2))
        self.V = np.zeros((ne + 1, 2))
        self.f = np.zeros((ne + 1, 2))
        nb = model.n_blocks(ne)
        # COO values: [-df/dx blocks | -df/dv blocks | diag(shift) | -I | shift*m]
        self._coo = np.zeros(8 * nb + 6 * ne)
        self._Kx = self._coo[: 4 * nb].reshape(nb, 2, 2)
        self._Kv = self._coo[4 * nb: 8 * nb].reshape(nb, 2, 2)
        self._f3 = np.zeros((3, 2))
        self.coo_rows, self.coo_cols = self._coo_pattern()
        self.n_function = 0
        self.n_jacobian = 0

    @property
    def size(self) -> int:
        return 4 * self.ne

    def _coo_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of :attr:`_coo`'s entries; -1 (ignored by PETSc) for pinned node 0."""
        ne = self.ne
        br, bc = model.block_pattern(ne)
        keep = ((br > 0) & (bc > 0))[:, None]
        r = np.array([0, 0, 1, 1])
        c = np.array([0, 1, 0, 1])
        rows = np.where(keep, 4 * (br[:, None] - 1) + 2 + r, -1).ravel()   # v-rows of the row node
        cx = np.where(keep, 4 * (bc[:, None] - 1) + c, -1).ravel()         # x-columns
        cv = np.where(keep, 4 * (bc[:, None] - 1) + 2 + c, -1).ravel()     # v-columns
        xi = (4 * np.arange(ne)[:, None] + np.array([0, 1])).ravel()
        vi = xi + 2
        all_rows = np.concatenate([rows, rows, xi, xi, vi])
        all_cols = np.concatenate([cx, cv, xi, vi, vi])
        return all_rows.astype(PETSc.IntType), all_cols.astype(PETSc.IntType)

    def create_matrix(self) -> PETSc.Mat:
        J = PETSc.Mat().create(comm=PETSc.COMM_SELF)
        J.setSizes(self.size)
        J.setType(PETSc.Mat.Type.SEQAIJ)
        J.setPreallocationCOO(self.coo_rows, self.coo_cols)
        return J

    # -- state <-> nodes
    def pack_state(self, X: np.ndarray, V: np.ndarray) -> np.ndarray:
        y = np.empty((self.ne, 4))
        y[:, :2] = X[1:]
        y[:, 2:] = V[1:]
        return y.ravel()

    # -- TS callbacks
    def ifunction(self, ts, t, U, Udot, F) -> None:
        self.n_function += 1
        _residual(U.getArray(readonly=True), Udot.getArray(readonly=True), self.p, self.m,
                  self.X, self.V, self.f, F.getArray())

    def ijacobian(self, ts, t, U, Udot, shift, J, P) -> None:
        self.n_jacobian += 1
        _jacobian_values(U.getArray(readonly=True), shift, self.p, self.m, self.X, self.V,
                         self._Kx, self._Kv, self._coo)
        P.setValuesCOO(self._coo, addv=PETSc.InsertMode.INSERT_VALUES)
        if J != P:
            J.assemble()

    # -- observables of a state
    def tip_acceleration(self, X: np.ndarray, V: np.ndarray) -> tuple[float, float]:
        return model.tip_acceleration(X, V, self.p, self.m, self._f3)


@numba.njit(cache=True, error_model="numpy")
def _unpack(u, X, V):
    for i in range(X.shape[0] - 1):
        X[i + 1, 0], X[i + 1, 1] = u[4 * i], u[4 * i + 1]
        V[i + 1, 0], V[i + 1, 1] = u[4 * i + 2], u[4 * i + 3]


@numba.njit(cache=True, error_model="numpy")
def _residual(u, udot, p, m, X, V, f, F):
    """F = [xdot - v ; m vdot - f(x, v)] (eqs. 6-7), node-interleaved."""
    _unpack(u, X, V)
    model.total_forces(X, V, p, m, f)
    for i in range(X.shape[0] - 1):
        for c in range(2):
            F[4 * i + c] = udot[4 * i + c] - V[i + 1, c]
            F[4 * i + 2 + c] = m[i + 1] * udot[4 * i + 2 + c] - f[i + 1, c]


@numba.njit(cache=True, error_model="numpy")
def _jacobian_values(u, shift, p, m, X, V, Kx, Kv, coo):
    """COO values of dF/du + shift dF/dudot in :meth:`ChainProblem._coo_pattern` order."""
    _unpack(u, X, V)
    model.force_jacobian(X, V, p, Kx, Kv)
    nk = 8 * Kx.shape[0]
    ne = X.shape[0] - 1
    for k in range(nk):
        coo[k] = -coo[k]
    for k in range(2 * ne):
        coo[nk + k] = shift                                   # dxdot/dx
        coo[nk + 2 * ne + k] = -1.0                           # -dv/dv in the x rows
        coo[nk + 4 * ne + k] = shift * m[1 + k // 2]          # m dvdot/dv


@numba.njit(cache=True, error_model="numpy")
def _observe(u, p, m, X, V, f3):
    """|a_tip|, |v_tip|, |F_O|, |F_Ox|, |F_Oy|, y_tip of the state ``u``."""
    _unpack(u, X, V)
    ax, ay = model.tip_acceleration(X, V, p, m, f3)
    fx, fy = model.support_force_frame(X, V, p, f3)
    n = X.shape[0] - 1
    return (np.sqrt(ax * ax + ay * ay), np.sqrt(V[n, 0] ** 2 + V[n, 1] ** 2),
            np.sqrt(fx * fx + fy * fy), abs(fx), abs(fy), X[n, 1])


@numba.njit(cache=True, error_model="numpy")
def _power(u, p, X, V):
    """Dissipated power of the state ``u``."""
    _unpack(u, X, V)
    return model.dissipation_power(X, V, p)


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel a run uses, on a 3-element chain.

    A sweep calls it on rank 0 first and on the other ranks after a barrier,
    so that ranks never write and map the same cache files at once.
    """
    case = Case(n_elements=3, opening=0.5 * Case().length)
    prob = ChainProblem(case)
    u = np.zeros(prob.size)
    u[0::4] = np.arange(1, 4) * 0.1
    F = np.zeros(prob.size)
    _residual(u, u, prob.p, prob.m, prob.X, prob.V, prob.f, F)
    _jacobian_values(u, 1.0, prob.p, prob.m, prob.X, prob.V, prob._Kx, prob._Kv, prob._coo)
    _observe(u, prob.p, prob.m, prob.X, prob.V, prob._f3)
    _power(u, prob.p, prob.X, prob.V)
    model.energies(prob.X, prob.V, prob.p, prob.m)
    model.support_force(prob.X, prob.V, prob.p)


# Defaults under the case's ``petsc:`` mapping and the command line, chosen by
# measurement on T2 (benchmarks/README.md):
SOLVER_DEFAULTS = {
    # Natural ordering has no fill on the node-interleaved band (nd: 1.39, rcm:
    # 1.43), so a direct LU is exact and cheapest; GMRES/ILU(0) was overhead.
    "ksp_type": "preonly",
    "pc_type": "lu",
    "pc_factor_mat_ordering_type": "natural",
    # Events resolved below 1 ns left BDF with step ratios of 1e-3 and a
    # blown-up next step (T2, at the speed peak); 1 ns is far below a frame.
    "ts_event_dt_min": 1e-9,
}
BDF_DEFAULTS = {
    # Order 5 with safety 0.3: about 1200 steps on T2, T4, T5 instead of BDF2's
    # 2761, and frames within 2e-8 m of a tight run instead of 4e-5 m at the same
    # rtol (safety 0.4 saved 20 % of the steps but erred up to 1.8e-7 m after the
    # speed-peak event; 0.35 up to 2.6e-7 m).
    "ts_bdf_order": 5,
    "ts_adapt_safety": 0.3,
    # A 1 us first step after an event keeps BDF5's history consistent there.
    "ts_event_post_event_step": 1e-6,
}


def push_options(case: Case) -> dict[str, str]:
    """Put the case's ``petsc:`` mapping and our defaults under the command line's options.

    Returns the database as it was, for :func:`restore_options` after the
    run (PETSc may add names of its own, e.g. for deprecated aliases). Call it
    before the TS exists: TSSetEventHandler reads the -ts_event_* options.
    """
    opts = PETSc.Options()
    before = opts.getAll()
    ts_type = opts.getString("ts_type", str(case.petsc.get("ts_type", case.ts_type)))
    defaults = dict(SOLVER_DEFAULTS)
    if ts_type == "bdf":
        defaults.update(BDF_DEFAULTS)
    for key, value in {**defaults, **case.petsc}.items():
        name = key.lstrip("-")
        if not opts.hasName(name):
            opts.setValue(name, "true" if value is True else "false" if value is False else str(value))
    return before


def configure(case: Case, ts: PETSc.TS) -> None:
    """Case keys first, then the options database (case file's ``petsc:``, command line) wins."""
    ts.setType(case.ts_type)
    # Full Newton steps ("none", formerly "basic"): the stage predictors are good, and
    # backtracking made ARKIMEX on T2 take 3257 rejections and 43 s instead of 169 and
    # 4.6 s (BDF unchanged).
    ts.getSNES().getLineSearch().setType(PETSc.SNESLineSearch.Type.NONE)
    ts.setTolerances(rtol=case.rtol, atol=case.atol)
    ts.setMaxSteps(case.max_steps)
    ts.setFromOptions()


def restore_options(before: dict[str, str]) -> None:
    """Drop every option added since ``before``: one case's options never reach the next."""
    opts = PETSc.Options()
    for name in set(opts.getAll()) - set(before):
        opts.delValue(name)


def integrate(case: Case, X0: np.ndarray) -> Trajectory:
    """Release the tip from the rest state ``X0`` (NE+1, 2) and integrate to ``t_end``."""
    before = push_options(case)
    try:
        return _integrate(case, X0)
    finally:
        restore_options(before)


def _integrate(case: Case, X0: np.ndarray) -> Trajectory:
    wall0 = time.perf_counter()
    prob = ChainProblem(case)
    ne = prob.ne
    L = case.length
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    ts.setEquationType(PETSc.TS.EquationType.IMPLICIT)
    F = PETSc.Vec().createSeq(prob.size, comm=PETSc.COMM_SELF)
    J = prob.create_matrix()
    ts.setIFunction(prob.ifunction, F)
    ts.setIJacobian(prob.ijacobian, J, J)
    ts.setTime(0.0)
    ts.setMaxTime(case.t_end)
    ts.setTimeStep(1e-6)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    ts.setMaxSNESFailures(-1)
    ts.setErrorIfStepFails(False)

    frame_dt = 1.0 / case.fps
    frames_t: list[float] = []
    frames_u: list[np.ndarray] = []
    frames_w: list[float] = []
    tracker = _Tracker()
    state = {"W": 0.0, "t_fall": math.nan, "W_at_fall": math.nan, "next_frame": 0, "at_fall": None, "t_done": 0.0}
    work = PETSc.Vec().createSeq(prob.size, comm=PETSc.COMM_SELF)
    Xs = np.zeros((ne + 1, 2))
    Vs = np.zeros((ne + 1, 2))
    armed_depth = -0.01 * L

    def nodes_of(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _unpack(u, Xs, Vs)
        return Xs, Vs

    def observe(t: float, u: np.ndarray) -> None:
        a, v, fo, fx, fy, y = _observe(u, prob.p, prob.m, Xs, Vs, prob._f3)
        offer = tracker.offer
        offer("a_tip", a, t)
        fell = not math.isnan(state["t_fall"])
        if not fell:
            offer("v_tip", v, t)
        offer("tension", fo, t)
        offer("fx", fx, t)
        offer("fy", fy, t)
        if fell and t >= state["t_fall"]:
            offer("y_after_fall", y, t)

    def work_between(ts_, a: float, b: float) -> float:
        """Dissipated work over [a, b] in one step: 3-point Gauss on the TS interpolant."""
        xg, wg = _GAUSS3
        h = b - a
        w = 0.0
        for xk, wk in zip(xg, wg):
            ts_.interpolate(a + 0.5 * h * (1.0 + xk), work)
            w += 0.5 * h * wk * _power(work.getArray(readonly=True), prob.p, Xs, Vs)
        return w

    def monitor(ts_, step, t, U) -> None:
        u = U.getArray(readonly=True)
        if step == 0:
            frames_t.append(0.0)
            frames_u.append(u.copy())
            frames_w.append(0.0)
            state["next_frame"] = 1
            observe(t, u)
            return
        if t <= state["t_done"]:
            return   # TSEvent calls the monitor again for the step that ended on an event
        state["t_done"] = t
        t0 = ts_.getPrevTime()
        W0 = state["W"]
        while state["next_frame"] * frame_dt <= t * (1 + 1e-12):
            tf = state["next_frame"] * frame_dt
            if tf >= t:
                uf = u
            else:
                ts_.interpolate(tf, work)
                uf = work.getArray(readonly=True).copy()
            frames_t.append(tf)
            frames_u.append(uf.copy())
            frames_w.append(W0 + work_between(ts_, t0, tf))
            observe(tf, uf)
            state["next_frame"] += 1
        state["W"] = W0 + work_between(ts_, t0, t)
        if state.pop("fall_pending", False):   # postevent runs before the monitor of its step
            state["W_at_fall"] = state["W"]
        observe(t, u)
        if case.max_wall is not None and time.perf_counter() - wall0 > case.max_wall:
            raise WallTimeExceeded(f"max_wall {case.max_wall} s exceeded at t = {t:.6g} s")

    def indicator(ts_, t, U, fvalue) -> None:
        """0: tip vy (t_fall, upward crossing); 1: v . a of the tip (speed maxima, downward).

        Both are held at a constant sign until the tip has fallen 1 % of L, so
        the rest state at t = 0 is not taken for a crossing, and the speed
        event is switched off after t_fall.
        """
        X, V = nodes_of(U.getArray(readonly=True))
        armed = X[-1, 1] < armed_depth
        fvalue[0] = V[-1, 1] if armed else -1.0
        if armed and math.isnan(state["t_fall"]):
            ax, ay = prob.tip_acceleration(X, V)
            fvalue[1] = V[-1, 0] * ax + V[-1, 1] * ay
        else:
            fvalue[1] = 1.0

    def postevent(ts_, events, t, U, forward) -> None:
        X, V = nodes_of(U.getArray(readonly=True))
        for ev in events:
            if ev == 0 and math.isnan(state["t_fall"]):
                state["t_fall"] = float(t)
                state["at_fall"] = (X.copy(), V.copy())
                tracker.offer("v_tip", float(np.hypot(*V[-1])), t)
                state["fall_pending"] = True
                tracker.offer("y_after_fall", float(X[-1, 1]), t)
                if case.stop_after_fall is not None:
                    ts_.setMaxTime(min(case.t_end, t + case.stop_after_fall))
            elif ev == 1:
                tracker.offer("v_tip", float(np.hypot(*V[-1])), t)

    ts.setMonitor(monitor)
    ts.setEventHandler([1, -1], [False, False], indicator, postevent)
    ts.setEventTolerances(vtol=[1e-7, 1e-3])
    configure(case, ts)

    X0 = np.asarray(X0, dtype=float)
    U = PETSc.Vec().createWithArray(prob.pack_state(X0, np.zeros_like(X0)), comm=PETSc.COMM_SELF)
    status, reason = "ok", ""
    try:
        ts.solve(U)
    except WallTimeExceeded as err:
        status, reason = "failed", str(err)
    ts_reason = ts.getConvergedReason()
    t_reached = ts.getTime()
    if status == "ok":
        if ts_reason < 0:
            status = "failed"
            reason = f"TS {TS_REASONS.get(ts_reason, ts_reason)} at t = {t_reached:.6g} s"
            snes_reason = ts.getSNES().getConvergedReason()
            if snes_reason < 0:
                reason += f" (last SNES {SNES_REASONS.get(snes_reason, snes_reason)})"
        elif ts_reason == PETSc.TS.ConvergedReason.CONVERGED_ITS and t_reached < ts.getMaxTime():
            status, reason = "failed", f"max_steps {ts.getMaxSteps()} reached at t = {t_reached:.6g} s"

    solver = {
        "ts_type": ts.getType(),
        "steps": ts.getStepNumber(),
        "rejected_steps": ts.getStepRejections(),
        "snes_failures": ts.getSNESFailures(),
        "snes_iterations": ts.getSNESIterations(),
        "ksp_iterations": ts.getKSPIterations(),
        "function_evals": prob.n_function,
        "jacobian_evals": prob.n_jacobian,
        "converged_reason": TS_REASONS.get(ts_reason, str(ts_reason)),
        "t_reached": t_reached,
        "wall_time": time.perf_counter() - wall0,
    }
    U_frames = np.array(frames_u).reshape(-1, ne, 4)
    Xf = np.zeros((len(frames_t), ne + 1, 2))
    Vf = np.zeros_like(Xf)
    Xf[:, 1:] = U_frames[:, :, :2]
    Vf[:, 1:] = U_frames[:, :, 2:]
    acc = np.array([prob.tip_acceleration(Xf[k], Vf[k]) for k in range(len(frames_t))])
    return Trajectory(
        time=np.array(frames_t), position=Xf, velocity=Vf, tip_acceleration=acc,
        support_force=model.support_force(Xf, Vf, prob.p), dissipated=np.array(frames_w),
        t_fall=state["t_fall"],
        dissipated_at_fall=state["W_at_fall"], state_at_fall=state["at_fall"],
        extrema=dict(tracker.best), solver=solver, status=status, reason=reason)
