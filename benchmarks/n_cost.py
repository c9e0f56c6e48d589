"""Issue 13 benchmark: what a dissipation exponent n < 1 costs, and which solver levers help.

    .venv/bin/python benchmarks/n_cost.py                     # targets, odeint peer, sweep
    .venv/bin/python benchmarks/n_cost.py --cases T2 --ns 1,0.5 --skip-peer --skip-sweep
    .venv/bin/python benchmarks/n_cost.py --no-accuracy --skip-peer   # walls and the sweep only
    .venv/bin/python benchmarks/n_cost.py --levers            # every lever on T2/T4/T5 x n
    .venv/bin/python benchmarks/n_cost.py --levers --cases T2 --ns 0 --only shipped,BDF3,dsp

Everything is timed in this one process and shown as ratios to a run of the
same process (the machine is shared and noisy: walls of different runs of the
script do not compare). Walls are ``chaints.solver.problem.integrate`` only (the rest
shape, ``chaints.solver.equilibrium.solve_equilibrium``, is computed once per case and
shared), after one warm-up run that pays the imports and the numba cache.

The *tight run* of a case is the same case with rtol 1e-10 and atol 1e-12
(``Case.replace``) and otherwise the shipped options; it is the reference of the
accuracy columns: the tip error is the largest distance between the run's tip
and the tight run's at the frames t <= t_fall of the tight run, dt_fall rel is
|t_fall - t_fall,tight| / t_fall,tight. A tight run that fails says why in its
row and leaves the accuracy columns empty. It is capped at ``--tight-max-wall``.

Default mode (the targets of the issue), every case of studies/n_sweep.yaml
(n 0, 0.25, 0.5, 0.75, 1 x openings T2 0.045, T4 0.087, T5 0.128 m; t_end 1.0 s,
NE 100) with the shipped defaults, best of ``--repeats`` walls (rounds over all
cases, so that a burst of load hits all alike):

1. the targets table: steps, rejections, SNES failures, Newton iterations,
   wall, wall / wall(n = 1, same opening) (target <= 3), tip error (target
   <= 1e-7 m), dt_fall rel (target <= 1e-6), the tight run's steps and wall;
   then the worst of each column against its target. ``--cases`` and ``--ns``
   restrict it (n = 1 always runs: it is the ratio's base);
2. the peer (``--skip-peer``): ``tests/reference/peers.py``'s ``run_odeint`` (scipy LSODA)
   on T2 at n = 0.5, its wall over chaints' on the same case, and chaints'
   wall at n = 0.5 over n = 1. Its first step h0 = 1e-6 fails at t = 0 for
   n < 1; the script says so and reruns it with LSODA's own first step;
3. the sweep (``--skip-sweep``): ``mpiexec -n 2 chaints sweep
   studies/n_sweep.yaml`` into a temporary folder (removed after), its wall
   (target <= 8 s) against the ideal, the sum of the table's case walls / 2
   (and the sum of the sweep's own case walls / 2, which also count the rest
   shape, metrics and files).

``--levers``: for each of ``--cases`` (T2, T4, T5) x ``--ns`` (0, 0.5, 1) at
``--t-end`` (0.7 s, the issue's table) every lever of :data:`LEVERS` (PETSc
options on top of the shipped ones, or case changes) against the shipped
defaults of the same case (always run: the ratios' base): steps, rejections,
SNES failures, Newton iterations, wall, wall / wall(shipped), tip error and
dt_fall rel against the case's tight run (one per case, shared by its levers),
and the largest relative deviation of the phase metrics (``chaints.model.metrics``)
from the tight run's, with the metric's name: for the model-changing lever
(eps 1e-2) that is the size of the change; ``energy_error`` is left out, a
solver residual near zero in the tight run. The shipped row is the floor of
that column: a_tip_max, a peak sampled at the accepted steps, already moves by
up to 150 % between solver settings at n = 0.5. Every run is capped at
``--max-wall`` (case ``max_wall``), so a hopeless lever ends as failed with its
reason in the row. ``--only`` picks levers by name (or a name's first words:
``BDF2``, ``ARKIMEX``).

Durations (2-core shared box, chaints working tree of this date; measured on
parts, the rest scaled):

* default mode, ``--repeats 1``: about 4 min -- shipped runs 45 s (+45 s per
  extra repeat), tight runs 1.5-2 min (20-25 s each at n = 0), the odeint
  peer 25-40 s, the sweep 40 s. ``--no-accuracy --skip-peer``: about 1.5 min;
* ``--levers``: about 15-20 min -- one n = 0 case 4-5 min (its tight run
  20 s; ROSW hits the 60 s cap), one n = 0.5 case 1 min, one n = 1 case 12 s.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the independent peer: tests/reference/peers.py

from chaints.solver.options import init  # noqa: E402

init([])

from benchmarks.run import _ROW, accuracy, petsc_options  # noqa: E402
from benchmarks.step_diagnosis import OPENINGS  # noqa: E402
from chaints.model import metrics  # noqa: E402
from chaints.schema.case import Case, load_case  # noqa: E402
from chaints.schema.study import load_study  # noqa: E402
from chaints.solver.equilibrium import solve_equilibrium  # noqa: E402
from chaints.solver.problem import integrate  # noqa: E402

from reference import peers  # noqa: E402

STUDY = ROOT / "studies" / "n_sweep.yaml"
BASE_CASE = ROOT / "studies" / "paper_T2.yaml"  # the levers' cases: this with the opening
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
TARGET_RATIO, TARGET_TIP, TARGET_FALL, TARGET_SWEEP = 3.0, 1e-7, 1e-6, 8.0
PEER_CASE = ("T2", 0.5)
ODEINT_NAME = "scipy odeint LSODA, banded FD Jacobian"
# a solver residual: ~1e-10 in the tight run, so its relative deviation says nothing
NOT_COMPARED = {"energy_error"}


@dataclass(frozen=True)
class Lever:
    """A change to the shipped solver: PETSc options on top of the defaults, or case changes."""

    name: str
    opts: str = ""
    changes: dict[str, Any] = field(default_factory=dict)
    max_wall: float | None = None  # a cap below --max-wall


LEVERS = [
    Lever("shipped"),
    Lever("no line search", "-snes_linesearch_type none"),  # the previous default
    Lever("l2 line search", "-snes_linesearch_type l2"),
    Lever("BDF4", "-ts_bdf_order 4"),
    Lever("BDF3", "-ts_bdf_order 3"),
    Lever("BDF2 (A-stable)", "-ts_bdf_order 2"),
    Lever("safety 0.4", "-ts_adapt_safety 0.4"),
    Lever("SNES max_it 6", "-snes_max_it 6"),
    Lever("dsp adapt", "-ts_adapt_type dsp"),
    Lever("inf-norm error", "-ts_adapt_wnormtype infinity"),
    Lever("velocity atol 1e-6", changes={"atol_velocity": 1e-6}),
    Lever(
        "ARKIMEX 4 (fully implicit)",
        "-ts_type arkimex -ts_arkimex_type 4 -ts_arkimex_fully_implicit",
        max_wall=60,
    ),
    Lever("ROSW ra34pw2", "-ts_type rosw -ts_rosw_type ra34pw2", max_wall=60),
    Lever("eps 1e-2 (model change)", changes={"eps": 0.01}),
]


# --------------------------------------------------------------------------
# Runs


@dataclass
class Run:
    """One integration: the trajectory when it ended ok, else the status and reason only."""

    status: str
    reason: str
    solver: dict[str, Any]
    traj: Any = None
    case: Case | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def wall(self) -> float:
        return float(self.solver.get("wall_time", math.nan))


def _why(err: BaseException) -> str:
    """The innermost cause's last line: PETSc's own message under petsc4py's 'error code N'."""
    while err.__cause__ is not None:
        err = err.__cause__
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    return f"{type(err).__name__}: {lines[-1].removeprefix('[0] ') if lines else ''}"


