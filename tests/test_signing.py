"""MAVLink 2 signing, the GCS peer table and the datalink failsafe's ground stations (docs/security.md).

First the codec and the GCS link on their own (a real GcsLink socket, pymavlink clients on loopback): signatures
both ways with pymavlink, key files, SETUP_SIGNING, the peer table, which HEARTBEATs keep the link alive. Then one
vehicle for the rest of the module (sitl-plant in paced lockstep + the autopilot, started with a key file):
unsigned, badly signed and replayed commands refused, signed ones accepted, one-shot ``sitl`` commands that come
and go versus a ground station that goes silent, MAVProxy's ``signing`` module.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")  # pymavlink signs MAVLink 2 only
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from autopilot.config import GcsParams  # noqa: E402
from autopilot.mavlink.gcs import GcsLink  # noqa: E402
from gcs_tools.launch import TwoProcessFlight  # noqa: E402
from sitl_common.config import ConfigError  # noqa: E402
from sitl_common.mavlink_signing import Signing, key_from_text, read_key_file, timestamp_from_unix  # noqa: E402
from sitl_common.mavlink_wire import DatagramDecoder, FrameEncoder, TlogWriter  # noqa: E402
from mavproxy_client import MavProxy  # noqa: E402

PASSPHRASE = "correct-horse-battery-staple"  # one word: MAVProxy splits its command line
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()  # what MAVProxy's `signing setup PASSPHRASE` derives
OTHER_KEY = hashlib.sha256(b"not the key").digest()
REPO = Path(__file__).resolve().parent.parent
ARM, DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0
HOLD, RETURN = 0x03040000, 0x05040000


def client_mav(key: bytes | None, system_id: int = 255, component_id: int = 190) -> mavlink.MAVLink:
    """A pymavlink encoder/parser, signing with ``key`` (None: unsigned)."""
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = timestamp_from_unix(time.time())
        mav.signing.link_id = 3
    return mav


def pack(mav: mavlink.MAVLink, msg) -> bytes:
    return msg.pack(mav)


class Client:
    """A UDP socket speaking to a GcsLink (our encoder's frames, pymavlink's)."""

    def __init__(self, key: bytes | None = None, system_id: int = 255):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.mav = client_mav(key, system_id)

    def send(self, to, msg_or_bytes) -> bytes:
        data = msg_or_bytes if isinstance(msg_or_bytes, bytes) else pack(self.mav, msg_or_bytes)
        self.sock.sendto(data, to)
        return data

    def heartbeat(self, to, kind: int = mavlink.MAV_TYPE_GCS) -> bytes:
        return self.send(to, self.mav.heartbeat_encode(kind, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4))

    def close(self) -> None:
        self.sock.close()


def drain(link: GcsLink, seconds: float = 0.2) -> list:
    """Everything the link routes within ``seconds`` (its receive loop, as the autopilot runs it)."""
    out, deadline = [], time.monotonic() + seconds
    while time.monotonic() < deadline:
        out += [msg for msg, _ in link.receive(256)]
        time.sleep(0.01)
    return out


def gcs_link(tmp_path=None, key_file: str = "", max_peers: int = 8, outputs=()) -> GcsLink:
    params = dataclasses.replace(GcsParams(), listen_port=0, outputs=tuple(outputs), signing_key_file=key_file,
                                 max_peers=max_peers, rx_budget=256)
    return GcsLink(params, log=lambda _text: None, tlog=TlogWriter(tmp_path / "gcs.tlog") if tmp_path else None)


# ============================================================================================ codec and link
def test_our_signatures_verify_in_pymavlink_and_pymavlinks_in_ours():
    enc = FrameEncoder(1, 1, Signing(KEY))
    rx = client_mav(KEY)
    frames = [enc.pack(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)) for _ in range(3)]
    got = [m for f in frames for m in rx.parse_buffer(f) or []]
    assert len(got) == 3 and all(m._signed for m in got)  # pymavlink checked each signature and timestamp
    with pytest.raises(mavlink.MAVError, match="Invalid signature"):  # a replay: pymavlink refuses it too
        rx.parse_buffer(frames[0])
    mav = client_mav(KEY)
    theirs = pack(mav, mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))
    ours, now = Signing(KEY), time.time()
    ((_, frame),) = DatagramDecoder().split(theirs)
    assert ours.check(frame, now) is None
    assert ours.check(frame, now) == "replayed"
    zeroed = frame[:-6] + bytes(6)  # the signed flag and a zeroed signature (issue 11 §4)
    assert Signing(KEY).check(zeroed, now) == "bad_signature"
    assert Signing(OTHER_KEY).check(frame, now) == "bad_signature"
    assert Signing(KEY).check(frame, now + 61.0) == "stale"  # a new stream over a minute behind
    unsigned = pack(client_mav(None), client_mav(None).heartbeat_encode(6, 8, 0, 0, 4))
    assert Signing(KEY).check(DatagramDecoder().split(unsigned)[0][1], now) == "unsigned"


def test_key_files_hold_a_passphrase_or_the_key_itself(tmp_path):
    path = tmp_path / "key"
    path.write_text(PASSPHRASE + "\n")
    assert read_key_file(path) == KEY  # MAVProxy's and QGroundControl's passphrase → key
    path.write_text(OTHER_KEY.hex())
    assert read_key_file(path) == OTHER_KEY
    assert key_from_text("ab" * 31 + "zz") == hashlib.sha256(("ab" * 31 + "zz").encode()).digest()
    path.write_text("  \n")
    with pytest.raises(ValueError, match=f"signing key file {path}: empty"):
        read_key_file(path)
    with pytest.raises(ValueError, match="cannot read it"):
        read_key_file(tmp_path / "missing")
    with pytest.raises(ValueError, match="signing key file"):
        gcs_link(key_file=str(tmp_path / "missing"))  # a configured key that is not there: no start unsigned


def test_the_link_listens_on_loopback_unless_configured_and_says_when_an_output_cannot_be_reached():
    assert GcsParams().listen_host == "127.0.0.1"
    with pytest.raises(ValueError, match=r"gcs.outputs\[1\]: 10.1.2.3 is not reachable from gcs.listen_host"):
        gcs_link(outputs=("127.0.0.1:14550", "10.1.2.3:14550"))


def test_a_key_refuses_unsigned_bad_and_replayed_frames_but_radio_status():
    link = gcs_link()
    link.signing.set_key(KEY)
    good, stranger = Client(KEY), Client(None)
    to = link.address
    try:
        arm = good.send(to, good.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))
        stranger.send(to, stranger.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))
        stranger.send(to, arm)  # a replay, from another port
        stranger.send(to, arm[:-6] + bytes(6))  # zeroed signature
        stranger.send(to, stranger.mav.radio_status_encode(200, 190, 100, 80, 70, 0, 0))
        v1 = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
        stranger.send(to, v1.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(v1, force_mavlink1=True))
        routed = drain(link)
        assert [m.get_type() for m in routed] == ["COMMAND_LONG", "RADIO_STATUS"]
        assert routed[0].get_srcSystem() == 255
        assert link.refused == {"unsigned": 1, "bad_signature": 1, "replayed": 1, "stale": 0, "mavlink1": 1}
        assert list(link.peers) == [good.sock.getsockname(), stranger.sock.getsockname()]
        assert link.peers[good.sock.getsockname()].authenticated and link.peers[good.sock.getsockname()].link_id == 3
        assert not link.peers[stranger.sock.getsockname()].authenticated
    finally:
        good.close(), stranger.close(), link.close()


def test_setup_signing_from_loopback_installs_a_key_kept_out_of_the_tlog(tmp_path):
    link = gcs_link(tmp_path)
    gcs, out = Client(None), Client(None)
    to = link.address
    try:
        gcs.send(to, gcs.mav.setup_signing_encode(1, 1, list(KEY), timestamp_from_unix(time.time())))
        drain(link, 0.1)
        assert link.signing.active and link.signing.key == KEY and link.counters["setup_signing"] == 1
        link.send(link.mav.heartbeat_encode(2, 12, 0, 0, 3), gcs.sock.getsockname())
        gcs.sock.settimeout(1.0)
        reply = client_mav(KEY).parse_buffer(gcs.sock.recvfrom(4096)[0])
        assert reply and reply[0]._signed  # the stream is signed from now on
        gcs.send(to, gcs.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))  # still unsigned: refused
        assert drain(link, 0.1) == [] and link.refused["unsigned"] == 1
        # an unsigned SETUP_SIGNING cannot replace the key any more; a signed zero key turns signing off
        gcs.send(to, gcs.mav.setup_signing_encode(1, 1, list(OTHER_KEY), 0))
        signed = client_mav(KEY)
        gcs.send(to, pack(signed, signed.setup_signing_encode(1, 1, [0] * 32, 0)))
        drain(link, 0.1)
        assert not link.signing.active and link.counters["setup_signing"] == 2
    finally:
        gcs.close(), out.close(), link.close(), link.tlog.close()
    tlog = (tmp_path / "gcs.tlog").read_bytes()
    assert KEY not in tlog and OTHER_KEY not in tlog and b"\xff" * 32 in tlog  # logged with the key blanked


def test_setup_signing_signed_with_the_key_rotates_the_key_file(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_text(PASSPHRASE)
    link = gcs_link(key_file=str(key_file))
    gcs = Client(KEY)
    try:
        gcs.send(link.address, gcs.mav.setup_signing_encode(1, 1, list(OTHER_KEY), 0))
        drain(link, 0.1)
    finally:
        gcs.close(), link.close()
    assert link.signing.key == OTHER_KEY
    assert key_file.read_text().strip() == OTHER_KEY.hex() and read_key_file(key_file) == OTHER_KEY
    assert key_file.stat().st_mode & 0o077 == 0  # readable by its owner only


def test_a_frame_signed_before_a_restart_cannot_be_replayed_after_it(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_text(PASSPHRASE)
    link, gcs = gcs_link(key_file=str(key_file)), Client(KEY)
    try:
        arm = gcs.send(link.address, gcs.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert [m.get_type() for m in drain(link, 0.1)] == ["COMMAND_LONG"]
    finally:
        link.close()  # saves its timestamp beside the key
    saved = int((tmp_path / "signing.key.timestamp").read_text())
    assert saved >= link.signing.streams[(3, 255, 190)]
    link = gcs_link(key_file=str(key_file))  # the next run
    try:
        gcs.send(link.address, arm)  # within the minute a new stream may lag: refused all the same
        fresh = Client(KEY)
        fresh.send(link.address, fresh.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0))
        routed = drain(link, 0.1)
        assert [m.get_srcSystem() for m in routed] == [255] and link.refused["stale"] == 1
        assert link.signing.timestamp >= saved
    finally:
        gcs.close(), fresh.close(), link.close()


def test_24_source_ports_do_not_evict_a_ground_station_or_a_signed_peer():
    # no key: a flood of new ports (GCS HEARTBEATs and all) churns among its own entries; the ground station that
    # was there first stays, talking at 1 Hz while the flood talks all the time
    link = gcs_link(max_peers=8)
    gcs, strangers = Client(None), [Client(None, 100 + i) for i in range(24)]
    try:
        gcs.heartbeat(link.address)
        drain(link, 0.05)
        for _ in range(2):
            for s in strangers:
                s.heartbeat(link.address)
                s.send(link.address, s.mav.param_request_list_encode(1, 1))
            drain(link, 0.1)
        assert gcs.sock.getsockname() in link.peers and len(link.peers) == 8
        assert link.counters["peers_evicted"] >= 24 - 7
    finally:
        link.close()
    # a key: signed peers are never evicted; a newcomer beyond the table is answered but not kept
    link = gcs_link(max_peers=8)
    link.signing.set_key(KEY)
    signed = [Client(KEY, 10 + i) for i in range(9)]
    try:
        for c in signed:
            c.heartbeat(link.address)
        drain(link, 0.2)
        for s in strangers:
            s.heartbeat(link.address)
        drain(link, 0.2)
        assert list(link.peers) == [c.sock.getsockname() for c in signed[:8]]
        assert link.counters["peers_untracked"] == 1 and link.refused["unsigned"] == 24
    finally:
        link.close()
        for c in [gcs, *strangers, *signed]:
            c.close()


def test_only_gcs_heartbeats_keep_the_datalink_and_only_signed_ones_once_a_key_is_set():
    link = gcs_link()
    tool, stranger, gcs = Client(None), Client(None, 66), Client(KEY)
    try:
        tool.heartbeat(link.address, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)  # what `sitl takeoff` sends
        drain(link, 0.1)
        assert not link.gcs_alive(link._clock(), 10.0)
        stranger.heartbeat(link.address)
        drain(link, 0.1)
        assert link.gcs_alive(link._clock(), 10.0)  # no key: any GCS heartbeat (PX4's rule)
        link.signing.set_key(KEY)
        link.last_gcs_heartbeat_s = None
        stranger.heartbeat(link.address)
        drain(link, 0.1)
        assert not link.gcs_alive(link._clock(), 10.0)  # unsigned: refused, no ground station
        gcs.heartbeat(link.address)
        drain(link, 0.1)
        assert link.gcs_alive(link._clock(), 10.0)
    finally:
        tool.close(), stranger.close(), gcs.close(), link.close()


def test_sitl_tools_and_sitl_up_take_the_key_file_from_the_flag_or_the_environment(tmp_path, monkeypatch, capsys):
    from gcs_tools import cli, up

    key_file = tmp_path / "k"
    key_file.write_text(PASSPHRASE)
    monkeypatch.chdir(tmp_path)
    argv = ["up", "--signing-key", "k"]
    args = cli.build_parser(argv).parse_args(argv)
    plant, autopilot = up.resolve(args)
    out = up.autopilot_args(args, autopilot, 0, 4560, tmp_path)
    assert out[out.index("--signing-key") + 1] == str(key_file)  # absolute: the autopilot runs elsewhere
    argv = ["up", "--signing-key", "missing"]
    with pytest.raises(ConfigError, match="gcs.signing_key_file: signing key file missing: cannot read it"):
        up.resolve(cli.build_parser(argv).parse_args(argv))  # before anything starts
    monkeypatch.setenv("SITL_SIGNING_KEY", str(tmp_path / "missing"))
    assert cli.main(["arm", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sitl: error: --signing-key: signing key file") and "missing" in err[0]


# ============================================================================================ one vehicle
STREAM_PORT, MONITOR_PORT = 25310, 25311
GCS_LOSS_S = 3.0


class Monitor:
    """The vehicle's stream on an output port (no HEARTBEATs of its own, unsigned: it only listens)."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, dialect="common")
        self.last: dict = {}
        self.texts: list[str] = []
        self.signed_heartbeats = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.1)
            if msg is None or msg.get_srcSystem() != 1:
                continue
            self.last[msg.get_type()] = msg
            if msg.get_type() == "STATUSTEXT":
                self.texts.append(msg.text)
            elif msg.get_type() == "HEARTBEAT":
                self.signed_heartbeats += bool(msg.get_msgbuf()[2] & 1)

    @property
    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & 128)

    @property
    def mode(self) -> int:
        hb = self.last.get("HEARTBEAT")
        return -1 if hb is None else hb.custom_mode

    def wait(self, cond, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


class Gcs:
    """A ground station on the vehicle's stream port (pymavlink answers where the stream comes from)."""

    def __init__(self, port: int, key: bytes | None):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190,
                                               dialect="common")
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)
        assert self.conn.wait_heartbeat(timeout=10) is not None

    def command(self, command: int, *params: float, timeout_s: float = 1.5):
        """Send COMMAND_LONG; its COMMAND_ACK result, None when the vehicle did not answer."""
        p = (list(params) + [0.0] * 7)[:7]
        self.send(self.conn.mav.command_long_encode(1, 1, command, 0, *p))
        ack = self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout_s,
                                   condition=f"COMMAND_ACK.command=={command}")
        return None if ack is None else ack.result

    def send(self, msg) -> bytes:
        """Send ``msg`` (signed if the connection signs); → its bytes on the wire."""
        data = msg.pack(self.conn.mav)
        self.conn.write(data)
        return data

    def heartbeat(self, kind: int = mavlink.MAV_TYPE_GCS) -> None:
        self.conn.mav.heartbeat_send(kind, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory):
    out = tmp_path_factory.mktemp("signing")
    key_file = out / "signing.key"
    key_file.write_text(PASSPHRASE + "\n")
    flight = TwoProcessFlight(
        out, scenario="none", duration_s=3600.0, paced=True, speed_factor=1.0, gcs=True,
        plant_overrides={"wind": {"intensity": "none"}},
        autopilot_overrides={"gcs": {"listen_port": 0, "signing_key_file": str(key_file),
                                     "outputs": [f"127.0.0.1:{STREAM_PORT}", f"127.0.0.1:{MONITOR_PORT}"]},
                             "failsafe": {"gcs_loss_timeout_s": GCS_LOSS_S},
                             "commander": {"rtl_return_alt_m": 4.0}})
    monitor = Monitor(MONITOR_PORT)
    flight.start()
    try:
        assert monitor.wait(lambda: "GLOBAL_POSITION_INT" in monitor.last, 20.0)
        text = flight.artifacts.autopilot_log.read_text()
        gcs_port = int(re.search(r"GCS link: listening on [\d.]+:(\d+)", text).group(1))
        yield {"flight": flight, "monitor": monitor, "out": out, "key_file": key_file, "gcs_port": gcs_port}
    finally:
        monitor.close()
        flight.stop_autopilot()
        flight.kill()


