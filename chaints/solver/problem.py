"""The chain ODE (paper eqs. 2, 6, 7) as a PETSc TS problem, and one release integrated.

The implicit form on the node-interleaved state (:mod:`chaints.model.state`)

    F(t, u, udot) = [xdot - v ; M vdot - f(x, v)] = 0

has the Jacobian ``shift * diag(I, M) - [[0, I], [df/dx, df/dv]]``, assembled
through PETSc's COO interface from the model's 2x2 blocks: the pattern is
fixed once (exact preallocation) and each evaluation hands one value array.
:func:`integrate` wires the problem, the :class:`~chaints.solver.recorder.Recorder`
(the TS monitor) and the :class:`~chaints.solver.events.PhaseEvents` (TSEvent) to one
TS, with the case's settings under the options database.

A stop request (:mod:`chaints._util.interrupt`: SIGINT, SIGTERM, SIGUSR1) ends
the TS at its next step (status ``"interrupted"``), as ``max_wall`` does:
nothing is raised inside a PETSc callback, where petsc4py would turn it
into a ``PETSc.Error``. Only a TS that takes no step for
:data:`STOP_GRACE` seconds after the request (rejections) is stopped by
raising from the IFunction, with the request still pending.
"""

from __future__ import annotations

import time

import numpy as np
from petsc4py import PETSc

from .._util import interrupt
from .._util.provenance import options_text, parse_options
from ..errors import Interrupted
from ..model import kernels, state
from ..model.trajectory import Trajectory
from ..schema.case import Case
from .events import PhaseEvents
from .options import STARTUP
from .reasons import SNES_REASONS, TS_REASONS, code_of
from .recorder import Recorder

# The `type: ignore[arg-type]` below are gaps in petsc4py's stubs (3.26): they type array
# arguments as Sequence, which a numpy array is not, and enum arguments as the class of the
# named ints instead of int.

#: seconds a stop request may wait for the next accepted step before the IFunction raises
STOP_GRACE = 2.0


class ChainProblem:
    """IFunction/IJacobian of the free chain (node 0 pinned at O, nodes 1..NE free)."""

    def __init__(self, case: Case) -> None:
        self.chain = chain = state.ChainState(case)
        ne = chain.ne
        self._f = np.zeros((ne + 1, 2))
        self._X = np.zeros((ne + 1, 2))  # the kernels' own scratch: callbacks never share it
        self._V = np.zeros((ne + 1, 2))
        nb = kernels.n_blocks(ne)
        # COO values: [-df/dx blocks | -df/dv blocks | diag(shift) | -I | shift*m]
        self._coo = np.zeros(8 * nb + 6 * ne)
        self._Kx = self._coo[: 4 * nb].reshape(nb, 2, 2)
        self._Kv = self._coo[4 * nb : 8 * nb].reshape(nb, 2, 2)
        self.n_function = 0
        self.n_jacobian = 0

    @property
    def size(self) -> int:
        return self.chain.size

    def create_matrix(self) -> PETSc.Mat:
        rows, cols = state.coo_pattern(self.chain.ne)
        J = PETSc.Mat().create(comm=PETSc.COMM_SELF)
        J.setSizes(self.size)
        J.setType(PETSc.Mat.Type.SEQAIJ)
        J.setPreallocationCOO(rows.astype(PETSc.IntType), cols.astype(PETSc.IntType))  # type: ignore[arg-type]
        return J

    def ifunction(
        self, ts: PETSc.TS, t: float, U: PETSc.Vec, Udot: PETSc.Vec, F: PETSc.Vec
    ) -> None:
        self.n_function += 1
        if interrupt.requested() and interrupt.pending_for() > STOP_GRACE:
            raise Interrupted(interrupt.requested())  # no step for a while: stop anyway
        c = self.chain
        state.residual(
            U.getArray(readonly=True),
            Udot.getArray(readonly=True),
            c.p,
            c.m,
            self._X,
            self._V,
            self._f,
            F.getArray(),
        )

    def ijacobian(
        self,
        ts: PETSc.TS,
        t: float,
        U: PETSc.Vec,
        Udot: PETSc.Vec,
        shift: float,
        J: PETSc.Mat,
        P: PETSc.Mat,
    ) -> None:
        self.n_jacobian += 1
        c = self.chain
        state.jacobian_values(
            U.getArray(readonly=True),
            shift,
            c.p,
            c.m,
            self._X,
            self._V,
            self._Kx,
            self._Kv,
            self._coo,
        )
        P.setValuesCOO(self._coo, addv=PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]
        if J != P:
            J.assemble()