def run(case: Case, X0: np.ndarray, opts: str = "") -> Run:
    """``integrate`` with ``opts`` on top of the shipped options; a raise becomes a failed Run."""
    try:
        with petsc_options(opts):
            tr = integrate(case, X0)
    except Exception as err:  # e.g. a TS type without interpolation, raised from the monitor
        return Run("error", _why(err), {})
    return Run(tr.status, tr.reason, tr.solver, tr if tr.status == "ok" else None, case)


def keep_best(best: Run | None, new: Run) -> Run:
    """The ok run of the smaller wall; a failure is kept (it is what the row must say)."""
    if best is None or not new.ok:
        return new
    return best if not best.ok or best.wall <= new.wall else new


def tight_run(case: Case, X0: np.ndarray, max_wall: float | None) -> Run:
    return run(case.replace(**TIGHT, max_wall=max_wall), X0)


def errors(r: Run, ref: Run | None) -> tuple[float, float]:
    """(tip error m, |dt_fall| / t_fall) of ``r`` against the tight run; NaN without one."""
    if ref is None or not ref.ok or not r.ok:
        return math.nan, math.nan
    tr = r.traj
    err, dtf = accuracy(ref.traj, tr.time, tr.position[:, -1], tr.t_fall)
    return err, dtf / ref.traj.t_fall


