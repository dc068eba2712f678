#!/usr/bin/env bash
# The include graph follows the README's table, and the check catches a
# planted upward edge (mapping including sim) and a heavy header in a public one.
set -u
src=$1
check="python3 $src/scripts/check_module_graph.py --root $src"
$check || { echo "FAIL: the module graph has disallowed edges"; exit 1; }
out=$($check --plant src/mapping/wall_map.cc:sim 2>&1)
rc=$?
if [ $rc -ne 1 ] || ! grep -q "src/mapping/wall_map.cc:[0-9]*: mapping may not include sim" <<<"$out"; then
  echo "FAIL: a planted mapping -> sim edge was not reported (rc $rc): $out"
  exit 1
fi
out=$($check --plant include/feeler/model/rod.h:estimation 2>&1)
rc=$?
if [ $rc -ne 1 ] || ! grep -q "model may not include estimation" <<<"$out"; then
  echo "FAIL: a planted model -> estimation edge was not reported (rc $rc): $out"
  exit 1
fi
out=$($check --plant "include/feeler/mapping/wall_map.h:<pcl/point_types.h>" 2>&1)
rc=$?
if [ $rc -ne 1 ] || ! grep -q "public header includes <pcl/point_types.h>" <<<"$out"; then
  echo "FAIL: a planted PCL include in a public header was not reported (rc $rc): $out"
  exit 1
fi
echo "module graph test: passed"
