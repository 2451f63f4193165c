"""A ground-station-flown vehicle stepped tick by tick, for the offboard / manual-control / orbit tests.

The real plant and the real vehicle core (:class:`gcs_tools.inprocess.InProcessFlight`) with the product's
:class:`autopilot.mavlink.gcs.GroundStationLink` and router, stepped synchronously on the vehicle's clock (no
threads, no pacing: as fast as the machine goes, the same flight every run). A test's messages are packed by
pymavlink (sysid 255, compid 190), parsed back from the bytes and dispatched by the router at the vehicle's
time, which is also the services' clock; COMMAND_ACKs come back over a real loopback UDP socket.
"""

from __future__ import annotations

import math
import select
import socket

import numpy as np
from pymavlink.dialects.v20 import common as M

from autopilot.config import load_config
from autopilot.mavlink.gcs import GroundStationLink
from autopilot.mavlink.router import Router
from autopilot.vehicle.types import Output
from gcs_tools.inprocess import InProcessFlight
from sitl_plant.config import load_config as plant_config

HOME = (47.397742, 8.545594, 488.0)  # the plant's default home (PX4's)
M_PER_DEG = 6371000.0 * math.pi / 180.0
#: MAVSDK's SET_POSITION_TARGET_LOCAL_NED type masks (offboard_impl.cpp)
MASK_POSITION = 0b1001_1111_1000  # 2552: position + yaw
MASK_VELOCITY = 0b1001_1100_0111  # 2503: velocity + yaw
MASK_POSITION_VELOCITY = 0b1001_1100_0000  # 2496
MASK_ALL = 0b1000_0000_0000  # 2048: position + velocity + acceleration + yaw
MASK_ACCELERATION = 0b1100_0011_1111  # 3135
MASK_VELOCITY_BODY_YAW_RATE = 0b0101_1100_0111  # 1479


