#!/usr/bin/env bash
# Compiler launcher of scripts/sanitize.sh (CMAKE_CXX_COMPILER_LAUNCHER): adds
# $FEELER_SANITIZE_CXXFLAGS to the compilation of a source that lies under one
# of the directories in $FEELER_SANITIZE_SOURCES (paths relative to the
# repository, space-separated; "all": every source), and runs the compiler
# through ccache when there is one. Other sources compile exactly as in a
# Release build (so ccache serves them from the normal builds); every
# executable links the sanitizer runtimes (LDFLAGS), so their allocations and
# the instrumented code's checks are live in all of them.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
extra=()
prev=""
for a in "$@"; do
  if [ "$prev" = "-c" ]; then
    src=$(realpath -m "$a")
    for d in ${FEELER_SANITIZE_SOURCES:-all}; do
      if [ "$d" = all ] || [[ "$src" == "$root/$d"/* ]]; then
        read -r -a extra <<<"${FEELER_SANITIZE_CXXFLAGS:-}"
        break
      fi
    done
  fi
  prev=$a
done
if command -v ccache >/dev/null; then
  exec ccache "$@" "${extra[@]}"
fi
exec "$@" "${extra[@]}"
