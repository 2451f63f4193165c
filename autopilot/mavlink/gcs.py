"""The ground-station link: one UDP socket for every GCS and API client (QGroundControl, MAVSDK, MAVProxy, pymavlink).

PX4 SITL's conventions: the vehicle listens on ``gcs.listen_port`` (18570, on 127.0.0.1 unless configured) for
clients that speak first and sends its stream to ``gcs.outputs`` (127.0.0.1:14550 where QGroundControl listens,
127.0.0.1:14540 where MAVSDK's ``udpin://:14540`` listens). Any peer that sends us MAVLink is answered at its
address and, while it keeps talking (``peer_timeout_s``), gets the broadcast stream too: several ground stations
at once. A peer is keyed by address, so MAVSDK listening on an output port and answering from it is one peer,
not two. The peer table holds ``max_peers``; a full table forgets the unauthenticated peer that arrived last
(never a signed one), preferring those that sent no GCS HEARTBEAT.

Input is MAVLink 2 (the fast decoder of :mod:`sitl_common.mavlink_wire`) or MAVLink 1 (QGroundControl and
MAVProxy may start with it; parsed by pymavlink); we always send MAVLink 2. Garbage is dropped and counted,
reported once per kind. Each ``receive`` handles at most ``rx_budget`` datagrams, so a flood costs the loop a
bounded slice per wake-up.

MAVLink 2 signing (docs/security.md): with a key (``gcs.signing_key_file``, or installed by SETUP_SIGNING) every
frame we send is signed and only frames signed with the key and fresh (:class:`sitl_common.mavlink_signing.
Signing`) are acted on; unsigned ones (but RADIO_STATUS, as the spec suggests), badly signed and replayed ones
are refused and counted. SETUP_SIGNING is consumed here: accepted from loopback while no key is set, and only
signed with the current key once one is.

The datalink failsafe (:meth:`GcsLink.gcs_alive`) watches HEARTBEATs of type MAV_TYPE_GCS, as PX4's commander
does (``telemetry_status.heartbeat_type_gcs``), signed ones only while a key is set; other HEARTBEAT types
(``sitl`` one-shot commands send MAV_TYPE_ONBOARD_CONTROLLER, as an API client may) are a peer, not a ground
station to lose. HEARTBEATs are consumed here, not routed.
"""

from __future__ import annotations

import errno
import math
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable, Iterator

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.config import AutopilotConfig, GcsParams
from autopilot.mavlink.commands import CommandRequest, CommandService
from autopilot.mavlink.ftp import FtpRefusal
from autopilot.mavlink.missions import MissionService
from autopilot.mavlink.mode_service import ModeService
from autopilot.mavlink.params import ParamService, ParamSpec, ParamStore, param_table
from autopilot.mavlink.profile import profile as gcs_profile
from autopilot.mavlink.service import COMPONENT_ID, SYSTEM_ID
from autopilot.mavlink.setpoints import SetpointService
from autopilot.mavlink.standard_modes import AVAILABLE_MODES_ID
from autopilot.mavlink.statustext import StatusTextLimiter, statustext
from autopilot.mavlink.telemetry import TelemetryService
from sitl_common.mavlink_signing import (REPLAY_WINDOW, Signing, frame_link_id, read_key_file, read_timestamp_file,
                                         timestamp_from_unix, write_key_file, write_timestamp_file)
from sitl_common.mavlink_wire import (DatagramDecoder, FrameEncoder, MavlinkSocket, Peer, TlogWriter, crc_x25, layout,
                                      parse_host_port, resolve_ipv4)
from autopilot.vehicle.commander import FORCE_MAGIC
from autopilot.vehicle.mission import GLOBAL_FRAMES, RELATIVE_FRAMES, MissionExecutor, whole_number
from autopilot.vehicle.modes import FlightMode
from autopilot.vehicle.vehicle import Vehicle, VehicleSnapshot

def _log(text: str) -> None:
    print(f"autopilot: {text}", file=sys.stderr, flush=True)


@dataclass
class PeerState:
    last_rx_s: float
    first_rx_s: float = 0.0  # when it entered the table
    system_id: int = 0
    component_id: int = 0
    gcs: bool = False  # sent a HEARTBEAT of type MAV_TYPE_GCS
    authenticated: bool = False  # sent a frame signed with our key
    link_id: int | None = None  # the signing link id of its last signed frame