def case_metrics(r: Run) -> dict[str, float]:
    """The phase metrics as ``chaints.solver.run.run_case`` computes them."""
    tr = r.traj
    return metrics.compute(r.case, tr, metrics.frame_energies(r.case, tr), metrics.wave_front(tr))


def metric_deviation(m: dict[str, float], ref: dict[str, float]) -> tuple[float, str]:
    """max |m - m_ref| / max(|m_ref|, tiny) over the metrics finite in both, and its name."""
    dev = {
        k: abs(m[k] - ref[k]) / max(abs(ref[k]), np.finfo(float).tiny)
        for k in ref
        if k not in NOT_COMPARED and math.isfinite(m[k]) and math.isfinite(ref[k])
    }
    if not dev:
        return math.nan, ""
    worst = max(dev, key=dev.get)
    return dev[worst], worst


class RestShapes:
    """solve_equilibrium once per case key (the rest shape does not change with the solver)."""

    def __init__(self) -> None:
        self._X0: dict[tuple, np.ndarray] = {}

    def __call__(self, key: tuple, case: Case) -> np.ndarray:
        if key not in self._X0:
            self._X0[key] = solve_equilibrium(case)[0]
        return self._X0[key]


# --------------------------------------------------------------------------
# Tables


def _align(spec: str) -> str:
    return "<" if spec == "" else ">"  # text left, numbers right


class Table:
    """A markdown table printed row by row (long runs: every row shows when it is done)."""

    def __init__(self, columns: list[tuple[str, int, str]]) -> None:
        self.columns = columns  # (header, width, format spec)

    def header(self) -> None:
        print("| " + " | ".join(f"{h:{_align(s)}{w}}" for h, w, s in self.columns) + " |")
        print("|" + "|".join("-" * (w + 2) for _, w, _ in self.columns) + "|", flush=True)

    def _cells(self, values: list[Any]) -> list[str]:
        out = []
        for (_, w, spec), v in zip(self.columns, values, strict=False):
            blank = isinstance(v, float) and not math.isfinite(v)
            out.append(f"{'-':>{w}}" if blank else f"{v:{_align(spec)}{w}{spec}}")
        return out

    def row(self, values: list[Any], note: str = "") -> None:
        print(
            "| " + " | ".join(self._cells(values)) + " |" + (f" {note}" if note else ""), flush=True
        )

    def failed(self, lead: list[Any], r: Run, note: str = "") -> None:
        """The leading cells, then the run's status and reason across the other columns."""
        width = sum(w + 3 for _, w, _ in self.columns[len(lead) :]) - 3
        text = f"{r.status}: {r.reason}"
        cells = self._cells(lead) + [f"{text:<{width}}"]
        print("| " + " | ".join(cells) + " |" + (f" {note}" if note else ""), flush=True)


def stats(r: Run) -> list[Any]:
    s = r.solver
    return [s["steps"], s["rejected_steps"], s["snes_failures"], s["snes_iterations"], r.wall]


RUN_COLUMNS = [
    ("steps", 6, "d"),
    ("rej", 5, "d"),
    ("SNES f", 6, "d"),
    ("Newton", 7, "d"),
    ("wall s", 7, ".2f"),
]


def tight_note(ref: Run | None) -> str:
    return f"tight run {ref.status}: {ref.reason}" if ref is not None and not ref.ok else ""


def warm_up(case: Case, X0: np.ndarray) -> None:
    """One n = 1 run that pays the imports and the numba cache before anything is timed."""
    print("warm-up ...", flush=True)
    run(case.replace(n=1.0), X0)


# --------------------------------------------------------------------------
# Default mode: the targets


