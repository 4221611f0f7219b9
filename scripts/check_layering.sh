#!/usr/bin/env bash
# Fails when a library file includes a header of a higher layer (docs/layering.md): prints each such include.
# The layers, lowest first; a file may include headers of its own layer and of lower ones.
set -euo pipefail
cd "$(dirname "$0")/.."

layer_of() {  # the layer of a path such as solvers/als.hpp
  case "$1" in
    models/*) echo 0 ;;
    io/atomic_file.* | io/csv.* | io/json_document.* | io/subprocess.*) echo 1 ;;
    simulate/*) echo 2 ;;
    solvers/* | alignment/*) echo 3 ;;
    io/json_io.*) echo 4 ;;
    firmware/* | quality/*) echo 5 ;;
    compare/*) echo 6 ;;
    *) echo "scripts/check_layering.sh: $1 has no layer: add it to docs/layering.md and here" >&2; exit 2 ;;
  esac
}

status=0
for file in models/* io/* simulate/* solvers/* alignment/* firmware/* quality/* compare/*; do
  case "$file" in *.cpp | *.hpp) ;; *) continue ;; esac
  own=$(layer_of "$file")
  while IFS= read -r header; do
    if (( $(layer_of "$header") > own )); then
      echo "$file (layer $own) includes magbench/$header (layer $(layer_of "$header"))"
      status=1
    fi
  done < <(sed -n 's|^#include "magbench/\([a-z_]*/[a-z_]*\.hpp\)".*|\1|p' "$file")
done
exit $status
