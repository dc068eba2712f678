#!/usr/bin/env bash
# The whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer, in
# its own build directory (default build-asan/; FEELER_SANITIZE_BUILD_DIR).
#
#   bash scripts/sanitize.sh [ctest arguments, e.g. -R BagSource]
#
# Every CTest test runs except the fuzz targets (they have their own clang
# build, test/fuzz/run_fuzzers.sh). Any sanitizer report fails its test:
# UBSan halts on the first error, ASan reports leaks at exit.
#
# Debian's PCL, Ceres and OctoMap are not built with ASan. Eigen's aligned
# allocator must agree between them and feeler, or memory allocated on one
# side is freed through the other's path: EIGEN_MALLOC_ALREADY_ALIGNED=1 (what
# glibc's 16-byte aligned malloc gives them on x86-64) is set explicitly. The
# flags go through CXXFLAGS/LDFLAGS, so the find_package consumer test (a
# separate CMake project) is built with the same ones.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${FEELER_SANITIZE_BUILD_DIR:-build-asan}
jobs=${FEELER_JOBS:-$(nproc)}
san="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
export CXXFLAGS="$san -DEIGEN_MALLOC_ALREADY_ALIGNED=1"
export CFLAGS="$san"
export LDFLAGS="-fsanitize=address,undefined"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/scripts/sanitize_lsan.supp:print_suppressions=0}
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
start=$(date +%s)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release "-DCMAKE_CXX_FLAGS_RELEASE=-O2 -g1 -DNDEBUG" \
  -DFEELER_BUILD_BENCHMARKS=OFF -DFEELER_BUILD_EXAMPLES=OFF -DFEELER_BUILD_FUZZERS=OFF \
  "${launcher[@]}" >/dev/null
cmake --build "$build" -j"$jobs"
built=$(date +%s)
status=0
ctest --test-dir "$build" --output-on-failure -j"$jobs" -LE fuzz "$@" || status=$?
done_at=$(date +%s)
echo "sanitize: build $((built - start)) s, tests $((done_at - built)) s, exit $status"
exit $status
