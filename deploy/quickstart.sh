#!/usr/bin/env bash
# One command from a fresh Debian machine: install packages, build, train the
# bundled characters into build/models/ and print their summaries.
set -euo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh
[ -d build ] || meson setup build --buildtype=release
meson compile -C build
mkdir -p build/models
for dir in characters/*/; do
  name=$(basename "$dir")
  ./build/server/sketchface-train "$dir" -o "build/models/$name.skm"
  echo
done
