#!/bin/bash
# Submit a study as a job array of M slices plus the merge that runs after it.
#
#   slurm/submit_array.sh studies/opening_sweep.yaml 8 [PETSc options]
#
# The output folder is the study's (default: next to the study, named after it).
set -euo pipefail
STUDY=${1:?usage: slurm/submit_array.sh STUDY.yaml M [PETSc options]}
M=${2:?usage: slurm/submit_array.sh STUDY.yaml M [PETSc options]}
shift 2
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=$(python -c 'import sys; from chaints.study import load_study; print(load_study(sys.argv[1]).output)' "$STUDY")
jid=$(sbatch --parsable --array=1-"$M" "$HERE/sweep_array.sbatch" "$STUDY" "$@")
mid=$(sbatch --parsable --dependency=afterany:"$jid" "$HERE/merge.sbatch" "$OUT")
echo "array job $jid ($M slices of $STUDY), merge job $mid -> $OUT"
