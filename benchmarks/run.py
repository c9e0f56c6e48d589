"""Issue 4 benchmark: chaints against scipy peers on T2, per-step scaling, profile, sweep.

    .venv/bin/python benchmarks/run.py                 # everything (~3-5 min)
    .venv/bin/python benchmarks/run.py --quick         # no solve_ivp, NE <= 200, 1 repeat
    .venv/bin/python benchmarks/run.py --skip-peers    # chaints only

Everything is timed in this one process, so the ratios are comparable on a
noisy machine; chaints walls are the minimum over ``--repeats`` runs after a
warm-up (numba kernels are cached, the first run still pays the imports).
Times are the integration only (``chaints.problem.integrate`` for chaints,
the ``solve_ivp``/``odeint`` call for the peers); the rest shape is computed
once by ``chaints.equilibrium.solve_equilibrium`` and shared by all.

Accuracy is against a tight chaints run (BDF order 5, rtol 1e-10, atol
1e-12): the largest tip-position distance over the 2000 fps frames up to
t_fall, and |t_fall - t_fall,ref|.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import os
import pstats
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from chaints.options import init  # noqa: E402

init([])
from petsc4py import PETSc  # noqa: E402

from chaints.case import load_case  # noqa: E402
from chaints.equilibrium import solve_equilibrium  # noqa: E402
from chaints.problem import integrate  # noqa: E402

from benchmarks import levers, peers  # noqa: E402

T2 = ROOT / "studies" / "paper_T2.yaml"
sys.modules.setdefault("benchmarks.run", sys.modules[__name__])   # levers patch *this* module

# Options measured to be the fastest at equal or better accuracy (README.md).
RECOMMENDED = ("-ts_bdf_order 5 -ts_adapt_safety 0.4 -ksp_type preonly -pc_type lu "
               "-snes_linesearch_type basic")
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
TIGHT_OPTS = "-ts_bdf_order 5 -ksp_type preonly -pc_type lu"
HEADLINE = "chaints, recommended options + code levers"


# --------------------------------------------------------------------------
# PETSc options for one run

def _parse(opts: str) -> list[tuple[str, str]]:
    toks, out, i = opts.split(), [], 0
    while i < len(toks):
        name = toks[i].lstrip("-")
        if i + 1 < len(toks) and not toks[i + 1].startswith("-"):
            out.append((name, toks[i + 1]))
            i += 2
        else:
            out.append((name, "true"))
            i += 1
    return out


class petsc_options:
    """Put ``opts`` in PETSc's options database for the block, then remove them."""

    def __init__(self, opts: str) -> None:
        self.pairs = _parse(opts)

    def __enter__(self):
        db = PETSc.Options()
        for k, v in self.pairs:
            db.setValue(k, v)

    def __exit__(self, *exc):
        db = PETSc.Options()
        for k, _ in self.pairs:
            db.delValue(k)


def run_chaints(case, X0, opts: str = "", patched: bool = False, repeats: int = 1):
    """Best-of-``repeats`` chaints integration with ``opts``; returns the fastest Trajectory.

    ``patched``: with the code levers of ``benchmarks/levers.py`` (fused numba
    IFunction/IJacobian, O(1) observers, lean monitor) monkeypatched in.
    """
    best = None
    for _ in range(repeats):
        with petsc_options(opts):
            if patched:
                with levers.all_levers():
                    tr = integrate(case, X0)
            else:
                tr = integrate(case, X0)
        if tr.status != "ok":
            raise RuntimeError(f"chaints {opts!r}: {tr.reason}")
        if best is None or tr.solver["wall_time"] < best.solver["wall_time"]:
            best = tr
    return best


# --------------------------------------------------------------------------
# Accuracy

def accuracy(ref, t, tip, t_fall):
    """(max tip-position error over frames t <= t_fall_ref, |dt_fall|) against ``ref``."""
    n = min(len(t), len(ref.time))
    if not np.allclose(t[:n], ref.time[:n], rtol=0, atol=1e-9):
        raise RuntimeError("frame times differ")
    upto = ref.time[:n] <= ref.t_fall
    err = np.hypot(*(tip[:n][upto] - ref.position[:n, -1][upto]).T).max()
    return float(err), abs(t_fall - ref.t_fall)


def row(name, wall, steps, nf, nj, t_fall, acc, base):
    err, dtf = acc
    return {"solver": name, "wall": wall, "steps": steps, "F": nf, "J": nj, "t_fall": t_fall,
            "tip_err": err, "dt_fall": dtf, "base": base}


