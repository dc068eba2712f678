#!/usr/bin/env bash
# `feeler campaign run|merge` with the real verbs: simulate + reconstruct on
# short pool_wall logs and identify on a bench log, --jobs 2, a failing run
# recorded without stopping the others, resume, the merged tables.
set -uo pipefail
feeler=$1
source_dir=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

cat >"$scratch/mission.yaml" <<YAML
name: mission
scenarios: [pool_wall]
seeds: [1, 2]
duration_s: 6
configs:
  - name: base
  - name: broken        # an invalid config value: simulate exits 2
    simulate: [config.rod.length_m=-1]
steps:
  - simulate
  - verb: reconstruct
    args: [--no-report]
figures:
  contact_rms_m: reconstruct:accuracy.contact_error_rms_m
  recall: reconstruct:accuracy.detection_recall
  contacts: reconstruct:contacts
YAML
"$feeler" campaign run "$scratch/mission.yaml" -o "$scratch/m" --jobs 2 >"$scratch/log" 2>&1
rc=$?
[ $rc = 1 ] || fail "a campaign with failed runs exits 1, got $rc: $(cat "$scratch/log")"
grep -q "runs: 4 in the campaign, 4 in this shard, 0 already done, 2 ok, 2 failed" "$scratch/log" ||
  fail "summary: $(cat "$scratch/log")"
grep -q '^\[4/4\] ' "$scratch/log" || fail "progress lines: $(cat "$scratch/log")"
ok=$scratch/m/runs/00000-pool_wall-none-s1-base.json
bad=$scratch/m/runs/00001-pool_wall-none-s1-broken.json
[ -f "$ok" ] && [ -f "$bad" ] || fail "run files: $(ls "$scratch/m/runs")"
grep -q '"status": "ok"' "$ok" || fail "ok run: $(cat "$ok")"
grep -q '"contact_rms_m": 0.00' "$ok" || fail "figure not collected: $(cat "$ok")"
grep -q '"rc": 2' "$bad" || fail "failed run rc: $(cat "$bad")"
grep -q 'rod.length_m: must be > 0' "$bad" || fail "failed run error: $(cat "$bad")"

# Resume: nothing runs again.
"$feeler" campaign run "$scratch/mission.yaml" -o "$scratch/m" >"$scratch/log2" 2>&1
grep -q "4 already done, 0 ok, 0 failed" "$scratch/log2" || fail "resume: $(cat "$scratch/log2")"

"$feeler" campaign merge "$scratch/m" >"$scratch/merge" 2>&1 || fail "merge: $(cat "$scratch/merge")"
grep -q "runs: 4 planned, 2 ok, 2 failed, 0 missing" "$scratch/merge" || fail "$(cat "$scratch/merge")"
for f in runs.csv runs.json figures.csv figures.json by_parameter.csv report.html; do
  [ -s "$scratch/m/$f" ] || fail "merge wrote no $f"
done
grep -q "^figure,effect,scenario,config,n,mean,std,ci_low,ci_high,median,median_ci_low," \
  "$scratch/m/figures.csv" || fail "figures.csv header: $(head -1 "$scratch/m/figures.csv")"
grep -q "^contact_rms_m,none,pool_wall,base,2," "$scratch/m/figures.csv" ||
  fail "figures.csv: $(cat "$scratch/m/figures.csv")"

# A bad spec: exit 2 naming file, line and key.
printf 'steps: [simulate]\nscenarios: [pool_wall]\nseed: [1]\n' >"$scratch/bad.yaml"
"$feeler" campaign run "$scratch/bad.yaml" -o "$scratch/b" 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "bad spec exit $rc"
grep -q "bad.yaml:3: seed: unknown key" "$scratch/err" || fail "bad spec: $(cat "$scratch/err")"
"$feeler" campaign merge "$scratch/none" 2>"$scratch/err"
[ $? = 2 ] || fail "merge of a missing directory"

# identify on a bench log.
cat >"$scratch/bench.yaml" <<YAML
name: bench
scenarios: [bench_air_chirp]
seeds: [1]
duration_s: 25
steps:
  - simulate
  - verb: identify
    args: [--no-plot]
figures:
  rod_omega_rad_s: identify:rod.resonances_rad_s.0
  motor_fit_percent: identify:motor.fit_validation_percent
YAML
"$feeler" campaign run "$scratch/bench.yaml" -o "$scratch/bench" >"$scratch/log" 2>&1 ||
  fail "bench campaign: $(cat "$scratch/log"; cat "$scratch"/bench/runs/*.json)"
# The rod's first mode is 36.3 rad/s (README, bench identification); 1 rad/s
# allows for the shorter chirp.
w=$(sed -n 's/.*"rod_omega_rad_s": \([0-9.]*\).*/\1/p' "$scratch"/bench/runs/*.json)
awk -v w="$w" 'BEGIN { exit !(w > 35.3 && w < 37.3) }' || fail "rod omega '$w'"
echo "campaign cli: ok"
