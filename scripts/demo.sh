#!/usr/bin/env bash
# The main job on the shipped data: simulate the default pool wall (a log in the
# recorded format, with ground truth), then decode its haptic stream.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
./build/feeler simulate data/scenarios/pool_wall.yaml -o out/pool_wall
./build/feeler decode out/pool_wall -o out/pool_wall_decoded.csv
