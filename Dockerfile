# fxt-sitl: plant, autopilot and ground tools in one image (docs/docker.md).
#   with registry access:  docker compose up --build     (python:3.11-slim; dependencies from PyPI)
#   offline:               make images                   (a Debian base made on the host; wheels in docker/wheels)
ARG BASE_IMAGE=python:3.11-slim

# --- dependencies: a venv built apart, so the wheels never reach the final image -------------------------------
FROM ${BASE_IMAGE} AS deps
COPY pyproject.toml docker/requirements.py docker/install-deps.sh /tmp/build/
# Wheels in docker/wheels (make images downloads them) are installed with no index; an empty folder: PyPI.
COPY docker/wheels/ /tmp/wheels/
RUN sh /tmp/build/install-deps.sh /tmp/build/pyproject.toml /tmp/wheels

# --- the image: settings first, then the dependency layer, then the source (what changes most, last) ----------
FROM ${BASE_IMAGE}
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin sitl \
    && mkdir /data && chown sitl:sitl /data  # the autopilot's saved parameters (a volume in compose)
WORKDIR /home/sitl
# 4560/udp plant HIL, 18570/udp GCS link (ground stations that speak first), 7447/tcp Zenoh
EXPOSE 4560/udp 18570/udp 7447/tcp
CMD ["sitl", "--help"]

# Dependency layer: changes only with pyproject.toml or the wheels, so editing the source never reinstalls them.
COPY --from=deps /opt/venv /opt/venv

# Source layer: the package itself (console scripts sitl-plant, autopilot, sitl), built with no network.
COPY pyproject.toml README.md /opt/fxt-sitl/
COPY sitl_common /opt/fxt-sitl/sitl_common
COPY sitl_plant /opt/fxt-sitl/sitl_plant
COPY autopilot /opt/fxt-sitl/autopilot
COPY gcs_tools /opt/fxt-sitl/gcs_tools
RUN pip install --quiet --no-deps --no-build-isolation --no-index /opt/fxt-sitl \
    && rm -rf /opt/fxt-sitl/build /opt/fxt-sitl/*.egg-info
USER sitl
