#!/usr/bin/env bash
# Fails if clang-format would change any C++ file of the project.
set -euo pipefail
cd "$(dirname "$0")/.."
bad=0
while IFS= read -r f; do
  if ! clang-format --dry-run -Werror "$f" >/dev/null 2>&1; then
    echo "format: $f needs clang-format -i"
    bad=1
  fi
done < <(find include src test bench examples \( -name '*.h' -o -name '*.cc' \) 2>/dev/null | sort)
[ "$bad" = 0 ] && echo "format: clean"
exit "$bad"
