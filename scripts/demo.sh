#!/usr/bin/env bash
# The main job on the shipped data: decode the sample log and print its summary.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
./build/feeler decode data/logs/sample -o out/sample_decoded.csv
