#!/usr/bin/env bash
# The whole test suite: formatting, then every CTest test (unit tests, the
# find_package consumer, the CLI checks).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/check_format.sh
ctest --test-dir build --output-on-failure -j"${FEELER_JOBS:-$(nproc)}"
