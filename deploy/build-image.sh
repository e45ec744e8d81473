#!/usr/bin/env bash
# Build deploy/Dockerfile without a Docker daemon (buildah, Debian package
# `buildah`), then start the image once and check it answers: /healthz, the
# page, a pose. From the repository root:
#   bash deploy/build-image.sh [--debootstrap] [TAG]
# --debootstrap: where Docker Hub is out of reach, make the debian:bookworm
# base images from deb.debian.org with debootstrap (package `debootstrap`)
# instead of pulling them. Needs root (or buildah's rootless setup).
# $BUILD_CA: a CA bundle for a TLS-intercepting proxy, handed to npm inside
# the build (the image does not keep it).
set -euo pipefail
cd "$(dirname "$0")/.."
debootstrap=0
if [ "${1:-}" = "--debootstrap" ]; then debootstrap=1; shift; fi
tag=${1:-localhost/sketchface}
export STORAGE_DRIVER=${STORAGE_DRIVER:-vfs} BUILDAH_ISOLATION=${BUILDAH_ISOLATION:-chroot}

if [ "$debootstrap" = 1 ]; then
  root=$(mktemp -d)
  trap 'rm -rf "$root"' EXIT
  echo "debootstrap bookworm (minbase) into $root" >&2
  debootstrap --variant=minbase bookworm "$root" http://deb.debian.org/debian >/dev/null
  ctr=$(buildah from scratch)
  cp -a "$root"/. "$(buildah mount "$ctr")"/
  buildah umount "$ctr" >/dev/null
  buildah commit -q "$ctr" docker.io/library/debian:bookworm >/dev/null
  buildah rm "$ctr" >/dev/null
  buildah tag docker.io/library/debian:bookworm docker.io/library/debian:bookworm-slim
  pull=(--pull-never)
else
  pull=()
fi

mounts=()
if [ -n "${BUILD_CA:-}" ]; then
  npmrc=$(mktemp)
  echo "cafile=/build-ca.crt" > "$npmrc"
  mounts=(-v "$BUILD_CA:/build-ca.crt:ro" -v "$npmrc:/root/.npmrc:ro")
fi
buildah bud "${pull[@]}" "${mounts[@]}" --layers=false -f deploy/Dockerfile -t "$tag" . >&2

# Smoke check: the image's own server on spare loopback ports, as its user.
port=$(( 20000 + RANDOM % 20000 ))
ctr=$(buildah from "$tag")
buildah run --user sketchface "$ctr" -- /usr/local/bin/sketchfaced \
  --listen 127.0.0.1:$port --listen-binary 127.0.0.1:$((port + 1)) \
  --characters /usr/local/share/sketchface/characters --web /usr/local/share/sketchface/web \
  --models /usr/local/share/sketchface/models --data /var/lib/sketchface --access-log off \
  2>/dev/null &
runner=$!
ok=0
for _ in $(seq 50); do
  if curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1; then ok=1; break; fi
  sleep 0.2
done
if [ "$ok" = 1 ]; then
  curl -fsS -o /dev/null "http://127.0.0.1:$port/" &&
  curl -fsS -o /dev/null -H 'Content-Type: application/json' \
       -d '{"feature_points":{"8.3":[3.5,-2.0,9.0]}}' \
       "http://127.0.0.1:$port/v1/characters/ict-generic/pose" || ok=0
fi
kill "$runner" 2>/dev/null || true
wait "$runner" 2>/dev/null || true
buildah rm "$ctr" >/dev/null
if [ "$ok" = 1 ]; then
  echo "$tag: built; its server answered /healthz, / and a pose"
else
  echo "$tag: built, but its server did not answer" >&2
  exit 1
fi
