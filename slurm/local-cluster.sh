#!/bin/bash
# A one-node Slurm cluster on this machine, to try the batch scripts and to run
# the slurm tests (tests/test_slurm.py; CI: .ci/run starts and stops it).
#
#   slurm/local-cluster.sh start   # a second or two (the first time, apt-get installs
#                                  # Debian's slurm-wlm and munge, 22.05: some seconds more)
#   slurm/local-cluster.sh status  # what runs (exit 0 when the cluster is up, 3 if not)
#   slurm/local-cluster.sh stop    # cancels its jobs, ends the daemons it started (by PID)
#
# Debian or Ubuntu, as root (it calls sudo itself otherwise), no systemd needed:
# munged, slurmctld and slurmd are started by hand. One node named `hostname -s`
# with this machine's CPUs (nproc, lscpu) and memory (/proc/meminfo), one
# partition `debug`; proctrack/linuxproc and task/none (no cgroups), no
# accounting (sacct is off: use `scontrol show job`), MpiDefault=pmi2, short
# KillWait and timeouts, a requeued job back after 11 s instead of 121 s.
# Everything (slurm.conf, state, spool, logs, PIDs) lives in one folder,
# $CHAINTS_SLURM_DIR (default /var/tmp/chaints-slurm); ports $CHAINTS_SLURM_PORT
# and the next (default 6817, 6818). The clients (sbatch, sinfo) read
# /etc/slurm/slurm.conf: start links it to that folder's file when the machine
# has none of its own; otherwise `export SLURM_CONF=...` as start says. A munged
# that already runs (the system's) is used, not replaced. start and stop are
# idempotent; stop ends only what start started.
set -euo pipefail

DIR=${CHAINTS_SLURM_DIR:-/var/tmp/chaints-slurm}
PORT=${CHAINTS_SLURM_PORT:-6817}  # slurmctld; slurmd listens on PORT+1
if [ "$(id -u)" -ne 0 ] && [ "${1:-}" != status ]; then  # the daemons run as root
    exec sudo env CHAINTS_SLURM_DIR="$DIR" CHAINTS_SLURM_PORT="$PORT" bash "$0" "$@"
fi
CONF=$DIR/slurm.conf
PIDS=$DIR/pids                  # one file per daemon this script started: its PID
NODE=$(hostname -s)
SYS_CONF=/etc/slurm/slurm.conf
MARK="# written by chaints slurm/local-cluster.sh"

log() { echo "local-cluster: $*"; }
die() { echo "local-cluster: error: $*" >&2; exit 1; }

