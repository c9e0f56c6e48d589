#!/bin/bash
# Submit a study as a job array of M slices plus the merge that runs after it.
# Runs from any folder; a relative STUDY is taken from the current one (the
# jobs' submit directory).
#
#   slurm/submit_array.sh studies/opening_sweep.yaml 8 [PETSc options]
#
# The output folder is the study's (default: next to the study, named after it).
# Environment: CHAINTS_VENV (default: this repository's .venv), passed on to the
# jobs with CHAINTS_ROOT (this repository), so that no task has to look it up;
# CHAINTS_SRUN_MPI (slurm/common.sh). sbatch's input variables apply to both
# jobs, e.g. SBATCH_TIMELIMIT=04:00:00 SBATCH_PARTITION=short slurm/submit_array.sh ...
set -euo pipefail
STUDY=${1:?usage: slurm/submit_array.sh STUDY.yaml M [PETSc options]}
M=${2:?usage: slurm/submit_array.sh STUDY.yaml M [PETSc options]}
shift 2
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
export CHAINTS_ROOT=${CHAINTS_ROOT:-$(dirname "$HERE")}
export CHAINTS_VENV=${CHAINTS_VENV:-$CHAINTS_ROOT/.venv}
[ -x "$CHAINTS_VENV/bin/python" ] || { echo "submit_array.sh: no $CHAINTS_VENV/bin/python: set CHAINTS_VENV" >&2; exit 2; }
OUT=$("$CHAINTS_VENV/bin/python" -c \
    'import sys; from chaints.schema.study import load_study; print(load_study(sys.argv[1]).output.resolve())' "$STUDY")
jid=$(sbatch --parsable --array=1-"$M" "$HERE/sweep_array.sbatch" "$STUDY" "$@")
jid=${jid%%;*}  # "id;cluster" on a multi-cluster site
mid=$(sbatch --parsable --dependency=afterany:"$jid" "$HERE/merge.sbatch" "$OUT")
mid=${mid%%;*}
echo "array job $jid ($M slices of $STUDY), merge job $mid -> $OUT"