def on_the_ground(mon: Monitor, timeout_s: float = 60.0) -> None:
    ess = lambda: mon.last.get("EXTENDED_SYS_STATE")  # noqa: E731
    assert mon.wait(lambda: not mon.armed and ess() is not None and ess().landed_state == 1, timeout_s), \
        mon.texts[-5:]


def test_the_vehicle_signs_its_stream(vehicle):
    mon = vehicle["monitor"]
    assert mon.wait(lambda: mon.signed_heartbeats >= 2, 5.0)
    gcs = Gcs(STREAM_PORT, KEY)
    try:
        msg = gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0)
        assert msg is not None and msg._signed  # pymavlink checked the signature with the key
    finally:
        gcs.close()


def test_unsigned_and_badly_signed_arm_are_refused_signed_accepted_replay_refused(vehicle):
    mon = vehicle["monitor"]
    on_the_ground(mon)
    stranger = Gcs(STREAM_PORT, None)
    try:
        assert stranger.command(ARM, 1.0) is None  # refused: never acted on, not even answered
        bad = stranger.conn.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        stranger.conn.setup_signing(OTHER_KEY, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)
        stranger.send(bad)
        time.sleep(1.0)
        assert not mon.armed
    finally:
        stranger.close()
    log = vehicle["flight"].artifacts.autopilot_log.read_text()
    assert "refused unsigned COMMAND_LONG" in log and "refused badly signed COMMAND_LONG" in log
    assert "MAVLink 2 signing on" in log  # the GCS link's start-up line says so
    gcs = Gcs(STREAM_PORT, KEY)
    try:
        arm = gcs.conn.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
        wire = gcs.send(arm)
        ack = gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=3.0)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert mon.wait(lambda: mon.armed, 3.0)
        assert gcs.command(ARM, 0.0) == mavlink.MAV_RESULT_ACCEPTED
        assert mon.wait(lambda: not mon.armed, 3.0)
        gcs.conn.write(wire)  # the signed arm again, byte for byte
        assert gcs.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5) is None
        time.sleep(0.5)
        assert not mon.armed
    finally:
        gcs.close()
    assert "refused replayed (old timestamp) COMMAND_LONG" in vehicle["flight"].artifacts.autopilot_log.read_text()


