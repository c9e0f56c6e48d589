#!/bin/bash
# Run one chaints study on a Slurm allocation: srun starts --ntasks MPI ranks
# that take cases from one queue (rank 0 also coordinates), then rank 0 writes
# <output>/<study>.nc. Submit from any folder; a relative STUDY is taken from
# the job's working directory (the submit directory unless --chdir).
#
#   sbatch slurm/sweep.sbatch studies/n_sweep.yaml [PETSc options, e.g. -ts_type arkimex]
#   sbatch --ntasks=64 slurm/sweep.sbatch studies/beadcount_sweep.yaml   # size the job
#
# Size: 2 tasks by default (fits any node); cases run one per task
# (PETSc.COMM_SELF), so --ntasks up to the number of cases is useful, and the
# longest case (NE = 400, n = 0) sets the floor of the wall time.
# A rerun of the same command skips the cases already done (so this script can
# simply be resubmitted after a timeout); add --restart to recompute them.
#
# Environment (see slurm/common.sh): CHAINTS_VENV, the virtualenv (default: the
# repository's .venv, the repository being the folder above this script's);
# CHAINTS_SRUN_MPI, srun's --mpi (default pmi2; pmix for a site MPI built with
# PMIx); CHAINTS_ROOT, the repository, only if it cannot be found (below).
#SBATCH --job-name=chaints-sweep
#SBATCH --ntasks=2
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=chaints-sweep-%j.out

set -euo pipefail
STUDY=${1:?usage: sbatch slurm/sweep.sbatch STUDY.yaml [PETSc options]}
shift

# --- the repository: CHAINTS_ROOT (for common.sh and the default CHAINTS_VENV) ---
# Slurm runs a copy of this script from its spool folder, so $0 is not in the
# repository; the path sbatch was given is the job's Command= (relative to the
# submit directory, the arguments appended): its first words naming a file
# beside common.sh are this script in the repository's slurm/ folder.
if [ -z "${CHAINTS_ROOT:-}" ]; then
    if [ -f "${0%/*}/common.sh" ]; then  # run as `bash slurm/...` (inside salloc)
        CHAINTS_ROOT=$(cd "${0%/*}/.." && pwd)
    else
        read -ra w < <(scontrol show job "$SLURM_JOB_ID" 2>/dev/null | sed -n 's/^ *Command=//p') || true
        for ((n = 1; n <= ${#w[@]}; n++)); do
            p=${w[*]:0:n}
            [[ $p == /* ]] || p=$SLURM_SUBMIT_DIR/$p
            [ -f "${p%/*}/common.sh" ] && CHAINTS_ROOT=$(cd "${p%/*}/.." && pwd) && break
        done
    fi
fi
# shellcheck source-path=SCRIPTDIR source=common.sh
source "${CHAINTS_ROOT:?chaints: cannot find the repository: export CHAINTS_ROOT=/path/to/chaints}/slurm/common.sh"
chaints_env

chaints_log "chaints sweep $STUDY on $SLURM_NTASKS tasks (job $SLURM_JOB_ID, $CHAINTS_VENV)"
chaints_clean_shm
# --mpi: PMI-2 for the mpich wheel (sites default to none, which starts N one-rank
# worlds that each run the whole study); --kill-on-bad-exit: one failed rank ends the step
srun --mpi="${CHAINTS_SRUN_MPI:-pmi2}" --kill-on-bad-exit=1 --ntasks="$SLURM_NTASKS" \
    chaints sweep "$STUDY" --no-progress "$@"