class Bench:
    def __init__(self, autopilot: dict | None = None, wind=(0.0, 0.0, 0.0)):
        pc = plant_config(overrides={"wind": {"intensity": "none", "mean_ned_mps": list(wind)}})
        tree = {"gcs": {"listen_host": "127.0.0.1", "listen_port": 0, "outputs": []},
                "commander": {"disarm_preflight_s": 0.0}}
        for key, value in (autopilot or {}).items():
            tree.setdefault(key, {}).update(value)
        self.config = load_config(overrides=tree)
        self.flight = InProcessFlight(pc, self.config, keep_ticks=False)
        self.core = self.flight.core
        self.router = Router(log=lambda text: None)
        self.gcs = GroundStationLink(self.config, self.router, lambda: self.core.vehicle, mission=self.core.mission,
                                     log=lambda text: None)
        self.core.gcs = self.gcs
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parser = M.MAVLink(None)
        self.acks = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.acks.bind(("127.0.0.1", 0))
        self.acks.setblocking(False)
        self.peer = self.acks.getsockname()
        self.log: list[tuple] = []  # per tick: (t, truth position, velocity, euler, reference, mode, output)

    # -- time --------------------------------------------------------------------------------------------
    @property
    def vehicle(self):
        return self.core.vehicle

    @property
    def commander(self):
        return self.core.vehicle.commander

    @property
    def t(self) -> float:
        return self.flight.k / self.flight.rate_hz

    def tick(self) -> None:
        self.flight.tick()
        self.router.poll(self.t)
        truth = self.flight.plant.truth
        sp = self.vehicle.setpoint
        self.log.append((self.t, np.array(truth.position_ned_m), np.array(truth.velocity_ned_mps),
                         np.array(truth.euler_rad), sp.reference if sp is not None else None,
                         sp.mode if sp is not None else None, sp.output if sp is not None else None))

    def run(self, seconds: float, stream=None, rate_hz: float = 20.0, until=None) -> bool:
        """Tick ``seconds`` of vehicle time, sending ``stream()`` (a message, or None) at ``rate_hz``;
        stop early (True) once ``until()`` holds."""
        n = int(round(seconds * self.flight.rate_hz))
        every = max(1, int(round(self.flight.rate_hz / rate_hz)))
        for k in range(n):
            if stream is not None and k % every == 0:
                msg = stream()
                if msg is not None:
                    self.send(msg)
            self.tick()
            if until is not None and until():
                return True
        return until is None

    # -- messages ----------------------------------------------------------------------------------------
    def send(self, msg) -> None:
        for m in self._parser.parse_buffer(msg.pack(self.mav)) or []:
            self.router.dispatch(m, self.peer, self.t)

    def command(self, command: int, *params, frame: int | None = None) -> int:
        """COMMAND_LONG (or COMMAND_INT in ``frame``, x/y given in degrees) → the COMMAND_ACK's result."""
        p = list(params) + [0.0] * (7 - len(params))
        if frame is None:
            self.send(self.mav.command_long_encode(1, 1, command, 0, *p))
        else:
            def deg_e7(x):  # NaN ("unchanged") travels as INT32_MAX
                return 2**31 - 1 if math.isnan(x) else int(round(x * 1e7))
            self.send(self.mav.command_int_encode(1, 1, frame, command, 0, 0, *p[:4], deg_e7(p[4]), deg_e7(p[5]),
                                                  p[6]))
        while select.select([self.acks], [], [], 2.0)[0]:
            for m in self._parser.parse_buffer(self.acks.recv(4096)) or []:
                if m.get_type() == "COMMAND_ACK" and m.command == command:
                    return m.result
        raise AssertionError(f"no COMMAND_ACK for command {command}")

    def position_target(self, mask: int, frame: int = M.MAV_FRAME_LOCAL_NED, p=(0.0, 0.0, 0.0),
                        v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), yaw: float = 0.0, yaw_rate: float = 0.0):
        return self.mav.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *p, *v, *a, yaw, yaw_rate)

    def manual(self, x: float, y: float, z: float, r: float):
        """MANUAL_CONTROL as MAVSDK's set_manual_control_input sends it (×1000)."""
        return self.mav.manual_control_encode(1, int(x * 1000), int(y * 1000), int(z * 1000), int(r * 1000), 0)

    # -- the flight so far -----------------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        return np.array(self.flight.plant.truth.position_ned_m)

    @property
    def altitude_m(self) -> float:
        return -float(self.position[2])

    def arm_and_wait(self) -> None:
        """Wait for the origin (GPS), then arm."""
        assert self.run(20.0, until=lambda: self.commander.origin is not None and
                        self.commander.prearm_failure() is None), self.commander.prearm_failure()
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED

    def takeoff(self, alt_m: float = 5.0) -> None:
        self.arm_and_wait()
        # above home in either profile (a COMMAND_LONG's param7 is AMSL for PX4)
        assert self.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, alt_m,
                            frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == M.MAV_RESULT_ACCEPTED
        assert self.run(30.0, until=lambda: self.commander.mode.name == "HOLD" and self.commander.in_air)

    def series(self, since_s: float = 0.0, flying: bool = False):
        """(t, position, velocity, euler, references, modes) arrays of the ticks at or after ``since_s`` (only
        those flown closed loop, if ``flying``)."""
        rows = [r for r in self.log if r[0] >= since_s and (not flying or r[6] is Output.CLOSED_LOOP)]
        return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                np.array([r[3] for r in rows]), [r[4] for r in rows], [r[5] for r in rows])

    def close(self) -> None:
        self.gcs.close()
        self.acks.close()


def reference_steps(refs, dt: float):
    """Largest per-tick changes of the reference's position, velocity and acceleration (norms)."""
    p = np.array([r.position_ned_m for r in refs], dtype=float)
    v = np.array([r.velocity_ned_mps for r in refs], dtype=float)
    a = np.array([r.acceleration_ned_mps2 for r in refs], dtype=float)
    d = lambda x: float(np.linalg.norm(np.diff(x, axis=0), axis=1).max()) if len(x) > 1 else 0.0  # noqa: E731
    return d(p), d(v), d(a), v, a


__all__ = ["Bench", "HOME", "M_PER_DEG", "reference_steps", "MASK_POSITION", "MASK_VELOCITY",
           "MASK_POSITION_VELOCITY", "MASK_ALL", "MASK_ACCELERATION", "MASK_VELOCITY_BODY_YAW_RATE"]
