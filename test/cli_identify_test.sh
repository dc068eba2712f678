#!/usr/bin/env bash
# `feeler excite` and `feeler identify` as a user runs them: a simulated bench
# log in, the result files out, exit codes and messages on bad input.
set -uo pipefail
feeler=$1
source_dir=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$feeler" simulate "$source_dir/data/scenarios/bench_air_chirp.yaml" -o "$scratch/air" \
  >/dev/null 2>&1 || fail "simulate bench_air_chirp"
"$feeler" identify "$scratch/air" -o "$scratch/id" --segment 1024 >"$scratch/log" 2>&1 ||
  fail "identify exited $?: $(cat "$scratch/log")"
for f in frf.csv tf.yaml summary.json report.md; do
  [ -s "$scratch/id/$f" ] || fail "no $f"
done
[ "$(head -1 "$scratch/id/frf.csv")" = "system,method,omega_rad_s,magnitude,phase_rad,coherence,relative_std" ] ||
  fail "frf.csv header"
/usr/bin/python3 - "$scratch/id/summary.json" <<'PY' || fail "resonance: $(cat "$scratch/id/summary.json")"
import json, sys
s = json.load(open(sys.argv[1], encoding="utf-8"))
assert s["system"] == "rod" and 36 <= s["resonances_rad_s"][0] < 37, s["resonances_rad_s"]
assert s["method"] == "output_error", s["method"]
lo, hi = s["rod"]["trustworthy_band_rad_s"]
assert lo < 36.3 < hi, (lo, hi)
assert s["rod"]["order_candidates"], s["rod"]
PY
# The previous method and manual orders stay available.
"$feeler" identify "$scratch/air" -o "$scratch/idw" --method welch --rod-orders 2 2 --segment 1024 \
  --no-plot >"$scratch/log" 2>&1 || fail "identify --method welch exited $?: $(cat "$scratch/log")"
/usr/bin/python3 - "$scratch/idw/summary.json" <<'PY' || fail "welch: $(cat "$scratch/idw/summary.json")"
import json, sys
s = json.load(open(sys.argv[1], encoding="utf-8"))
assert s["method"] == "welch_fit" and 36 <= s["resonances_rad_s"][0] < 37, s
PY
grep -q "rod: fit" "$scratch/log" || fail "summary: $(cat "$scratch/log")"
if /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  [ -s "$scratch/id/bode.png" ] || fail "no bode.png: $(cat "$scratch/log")"
fi

# No excitation (motor held): exit 2, the reason named.
"$feeler" simulate "$source_dir/data/scenarios/bench_air_chirp.yaml" -o "$scratch/fixed" \
  --duration 10 --set motor.type=fixed >/dev/null 2>&1 || fail "simulate fixed"
"$feeler" identify "$scratch/fixed" -o "$scratch/id2" --no-plot >/dev/null 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "no excitation exit $rc"
grep -q "no excitation" "$scratch/err" || fail "message: $(cat "$scratch/err")"

# Missing log directory: exit 2.
"$feeler" identify "$scratch/none" -o "$scratch/id3" 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "missing dir exit $rc"
grep -q "no such log directory" "$scratch/err" || fail "message: $(cat "$scratch/err")"

# Bad orders: exit 2 naming them.
"$feeler" identify "$scratch/air" -o "$scratch/id4" --rod-orders 3 2 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "bad orders exit $rc"
grep -q "rod orders" "$scratch/err" || fail "message: $(cat "$scratch/err")"

# Excitation files: a chirp and an APRBS as motor_cmd.csv.
"$feeler" excite chirp -o "$scratch/chirp.csv" --amplitude 0.1 --start-hz 0.5 \
  --end-hz 10 --duration 20 --rate 100 --rest 0 >/dev/null 2>&1 || fail "excite chirp"
[ "$(head -1 "$scratch/chirp.csv")" = "stamp_ns,ticks1,ticks2" ] || fail "chirp header"
[ "$(wc -l <"$scratch/chirp.csv")" = 2002 ] || fail "chirp rows $(wc -l <"$scratch/chirp.csv")"
"$feeler" excite aprbs -o "$scratch/aprbs.csv" --min-level -0.3 --max-level 0.3 \
  --min-hold 0.05 --max-hold 0.5 --duration 10 --seed 4 >/dev/null 2>&1 || fail "excite aprbs"
"$feeler" excite aprbs -o "$scratch/aprbs2.csv" --min-level -0.3 --max-level 0.3 \
  --min-hold 0.05 --max-hold 0.5 --duration 10 --seed 4 >/dev/null 2>&1 || fail "excite aprbs"
cmp -s "$scratch/aprbs.csv" "$scratch/aprbs2.csv" || fail "APRBS not deterministic"
"$feeler" excite chirp -o "$scratch/bad.csv" --amplitude -1 2>"$scratch/err"
rc=$?
[ $rc = 2 ] || fail "bad chirp exit $rc"
grep -q "amplitude" "$scratch/err" || fail "message: $(cat "$scratch/err")"
echo "cli identify: all checks passed"
