#!/bin/sh
# The offline base image: Debian bookworm (minbase) + python3 + venv, from Debian's packages on this host,
# imported with `docker import` — the same Python 3.11 as python:3.11-slim, for machines that cannot pull it.
#
#   docker/base-image.sh [TAG]          (default fxt-sitl-base:bookworm; needs root, debootstrap, docker)
#
# Cached: an image of TAG whose label fxt-sitl.recipe matches the recipe below (suite, packages, what is pruned)
# is kept as it is, so a second run takes a second. DEBIAN_MIRROR overrides the mirror (default deb.debian.org).
set -eu

TAG=${1:-fxt-sitl-base:bookworm}
SUITE=bookworm
PACKAGES=python3,python3-venv
# What a container never reads: package lists and caches, documentation, manuals, translations, logs.
PRUNE="var/lib/apt/lists/* var/cache/apt/* var/cache/debconf/*-old usr/share/doc/* usr/share/man/* usr/share/info/*
       usr/share/locale/* var/log/*.log var/log/apt/*"
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
RECIPE=$(set -f; printf '%s\n' 1 "$SUITE" "$PACKAGES" $PRUNE | sha256sum | cut -c1-16)  # 1: bump if the method changes
PATH=$PATH:/usr/sbin:/sbin  # debootstrap lives there; not on every PATH

have=$(docker image inspect --format '{{ index .Config.Labels "fxt-sitl.recipe" }}' "$TAG" 2>/dev/null || true)
if [ "$have" = "$RECIPE" ]; then
    echo "base image $TAG is up to date (recipe $RECIPE)"
    exit 0
fi
command -v debootstrap >/dev/null || { echo "$0: debootstrap not found (make sysdeps, or apt-get install debootstrap)" >&2; exit 1; }
[ "$(id -u)" = 0 ] || { echo "$0: debootstrap needs root (run make images as root once; the image is cached)" >&2; exit 1; }

rootfs=$(mktemp -d "${TMPDIR:-/tmp}/fxt-sitl-rootfs.XXXXXX")
trap 'rm -rf "$rootfs"' EXIT
echo "debootstrap $SUITE ($PACKAGES) from $MIRROR ..."
debootstrap --variant=minbase --include="$PACKAGES" "$SUITE" "$rootfs" "$MIRROR" >"$rootfs.log" 2>&1 \
    || { tail -20 "$rootfs.log" >&2; rm -f "$rootfs.log"; exit 1; }
rm -f "$rootfs.log"
(cd "$rootfs" && rm -rf $PRUNE)  # the patterns expand inside the new root
tar -C "$rootfs" --numeric-owner -c . | docker import \
    --change "LABEL fxt-sitl.recipe=$RECIPE" \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8' \
    --change 'CMD ["python3"]' \
    --message "debootstrap --variant=minbase --include=$PACKAGES $SUITE" - "$TAG" >/dev/null
docker image ls --format 'base image {{.Repository}}:{{.Tag}}: {{.Size}}' "$TAG"
