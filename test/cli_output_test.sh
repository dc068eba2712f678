#!/usr/bin/env bash
# `feeler reconstruct` outputs: a failed write is an error (exit 1), never a
# directory whose summary.json contradicts its files; a rerun replaces the old
# outputs. The full-disk case needs a tiny tmpfs (root); it is skipped without.
set -uo pipefail
feeler=$1
source_dir=$2
scratch=$(mktemp -d)
tiny=$scratch/tiny
cleanup() {
  mountpoint -q "$tiny" 2>/dev/null && umount "$tiny"
  rm -rf "$scratch"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; exit 1; }

log=$source_dir/data/logs/sample
"$feeler" reconstruct "$log" -o "$scratch/out" >"$scratch/log" 2>&1 ||
  fail "first run exited $?: $(cat "$scratch/log")"
[ -s "$scratch/out/summary.json" ] || fail "no summary.json"
[ -s "$scratch/out/report.html" ] || fail "no report.html (is matplotlib installed?)"
echo "mine" >"$scratch/out/notes.txt"

# A rerun with --no-report: report.html of the first run is gone, other files stay.
"$feeler" reconstruct "$log" -o "$scratch/out" --no-report >"$scratch/log" 2>&1 ||
  fail "rerun exited $?: $(cat "$scratch/log")"
[ ! -e "$scratch/out/report.html" ] || fail "stale report.html kept after --no-report"
[ "$(cat "$scratch/out/notes.txt")" = mine ] || fail "a file of the user was touched"
ls -a "$scratch" | grep -q partial && fail "staging directory left: $(ls -a "$scratch")"

# Output is a file: exit 1 (an output failure), nothing printed as success.
touch "$scratch/file"
"$feeler" reconstruct "$log" -o "$scratch/file" --no-report >"$scratch/log" 2>&1
rc=$?
[ $rc = 1 ] || fail "output into a file: exit $rc: $(cat "$scratch/log")"
grep -q reconstructed "$scratch/log" && fail "success printed: $(cat "$scratch/log")"

# A full disk: a 64 KiB tmpfs holds the old outputs' summary, not a new run.
mkdir -p "$tiny"
if mount -t tmpfs -o size=64k tmpfs "$tiny" 2>/dev/null; then
  mkdir "$tiny/out"
  echo '{"contacts": 676}' >"$tiny/out/summary.json"
  "$feeler" reconstruct "$log" -o "$tiny/out" --no-report >"$scratch/log" 2>&1
  rc=$?
  [ $rc = 1 ] || fail "full disk: exit $rc: $(cat "$scratch/log")"
  grep -q reconstructed "$scratch/log" && fail "full disk: success printed"
  grep -q "write\|cannot" "$scratch/log" || fail "full disk: message: $(cat "$scratch/log")"
  [ "$(cat "$tiny/out/summary.json")" = '{"contacts": 676}' ] ||
    fail "full disk: the old summary.json was changed"
  [ "$(ls "$tiny/out")" = summary.json ] || fail "full disk: files left: $(ls "$tiny/out")"
  ls -a "$tiny" | grep -q partial && fail "full disk: staging directory left"
else
  echo "full-disk case skipped (no tmpfs mount without root)"
fi
# A device that is always full: every verb's write failure is exit 1.
"$feeler" decode "$log" -o /dev/full >"$scratch/log" 2>&1
rc=$?
[ $rc = 1 ] || fail "decode -o /dev/full: exit $rc: $(cat "$scratch/log")"
grep -q "/dev/full: write failed" "$scratch/log" || fail "decode message: $(cat "$scratch/log")"
"$feeler" excite chirp -o /dev/full >"$scratch/log" 2>&1
rc=$?
[ $rc = 1 ] || fail "excite -o /dev/full: exit $rc: $(cat "$scratch/log")"

# Input errors: exit 2, naming the option or key.
"$feeler" identify "$log" -o "$scratch/ident" --method welch --segment -5 >"$scratch/log" 2>&1
rc=$?
[ $rc = 2 ] || fail "identify --segment -5: exit $rc: $(cat "$scratch/log")"
grep -q -- "--segment" "$scratch/log" || fail "--segment not named: $(cat "$scratch/log")"
scenario=$source_dir/data/scenarios/pool_wall.yaml
"$feeler" simulate "$scenario" -o "$scratch/sim" --duration 2e6 >"$scratch/log" 2>&1
rc=$?
[ $rc = 2 ] || fail "simulate --duration 2e6: exit $rc: $(cat "$scratch/log")"
grep -q "duration_s" "$scratch/log" || fail "duration_s not named: $(cat "$scratch/log")"
"$feeler" reconstruct "$log" -o "$scratch/o2" --set sensors.mocap.max_gap_s=1e6 \
  >"$scratch/log" 2>&1
rc=$?
[ $rc = 2 ] || fail "max_gap_s=1e6: exit $rc: $(cat "$scratch/log")"
grep -q "sensors.mocap.max_gap_s: must be in" "$scratch/log" ||
  fail "max_gap_s message: $(cat "$scratch/log")"

# Not enough space for the simulated log: exit 1 before anything is written.
if mountpoint -q "$tiny"; then
  "$feeler" simulate "$scenario" -o "$tiny/sim" --duration 600 >"$scratch/log" 2>&1
  rc=$?
  [ $rc = 1 ] || fail "simulate onto a full disk: exit $rc: $(cat "$scratch/log")"
  grep -q "MB are free" "$scratch/log" || fail "space message: $(cat "$scratch/log")"
  [ ! -e "$tiny/sim" ] || fail "simulate wrote into a disk that cannot hold the log"
fi
echo "cli output test passed"
