"""Peer baselines: the chain of docs/model.md as a careful researcher's scipy script.

An independent implementation of the model's forces (docs/model.md) in plain vectorised numpy
(no numba, nothing imported from ``chaints.model.kernels``), solved by

* ``scipy.integrate.solve_ivp(method="BDF")`` with ``jac_sparsity`` (finite
  difference Jacobian by column groups, sparse LU), and
* ``scipy.integrate.odeint`` (LSODA) with a banded finite-difference Jacobian
  (``ml``/``mu``), the state interleaved node by node ``[x, y, vx, vy]`` for
  nodes 1..NE exactly as in chaints, so the band is narrow (ml = 11, mu = 9).

Only the rest shape comes from chaints (``solve_equilibrium``), so that every
solver starts from the same state. Tolerances are the case's ``rtol``/``atol``.

t_fall (the tip's vy first turns from negative to positive, armed once the
tip has descended 1 % of L, as in chaints):

* solve_ivp: a terminal-free ``events`` function with ``direction=+1``; the
  root is located by scipy on the BDF dense output.
* odeint: LSODA returns the state at requested times by its own Nordsieck
  interpolation (it does not shorten steps to hit them), so we ask for a
  dense grid (``sample_rate``, default 20 kHz = 10 x the 2000 fps frames;
  the frames are a subset). The first bracketing pair of samples is refined
  by a cubic Hermite fit of vy using vy and ay = f_y/m at both ends, then
  bisection on that cubic (error ~ h^4 |vy''''| / 384, far below 0.1 %).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import odeint, solve_ivp
from scipy.sparse import coo_matrix

# --------------------------------------------------------------------------
# Forces (docs/model.md: axial eqs. 8-16, bending eqs. 9, 17-22, gravity, air drag)


class NumpyChain:
    """Right-hand side of the free chain (node 0 pinned at O) in vectorised numpy."""

    def __init__(self, case) -> None:
        par = case.model_params()
        self.ne = ne = int(par["n_elements"])
        self.l0 = par["length"] / ne
        self.kso, self.ksc = par["k_c"], par["k_contact"]
        self.gap, self.c1 = par["gap"], par["c1"]
        self.kd, self.vref = par["k_d"], par["v_ref"]
        self.cc, self.cd = par["c_c"], par["c_d"]
        self.nexp, self.eps = par["n"], par["eps"]
        self.cair, self.g = par["c_air"], par["g"]
        self.stiff = par["axial_law"] == "stiffening"
        self.omref = 1.0
        m = np.full(ne + 1, par["mass"] / ne)
        m[0] = m[-1] = par["mass"] / (2 * ne)
        self.m = m
        self.minv = 1.0 / m[1:, None]
        self.n_f = 0

    # scalar laws, vectorised
    def spring(self, l, lref):
        if self.stiff:
            lam = l / lref
            return lref * (lam - 1.0 / lam**2) / 3.0
        return l - lref

    def elastic(self, l):
        if self.gap == 0.0:
            return self.kso * self.spring(l, self.l0)
        lt, lc = self.l0, self.l0 - self.gap
        ht = 0.5 * (1.0 + np.tanh(self.c1 * (l - lt) / self.gap))
        hc = 0.5 * (1.0 + np.tanh(-self.c1 * (l - lc) / self.gap))
        return self.kso * self.spring(l, lt) * ht + self.ksc * self.spring(l, lc) * hc

    def power(self, z):
        if self.nexp == 1.0:
            return z
        return z * (z * z + self.eps**2) ** (0.5 * (self.nexp - 1.0))

    def forces(self, X, V):
        """Nodal forces f(x, v) on all NE+1 nodes, shape (NE+1, 2)."""
        f = np.zeros_like(X)
        d = X[1:] - X[:-1]
        l = np.sqrt((d * d).sum(axis=1))
        t = d / l[:, None]
        ldot = (t * (V[1:] - V[:-1])).sum(axis=1)
        N = self.elastic(l) + self.kd * self.power(ldot / self.vref)
        Nt = N[:, None] * t
        f[:-1] += Nt
        f[1:] -= Nt
        a, b = d[:-1], d[1:]
        la2, lb2 = l[:-1] ** 2, l[1:] ** 2
        theta = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(axis=1))
        ga = np.column_stack([-a[:, 1], a[:, 0]]) / la2[:, None]
        gb = np.column_stack([-b[:, 1], b[:, 0]]) / lb2[:, None]
        gi = -(ga + gb)
        thdot = (ga * V[:-2]).sum(axis=1) + (gi * V[1:-1]).sum(axis=1) + (gb * V[2:]).sum(axis=1)
        M = 2.0 * self.cc * np.tan(0.5 * theta) + self.cd * self.power(thdot / self.omref)
        f[:-2] -= M[:, None] * ga
        f[1:-1] -= M[:, None] * gi
        f[2:] -= M[:, None] * gb
        f[:, 1] -= self.m * self.g
        if self.cair:
            f -= self.cair * np.sqrt((V * V).sum(axis=1))[:, None] * V
        return f

    # state y = [x, y, vx, vy] per node 1..NE
    def split(self, y):
        s = y.reshape(self.ne, 4)
        X = np.zeros((self.ne + 1, 2))
        V = np.zeros((self.ne + 1, 2))
        X[1:] = s[:, :2]
        V[1:] = s[:, 2:]
        return X, V

    def rhs(self, t, y):
        self.n_f += 1
        s = y.reshape(self.ne, 4)
        X, V = self.split(y)
        out = np.empty((self.ne, 4))
        out[:, :2] = s[:, 2:]
        out[:, 2:] = self.forces(X, V)[1:] * self.minv
        return out.ravel()

    def rhs_odeint(self, y, t):
        return self.rhs(t, y)

    def state0(self, X0):
        y = np.zeros((self.ne, 4))
        y[:, :2] = X0[1:]
        return y.ravel()

    def sparsity(self):
        """Structural nonzeros of d(rhs)/dy: v-rows couple with nodes i-2..i+2."""
        ne = self.ne
        rows, cols = [], []
        for i in range(ne):  # node i+1 in 1..NE
            for c in (0, 1):
                rows.append(4 * i + c)
                cols.append(4 * i + 2 + c)  # dx/dt = v
            for j in range(max(0, i - 2), min(ne, i + 3)):
                for r in (2, 3):
                    for c in range(4):
                        rows.append(4 * i + r)
                        cols.append(4 * j + c)
        n = 4 * ne
        return coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsc()

    def bands(self):
        S = self.sparsity().tocoo()
        diff = S.col - S.row
        return int(-diff.min()), int(diff.max())  # ml, mu


# --------------------------------------------------------------------------
# Runs


@dataclass
class PeerResult:
    name: str
    wall: float
    steps: int
    n_f: int
    n_jac: int
    t_fall: float
    frame_t: np.ndarray
    tip: np.ndarray  # (F, 2) tip position at frame_t
    extra: dict = field(default_factory=dict)
    cpu: float = math.nan  # process CPU time of the solve


def frame_times(case, t_end):
    n = int(math.floor(t_end * case.fps * (1 + 1e-12)))
    return np.arange(n + 1) / case.fps


def run_solve_ivp(case, X0, t_end) -> PeerResult:
    ch = NumpyChain(case)
    y0 = ch.state0(X0)
    depth = -0.01 * case.length

    def ev(t, y):
        return y[-1] if y[-3] < depth else -1.0

    ev.direction = 1.0

    tf = frame_times(case, t_end)
    w0, c0 = time.perf_counter(), time.process_time()
    sol = solve_ivp(
        ch.rhs,
        (0.0, t_end),
        y0,
        method="BDF",
        rtol=case.rtol,
        atol=case.atol,
        jac_sparsity=ch.sparsity(),
        dense_output=True,
        events=ev,
        first_step=1e-6,
    )
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    t_fall = float(sol.t_events[0][0]) if len(sol.t_events[0]) else math.nan
    tf = tf[tf <= sol.t[-1]]
    tip = sol.sol(tf).T.reshape(-1, ch.ne, 4)[:, -1, :2]
    return PeerResult(
        "scipy solve_ivp BDF",
        wall,
        sol.t.size - 1,
        sol.nfev,
        sol.njev,
        t_fall,
        tf,
        tip,
        {"status": sol.status, "message": sol.message, "nlu": sol.nlu},
        cpu,
    )


def run_odeint(case, X0, t_end, sample_rate=20000.0) -> PeerResult:
    ch = NumpyChain(case)
    y0 = ch.state0(X0)
    ml, mu = ch.bands()
    k = int(round(sample_rate / case.fps))
    tf = frame_times(case, t_end)
    ts = np.linspace(0.0, tf[-1], (tf.size - 1) * k + 1)
    w0, c0 = time.perf_counter(), time.process_time()
    Y, info = odeint(
        ch.rhs_odeint,
        y0,
        ts,
        ml=ml,
        mu=mu,
        rtol=case.rtol,
        atol=case.atol,
        full_output=True,
        h0=1e-6,
        mxstep=500000,
    )
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    S = Y.reshape(-1, ch.ne, 4)
    t_fall = _odeint_fall(ch, ts, S, -0.01 * case.length)
    return PeerResult(
        "scipy odeint LSODA",
        wall,
        int(info["nst"][-1]),
        int(info["nfe"][-1]),
        int(info["nje"][-1]),
        t_fall,
        ts[::k],
        S[::k, -1, :2],
        {
            "message": info["message"],
            "ml": ml,
            "mu": mu,
            "methods": np.unique(info["mused"]).tolist(),
        },
        cpu,
    )


def _odeint_fall(ch, ts, S, depth):
    vy = S[:, -1, 3]
    armed = S[:, -1, 1] < depth
    idx = np.nonzero(armed[:-1] & armed[1:] & (vy[:-1] < 0) & (vy[1:] >= 0))[0]
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    t0, t1 = ts[i], ts[i + 1]
    h = t1 - t0
    ay = []
    for j in (i, i + 1):
        X, V = ch.split(S[j].ravel())
        ay.append(ch.forces(X, V)[-1, 1] / ch.m[-1])
    p0, p1, m0, m1 = vy[i], vy[i + 1], ay[0] * h, ay[1] * h

    def herm(s):
        return (
            (2 * s**3 - 3 * s**2 + 1) * p0
            + (s**3 - 2 * s**2 + s) * m0
            + (-2 * s**3 + 3 * s**2) * p1
            + (s**3 - s**2) * m1
        )

    a, b = 0.0, 1.0
    for _ in range(60):
        c = 0.5 * (a + b)
        if herm(c) < 0:
            a = c
        else:
            b = c
    return float(t0 + 0.5 * (a + b) * h)