def print_main_table(rows, ref_idx_name):
    print()
    print("T2 (NE = 100), t_end = %s s; ratios = wall / wall of '%s'" % (ARGS.t_end, ref_idx_name))
    hdr = (f"| {'solver':<44} | {'wall s':>8} | {'ratio':>7} | {'steps':>6} | {'F evals':>8} | "
           f"{'J evals':>7} | {'t_fall s':>10} | {'dt_fall s':>10} | {'max tip err m':>13} |")
    print(hdr)
    print("|" + "|".join("-" * (len(c)) for c in hdr.split("|")[1:-1]) + "|")
    base = next(r["wall"] for r in rows if r["solver"] == ref_idx_name)
    for r in rows:
        print(f"| {r['solver']:<44} | {r['wall']:8.3f} | {r['wall'] / base:7.1f} | {r['steps']:6d} | "
              f"{r['F']:8d} | {r['J']:7d} | {r['t_fall']:10.7f} | {r['dt_fall']:10.2e} | "
              f"{r['tip_err']:13.2e} |")


# --------------------------------------------------------------------------
# Sections

def main_comparison(case, X0):
    print(f"rest shape: lowest node y = {X0[:, 1].min():.4f} m")
    print("warm-up ...", flush=True)
    run_chaints(case, X0)
    run_chaints(case, X0, RECOMMENDED, patched=True)
    print(f"patched vs shipped code: max |difference| of F and J = {levers.check(case, X0):.2e}, "
          f"of tip acceleration / support force (relative) = {levers.check_observers(case, X0):.2e}")
    a = run_chaints(case, X0, RECOMMENDED)
    b = run_chaints(case, X0, RECOMMENDED, patched=True)
    same = (np.array_equal(a.position, b.position) and a.t_fall == b.t_fall
            and np.array_equal(a.dissipated, b.dissipated) and a.extrema == b.extrema)
    print(f"patched vs shipped code, same options: trajectories, events, ledger and extrema "
          f"bit-identical: {same}")

    tight = case.model_copy(update=TIGHT)
    w0 = time.perf_counter()
    ref = run_chaints(tight, X0, TIGHT_OPTS)
    print(f"reference: chaints BDF5 rtol 1e-10 atol 1e-12: t_fall = {ref.t_fall:.9f} s, "
          f"{ref.solver['steps']} steps, {time.perf_counter() - w0:.1f} s", flush=True)

    rows = []
    configs = [
        ("chaints, shipped defaults (BDF2)", "", False),
        ("chaints, recommended options", RECOMMENDED, False),
        (HEADLINE, RECOMMENDED, True),
    ]
    for name, opts, patched in configs:
        tr = run_chaints(case, X0, opts, patched, repeats=ARGS.repeats)
        s = tr.solver
        rows.append(row(name, s["wall_time"], s["steps"], s["function_evals"], s["jacobian_evals"],
                        tr.t_fall, accuracy(ref, tr.time, tr.position[:, -1], tr.t_fall), name))
        print(f"  {name}: {s['wall_time']:.3f} s", flush=True)
    if not ARGS.skip_peers:
        def odeint_best():
            rs = [peers.run_odeint(case, X0, ARGS.t_end) for _ in range(1 if ARGS.quick else 2)]
            return min(rs, key=lambda r: r.wall)
        runs = [("scipy odeint LSODA, banded FD Jacobian", odeint_best)]
        if not ARGS.quick:
            runs.append(("scipy solve_ivp BDF, jac_sparsity",
                         lambda: peers.run_solve_ivp(case, X0, ARGS.t_end)))
        for name, fn in runs:
            print(f"  {name} ...", flush=True)
            r = fn()
            rows.append(row(name, r.wall, r.steps, r.n_f, r.n_jac, r.t_fall,
                            accuracy(ref, r.frame_t, r.tip, r.t_fall), name))
            print(f"    {r.wall:.2f} s, t_fall {r.t_fall:.7f}, {r.extra}", flush=True)
    print_main_table(rows, HEADLINE)
    print()
    for r in rows:
        if r["solver"].startswith("scipy"):
            for c in rows:
                if c["solver"].startswith("chaints"):
                    print(f"speed-up of '{c['solver']}' over '{r['solver']}': "
                          f"{r['wall'] / c['wall']:.1f}x")
    head = next(r for r in rows if r["solver"] == HEADLINE)
    for r in rows:
        if r["solver"].startswith("scipy"):
            target = 10 if "odeint" in r["solver"] else 50
            sp = r["wall"] / head["wall"]
            acc_ok = head["tip_err"] <= r["tip_err"] and head["dt_fall"] <= r["dt_fall"]
            print(f"TARGET >= {target}x over {r['solver'].split(',')[0]}: {sp:.1f}x, "
                  f"accuracy same or better: {acc_ok} -> {'MET' if sp >= target and acc_ok else 'NOT MET'}")
    print(f"t_fall agreement of every solver with the reference: max |dt_fall| / t_fall = "
          f"{max(r['dt_fall'] for r in rows) / ref.t_fall:.2e} (limit 1e-3)")
    return ref


