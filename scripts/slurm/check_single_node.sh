#!/usr/bin/env bash
# Checks the Slurm recipe on a one-node Slurm cluster of its own (docs/sweeps.md): starts munged, slurmctld
# and slurmd from a scratch folder (own key, socket, ports, configuration and state; nothing under /etc changes),
# submits a sweep with submit.sh (a job array of shards and the dependent merge), waits, checks that the merged
# files hold the unsharded bytes, and stops the daemons, whatever happens.
#   scripts/slurm/check_single_node.sh [EXPERIMENT.json [N [compare options]]]
# Default: bench/experiments/regression.json as 4 shards. MAGBENCH names the program (as for submit.sh).
# Exit status: 0 the bytes agree; 1 they do not, or a job failed; 77 Slurm or munge is not installed (the
# ctest reports a skip); 2 bad arguments. Needs Debian's slurm-wlm and munge; runs as root or as any user.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
experiment=${1:-$repo/bench/experiments/regression.json}
shards=${2:-4}
shift $(($# > 2 ? 2 : $#))
magbench=${MAGBENCH:-$repo/build/release/magbench}
[ -x "$magbench" ] || { echo "check_single_node.sh: $magbench is not a program (set MAGBENCH)" >&2; exit 2; }
export MAGBENCH=$magbench

for program in munged slurmctld slurmd sbatch scontrol squeue sinfo; do
  if ! command -v "$program" > /dev/null; then
    echo "check_single_node.sh: skipped: $program is not installed (Debian: apt-get install slurm-wlm munge;" \
      "scripts/setup.sh test installs them)" >&2
    exit 77
  fi
done

# Every wait is bounded (10 + 30 + 90 s, and 10 s to stop), and every daemon runs under timeout(1): even if this
# script is killed outright (a ctest timeout), no daemon lives longer than daemon_lifetime seconds.
daemon_lifetime=180
deadline() { echo $((SECONDS + $1)); }

# A short path: munged's socket path must fit in 108 bytes. 0755: munged wants its socket's folder searchable.
scratch=$(mktemp -d /tmp/magbench-slurm.XXXXXX)
chmod 0755 "$scratch"
slurm_pids=()
munged_pid=
ok=no
cleanup() {
  set +e
  if [ -f "$scratch/slurm.conf" ]; then
    SLURM_CONF=$scratch/slurm.conf timeout 10 scancel --quiet --user="$(id -un)" 2> /dev/null
    SLURM_CONF=$scratch/slurm.conf timeout 10 scontrol shutdown > /dev/null 2>&1
  fi
  local end
  end=$(deadline 10)
  for pid in "${slurm_pids[@]}"; do
    while kill -0 "$pid" 2> /dev/null && [ $SECONDS -lt "$end" ]; do sleep 0.2; done
    kill "$pid" 2> /dev/null  # a daemon that scontrol shutdown did not stop
  done
  [ -z "$munged_pid" ] || kill "$munged_pid" 2> /dev/null  # after slurmctld and slurmd: they talk to it
  wait 2> /dev/null
  if [ "$ok" != yes ]; then
    for log in "$scratch"/*.log "$scratch"/out/logs/*.out; do
      [ -f "$log" ] && { echo "--- $log (last lines)" >&2; tail -n 15 "$log" >&2; }
    done
  fi
  rm -rf "$scratch"
}
trap cleanup EXIT
trap 'exit 1' INT TERM HUP

# The unsharded run first, before any daemon starts: its time does not count against their lifetime.
"$MAGBENCH" compare "$experiment" "$@" -o "$scratch/whole" 2> "$scratch/whole.log" ||
  { echo "check_single_node.sh: the unsharded compare failed: $(cat "$scratch/whole.log")" >&2; exit 2; }

# Ports the kernel gives as free (perl-base is in every Debian system).
free_port() {
  perl -MIO::Socket::INET -e 'print IO::Socket::INET->new(LocalAddr => "127.0.0.1", LocalPort => 0)->sockport'
}
ctld_port=$(free_port)
slurmd_port=$(free_port)
while [ "$slurmd_port" = "$ctld_port" ]; do slurmd_port=$(free_port); done
user=$(id -un)
host=$(hostname -s)
mkdir -p "$scratch/state" "$scratch/spool"

# A random key of munge's default size (mungekey takes seconds to make one).
head -c 1024 /dev/urandom > "$scratch/munge.key"
chmod 0400 "$scratch/munge.key"
timeout "$daemon_lifetime" munged --foreground --socket="$scratch/munge.socket" --key-file="$scratch/munge.key" \
  --pid-file="$scratch/munged.pid" --seed-file="$scratch/munged.seed" --log-file="$scratch/munged.log" \
  > /dev/null 2>&1 &
munged_pid=$!

# One node with 4 CPUs whatever the machine has (config_overrides): the shards start together. The scheduler
# runs at most a second apart (sched_interval), so that the merge starts as soon as its dependency is met.
cat > "$scratch/slurm.conf" << EOF
ClusterName=magbench-check
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$scratch/munge.socket
StateSaveLocation=$scratch/state
SlurmdSpoolDir=$scratch/spool
SlurmctldPidFile=$scratch/slurmctld.pid
SlurmdPidFile=$scratch/slurmd.pid
SlurmctldLogFile=$scratch/slurmctld.log
SlurmdLogFile=$scratch/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=1
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
ReturnToService=2
NodeName=checknode NodeHostname=$host NodeAddr=127.0.0.1 CPUs=4 State=UNKNOWN
PartitionName=check Nodes=checknode Default=YES MaxTime=10 State=UP
EOF
export SLURM_CONF=$scratch/slurm.conf
# The caller's settings for a real cluster (sbatch's input variables, SLURM_CLUSTERS) must not reach this one.
for variable in "${!SBATCH_@}" SLURM_CLUSTERS; do unset "$variable"; done

end=$(deadline 10)
until [ -S "$scratch/munge.socket" ]; do
  [ $SECONDS -lt "$end" ] || { echo "check_single_node.sh: munged did not start" >&2; exit 1; }
  sleep 0.2
done
timeout "$daemon_lifetime" slurmctld -D -c -f "$SLURM_CONF" > "$scratch/slurmctld.out" 2>&1 &
slurm_pids+=($!)
timeout "$daemon_lifetime" slurmd -D -N checknode -f "$SLURM_CONF" > "$scratch/slurmd.out" 2>&1 &
slurm_pids+=($!)
end=$(deadline 30)
until [ "$(sinfo -h -n checknode -o %T 2> /dev/null)" = idle ]; do
  [ $SECONDS -lt "$end" ] || { echo "check_single_node.sh: the node did not come up within 30 s" >&2; exit 1; }
  sleep 0.3
done

ids=$("$here/submit.sh" "$experiment" "$shards" "$scratch/out" "$@")
read -r array merge <<< "$ids"

# The distinct states of a job's tasks ("" while scontrol cannot say).
state() { scontrol show job "$1" -o 2> /dev/null | grep -o 'JobState=[A-Z_]*' | sort -u | tr '\n' ' ' || true; }
end=$(deadline 90)
while :; do
  s=$(state "$merge")
  case "$s" in
    "JobState=COMPLETED ") break ;;
    *PENDING* | *RUNNING* | *CONFIGURING* | *COMPLETING* | "") ;;
    *) echo "check_single_node.sh: the merge job $merge ended as $s; the shards: $(state "$array")" >&2; exit 1 ;;
  esac
  [ $SECONDS -lt "$end" ] || { echo "check_single_node.sh: the jobs did not finish within 90 s" >&2; exit 1; }
  sleep 0.5
done
[ "$(state "$array")" = "JobState=COMPLETED " ] ||
  { echo "check_single_node.sh: the shards ended as $(state "$array")" >&2; exit 1; }

# Every shard ran as its own array task, and the merged files are the unsharded bytes (time.csv holds
# timings, which differ from run to run).
for ((i = 1; i <= shards; ++i)); do
  [ -f "$scratch/out/shards/$i/trials.json" ] || { echo "check_single_node.sh: shard $i wrote nothing" >&2; exit 1; }
  [ -f "$scratch/out/logs/shard-$((i - 1)).out" ] ||
    { echo "check_single_node.sh: no log of task $((i - 1))" >&2; exit 1; }
done
for file in results.csv results.json SUMMARY.md; do
  cmp "$scratch/whole/$file" "$scratch/out/$file" || exit 1
done
ok=yes
echo "check_single_node.sh: $shards shards as Slurm array job $array, merged by job $merge: the unsharded bytes"
