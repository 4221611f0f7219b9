#!/usr/bin/env bash
# Sets MagBench up on a Debian 12 machine and runs one job:
#   scripts/setup.sh main   install what is missing, build (Release), run the main job (results/)
#   scripts/setup.sh test   install what is missing, build (Release), run the whole test suite
# Installing needs root (or sudo); everything else runs as any user.
set -euo pipefail
cd "$(dirname "$0")/.."

job="${1:-}"
case "$job" in
  main|test) ;;
  *) echo "usage: scripts/setup.sh main|test" >&2; exit 2 ;;
esac

packages=(cmake ninja-build g++ pkg-config
          libceres-dev libeigen3-dev libbenchmark-dev libgtest-dev libgmock-dev
          libcli11-dev nlohmann-json3-dev libfmt-dev
          python3-matplotlib python3-numpy
          pybind11-dev python3-pybind11 python3-dev python3-pytest  # the Python package (python/, docs/python.md)
          clang libclang-rt-14-dev)  # clang: the libFuzzer target CI runs
# The test command also runs the sweep recipes (docs/sweeps.md): GNU Parallel, and Slurm on one node with munge.
# Debian enables munge's service on install; Slurm's services stay off without /etc/slurm/slurm.conf.
if [ "$job" = test ]; then packages+=(parallel slurm-wlm munge); fi
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "Installing missing Debian packages: ${missing[*]}"
  as_root=()
  [ "$(id -u)" -eq 0 ] || as_root=(sudo)
  "${as_root[@]}" apt-get update -q
  DEBIAN_FRONTEND=noninteractive "${as_root[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

cmake --preset release
cmake --build --preset release

if [ "$job" = main ]; then
  scripts/main_job.sh
else
  ctest --preset release
fi
