#!/usr/bin/env bash
# `feeler decode` as a user runs it: exit codes, messages, output columns.
set -uo pipefail
feeler=$1
source_dir=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$feeler" decode "$source_dir/data/logs/sample" -o "$scratch/out.csv" >"$scratch/log" 2>&1 ||
  fail "decode of the sample log exited $?: $(cat "$scratch/log")"
grep -q "decoded 773" "$scratch/log" || fail "summary: $(cat "$scratch/log")"
[ "$(head -1 "$scratch/out.csv")" = "stamp_ns,fx,fy,fz,mx,my,mz,theta1,theta2,reset" ] ||
  fail "header"
[ "$(wc -l <"$scratch/out.csv")" = 774 ] || fail "row count"

# Missing directory: exit 2, one line.
"$feeler" decode "$scratch/none" -o "$scratch/x.csv" 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "missing dir exit $rc"
[ "$(wc -l <"$scratch/err")" = 1 ] || fail "missing dir message: $(cat "$scratch/err")"

# Directory without haptic.csv: exit 2.
mkdir "$scratch/empty"
"$feeler" decode "$scratch/empty" -o "$scratch/x.csv" 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "no haptic.csv exit $rc"
grep -q "haptic.csv: cannot open" "$scratch/err" || fail "message: $(cat "$scratch/err")"

# Random bytes: never a crash; no valid frame → exit 2.
mkdir "$scratch/junk"
{ echo "stamp_ns,data"; head -c 20000 /dev/urandom; } >"$scratch/junk/haptic.csv"
"$feeler" decode "$scratch/junk" -o "$scratch/x.csv" >/dev/null 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "junk exit $rc: $(cat "$scratch/err")"

# Corrupted rows among valid ones: exit 0, damage reported.
mkdir "$scratch/corrupt"
cp "$source_dir/data/logs/sample/log.yaml" "$scratch/corrupt/"
awk 'NR==100{print "123,garbage"; next} NR==200{print $0",x"; next} {print}' \
  "$source_dir/data/logs/sample/haptic.csv" >"$scratch/corrupt/haptic.csv"
"$feeler" decode "$scratch/corrupt" -o "$scratch/c.csv" >"$scratch/log" 2>&1 ||
  fail "corrupt exit $?"
grep -q "rejected 2" "$scratch/log" || fail "corrupt summary: $(cat "$scratch/log")"
grep -q "haptic.csv:200: 3 columns, expected 2" "$scratch/log" || fail "location"

# Bad config override: exit 2 naming the key.
"$feeler" decode "$source_dir/data/logs/sample" -o "$scratch/x.csv" --set rod.length_m=-0.4 \
  2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "bad --set exit $rc"
grep -q "rod.length_m: must be > 0, got -0.4" "$scratch/err" || fail "$(cat "$scratch/err")"

# simulate: a given --duration or --seed out of range is an error, not ignored.
for bad in "--duration -1" "--duration nan" "--seed -1"; do
  # shellcheck disable=SC2086
  "$feeler" simulate "$source_dir/data/scenarios/pool_wall.yaml" -o "$scratch/sim" $bad \
    >/dev/null 2>"$scratch/err"
  rc=$?
  [ $rc = 2 ] || fail "simulate $bad exit $rc: $(cat "$scratch/err")"
  [ ! -e "$scratch/sim/haptic.csv" ] || fail "simulate $bad wrote a log"
done
# --config naming a directory is an error (it used to fall back to the defaults).
"$feeler" decode "$source_dir/data/logs/sample" -o "$scratch/x.csv" --config "$scratch" \
  2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "--config DIR exit $rc"
grep -q "is a directory, not a config file" "$scratch/err" || fail "$(cat "$scratch/err")"
echo "cli: all checks passed"
