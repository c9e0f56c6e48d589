#!/bin/bash
# Build <OUTPUT_DIR>/<study>.nc from the case files of a study (after a job
# array, or after a crash). Reads only the case files: each stores its study.
#
#   sbatch --dependency=afterany:<array job id> slurm/merge.sbatch studies/opening_sweep
#SBATCH --job-name=chaints-merge
#SBATCH --ntasks=1
#SBATCH --time=00:15:00
#SBATCH --output=chaints-merge-%j.out

set -euo pipefail
OUTPUT_DIR=${1:?usage: sbatch slurm/merge.sbatch OUTPUT_DIR}
source "${CHAINTS_VENV:-$SLURM_SUBMIT_DIR/.venv}/bin/activate"
cd "$SLURM_SUBMIT_DIR"
chaints merge "$OUTPUT_DIR"