# the PID this script recorded for daemon $1, if that process still runs as $1
alive() {
    local f=$PIDS/$1 pid
    [ -r "$f" ] || return 1
    pid=$(<"$f")
    [ -n "$pid" ] && [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$1" ] || return 1
    echo "$pid"
}

install_packages() {
    local missing=()
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
        && command -v sbatch >/dev/null || missing+=(slurm-wlm)
    command -v munged >/dev/null || missing+=(munge)
    [ ${#missing[@]} -eq 0 ] && return
    log "installing ${missing[*]} (apt-get)"
    apt-get update -q
    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
}

write_conf() {
    local cpus sockets cores threads topo mem
    cpus=$(nproc)
    sockets=$(lscpu -p=SOCKET | grep -v '^#' | sort -u | wc -l)
    threads=$(lscpu | awk -F: '/^Thread\(s\) per core/ {gsub(/ /, "", $2); print $2}')
    cores=$(lscpu | awk -F: '/^Core\(s\) per socket/ {gsub(/ /, "", $2); print $2}')
    topo=""
    # the topology only when it accounts for every usable CPU (not in a CPU-limited container)
    if [ -n "$threads" ] && [ -n "$cores" ] && [ $((sockets * cores * threads)) -eq "$cpus" ]; then
        topo=" Sockets=$sockets CoresPerSocket=$cores ThreadsPerCore=$threads"
    fi
    mem=$(awk '/^MemTotal:/ {print int($2 / 1024)}' /proc/meminfo)
    mkdir -p "$DIR"/{state,spool,log,run} "$PIDS"
    cat >"$CONF.new" <<EOF
$MARK; rewritten by start when this machine changed
ClusterName=chaints-local
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# a requeued job waits cred_expire + 1 s before it runs again (default 120 s)
AuthInfo=cred_expire=10
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/run/slurmctld.pid
SlurmdPidFile=$DIR/run/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# no cgroups, no accounting (sacct is off: scontrol show job)
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MailProg=/bin/true
# srun --mpi=pmi2 by default: what the mpich wheel speaks
MpiDefault=pmi2
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
# every pending job looked at each second (a requeued job, a dependency met)
SchedulerParameters=sched_interval=1,bf_interval=1
# refuse jobs that cannot fit instead of keeping them pending for ever
EnforcePartLimits=ALL
# short waits for tests: SIGKILL 2 s after SIGTERM, a dead daemon noticed in 10 s;
# finished jobs stay in scontrol show job 5 s at least (and sbatch --wait polls
# every 2 s: it backs off to 8 and 32 s when MinJobAge is 6 s or more)
KillWait=2
SlurmctldTimeout=10
SlurmdTimeout=10
MessageTimeout=5
InactiveLimit=0
MinJobAge=5
ReturnToService=2
SlurmdParameters=config_overrides
NodeName=$NODE NodeAddr=127.0.0.1 NodeHostname=$NODE CPUs=$cpus${topo} RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
    if cmp -s "$CONF.new" "$CONF"; then
        rm "$CONF.new"
    else
        mv "$CONF.new" "$CONF"
        if alive slurmctld >/dev/null || alive slurmd >/dev/null; then
            log "the configuration changed: run stop, then start"
        fi
    fi
    # the clients (sbatch, sinfo, ...) read /etc/slurm/slurm.conf unless SLURM_CONF says otherwise
    if [ -L "$SYS_CONF" ] && [ "$(readlink "$SYS_CONF")" = "$CONF" ]; then
        :
    elif [ ! -e "$SYS_CONF" ] && [ ! -L "$SYS_CONF" ]; then
        mkdir -p "$(dirname "$SYS_CONF")"
        ln -s "$CONF" "$SYS_CONF"
    elif [ "${SLURM_CONF:-}" != "$CONF" ]; then
        log "$SYS_CONF is not this cluster's: export SLURM_CONF=$CONF before using it"
    fi
}

munge_works() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

start_munge() {
    if munge_works; then
        alive munged >/dev/null || log "munged: using the one already running"
        return
    fi
    local key=/etc/munge/munge.key
    if [ ! -s "$key" ]; then
        log "creating the munge key $key"
        mkdir -p /etc/munge
        dd if=/dev/urandom of="$key" bs=1024 count=1 status=none
        chown munge:munge "$key"
        chmod 0400 "$key"
    fi
    local d
    for d in /run/munge /var/log/munge /var/lib/munge; do  # no systemd to create them
        [ -d "$d" ] || install -d -o munge -g munge -m 0755 "$d"
    done
    rm -f /run/munge/munged.pid
    runuser -u munge -- /usr/sbin/munged   # forks; writes /run/munge/munged.pid
    local i
    for i in $(seq 50); do
        munge_works && break
        sleep 0.1
    done
    munge_works || die "munged does not answer (log: /var/log/munge/munged.log)"
    cp /run/munge/munged.pid "$PIDS/munged"
}

# start daemon $1 (slurmctld or slurmd) with arguments $2...; it forks and writes its PID file
start_daemon() {
    local name=$1 pid i
    shift
    if pid=$(alive "$name"); then
        log "$name already runs (pid $pid)"
        return
    fi
    rm -f "$DIR/run/$name.pid"
    "$name" -f "$CONF" "$@" || die "$name did not start (log: $DIR/log/$name.log)"
    for i in $(seq 50); do
        [ -s "$DIR/run/$name.pid" ] && break
        sleep 0.1
    done
    [ -s "$DIR/run/$name.pid" ] || die "$name wrote no PID file (log: $DIR/log/$name.log)"
    cp "$DIR/run/$name.pid" "$PIDS/$name"
    alive "$name" >/dev/null || die "$name exited at once (log: $DIR/log/$name.log)"
}

# the node's state as sinfo reports it ("idle", "mixed", "down*", ...), empty if no controller
node_state() { SLURM_CONF=$CONF sinfo -h -n "$NODE" -o %T 2>/dev/null | head -n1; }

cmd_start() {
    local t0=$EPOCHREALTIME state i resumed=""
    install_packages
    write_conf
    start_munge
    start_daemon slurmctld
    for i in $(seq 100); do  # the controller answers
        SLURM_CONF=$CONF scontrol ping 2>/dev/null | grep -q UP && break
        sleep 0.1
    done
    start_daemon slurmd -N "$NODE"
    for i in $(seq 300); do  # 30 s: the node registers and is idle
        state=$(node_state)
        case "$state" in
            idle | mixed | allocated | completing) break ;;
            drain* | down*)  # left drained or down by an earlier run of this cluster
                if [ -z "$resumed" ] && [ "$i" -gt 20 ]; then
                    SLURM_CONF=$CONF scontrol update NodeName="$NODE" State=RESUME 2>/dev/null || true
                    resumed=1
                fi ;;
        esac
        sleep 0.1
    done
    case "$state" in
        idle | mixed | allocated | completing) ;;
        *)
            SLURM_CONF=$CONF scontrol show node "$NODE" 2>/dev/null | grep -E 'State|Reason' >&2 || true
            die "node $NODE is '${state:-unreachable}' (logs: $DIR/log)" ;;
    esac
    log "up in $(awk "BEGIN {printf \"%.1f\", $EPOCHREALTIME - $t0}") s: node $NODE $state;" \
        "config $CONF, logs $DIR/log"
}