def study_cases(labels: list[str], ns: list[float] | None) -> dict[tuple[str, float], Case]:
    """The cases of n_sweep.yaml keyed (opening label, n), restricted (``ns`` None: all);
    n = 1 is always kept, the base of the ratios."""
    name = {v: k for k, v in OPENINGS.items()}
    out = {}
    for sc in load_study(STUDY).cases:
        key = (name[sc.case.opening], float(sc.case.n))
        if key[0] in labels and (ns is None or key[1] in ns or key[1] == 1.0):
            out[key] = sc.case
    return dict(sorted(out.items(), key=lambda kv: (labels.index(kv[0][0]), kv[0][1])))


def shipped_runs(cases: dict, X0s: RestShapes, repeats: int) -> dict[tuple, Run]:
    """Best of ``repeats`` in rounds over all cases, after one warm-up run."""
    first = next(iter(cases))
    warm_up(cases[first], X0s(first, cases[first]))
    best: dict[tuple, Run] = {}
    for rnd in range(repeats):
        for key, case in cases.items():
            best[key] = keep_best(best.get(key), run(case, X0s(key, case)))
        total = sum(r.wall for r in best.values() if r.ok)
        print(f"  round {rnd + 1}: sum of best walls {total:.1f} s", flush=True)
    return best


def targets(args) -> dict[tuple, Run]:
    cases = study_cases(args.cases or list(OPENINGS), args.ns)
    X0s = RestShapes()
    best = shipped_runs(cases, X0s, args.repeats)
    print()
    print(
        f"{STUDY.name} (t_end {next(iter(cases.values())).t_end:g} s, NE 100), shipped defaults, "
        f"best of {args.repeats}; ratio = wall / wall(n = 1, same opening); accuracy against "
        "the tight run (rtol 1e-10, atol 1e-12)"
        + (" -- skipped (--no-accuracy)" if args.no_accuracy else "")
    )
    table = Table(
        [("open", 4, ""), ("n", 4, "g"), *RUN_COLUMNS, ("ratio", 5, ".2f")]
        + [("tip err m", 9, ".1e"), ("dt_fall rel", 11, ".1e")]
        + [("tight steps", 11, "d"), ("tight wall s", 12, ".1f")]
    )
    table.header()
    worst = {"ratio": 0.0, "tip": 0.0, "fall": 0.0}
    for key, r in best.items():
        lead = [key[0], key[1]]
        ref = (
            None
            if args.no_accuracy
            else tight_run(cases[key], X0s(key, cases[key]), args.tight_max_wall)
        )
        if not r.ok:
            table.failed(lead, r, tight_note(ref))
            continue
        base = best[(key[0], 1.0)]
        ratio = r.wall / base.wall if base.ok else math.nan
        tip, fall = errors(r, ref)
        tight = [ref.solver.get("steps", 0), ref.wall] if ref is not None else [math.nan] * 2
        table.row(lead + stats(r) + [ratio, tip, fall] + tight, tight_note(ref))
        for k, v in (("ratio", ratio), ("tip", tip), ("fall", fall)):
            worst[k] = max(worst[k], v) if math.isfinite(v) else worst[k]
    for what, k, target in (
        ("wall / wall(n = 1)", "ratio", TARGET_RATIO),
        ("tip error m", "tip", TARGET_TIP),
        ("|dt_fall| / t_fall", "fall", TARGET_FALL),
    ):
        if k != "ratio" and args.no_accuracy:
            continue
        v = worst[k]
        print(
            f"TARGET worst {what} <= {target:g}: {v:.3g} -> {'MET' if v <= target else 'NOT MET'}"
        )
    return best


ODEINT_OK = "Integration successful."


@contextmanager
def lsoda_first_step():
    """odeint with LSODA's own first step (h0 = 0) inside ``peers.run_odeint``.

    Its h0 = 1e-6 fails at once for n < 1 ("Repeated convergence failures" at
    t = 0 on T2 at n = 0.75 and 0.5); h0 = 1e-8 or 0 go through.
    """
    orig = peers.odeint
    peers.odeint = lambda *a, **kw: orig(*a, **{**kw, "h0": 0.0})
    try:
        yield
    finally:
        peers.odeint = orig


