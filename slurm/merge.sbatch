#!/bin/bash
# Build <OUTPUT_DIR>/<study>.nc from the case files of a study (after a job
# array, or after a crash). Reads only the output folder: it stores its study.
# No MPI, no srun. Environment: CHAINTS_VENV (slurm/common.sh).
#
#   sbatch --dependency=afterany:<array job id> slurm/merge.sbatch studies/opening_sweep
#SBATCH --job-name=chaints-merge
#SBATCH --ntasks=1
#SBATCH --time=00:15:00
#SBATCH --output=chaints-merge-%j.out

set -euo pipefail
OUTPUT_DIR=${1:?usage: sbatch slurm/merge.sbatch OUTPUT_DIR}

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

chaints merge "$OUTPUT_DIR"
