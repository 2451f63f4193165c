#!/bin/sh
# `make images`: the fxt-sitl image with no container registry, from nothing but Debian's packages and PyPI
# on the host (docs/docker.md):
#   1. the base image fxt-sitl-base:bookworm (docker/base-image.sh; cached: kept while its recipe is unchanged),
#   2. the wheels of the build requirements and dependencies, for the base's CPython 3.11, into docker/wheels
#      (kept while docker/requirements.py prints the same list),
#   3. docker build --build-arg BASE_IMAGE=fxt-sitl-base:bookworm -t fxt-sitl:latest . (the Dockerfile installs
#      the wheels with no index).
# PIP: the pip to download with (default: python3 -m pip). The compose override docker-compose.offline.yml
# then runs it with the project's own Zenoh router.
set -eu
cd "$(dirname "$0")/.."
BASE=fxt-sitl-base:bookworm
IMAGE=${SITL_IMAGE:-fxt-sitl:latest}
PIP=${PIP:-python3 -m pip}

start=$(date +%s)
docker/base-image.sh "$BASE"

arch=$(uname -m)
want=$(python3 docker/requirements.py; echo "cp311 $arch")
if [ "$(cat docker/wheels/.requirements 2>/dev/null || true)" = "$want" ] && ls docker/wheels/*.whl >/dev/null 2>&1; then
    echo "wheels in docker/wheels are up to date"
else
    echo "downloading wheels (CPython 3.11, $arch) into docker/wheels ..."
    tmp=$(mktemp -d)
    python3 docker/requirements.py > "$tmp/requirements.txt"
    # shellcheck disable=SC2086  # $PIP may be a command with arguments
    $PIP download --quiet --disable-pip-version-check --dest "$tmp" --only-binary=:all: \
        --python-version 3.11 --implementation cp --abi cp311 \
        --platform "manylinux_2_28_$arch" --platform "manylinux_2_17_$arch" --platform "manylinux2014_$arch" \
        -r "$tmp/requirements.txt"
    rm -f docker/wheels/*.whl docker/wheels/.requirements
    mv "$tmp"/*.whl docker/wheels/
    rm -rf "$tmp"
    printf '%s\n' "$want" > docker/wheels/.requirements
fi

# No buildx plugin (Debian's docker.io): the classic builder, which builds this Dockerfile the same way.
docker buildx version >/dev/null 2>&1 || export DOCKER_BUILDKIT=0
echo "building $IMAGE on $BASE (the dependency layer takes minutes the first time, seconds after) ..."
log=$(mktemp)
docker build --quiet --build-arg "BASE_IMAGE=$BASE" -t "$IMAGE" . >/dev/null 2>"$log" || { cat "$log" >&2; rm -f "$log"; exit 1; }
rm -f "$log"
docker image ls --format "image {{.Repository}}:{{.Tag}}: {{.Size}}" "$IMAGE"
echo "make images: done in $(( $(date +%s) - start )) s"