TIMESTAMP_SAVE_S = 10.0  # how often the signing timestamp is saved (the spec asks for at least once a minute)
#: Frames accepted unsigned while a key is set: RADIO_STATUS (radios that cannot sign; mavlink.io's example)
UNSIGNED_ALLOWED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
SETUP_SIGNING_ID = mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING
#: Why a frame was refused while signing is on → the text of its one warning line
REFUSALS = {"unsigned": "unsigned", "bad_signature": "badly signed", "replayed": "replayed (old timestamp)",
            "stale": "stale (timestamp over a minute old)", "mavlink1": "MAVLink 1 (cannot be signed)"}


def is_loopback(host: str) -> bool:
    return host.startswith("127.") or host in ("localhost", "::1")


def redact_setup_signing(frame: bytes) -> bytes:
    """A SETUP_SIGNING frame for the tlog: its key bytes 0xFF, unsigned, CRC recomputed (a key is never logged)."""
    lay = layout(SETUP_SIGNING_ID)
    wire = list(lay.unpack(frame))
    at = lay.index("secret_key")
    wire[at:at + 32] = [0xFF] * 32
    payload = lay.struct.pack(*wire)
    body = bytes((len(payload), 0)) + frame[3:10] + payload
    return b"\xfd" + body + crc_x25(body, lay.crc_extra).to_bytes(2, "little")


def _text(text: Any) -> str:
    return text.decode("utf-8", "replace") if isinstance(text, (bytes, bytearray)) else str(text)


def parse_output(text: str) -> Peer:
    """``HOST:PORT`` → ``(dotted IPv4, port)``; ValueError names the problem."""
    try:
        host, port = parse_host_port(text)
    except ValueError as exc:
        raise ValueError(f"gcs.outputs: {exc}") from None
    return resolve_ipv4(host, port)