def peer(best: dict[tuple, Run]) -> None:
    """scipy odeint on T2 at n = 0.5 against chaints' walls of this process."""
    cases = study_cases([PEER_CASE[0]], [PEER_CASE[1]])
    X0s = RestShapes()
    walls, falls = {}, {}
    for key, case in cases.items():  # from the table if it ran them, else now
        r = best.get(key) or run(case, X0s(key, case))
        walls[key[1]] = r.wall if r.ok else math.nan
        falls[key[1]] = r.traj.t_fall if r.ok else math.nan
    case = cases[PEER_CASE]
    X0 = X0s(PEER_CASE, case)
    print(f"\nodeint peer ({ODEINT_NAME}) on {PEER_CASE[0]}, n = {PEER_CASE[1]:g} ...", flush=True)
    with warnings.catch_warnings():  # its ODEintWarning: the message is printed below
        warnings.simplefilter("ignore")
        p = peers.run_odeint(case, X0, case.t_end)
    if p.extra["message"] != ODEINT_OK:
        print(f"  as shipped (h0 = 1e-6): {p.extra['message']} after {p.wall:.2f} s")
        print("  again with LSODA's own first step (h0 = 0) ...", flush=True)
        with lsoda_first_step():
            p = peers.run_odeint(case, X0, case.t_end)
    c05, c1 = walls[PEER_CASE[1]], walls[1.0]
    if p.extra["message"] != ODEINT_OK:
        print(f"odeint failed: {p.extra['message']} after {p.wall:.2f} s")
    else:
        print(
            f"odeint wall {p.wall:.2f} s ({p.steps} steps, t_fall {p.t_fall:.7f} s); chaints "
            f"{c05:.2f} s (t_fall {falls[PEER_CASE[1]]:.7f} s): odeint / chaints = "
            f"{p.wall / c05:.1f}"
        )
    print(f"chaints(n = {PEER_CASE[1]:g}) / chaints(n = 1) on {PEER_CASE[0]} = {c05 / c1:.2f}")


def sweep(best: dict[tuple, Run]) -> None:
    """The whole study on 2 MPI ranks, as a user runs it, against the ideal of perfect sharing."""
    exe, mpiexec = ROOT / ".venv" / "bin" / "chaints", ROOT / ".venv" / "bin" / "mpiexec"
    out = Path(tempfile.mkdtemp(prefix="chaints_n_cost_"))
    cmd = [str(mpiexec), "-n", "2", str(exe), "sweep", str(STUDY), "-o", str(out), "--no-progress"]
    shown = f"mpiexec -n 2 chaints sweep {STUDY.relative_to(ROOT)} -o <temporary folder>"
    print(f"\nsweep: {shown} (load average {os.getloadavg()[0]:.1f}) ...", flush=True)
    try:
        w0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        wall = time.perf_counter() - w0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    busy: dict[int, float] = {}
    status = {"ok": 0, "failed": 0}
    for line in p.stdout.splitlines():
        if m := _ROW.search(line):
            status[m.group(2)] += 1
            rank = int(m.group(5))
            busy[rank] = busy.get(rank, 0.0) + (float(m.group(4)) if m.group(4) != "-" else 0.0)
    print(
        f"sweep wall {wall:.1f} s (mpiexec to exit, exit {p.returncode}; cases ok {status['ok']}, "
        f"failed {status['failed']}); TARGET <= {TARGET_SWEEP:g} s: "
        f"{'MET' if wall <= TARGET_SWEEP else 'NOT MET'}"
    )
    if p.returncode not in (0, 1):
        print("  stderr:", p.stderr.strip()[-500:])
    n_cases = len(load_study(STUDY).cases)
    if len(best) == n_cases and all(r.ok for r in best.values()):
        ideal = sum(r.wall for r in best.values()) / 2
        print(
            f"  ideal = sum of the table's case walls / 2 = {ideal:.1f} s: "
            f"wall / ideal {wall / ideal:.2f}"
        )
    else:
        print(f"  ideal from the table: not available (it ran {len(best)} of {n_cases} cases ok)")
    if busy:
        print(
            f"  the sweep's own case walls (rest shape, metrics, file too): sum / 2 = "
            f"{sum(busy.values()) / 2:.1f} s; per rank "
            + ", ".join(f"rank {k}: {v:.1f} s" for k, v in sorted(busy.items()))
        )


# --------------------------------------------------------------------------
# --levers


def pick_levers(only: str | None) -> list[Lever]:
    """``--only`` names (or a name's first words), case-insensitive; "shipped" always runs."""
    if not only:
        return LEVERS
    toks = [t.strip().lower() for t in only.split(",") if t.strip()]

    def hit(lv: Lever, tok: str) -> bool:
        name = lv.name.lower()
        return name == tok or name.startswith(tok + " ")

    for tok in toks:
        if not any(hit(lv, tok) for lv in LEVERS):
            sys.exit(f"--only: no lever {tok!r}; levers: " + ", ".join(lv.name for lv in LEVERS))
    return [lv for lv in LEVERS if lv.name == "shipped" or any(hit(lv, t) for t in toks)]


