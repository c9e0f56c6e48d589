# shellcheck shell=bash
# Sourced by the batch scripts (sweep.sbatch, sweep_requeue.sbatch,
# sweep_array.sbatch, merge.sbatch) once they know CHAINTS_ROOT, the repository:
# the environment, a logger, and the removal of stale MPICH segments before srun.
# Each script then starts the ranks with
#   srun --mpi="${CHAINTS_SRUN_MPI:-pmi2}" --kill-on-bad-exit=1 --ntasks="$SLURM_NTASKS" chaints ...
# (--kill-on-bad-exit: the step ends when one rank fails, none is left waiting on it).
#
# Environment (set before sbatch; sbatch passes the submitting shell's environment on):
#   CHAINTS_VENV      the virtualenv with chaints, mpi4py and petsc4py (default:
#                     $CHAINTS_ROOT/.venv). A site build: module load ... first, then
#                     CHAINTS_VENV=~/venvs/chaints sbatch slurm/sweep.sbatch STUDY.yaml
#   CHAINTS_SRUN_MPI  srun's --mpi plugin (default pmi2: the mpich wheel of .ci/setup
#                     speaks PMI-2, not PMIx). pmix for a site MPI built with PMIx
#                     (Open MPI 5, an MPICH configured --with-pmix); `srun --mpi=list`.
#
# Run as a program on a node (`bash common.sh clean-shm JOBID`) it removes that
# job's stale MPICH segments there; chaints_clean_shm does it on every node.

chaints_log() { echo "$(date -u +%FT%TZ) $*"; }

chaints_env() {
    CHAINTS_VENV=${CHAINTS_VENV:-$CHAINTS_ROOT/.venv}
    if [ ! -x "$CHAINTS_VENV/bin/chaints" ]; then
        echo "chaints: no $CHAINTS_VENV/bin/chaints: run .ci/setup in $CHAINTS_ROOT," \
            "or export CHAINTS_VENV=/path/to/venv before sbatch" >&2
        exit 2
    fi
    export CHAINTS_VENV VIRTUAL_ENV=$CHAINTS_VENV PATH="$CHAINTS_VENV/bin:$PATH"
    # one rank, one core: no thread pools under the MPI ranks
    export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
}

# Stale MPICH shared memory. MPICH (ch4, 4.x/5.x) names its intra-node segment
# /dev/shm/mpich_shm_<h>_<node> (and mpich_vci_<h>_<node>), h = 32-bit FNV-1a of
# the PMI job id, which under srun is "<jobid>.<stepid>" (checked: job 3 step 0 ->
# mpich_shm_c141a9dc_0). The ranks shm_open it O_EXCL: the first creates it, the
# others attach and wait until it is ready. MPICH unlinks it only in
# MPI_Finalize, so a run killed by a requeue, a time limit or scancel leaves it
# behind; a requeued job keeps its job id, hence its step ids and the name, so
# every rank of the rerun attaches to the dead run's segment and MPI_Init hangs
# (rank 0 spinning until the time limit) or aborts on its stale contents. No
# MPICH setting renames it (the name is built from the PMI job id alone, which
# Slurm sets), so before srun the job removes its own segments (this job id,
# steps 0-31, also the PMIx spelling slurm.pmix.<jobid>.<stepid>) on every node:
# no other job's segment has these names, and no step of this job runs then.
chaints_shm_names() {  # the glob patterns of job $1's segments
    local job=$1 step key h i c
    for step in $(seq 0 31); do
        for key in "$job.$step" "slurm.pmix.$job.$step"; do
            h=2166136261
            for ((i = 0; i < ${#key}; i++)); do
                printf -v c %d "'${key:i:1}"
                h=$(((h ^ c) * 16777619 & 0xFFFFFFFF))
            done
            printf 'mpich_shm_%x_*\nmpich_vci_%x_*\n' "$h" "$h"
        done
    done
}

chaints_clean_shm_here() {
    local pattern f
    while read -r pattern; do
        for f in /dev/shm/$pattern; do
            [ -O "$f" ] && rm -f "$f" && echo "chaints: removed stale $f on $(hostname -s)"
        done
    done < <(chaints_shm_names "$1")
    return 0
}

chaints_clean_shm() {
    if [ "${SLURM_JOB_NUM_NODES:-1}" -le 1 ]; then
        chaints_clean_shm_here "$SLURM_JOB_ID"  # the batch shell runs on the job's one node
    else  # one task a node (a step without MPI)
        srun --mpi=none --ntasks-per-node=1 --ntasks="$SLURM_JOB_NUM_NODES" --cpus-per-task=1 \
            bash "$CHAINTS_ROOT/slurm/common.sh" clean-shm "$SLURM_JOB_ID"
    fi
}

if [ "${BASH_SOURCE[0]}" = "$0" ] && [ "${1:-}" = clean-shm ]; then
    chaints_clean_shm_here "${2:?usage: common.sh clean-shm JOBID}"
fi
