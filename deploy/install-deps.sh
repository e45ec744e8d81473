#!/usr/bin/env bash
# Install the Debian packages sketchface builds, runs and tests with.
# Idempotent: only missing packages are installed (apt-get, as root or via sudo).
set -euo pipefail

packages=(
  build-essential pkg-config meson ninja-build
  libopenmesh-dev libdraco-dev liblapacke-dev libopenblas-dev zlib1g-dev
  libhttp-parser-dev libwslay-dev libssl-dev libjansson-dev libsqlite3-dev
  libmeshoptimizer-dev libtinygltf-dev  # the compressed morph basis; the glTF importer
  libcmocka-dev python3 python3-numpy python3-sklearn
  nodejs chromium nginx libnginx-mod-stream openssl  # stream: the binary port through nginx
  assimp-utils gltfpack  # real glTF consumers, in the tests of the exports
  clang-14 libclang-rt-14-dev binutils  # the fuzz build (tests/fuzz), readelf for the hardening check
  # bench/run.sh only: load (wrk), curl, instruction counts (nginx, above, is also its HTTP peer)
  wrk curl valgrind
)
# The browser client's npm ci and tests: Debian's npm, unless node already
# brings its own (a NodeSource nodejs, which conflicts with Debian's npm).
command -v npm >/dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0

sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
echo "installing: ${missing[*]}"
$sudo apt-get update -q
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
