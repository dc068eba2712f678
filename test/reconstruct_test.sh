#!/usr/bin/env bash
# `feeler reconstruct` as a user runs it: a simulated pool_wall from its log
# directory and from its bag gives the same summary; damaged inputs are
# processed with the damage counted; missing inputs exit 2 with one line.
set -uo pipefail
feeler=$1
source_dir=$2
py=/usr/bin/python3
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$feeler" simulate "$source_dir/data/scenarios/pool_wall.yaml" -o "$scratch/log" --duration 25 \
  --seed 2 --bag "$scratch/log/log.bag" >"$scratch/sim.txt" 2>&1 || fail "simulate: $(cat "$scratch/sim.txt")"

"$feeler" reconstruct "$scratch/log" -o "$scratch/dir" >"$scratch/dir.txt" 2>&1 ||
  fail "reconstruct dir: $(cat "$scratch/dir.txt")"
"$feeler" reconstruct "$scratch/log/log.bag" -o "$scratch/bag" --no-report >"$scratch/bag.txt" 2>&1 ||
  fail "reconstruct bag: $(cat "$scratch/bag.txt")"
for f in map.pcd surface.ply map.bt contacts.csv trajectory.tum summary.json report.html; do
  [ -s "$scratch/dir/$f" ] || fail "missing $f"
done
grep -q "<img" "$scratch/dir/report.html" || fail "report.html has no plots"
[ "$(head -1 "$scratch/dir/contacts.csv")" = "stamp_ns,x,y,z,cxx,cxy,cxz,cyy,cyz,czz,tap,flags" ] ||
  fail "contacts.csv header"

$py - "$scratch/dir/summary.json" "$scratch/bag/summary.json" <<'PY' || fail "summaries differ"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for d in (a, b):
    for k in ("log", "processing_seconds", "realtime_factor", "seconds"):
        d.pop(k, None)
assert a == b, (a, b)
acc = a["accuracy"]
# 25 s of pool_wall, default noise: contact error RMS about 1.2 mm, the fused
# map within about 0.6 mm of the wall (bounds with margin for one seed).
assert acc["contact_error_rms_m"] < 0.002, acc
assert acc["surface_error_rms_m"] < 0.0015, acc
assert acc["free_voxels_inside_wall"] == 0, acc
assert acc["detection_precision"] > 0.94 and acc["detection_recall"] > 0.93, acc
# The binned errors cover the same tip contacts under each variable.
counts = {v: sum(b["count"] for b in bins.values())
          for v, bins in acc["contact_error_by"].items()}
assert set(counts) == {"psi_rad", "sweep_speed_rad_s", "rov_speed_m_s"}, counts
assert len(set(counts.values())) == 1 and counts["psi_rad"] > 100, counts
PY

# Corrupted rows: counted in summary.json, the run goes on.
cp -r "$scratch/log" "$scratch/bad"
rm "$scratch/bad/log.bag"
sed -i '100s/.*/garbage,row/;200s/,/;/;300s/^[0-9]*,/12x,/' "$scratch/bad/haptic.csv"
sed -i '50s/.*/1,2,3/' "$scratch/bad/mocap.csv"
"$feeler" reconstruct "$scratch/bad" -o "$scratch/badout" --no-report >"$scratch/bad.txt" 2>&1 ||
  fail "corrupted log: $(cat "$scratch/bad.txt")"
$py - "$scratch/badout/summary.json" <<'PY' || fail "corrupted rows not counted"
import json, sys
s = json.load(open(sys.argv[1]))
assert s["frames"]["rejected_total"] == 4, s["frames"]
assert s["contacts"] > 100, s
PY

# Truncated bag: processed, the damage counted.
size=$(stat -c %s "$scratch/log/log.bag")
head -c $((size / 2)) "$scratch/log/log.bag" >"$scratch/cut.bag"
"$feeler" reconstruct "$scratch/cut.bag" -o "$scratch/cutout" --no-report >"$scratch/cut.txt" 2>&1 ||
  fail "truncated bag: $(cat "$scratch/cut.txt")"
