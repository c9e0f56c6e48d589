"""Issue 4 benchmark: chaints against scipy peers on T2, per-step scaling, profile, sweep.

    .venv/bin/python benchmarks/run.py                 # everything (~4-5 min on a quiet 2-core box)
    .venv/bin/python benchmarks/run.py --quick         # no solve_ivp, NE <= 200, 1 repeat
    .venv/bin/python benchmarks/run.py --skip-peers    # chaints only

Everything is timed in this one process, so the ratios are comparable on a
noisy machine; chaints walls are the minimum over ``--repeats`` runs after a
warm-up (numba kernels are cached, the first run still pays the imports).
Times are the integration only (``chaints.solver.problem.integrate`` for chaints,
the ``solve_ivp``/``odeint`` call for the peers); the rest shape is computed
once by ``chaints.solver.equilibrium.solve_equilibrium`` and shared by all.

Accuracy is against a tight chaints run (BDF order 4, rtol 1e-10, atol
1e-12): the largest tip-position distance over the 2000 fps frames up to
t_fall, and |t_fall - t_fall,ref|.

chaints rows: the shipped defaults (``chaints.solver.problem.SOLVER_DEFAULTS`` and
``BDF_DEFAULTS``), and the same code with PETSc's stock BDF settings put
back on the options database (``STOCK``), which shows what the defaults buy.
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
sys.path.insert(0, str(ROOT / "tests"))  # the independent peer: tests/reference/peers.py

from chaints.solver.options import init  # noqa: E402

init([])
from petsc4py import PETSc  # noqa: E402

from chaints.schema.case import load_case  # noqa: E402
from chaints.solver.equilibrium import solve_equilibrium  # noqa: E402
from chaints.solver.problem import integrate  # noqa: E402

from reference import peers  # noqa: E402

T2 = ROOT / "studies" / "paper_T2.yaml"

# PETSc's own values for what chaints.solver.problem's SOLVER_DEFAULTS / BDF_DEFAULTS set:
# TSBDF order 2, TSAdapt basic safety 0.9, KSP GMRES, PC ILU(0) (the default PC of a
# sequential AIJ matrix), whose default ordering is natural. The event options
# (-ts_event_post_event_step, -ts_event_dt_min) are left at chaints' values.
STOCK = (
    "-ts_bdf_order 2 -ts_adapt_safety 0.9 -ksp_type gmres -pc_type ilu "
    "-pc_factor_mat_ordering_type natural"
)
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
TIGHT_OPTS = "-ts_bdf_order 4 -ksp_type preonly -pc_type lu -snes_linesearch_type bt"
HEADLINE = "chaints (shipped defaults)"
STOCK_NAME = "chaints with PETSc's stock BDF2 settings"
ODEINT = "scipy odeint LSODA, banded FD Jacobian"
SOLVE_IVP = "scipy solve_ivp BDF, jac_sparsity"


# --------------------------------------------------------------------------
# PETSc options for one run


def _parse(opts: str) -> list[tuple[str, str]]:
    toks, out, i = opts.split(), [], 0
    while i < len(toks):
        name = toks[i].lstrip("-")
        if i + 1 < len(toks) and not re.match(r"-[A-Za-z]", toks[i + 1]):  # "-1" is a value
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


def run_chaints(case, X0, opts: str = "", repeats: int = 1):
    """Best-of-``repeats`` chaints integration with ``opts`` on top of the shipped defaults."""
    best = None
    for _ in range(repeats):
        with petsc_options(opts):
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


def row(name, wall, cpu, steps, nf, nj, t_fall, acc):
    err, dtf = acc
    return {
        "solver": name,
        "wall": wall,
        "cpu": cpu,
        "steps": steps,
        "F": nf,
        "J": nj,
        "t_fall": t_fall,
        "tip_err": err,
        "dt_fall": dtf,
    }


def print_main_table(rows, base_name):
    print()
    print(
        f"T2 (NE = 100), t_end = {ARGS.t_end} s, rtol 1e-6, atol 1e-8 for all; "
        f"ratios = time / time of '{base_name}'"
    )
    hdr = (
        f"| {'solver':<44} | {'wall s':>7} | {'ratio':>6} | {'CPU s':>7} | {'ratio':>6} | "
        f"{'steps':>5} | {'F evals':>7} | {'J evals':>7} | {'t_fall s':>10} | {'dt_fall s':>9} | "
        f"{'max tip err m':>13} |"
    )
    print(hdr)
    print("|" + "|".join("-" * (len(c)) for c in hdr.split("|")[1:-1]) + "|")
    base = next(r for r in rows if r["solver"] == base_name)
    for r in rows:
        print(
            f"| {r['solver']:<44} | {r['wall']:7.3f} | {r['wall'] / base['wall']:6.1f} | "
            f"{r['cpu']:7.3f} | {r['cpu'] / base['cpu']:6.1f} | {r['steps']:5d} | {r['F']:7d} | "
            f"{r['J']:7d} | {r['t_fall']:10.7f} | {r['dt_fall']:9.2e} | {r['tip_err']:13.2e} |"
        )


# --------------------------------------------------------------------------
# Sections


def _timed_chaints(case, X0, opts):
    c0 = time.process_time()
    tr = run_chaints(case, X0, opts)
    tr.solver["cpu_time"] = time.process_time() - c0
    return tr


def main_comparison(case, X0):
    print(f"rest shape: lowest node y = {X0[:, 1].min():.4f} m")
    print(f"stock options: {STOCK}")
    print("warm-up ...", flush=True)
    run_chaints(case, X0)
    run_chaints(case, X0, STOCK)

    tight = case.model_copy(update=TIGHT)
    w0 = time.perf_counter()
    ref = run_chaints(tight, X0, TIGHT_OPTS)
    print(
        f"reference: chaints BDF4 rtol 1e-10 atol 1e-12, LU, bt line search: t_fall = "
        f"{ref.t_fall:.9f} s, "
        f"{ref.solver['steps']} steps, {time.perf_counter() - w0:.1f} s",
        flush=True,
    )

    configs = [(HEADLINE, ""), (STOCK_NAME, STOCK)]
    best: dict[str, dict] = {}

    def keep(name, wall, cpu, first_row):
        b = best.setdefault(name, first_row)
        b["wall"] = min(b["wall"], wall)
        b["cpu"] = min(b["cpu"], cpu)

    # interleaved rounds: each round runs every chaints configuration and the odeint peer,
    # so that a burst of load on the shared machine hits all of them alike
    n_odeint = 0 if ARGS.skip_peers else (1 if ARGS.quick else 2)
    for rnd in range(max(ARGS.repeats, n_odeint)):
        for name, opts in configs:
            if rnd >= ARGS.repeats:
                continue
            tr = _timed_chaints(case, X0, opts)
            s = tr.solver
            keep(
                name,
                s["wall_time"],
                s["cpu_time"],
                row(
                    name,
                    s["wall_time"],
                    s["cpu_time"],
                    s["steps"],
                    s["function_evals"],
                    s["jacobian_evals"],
                    tr.t_fall,
                    accuracy(ref, tr.time, tr.position[:, -1], tr.t_fall),
                ),
            )
        if rnd < n_odeint:
            r = peers.run_odeint(case, X0, ARGS.t_end)
            keep(
                ODEINT,
                r.wall,
                r.cpu,
                row(
                    ODEINT,
                    r.wall,
                    r.cpu,
                    r.steps,
                    r.n_f,
                    r.n_jac,
                    r.t_fall,
                    accuracy(ref, r.frame_t, r.tip, r.t_fall),
                ),
            )
            print(
                f"  round {rnd + 1}: odeint {r.wall:.2f} s, t_fall {r.t_fall:.7f}, {r.extra}",
                flush=True,
            )
        print(
            f"  round {rnd + 1} (best so far): "
            + ", ".join(
                f"{k} {v['wall']:.3f} s" for k, v in best.items() if k.startswith("chaints")
            ),
            flush=True,
        )
    if not ARGS.skip_peers and not ARGS.quick:
        print("  scipy solve_ivp BDF ...", flush=True)
        r = peers.run_solve_ivp(case, X0, ARGS.t_end)
        keep(
            SOLVE_IVP,
            r.wall,
            r.cpu,
            row(
                SOLVE_IVP,
                r.wall,
                r.cpu,
                r.steps,
                r.n_f,
                r.n_jac,
                r.t_fall,
                accuracy(ref, r.frame_t, r.tip, r.t_fall),
            ),
        )
        print(f"    {r.wall:.2f} s, t_fall {r.t_fall:.7f}, {r.extra}", flush=True)
    rows = list(best.values())
    print_main_table(rows, HEADLINE)
    print()
    head = best[HEADLINE]
    for r in rows:
        if r["solver"].startswith("scipy"):
            for c in rows:
                if c["solver"].startswith("chaints"):
                    print(
                        f"speed-up of '{c['solver']}' over '{r['solver']}': wall "
                        f"{r['wall'] / c['wall']:.1f}x, CPU {r['cpu'] / c['cpu']:.1f}x"
                    )
    st = best[STOCK_NAME]
    print(
        f"what the shipped defaults buy over PETSc's stock BDF2 settings: wall "
        f"{st['wall'] / head['wall']:.1f}x, "
        f"CPU {st['cpu'] / head['cpu']:.1f}x, steps {st['steps']} -> {head['steps']}, "
        f"tip error {st['tip_err']:.1e} -> {head['tip_err']:.1e} m"
    )
    for r in rows:
        if r["solver"].startswith("scipy"):
            target = 10 if "odeint" in r["solver"] else 50
            sp, spc = r["wall"] / head["wall"], r["cpu"] / head["cpu"]
            acc_ok = head["tip_err"] <= r["tip_err"] and head["dt_fall"] <= r["dt_fall"]
            print(
                f"TARGET >= {target}x over {r['solver'].split(',')[0]}: wall {sp:.1f}x, CPU "
                f"{spc:.1f}x, "
                f"accuracy same or better: {acc_ok} -> "
                f"{'MET' if min(sp, spc) >= target and acc_ok else 'NOT MET'}"
            )
    print(
        f"t_fall agreement of every solver with the reference: max |dt_fall| / t_fall = "
        f"{max(r['dt_fall'] for r in rows) / ref.t_fall:.2e} (limit 1e-3)"
    )
    for r in rows:
        if r is not head:
            d = abs(r["t_fall"] - head["t_fall"]) / head["t_fall"]
            print(
                f"  t_fall of '{r['solver']}' vs shipped chaints: relative difference {d:.1e}"
                f"{'  <-- MORE THAN 0.1 %' if d > 1e-3 else ''}"
            )
    return ref


def scaling(case):
    nes = [50, 100, 200] if ARGS.quick else [50, 100, 200, 400]
    res = {}
    for ne in nes:
        c = case.model_copy(update={"n_elements": ne})
        X0, _ = solve_equilibrium(c)
        a = run_chaints(c, X0, "", repeats=ARGS.repeats)
        b = run_chaints(c, X0, STOCK, repeats=1 if ne == 400 else ARGS.repeats)
        res[ne] = (a, b)
        if ne == nes[-1]:
            order = {
                o: run_chaints(c, X0, f"-pc_factor_mat_ordering_type {o}", repeats=ARGS.repeats)
                for o in ("natural", "rcm", "nd")
            }
    print()
    print("Per-step cost against NE: A = shipped defaults, B = PETSc's stock BDF2 settings")
    print(
        f"| {'NE':>4} | {'A steps':>7} | {'A wall s':>8} | {'A ms/step':>9} | "
        f"{'A vs NE=100':>11} | "
        f"{'B steps':>7} | {'B ms/step':>9} | {'B vs NE=100':>11} | {'t_fall s (A)':>12} |"
    )
    print(
        "|------|---------|----------|-----------|-------------|---------|-----------|"
        "-------------|--------------|"
    )
    per = {}
    for ne in nes:
        a, b = res[ne]
        per[ne] = (
            a.solver["wall_time"] / a.solver["steps"],
            b.solver["wall_time"] / b.solver["steps"],
        )
    for ne in nes:
        a, b = res[ne]
        pa, pb = per[ne]
        print(
            f"| {ne:4d} | {a.solver['steps']:7d} | {a.solver['wall_time']:8.3f} | "
            f"{1e3 * pa:9.3f} | "
            f"{pa / per[100][0]:11.2f} | {b.solver['steps']:7d} | {1e3 * pb:9.3f} | "
            f"{pb / per[100][1]:11.2f} | {a.t_fall:12.7f} |"
        )
    top = nes[-1]
    if 400 in per:
        q = per[400][0] / per[100][0]
        print(
            f"TARGET per-step(400) / per-step(100) <= 4.5: {q:.2f} -> "
            f"{'MET' if q <= 4.5 else 'NOT MET'}"
        )
    print(
        f"LU ordering at NE = {top} (A): "
        + ", ".join(
            f"{o}: {1e3 * t.solver['wall_time'] / t.solver['steps']:.3f} ms/step"
            for o, t in order.items()
        )
    )
    return per


EVENTS = [
    "TSStep",
    "SNESSolve",
    "TSFunctionEval",
    "TSJacobianEval",
    "MatLUFactorSym",
    "MatLUFactorNum",
    "MatSolve",
    "KSPSolve",
    "PCSetUp",
    "PCApply",
    "MatSetVCOO",
    "SNESLineSearch",
    "VecAXPY",
    "VecMAXPY",
    "VecNorm",
    "TSInterpolate",
]


def profile(case, X0, opts="", label="shipped defaults"):
    """PETSc event times and a cProfile of the Python callbacks of one T2 run."""
    PETSc.Log.begin()
    snap0 = {e: PETSc.Log.Event(e).getPerfInfo() for e in EVENTS}
    tr = run_chaints(case, X0, opts)
    snap1 = {e: PETSc.Log.Event(e).getPerfInfo() for e in EVENTS}
    W = tr.solver["wall_time"]
    d = {
        e: (snap1[e]["time"] - snap0[e]["time"], snap1[e]["count"] - snap0[e]["count"])
        for e in EVENTS
    }
    print()
    print(
        f"Profile of one T2 run ({label}): wall {W:.3f} s, {tr.solver['steps']} steps, "
        f"{tr.solver['snes_iterations']} Newton iterations"
    )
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
    print(
        f"shares of the wall: factorisation {100 * fact / W:.1f}%, triangular solves "
        f"{100 * solve / W:.1f}%, Jacobian fill (IJacobian: kernel + COO insert + callback) "
        f"{100 * jac / W:.1f}%, residual (IFunction) {100 * res / W:.1f}%, other TS/SNES work "
        f"inside steps {100 * rest / W:.1f}%, outside steps (monitor: frames, energy ledger, "
        f"extrema; events; setup) {100 * glue / W:.1f}%"
    )
    pr = cProfile.Profile()
    with petsc_options(opts):
        pr.enable()
        integrate(case, X0)
        pr.disable()
    st = pstats.Stats(pr)
    tot = sum(v[2] for v in st.stats.values())
    print("cProfile own time by function (inflated by profiling), top 10:")
    items = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:10]
    for (fname, line, func), (_cc, nc, tt, _ct, _) in items:
        print(f"  {100 * tt / tot:5.1f}%  {nc:6d} calls  {Path(fname).name}:{line}({func})")


_ROW = re.compile(r"^(.*?)\s+(ok|failed)\s+(\S+)\s+([0-9.]+|-)\s+rank (\d+)")


def sweep_scaling(
    study=ROOT / "studies" / "n_sweep.yaml", opts: str = "", control: float | None = None
):
    """Sweep on 1 and 2 MPI ranks: wall times, parallel efficiency, per-rank busy time.

    Needs ``chaints sweep`` (chaints/parallel/sweep.py) and the study file; when either
    is missing it says so and measures nothing. Busy time of a rank = sum of
    the walls of the cases it ran, read from the sweep's end-of-run table.
    """
    print()
    exe = ROOT / ".venv" / "bin" / "chaints"
    mpiexec = ROOT / ".venv" / "bin" / "mpiexec"
    ok = subprocess.run([str(exe), "sweep", "--help"], capture_output=True).returncode == 0
    if not ok or not study.exists():
        print(
            f"sweep scaling: NOT MEASURED (chaints sweep available: {ok}, {study.name} exists: "
            f"{study.exists()})"
        )
        return
    label = f"options '{opts}'" if opts else "shipped defaults"
    print(f"Sweep {study.name} ({label}) on 1 and 2 MPI ranks")
    walls = {}
    busy_all = {}
    falls: dict[str, float] = {}
    for n in (1, 2):
        out = Path(f"/tmp/chaints_bench_sweep_{n}")
        shutil.rmtree(out, ignore_errors=True)
        cmd = [
            str(mpiexec),
            "-n",
            str(n),
            str(exe),
            "sweep",
            str(study),
            "-o",
            str(out),
            "--restart",
            "--no-progress",
            *opts.split(),
        ]
        load = os.getloadavg()[0]
        w0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        walls[n] = time.perf_counter() - w0
        busy: dict[int, float] = {}
        fall: dict[str, float] = {}
        count: dict[int, int] = {}
        status = {"ok": 0, "failed": 0}
        for line in p.stdout.splitlines():
            m = _ROW.search(line)
            if m:
                status[m.group(2)] += 1
                fall[m.group(1).strip()] = float(m.group(3)) if m.group(3) != "nan" else math.nan
                r = int(m.group(5))
                busy[r] = busy.get(r, 0.0) + (float(m.group(4)) if m.group(4) != "-" else 0.0)
                count[r] = count.get(r, 0) + 1
        busy_all[n] = busy
        print(
            f"  {n} rank(s): load average before {load:.1f}; wall {walls[n]:.1f} s (mpiexec "
            f"to exit), exit {p.returncode}, "
            f"cases ok {status['ok']} failed {status['failed']}; busy time per rank: "
            + ", ".join(f"rank {r}: {busy[r]:.1f} s ({count[r]} cases)" for r in sorted(busy))
        )
        if p.returncode not in (0, 1):
            print("  stderr:", p.stderr.strip()[-500:])
        if n == 1:
            falls = fall
    eff = walls[1] / (2 * walls[2])
    print(f"  parallel efficiency on 2 ranks = wall(1) / (2 wall(2)) = {eff:.2f} (target >= 0.9)")
    if control:
        print(
            f"  bound from the core-sharing control: 1 / slowdown = {1 / control:.2f} "
            f"(what two independent processes reach on this machine now)"
        )
    b1, b2 = sum(busy_all[1].values()), busy_all[2]
    if b1 and b2:
        print(
            f"  decomposition: load balance mean/max busy on 2 ranks = "
            f"{np.mean(list(b2.values())) / max(b2.values()):.2f}; per-case slowdown from sharing "
            f"the cores = busy(2 ranks, summed) / busy(1 rank) = {sum(b2.values()) / b1:.2f}; "
            f"outside cases (start-up, imports, dataset) on 1 rank: {walls[1] - b1:.1f} s"
        )
    return walls, falls


def core_sharing_control(n_runs: int = 2):
    """Control for the sweep: the same T2 case as 1 process, then as 2 concurrent processes.

    If two independent processes already slow each other down, no scheduler
    can reach a wall-clock efficiency of 0.9 on this machine at this moment.
    """
    exe = ROOT / ".venv" / "bin" / "chaints"
    out = Path("/tmp/chaints_bench_ctrl")
    out.mkdir(exist_ok=True)

    def launch(k):
        return subprocess.Popen(
            [str(exe), "run", str(T2), "-o", str(out / f"t2_{k}.h5"), "--force", "--json"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )

    def wall_of(p):
        import json

        txt = p.communicate()[0]
        return json.loads(txt.strip().splitlines()[-1])["solver"]["wall_time"]

    alone = min(wall_of(launch(0)) for _ in range(n_runs))
    pair = []
    for _ in range(n_runs):
        ps = [launch(1), launch(2)]
        pair.append(max(wall_of(p) for p in ps))
    together = min(pair)
    print()
    print(
        f"core-sharing control (T2, shipped defaults, load average {os.getloadavg()[0]:.1f}): "
        f"1 process {alone:.2f} s, 2 concurrent processes {together:.2f} s each -> "
        f"slowdown {together / alone:.2f} (1.00 = two free cores)"
    )
    return together / alone


def main(argv=None):
    global ARGS
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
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
        profile(case, X0)
    if not ARGS.skip_scaling:
        scaling(case)
    if not ARGS.skip_sweep:
        ctrl = core_sharing_control()
        sweep_scaling(control=ctrl)


ARGS = None

if __name__ == "__main__":
    main()