class GcsLink(MavlinkSocket):
    """The GCS endpoint: the autopilot's MAVLink socket (:class:`sitl_common.mavlink_wire.MavlinkSocket`, the same
    codec, framing and errno policy as the HIL socket) with a ground-station peer table.

    ``receive(budget)`` yields ``(message, peer)`` (MAVLink 2 through the shared decoder, MAVLink 1 through
    pymavlink), ``send(msg, peer | None)`` (None: every output and live peer), ``gcs_alive(now, timeout)``.
    """

    def __init__(self, params: GcsParams, *, tlog: TlogWriter | None = None, log: Callable[[str], None] = _log,
                 clock: Callable[[], float] = time.monotonic, system_id: int = SYSTEM_ID,
                 component_id: int = COMPONENT_ID):
        self.params = params
        self._log = log
        self._clock = clock
        self.system_id, self.component_id = system_id, component_id
        self.on_send: Callable[[Any], None] | None = None  # sees every message sent (e.g. the Zenoh bridge)
        self.outputs: list[Peer] = list(dict.fromkeys(parse_output(o) for o in params.outputs))
        if is_loopback(params.listen_host):
            for i, (host, _) in enumerate(self.outputs):
                if not is_loopback(host):
                    raise ValueError(f"gcs.outputs[{i}]: {host} is not reachable from gcs.listen_host "
                                     f"{params.listen_host} (loopback); set gcs.listen_host = \"0.0.0.0\"")
        key = read_key_file(params.signing_key_file) if params.signing_key_file else None
        self.signing = Signing(key)
        #: our signing timestamp, saved beside the key file every TIMESTAMP_SAVE_S and at close (the spec's
        #: "save the timestamp"): after a restart no frame signed before it is accepted
        self.timestamp_file = params.signing_key_file + ".timestamp" if params.signing_key_file else None
        self._saved_timestamp, self._next_save_s = 0, 0.0
        if self.timestamp_file is not None:
            saved = read_timestamp_file(self.timestamp_file)
            if saved is not None:
                self.signing.resume(saved, time.time())
        encoder = FrameEncoder(system_id, component_id, self.signing)
        decoder = DatagramDecoder(self._on_drop)
        try:
            super().__init__((params.listen_host, params.listen_port), encoder, decoder, tlog)
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE or params.listen_port == 0:
                raise
            super().__init__((params.listen_host, 0), encoder, decoder, tlog)  # another vehicle has the port
            log(f"warning: GCS port {params.listen_port} in use; listening on {self.address[1]} instead")
        self.mav = self.encoder.mav
        self.peers: OrderedDict[Peer, PeerState] = OrderedDict()
        self._v1: OrderedDict[Peer, mavlink2.MAVLink] = OrderedDict()
        self.last_gcs_heartbeat_s: float | None = None  # of a HEARTBEAT that counts for the failsafe
        self.statustext_limit = StatusTextLimiter()
        self.counters = {"v1_frames": 0, "v1_bad": 0, "own_echo": 0, "frames": 0, "sent": 0, "peers_seen": 0,
                         "peers_evicted": 0, "peers_untracked": 0, "setup_signing": 0, "setup_signing_refused": 0}
        self.refused = {kind: 0 for kind in REFUSALS}  # frames not acted on while signing is on

    # -- input -------------------------------------------------------------------------------------------
    def _on_drop(self, kind: str, detail: str) -> None:
        self._log(f"warning: dropped {kind} input on the GCS link: {detail} (counted; further ones silently)")

    def _decode_v1(self, peer: Peer, data: bytes) -> list:
        parser = self._v1.pop(peer, None)
        if parser is None:
            parser = mavlink2.MAVLink(None)
            parser.robust_parsing = True
            while len(self._v1) >= self.params.max_peers:
                self._v1.popitem(last=False)
        self._v1[peer] = parser
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input
            msgs = []
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if len(good) < len(msgs):
            self.counters["v1_bad"] += len(msgs) - len(good)
        self.counters["v1_frames"] += len(good)
        return good

    def receive(self, budget: int | None = None) -> Iterator[tuple[Any, Peer]]:
        """Yield ``(message, peer)`` for up to ``min(budget, rx_budget)`` waiting datagrams (never blocks).
        Our own stream looped back is dropped; with a key set, frames that are not signed with it (or replayed)
        are refused; HEARTBEATs (liveness) and SETUP_SIGNING are consumed here, not routed."""
        n = self.params.rx_budget if budget is None else min(budget, self.params.rx_budget)
        for data, peer in self._datagrams(n):
            if data[:1] == b"\xfe":  # MAVLink 1 (a datagram starting with 0xFD is decoded as MAVLink 2)
                pairs = [(m, None) for m in self._decode_v1(peer, data)]
            else:
                pairs = self.decoder.decode(data)
                if self.tlog is not None:
                    for msg, frame in pairs:
                        self.tlog.write(redact_setup_signing(frame) if msg.get_msgId() == SETUP_SIGNING_ID
                                        else frame)
            if not pairs:
                continue
            now = self._clock()
            for msg, frame in pairs:
                src = (msg.get_srcSystem(), msg.get_srcComponent())
                if src == (self.system_id, self.component_id):  # our own stream looped back: not a peer
                    self.counters["own_echo"] += 1
                    continue
                signed = False
                if self.signing.active:
                    why = "mavlink1" if frame is None else self.signing.check(frame, time.time())
                    if why is None:
                        signed = True
                    elif why in ("unsigned", "mavlink1") and msg.get_msgId() in UNSIGNED_ALLOWED:
                        pass
                    else:
                        self._refuse(why, peer, msg)
                        continue
                self.counters["frames"] += 1
                state = self._note(peer, src, now)
                if signed:
                    state.authenticated, state.link_id = True, frame_link_id(frame)
                kind = msg.get_type()
                if kind == "HEARTBEAT":
                    if msg.type == mavlink2.MAV_TYPE_GCS:
                        state.gcs = True
                        if signed or not self.signing.active:
                            self.last_gcs_heartbeat_s = now
                    continue
                if kind == "SETUP_SIGNING":
                    self._setup_signing(msg, peer, signed)
                    continue
                yield msg, peer

    def _refuse(self, why: str, peer: Peer, msg) -> None:
        self.refused[why] += 1
        if self.refused[why] == 1:
            self._log(f"warning: refused {REFUSALS[why]} {msg.get_type()} from {peer[0]}:{peer[1]}: signing is on "
                      f"(counted; further ones silently)")

    def _setup_signing(self, msg, peer: Peer, signed: bool) -> None:
        """SETUP_SIGNING: install the key (a zero key: signing off), from loopback while no key is set, signed
        with the current key once one is; saved to ``gcs.signing_key_file`` when one is configured."""
        if msg.target_system != self.system_id or not (signed or is_loopback(peer[0])):
            self.counters["setup_signing_refused"] += 1
            if self.counters["setup_signing_refused"] == 1:
                self._log(f"warning: refused SETUP_SIGNING from {peer[0]}:{peer[1]} (only from loopback, or signed "
                          f"with the current key; counted, further ones silently)")
            return
        key = bytes(msg.secret_key)
        # an initial timestamp far ahead of the clock would make every new stream "stale": at most a minute ahead
        self.signing.set_key(key, min(msg.initial_timestamp, timestamp_from_unix(time.time()) + REPLAY_WINDOW))
        self.counters["setup_signing"] += 1
        for state in self.peers.values():
            state.authenticated = False
        where = ""
        if self.params.signing_key_file:
            try:
                write_key_file(self.params.signing_key_file, key)
                where = f", saved to {self.params.signing_key_file}"
            except OSError as exc:
                where = f", NOT saved to {self.params.signing_key_file} ({exc.strerror or exc}): kept for this run"
        what = "signing on: a new key" if self.signing.active else "signing off (a zero key)"
        self._log(f"{what} from {peer[0]}:{peer[1]} (SETUP_SIGNING){where}")

    def _note(self, peer: Peer, src: tuple[int, int], now: float) -> PeerState:
        state = self.peers.pop(peer, None)
        if state is None:
            state = PeerState(now, now)
            self.counters["peers_seen"] += 1
            if len(self.peers) >= self.params.max_peers and not self._evict():
                self.counters["peers_untracked"] += 1  # answered, but no room: every peer is authenticated
                state.system_id, state.component_id = src
                return state
        state.last_rx_s = now
        state.system_id, state.component_id = src
        self.peers[peer] = state  # most recent last
        return state

    def _evict(self) -> bool:
        """Make room: forget the unauthenticated peer that arrived last, one that never sent a GCS HEARTBEAT
        first. A signed peer is never forgotten; a flood of new source ports churns among its own entries and
        leaves the ground stations that were there before it (silent ones go by ``expire``)."""
        victims = [(st.gcs, -st.first_rx_s, i, p) for i, (p, st) in enumerate(self.peers.items())
                   if not st.authenticated]
        if not victims:
            return False
        del self.peers[min(victims)[3]]
        self.counters["peers_evicted"] += 1
        return True

    # -- liveness ----------------------------------------------------------------------------------------
    def gcs_alive(self, now_s: float, timeout_s: float) -> bool:
        """A HEARTBEAT that counts (type MAV_TYPE_GCS; signed while a key is set) arrived within ``timeout_s``."""
        return self.last_gcs_heartbeat_s is not None and now_s - self.last_gcs_heartbeat_s < timeout_s

    def report_suppressed(self, now_s: float) -> None:
        """The STATUSTEXT held back by the rate limit, one summary per cause when due (and a log line)."""
        for severity, text in self.statustext_limit.reports(now_s):
            self._log(f"STATUSTEXT rate limit: {text}")
            self._send(statustext(self.mav, severity, text), None)

    def save_timestamp(self, now_s: float, force: bool = False) -> None:
        """Save the signing timestamp (at most every TIMESTAMP_SAVE_S, unless ``force``); an error is warned once
        and saving stops, the link goes on."""
        if self.timestamp_file is None or not self.signing.active or self.signing.timestamp == self._saved_timestamp:
            return
        if not force and now_s < self._next_save_s:
            return
        self._next_save_s = now_s + TIMESTAMP_SAVE_S
        try:
            write_timestamp_file(self.timestamp_file, self.signing.timestamp)
            self._saved_timestamp = self.signing.timestamp
        except OSError as exc:
            self._log(f"warning: cannot save the signing timestamp to {self.timestamp_file} "
                      f"({exc.strerror or exc}); not saved from now on")
            self.timestamp_file = None

    def close(self) -> None:
        self.save_timestamp(0.0, force=True)
        super().close()

    def expire(self, now_s: float) -> None:
        """Forget peers silent for ``peer_timeout_s`` (outputs always stay)."""
        while self.peers:
            peer, state = next(iter(self.peers.items()))
            if now_s - state.last_rx_s < self.params.peer_timeout_s:
                break
            del self.peers[peer]

    def destinations(self) -> list[Peer]:
        return list(dict.fromkeys([*self.outputs, *self.peers]))

    # -- output ------------------------------------------------------------------------------------------
    def send(self, msg: Any, peer: Peer | None = None) -> None:
        """Send to ``peer``, or (None) to every output and live peer. Errors are counted, never raised.
        STATUSTEXT passes the per-cause rate limit (:class:`autopilot.mavlink.statustext.StatusTextLimiter`)."""
        if msg.get_type() == "STATUSTEXT" and not self.statustext_limit.admit(
                msg.severity, _text(msg.text), self._clock()):
            return
        self._send(msg, peer)

    def _send(self, msg: Any, peer: Peer | None) -> None:
        frame = self.encoder.pack(msg)
        self.counters["sent"] += self.send_frame_to(frame, [peer] if peer is not None else self.destinations())
        if self.on_send is not None:
            self.on_send(msg)

    def stats(self) -> dict:
        return {**self.counters, "statustext_suppressed": self.statustext_limit.suppressed,
                "datagrams": self.datagrams, "send_errors": self.send_errors,
                "signing": self.signing.active, "refused": dict(self.refused),
                "recv_errors": self.recv_errors, "drops": dict(self.decoder.drops),
                "peers": [f"{h}:{p}" for h, p in self.peers], "outputs": [f"{h}:{p}" for h, p in self.outputs],
                "address": f"{self.address[0]}:{self.address[1]}"}


