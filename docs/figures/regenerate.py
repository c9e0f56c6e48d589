"""Regenerate the figures of the README and docs/figures.md from the shipped studies.

    python docs/figures/regenerate.py [--np N]

runs, in order (each step is an ordinary ``chaints`` command, printed first):

    chaints run studies/paper_T2.yaml -o out/readme/paper_T2.h5
    [mpiexec -n N] chaints sweep studies/n_sweep.yaml -o out/readme/n_sweep
    chaints plot kinematics out/readme/paper_T2.h5 -o docs/figures/t2_kinematics.png
    chaints plot map out/readme/n_sweep/n_sweep.nc --x opening --y n -o docs/figures/n_sweep_map.png

The data go to ``out/readme/`` (git-ignored, a folder of its own so that no
other sweep writes into it at the same time); the sweep resumes there: cases
already done are not recomputed. Failed cases (exit
status 1 of the sweep) do not stop the script: the map hatches them.
The case file and the sweep outputs are not committed (.gitignore); the two
PNGs in ``docs/figures/`` are. Cost on 2 cores: T2 about 3 s, the 15-case
n sweep (NE = 100) about 4 minutes on one rank (the n = 0 cases cost most).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = "out/readme"


def steps(np_: int) -> list[list[str]]:
    chaints = [sys.executable, "-m", "chaints"]
    beside = Path(sys.executable).parent / "mpiexec"  # the venv's MPI, if it has one
    mpiexec = str(beside) if beside.exists() else shutil.which("mpiexec") or "mpiexec"
    mpi = [mpiexec, "-n", str(np_)] if np_ > 1 else []
    return [
        chaints + ["run", "studies/paper_T2.yaml", "-o", f"{DATA}/paper_T2.h5"],
        mpi + chaints + ["sweep", "studies/n_sweep.yaml", "-o", f"{DATA}/n_sweep", "--no-progress"],
        chaints
        + ["plot", "kinematics", f"{DATA}/paper_T2.h5", "-o", "docs/figures/t2_kinematics.png"],
        chaints
        + [
            "plot",
            "map",
            f"{DATA}/n_sweep/n_sweep.nc",
            "--x",
            "opening",
            "--y",
            "n",
            "-o",
            "docs/figures/n_sweep_map.png",
        ],
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python docs/figures/regenerate.py", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "--np",
        type=int,
        default=1,
        dest="np_",
        help="MPI ranks for the sweep (default 1: no mpiexec)",
    )
    args = p.parse_args(argv)
    for cmd in steps(args.np_):
        shown = " ".join(shlex.quote(c) for c in cmd)
        shown = shown.replace(f"{sys.executable} -m chaints", "chaints")
        shown = shown.replace(str(Path(sys.executable).parent) + "/", "")
        print(f"$ {shown}", flush=True)
        rc = subprocess.call(cmd, cwd=ROOT)
        if rc == 1 and "sweep" in cmd:  # some cases failed: the map shows them hatched
            print(
                "regenerate: some sweep cases failed; they are hatched in the map",
                file=sys.stderr,
            )
            continue
        if rc != 0:
            print(f"regenerate: step failed with exit status {rc}", file=sys.stderr)
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
