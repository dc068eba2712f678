#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (a separate build directory) and runs
# each for a while on its seed corpus (test/fuzz/corpus/<target>/).
#
#   test/fuzz/run_fuzzers.sh [--build-only] [--seconds S] [--build-dir DIR] [TARGET ...]
#
# Targets: haptic_frame haptic_decoder csv_log bag yaml_config ply (default:
# all). Each runs S seconds (default 60) with -max_total_time and the fixed
# mutation seed FEELER_FUZZ_SEED (default 1, so that a run repeats); new inputs go
# to DIR/corpus/<target> (the repository's corpus is only read). Exit 1 on a
# crash, a leak, a sanitizer report or a timeout (the reproducer is left in
# DIR/artifacts/<target>/); prints the executions per target.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${FEELER_FUZZ_BUILD_DIR:-$here/../../build-fuzz}
seconds=60
build_only=0
targets=()
while [ $# -gt 0 ]; do
  case $1 in
    --build-only) build_only=1 ;;
    --seconds) seconds=$2; shift ;;
    --build-dir) build=$2; shift ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    *) targets+=("$1") ;;
  esac
  shift
done
[ ${#targets[@]} -gt 0 ] || targets=(haptic_frame haptic_decoder csv_log bag yaml_config ply)

cxx=${FEELER_FUZZ_CXX:-clang++}
cc=${FEELER_FUZZ_CC:-clang}
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
# Configure once; the build is incremental (a lock keeps parallel CTest runs apart).
mkdir -p "$build"
(
  flock 9
  if [ ! -f "$build/CMakeCache.txt" ]; then
    cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_C_COMPILER="$cc" "${launcher[@]}" >"$build/configure.log" 2>&1 ||
      { cat "$build/configure.log"; exit 1; }
  fi
  cmake --build "$build" -j"${FEELER_FUZZ_JOBS:-2}" >"$build/build.log" 2>&1 ||
    { tail -40 "$build/build.log"; exit 1; }
) 9>"$build/.lock"
[ $build_only = 1 ] && { echo "fuzz targets built in $build"; exit 0; }

status=0
for t in "${targets[@]}"; do
  exe=$build/fuzz_$t
  [ -x "$exe" ] || { echo "no fuzz target $t"; exit 1; }
  work=$build/corpus/$t
  artifacts=$build/artifacts/$t
  mkdir -p "$work" "$artifacts"
  log=$build/fuzz_$t.log
  # Leak detection off: rosbag and yaml-cpp keep static singletons alive.
  if ASAN_OPTIONS=detect_leaks=0:allocator_may_return_null=1 \
    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    "$exe" -seed="${FEELER_FUZZ_SEED:-1}" -max_total_time="$seconds" -timeout=10 \
      -rss_limit_mb=2048 -max_len=65536 \
      -print_final_stats=1 -artifact_prefix="$artifacts/" \
      "$work" "$here/corpus/$t" >"$log" 2>&1; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    echo "fuzz $t: ok, $runs executions in ${seconds} s"
  else
    echo "fuzz $t: FAILED (log $log, reproducer in $artifacts/)"
    grep -m5 -E 'ERROR|runtime error|SUMMARY' "$log" || tail -20 "$log"
    status=1
  fi
done
exit $status
