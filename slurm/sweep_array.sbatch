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
# A task can have several MPI ranks too (sbatch --ntasks=4 ...: a queue inside
# the slice). Rerunning a task (or the whole array) resumes: done cases are
# skipped. Environment: CHAINTS_VENV, CHAINTS_SRUN_MPI (slurm/common.sh).
#SBATCH --job-name=chaints-array
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=chaints-array-%A_%a.out

set -euo pipefail
STUDY=${1:?usage: sbatch --array=1-M slurm/sweep_array.sbatch STUDY.yaml [PETSc options]}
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

K=$SLURM_ARRAY_TASK_ID                       # --array=1-M: K runs from 1 to M
M=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN + 1))}
chaints_log "chaints sweep $STUDY --slice $K/$M on $SLURM_NTASKS tasks (job $SLURM_JOB_ID)"
chaints_clean_shm
srun --mpi="${CHAINTS_SRUN_MPI:-pmi2}" --kill-on-bad-exit=1 --ntasks="$SLURM_NTASKS" \
    chaints sweep "$STUDY" --slice "$K/$M" --no-progress "$@"
