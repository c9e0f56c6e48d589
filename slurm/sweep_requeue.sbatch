#!/bin/bash
# Requeue-safe chaints study: when the time limit (or a preemption) comes,
# Slurm sends SIGUSR1 five minutes early, the job requeues itself, and the
# rerun resumes: cases whose case file is complete are skipped, at most the
# cases in flight are lost (case files are written atomically; a killed job
# never leaves a corrupt file that counts as done).
#
#   sbatch slurm/sweep_requeue.sbatch studies/beadcount_sweep.yaml
#SBATCH --job-name=chaints-sweep-rq
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --requeue
#SBATCH --signal=B:USR1@300
#SBATCH --open-mode=append
#SBATCH --output=chaints-sweep-rq-%j.out

set -uo pipefail
STUDY=${1:?usage: sbatch slurm/sweep_requeue.sbatch STUDY.yaml [PETSc options]}
shift

# environment: see slurm/sweep.sbatch
source "${CHAINTS_VENV:-$SLURM_SUBMIT_DIR/.venv}/bin/activate"
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
cd "$SLURM_SUBMIT_DIR"

requeue() {
    echo "$(date -u +%FT%TZ) time limit near: requeueing job $SLURM_JOB_ID (restart ${SLURM_RESTART_COUNT:-0})"
    scontrol requeue "$SLURM_JOB_ID"
}
trap requeue USR1

echo "$(date -u +%FT%TZ) start (restart count ${SLURM_RESTART_COUNT:-0})"
# srun in the background so that bash can run the trap while it waits
srun --ntasks="$SLURM_NTASKS" chaints sweep "$STUDY" --no-progress "$@" &
wait $!
status=$?
# exit 0 (all ok) or 1 (some case failed: recorded in the dataset); 2 = bad study file
echo "$(date -u +%FT%TZ) chaints sweep exited with $status"
exit $status
