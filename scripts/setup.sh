#!/usr/bin/env bash
# Installs every Debian package feeler needs (idempotent: apt runs only when a
# package is missing), then configures and builds into build/.
# Runs as root, or through sudo otherwise. Usage: bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake clang-format git
  libeigen3-dev libceres-dev libpcl-dev liboctomap-dev libyaml-cpp-dev libcli11-dev
  nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev
  librosbag-storage-dev libroscpp-dev libstd-msgs-dev libgeometry-msgs-dev
  libsensor-msgs-dev python3-rosbag python3-geometry-msgs python3-sensor-msgs
  python3 python3-numpy python3-matplotlib python3-yaml
  ros-core python3-rospy python3-rostopic libdiagnostic-msgs-dev libnav-msgs-dev
  libvisualization-msgs-dev libstd-srvs-dev python3-diagnostic-msgs python3-std-srvs
  python3-visualization-msgs python3-nav-msgs
  parallel slurm-wlm munge clang
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
    missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
    "${missing[@]}"
fi

JOBS=${FEELER_JOBS:-$(nproc)}
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$JOBS"
