"""How tight must rtol be for the stored element tension and ``tension_max`` to be good to 1 %?

    .venv/bin/python benchmarks/tension_accuracy.py                   # T2, T4, T5 (~15 s)
    .venv/bin/python benchmarks/tension_accuracy.py --cases T2 --t-end 0.55 --rtols 1e-6,1e-8

For each paper case (studies/paper_T*.yaml, NE = 100, 2000 fps, ``t_end``
shortened to 0.6 s by default: the peak is at the whip, t ~ 0.49-0.50 s) the
case is run with the shipped solver defaults at each rtol and once at the
reference rtol (1e-10), always with atol = rtol / 100, the ratio of the case
defaults (rtol 1e-6, atol 1e-8). Against the reference it prints:

- ``tension_max``: relative error of the metric (peak support force |F_O|,
  taken over step ends and frames);
- ``global``: max over frames and elements of |N - N_ref| / max |N_ref|, with
  N = ``elements/tension`` (frames are the same 2000 fps grid in every run),
  and the time of the frame where it occurs;
- ``frame max``: worst frame of |max_e N - max_e N_ref| / max_e N_ref, and the
  time of that frame;
- ``peak``: relative error of the peak element tension max over frames and
  elements of N.

Then, per quantity, the largest rtol at which it is good to 1 % in every case
(and at every tighter rtol). Wall is ``run_case``'s wall time (equilibrium,
integration, metrics, file); steps are accepted TS steps.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from chaints.solver import options  # noqa: E402

options.init([])
from chaints.schema.case import load_case  # noqa: E402
from chaints.solver.run import run_case  # noqa: E402
from chaints.store import casefile  # noqa: E402

QUANTITIES = ("tension_max", "global", "frame max", "peak")
GOOD = 0.01


def run(name: str, rtol: float, t_end: float, out: Path) -> dict:
    """One run of ``studies/paper_<name>.yaml`` at ``rtol`` (atol = rtol / 100)."""
    case = load_case(ROOT / "studies" / f"paper_{name}.yaml").replace(
        rtol=rtol, atol=rtol / 100, t_end=t_end
    )
    path = out / f"{name}_{rtol:g}.h5"
    res = run_case(case, path)
    if res.status != "ok":
        raise RuntimeError(f"{name} rtol {rtol:g}: {res.status}: {res.reason}")
    arr = casefile.read_arrays(path, ["t", "elements/tension"])
    return {
        "steps": res.solver["steps"],
        "wall": res.solver["wall_time"],
        "tension_max": casefile.read_summary(path)["metrics"]["tension_max"],
        "time": arr["t"],
        "N": arr["elements/tension"],
    }


def errors(r: dict, ref: dict) -> dict[str, float]:
    """Relative errors of ``r`` against ``ref`` (module docstring) and the worst frame's time."""
    if r["time"].shape != ref["time"].shape or not np.allclose(r["time"], ref["time"], atol=1e-9):
        raise RuntimeError("frame times differ from the reference")
    N, Nr = r["N"], ref["N"]
    fmax, fmax_ref = N.max(axis=1), Nr.max(axis=1)
    per_frame = np.abs(fmax - fmax_ref) / np.abs(fmax_ref)
    worst = int(per_frame.argmax())
    diff = np.abs(N - Nr)
    return {
        "tension_max": abs(r["tension_max"] / ref["tension_max"] - 1),
        "global": float(diff.max() / np.abs(Nr).max()),
        "t_global": float(ref["time"][np.unravel_index(diff.argmax(), diff.shape)[0]]),
        "frame max": float(per_frame[worst]),
        "t_worst": float(ref["time"][worst]),
        "peak": abs(N.max() / Nr.max() - 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="T2,T4,T5", help="comma-separated, e.g. T2,T4")
    ap.add_argument("--t-end", type=float, default=0.6, help="s (default 0.6)")
    ap.add_argument("--rtols", default="1e-6,1e-7,1e-8,1e-9", help="comma-separated")
    ap.add_argument("--ref-rtol", type=float, default=1e-10, help="reference rtol (1e-10)")
    args = ap.parse_args()
    cases = args.cases.split(",")
    rtols = sorted((float(x) for x in args.rtols.split(",")), reverse=True)

    err: dict[str, dict[float, dict[str, float]]] = {}
    with tempfile.TemporaryDirectory(prefix="chaints_tension_") as tmp:
        for name in cases:
            ref = run(name, args.ref_rtol, args.t_end, Path(tmp))
            print(
                f"\n{name}: t_end {args.t_end:g} s, atol = rtol / 100; reference rtol "
                f"{args.ref_rtol:g}: {ref['steps']} steps, {ref['wall']:.2f} s, "
                f"tension_max {ref['tension_max']:.6f} N, peak element tension "
                f"{ref['N'].max():.6f} N at t = {ref['time'][ref['N'].max(axis=1).argmax()]:.4f} s"
            )
            print(
                f"{'rtol':>7} {'steps':>6} {'wall s':>7} {'tension_max':>11} "
                f"{'global':>9} {'at t s':>7} {'frame max':>9} {'at t s':>7} {'peak':>9}"
            )
            err[name] = {}
            for rtol in rtols:
                r = run(name, rtol, args.t_end, Path(tmp))
                e = err[name][rtol] = errors(r, ref)
                print(
                    f"{rtol:7.0e} {r['steps']:6d} {r['wall']:7.2f} {e['tension_max']:11.2e} "
                    f"{e['global']:9.2e} {e['t_global']:7.4f} {e['frame max']:9.2e} "
                    f"{e['t_worst']:7.4f} {e['peak']:9.2e}",
                    flush=True,
                )

    print(f"\nlargest rtol good to {GOOD:.0%} in {', '.join(cases)} (and at every tighter rtol):")
    for q in QUANTITIES:
        ok = [r for r in rtols if all(err[c][s][q] <= GOOD for c in cases for s in rtols if s <= r)]
        print(f"  {q:<12} {max(ok):.0e}" if ok else f"  {q:<12} none of {args.rtols}")


if __name__ == "__main__":
    main()