def scaling(case):
    nes = [50, 100, 200] if ARGS.quick else [50, 100, 200, 400]
    res = {}
    for ne in nes:
        c = case.model_copy(update={"n_elements": ne})
        X0, _ = solve_equilibrium(c)
        a = run_chaints(c, X0, RECOMMENDED, patched=True, repeats=ARGS.repeats)
        b = run_chaints(c, X0, "", repeats=1 if ne == 400 else ARGS.repeats)
        res[ne] = (a, b)
        if ne == nes[-1]:
            order = {o: run_chaints(c, X0, RECOMMENDED + " -pc_factor_mat_ordering_type " + o,
                                    patched=True, repeats=ARGS.repeats)
                     for o in ("natural", "rcm", "nd")}
    print()
    print("Per-step cost against NE: A = recommended options + code levers, B = shipped defaults")
    print(f"| {'NE':>4} | {'A steps':>7} | {'A wall s':>8} | {'A ms/step':>9} | {'A vs NE=100':>11} | "
          f"{'B steps':>7} | {'B ms/step':>9} | {'B vs NE=100':>11} | {'t_fall s (A)':>12} |")
    print("|------|---------|----------|-----------|-------------|---------|-----------|"
          "-------------|--------------|")
    per = {}
    for ne in nes:
        a, b = res[ne]
        per[ne] = (a.solver["wall_time"] / a.solver["steps"], b.solver["wall_time"] / b.solver["steps"])
    for ne in nes:
        a, b = res[ne]
        pa, pb = per[ne]
        print(f"| {ne:4d} | {a.solver['steps']:7d} | {a.solver['wall_time']:8.3f} | {1e3 * pa:9.3f} | "
              f"{pa / per[100][0]:11.2f} | {b.solver['steps']:7d} | {1e3 * pb:9.3f} | "
              f"{pb / per[100][1]:11.2f} | {a.t_fall:12.7f} |")
    top = nes[-1]
    if 400 in per:
        q = per[400][0] / per[100][0]
        print(f"TARGET per-step(400) / per-step(100) <= 4.5: {q:.2f} -> {'MET' if q <= 4.5 else 'NOT MET'}")
    print(f"LU ordering at NE = {top} (A): " + ", ".join(
        f"{o}: {1e3 * t.solver['wall_time'] / t.solver['steps']:.3f} ms/step" for o, t in order.items()))
    return per


EVENTS = ["TSStep", "SNESSolve", "TSFunctionEval", "TSJacobianEval", "MatLUFactorSym",
          "MatLUFactorNum", "MatSolve", "KSPSolve", "PCSetUp", "PCApply", "MatSetVCOO",
          "SNESLineSearch", "VecAXPY", "VecMAXPY", "VecNorm", "TSInterpolate"]


def profile(case, X0, opts=RECOMMENDED, patched=True, label=HEADLINE):
    """PETSc event times and a cProfile of the Python callbacks of one T2 run."""
    PETSc.Log.begin()
    snap0 = {e: PETSc.Log.Event(e).getPerfInfo() for e in EVENTS}
    tr = run_chaints(case, X0, opts, patched)
    snap1 = {e: PETSc.Log.Event(e).getPerfInfo() for e in EVENTS}
    W = tr.solver["wall_time"]
    d = {e: (snap1[e]["time"] - snap0[e]["time"], snap1[e]["count"] - snap0[e]["count"]) for e in EVENTS}
    print()
    print(f"Profile of one T2 run ({label}): wall {W:.3f} s, {tr.solver['steps']} steps, "
          f"{tr.solver['snes_iterations']} Newton iterations")
    print(f"| {'PETSc event':<16} | {'count':>6} | {'time s':>7} | {'share':>6} |")
    print("|------------------|--------|---------|--------|")
    for e in EVENTS:
        t, n = d[e]
        if n:
            print(f"| {e:<16} | {n:6d} | {t:7.4f} | {100 * t / W:5.1f}% |")
    fact = d["MatLUFactorNum"][0] + d["MatLUFactorSym"][0]
    solve = d["MatSolve"][0]
    res = d["TSFunctionEval"][0]
    jac = d["TSJacobianEval"][0]
    step = d["TSStep"][0]
    rest = step - fact - solve - res - jac
    glue = W - step
    print(f"shares of the wall: factorisation {100 * fact / W:.1f}%, triangular solves "
          f"{100 * solve / W:.1f}%, Jacobian fill (IJacobian: kernel + COO insert + callback) "
          f"{100 * jac / W:.1f}%, residual (IFunction) {100 * res / W:.1f}%, other TS/SNES work "
          f"inside steps {100 * rest / W:.1f}%, outside steps (monitor: frames, energy ledger, "
          f"extrema; events; setup) {100 * glue / W:.1f}%")
    pr = cProfile.Profile()
    with petsc_options(opts):
        with (levers.all_levers() if patched else _null()):
            pr.enable()
            integrate(case, X0)
            pr.disable()
    st = pstats.Stats(pr)
    tot = sum(v[2] for v in st.stats.values())
    print("cProfile own time by function (inflated by profiling), top 10:")
    items = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:10]
    for (fname, line, func), (cc, nc, tt, ct, _) in items:
        print(f"  {100 * tt / tot:5.1f}%  {nc:6d} calls  {Path(fname).name}:{line}({func})")


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


