"""Measured-but-not-applied performance levers for chaints (benchmark session only).

``fused_callbacks()`` is a context manager that monkeypatches
``chaints.problem.ChainProblem.ifunction`` / ``ijacobian`` with versions whose
whole body (unpack the PETSc array, forces, residual; or Jacobian blocks,
sign flip, shift diagonal) is one numba call writing straight into PETSc's
arrays — no per-call numpy temporaries, no ``reshape``/slice objects. It is
the patch recommended to the lead (see benchmarks/README.md); nothing in
chaints/ is modified.
"""

from __future__ import annotations

import contextlib

import numba
import numpy as np
from petsc4py import PETSc

from chaints import model
from chaints.problem import ChainProblem


@numba.njit(cache=True)
def residual_kernel(u, ud, p, m, X, V, f, out):
    """F = [xdot - v ; m vdot - f(x, v)] for interleaved [x, y, vx, vy] of nodes 1..NE."""
    ne = X.shape[0] - 1
    for i in range(ne):
        X[i + 1, 0] = u[4 * i]
        X[i + 1, 1] = u[4 * i + 1]
        V[i + 1, 0] = u[4 * i + 2]
        V[i + 1, 1] = u[4 * i + 3]
    model.total_forces(X, V, p, m, f)
    for i in range(ne):
        k = 4 * i
        out[k] = ud[k] - V[i + 1, 0]
        out[k + 1] = ud[k + 1] - V[i + 1, 1]
        out[k + 2] = m[i + 1] * ud[k + 2] - f[i + 1, 0]
        out[k + 3] = m[i + 1] * ud[k + 3] - f[i + 1, 1]


@numba.njit(cache=True)
def jacobian_kernel(u, p, shift, mv, X, V, Kx, Kv, coo, nvals, diag_x, diag_v):
    """COO values of shift*diag(I, M) - [[0, I], [df/dx, df/dv]] in ChainProblem's order."""
    ne = X.shape[0] - 1
    for i in range(ne):
        X[i + 1, 0] = u[4 * i]
        X[i + 1, 1] = u[4 * i + 1]
        V[i + 1, 0] = u[4 * i + 2]
        V[i + 1, 1] = u[4 * i + 3]
    model.force_jacobian(X, V, p, Kx, Kv)
    for k in range(nvals):
        coo[k] = -coo[k]
    for k in range(diag_x.shape[0]):
        diag_x[k] = shift
        diag_v[k] = mv[k] * shift


def _ifunction(self, ts, t, U, Udot, F) -> None:
    self.n_function += 1
    residual_kernel(U.getArray(readonly=True), Udot.getArray(readonly=True), self.p, self.m,
                    self.X, self.V, self.f, F.getArray())


def _ijacobian(self, ts, t, U, Udot, shift, J, P) -> None:
    self.n_jacobian += 1
    if not hasattr(self, "_nvals"):
        self._nvals = 8 * model.n_blocks(self.ne)
    jacobian_kernel(U.getArray(readonly=True), self.p, float(shift), self._m_v, self.X, self.V,
                    self._Kx, self._Kv, self._coo, self._nvals, self._diag_x, self._diag_v)
    P.setValuesCOO(self._coo, addv=PETSc.InsertMode.INSERT_VALUES)
    if J != P:
        J.assemble()


@contextlib.contextmanager
def fused_callbacks():
    """Swap in the fused numba IFunction/IJacobian for the duration of the block."""
    old = ChainProblem.ifunction, ChainProblem.ijacobian
    ChainProblem.ifunction, ChainProblem.ijacobian = _ifunction, _ijacobian
    try:
        yield
    finally:
        ChainProblem.ifunction, ChainProblem.ijacobian = old


def check(case, X0) -> float:
    """Max |difference| of the fused and the shipped residual/Jacobian on a perturbed state."""
    from chaints.problem import ChainProblem as CP
    a, b = CP(case), CP(case)
    rng = np.random.default_rng(1)
    u = a.pack_state(X0, np.zeros_like(X0)) + 1e-5 * rng.standard_normal(a.size)
    ud = rng.standard_normal(a.size)
    U = PETSc.Vec().createWithArray(u.copy(), comm=PETSc.COMM_SELF)
    Ud = PETSc.Vec().createWithArray(ud.copy(), comm=PETSc.COMM_SELF)
    F1, F2 = U.duplicate(), U.duplicate()
    CP.ifunction(a, None, 0.0, U, Ud, F1)
    _ifunction(b, None, 0.0, U, Ud, F2)
    J1, J2 = a.create_matrix(), b.create_matrix()
    CP.ijacobian(a, None, 0.0, U, Ud, 7.0, J1, J1)
    _ijacobian(b, None, 0.0, U, Ud, 7.0, J2, J2)
    J1.axpy(-1.0, J2)
    return max(float(np.abs(F1.getArray() - F2.getArray()).max()), J1.norm(PETSc.NormType.INFINITY))