def lever_case(case: Case, lv: Lever, max_wall: float) -> Case:
    cap = min(max_wall, lv.max_wall) if lv.max_wall else max_wall
    return case.replace(**lv.changes, max_wall=cap)


def levers(args) -> None:
    chosen = pick_levers(args.only)
    labels, ns = args.cases or ["T2", "T4", "T5"], args.ns or [0.0, 0.5, 1.0]
    print(
        f"levers on {', '.join(labels)} x n = {', '.join(f'{n:g}' for n in ns)}, t_end "
        f"{args.t_end:g} s, NE 100, each run capped at {args.max_wall:g} s; ratio = wall / "
        "wall(shipped, same case); accuracy and metric deviation against the case's tight run"
    )
    table = Table(
        [("case", 4, ""), ("n", 4, "g"), ("lever", 26, ""), *RUN_COLUMNS, ("ratio", 5, ".2f")]
        + [("tip err m", 9, ".1e"), ("dt_fall rel", 11, ".1e"), ("metric dev", 10, ".1e")]
        + [("worst metric", 20, "")]
    )
    cases = [
        (label, n, load_case(BASE_CASE, {"opening": OPENINGS[label], "n": n, "t_end": args.t_end}))
        for label in labels
        for n in ns
    ]
    X0s = RestShapes()
    warm_up(cases[0][2], X0s(cases[0][:2], cases[0][2]))
    for label, n, case in cases:
        X0 = X0s((label, n), case)
        ref = None if args.no_accuracy else tight_run(case, X0, args.tight_max_wall)
        done = "none" if ref is None else f"{ref.solver.get('steps', 0)} steps, {ref.wall:.1f} s"
        print(f"\n{label}, n = {n:g}: tight run {done} {tight_note(ref)}".rstrip(), flush=True)
        table.header()
        ref_metrics = case_metrics(ref) if ref is not None and ref.ok else None
        base = None
        for lv in chosen:
            lead = [label, n, lv.name]
            missing = [k for k in lv.changes if k not in Case.model_fields]
            if missing:  # a lever for a key chaints does not have yet
                table.failed(lead, Run("skipped", f"Case has no field {', '.join(missing)}", {}))
                continue
            r = run(lever_case(case, lv, args.max_wall), X0, lv.opts)
            base = r if lv.name == "shipped" else base
            if not r.ok:
                table.failed(lead, r)
                continue
            ratio = r.wall / base.wall if base is not None and base.ok else math.nan
            dev, worst = (
                metric_deviation(case_metrics(r), ref_metrics) if ref_metrics else (math.nan, "")
            )
            table.row(lead + stats(r) + [ratio, *errors(r, ref), dev, worst])


# --------------------------------------------------------------------------


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--levers", action="store_true", help="the lever table instead of targets")
    ap.add_argument(
        "--cases", type=lambda s: s.split(","), help="openings, e.g. T2,T4 (default all)"
    )
    ap.add_argument("--ns", type=floats, help="exponents (default: the study's; levers 0,0.5,1)")
    ap.add_argument("--repeats", type=int, default=1, help="targets: best of this many walls")
    ap.add_argument("--no-accuracy", action="store_true", help="no tight runs")
    ap.add_argument("--tight-max-wall", type=float, default=600.0, help="cap of a tight run (s)")
    ap.add_argument("--skip-peer", action="store_true", help="targets: no odeint")
    ap.add_argument("--skip-sweep", action="store_true", help="targets: no mpiexec sweep")
    ap.add_argument("--only", help="levers: comma-separated lever names (shipped always runs)")
    ap.add_argument("--t-end", type=float, default=0.7, help="levers: end time (s)")
    ap.add_argument("--max-wall", type=float, default=60.0, help="levers: cap of each run (s)")
    args = ap.parse_args(argv)
    for label in args.cases or []:
        if label not in OPENINGS:
            ap.error(f"--cases: {label!r} is not one of {', '.join(OPENINGS)}")
    t0 = time.perf_counter()
    if args.levers:
        levers(args)
    else:
        best = targets(args)
        if not args.skip_peer:
            peer(best)
        if not args.skip_sweep:
            sweep(best)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