def sitl(vehicle, *argv: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess:
    """A one-shot `sitl` command against the vehicle's GCS port, its key from SITL_SIGNING_KEY."""
    env = dict(os.environ, PYTHONPATH=str(REPO), SITL_SIGNING_KEY=str(vehicle["key_file"]))
    return subprocess.run([sys.executable, "-m", "gcs_tools.cli", *argv, "--connect",
                           f"udpout:127.0.0.1:{vehicle['gcs_port']}"], env=env, capture_output=True, text=True,
                          timeout=timeout_s)


class Beat:
    """``send()`` every ``period_s`` on a thread until closed (a ground station's HEARTBEAT)."""

    def __init__(self, send, period_s: float = 0.5):
        self._send, self._period_s = send, period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._send()
            if self._stop.wait(self._period_s):
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


def stranger_heartbeats(vehicle) -> tuple[Client, Beat]:
    """Unsigned GCS HEARTBEATs at 2 Hz to the vehicle's port from a stranger (refused: no ground station)."""
    client = Client(None, 77)
    return client, Beat(lambda: client.heartbeat(("127.0.0.1", vehicle["gcs_port"])))


def test_a_sitl_command_without_the_key_or_with_another_says_so(vehicle, tmp_path):
    wrong = tmp_path / "wrong.key"
    wrong.write_text("not-the-key")
    env = {k: v for k, v in os.environ.items() if k != "SITL_SIGNING_KEY"}
    env["PYTHONPATH"] = str(REPO)
    listen, speak = f"udpin:127.0.0.1:{STREAM_PORT}", f"udpout:127.0.0.1:{vehicle['gcs_port']}"
    for connect, key, why in ((listen, None, "the vehicle signs its MAVLink"), (listen, wrong, "do not match"),
                              (speak, None, "ignores a tool without it: --signing-key")):  # refused: never answered
        argv = [sys.executable, "-m", "gcs_tools.cli", "arm", "--connect", connect, "--timeout", "3"]
        done = subprocess.run(argv + (["--signing-key", str(key)] if key else []), env=env, capture_output=True,
                              text=True, timeout=30)
        assert done.returncode == 1 and why in done.stderr, done.stdout + done.stderr
    assert not vehicle["monitor"].armed


def test_one_shot_sitl_commands_are_no_ground_station_to_lose_but_a_silent_one_is(vehicle):
    """One flight: `sitl takeoff` and `sitl mode Hold` come and go and the vehicle holds past the link-loss timeout
    (a stranger's unsigned GCS HEARTBEATs all along are refused); then a signed ground station comes, goes
    silent, and the failsafe returns the vehicle (the stranger does not keep the link alive)."""
    mon = vehicle["monitor"]
    on_the_ground(mon)
    stranger, beat = stranger_heartbeats(vehicle)
    gcs = gcs_beat = None
    try:
        done = sitl(vehicle, "takeoff", "3", "--wait", "--max-time", "60")
        assert done.returncode == 0, done.stdout + done.stderr
        done = sitl(vehicle, "mode", "Hold")
        assert done.returncode == 0, done.stdout + done.stderr
        t_hold = time.monotonic()
        n_texts = len(mon.texts)
        while time.monotonic() - t_hold < GCS_LOSS_S + 3.0:  # past the link-loss timeout
            assert mon.mode == HOLD and mon.armed, mon.texts[n_texts:]
            time.sleep(0.2)
        assert not any("GCS link" in t for t in mon.texts), mon.texts
        gcs = Gcs(STREAM_PORT, KEY)
        gcs_beat = Beat(gcs.heartbeat, 1.0)  # a ground station: one signed HEARTBEAT a second ...
        time.sleep(2.0)
        gcs_beat.close()  # ... then silence
        t_silent = time.monotonic()
        assert mon.wait(lambda: mon.mode == RETURN, GCS_LOSS_S + 10.0), mon.texts[-5:]
        assert time.monotonic() - t_silent > GCS_LOSS_S - 1.5  # not before the timeout
        assert "Failsafe: GCS link lost, returning" in mon.texts
        on_the_ground(mon)
    finally:
        if gcs_beat is not None:
            gcs_beat.close()
        if gcs is not None:
            gcs.close()
        beat.close(), stranger.close()


# ============================================================================================ MAVProxy
NEW_PASSPHRASE = "a-new-passphrase"


def test_mavproxy_signing_module_arms_and_sets_up_a_new_key(vehicle):
    mon = vehicle["monitor"]
    on_the_ground(mon)
    proxy = MavProxy(STREAM_PORT, vehicle["out"], "--mav20", "--default-modules=signing,arm", "--target-system=1",
                     "--target-component=1")
    try:
        assert mon.wait(lambda: "Detected vehicle" in proxy.output() or "online system" in proxy.output(), 20.0), \
            proxy.output()
        proxy.send("arm throttle")  # unsigned: refused
        time.sleep(1.5)
        assert not mon.armed, proxy.output()
        proxy.send(f"signing key {PASSPHRASE}")  # the vehicle's key: signed from now on
        proxy.send("arm throttle")
        assert mon.wait(lambda: mon.armed, 5.0), proxy.output()
        proxy.send("disarm")
        assert mon.wait(lambda: not mon.armed, 5.0), proxy.output()
        proxy.send(f"signing setup {NEW_PASSPHRASE}")  # SETUP_SIGNING, signed with the current key
        new_key = hashlib.sha256(NEW_PASSPHRASE.encode()).digest()
        assert mon.wait(lambda: vehicle["key_file"].read_text().strip() == new_key.hex(), 5.0), proxy.output()
        time.sleep(0.6)  # the same arm within 0.5 s of the last would be taken as its duplicate (commands.py)
        proxy.send("arm throttle")
        assert mon.wait(lambda: mon.armed, 5.0), proxy.output()
        proxy.send("disarm")
        assert mon.wait(lambda: not mon.armed, 5.0), proxy.output()
    finally:
        proxy.close()
    old, new = Gcs(STREAM_PORT, KEY), None
    try:
        assert old.command(ARM, 1.0) is None  # the old key is refused now
        old.close()
        new = Gcs(STREAM_PORT, new_key)
        assert new.command(ARM, 1.0) == mavlink.MAV_RESULT_ACCEPTED
        assert new.command(ARM, 0.0) == mavlink.MAV_RESULT_ACCEPTED
    finally:
        old.close()
        if new is not None:
            new.close()
    assert "signing on: a new key from 127.0.0.1" in vehicle["flight"].artifacts.autopilot_log.read_text()