# --------------------------------------------------------------------------
# Lean observers: the per-step monitor's helpers at O(1) cost

@numba.njit(cache=True)
def tip_acceleration_kernel(X, V, p, m, f3):
    """Tip acceleration from the last three nodes only: exact, since only element NE-1 and
    the bend at node NE-1 act on the tip (MODEL.md), plus gravity and drag."""
    n = X.shape[0]
    model.internal_forces(X[n - 3:], V[n - 3:], p, f3)
    ax = f3[2, 0]
    ay = f3[2, 1] - m[n - 1] * p[model.P_G]
    cair = p[model.P_CAIR]
    if cair != 0.0:
        s = np.sqrt(V[n - 1, 0] ** 2 + V[n - 1, 1] ** 2)
        ax -= cair * s * V[n - 1, 0]
        ay -= cair * s * V[n - 1, 1]
    return ax / m[n - 1], ay / m[n - 1]


@numba.njit(cache=True)
def support_force_kernel(X, V, p, f3):
    model.internal_forces(X[:3], V[:3], p, f3)
    return f3[0, 0], f3[0, 1]


def _tip_acceleration(self, X, V):
    if not hasattr(self, "_f3"):
        self._f3 = np.zeros((3, 2))
    ax, ay = tip_acceleration_kernel(X, V, self.p, self.m, self._f3)
    return np.array([ax, ay])


_F3 = np.zeros((3, 2))
_orig_support_force = model.support_force


def _support_force(X, V, p):
    if X.ndim == 2:
        return np.array(support_force_kernel(X, V, p, _F3))
    return _orig_support_force(X, V, p)


@contextlib.contextmanager
def lean_observers():
    """Patch ``ChainProblem.tip_acceleration`` and ``model.support_force`` (one frame) with
    O(1) numba versions; the monitor in ``problem.integrate`` picks them up by name."""
    old = ChainProblem.tip_acceleration, model.support_force
    ChainProblem.tip_acceleration, model.support_force = _tip_acceleration, _support_force
    try:
        yield
    finally:
        ChainProblem.tip_acceleration, model.support_force = old


def check_observers(case, X0) -> float:
    """Max relative difference of the lean and the shipped tip acceleration / support force."""
    from chaints.problem import ChainProblem as CP
    a = CP(case)
    rng = np.random.default_rng(2)
    X = X0 + 1e-4 * rng.standard_normal(X0.shape)
    V = rng.standard_normal(X0.shape)
    t1 = CP.tip_acceleration(a, X, V)
    t2 = _tip_acceleration(a, X, V)
    s1 = _orig_support_force(X, V, a.p)
    s2 = _support_force(X, V, a.p)
    return max(float(np.abs(t1 - t2).max() / np.abs(t1).max()),
               float(np.abs(s1 - s2).max() / np.abs(s1).max()))


# --------------------------------------------------------------------------
# Lean monitor: problem.integrate with its per-step observers in numba.
# Built from the shipped source by the textual replacements below (which are
# the recommended patch, printed by ``lean_monitor_diff()``), exec'd in the
# namespace of chaints.problem; nothing on disk changes.

@numba.njit(cache=True)
def _unpack(u, X, V):
    ne = X.shape[0] - 1
    for i in range(ne):
        X[i + 1, 0] = u[4 * i]
        X[i + 1, 1] = u[4 * i + 1]
        V[i + 1, 0] = u[4 * i + 2]
        V[i + 1, 1] = u[4 * i + 3]


@numba.njit(cache=True)
def observe_kernel(u, p, m, X, V, f3):
    """(|a_tip|, |v_tip|, |F_O|, |F_Ox|, |F_Oy|, y_tip) of the state ``u``."""
    _unpack(u, X, V)
    ax, ay = tip_acceleration_kernel(X, V, p, m, f3)
    fx, fy = support_force_kernel(X, V, p, f3)
    n = X.shape[0] - 1
    return (np.sqrt(ax * ax + ay * ay), np.sqrt(V[n, 0] ** 2 + V[n, 1] ** 2),
            np.sqrt(fx * fx + fy * fy), abs(fx), abs(fy), X[n, 1])


