"""Regenerate the README's figures from the shipped studies, with the documented commands.

    python -m postprocess.readme_figures [--np N]

runs, in order (each step is an ordinary ``chaints`` command, printed first):

    chaints run studies/paper_T2.yaml -o studies/paper_T2.h5
    [mpiexec -n N] chaints sweep studies/n_sweep.yaml         (-> studies/n_sweep/n_sweep.nc)
    chaints plot kinematics studies/paper_T2.h5 -o docs/figures/t2_kinematics.png
    chaints plot map studies/n_sweep/n_sweep.nc --x opening --y n -o docs/figures/n_sweep_map.png

The sweep resumes: cases already in ``studies/n_sweep/`` are not recomputed.
The case file and the sweep outputs are not committed (.gitignore); the two
PNGs in ``docs/figures/`` are. Cost on 2 cores: T2 about 3 s, the 15-case
n sweep (NE = 100) about a minute with ``--np 2``.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def steps(np_: int) -> list[list[str]]:
    chaints = [sys.executable, "-m", "chaints.cli"]
    mpi = [shutil.which("mpiexec") or "mpiexec", "-n", str(np_)] if np_ > 1 else []
    return [
        chaints + ["run", "studies/paper_T2.yaml", "-o", "studies/paper_T2.h5"],
        mpi + chaints + ["sweep", "studies/n_sweep.yaml", "--no-progress"],
        chaints + ["plot", "kinematics", "studies/paper_T2.h5", "-o", "docs/figures/t2_kinematics.png"],
        chaints + ["plot", "map", "studies/n_sweep/n_sweep.nc", "--x", "opening", "--y", "n",
                   "-o", "docs/figures/n_sweep_map.png"],
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m postprocess.readme_figures",
                                description=__doc__.splitlines()[0])
    p.add_argument("--np", type=int, default=1, dest="np_",
                   help="MPI ranks for the sweep (default 1: no mpiexec)")
    args = p.parse_args(argv)
    for cmd in steps(args.np_):
        shown = " ".join(shlex.quote(c) for c in cmd).replace(f"{sys.executable} -m chaints.cli", "chaints")
        print(f"$ {shown}", flush=True)
        rc = subprocess.call(cmd, cwd=ROOT)
        if rc != 0:
            print(f"readme_figures: step failed with exit status {rc}", file=sys.stderr)
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