# ==================================================================================================== wiring
M = mavlink2
VehicleFn = Callable[[], "Vehicle | None"]


def register_vehicle_commands(commands: CommandService, vehicle: VehicleFn, missions: MissionService, *,
                              px4: bool = True) -> None:
    """The vehicle's COMMAND_LONG / COMMAND_INT handlers (docs/px4-interface.md §5 has the table).

    ``px4`` (the PX4 interface, docs/px4-interface.md §5): NAV_TAKEOFF param7 and DO_REPOSITION's altitude are
    metres AMSL in COMMAND_LONG and in a GLOBAL frame, as PX4 reads them (QGroundControl sends the takeoff so,
    MAVSDK all NaN: MIS_TAKEOFF_ALT); DO_REPOSITION param4 is the yaw in radians. Otherwise (the generic
    interface) a COMMAND_LONG's param7 is above home, as MAVSDK sends it to a MAV_AUTOPILOT_GENERIC vehicle, and
    the reposition yaw is in degrees. A COMMAND_INT in a GLOBAL_RELATIVE_ALT frame is above home in both. No
    vehicle yet (no sensor data) → TEMPORARILY_REJECTED.
    """
    def on_commander(fn: Callable) -> Callable[[CommandRequest], int]:
        def handler(req: CommandRequest) -> int:
            v = vehicle()
            if v is None:
                return M.MAV_RESULT_TEMPORARILY_REJECTED
            return fn(v.commander, req)
        return handler

    def amsl(req: CommandRequest) -> bool:
        """Is param7 (z) above sea level? (else above home)"""
        if req.frame is None:
            return px4
        return req.frame not in RELATIVE_FRAMES

    def arm(c, req):
        force = req.param(2) == FORCE_MAGIC
        if req.param(1) == 1.0:
            return c.arm(force)
        if req.param(1) == 0.0:
            return c.disarm(force)
        return M.MAV_RESULT_DENIED

    def takeoff(c, req):
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return M.MAV_RESULT_DENIED
        return c.takeoff(req.param(7), amsl=amsl(req))

    def reposition(c, req):
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return M.MAV_RESULT_DENIED
        flags = whole_number(req.param(2))
        if px4 and (flags is None or not flags & 1 or flags & ~1):  # PX4: bit 0 (CHANGE_MODE) set, no other
            return M.MAV_RESULT_UNSUPPORTED
        yaw = req.param(4)
        if not px4 and math.isfinite(yaw):
            yaw = math.radians(yaw)
        return c.reposition(req.param(5), req.param(6), req.param(7), yaw, req.param(1), not amsl(req))

    def loiter_unlimited(c, req):
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return M.MAV_RESULT_DENIED
        if not amsl(req):
            return M.MAV_RESULT_DENIED  # (p7 is read AMSL)
        return c.loiter_unlimited(req.param(5), req.param(6), req.param(7))

    def set_roi(c, req):
        if req.frame is not None and req.frame not in GLOBAL_FRAMES:
            return M.MAV_RESULT_DENIED
        return c.set_roi(req.param(5), req.param(6), req.param(7))

    def mission_start(c, req):
        # last_item 0 is what QGroundControl and most tools send for "the whole mission" (PX4 ignores both
        # params): read it as "to the end", like a last_item below first_item
        last = req.param(2)
        return c.mission_start(req.param(1), -1 if last == 0 else last)

    handlers = {
        M.MAV_CMD_COMPONENT_ARM_DISARM: arm,
        M.MAV_CMD_NAV_TAKEOFF: takeoff,
        M.MAV_CMD_NAV_LAND: lambda c, req: c.land(),
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c, req: c.return_to_launch(),
        M.MAV_CMD_MISSION_START: mission_start,
        M.MAV_CMD_DO_REPOSITION: reposition,
        M.MAV_CMD_DO_CHANGE_SPEED: lambda c, req: c.change_speed(req.param(2), req.param(1)),
        M.MAV_CMD_NAV_LOITER_UNLIM: loiter_unlimited,
        M.MAV_CMD_DO_PAUSE_CONTINUE: lambda c, req: c.pause_continue(req.param(1)),
        M.MAV_CMD_DO_SET_HOME: lambda c, req: c.set_home(req.param(1), req.param(5), req.param(6), req.param(7)),
        M.MAV_CMD_DO_SET_ROI_LOCATION: set_roi,
        M.MAV_CMD_DO_SET_ROI_NONE: lambda c, req: c.set_roi(),
    }
    for command, fn in handlers.items():
        commands.register(command, on_commander(fn))
    commands.register(M.MAV_CMD_DO_SET_MISSION_CURRENT, lambda req: missions.do_set_mission_current(req.param(1)))