@numba.njit(cache=True)
def power_kernel(u, p, X, V):
    """(dissipated power, |v_tip|) of the state ``u``."""
    _unpack(u, X, V)
    n = X.shape[0] - 1
    return model.dissipation_power(X, V, p), np.sqrt(V[n, 0] ** 2 + V[n, 1] ** 2)


_OBSERVE_OLD = '''        X, V = nodes_of(u)
        a = prob.tip_acceleration(X, V)
        tracker.offer("a_tip", float(np.hypot(*a)), t)
        if math.isnan(state["t_fall"]):
            tracker.offer("v_tip", float(np.hypot(*V[-1])), t)
        fo = model.support_force(X, V, prob.p)
        tracker.offer("tension", float(np.hypot(*fo)), t)
        tracker.offer("fx", abs(float(fo[0])), t)
        tracker.offer("fy", abs(float(fo[1])), t)
        if not math.isnan(state["t_fall"]) and t >= state["t_fall"]:
            tracker.offer("y_after_fall", float(X[-1, 1]), t)
'''
_OBSERVE_NEW = '''        a, v, fo, fx, fy, y = observe_kernel(u, prob.p, prob.m, Xs, Vs, f3)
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
'''
_WORK_OLD = '''        for xk, wk in zip(xg, wg):
            ts_.interpolate(a + 0.5 * h * (1.0 + xk), work)
            X, V = nodes_of(work.getArray(readonly=True))
            w += 0.5 * h * wk * model.dissipation_power(X, V, prob.p)
            if math.isnan(state["t_fall"]):   # peak speed of the fall, before the whip ends it
                tracker.offer("v_tip", float(np.hypot(*V[-1])), a + 0.5 * h * (1.0 + xk))
'''
_WORK_NEW = '''        falling = math.isnan(state["t_fall"])
        for xk, wk in zip(xg, wg):
            tk = a + 0.5 * h * (1.0 + xk)
            ts_.interpolate(tk, work)
            P, v = power_kernel(work.getArray(readonly=True), prob.p, Xs, Vs)
            w += 0.5 * h * wk * P
            if falling:   # peak speed of the fall, before the whip ends it
                tracker.offer("v_tip", v, tk)
'''
_SETUP_OLD = '''    armed_depth = -0.01 * L
'''
_SETUP_NEW = '''    armed_depth = -0.01 * L
    f3 = np.zeros((3, 2))
'''
REPLACEMENTS = [(_OBSERVE_OLD, _OBSERVE_NEW), (_WORK_OLD, _WORK_NEW), (_SETUP_OLD, _SETUP_NEW)]


def _lean_integrate():
    import inspect
    import textwrap

    from chaints import problem
    src = textwrap.dedent(inspect.getsource(problem.integrate))
    for old, new in REPLACEMENTS:
        if src.count(old) != 1:
            raise RuntimeError("chaints.problem.integrate changed; lean-monitor patch does not apply")
        src = src.replace(old, new)
    ns = dict(vars(problem))
    ns.update(observe_kernel=observe_kernel, power_kernel=power_kernel)
    exec(compile(src, problem.__file__ + " (lean monitor)", "exec"), ns)
    return ns["integrate"]


def lean_monitor_diff() -> str:
    import difflib
    import inspect

    from chaints import problem
    src = inspect.getsource(problem.integrate)
    new = src
    for old, rep in REPLACEMENTS:
        new = new.replace(old, rep)
    return "".join(difflib.unified_diff(src.splitlines(True), new.splitlines(True),
                                        "chaints/problem.py", "chaints/problem.py"))


@contextlib.contextmanager
def lean_monitor():
    """Swap ``integrate`` (as seen by ``benchmarks.run``) for the lean-monitor version."""
    from benchmarks import run as bench
    old = bench.integrate
    bench.integrate = _lean_integrate()
    try:
        yield
    finally:
        bench.integrate = old


@contextlib.contextmanager
def all_levers():
    """Fused callbacks, O(1) observers and the lean monitor together."""
    with fused_callbacks(), lean_observers(), lean_monitor():
        yield
