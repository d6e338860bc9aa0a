#!/usr/bin/env bash
# Build the `teleop` image FROM scratch out of what this machine has.
#
#   docker/build.sh [TAG] [TELEOP_BINARY]
#
# TAG defaults to teleop:local (what docker-compose.yml uses unless TELEOP_IMAGE says
# otherwise). TELEOP_BINARY defaults to target/release/teleop, built with cargo if missing.
# The image holds that one executable plus the shared libraries `ldd` says it needs; the
# executable plays every role (master, slave, channel-emulator, collect, healthcheck).
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-teleop:local}"
bin="${2:-target/release/teleop}"
if [ ! -x "$bin" ]; then
  cargo build --release -p teleop --bin teleop
  bin=target/release/teleop
fi
ctx="target/docker-context"
rm -rf "$ctx"
mkdir -p "$ctx/rootfs/usr/local/bin"
# Line tables are for profiling on the host; the image does not need them.
strip -o "$ctx/rootfs/usr/local/bin/teleop" "$bin"
# Every library the dynamic loader resolves, at the same path, plus the loader itself.
ldd "$bin" | awk '/=> \//{print $3} $1 ~ /^\/.*ld-linux/{print $1}' | sort -u | while read -r lib; do
  mkdir -p "$ctx/rootfs$(dirname "$lib")"
  cp -L "$lib" "$ctx/rootfs$lib"
done
cp docker/Dockerfile "$ctx/Dockerfile"
docker build --quiet -t "$tag" "$ctx" >/dev/null 2>&1 || docker build -t "$tag" "$ctx"
echo "built image $tag from $bin ($(du -sh "$ctx/rootfs" | cut -f1))"
