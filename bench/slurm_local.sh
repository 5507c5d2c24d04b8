#!/usr/bin/env bash
# A real, single-host Slurm "cluster" (this machine is controller and the only compute node), so
# the project's example job scripts can be tried with sbatch here, in CI or on a developer's box.
# Needs root (Debian 12). Usage: bash bench/slurm_local.sh up|down|status
#
#   up      install slurm-wlm + munge if missing, start munged, slurmctld, slurmd; wait for "idle"
#   down    cancel jobs, stop the daemons that `up` started (by their pid files)
#   status  what runs, sinfo, squeue
#
# The config goes to /etc/slurm/slurm.conf, Debian's compiled-in default, so sbatch/srun/sinfo
# find it without SLURM_CONF. Logs, state and pid files live in $SLURM_LOCAL_DIR.
# Daemons and jobs run as root: no slurm user permissions to get right, fine for a test box.
set -euo pipefail
DIR=${SLURM_LOCAL_DIR:-/var/tmp/multiscale-slurm}
CONF=/etc/slurm/slurm.conf
CGCONF=/etc/slurm/cgroup.conf
MARK="# written by bench/slurm_local.sh"   # we only ever overwrite config files that carry this
NODE=$(hostname -s)

die() { echo "slurm_local: $*" >&2; exit 1; }
[ "$(id -u)" = 0 ] || die "needs root (try: sudo bash $0 ${1:-up})"

# alive PIDFILE NAME: the pid in PIDFILE runs a program whose name starts with NAME
# (guards against stale pid files whose pid was reused by something else) and is no zombie
# (in containers PID 1 may be slow to reap the daemons we stop)
alive() {
  local pid
  pid=$(cat "$1" 2>/dev/null) || return 1
  [ -n "$pid" ] && [[ "$(cat "/proc/$pid/comm" 2>/dev/null)" == "$2"* ]] &&
    ! grep -q '^State:[[:space:]]*Z' "/proc/$pid/status" 2>/dev/null
}

# stop PIDFILE NAME: TERM, wait up to 15 s, then KILL; only the pid from the file
stop() {
  alive "$1" "$2" || { rm -f "$1"; return 0; }
  local pid i
  pid=$(cat "$1")
  kill "$pid" 2>/dev/null || true
  for i in $(seq 30); do alive "$1" "$2" || break; sleep 0.5; done
  alive "$1" "$2" && { echo "slurm_local: $2 ($pid) ignored TERM, killing"; kill -9 "$pid" || true; }
  rm -f "$1"
}

munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

write_conf() {
  local mem cpus new
  cpus=$(nproc)
  # RealMemory must not exceed what slurmd measures, or the node is drained: take 95 %
  mem=$(awk '/^MemTotal:/ {printf "%d", $2 / 1024 * 0.95}' /proc/meminfo)
  new=$(cat <<EOF
$MARK; bash bench/slurm_local.sh down stops it.
# One node, this host; everything as root; processes tracked by parentage (linuxproc), not confined
# by cgroups (containers and CI rarely let slurmd manage them). A job process that double-forks
# away from its parent (setsid -f, daemons) escapes: it is neither signalled nor killed.
# Addresses pinned to 127.0.0.1: all traffic stays on loopback, whatever the hostname resolves to.
ClusterName=multiscale
SlurmctldHost=$NODE(127.0.0.1)
# slurmd then listens on that address only (slurmctld 22.05 still binds every interface)
CommunicationParameters=NoInAddrAny
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# pmix: Debian's OpenMPI 4.1 direct-launched by srun needs it; with "none" (Slurm's default) every
# MPI program under srun aborts in MPI_Init, even with -n 1
MpiDefault=pmix
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
# no mail on this box (the default /usr/bin/mail is absent and logs an error)
MailProg=/bin/true
SchedulerType=sched/backfill
# cons_tres + CR_CPU: jobs share the node, one CPU per task
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
# a node that restarts comes back by itself instead of staying DOWN
ReturnToService=2
InactiveLimit=0
KillWait=30
MinJobAge=300
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
)
  # slurmd 22.05 loads a cgroup plugin whatever ProctrackType/TaskPlugin say. On a cgroup v2 host
  # it asks systemd (dbus) for a scope, which fails when systemd did not start slurmd: then let it
  # build its cgroup by hand. (No effect on cgroup v1.)
  local newcg="$MARK
CgroupPlugin=autodetect
IgnoreSystemdOnFailure=yes"
  local f
  for f in "$CONF" "$CGCONF"; do
    if [ -f "$f" ] && ! head -n1 "$f" | grep -qF "$MARK"; then
      die "$f exists and was not written by this script; not touching it"
    fi
  done
  if [ "$(cat "$CONF" 2>/dev/null)" != "$new" ] || [ "$(cat "$CGCONF" 2>/dev/null)" != "$newcg" ]; then
    # a changed node/partition needs fresh daemons, not just a reconfigure
    stop "$DIR/slurmd.pid" slurmd
    stop "$DIR/slurmctld.pid" slurmctld
    mkdir -p "$(dirname "$CONF")"
    printf '%s\n' "$new" > "$CONF"
    printf '%s\n' "$newcg" > "$CGCONF"
    echo "wrote $CONF and $CGCONF (node $NODE, $cpus CPUs, ${mem} MB)"
  fi
}

