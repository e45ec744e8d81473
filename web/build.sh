#!/usr/bin/env bash
# Vendor the browser client's third-party modules into web/vendor/ (served by
# sketchfaced, gitignored): `npm ci` from the committed package-lock.json (at
# the repository root, so node_modules/ stays outside the served folder), then
# copy the few three.js files the page imports. No bundler: the page is plain
# ES modules with an import map (index.html). Idempotent; needs the npm
# registry only when node_modules/ is missing or out of date.
set -euo pipefail
cd "$(dirname "$0")/.."

# node_modules/.lock-sha256 records the lock file the last `npm ci` installed.
lock_sum=$(sha256sum package-lock.json | cut -d' ' -f1)
if [ "$(cat node_modules/.lock-sha256 2>/dev/null)" != "$lock_sum" ]; then
  npm ci --no-audit --no-fund --loglevel=error
  echo "$lock_sum" > node_modules/.lock-sha256
fi

src=node_modules/three
files=(
  build/three.module.js build/three.core.js
  examples/jsm/controls/OrbitControls.js
  examples/jsm/loaders/DRACOLoader.js examples/jsm/loaders/GLTFLoader.js
  examples/jsm/utils/BufferGeometryUtils.js examples/jsm/utils/SkeletonUtils.js
  examples/jsm/libs/draco/draco_decoder.wasm examples/jsm/libs/draco/draco_wasm_wrapper.js
  examples/jsm/libs/draco/draco_decoder.js
  examples/jsm/libs/meshopt_decoder.module.js
  LICENSE
)
rm -rf web/vendor.tmp
for f in "${files[@]}"; do
  mkdir -p "web/vendor.tmp/three/$(dirname "$f")"
  cp "$src/$f" "web/vendor.tmp/three/$f"
done
node -e 'console.log(JSON.stringify({three: require("./node_modules/three/package.json").version}))' \
  > web/vendor.tmp/versions.json
rm -rf web/vendor
mv web/vendor.tmp web/vendor
echo "web/vendor: three $(node -p 'require("./node_modules/three/package.json").version')"