_ROW = re.compile(r"\s(ok|failed)\s+(\S+)\s+([0-9.]+|-)\s+rank (\d+)")


def sweep_scaling(study=ROOT / "studies" / "n_sweep.yaml", opts: str = ""):
    """Sweep on 1 and 2 MPI ranks: wall times, parallel efficiency, per-rank busy time.

    Needs ``chaints sweep`` (chaints/sweep.py) and the study file; when either
    is missing it says so and measures nothing. Busy time of a rank = sum of
    the walls of the cases it ran, read from the sweep's end-of-run table.
    """
    print()
    exe = ROOT / ".venv" / "bin" / "chaints"
    mpiexec = ROOT / ".venv" / "bin" / "mpiexec"
    ok = subprocess.run([str(exe), "sweep", "--help"], capture_output=True).returncode == 0
    if not ok or not study.exists():
        print(f"sweep scaling: NOT MEASURED (chaints sweep available: {ok}, {study.name} exists: "
              f"{study.exists()})")
        return
    label = f"options '{opts}'" if opts else "shipped defaults"
    print(f"Sweep {study.name} ({label}) on 1 and 2 MPI ranks")
    walls = {}
    for n in (1, 2):
        out = Path(f"/tmp/chaints_bench_sweep_{n}")
        shutil.rmtree(out, ignore_errors=True)
        cmd = [str(mpiexec), "-n", str(n), str(exe), "sweep", str(study), "-o", str(out),
               "--restart", "--no-progress", *opts.split()]
        w0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        walls[n] = time.perf_counter() - w0
        busy: dict[int, float] = {}
        count: dict[int, int] = {}
        status = {"ok": 0, "failed": 0}
        for line in p.stdout.splitlines():
            m = _ROW.search(line)
            if m:
                status[m.group(1)] += 1
                r = int(m.group(4))
                busy[r] = busy.get(r, 0.0) + (float(m.group(3)) if m.group(3) != "-" else 0.0)
                count[r] = count.get(r, 0) + 1
        print(f"  {n} rank(s): wall {walls[n]:.1f} s (mpiexec to exit), exit {p.returncode}, "
              f"cases ok {status['ok']} failed {status['failed']}; busy time per rank: "
              + ", ".join(f"rank {r}: {busy[r]:.1f} s ({count[r]} cases)" for r in sorted(busy)))
        if p.returncode not in (0, 1):
            print("  stderr:", p.stderr.strip()[-500:])
    eff = walls[1] / (2 * walls[2])
    print(f"  parallel efficiency on 2 ranks = wall(1) / (2 wall(2)) = {eff:.2f} (target >= 0.9)")
    return eff


def main(argv=None):
    global ARGS
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="no solve_ivp, NE <= 200, 1 repeat")
    ap.add_argument("--skip-peers", action="store_true", help="chaints only")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--skip-profile", action="store_true")
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--repeats", type=int, default=3, help="chaints runs per timing (min is kept)")
    ap.add_argument("--t-end", type=float, default=0.51, help="end time for every solver (s)")
    ARGS = ap.parse_args(argv)
    if ARGS.quick:
        ARGS.repeats = 1
    case = load_case(T2, {"t_end": ARGS.t_end})
    X0, _ = solve_equilibrium(case)
    main_comparison(case, X0)
    if not ARGS.skip_profile:
        profile(case, X0, "", False, "shipped defaults")
        profile(case, X0, RECOMMENDED, False, "recommended options, shipped code")
        profile(case, X0)
    if not ARGS.skip_scaling:
        scaling(case)
    if not ARGS.skip_sweep:
        sweep_scaling()
        sweep_scaling(opts=RECOMMENDED)


ARGS = None

if __name__ == "__main__":
    main()
