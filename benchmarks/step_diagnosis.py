"""What sets the TS step size when the dissipation exponent n < 1? (performance issue, item 1)

    .venv/bin/python benchmarks/step_diagnosis.py                    # T2, n = 1, 0.5, 0 (~1.5 min)
    .venv/bin/python benchmarks/step_diagnosis.py --cases T2,T4,T5 --ns 0
    .venv/bin/python benchmarks/step_diagnosis.py --ne 50 --t-end 0.7

Each case (studies/paper_<name>.yaml, ``t_end`` 0.7 s by default) runs through
``chaints.solver.problem.integrate`` as shipped (BDF5, safety 0.3, rtol 1e-6, atol
1e-8, LU, events). The script wraps ``problem.create_ts`` to attach its own
TS monitor to the TS integrate builds (PETSc calls it before chaints'
Recorder), and turns on ``-ts_adapt_monitor``, whose lines (C stdout,
captured at the file-descriptor level) give every attempt: accepted or
rejected, dt, the next dt, wlte. Per case it prints:

1. steps, rejections split by cause (error estimate = TSAdapt "rejected"
   lines = ``getStepRejections`` minus ``getSNESFailures``; SNES failures),
   Newton iterations per step (all attempts included);
2. per time window (0.1 s, and t_fall +- 5 ms): steps, median/min dt,
   rejections, Newton its/step, and a histogram of accepted dt by decade;
3. the weighted local error per component: the monitor keeps the last 7
   accepted states and recomputes TSBDF's own estimate (PETSc's
   ``TSBDF_VecLTE``: difference of the order-k and order-(k+1) BDF
   derivative weights, k = 5, weighted by atol + rtol max(|X|, |Y|) as in
   TSErrorWeightedNorm2). The scalar is checked against TSAdapt's wlte of the
   same step (steps whose ratio is off, e.g. just after an event restart,
   are left out). Shares of the squared weighted error by component (x, y,
   vx, vy), the node carrying the largest entry, and whether that node is at
   the regularisation corner;
4. corner counts: at each accepted step, how many bends have |thetadot| /
   omega_ref and how many elements |ldot| / v_ref within a factor 3 of eps,
   and how that goes with small steps (Spearman rank correlation with
   log dt, and dt binned by count);
5. the analytic IJacobian (shift 0, i.e. dF/du) against a central finite
   difference, column by column, at the stored state with most bends near
   the corner: relative Frobenius error per 4x4 node block.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from chaints.solver.options import init  # noqa: E402

init([])
from petsc4py import PETSc  # noqa: E402

from chaints.model import kernels  # noqa: E402
from chaints.schema.case import load_case  # noqa: E402
from chaints.solver import problem  # noqa: E402
from chaints.solver.equilibrium import solve_equilibrium  # noqa: E402

OPENINGS = {"T2": 0.045, "T4": 0.087, "T5": 0.128}
COMPONENTS = ("x", "y", "vx", "vy")
BAND = 3.0  # "near the corner": eps / BAND < |z| < eps * BAND
BDF_K = 5  # order of the shipped BDF (problem.BDF_DEFAULTS)
KEEP_EVERY = 200  # full LTE vectors and states kept every this many steps
N_SMALLEST = 4  # ... and at this many of the smallest steps after the release transient
T_SKIP = 0.01  # s: the release transient (first step 1e-6 s) is left out of "smallest"
ADAPT_LINE = re.compile(
    r"TSAdapt\s+(\w+)\s+(\w+)\s+\d+:(\d+)\s+step\s+(\d+)\s+(accepted|rejected)\s+"
    r"t=\s*([-+\d.eE]+)\s*\+\s*([-+\d.eE]+)\s+dt=\s*([-+\d.eE]+)\s+wlte=\s*([-+\d.eE]+)"
)


# --------------------------------------------------------------------------
# Kinematics of the corner (numpy twins of kernels._element / kernels._bend)


def rates(u: np.ndarray, ne: int) -> tuple[np.ndarray, np.ndarray]:
    """(thetadot at bends 1..NE-1, ldot of elements 0..NE-1) of the state ``u``."""
    y = u.reshape(ne, 4)
    X = np.vstack([np.zeros(2), y[:, :2]])
    V = np.vstack([np.zeros(2), y[:, 2:]])
    d = np.diff(X, axis=0)
    w = np.diff(V, axis=0)
    l2 = (d * d).sum(axis=1)
    ldot = (d * w).sum(axis=1) / np.sqrt(l2)
    a, b = d[:-1], d[1:]
    va, vb = w[:-1], w[1:]  # V_i - V_{i-1}, V_{i+1} - V_i
    # thetadot = perp(a)/|a|^2 . (V_{i-1} - V_i) + perp(b)/|b|^2 . (V_{i+1} - V_i),
    # perp(w) = (-w_y, w_x)
    thdot = (a[:, 1] * va[:, 0] - a[:, 0] * va[:, 1]) / l2[:-1] + (
        -b[:, 1] * vb[:, 0] + b[:, 0] * vb[:, 1]
    ) / l2[1:]
    return thdot, ldot


def near(z: np.ndarray, eps: float) -> np.ndarray:
    a = np.abs(z)
    return (a > eps / BAND) & (a < eps * BAND)


# --------------------------------------------------------------------------
# TSBDF's local error estimate, per component


def lagrange_ders(t: float, T: np.ndarray) -> np.ndarray:
    """Derivative at ``t`` of the Lagrange basis on nodes ``T`` (PETSc's LagrangeBasisDers)."""
    n = len(T)
    dL = np.zeros(n)
    for k in range(n):
        for j in range(n):
            if j == k:
                continue
            L = 1.0 / (T[k] - T[j])
            for i in range(n):
                if i != j and i != k:
                    L *= (t - T[i]) / (T[k] - T[i])
            dL[k] += L
    return dL


def lte_vector(times: list[float], states: list[np.ndarray], k: int) -> np.ndarray:
    """TSBDF_VecLTE: sum_i (a_i - b_i) / a_0 U_i on the k + 2 newest points (newest first)."""
    T = np.array(times[: k + 2])
    a = np.append(lagrange_ders(T[0], T[: k + 1]), 0.0)
    b = lagrange_ders(T[0], T)
    alpha = (a - b) / a[0]
    return np.tensordot(alpha, np.array(states[: k + 2]), axes=1)


# --------------------------------------------------------------------------
# The run


class StepMonitor:
    """TS monitor: per accepted step t, dt, rejections, SNES failures/iterations, LTE, corner."""

    def __init__(self, case, prob: problem.ChainProblem) -> None:
        self.prob = prob
        self.ne = case.n_elements
        p = prob.chain.p
        self.eps = p[kernels.P_EPS]
        self.omref = p[kernels.P_OMREF]
        self.vref = p[kernels.P_VREF]
        self.rtol, self.atol = case.rtol, case.atol
        self.rows: list[tuple] = []
        self.hist_t: list[float] = []
        self.hist_u: list[np.ndarray] = []
        self.comp_sq = np.zeros((0, 4))  # per step: sum of squared weighted LTE per component
        self._comp: list[np.ndarray] = []
        self.top: list[tuple] = []  # per step: (node, component, share of sum w^2)
        self.kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # step -> (u, weighted lte)
        self.smallest: list[tuple] = []  # the N_SMALLEST smallest steps after T_SKIP
        self.best = (-1, None)  # (bends near corner, u) for the Jacobian check
        self._side = None
        self.last_cross = np.full(self.ne - 1, -(10**9))
        self.top_recent: list[tuple[bool, float]] = []  # (top node's bends crossed recently, base)

    def __call__(self, ts, step, t, U) -> None:
        u = U.getArray(readonly=True).copy()
        dt = t - self.hist_t[0] if self.hist_t else 0.0
        thdot, ldot = rates(u, self.ne)
        zb = thdot / self.omref
        za = ldot / self.vref
        nb = int(near(zb, self.eps).sum())
        na = int(near(za, self.eps).sum())
        # stick <-> slip: |z| crossed eps, or thetadot changed sign, since the last accepted step
        side = np.sign(zb) * (np.abs(zb) > self.eps)
        crossed = side != self._side if self._side is not None else np.zeros(len(zb), bool)
        self._side = side
        self.last_cross[crossed] = step
        ncross = int(crossed.sum())
        recent = step - self.last_cross <= BDF_K + 1  # inside the LTE's 7-point window
        self.hist_t.insert(0, t)
        self.hist_u.insert(0, u)
        del self.hist_t[BDF_K + 2 :], self.hist_u[BDF_K + 2 :]
        wl = math.nan
        comp = np.full(4, math.nan)
        top = (-1, -1, math.nan)
        if len(self.hist_t) == BDF_K + 2 and len(set(self.hist_t)) == BDF_K + 2:
            lte = lte_vector(self.hist_t, self.hist_u, BDF_K)
            tol = self.atol + self.rtol * np.maximum(np.abs(u), np.abs(u + lte))
            w = lte / tol
            w2 = w * w
            wl = math.sqrt(w2.mean())
            comp = w2.reshape(self.ne, 4).sum(axis=0)
            j = int(np.argmax(w2))
            top = (j // 4 + 1, j % 4, w2[j] / w2.sum())
            if dt > 0:
                # state node j (node j + 1) touches bends j - 1, j, j + 1 (bend b is at node b + 1)
                rp = np.concatenate([[False], recent, [False, False]])
                node_recent = rp[:-2] | rp[1:-1] | rp[2:]
                self.top_recent.append((bool(node_recent[j // 4]), float(node_recent.mean())))
            if step % KEEP_EVERY == 0:
                self.kept[step] = (u, w)
            if t > T_SKIP and dt > 0:
                self.smallest.append((dt, step, u, w))
                self.smallest.sort(key=lambda r: r[0])
                del self.smallest[N_SMALLEST:]
        if nb > self.best[0]:
            self.best = (nb, u)
        self._comp.append(comp)
        self.top.append(top)
        snes = ts.getSNES()
        self.rows.append(
            (
                step,
                t,
                dt,
                ts.getTimeStep(),
                ts.getStepRejections(),
                ts.getSNESFailures(),
                ts.getSNESIterations(),
                snes.getIterationNumber(),
                nb,
                na,
                wl,
                ncross,
                int(np.abs(zb).argmin()),
            )
        )

    def arrays(self) -> dict[str, np.ndarray]:
        r = np.array(self.rows, dtype=float)
        names = (
            "step t dt dt_next rejections snes_failures snes_its last_its "
            "near_bend near_axial wlte_mine crossings _"
        ).split()
        out = {n: r[:, i] for i, n in enumerate(names)}
        out["comp"] = np.array(self._comp)
        out["top"] = np.array(self.top, dtype=float)
        return out


class CapturedStdout:
    """Send fd 1 (PETSc's C stdout) to a temporary file for the duration of the block."""

    def __enter__(self):
        sys.stdout.flush()
        self._libc = ctypes.CDLL(None)
        self._saved = os.dup(1)
        self._file = tempfile.TemporaryFile(mode="w+b")
        os.dup2(self._file.fileno(), 1)
        return self

    def __exit__(self, *exc) -> None:
        self._libc.fflush(None)
        os.dup2(self._saved, 1)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode(errors="replace")
        self._file.close()


def run(case) -> dict:
    """Integrate ``case`` with the monitor attached; returns the per-step arrays and the parse."""
    X0, _ = solve_equilibrium(case)
    holder = {}
    original = problem.create_ts

    def with_monitor(case_, prob):
        ts = original(case_, prob)
        holder["mon"] = mon = StepMonitor(case_, prob)
        ts.setMonitor(mon)
        return ts

    opts = PETSc.Options()
    opts.setValue("ts_adapt_monitor", "")
    problem.create_ts = with_monitor
    t0 = time.perf_counter()
    try:
        with CapturedStdout() as cap:
            traj = problem.integrate(case, X0)
    finally:
        problem.create_ts = original
        opts.delValue("ts_adapt_monitor")
    wall = time.perf_counter() - t0
    mon = holder["mon"]
    adapt = {"accepted": {}, "n_accepted": 0, "n_rejected": 0, "rejected": [], "other": []}
    for line in cap.text.splitlines():
        if "TSAdapt" not in line:
            continue
        m = ADAPT_LINE.search(line)
        if m is None:
            adapt["other"].append(line.strip())
            continue
        step, kind = int(m.group(4)), m.group(5)
        vals = tuple(float(m.group(i)) for i in (6, 7, 8, 9)) + (int(m.group(3)),)
        if kind == "accepted":
            adapt["accepted"][step] = vals  # the last attempt of the step wins (event rollbacks)
            adapt["n_accepted"] += 1
        else:
            adapt["rejected"].append(vals)
            adapt["n_rejected"] += 1
    return {"case": case, "traj": traj, "mon": mon, "a": mon.arrays(), "adapt": adapt, "wall": wall}


# --------------------------------------------------------------------------
# Tables


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Rank correlation (ties averaged); nan if either side is constant."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return math.nan
    return float(stats.spearmanr(a[ok], b[ok]).statistic)


def windows(t_end: float, t_fall: float) -> list[tuple[str, float, float]]:
    out = []
    lo = 0.0
    while lo < t_end - 1e-12:
        hi = min(lo + 0.1, t_end)
        out.append((f"{lo:.1f}-{hi:.1f}", lo, hi))
        lo = hi
    if math.isfinite(t_fall):
        out.append(("t_fall-5ms..", t_fall - 0.005, t_fall))
        out.append(("t_fall..+5ms", t_fall, t_fall + 0.005))
    return out


def report(res: dict, label: str) -> None:
    a, ad, case, traj = res["a"], res["adapt"], res["case"], res["traj"]
    mon = res["mon"]
    s = traj.solver
    t, dt = a["t"][1:], a["dt"][1:]
    pos = dt > 0
    rej = np.diff(a["rejections"])
    fail = np.diff(a["snes_failures"])
    its = np.diff(a["snes_its"])
    nbend, nax = a["near_bend"][1:], a["near_axial"][1:]
    n_rej, n_fail = s["rejected_steps"], s["snes_failures"]
    print(f"\n=== {label}: n = {case.n:g}, NE = {case.n_elements}, t_end = {case.t_end:g} s ===")
    print(
        f"steps {s['steps']}  rejected {n_rej} (error estimate {n_rej - n_fail}, "
        f"SNES failure {n_fail}; TSAdapt 'rejected' lines {ad['n_rejected']})  "
        f"SNES its {s['snes_iterations']} = {s['snes_iterations'] / max(s['steps'], 1):.2f}/step  "
        f"t_fall {traj.t_fall:.6f} s  wall {res['wall']:.1f} s"
    )
    print(
        f"accepted steps' Newton its: mean {np.mean(a['last_its'][1:]):.2f}, "
        f"max {int(np.max(a['last_its'][1:]))}; dt median {np.median(dt):.3g} s, "
        f"min {dt[pos].min():.3g} s (> 0), max {dt.max():.3g} s"
    )
    wasted = s["snes_iterations"] - int(a["last_its"][1:].sum())
    print(
        f"Newton its in attempts that were thrown away (rejections + SNES failures): {wasted} "
        f"of {s['snes_iterations']} ({wasted / max(s['snes_iterations'], 1):.0%})"
    )
    zero = int((dt <= 0).sum())
    if zero:
        print(f"zero-length steps (event handling): {zero}; left out of the dt statistics below")
    if ad["other"]:
        print(f"other TSAdapt lines: {len(ad['other'])}, e.g. {ad['other'][0]!r}")
    if ad["rejected"]:
        r = np.array(ad["rejected"])
        print(
            f"error rejections: wlte median {np.median(r[:, 3]):.3g} (reject if > 1), "
            f"dt tried median {np.median(r[:, 1]):.3g} s -> "
            f"retry {np.median(r[:, 2] / r[:, 1]):.3g}x"
        )
    acc = ad["accepted"]
    if acc:
        w = np.array([v[3] for v in acc.values()])
        ratio = np.array([v[2] / v[1] for v in acc.values()])
        print(
            f"accepted wlte (TSAdapt): median {np.median(w):.3g}, p90 {np.quantile(w, 0.9):.3g}; "
            f"dt_next/dt median {np.median(ratio):.3g}  [safety 0.3, exponent 1/6: "
            f"equilibrium wlte 0.3^6 = {0.3**6:.2g}]"
        )

    # 2. windows
    decades = np.arange(-10, -2)
    print(
        "\nwindow          steps  med dt    min dt    rej(err/snes)  its/step  bends@corner  "
        "axial@corner  | accepted dt by decade " + " ".join(f"1e{d}" for d in decades)
    )
    for name, lo, hi in windows(case.t_end, traj.t_fall):
        m = (t > lo) & (t <= hi) & pos
        if not m.any():
            continue
        nr, nf = int(rej[m].sum()), int(fail[m].sum())
        h, _ = np.histogram(np.log10(dt[m]), bins=np.append(decades, -2))
        print(
            f"{name:14s} {int(m.sum()):6d}  {np.median(dt[m]):8.2e}  {dt[m].min():8.2e}  "
            f"{nr - nf:6d}/{nf:<6d}  {its[m].sum() / m.sum():8.2f}  {nbend[m].mean():12.1f}  "
            f"{nax[m].mean():12.1f}  | " + " ".join(f"{c:5d}" for c in h)
        )

    # 3. local error per component
    mine = a["wlte_mine"]
    steps = a["step"].astype(int)
    theirs = np.array([acc.get(k - 1, (math.nan,) * 4)[3] for k in steps])
    ratio = mine / theirs
    good = np.isfinite(ratio) & (np.abs(ratio - 1) < 0.05)
    print(
        f"\nLTE check: recomputed/TSAdapt wlte at {np.isfinite(ratio).sum()} steps: median "
        f"{np.nanmedian(ratio):.4f}; within 5 %: {good.sum()} steps (used below)"
    )
    if good.any():
        comp = a["comp"][good]
        share = comp / comp.sum(axis=1, keepdims=True)
        tdt = a["dt"][good]
        small = tdt <= np.quantile(tdt, 0.1)
        print("share of sum w^2 by component   " + "  ".join(f"{c:>6s}" for c in COMPONENTS))
        print(
            "  all checked steps (mean)      " + "  ".join(f"{x:6.3f}" for x in share.mean(axis=0))
        )
        print(
            "  smallest 10 % dt (mean)       "
            + "  ".join(f"{x:6.3f}" for x in share[small].mean(axis=0))
        )
        top = a["top"][good]
        print(
            f"largest single entry: median share of sum w^2 {np.median(top[:, 2]):.3f}; "
            f"component counts "
            + ", ".join(f"{c} {int((top[:, 1] == i).sum())}" for i, c in enumerate(COMPONENTS))
        )
        # is the node of the largest entry at the corner?
        at, base = [], []
        for k in np.flatnonzero(good):
            node = int(a["top"][k, 0])
            st = int(a["step"][k])
            if st in mon.kept:
                u, _ = mon.kept[st]
                thdot, ldot = rates(u, mon.ne)
                rp = np.concatenate([[False], near(thdot / mon.omref, mon.eps), [False, False]])
                node_near = rp[:-2] | rp[1:-1] | rp[2:]  # node j+1 touches bends j-1, j, j+1
                at.append(bool(node_near[node - 1]))
                base.append(node_near.mean())
        if at:
            print(
                f"at {len(at)} kept steps: node of the largest entry has a bend at the corner "
                f"(i-1..i+1) in {np.mean(at):.0%}; nodes with such a bend, on average "
                f"{np.mean(base):.0%}"
            )
        print(
            "samples (kept steps):  step      t        dt     wlte   top node comp share  "
            "|z|/eps of its bends   top-3 nodes by sum w^2"
        )
        row = {int(st): i for i, st in enumerate(a["step"])}
        ks = sorted(k for k in mon.kept if good[row[k]])
        pick = [(st, *mon.kept[st], "") for st in ks[:: max(1, len(ks) // 8)][:8]]
        pick += [(st, u, w, " smallest dt") for _, st, u, w in mon.smallest if good[row[st]]]
        for st, u, w, tag in pick:
            w2 = (w * w).reshape(mon.ne, 4)
            node_sum = w2.sum(axis=1)
            order = np.argsort(node_sum)[::-1][:3]
            j = int(np.argmax(w2))
            node, c = j // 4 + 1, j % 4
            thdot, _ = rates(u, mon.ne)
            z = np.abs(thdot / mon.omref) / mon.eps
            zs = " ".join(f"{z[b]:.2g}" for b in (node - 2, node - 1, node) if 0 <= b < len(z))
            print(
                f"                     {st:6d}  {a['t'][row[st]]:.5f}  {a['dt'][row[st]]:.2e}"
                f"  {a['wlte_mine'][row[st]]:.2e}"
                f"  {node:4d}  {COMPONENTS[c]:>3s}  {w2.flat[j] / w2.sum():.2f}   {zs:22s}  "
                + ", ".join(f"{i + 1}({node_sum[i] / w2.sum():.2f})" for i in order)
                + tag
            )

    if mon.top_recent:
        tr = np.array(mon.top_recent, dtype=float)
        print(
            f"node of the largest entry had a bend switch stick<->slip (|z| crossing eps, or "
            f"thetadot sign) within the LTE's last {BDF_K + 1} steps: {tr[:, 0].mean():.0%} of "
            f"{len(tr)} steps; nodes with such a bend, on average: {tr[:, 1].mean():.0%}"
        )

    # 4. corner counts vs step size
    ldt = np.log10(np.where(pos, dt, np.nan))
    mid = pos & (t > T_SKIP) & (t < (traj.t_fall if math.isfinite(traj.t_fall) else np.inf))
    print(
        f"\ncorner (eps = {mon.eps:g}, band x/{BAND:g}..x{BAND:g}): bends near it per step mean "
        f"{nbend.mean():.1f}, max {int(nbend.max())}; elements {nax.mean():.1f}, "
        f"max {int(nax.max())}"
    )
    print(
        f"Spearman(log dt, bends@corner) {spearman(ldt, nbend):+.2f}, "
        f"(log dt, elements@corner) {spearman(ldt, nax):+.2f}; "
        f"t in ({T_SKIP:g}, t_fall) only: {spearman(ldt[mid], nbend[mid]):+.2f} / "
        f"{spearman(ldt[mid], nax[mid]):+.2f}"
    )
    ncr = a["crossings"][1:]
    print(
        f"bends switching stick<->slip per step: mean {ncr.mean():.2f}, max {int(ncr.max())}; "
        f"per unit time {ncr.sum() / case.t_end:.3g}/s; Spearman(log dt, switches) "
        f"{spearman(ldt[mid], ncr[mid]):+.2f} on ({T_SKIP:g}, t_fall)"
    )
    print("switches/step  steps   median dt   rejections")
    for lo, hi in ((0, 0), (1, 1), (2, 3), (4, 10**6)):
        m = (ncr >= lo) & (ncr <= hi) & pos
        if m.any():
            print(
                f"{lo:3d}-{min(hi, 999):<3d}      {int(m.sum()):6d}   {np.median(dt[m]):9.2e}   "
                f"{int(rej[m].sum()):6d}"
            )
    print("bends@corner   steps   median dt   rejections")
    for lo, hi in ((0, 0), (1, 2), (3, 5), (6, 10), (11, 20), (21, 10**6)):
        m = (nbend >= lo) & (nbend <= hi) & pos
        if m.any():
            print(
                f"{lo:3d}-{min(hi, 999):<3d}     {int(m.sum()):6d}   {np.median(dt[m]):9.2e}   "
                f"{int(rej[m].sum()):6d}"
            )


def jacobian_check(res: dict) -> None:
    """Analytic dF/du (IJacobian, shift 0) against central differences, most-cornered state."""
    mon = res["mon"]
    prob = mon.prob
    nb, u = mon.best
    if u is None:
        return
    n = prob.size
    ne = prob.chain.ne
    J = prob.create_matrix()
    Uv = PETSc.Vec().createWithArray(u.copy(), comm=PETSc.COMM_SELF)
    Zd = PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF)
    Zd.set(0.0)
    prob.ijacobian(None, 0.0, Uv, Zd, 0.0, J, J)
    Ja = J.getValues(range(n), range(n))
    F = PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF)
    thdot, ldot = rates(u, ne)
    z = np.abs(thdot / mon.omref)
    corner_nodes = set(np.flatnonzero(near(thdot / mon.omref, mon.eps)) + 1)
    print(
        f"\nJacobian check (n = {res['case'].n:g}) at the state with the most bends at the corner "
        f"({nb} of {ne - 1}; |thetadot| there {z[near(thdot / mon.omref, mon.eps)].min():.2g}.."
        f"{z[near(thdot / mon.omref, mon.eps)].max():.2g} rad/s)"
    )
    print(
        "  h (x, v)          max blk err  median blk err  max err, corner blocks  "
        "max err, others  global"
    )

    def fval(w: np.ndarray) -> np.ndarray:
        Uv.setArray(w)
        prob.ifunction(None, 0.0, Uv, Zd, F)
        return F.getArray().copy()

    for h in (1e-6, 1e-8, 1e-10):
        Jf = np.zeros((n, n))
        for j in range(n):
            du = np.zeros(n)
            du[j] = h
            Jf[:, j] = (fval(u + du) - fval(u - du)) / (2 * h)
        errs, corner, other = [], [], []
        for i in range(ne):
            for k in range(max(0, i - 3), min(ne, i + 4)):
                A = Ja[4 * i : 4 * i + 4, 4 * k : 4 * k + 4]
                B = Jf[4 * i : 4 * i + 4, 4 * k : 4 * k + 4]
                nrm = np.linalg.norm(B)
                if nrm == 0 and np.linalg.norm(A) == 0:
                    continue
                e = np.linalg.norm(A - B) / max(nrm, 1e-300)
                errs.append(e)
                (corner if (i + 1) in corner_nodes or (k + 1) in corner_nodes else other).append(e)
        g = np.linalg.norm(Ja - Jf) / np.linalg.norm(Jf)
        print(
            f"  {h:8.0e}          {max(errs):11.2e}  {np.median(errs):14.2e}  "
            f"{max(corner, default=math.nan):22.2e}  {max(other, default=math.nan):15.2e}  {g:.2e}"
        )
    # the same bends' slope: S_n'(z) varies on the scale eps, so FD with h << eps l0 is needed
    print(
        f"  (S_n'(0) = eps^(n-1) = {mon.eps ** (res['case'].n - 1):.3g}; "
        f"velocity steps h move z by "
        f"about h / l0 = h * {ne / res['case'].length:.3g} 1/m)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="T2", help="comma-separated: T2, T4, T5")
    ap.add_argument("--ns", default="1,0.5,0", help="comma-separated dissipation exponents")
    ap.add_argument("--t-end", type=float, default=0.7)
    ap.add_argument("--ne", type=int, default=None, help="override n_elements")
    ap.add_argument("--eps", type=float, default=None, help="override eps")
    ap.add_argument("--skip-jacobian", action="store_true")
    args = ap.parse_args()
    for name in args.cases.split(","):
        for nexp in (float(x) for x in args.ns.split(",")):
            case = load_case(ROOT / "studies" / f"paper_{name}.yaml").replace(
                t_end=args.t_end, n=nexp
            )
            if args.ne is not None:
                case = case.replace(n_elements=args.ne)
            if args.eps is not None:
                case = case.replace(eps=args.eps)
            res = run(case)
            report(res, f"{name} (opening {case.opening:g} m)")
            if not args.skip_jacobian and nexp < 1:
                jacobian_check(res)


if __name__ == "__main__":
    main()
