#!/usr/bin/env bash
# A single-node Slurm for the tests: munged + slurmctld + slurmd started by hand (no systemd), all state
# under DIR, loopback only. Usage: cluster.sh start DIR | cluster.sh stop DIR
# After `start`, `source DIR/env.sh` sets SLURM_CONF so sbatch/squeue/sacct talk to this cluster.
set -euo pipefail
cmd=$1; D=$(cd "$2" && pwd)
if [ "$cmd" = stop ]; then
  for p in slurmd slurmctld munged; do
    [ -f "$D/$p.pid" ] && kill "$(cat "$D/$p.pid")" 2>/dev/null || true
  done
  exit 0
fi
HOST=$(hostname)
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
mkdir -p "$D/state" "$D/spool" "$D/munge"
chmod 0755 "$D/munge"
[ -f /etc/munge/munge.key ] || /usr/sbin/mungekey --create --keyfile=/etc/munge/munge.key 2>/dev/null || \
  dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
install -m 0400 -o root -g root /etc/munge/munge.key "$D/munge.key"
/usr/sbin/munged --key-file="$D/munge.key" --socket="$D/munge/munge.socket" --pid-file="$D/munged.pid" \
  --log-file="$D/munged.log" --seed-file="$D/munge.seed" --force
cat > "$D/slurm.conf" <<CONF
ClusterName=egohafltest
SlurmctldHost=$HOST
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$D/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
SlurmctldPort=$((6900 + RANDOM % 500))
SlurmdPort=$((7500 + RANDOM % 500))
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
echo "export SLURM_CONF=$D/slurm.conf" > "$D/env.sh"
export SLURM_CONF=$D/slurm.conf
/usr/sbin/slurmctld -f "$D/slurm.conf"
/usr/sbin/slurmd -f "$D/slurm.conf"
for _ in $(seq 1 100); do
  s=$(sinfo -h -o %T 2>/dev/null | head -n 1 || true)
  [ "$s" = idle ] && exit 0
  sleep 0.2
done
echo "slurm did not become idle (state: ${s:-none}); logs in $D" >&2
exit 1
