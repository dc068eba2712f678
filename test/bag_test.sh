#!/usr/bin/env bash
# ROS 1 bags as other tools make and read them: the Python rosbag package writes
# a bag that `feeler convert` reads, and reads a bag that feeler writes.
set -uo pipefail
feeler=$1
source_dir=$2
py=/usr/bin/python3
script=$source_dir/test/bag_interop.py
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# Python writes a bag; feeler converts it to a directory; Python checks the rows.
$py "$script" write-bag "$scratch/py.bag" || fail "python could not write a bag"
"$feeler" convert "$scratch/py.bag" "$scratch/from_py" >"$scratch/log" 2>&1 ||
  fail "convert py.bag exited $?: $(cat "$scratch/log")"
grep -q "wrote haptic 500 motor_cmd 25 mocap 50 imu 100 depth 10" "$scratch/log" ||
  fail "counts: $(cat "$scratch/log")"
grep -q "rejected 2: bad_array_length 1 bad_message 1" "$scratch/log" ||
  fail "rejections: $(cat "$scratch/log")"
grep -q "py.bag:/bluerov2/imu:101: length fields do not fit" "$scratch/log" || fail "location: $(cat "$scratch/log")"
$py "$script" check-dir "$scratch/from_py" || exit 1

# feeler writes a bag from a directory; Python checks topics, types, counts, values.
$py "$script" write-dir "$scratch/dir" || fail "python could not write a log directory"
"$feeler" convert "$scratch/dir" "$scratch/feeler.bag" >"$scratch/log" 2>&1 ||
  fail "convert to a bag exited $?: $(cat "$scratch/log")"
$py "$script" check-bag "$scratch/feeler.bag" || exit 1

# A truncated bag: converted up to the cut, the damage reported.
size=$(stat -c %s "$scratch/py.bag")
head -c $((size / 2)) "$scratch/py.bag" >"$scratch/cut.bag"
"$feeler" convert "$scratch/cut.bag" "$scratch/cut" >"$scratch/log" 2>&1 ||
  fail "truncated bag exited $?: $(cat "$scratch/log")"
grep -q "bag_truncated 1" "$scratch/log" || fail "truncation not reported: $(cat "$scratch/log")"

# simulate --bag: the bag holds the same log as the directory beside it.
"$feeler" simulate "$source_dir/data/scenarios/pool_wall.yaml" --duration 3 -o "$scratch/sim" \
  --bag "$scratch/sim/log.bag" >"$scratch/log" 2>&1 || fail "simulate --bag exited $?: $(cat "$scratch/log")"
"$feeler" convert "$scratch/sim/log.bag" "$scratch/sim_back" >"$scratch/log" 2>&1 ||
  fail "convert of the simulated bag exited $?: $(cat "$scratch/log")"
cmp -s "$scratch/sim/haptic.csv" "$scratch/sim_back/haptic.csv" || fail "haptic.csv differs"
for f in mocap imu; do
  [ "$(wc -l <"$scratch/sim/$f.csv")" -ge 100 ] || fail "simulated $f.csv is short"
  # Stamp 0 cannot be stored in a bag (counted as stamp_not_storable); all others are kept.
  diff <(cut -d, -f1 "$scratch/sim/$f.csv" | grep -vx 0) <(cut -d, -f1 "$scratch/sim_back/$f.csv") \
    >/dev/null || fail "$f stamps differ"
done

# Random bytes replaced all over the simulated bag: never a crash; the damage is
# reported (not always: a byte of a frame's text or of padding may change unseen).
reported=0
for seed in 1 2 3 4 5 6 7 8; do
  $py "$script" flip "$scratch/sim/log.bag" "$scratch/flip.bag" $seed 20
  "$feeler" convert "$scratch/flip.bag" "$scratch/flip_$seed" >"$scratch/log" 2>&1
  rc=$?
  [ $rc = 0 ] || [ $rc = 2 ] || fail "damaged bag (seed $seed) exit $rc: $(tail -3 "$scratch/log")"
  grep -q "rejected" "$scratch/log" && reported=$((reported + 1))
done
[ $reported -ge 1 ] || fail "damage never reported"


# Missing or unreadable input: exit 2 with one line.
for input in "$scratch/none.bag" "$scratch/none"; do
  "$feeler" convert "$input" "$scratch/x.bag" 2>"$scratch/err" >/dev/null
  rc=$?
  [ $rc = 2 ] || fail "missing $input exit $rc"
  [ "$(wc -l <"$scratch/err")" = 1 ] || fail "message: $(cat "$scratch/err")"
done
head -c 3000 /dev/urandom >"$scratch/random.bag"
"$feeler" convert "$scratch/random.bag" "$scratch/r" 2>"$scratch/err" >/dev/null
rc=$?
[ $rc = 2 ] || fail "random bytes exit $rc: $(cat "$scratch/err")"
[ "$(wc -l <"$scratch/err")" = 1 ] || fail "message: $(cat "$scratch/err")"
"$feeler" convert "$scratch/dir" "$scratch/y.bag" --topic-imu bad 2>"$scratch/err" >/dev/null
[ $? = 2 ] || fail "bad topic accepted"
echo "bag: all checks passed"
