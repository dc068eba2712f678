#!/usr/bin/env bash
# The main job on the shipped data: simulate the default pool wall (a log in the
# recorded format, with ground truth), reconstruct the wall from the log alone
# and print the accuracy against the truth.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
./build/feeler simulate data/scenarios/pool_wall.yaml -o out/pool_wall
./build/feeler reconstruct out/pool_wall -o out/pool_wall_map
echo "map, surface, OctoMap, contacts, trajectory and report: out/pool_wall_map/"
