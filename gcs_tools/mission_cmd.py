"""`sitl mission upload FILE | download [FILE] | clear | run FILE` — the mission protocol from the ground.

``--connect`` takes a pymavlink connection string. The default ``udpin:0.0.0.0:14550`` listens where
QGroundControl listens: the autopilot sends its telemetry there. ``udpout:HOST:PORT`` speaks first to an
autopilot's listening port instead (this tool then sends HEARTBEATs until the vehicle answers). Files: QGC
``.plan`` or ``QGC WPL 110`` (line 0 of a .waypoints file is the home position, not uploaded). No vehicle
heard within ``--timeout`` seconds → a one-line error and exit status 1; a bad file → exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Iterable, Sequence

from autopilot.mavlink.missions import item_from_message, item_message
from autopilot.vehicle.mission import MavCmd, MissionItem, MissionResult, MissionState, validate_mission
from gcs_tools.planfiles import Plan, PlanError, read_plan_file, write_plan_file
from gcs_tools.signing import add_signing_argument, setup_signing, signing_key

DEFAULT_CONNECT = "udpin:0.0.0.0:14550"
GCS_SYSTEM_ID, GCS_COMPONENT_ID = 255, 190  # as QGroundControl
DEFAULT_TIMEOUT_S = 1.5  # mission protocol default timeout (mavlink.io)
ITEM_TIMEOUT_S = 0.25  # ... for mission items
RETRIES = 5


class VehicleError(RuntimeError):
    """No vehicle, or the vehicle refused or stopped answering; the message is one line."""


class Link:
    """A pymavlink connection to one vehicle that keeps sending our HEARTBEAT at 1 Hz while it waits, signed
    with ``signing_key`` when one is given (:mod:`gcs_tools.signing`).

    The HEARTBEAT's type is MAV_TYPE_ONBOARD_CONTROLLER, not GCS: a ``sitl`` command comes and goes, and the
    vehicle's datalink failsafe watches only ground stations (type GCS), as PX4's does (docs/security.md)."""

    def __init__(self, connect: str, wait_s: float, system_id: int | None = None, signing_key: bytes | None = None):
        os.environ.setdefault("MAVLINK20", "1")  # the autopilot speaks MAVLink 2 only
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.connect = connect
        try:
            self.conn = mavutil.mavlink_connection(connect, source_system=GCS_SYSTEM_ID,
                                                   source_component=GCS_COMPONENT_ID, dialect="common")
        except (OSError, ValueError) as exc:
            raise VehicleError(f"cannot open {connect}: {exc}") from None
        setup_signing(self.conn, signing_key)
        self.mav = self.conn.mav
        self._next_heartbeat = 0.0
        self._address = None  # the target's address, when several vehicles send to one listening port
        self.target = self._wait_vehicle(wait_s, system_id, signing_key is not None)

    def _heartbeat(self) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            ml = self.mavutil.mavlink
            self.mav.heartbeat_send(ml.MAV_TYPE_ONBOARD_CONTROLLER, ml.MAV_AUTOPILOT_INVALID, 0, 0,
                                    ml.MAV_STATE_ACTIVE)

    def _wait_vehicle(self, wait_s: float, system_id: int | None, signing: bool) -> tuple[int, int]:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            msg = self.recv("HEARTBEAT", min(0.5, deadline - time.monotonic()))
            if msg is not None and msg.get_srcComponent() == 1 and msg.type != self.mavutil.mavlink.MAV_TYPE_GCS \
                    and (system_id is None or msg.get_srcSystem() == system_id):
                signed = bool(msg.get_msgbuf()[2] & 1) if msg.get_msgbuf()[0] == 0xFD else False
                if signed and not signing:  # it would refuse every command we send
                    raise VehicleError("the vehicle signs its MAVLink (a signing key is set): give the key file "
                                       "with --signing-key FILE or SITL_SIGNING_KEY=FILE")
                if signed and not msg.get_signed():
                    raise VehicleError("the vehicle's signatures do not match the --signing-key / SITL_SIGNING_KEY "
                                       "key: a different key")
                self._pin()
                return msg.get_srcSystem(), 1
        hint = "" if signing else "; a vehicle with a signing key ignores a tool without it: --signing-key FILE"
        raise VehicleError(f"no vehicle heard on {self.connect} within {wait_s:g} s "
                           f"(is the autopilot running and sending there?{hint})")

    def _pin(self) -> None:
        """Remember where the target's last datagram came from. A listening (``udpin``) connection answers
        whoever sent last; with several vehicles on 14550 that is any of them, so :meth:`send` puts the
        target's address back first (one message a datagram, as the autopilot sends them)."""
        if getattr(self.conn, "udp_server", False) and getattr(self.conn, "last_address", None):
            self._address = self.conn.last_address

    def send(self, msg) -> None:
        if self._address is not None:
            self.conn.last_address = self._address
        self.conn.mav.send(msg)

    def recv(self, types: str | Sequence[str], timeout_s: float, where=None):
        """The next message of ``types`` from the vehicle (matching ``where``), or None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        target = getattr(self, "target", None)
        while True:
            self._heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=[types] if isinstance(types, str) else list(types), blocking=True,
                                       timeout=min(left, 0.5))
            if msg is None:
                continue
            if target is not None and msg.get_srcSystem() != target[0]:
                continue
            if target is not None:
                self._pin()
            if where is None or where(msg):
                return msg

    def close(self) -> None:
        self.conn.close()


class MissionClient:
    """The ground side of the mission protocol (upload / download / clear), with the spec's retries."""

    def __init__(self, link: Link, timeout_s: float = DEFAULT_TIMEOUT_S, item_timeout_s: float = ITEM_TIMEOUT_S,
                 retries: int = RETRIES):
        self.link = link
        self.timeout_s = timeout_s
        self.item_timeout_s = item_timeout_s
        self.retries = retries

    def _exchange(self, msg, types, timeout_s: float, where=None):
        """Send ``msg`` and wait for a reply; resend up to ``retries`` times."""
        for _ in range(self.retries + 1):
            self.link.send(msg)
            reply = self.link.recv(types, timeout_s, where)
            if reply is not None:
                return reply
        raise VehicleError(f"the vehicle stopped answering ({msg.get_type()} sent {self.retries + 1} times)")

    def upload(self, items: Sequence[MissionItem], progress=None) -> None:
        sysid, compid = self.link.target
        mav = self.link.mav
        msgs = [item_message(mav, it, sysid, compid) for it in items]
        mine = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
        reply = self._exchange(mav.mission_count_encode(sysid, compid, len(msgs), 0), mine, self.timeout_s)
        while True:
            if reply.get_type() == "MISSION_ACK":
                if reply.type != MissionResult.ACCEPTED:
                    raise VehicleError(f"upload refused: {_result_name(reply.type)}")
                return
            if not 0 <= reply.seq < len(msgs):
                raise VehicleError(f"the vehicle asked for item {reply.seq} of {len(msgs)}")
            item = items[reply.seq]
            out = msgs[reply.seq] if reply.get_type() == "MISSION_REQUEST_INT" else \
                item_message(mav, item, sysid, compid, int_form=False)
            if progress is not None:
                progress(reply.seq + 1, len(msgs))
            # the vehicle re-requests on its own timeout; we only wait (default timeout) for the next step
            reply = self._exchange(out, mine, self.timeout_s)

    def download(self) -> list[MissionItem]:
        sysid, compid = self.link.target
        mav = self.link.mav
        count = self._exchange(mav.mission_request_list_encode(sysid, compid, 0), "MISSION_COUNT", self.timeout_s)
        items = []
        for seq in range(count.count):
            msg = self._exchange(mav.mission_request_int_encode(sysid, compid, seq, 0),
                                 ("MISSION_ITEM_INT", "MISSION_ACK"), self.item_timeout_s,
                                 where=lambda m, s=seq: m.get_type() == "MISSION_ACK" or m.seq == s)
            if msg.get_type() == "MISSION_ACK":
                raise VehicleError(f"download failed at item {seq}: {_result_name(msg.type)}")
            items.append(item_from_message(msg))
        self.link.send(mav.mission_ack_encode(sysid, compid, MissionResult.ACCEPTED, 0))
        return items

    def clear(self) -> None:
        sysid, compid = self.link.target
        ack = self._exchange(self.link.mav.mission_clear_all_encode(sysid, compid, 0), "MISSION_ACK", self.timeout_s)
        if ack.type != MissionResult.ACCEPTED:
            raise VehicleError(f"clear refused: {_result_name(ack.type)}")


