#!/bin/bash
# Requeue-safe chaints study: when the time limit (or a preemption) comes,
# Slurm sends SIGUSR1 to this script five minutes early (--signal=B:USR1@300),
# the script requeues the job (scontrol requeue: same job id, the log appended),
# and the rerun resumes: cases whose case file is complete are skipped ("N
# already done" in the log), at most the cases in flight are lost (case files
# are written atomically; a killed job never leaves a corrupt file that counts
# as done). `scontrol requeue JOBID` from outside works the same way. A sweep
# that exits with 3 (cases deferred: they would outlast the job) requeues too.
#
#   sbatch slurm/sweep_requeue.sbatch studies/beadcount_sweep.yaml [PETSc options]
#   sbatch --ntasks=64 --time=04:00:00 slurm/sweep_requeue.sbatch studies/beadcount_sweep.yaml
#
# Size the job as slurm/sweep.sbatch says (2 tasks by default). Environment:
# CHAINTS_VENV, CHAINTS_SRUN_MPI (slurm/common.sh).
#SBATCH --job-name=chaints-sweep-rq
#SBATCH --ntasks=2
#SBATCH --cpus-per-task=1
#SBATCH --time=00:30:00
#SBATCH --requeue
#SBATCH --signal=B:USR1@300
#SBATCH --open-mode=append
#SBATCH --output=chaints-sweep-rq-%j.out
# shellcheck disable=SC2317  # (functions that only traps call)

set -uo pipefail
STUDY=${1:?usage: sbatch slurm/sweep_requeue.sbatch STUDY.yaml [PETSc options]}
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

run="job $SLURM_JOB_ID, run ${SLURM_RESTART_COUNT:-0}"
WARNING=300  # seconds: the --signal=B:USR1@300 above
# Inside a batch job chaints starts no case it predicts would end later than
# CHAINTS_END_MARGIN seconds before the time limit, and exits with 3 when only
# such cases are left: with the margin at the warning, a run ends its cases
# before the SIGUSR1 and requeues itself with nothing in flight.
export CHAINTS_END_MARGIN=${CHAINTS_END_MARGIN:-$WARNING}
limit_seconds() {  # squeue's time limit ([D-]HH:MM:SS, MM:SS, UNLIMITED) in seconds
    local t=$1 d=0 p
    [[ $t =~ ^[0-9:-]+$ ]] || { echo 999999999; return; }
    [[ $t == *-* ]] && d=${t%%-*} && t=${t#*-}
    IFS=: read -ra p <<<"$t"
    while [ ${#p[@]} -lt 3 ]; do p=(0 "${p[@]}"); done
    echo $(((((10#$d * 24) + 10#${p[0]}) * 60 + 10#${p[1]}) * 60 + 10#${p[2]}))
}
requeued=""
terminated=""
signalled=""
requeue() {  # $1: why
    chaints_log "$run: $1: requeueing the job"
    # Slurm answers a requeue by sending SIGTERM to every process of the job,
    # scontrol too, often before it has returned: ignored in scontrol (SIG_IGN
    # survives exec), it reports the requeue it made instead of dying with 143
    if (trap '' TERM && exec scontrol requeue "$SLURM_JOB_ID"); then
        requeued=1  # Slurm now ends this run (SIGTERM to srun's ranks and to this script)
    else
        chaints_log "$run: scontrol requeue failed"
    fi
}
on_usr1() {
    signalled=1
    # a time limit within the warning signals at the start: requeueing then
    # would requeue the job for ever, computing nothing
    local limit
    limit=$(squeue -h -j "$SLURM_JOB_ID" -o %l 2>/dev/null) || limit=""
    if [ "$(limit_seconds "$limit")" -le "$WARNING" ]; then
        chaints_log "$run: SIGUSR1, but the time limit $limit is within the ${WARNING} s" \
            "warning: not requeueing (give the job more --time)"
        return
    fi
    requeue "SIGUSR1 (time limit or preemption near)"
}
on_term() {
    signalled=1
    terminated=1
    if kill -0 "${srun_pid:-0}" 2>/dev/null; then
        chaints_log "$run: SIGTERM (requeue, scancel or time limit): waiting for srun to end"
    else
        chaints_log "$run: SIGTERM (requeue, scancel or time limit)"
    fi
}
trap on_usr1 USR1
trap on_term TERM

chaints_log "$run: start: chaints sweep $STUDY on $SLURM_NTASKS tasks"
# srun in the background, so that bash can run the traps meanwhile: srun itself,
# not a function or a subshell around it (Slurm's SIGTERM would end the subshell
# at once and leave srun running unwaited). `wait` returns 128 + signal as soon
# as a trapped signal arrives, srun still running: wait again until srun has
# exited, and take its status.
chaints_clean_shm
srun --mpi="${CHAINTS_SRUN_MPI:-pmi2}" --kill-on-bad-exit=1 --ntasks="$SLURM_NTASKS" \
    chaints sweep "$STUDY" --no-progress "$@" &
srun_pid=$!
while :; do
    signalled=""
    wait "$srun_pid"
    status=$?
    [ -n "$signalled" ] || break             # srun exited
    kill -0 "$srun_pid" 2>/dev/null && continue  # a signal interrupted wait: srun runs
    wait "$srun_pid" 2>/dev/null             # srun exited meanwhile: its saved status
    s=$?
    if [ "$s" -ne 127 ]; then status=$s; fi  # 127: that status was the one already taken
    break
done
# srun's status is chaints': 0 all ok, 1 some case failed (recorded in the
# dataset), 2 bad study file, 3 cases deferred to a rerun; killed: 128 + signal
# (143 SIGTERM, 137 SIGKILL)
if [ -n "$requeued" ]; then
    chaints_log "$run: srun exited with $status; requeued: the next run resumes from the case files"
elif [ -n "$terminated" ]; then
    chaints_log "$run: srun exited with $status after SIGTERM; if the job was requeued," \
        "the next run resumes from the case files"
else
    chaints_log "$run: srun exited with $status"
    if [ "$status" -eq 3 ]; then
        if [ "$SECONDS" -gt "$WARNING" ]; then
            requeue "cases left for a rerun (the job's time is up)"
            if [ -n "$requeued" ]; then  # Slurm ends this run now (SIGTERM): wait for it
                sleep 60 &
                wait $! || true
            fi
        else  # after so short a run, the next would defer them again
            chaints_log "$run: cases deferred after only $SECONDS s: not requeueing" \
                "(give the job more --time)"
        fi
    fi
fi
exit "$status"
