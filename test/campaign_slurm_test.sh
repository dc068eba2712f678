#!/usr/bin/env bash
# The Slurm engine: `feeler campaign slurm` writes a job array over the
# shards and a merge job after it. Checked (1) by bash and by running one array
# task by hand with SLURM_ARRAY_TASK_ID set, and (2) on a real single-node
# Slurm started here: munged with its own key and socket, slurmctld and slurmd
# on free ports with a slurm.conf in a temporary directory; the array and the
# merge are submitted, waited for and checked, then the daemons are stopped.
set -uo pipefail
feeler=$1
scratch=$(mktemp -d)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null; done
  sleep 0.5
  rm -rf "$scratch"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }

cat >"$scratch/spec.yaml" <<YAML
name: slurmtest
scenarios: [pool_wall]
seeds: {first: 1, count: 2}
duration_s: 4
effects:
  - id: none
  - id: encoder_offset
    values: [5, -5]
steps:
  - simulate
  - verb: reconstruct
    args: [--no-report]
figures:
  recall: reconstruct:accuracy.detection_recall
YAML

# (1) The generated scripts, without a cluster.
"$feeler" campaign slurm "$scratch/spec.yaml" -o "$scratch/fake" --shards 3 >"$scratch/log" 2>&1 ||
  fail "campaign slurm: $(cat "$scratch/log")"
for f in campaign.sbatch merge.sbatch submit.sh; do
  bash -n "$scratch/fake/$f" || fail "$f does not parse"
done
grep -q '^#SBATCH --array=0-2$' "$scratch/fake/campaign.sbatch" || fail "array line"
bash "$scratch/fake/campaign.sbatch" >/dev/null 2>"$scratch/err" && fail "ran outside an array task"
grep -q "SLURM_ARRAY_TASK_ID" "$scratch/err" || fail "message: $(cat "$scratch/err")"
SLURM_ARRAY_TASK_ID=1 bash "$scratch/fake/campaign.sbatch" >"$scratch/log" 2>&1 ||
  fail "array task 1 by hand: $(cat "$scratch/log")"
# 6 runs; shard 1/3 holds runs 1 and 4.
[ "$(ls "$scratch/fake/runs" | tr '\n' ' ')" = \
  "00001-pool_wall-none-s2-default.json 00004-pool_wall-encoder_offset.01-s1001-default.json " ] ||
  fail "shard 1/3 ran: $(ls "$scratch/fake/runs")"
bash "$scratch/fake/merge.sbatch" >"$scratch/log" 2>&1 || fail "merge by hand: $(cat "$scratch/log")"
grep -q "6 planned, 2 ok, 0 failed, 4 missing" "$scratch/log" || fail "$(cat "$scratch/log")"
echo "generated scripts: ok"

# (2) A real single-node Slurm.
for tool in munged slurmctld slurmd sbatch squeue sinfo; do
  command -v "$tool" >/dev/null || { echo "SKIP real Slurm: $tool not installed (slurm-wlm, munge)"; exit 0; }
done
[ "$(id -u)" = 0 ] || { echo "SKIP real Slurm: slurmd needs root here"; exit 0; }
d=$scratch/cluster
mkdir -p "$d/munge" "$d/state" "$d/spool" "$d/log"
chmod 700 "$d/munge"
freeport() { /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("", 0)); print(s.getsockname()[1])'; }
host=$(hostname -s)
head -c 1024 /dev/urandom >"$d/munge/munge.key"
chmod 400 "$d/munge/munge.key"
munged --key-file="$d/munge/munge.key" --socket="$d/munge/socket" --pid-file="$d/munge/pid" \
  --log-file="$d/munge/log" --seed-file="$d/munge/seed" -f >"$scratch/munged.out" 2>&1 ||
  { echo "SKIP real Slurm: munged did not start: $(cat "$scratch/munged.out")"; exit 0; }
pids+=("$(cat "$d/munge/pid")")
cat >"$d/slurm.conf" <<CONF
ClusterName=feelertest
SlurmctldHost=$host
SlurmctldPort=$(freeport)
SlurmdPort=$(freeport)
SlurmUser=$(id -un)
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$d/munge/socket
StateSaveLocation=$d/state
SlurmdSpoolDir=$d/spool
SlurmctldPidFile=$d/slurmctld.pid
SlurmdPidFile=$d/slurmd.pid
SlurmctldLogFile=$d/log/slurmctld.log
SlurmdLogFile=$d/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$d/slurm.conf
slurmctld -i >"$scratch/ctld.out" 2>&1 || { echo "SKIP real Slurm: slurmctld: $(cat "$scratch/ctld.out")"; exit 0; }
for _ in $(seq 50); do [ -s "$d/slurmctld.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$d/slurmctld.pid")")
slurmd >"$scratch/slurmd.out" 2>&1 || { echo "SKIP real Slurm: slurmd: $(cat "$scratch/slurmd.out")"; exit 0; }
for _ in $(seq 50); do [ -s "$d/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$d/slurmd.pid")")
idle=""
for _ in $(seq 100); do
  idle=$(sinfo -h -o %t 2>/dev/null)
  [ "$idle" = idle ] && break
  sleep 0.2
done
[ "$idle" = idle ] || { echo "SKIP real Slurm: node not idle ('$idle'): $(tail -3 "$d/log/slurmctld.log")"; exit 0; }

"$feeler" campaign slurm "$scratch/spec.yaml" -o "$scratch/real" --shards 3 >/dev/null 2>&1 ||
  fail "campaign slurm"
sbatch --test-only "$scratch/real/campaign.sbatch" >"$scratch/test_only" 2>&1 ||
  fail "sbatch --test-only: $(cat "$scratch/test_only")"
ids=$(bash "$scratch/real/submit.sh") || fail "submit.sh: $ids"
read -r array merge <<<"$ids"
for _ in $(seq 600); do
  [ -z "$(squeue -h -j "$array,$merge" 2>/dev/null)" ] && break
  sleep 0.1
done
[ -z "$(squeue -h -j "$array,$merge" 2>/dev/null)" ] || fail "jobs still queued: $(squeue)"
[ -f "$scratch/real/slurm/merge.out" ] || fail "the merge job did not run: $(tail -5 "$d/log/slurmctld.log")"
grep -q "6 planned, 6 ok, 0 failed, 0 missing" "$scratch/real/slurm/merge.out" ||
  fail "merge after the array: $(cat "$scratch/real/slurm/merge.out"; cat "$scratch"/real/slurm/shard_*.out)"
[ -s "$scratch/real/report.html" ] || fail "no report.html"
for i in 0 1 2; do
  grep -q "runs: 6 in the campaign, 2 in this shard" "$scratch/real/slurm/shard_$i.out" ||
    fail "array task $i: $(cat "$scratch/real/slurm/shard_$i.out")"
done
echo "real Slurm (array $array, merge $merge after it): ok"