def _result_name(value: int) -> str:
    try:
        return f"MAV_MISSION_{MissionResult(value).name}"
    except ValueError:
        return f"MAV_MISSION_RESULT {value}"


def _check(items: Sequence[MissionItem], source: str) -> None:
    result, index = validate_mission(items, max_items=10_000)
    if result != MissionResult.ACCEPTED:
        it = items[index]
        raise PlanError(f"{source}: item {index} (command {it.command}, frame {it.frame}) would be refused: "
                        f"MAV_MISSION_{result.name} (use --no-check to send it anyway)")


def _print_items(items: Iterable[MissionItem]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table("seq", "command", "frame", "p1", "p2", "p3", "p4", "lat / x", "lon / y", "alt / z")
    for it in items:
        try:
            name = MavCmd(it.command).name
        except ValueError:
            name = str(it.command)
        table.add_row(str(it.seq), name, str(it.frame), *(f"{v:g}" for v in it.params[:4]),
                      f"{it.x_lat:.7f}", f"{it.y_lon:.7f}", f"{it.z_alt:g}")
    Console().print(table)


def _home(link: Link) -> tuple[float, float, float] | None:
    """HOME_POSITION, asked for with MAV_CMD_REQUEST_MESSAGE (None if the vehicle does not say)."""
    ml = link.mavutil.mavlink
    sysid, compid = link.target
    link.send(link.mav.command_long_encode(sysid, compid, ml.MAV_CMD_REQUEST_MESSAGE, 0,
                                           ml.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
    deadline = time.monotonic() + 1.0
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv(("HOME_POSITION", "COMMAND_ACK"), left)
        if msg is None or (msg.get_type() == "COMMAND_ACK" and msg.command == ml.MAV_CMD_REQUEST_MESSAGE
                           and msg.result != ml.MAV_RESULT_ACCEPTED):
            return None
        if msg.get_type() == "HOME_POSITION":
            return msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
    return None


def _command(link: Link, command: int, *params: float, frame: int | None = None) -> int:
    """COMMAND_LONG with retransmissions (confirmation counts up), or COMMAND_INT in ``frame`` (params 5/6 in
    degrees, NaN → INT32_MAX; resent as is); returns MAV_RESULT."""
    sysid, compid = link.target
    p = list(params) + [0.0] * (7 - len(params))
    xy = [0x7FFFFFFF if math.isnan(v) else int(round(v * 1e7)) for v in p[4:6]]
    for confirmation in range(RETRIES + 1):
        if frame is None:
            link.send(link.mav.command_long_encode(sysid, compid, command, confirmation, *p))
        else:
            link.send(link.mav.command_int_encode(sysid, compid, frame, command, 0, 0, *p[:4], *xy, p[6]))
        ack = link.recv("COMMAND_ACK", DEFAULT_TIMEOUT_S, where=lambda m: m.command == command)
        if ack is not None and ack.result != link.mavutil.mavlink.MAV_RESULT_IN_PROGRESS:
            return ack.result
    raise VehicleError(f"no COMMAND_ACK for command {command}")


# -- subcommands ------------------------------------------------------------------------------------

def cmd_upload(args, link: Link) -> int:
    plan = read_plan_file(args.file)
    if not args.no_check:
        _check(plan.items, args.file)
    MissionClient(link).upload(plan.items)
    print(f"uploaded {len(plan.items)} items from {args.file} to system {link.target[0]}")
    return 0


def cmd_download(args, link: Link) -> int:
    items = MissionClient(link).download()
    if args.file:
        write_plan_file(args.file, Plan(tuple(items), _home(link)))
        print(f"downloaded {len(items)} items to {args.file}")
    else:
        _print_items(items)
    return 0


def cmd_clear(args, link: Link) -> int:
    MissionClient(link).clear()
    print(f"mission cleared on system {link.target[0]}")
    return 0


def cmd_run(args, link: Link) -> int:
    """Upload, arm, start, follow MISSION_CURRENT / MISSION_ITEM_REACHED, land if needed, summarize."""
    from rich.progress import Progress

    ml = link.mavutil.mavlink
    plan = read_plan_file(args.file)
    if not args.no_check:
        _check(plan.items, args.file)
    MissionClient(link).upload(plan.items)
    for name, command, params in (("arm", ml.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)),
                                  ("mission start", ml.MAV_CMD_MISSION_START, (0.0, 0.0))):
        result = _command(link, command, *params)
        if result != ml.MAV_RESULT_ACCEPTED:
            raise VehicleError(f"{name} refused (MAV_RESULT {result})")
    # NAV_RETURN_TO_LAUNCH hands over to Return without a MISSION_ITEM_REACHED (as PX4, and MAVSDK expects):
    # the return leg is not an item to reach
    total = sum(1 for it in plan.items if it.command != MavCmd.NAV_RETURN_TO_LAUNCH)
    ends_landed = bool(plan.items) and plan.items[-1].command in (MavCmd.NAV_LAND, MavCmd.NAV_RETURN_TO_LAUNCH)
    start = time.monotonic()
    reached: set[int] = set()
    events: list[str] = []
    max_alt_m, landing_sent, was_armed, armed = 0.0, False, False, True
    types = ("MISSION_CURRENT", "MISSION_ITEM_REACHED", "HEARTBEAT", "STATUSTEXT", "GLOBAL_POSITION_INT")
    with Progress() as bar:
        task = bar.add_task("mission", total=total)
        while time.monotonic() - start < args.max_time:
            msg = link.recv(types, 1.0)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "MISSION_ITEM_REACHED":
                reached.add(msg.seq)
                bar.update(task, completed=len(reached))
            elif kind == "MISSION_CURRENT":
                bar.update(task, description=f"item {msg.seq + 1}/{msg.total}")
                complete = getattr(msg, "mission_state", 0) == MissionState.COMPLETE
                if complete and not ends_landed and not landing_sent:
                    landing_sent = _command(link, ml.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, math.nan,
                                            math.nan, math.nan) == ml.MAV_RESULT_ACCEPTED
            elif kind == "HEARTBEAT":
                armed = bool(msg.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED)
                was_armed |= armed
                if was_armed and not armed:
                    break  # landed and disarmed: done
            elif kind == "STATUSTEXT":
                events.append(msg.text)
                bar.console.print(f"[vehicle] {msg.text}")
            elif kind == "GLOBAL_POSITION_INT":
                max_alt_m = max(max_alt_m, msg.relative_alt * 1e-3)
    elapsed = time.monotonic() - start
    print(f"mission {args.file}: {len(reached)}/{total} items reached in {elapsed:.1f} s, "
          f"max altitude {max_alt_m:.1f} m above home, {len(events)} status messages, "
          f"{'landed and disarmed' if was_armed and not armed else 'still armed'}")
    return 0 if was_armed and not armed else 1


COMMANDS = {"upload": cmd_upload, "download": cmd_download, "clear": cmd_clear, "run": cmd_run}


def run(args) -> int:
    link = None
    try:
        if args.mission_command in ("upload", "run"):
            read_plan_file(args.file)  # a bad file fails before any waiting for a vehicle
        link = Link(args.connect, args.timeout, args.sysid, signing_key(args))
        return COMMANDS[args.mission_command](args, link)
    except PlanError as exc:
        print(f"sitl mission: error: {exc}", file=sys.stderr)
        return 2
    except VehicleError as exc:
        print(f"sitl mission: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if link is not None:
            link.close()


def link_arguments() -> argparse.ArgumentParser:
    """``--connect``, ``--timeout``, ``--vehicle``: how every command that flies one vehicle reaches it (a parent
    parser for ``sitl mission …`` and ``sitl arm | takeoff | …``)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", default=DEFAULT_CONNECT, metavar="URL",
                        help=f"pymavlink connection (default {DEFAULT_CONNECT}, where every vehicle sends to "
                             f"QGroundControl; or udpout:127.0.0.1:PORT to speak first)")
    common.add_argument("--timeout", type=float, default=10.0, metavar="S",
                        help="wait this long for the vehicle's HEARTBEAT (default 10)")
    common.add_argument("--vehicle", "--sysid", dest="sysid", type=int, default=None, metavar="SYSID",
                        help="the vehicle's MAVLink system id (sitl up --vehicles N: 1..N; default: the first "
                             "heard)")
    add_signing_argument(common)
    return common


def register(sub) -> None:
    p = sub.add_parser("mission", help="upload, download, clear or run a mission (.plan / QGC WPL 110)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    common = link_arguments()
    msub = p.add_subparsers(dest="mission_command", metavar="ACTION")
    msub.required = True
    up = msub.add_parser("upload", parents=[common], help="upload a .plan or .waypoints file",
                         description="Upload a mission (MISSION_COUNT, MISSION_REQUEST_INT / MISSION_ITEM_INT, "
                                     "MISSION_ACK); the file is checked first, and a refused mission leaves the "
                                     "vehicle's mission as it was.")
    up.add_argument("file", help=".plan (QGC JSON) or .waypoints (QGC WPL 110)")
    up.add_argument("--no-check", action="store_true", help="send items the vehicle would refuse")
    down = msub.add_parser("download", parents=[common], help="download the mission (print it, or save FILE)",
                           description="Download the vehicle's mission and print it, or save it as FILE.")
    down.add_argument("file", nargs="?", help=".plan (QGC JSON) or .waypoints (QGC WPL 110)")
    msub.add_parser("clear", parents=[common], help="clear the mission on the vehicle",
                    description="Clear the vehicle's mission (MISSION_CLEAR_ALL).")
    fly = msub.add_parser("run", parents=[common], help="upload, arm, start, follow, land, summarize",
                          description="Upload FILE, arm, start the mission, follow it with a progress bar until "
                                      "it has landed, and print a summary.")
    fly.add_argument("file", help=".plan (QGC JSON) or .waypoints (QGC WPL 110)")
    fly.add_argument("--no-check", action="store_true", help="send items the vehicle would refuse")
    fly.add_argument("--max-time", type=float, default=900.0, metavar="S", help="give up after S (default 900)")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import main_for

    return main_for(register, argv)


if __name__ == "__main__":
    sys.exit(main())