class StepGuard:
    """TS post-step that ends the run past ``max_wall``, on a stop request, or on a fold-through.

    It stops the TS cleanly (CONVERGED_USER), so the frames so far are kept
    and the case is recorded as failed with ``reason``; on a stop request
    (:func:`chaints._util.interrupt.requested`) ``interrupted`` says at what time.
    A fold-through is a bend whose turn went past pi between two steps (atan2
    wrapped to the other side): the lock 2 c_c tan(theta/2) (eq. 20) stops a
    whipping element only within about exp(-E / 4 c_c) of pi, which for a
    weak c_c is below double precision. The state after it is not the model's.
    """

    def __init__(self, max_wall: float | None, chain: state.ChainState) -> None:
        self.max_wall = max_wall
        self.start = time.perf_counter()
        self.reason = ""
        self.interrupted = ""
        self._chain = chain
        self._theta: np.ndarray | None = None

    def __call__(self, ts: PETSc.TS) -> None:
        theta = self._chain.bend_angles(ts.getSolution().getArray(readonly=True))
        before, self._theta = self._theta, theta.copy()
        folded: list[int] | np.ndarray = (
            [] if before is None else np.flatnonzero(np.abs(theta - before) > np.pi)
        )
        if signum := interrupt.requested():
            self.interrupted = f"{interrupt.name(signum)} at t = {ts.getTime():.6g} s"
        elif len(folded):
            self.reason = (
                f"the bend at node {folded[0] + 1} passed through pi at t = {ts.getTime():.6g} s: "
                "the lock 2 c_c tan(theta/2) did not hold the whip in double precision; "
                'raise c_c or c_d (docs/model.md, "Parameter box")'
            )
        elif self.max_wall is not None and time.perf_counter() - self.start > self.max_wall:
            self.reason = f"max_wall {self.max_wall:g} s exceeded at t = {ts.getTime():.6g} s"
        else:
            return
        ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)  # type: ignore[arg-type]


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
    # At t ~ 0.5 s a 1e-12 s step is 9000 ulps of t: the history's spacings carry 4
    # digits. A tight run needs steps that small where a whipping end element
    # bounces off the lock 2e-9 rad short of pi; below them BDF's error estimate is
    # rounding, its steps collapsed to 1e-17 s and it ended in NaN (T2 at NE = 30,
    # n = 0, rtol 1e-10). TSAdapt accepts a step at dt_min whatever its error.
    "ts_adapt_dt_min": 1e-12,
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


def push_options(case: Case) -> dict[str, str | None]:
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
            opts.setValue(
                name, "true" if value is True else "false" if value is False else str(value)
            )
    return before


def command_line_options() -> str:
    """The options in PETSc's database that no case put there, as text (``-ts_rtol 1e-8``).

    Those of the command line (or a script's :func:`chaints.solver.options.init`, or
    ``PETSC_OPTIONS``) without :data:`~chaints.solver.options.STARTUP`: outside a case's
    :func:`push_options`, what every case runs under besides its ``petsc:`` mapping and our
    defaults. Empty when there are none.
    """
    startup = parse_options(" ".join(STARTUP))
    given = PETSc.Options().getAll()
    return options_text({k: v for k, v in given.items() if k not in startup or startup[k] != v})


def effective_tolerances(ts: PETSc.TS, size: int) -> dict[str, float]:
    """The tolerances the TS runs with once set from the options (``-ts_rtol`` over ``rtol``).

    Returns ``rtol_effective``, ``atol_effective`` (on the positions) and
    ``atol_velocity_effective`` (on the velocities): the entries of a vector tolerance
    (TSSetVTolerances) where one is set.
    """
    velocity = state.is_velocity(size)

    def parts(tol: float | PETSc.Vec) -> tuple[float, float]:
        if isinstance(tol, PETSc.Vec):
            values = tol.getArray(readonly=True)
            return float(values[~velocity][0]), float(values[velocity][0])
        return float(tol), float(tol)

    rtol, atol = ts.getTolerances()
    x_atol, v_atol = parts(atol)
    return {
        "rtol_effective": parts(rtol)[0],
        "atol_effective": x_atol,
        "atol_velocity_effective": v_atol,
    }


def restore_options(before: dict[str, str | None]) -> None:
    """Drop every option added since ``before``: one case's options never reach the next."""
    opts = PETSc.Options()
    for name in set(opts.getAll()) - set(before):
        opts.delValue(name)


def create_ts(case: Case, prob: ChainProblem) -> PETSc.TS:
    """The TS with the case's settings; the options database (``petsc:``, command line) wins."""
    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)  # type: ignore[arg-type]
    ts.setEquationType(PETSc.TS.EquationType.IMPLICIT)  # type: ignore[arg-type]
    ts.setIFunction(prob.ifunction, PETSc.Vec().createSeq(prob.size, comm=PETSc.COMM_SELF))
    J = prob.create_matrix()
    ts.setIJacobian(prob.ijacobian, J, J)
    ts.setTime(0.0)
    ts.setMaxTime(case.t_end)
    ts.setTimeStep(1e-6)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)  # type: ignore[arg-type]
    ts.setMaxSNESFailures(-1)
    ts.setErrorIfStepFails(False)
    ts.setType(case.ts_type)
    # Full Newton steps ("none", formerly "basic"): backtracking made ARKIMEX on T2 take
    # 3257 rejections and 43 s instead of 169 and 4.6 s. For BDF at n = 0 a line search
    # (cp, l2, bt) saves 30 % of the Newton iterations on T2, T4, T5, but each made some
    # Coulomb-like case of the box 5-77x slower (benchmarks/README.md, issue 13).
    ts.getSNES().getLineSearch().setType(PETSc.SNESLineSearch.Type.NONE)
    _set_tolerances(ts, case, prob.size)
    ts.setMaxSteps(case.max_steps)
    return ts