up() {
  # libpmix-dev: the mpi/pmix plugin (our MpiDefault) dlopens .../pmix2/lib/libpmix.so, the
  # unversioned name only the -dev package ships, and nothing depends on it: without it every srun
  # fails "can not load PMIx library". `make setup` pulls it in anyway (dolfinx -> libopenmpi-dev).
  local pkgs="slurm-wlm munge libpmix-dev"
  if ! dpkg -s $pkgs >/dev/null 2>&1; then
    echo "installing $pkgs ..."
    apt-get update -qq
    # no recommends: they are ~25 optional plugin and -dev packages
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $pkgs
  fi
  mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log"

  # munge: Debian's postinst normally creates the key; make one if not. Every host of a real
  # cluster needs the same key — here there is only one host.
  if [ ! -s /etc/munge/munge.key ]; then
    mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0600 /etc/munge/munge.key
  fi
  # munged as the munge user (it refuses a key it does not own). If a munged is already serving
  # (systemd started it on install), use that one and leave it to systemd.
  if ! munge_ok; then
    install -d -o munge -g munge -m 0755 /run/munge
    install -d -o munge -g munge -m 0700 "$DIR/munge"   # its pid and log, writable by munge
    runuser -u munge -- munged --pid-file="$DIR/munge/munged.pid" --log-file="$DIR/munge/munged.log"
    for _ in $(seq 20); do munge_ok && break; sleep 0.5; done
    munge_ok || die "munged did not start; see $DIR/munge/munged.log"
  fi

  # that cgroup plugin also means: no mounted cgroup filesystem (some chroots/containers), no slurmd
  mountpoint -q /sys/fs/cgroup ||
    die "/sys/fs/cgroup is not mounted; slurmd 22.05 cannot start without cgroups (v1 or v2)"

  write_conf
  # both daemons fork into the background and write their pid files (paths from slurm.conf)
  alive "$DIR/slurmctld.pid" slurmctld || slurmctld ||
    die "slurmctld did not start: $(tail -n 3 "$DIR/log/slurmctld.log" 2>/dev/null)"
  alive "$DIR/slurmd.pid" slurmd || slurmd ||
    die "slurmd did not start: $(tail -n 3 "$DIR/log/slurmd.log" 2>/dev/null)"

  # bounded wait for the node to register; "idle" (or "mixed"/"alloc" if jobs already run)
  local state=""
  for _ in $(seq 60); do
    state=$(sinfo -h -n "$NODE" -o %T 2>/dev/null | head -n1 || true)
    case "$state" in idle|mixed|allocated) echo "slurm up: node $NODE $state"; sinfo; return 0;; esac
    sleep 1
  done
  die "node $NODE not idle after 60 s (state '${state:-no answer}'); see $DIR/log/slurmctld.log and slurmd.log"
}

down() {
  if alive "$DIR/slurmctld.pid" slurmctld; then
    # jobs first, so no slurmstepd or job process is left behind when slurmd goes
    scancel --full --quiet $(squeue -h -o %i 2>/dev/null) 2>/dev/null || true
    # a job that ignores SIGTERM gets SIGKILL after KillWait (30 s)
    for _ in $(seq 90); do [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break; sleep 0.5; done
  fi
  stop "$DIR/slurmd.pid" slurmd
  stop "$DIR/slurmctld.pid" slurmctld
  stop "$DIR/munge/munged.pid" munged   # only if `up` started it: a systemd munged has no pid file here
  echo "slurm down"
}

status() {
  local d
  for d in munge/munged slurmctld slurmd; do
    if alive "$DIR/$d.pid" "${d#*/}"; then echo "${d#*/}: running, pid $(cat "$DIR/$d.pid")"
    else echo "${d#*/}: not running (from up)"; fi
  done
  munge_ok && echo "munge: credentials ok" || echo "munge: not working"
  if alive "$DIR/slurmctld.pid" slurmctld; then sinfo; squeue; fi
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) status ;;
  *) die "usage: $0 up|down|status" ;;
esac
