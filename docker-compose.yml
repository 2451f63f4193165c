# fxt-sitl in containers: a Zenoh router, the plant and the autopilot (docs/docker.md).
#
#   docker compose up -d --build                        # with registry access (python:3.11-slim, eclipse/zenoh)
#   make images && docker compose -f docker-compose.yml -f docker-compose.offline.yml up -d     # without
#   docker compose --profile monitor run --rm monitor   # the live telemetry table
#   docker compose down
#
# From the host: QGroundControl or pymavlink on UDP 14550 and MAVSDK on 14540 receive the vehicle (the
# autopilot sends there); ground stations that speak first send to 127.0.0.1:18570; Zenoh monitors connect
# to tcp/127.0.0.1:7447. Settings: the config loaders' environment variables, SITL_PLANT_<SECTION>__<FIELD>
# and AUTOPILOT_<SECTION>__<FIELD> (docs/architecture.md). `docker compose` and Debian's docker-compose 1.29
# both read this file.

x-sitl: &sitl # what the plant, autopilot and monitor share: one image, built from this directory
  image: fxt-sitl:latest
  build: .
  init: true # a small init as PID 1: signals reach the process, SIGTERM stops it at once
  restart: unless-stopped

services:
  zenoh: # the telemetry router; the autopilot joins it, monitors inside and outside compose read from it
    image: eclipse/zenoh:1.10.2 # the same 1.x as the eclipse-zenoh Python package
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting", "--rest-http-port", "8000"]
    ports:
      - "127.0.0.1:7447:7447/tcp" # host-side monitors: sitl monitor --connect tcp/127.0.0.1:7447
    restart: unless-stopped
    healthcheck: # the router answers on its admin space
      test: ["CMD-SHELL", "wget -q -O /dev/null 'http://127.0.0.1:8000/@/*/router' || exit 1"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s

  plant: # the quadrotor's physics and sensors: the HIL server on UDP 4560, at 100 Hz
    <<: *sitl
    command:
      - sitl-plant
      - --realtime # the plant's clock: ticks paced on the wall clock (free-running); the one line to change
      - --port=4560
      - --restart-on-peer-change # a new autopilot (a restarted container) starts a new flight, as `sitl up`
    environment:
      SITL_PLANT_WIND__INTENSITY: severe
      SITL_PLANT_SIM__SEED: "0"
      SITL_PLANT_LINK__LISTEN_HOST: 0.0.0.0 # reachable from the autopilot's container
    healthcheck: # HIL ticks go out and replies come back at >= half the tick rate: an autopilot flies it
      test: ["CMD", "python", "-m", "gcs_tools.health", "plant"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s

  autopilot: # the flight stack: flies the plant, talks MAVLink to ground stations, publishes on Zenoh
    <<: *sitl
    command: ["autopilot", "--plant", "plant:4560"]
    environment:
      AUTOPILOT_HIL__BIND_HOST: 0.0.0.0 # reachable from the plant's container
      AUTOPILOT_GCS__LISTEN_HOST: 0.0.0.0 # reachable through the published port below
      AUTOPILOT_ZENOH__CONNECT: tcp/zenoh:7447 # join the router; reconnects when it restarts
      AUTOPILOT_ZENOH__LISTEN: tcp/127.0.0.1:7448 # in-container endpoint for the health check
      AUTOPILOT_ZENOH__VEHICLE: "1"
      AUTOPILOT_GCS__OUTPUTS: host.docker.internal:14550,host.docker.internal:14540 # QGC and MAVSDK on the host
      AUTOPILOT_GCS__LISTEN_PORT: "18570"
      AUTOPILOT_GCS__PARAM_FILE: /data/autopilot_params.json # parameters survive restarts (volume below)
    volumes:
      - autopilot-params:/data
    ports:
      - "127.0.0.1:18570:18570/udp" # ground stations that speak first (MAVSDK udpout://127.0.0.1:18570)
    extra_hosts:
      - "host.docker.internal:host-gateway" # Linux; Docker Desktop (macOS, Windows) defines the name itself
    depends_on: # started, not healthy: each is healthy only once the other flies with it
      plant:
        condition: service_started
      zenoh:
        condition: service_started # flies without the router; telemetry joins when it is up
    healthcheck: # its HIL loop is answered: the last tick at most 1 s ago (the Zenoh snapshot's "loop")
      test: ["CMD", "python", "-m", "gcs_tools.health", "autopilot", "--connect", "tcp/127.0.0.1:7448"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 30s

  monitor: # the live telemetry table, on demand: docker compose --profile monitor run --rm monitor
    <<: *sitl
    profiles: ["monitor"]
    command: ["sitl", "monitor", "--connect", "tcp/zenoh:7447"]
    restart: "no"
    tty: true
    stdin_open: true
    depends_on:
      zenoh:
        condition: service_healthy

volumes:
  autopilot-params: {} # /data of the autopilot: its saved parameters