def _set_tolerances(ts: PETSc.TS, case: Case, size: int) -> None:
    """rtol for all unknowns; atol on the positions (``-ts_atol`` wins over ``atol``) and
    :meth:`Case.velocity_atol` on the velocities: a vector atol only where the two differ."""
    atol = PETSc.Options().getReal("ts_atol", case.atol)
    v_atol = case.velocity_atol(atol)
    if v_atol == atol:
        ts.setTolerances(rtol=case.rtol, atol=atol)
        return
    vec = PETSc.Vec().createSeq(size, comm=PETSc.COMM_SELF)
    vec.setArray(np.where(state.is_velocity(size), v_atol, atol))  # type: ignore[arg-type]
    # a Vec atol is TSSetVTolerances: petsc4py takes one, its stub only a float
    ts.setTolerances(rtol=case.rtol, atol=vec)  # type: ignore[arg-type]


def integrate(case: Case, X0: np.ndarray) -> Trajectory:
    """Release the tip from the rest state ``X0`` (NE+1, 2) and integrate to ``t_end``."""
    before = push_options(case)
    try:
        return _integrate(case, np.asarray(X0, dtype=float))
    finally:
        restore_options(before)


def _integrate(case: Case, X0: np.ndarray) -> Trajectory:
    prob = ChainProblem(case)
    chain = prob.chain
    wall = StepGuard(case.max_wall, chain)
    ts = create_ts(case, prob)
    recorder = Recorder(
        case.fps,
        chain.observe,
        chain.power,
        scratch=PETSc.Vec().createSeq(prob.size, comm=PETSc.COMM_SELF),
    )
    events = PhaseEvents(
        state.ChainState(case), recorder, case.length, case.stop_after_fall, case.t_end
    )
    ts.setMonitor(recorder)
    ts.setPostStep(wall)
    ts.setEventHandler(
        list(events.directions), list(events.terminate), events.indicator, events.postevent
    )
    ts.setEventTolerances(vtol=list(events.tolerances))
    ts.setFromOptions()
    tolerances = effective_tolerances(ts, prob.size)

    U = PETSc.Vec().createWithArray(chain.pack(X0, np.zeros_like(X0)), comm=PETSc.COMM_SELF)  # type: ignore[arg-type]
    ts.solve(U)
    status, reason = _outcome(ts, wall)
    code = code_of(ts)
    solver: dict[str, float | int | str] = {
        "ts_type": ts.getType(),
        "steps": ts.getStepNumber(),
        "rejected_steps": ts.getStepRejections(),
        "snes_failures": ts.getSNESFailures(),
        "snes_iterations": ts.getSNESIterations(),
        "ksp_iterations": ts.getKSPIterations(),
        "function_evals": prob.n_function,
        "jacobian_evals": prob.n_jacobian,
        "converged_reason": TS_REASONS.get(code, str(code)),
        "t_reached": ts.getTime(),
        "wall_time": time.perf_counter() - wall.start,
        **tolerances,
    }
    X, V = chain.frames(np.array(recorder.states))
    return Trajectory(
        time=np.array(recorder.times),
        position=X,
        velocity=V,
        tip_acceleration=np.array([chain.tip_acceleration(*xv) for xv in zip(X, V, strict=True)]),
        support_force=kernels.support_force(X, V, chain.p),
        tension=kernels.element_tension(X, V, chain.p),
        dissipated=np.array(recorder.work),
        t_fall=events.t_fall,
        dissipated_at_fall=recorder.work_at_fall,
        state_at_fall=events.state_at_fall,
        extrema=dict(recorder.extrema),
        phases=dict(events.phases),
        solver=solver,
        status=status,
        reason=reason,
    )


def _outcome(ts: PETSc.TS, wall: StepGuard) -> tuple[str, str]:
    """("ok", ""), ("failed", why): PETSc's reasons, max_steps, the guard's (max_wall, a
    fold-through); or "interrupted"."""
    if wall.interrupted:
        return "interrupted", f"interrupted ({wall.interrupted})"
    if wall.reason:
        return "failed", wall.reason
    code = code_of(ts)
    t = ts.getTime()
    if code < 0:
        reason = f"TS {TS_REASONS.get(code, code)} at t = {t:.6g} s"
        snes_code = code_of(ts.getSNES())
        if snes_code < 0:
            reason += f" (last SNES {SNES_REASONS.get(snes_code, snes_code)})"
        return "failed", reason
    if code == PETSc.TS.ConvergedReason.CONVERGED_ITS and t < ts.getMaxTime():
        return "failed", f"max_steps {ts.getMaxSteps()} reached at t = {t:.6g} s"
    return "ok", ""
