#!/usr/bin/env bash
# One command from a fresh Debian machine: install packages (and the browser
# client's npm modules), build, train the bundled characters into
# build/models/ (once; later starts load the files) and run the server on
# http://127.0.0.1:8080 (binary protocol on 8081; the browser client at /).
# Extra arguments go to sketchfaced, e.g. --listen 0.0.0.0:8080.
set -euo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh
bash web/build.sh # npm ci; vendors three.js into web/vendor/ for the page
[ -d build ] || meson setup build --buildtype=release
meson compile -C build
mkdir -p build/models
exec ./build/server/sketchfaced --characters characters --models build/models \
  --web web --listen 127.0.0.1:8080 --listen-binary 127.0.0.1:8081 "$@"