class GroundStationLink:
    """The GCS link with its services, wired to the vehicle: parameters (live, persisted), missions, commands,
    telemetry. The app adds ``(link, router)`` to its event loop, registers :attr:`router` with these services
    (``router.add``), calls :meth:`after_tick` once per control tick (after the HIL reply) and waits at most until
    :meth:`next_deadline_s`.

    ``vehicle()`` gives the current :class:`Vehicle` (None before one exists, or when the process flies a
    scenario of its own); ``status()`` the loop's figures for SYS_STATUS (``{"load": 0..1}``).
    """

    handles = frozenset()

    def __init__(self, config: AutopilotConfig, router: Any, vehicle: VehicleFn, *, store: ParamStore | None = None,
                 mission: MissionExecutor | None = None, tlog: TlogWriter | None = None,
                 log: Callable[[str], None] = _log, status: Callable[[], dict] | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.vehicle = vehicle
        self._clock = clock
        self.profile = gcs_profile(config.gcs.profile)
        self.link = GcsLink(config.gcs, tlog=tlog, log=log, clock=clock, system_id=config.gcs.system_id)
        send, mav = self.link.send, self.link.mav
        self.store = store if store is not None else ParamStore(config, table=param_table(config.gcs.profile))
        self.store.on_change = self._on_param_change
        self.store.armed = self._armed
        self.params = ParamService(send, mav, self.store, c_cast=not self.profile.px4)
        self.missions = MissionService(send, mav, mission, set_current=self._on_set_current,
                                       mission_mode=self._mission_mode)
        self.commands = CommandService(send, mav)
        self._status = status
        self.telemetry = TelemetryService(send, mav, config.gcs.rates, self.snapshot,
                                          mission_current=self.missions.current_message, status=self._sys_status,
                                          destinations=self.link.destinations, profile=self.profile)
        self.telemetry.register_commands(self.commands, clock)
        # PX4's reading of NAV_TAKEOFF / DO_REPOSITION (AMSL, yaw in rad) only where the vehicle presents PX4's
        # interface: MAVSDK sends a GENERIC vehicle the takeoff altitude above home
        register_vehicle_commands(self.commands, vehicle, self.missions, px4=self.profile.px4)
        # SET_MODE, DO_SET_MODE, the standard-modes protocol
        self.modes = ModeService(send, mav, vehicle, system_id=config.gcs.system_id,
                                 arducopter_numbers=not self.profile.px4)
        self.modes.register_commands(self.commands)
        self.telemetry.requestable[AVAILABLE_MODES_ID] = self.modes.request_available_modes
        self.ftp = FtpRefusal(send, mav, config.gcs.system_id)
        self.setpoints = SetpointService(vehicle, config.gcs.system_id)  # offboard setpoints, MANUAL_CONTROL, DO_ORBIT
        self.setpoints.register_commands(self.commands)
        self.router = router
        for service in (self, self.params, self.missions, self.commands, self.telemetry, self.setpoints, self.modes,
                        self.ftp):
            router.add(service)
        self._snap_key: tuple | None = None
        self._snap: VehicleSnapshot | None = None

    # -- service interface (the link's own upkeep) -----------------------------------------------------
    def handle(self, msg, peer: Peer, now_s: float) -> None:
        pass

    def poll(self, now_s: float) -> None:
        self.link.expire(now_s)
        self.link.report_suppressed(now_s)
        self.link.save_timestamp(now_s)

    def next_deadline_s(self) -> float:
        return min(self.telemetry.next_deadline_s(), self.params.next_deadline_s())

    def gcs_alive(self, now_s: float | None = None) -> bool:
        now = self._clock() if now_s is None else now_s
        return self.link.gcs_alive(now, self.store.config.failsafe.gcs_loss_timeout_s)

    # -- vehicle side ------------------------------------------------------------------------------------
    def snapshot(self) -> VehicleSnapshot | None:
        """The vehicle's snapshot, built at most once per tick."""
        v = self.vehicle()
        if v is None:
            return None
        key = (id(v), v.ticks)
        if key != self._snap_key:
            self._snap_key, self._snap = key, v.snapshot()
        return self._snap

    def after_tick(self, events=(), reached=()) -> None:
        """Forward the tick's events (STATUSTEXT, MISSION_ITEM_REACHED) and mission progress (MISSION_CURRENT)."""
        if events or reached:
            self.telemetry.publish_events(events, reached)
        self.missions.announce_progress()

    def _mission_mode(self) -> int:
        v = self.vehicle()
        return int(v is not None and v.commander.mode is FlightMode.MISSION)

    def _on_set_current(self, seq: int) -> bool:
        v = self.vehicle()
        if v is None:
            return self.missions.executor.set_current(seq)
        return v.commander.set_mission_current(seq) == M.MAV_RESULT_ACCEPTED

    def _armed(self) -> bool:
        v = self.vehicle()
        return v is not None and v.commander.armed

    def _on_param_change(self, new_config: AutopilotConfig, spec: ParamSpec) -> None:
        if not spec.live:
            return  # applied at the next start (from the parameter file)
        v = self.vehicle()
        if v is not None:
            v.reconfigure(new_config)
        if new_config.gcs.rates != self.store.config.gcs.rates:
            self.telemetry.set_rates(new_config.gcs.rates)

    def _sys_status(self) -> dict:
        st = dict(self._status()) if self._status is not None else {}
        st.setdefault("errors_comm", sum(self.link.decoder.drops.values()) + self.link.counters["v1_bad"]
                      + sum(self.link.refused.values()))
        return st

    def close(self) -> None:
        self.store.close()  # every accepted value on disk, the writer thread stopped
        self.link.close()


__all__ = ["GcsLink", "PeerState", "UNSIGNED_ALLOWED", "is_loopback", "redact_setup_signing", "parse_output", "GroundStationLink", "register_vehicle_commands"]
