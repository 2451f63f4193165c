# Override for machines with no container registry (this project's own): nothing is pulled.
#
#   make images                                                            # fxt-sitl:latest, built offline
#   docker compose -f docker-compose.yml -f docker-compose.offline.yml up -d
#   (or: export COMPOSE_FILE=docker-compose.yml:docker-compose.offline.yml, then plain `docker compose ...`)
#
# - The router is the project's own `sitl router` (the eclipse-zenoh runtime of the Python package in router
#   mode, the same code as zenohd's) in the fxt-sitl image, instead of the eclipse/zenoh image.
# - A rebuild (`up --build`) starts from the Debian base that `make images` made on the host and installs the
#   wheels it downloaded into docker/wheels.

x-offline-build: &offline-build
  build:
    context: .
    args:
      BASE_IMAGE: fxt-sitl-base:bookworm # docker/base-image.sh: debootstrap minbase + python3, docker import

services:
  zenoh:
    image: fxt-sitl:latest
    init: true
    command: ["sitl", "router", "--listen", "tcp/0.0.0.0:7447"]
    healthcheck: # a query from one client is routed to another through the router
      test: ["CMD", "python", "-m", "gcs_tools.health", "router", "--connect", "tcp/127.0.0.1:7447"]
  plant: *offline-build
  autopilot: *offline-build
  monitor: *offline-build
