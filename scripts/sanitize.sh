#!/usr/bin/env bash
# The whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer, in
# its own build directory (default build-asan/; FEELER_SANITIZE_BUILD_DIR).
#
#   bash scripts/sanitize.sh [ctest arguments, e.g. -R BagSource]
#   FEELER_SANITIZE_SOURCES=parsers bash scripts/sanitize.sh  # what CI runs
#
# Every CTest test runs except the fuzz targets (they have their own clang
# build, test/fuzz/run_fuzzers.sh). FEELER_SANITIZE_SOURCES chooses the code
# that is instrumented (scripts/sanitize_cc.sh):
#   all     every source of the build (the default);
#   inputs  the code that reads and checks what a user gives (common, config,
#           io, sensors, geometry, contact, evaluation, pipeline, cli): the
#           parsers, the bag reader, the gates and the reconstruct job, where
#           every defect of the reliability review was; the numerical modules
#           (model, estimation, ident, sim, mapping, diagnosis) and the tests
#           themselves compile as in the Release build, so ccache serves them.
#   parsers the readers alone (common, config, io, sensors): what CI runs, so
#           that the stage (a second build from scratch there) stays near a
#           quarter of an hour on two cores;
#   or a list of directories relative to the repository.
# Every executable links the sanitizer runtimes, so allocations are checked
# everywhere and the instrumented code's accesses and arithmetic are checked.
#
# Any report fails the run: the sanitizers write their reports into
# BUILD/sanitizer-reports/ (log_path; a test that expects a failing exit code
# cannot hide one), the script prints them and exits 1. UBSan halts on the
# first error; ASan reports leaks at exit (scripts/sanitize_lsan.supp: leaks
# of libraries that keep allocations alive at exit).
#
# Debian's PCL, Ceres and OctoMap are not built with ASan. Eigen's aligned
# allocator must agree between them and feeler, or memory allocated on one
# side is freed through the other's path: EIGEN_MALLOC_ALREADY_ALIGNED=1 (what
# glibc's 16-byte aligned malloc gives them on x86-64, and what Eigen picks
# itself without ASan) is set for the instrumented sources. The find_package
# consumer test (a separate CMake project) links with the same LDFLAGS.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${FEELER_SANITIZE_BUILD_DIR:-build-asan}
jobs=${FEELER_JOBS:-$(nproc)}
sources=${FEELER_SANITIZE_SOURCES:-all}
if [ "$sources" = parsers ]; then
  sources="src/common src/config src/io src/sensors"
elif [ "$sources" = inputs ]; then
  sources="src/common src/config src/io src/sensors src/geometry src/contact src/evaluation"
  sources+=" src/pipeline src/cli"
fi
san="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
export FEELER_SANITIZE_SOURCES=$sources
export FEELER_SANITIZE_CXXFLAGS="$san -g1 -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
export LDFLAGS="-fsanitize=address,undefined"
reports=$PWD/$build/sanitizer-reports
# alloc_dealloc_mismatch=0: in the code compiled as in Release (not
# instrumented), GCC 12 frees std::stable_sort's temporary buffer (from
# operator new(nothrow)) with free(); the two are one allocator in libstdc++,
# and ASan reported it in BatchSmoother::Solve and diagnosis::Diagnose only.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=0:alloc_dealloc_mismatch=0}:log_path=$reports/asan
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}:log_path=$reports/ubsan
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/scripts/sanitize_lsan.supp:print_suppressions=0}
start=$(date +%s)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DFEELER_BUILD_BENCHMARKS=OFF \
  -DFEELER_BUILD_EXAMPLES=OFF -DFEELER_BUILD_FUZZERS=OFF \
  -DCMAKE_CXX_COMPILER_LAUNCHER="$PWD/scripts/sanitize_cc.sh" >/dev/null
cmake --build "$build" -j"$jobs"
built=$(date +%s)
rm -rf "$reports"
mkdir -p "$reports"
status=0
ctest --test-dir "$build" --output-on-failure -j"$jobs" -LE fuzz "$@" || status=$?
# LeakSanitizer's stop-the-world tracer sometimes crashes at a process's exit
# ("Tracer caught signal 11 ... LeakSanitizer has encountered a fatal error",
# google/sanitizers#1353): the leak check did not run, and the process exits
# non-zero although the test passed. Such a report is no finding, but it is not
# a clean check either: when every report is of that kind, they are kept aside
# (BUILD/sanitizer-tracer-crashes/) and the failed tests (every test when none
# failed: the crash was in a test that expects a failing exit code) run once
# more. Any report of that second run fails the stage, a tracer crash included.
tracer_crash() {
  grep -q 'Tracer caught signal' "$1" && grep -q 'LeakSanitizer has encountered a fatal error' "$1" &&
    ! grep -q -e 'ERROR: AddressSanitizer' -e 'runtime error:' -e 'detected memory leaks' "$1"
}
found=$(find "$reports" -type f | sort)
if [ -n "$found" ]; then
  crashes=0
  for f in $found; do tracer_crash "$f" && crashes=$((crashes + 1))
  done
  if [ "$crashes" -eq "$(echo "$found" | wc -l)" ]; then
    aside=$PWD/$build/sanitizer-tracer-crashes
    rm -rf "$aside"
    mkdir -p "$aside"
    mv $found "$aside"/
    failed=$build/Testing/Temporary/LastTestsFailed.log
    rerun=()
    if [ "$status" -ne 0 ] && [ -s "$failed" ]; then rerun=(--rerun-failed); fi
    echo "sanitize: LeakSanitizer's tracer crashed in $crashes process(es) (no leak or error" \
      "report; kept in $aside); running ${rerun[*]:-every test} once more"
    status=0
    ctest --test-dir "$build" --output-on-failure -j"$jobs" -LE fuzz "${rerun[@]}" "$@" || status=$?
    found=$(find "$reports" -type f | sort)
    # The same crash again: some processes crash the tracer every time under
    # ctest (CompressedKeyframeFactor.StackOfFewerThanFifteenRowsByQr did, 4
    # of 4, and never when run by hand). Those tests run a third time without
    # the leak check, every other check on; the stage passes only if they
    # pass so, and it names them as tests whose leaks were not checked.
    second=0
    for f in $found; do tracer_crash "$f" && second=$((second + 1))
    done
    if [ -n "$found" ] && [ "$second" -eq "$(echo "$found" | wc -l)" ] && [ -s "$failed" ]; then
      mv $found "$aside"/
      unchecked=$(cut -d: -f2- "$failed" | tr '\n' ' ')
      echo "sanitize: the tracer crashed again; running ${unchecked}without the leak check"
      status=0
      ASAN_OPTIONS=$ASAN_OPTIONS:detect_leaks=0 ctest --test-dir "$build" --output-on-failure \
        -j"$jobs" -LE fuzz --rerun-failed "$@" || status=$?
      found=$(find "$reports" -type f | sort)
      [ "$status" -eq 0 ] && [ -z "$found" ] &&
        echo "sanitize: leaks not checked (LeakSanitizer's tracer crashed twice): $unchecked"
    fi
  fi
fi
done_at=$(date +%s)
if [ -n "$found" ]; then
  echo "sanitize: $(echo "$found" | wc -l) sanitizer report(s):"
  for f in $found; do
    echo "---- $f"
    head -c 20000 "$f"
  done
  status=1
fi
echo "sanitize: sources '$sources'; build $((built - start)) s, tests $((done_at - built)) s," \
  "exit $status"
exit $status