$py - "$scratch/cutout/summary.json" <<'PY' || fail "truncated bag damage not counted"
import json, sys
s = json.load(open(sys.argv[1]))
assert s["frames"]["rejected_total"] >= 1, s["frames"]
assert s["frames"]["decoded"] > 500, s["frames"]
PY

# A log path with quotes, a backslash and non-ASCII letters: summary.json is
# valid JSON holding the path exactly, and report.py gets the path intact.
odd="$scratch/log \"q\" back\\slash it's ü 東京"
cp -r "$scratch/log" "$odd"
rm "$odd/log.bag"
"$feeler" reconstruct "$odd" -o "$scratch/oddout" >"$scratch/odd.txt" 2>&1 ||
  fail "odd path: $(cat "$scratch/odd.txt")"
[ -s "$scratch/oddout/report.html" ] || fail "odd path: no report.html: $(cat "$scratch/odd.txt")"
$py - "$scratch/oddout/summary.json" "$odd" <<'PY' || fail "odd path summary.json"
import json, os, sys
s = json.load(open(sys.argv[1], encoding="utf-8"))
expected = os.fsencode(sys.argv[2]).decode("utf-8")
assert s["log"] == expected, (s["log"], expected)
PY

# Poses from the batch smoother, from the directory and from the bag.
"$feeler" reconstruct "$scratch/log" -o "$scratch/batch" --poses batch >"$scratch/batch.txt" 2>&1 ||
  fail "reconstruct --poses batch: $(cat "$scratch/batch.txt")"
"$feeler" reconstruct "$scratch/log/log.bag" -o "$scratch/batchbag" --poses batch --no-report \
  >"$scratch/batchbag.txt" 2>&1 || fail "reconstruct bag --poses batch: $(cat "$scratch/batchbag.txt")"
grep -q "Trajectory error against truth over time (poses: batch)" "$scratch/batch/report.html" ||
  fail "report.html has no trajectory error figure"
$py - "$scratch/batch/summary.json" "$scratch/batchbag/summary.json" "$scratch/dir/summary.json" <<'PY' ||
import json, sys
a, b, m = (json.load(open(p)) for p in sys.argv[1:4])
for d in (a, b):
    e = d["estimator"]
    assert e["mode"] == "batch" and e["warning"] is None, e
    assert e["keyframes"] > 100 and e["iterations"] >= 1, e
    assert e["trajectory_error_rms_m"] < m["estimator"]["trajectory_error_rms_m"], (e, m["estimator"])
assert a["contacts"] == b["contacts"], (a["contacts"], b["contacts"])
assert m["estimator"]["mode"] == "mocap", m["estimator"]
PY
  fail "batch summaries"
# The sliding window replayed over the log: solve times in the summary.
"$feeler" reconstruct "$scratch/log" -o "$scratch/window" --poses window --no-report \
  >"$scratch/window.txt" 2>&1 || fail "reconstruct --poses window: $(cat "$scratch/window.txt")"
"$py" - "$scratch/window/summary.json" <<'PY' || fail "window summary"
import json, sys
e = json.load(open(sys.argv[1]))["estimator"]
assert e["mode"] == "window" and e["solves"] > 10, e
assert 0 < e["solve_ms"]["median"] <= e["solve_ms"]["p99"] <= e["solve_ms"]["max"], e
PY

# Missing or unreadable inputs: exit 2, one line.
for input in "$scratch/none" "$scratch/none.bag"; do
  "$feeler" reconstruct "$input" -o "$scratch/x" 2>"$scratch/err" >/dev/null
  rc=$?
  [ $rc = 2 ] || fail "$input: exit $rc"
  [ "$(wc -l <"$scratch/err")" = 1 ] || fail "$input message: $(cat "$scratch/err")"
done
echo "reconstruct: ok"
