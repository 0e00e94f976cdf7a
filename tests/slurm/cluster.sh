#!/usr/bin/env bash
# A real single-node Slurm (munge, slurmctld, slurmd from Debian's packages) in a scratch
# directory, for tests/slurm.rs: runs examples/sweeps/slurm.sbatch as written (a job array of
# shards, then the afterok merge), waits for the merge job and stops the daemons.
#
#   tests/slurm/cluster.sh WORK SPEC OUT BIN SHARDS
#
# WORK: scratch directory (config, state, logs); SPEC, OUT, BIN: as in slurm.sbatch; SHARDS:
# array size. Exits 0 when the merge job completed, else prints the logs and exits 1.
set -euo pipefail
WORK=$1 SPEC=$2 OUT=$3 BIN=$4 SHARDS=$5
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$WORK"/{state,spool,logs}
WORK=$(cd "$WORK" && pwd)
NODE=$(hostname -s)

cleanup() {
  local pids=""
  for p in slurmd slurmctld; do
    [ -f "$WORK/$p.pid" ] && pids="$pids $(cat "$WORK/$p.pid")"
  done
  if [ -n "${OUR_MUNGED:-}" ] && [ -f /run/munge/munged.pid ]; then
    pids="$pids $(cat /run/munge/munged.pid)"
  fi
  [ -n "$pids" ] || return 0
  kill $pids 2>/dev/null || true
  # wait up to 10 s, then kill: a next run must find the ports free
  for _ in $(seq 20); do
    kill -0 $pids 2>/dev/null || return 0
    sleep 0.5
  done
  kill -9 $pids 2>/dev/null || true
}
trap cleanup EXIT

fail() {
  echo "slurm test: $*" >&2
  for f in "$WORK"/logs/* "$WORK"/run/*.log; do
    [ -f "$f" ] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
  done
  exit 1
}

[ "$(id -u)" = 0 ] || fail "needs root (it starts munged, slurmctld and slurmd)"
for p in slurmctld slurmd; do
  pgrep -x "$p" >/dev/null && fail "a $p is already running; this test starts its own cluster"
done

# munge authenticates every message between the Slurm daemons and clients
munge_works() { munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; }
if ! munge_works; then
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  [ -f /etc/munge/munge.key ] || mungekey --create --keyfile /etc/munge/munge.key
  munged --force 2>/dev/null || fail "munged did not start"
  OUR_MUNGED=1
  munge_works || fail "munge does not authenticate"
fi

export SLURM_CONF="$WORK/slurm.conf"
cat > "$SLURM_CONF" <<CONF
ClusterName=pdesync-ci
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmdParameters=config_overrides
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/logs/slurmctld.log
SlurmdLogFile=$WORK/logs/slurmd.log
MinJobAge=600
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=ci Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF

slurmctld -i || fail "slurmctld did not start"
slurmd || fail "slurmd did not start"
for _ in $(seq 60); do
  state=$(sinfo -h -n "$NODE" -o %T 2>/dev/null || true)
  [ "$state" = idle ] && break
  sleep 1
done
[ "$state" = idle ] || fail "node $NODE is '$state', not idle"

# the documented example, unchanged: it submits the array and the merge (afterok)
mkdir -p "$WORK/run"
cd "$WORK/run"
ids=$(ARRAY="0-$((SHARDS - 1))" SPEC="$SPEC" OUT="$OUT" BIN="$BIN" \
  bash "$ROOT/examples/sweeps/slurm.sbatch") || fail "submission failed"
merge=$(echo "$ids" | awk '/merge/ { print $NF }')
[ -n "$merge" ] || fail "no merge job id in: $ids"
for _ in $(seq 600); do
  state=$(scontrol show job "$merge" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2)
  case "$state" in
    COMPLETED) echo "slurm test: $(echo $ids), completed"; exit 0 ;;
    FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|DEADLINE) fail "merge job $merge: $state" ;;
  esac
  # a failed shard leaves the merge pending forever (DependencyNeverSatisfied)
  if scontrol show job "$merge" 2>/dev/null | grep -q DependencyNeverSatisfied; then
    fail "a shard failed; the merge can never run"
  fi
  sleep 1
done
fail "the merge job $merge did not finish in 600 s"
