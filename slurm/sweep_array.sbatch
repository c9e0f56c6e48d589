#!/bin/bash
# A chaints study as a job array: task K of M runs slice K/M of the cases
# (partitioned by estimated cost, the same partition in every task, no MPI
# between tasks), each task writes its case files into the study's output
# folder, and `chaints merge` builds the dataset once every task is done.
# Submit with slurm/submit_array.sh (it chains the merge job), or by hand:
#
#   jid=$(sbatch --parsable --array=1-8 slurm/sweep_array.sbatch studies/opening_sweep.yaml)
#   sbatch --dependency=afterany:$jid slurm/merge.sbatch studies/opening_sweep
#
# A task can have several MPI ranks too (--ntasks > 1: a queue inside the slice).
# Rerunning a task (or the whole array) resumes: done cases are skipped.
#SBATCH --job-name=chaints-array
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=chaints-array-%A_%a.out

set -euo pipefail
STUDY=${1:?usage: sbatch --array=1-M slurm/sweep_array.sbatch STUDY.yaml [PETSc options]}
shift

# environment: see slurm/sweep.sbatch
source "${CHAINTS_VENV:-$SLURM_SUBMIT_DIR/.venv}/bin/activate"
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
cd "$SLURM_SUBMIT_DIR"

K=$SLURM_ARRAY_TASK_ID                       # --array=1-M: K runs from 1 to M
M=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN + 1))}
srun --ntasks="$SLURM_NTASKS" chaints sweep "$STUDY" --slice "$K/$M" --no-progress "$@"
