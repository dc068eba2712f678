#!/usr/bin/env bash
# Installs feeler into a scratch prefix and builds + runs an external project
# that finds it with find_package(feeler).
set -euo pipefail
build_dir=$1
source_dir=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cmake --install "$build_dir" --prefix "$scratch/prefix" >/dev/null
cmake -S "$source_dir/examples/find_package_consumer" -B "$scratch/consumer" \
  -DCMAKE_PREFIX_PATH="$scratch/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$scratch/consumer" >/dev/null
out=$(LD_LIBRARY_PATH="$scratch/prefix/lib:${LD_LIBRARY_PATH:-}" "$scratch/consumer/consumer")
echo "$out"
# Γ of the second frame against the first as zero: 0.08734 N·m (hand computation
# in test/sensors/haptic_decoder_test.cc).
echo "$out" | grep -q "stamp 2 gamma 0.08734 N\*m theta1 1.5708 rad"
