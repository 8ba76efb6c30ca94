#!/usr/bin/env bash
# Installs every Debian package voxsphere needs (idempotent; quick when all are present) and builds.
# Usage: scripts/setup.sh [--no-build]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  cmake ninja-build g++ pkg-config ccache
  libtbb-dev libeigen3-dev libsuitesparse-dev libmetis-dev libhdf5-dev hdf5-tools
  libcli11-dev libgtest-dev libgmock-dev libbenchmark-dev
  libinsighttoolkit5-dev libtiff-dev
  libspdlog-dev libfmt-dev libtomlplusplus-dev
  nlohmann-json3-dev libfaiss-dev
  libopenmpi-dev openmpi-bin
  python3-numpy python3-h5py python3-matplotlib python3-vtk9
  python3-dev pybind11-dev python3-pybind11 python3-pytest python3-pandas python3-nibabel
  clang-14 libclang-rt-14-dev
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

# three.js for the report's optional interactive 3D view: voxsphere report copies
# third_party/npm/node_modules/three/build/three.min.js into the report folder, so the page
# needs no network. Pinned: r149 is the last release whose classic-script build (which loads
# from file://, where ES modules do not) prints no deprecation warning.
if ! command -v npm >/dev/null; then  # a Node.js of its own (e.g. NodeSource's) brings npm
  ${SUDO:-$([ "$(id -u)" -ne 0 ] && echo sudo)} apt-get install -y -qq --no-install-recommends npm
fi
THREE_VERSION=0.149.0
THREE_DIR=third_party/npm
if [ ! -f "$THREE_DIR/node_modules/three/build/three.min.js" ] ||
   ! grep -q "\"version\": \"$THREE_VERSION\"" "$THREE_DIR/node_modules/three/package.json" 2>/dev/null; then
  echo "setup: npm install three@$THREE_VERSION into $THREE_DIR"
  npm install --prefix "$THREE_DIR" --no-audit --no-fund --no-save "three@$THREE_VERSION" ||
    echo "setup: npm install three failed: reports will have no interactive 3D view"
fi

if [ "${1:-}" != "--no-build" ]; then
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build build
fi