stop_pid() {  # end daemon $1 by its recorded PID: SIGTERM, then SIGKILL after 10 s
    local name=$1 pid i
    if pid=$(alive "$name"); then
        kill -TERM "$pid" 2>/dev/null || true
        for i in $(seq 100); do
            [ -d "/proc/$pid" ] || break
            sleep 0.1
        done
        if [ -d "/proc/$pid" ]; then
            kill -KILL "$pid" 2>/dev/null || true
        fi
        log "stopped $name (pid $pid)"
    fi
    rm -f "$PIDS/$name"
}

cmd_stop() {
    local i
    if alive slurmctld >/dev/null; then
        # this cluster's jobs end first, so that no job process outlives slurmd
        local jobs
        jobs=$(SLURM_CONF=$CONF squeue -h -o %A 2>/dev/null || true)
        # shellcheck disable=SC2086  # one word a job id
        [ -z "$jobs" ] || SLURM_CONF=$CONF scancel $jobs 2>/dev/null || true
        for i in $(seq 150); do
            [ -z "$(SLURM_CONF=$CONF squeue -h -o %i 2>/dev/null)" ] && break
            sleep 0.1
        done
    fi
    stop_pid slurmd
    stop_pid slurmctld
    stop_pid munged
}

cmd_status() {
    local name pid up=0
    for name in munged slurmctld slurmd; do
        if pid=$(alive "$name"); then
            echo "$name: running (pid $pid, started by local-cluster.sh)"
        elif [ "$name" = munged ] && munge_works; then
            echo "munged: running (not started by local-cluster.sh)"
        else
            echo "$name: not running"
            up=3
        fi
    done
    if [ -r "$CONF" ] && SLURM_CONF=$CONF sinfo 2>/dev/null; then
        SLURM_CONF=$CONF squeue 2>/dev/null || true
    else
        echo "no controller answers (config $CONF)"
        up=3
    fi
    return $up
}

case "${1:-}" in
    start) cmd_start ;;
    stop) cmd_stop ;;
    status) cmd_status ;;
    *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
