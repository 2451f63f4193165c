"""A scripted flight is the vehicle's, seen as any flight: `autopilot --scenario paper` over MAVLink with its GCS link
and Zenoh on, watched by a pymavlink ground station and a Zenoh client while it flies eq 78.

The plant paces its ticks to the wall clock (paced lockstep), so the ground station sees the flight in real time:
HEARTBEAT armed in OFFBOARD, EXTENDED_SYS_STATE in the air, LOCAL_POSITION_NED within 0.1 m of the plant's truth at
the same instant, WIND_COV with an estimate, and on Zenoh the same topics as any flight.
"""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.telemetry import schema
from gcs_tools.flightlogs import read_csv
from gcs_tools.launch import TwoProcessFlight
from gcs_tools.monitor import open_client
from mavharness import decode_datagram

DURATION_S = 12.0


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_ground_station_sees_the_scripted_flight_armed_in_offboard_in_the_air_where_it_is(tmp_path):
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where QGroundControl listens
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    endpoint = f"tcp/127.0.0.1:{_free_port(socket.SOCK_STREAM)}"
    overrides = {"gcs": {"listen_host": "127.0.0.1", "listen_port": 0,
                         "outputs": [f"127.0.0.1:{gcs.getsockname()[1]}"]},
                 "zenoh": {"listen": [endpoint]}}
    received: list = []
    zenoh_topics: dict[str, list] = {}
    stop = threading.Event()

    def listen() -> None:
        parser = mavlink.MAVLink(None)
        while not stop.is_set():
            try:
                data = gcs.recv(65535)
            except OSError:
                continue
            received.extend((time.monotonic(), m) for m in decode_datagram(parser, data))

    thread = threading.Thread(target=listen, daemon=True)
    with TwoProcessFlight(tmp_path, "fxteso-asmc", seed=3, duration_s=DURATION_S, paced=True, scenario="paper",
                          gcs=True, zenoh=True, autopilot_overrides=overrides) as flight:
        thread.start()
        session = open_client([endpoint], "test")
        session.declare_subscriber("sitl/1/*", lambda s: zenoh_topics.setdefault(
            str(s.key_expr).split("/")[-1], []).append(json.loads(s.payload.to_bytes())))
        art = flight.wait()
        session.close()
    stop.set()
    thread.join(2.0)
    gcs.close()

    by_type: dict[str, list] = {}
    for _, m in received:
        by_type.setdefault(m.get_type(), []).append(m)
    # armed, in OFFBOARD (PX4 main mode 6), in the air, during the flight
    flying = [hb for hb in by_type["HEARTBEAT"] if hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED]
    assert flying and all((hb.custom_mode >> 16) & 0xFF == 6 for hb in flying), by_type["HEARTBEAT"][-3:]
    assert any(s.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR for s in by_type["EXTENDED_SYS_STATE"])
    # where the vehicle says it is, against where the plant had it at that time
    plant = read_csv(art.out_dir / "plant.csv")
    t_plant = plant["t_us"] * 1e-6
    errors = []
    for m in by_type["LOCAL_POSITION_NED"]:
        t = m.time_boot_ms * 1e-3
        k = int(np.searchsorted(t_plant, t))
        if 1.0 < t < DURATION_S - 0.1 and k < len(t_plant):
            truth = np.array([plant[f"truth_{a}_m"][k] for a in "xyz"])
            errors.append(float(np.linalg.norm(np.array([m.x, m.y, m.z]) - truth)))
    assert len(errors) > 50, len(errors)
    assert max(errors) < 0.1, max(errors)
    wind = [w for w in by_type["WIND_COV"] if np.isfinite(w.wind_x)]
    assert wind, "WIND_COV never carried an estimate while flying"
    # on Zenoh, the topics of any flight, valid against their schema, the status saying the same
    for topic in ("state", "attitude", "position", "estimator", "controller", "wind", "status"):
        assert zenoh_topics.get(topic), (topic, sorted(zenoh_topics))
        schema.validate(zenoh_topics[topic][-1], topic)
    assert any(s["mode"] == "OFFBOARD" and s["armed"] and s["landed_state"] == "in_air" for s in zenoh_topics["status"])
