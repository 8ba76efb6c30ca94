#!/usr/bin/env bash
# Installs every Debian package voxsphere needs (idempotent; quick when all are present) and builds.
# Usage: scripts/setup.sh [--no-build]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  cmake ninja-build g++ pkg-config
  libtbb-dev libeigen3-dev libsuitesparse-dev libhdf5-dev hdf5-tools
  libcli11-dev libgtest-dev libgmock-dev libbenchmark-dev
  libinsighttoolkit5-dev libtiff-dev
  libceres-dev libspdlog-dev libfmt-dev libtomlplusplus-dev
  nlohmann-json3-dev libfaiss-dev
  python3-numpy python3-h5py python3-matplotlib
  chromium
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

if [ "${1:-}" != "--no-build" ]; then
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build build
fi
