#!/usr/bin/env bash
# The GNU parallel recipe of docs/campaigns.md: three shards run by
# `parallel`, then one merge; the result equals a single-process run.
set -uo pipefail
feeler=$1
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
if ! command -v parallel >/dev/null; then
  echo "SKIP: GNU parallel not installed (Debian package 'parallel')"
  exit 0
fi
cat >"$scratch/spec.yaml" <<YAML
name: sharded
scenarios: [pool_wall]
seeds: [1, 2]
duration_s: 4
effects:
  - id: none
  - id: time_offset
    values: [0.02]
steps:
  - simulate
  - verb: reconstruct
    args: [--no-report]
figures:
  contact_rms_m: reconstruct:accuracy.contact_error_rms_m
  taps: reconstruct:taps
YAML
n=3
parallel --will-cite --halt never -j 2 "$feeler" campaign run "$scratch/spec.yaml" \
  -o "$scratch/par" --shard {}/$n ::: $(seq 0 $((n - 1))) >"$scratch/log" 2>&1 ||
  fail "parallel: $(cat "$scratch/log")"
"$feeler" campaign merge "$scratch/par" >"$scratch/merge" 2>&1 || fail "$(cat "$scratch/merge")"
grep -q "runs: 4 planned, 4 ok, 0 failed, 0 missing" "$scratch/merge" || fail "$(cat "$scratch/merge")"
# Deterministic: the same runs in one process give the same figures.
"$feeler" campaign run "$scratch/spec.yaml" -o "$scratch/one" --jobs 2 >/dev/null 2>&1 ||
  fail "single-process run"
"$feeler" campaign merge "$scratch/one" >/dev/null 2>&1 || fail "merge one"
# (column 11 is the run's wall time)
drop_time() { awk -F, -v OFS=, '{ $11 = ""; print }' "$1"; }
diff <(drop_time "$scratch/par/runs.csv") <(drop_time "$scratch/one/runs.csv") >"$scratch/diff" ||
  fail "sharded and single runs differ: $(cat "$scratch/diff")"
echo "campaign parallel: ok"
