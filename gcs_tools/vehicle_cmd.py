"""`sitl arm | disarm | takeoff [ALT] | land | rtl | mode NAME` — fly the vehicle from the command line (pymavlink).

Each sends one MAVLink command (COMMAND_LONG, retransmitted with a rising ``confirmation`` as the command
protocol asks) and prints the vehicle's answer; ``--wait`` then follows the vehicle until the action is done.
The description of each command is in :data:`DESCRIPTIONS`; :data:`COMMON` is what they share.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from autopilot.vehicle.commander import FORCE_MAGIC
from autopilot.vehicle.modes import ARDUCOPTER_MODES, SELECTABLE_MODES, decode_custom_mode, mode_from_name
from gcs_tools.mission_cmd import Link, VehicleError, _command, link_arguments
from gcs_tools.signing import signing_key

COMMON = """\
--connect as in `sitl mission`: by default udpin:0.0.0.0:14550 listens where the autopilot sends its
QGroundControl stream (or udpout:127.0.0.1:18570 to speak first); --vehicle SYSID picks one of several
(sitl up --vehicles N). Exit status: 0 accepted (and done, with --wait); 1 no vehicle heard, refused, not done
within --max-time, or the vehicle reported a crash (STATUSTEXT "Crash: ...") while waiting; 2 bad arguments."""

DESCRIPTIONS = {
    "arm": "Arm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1). The vehicle runs its pre-arm checks "
           "(sensors, GPS, battery, mode) and says why it refuses; --force skips them (param2 = 21196).",
    "disarm": "Disarm the vehicle (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 0). Refused in the air unless --force: "
              "then the motors stop where it is.",
    "takeoff": "Take off to ALT metres above home (MAV_CMD_NAV_TAKEOFF as COMMAND_INT in "
               "MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, z = ALT; default: the vehicle's MIS_TAKEOFF_ALT, a COMMAND_LONG "
               "with all params NaN as MAVSDK sends it to PX4), arming first when disarmed. --wait: until the "
               "climb is done and the vehicle holds.",
    "land": "Land where the vehicle is (MAV_CMD_NAV_LAND). --wait: until it has landed and disarmed.",
    "rtl": "Return to launch: climb to the return altitude, fly home, land (MAV_CMD_NAV_RETURN_TO_LAUNCH). "
           "--wait: until it has landed and disarmed.",
    "mode": "Set the flight mode (MAV_CMD_DO_SET_MODE with PX4's main/sub mode): Hold, Takeoff, Mission, "
            "Return (RTL), Land; PX4 names such as AUTO.LOITER and MAVSDK names such as ReturnToLaunch work "
            "too.",
}

NAN = math.nan
CUSTOM_MODE_ENABLED = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
SAFETY_ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED


def result_name(link: Link, result: int) -> str:
    entry = link.mavutil.mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


def _reasons(link: Link, seconds: float = 0.3) -> list[str]:
    """STATUSTEXTs the vehicle sends right after an answer (why it refused)."""
    out, deadline = [], time.monotonic() + seconds
    while (left := deadline - time.monotonic()) > 0:
        msg = link.recv("STATUSTEXT", left)
        if msg is not None:
            out.append(msg.text)
    return out


def send(link: Link, what: str, command: int, *params: float, frame: int | None = None) -> None:
    """Send ``command`` (COMMAND_INT in ``frame`` if given); VehicleError (with the vehicle's reason) unless it is
    ACCEPTED."""
    ml = link.mavutil.mavlink
    result = _command(link, command, *params, frame=frame)
    if result != ml.MAV_RESULT_ACCEPTED:
        reasons = _reasons(link)
        why = f": {'; '.join(reasons)}" if reasons else ""
        raise VehicleError(f"{what} refused ({result_name(link, result)}){why}")
    print(f"{what}: accepted")


def heartbeat(link: Link, timeout_s: float = 3.0):
    """The vehicle's next HEARTBEAT; VehicleError if it stopped sending them or has reported a crash."""
    msg = link.recv("HEARTBEAT", timeout_s, where=lambda m: m.get_srcComponent() == 1)
    link.check_crashes()
    if msg is None:
        raise VehicleError("the vehicle stopped sending HEARTBEAT")
    return msg


def is_armed(link: Link) -> bool:
    return bool(heartbeat(link).base_mode & SAFETY_ARMED)


def wait_disarmed(link: Link, max_time_s: float) -> None:
    deadline = time.monotonic() + max_time_s
    while time.monotonic() < deadline:
        if not is_armed(link):
            link.settle()  # disarmed in the air, it is still falling: its crash report comes at the ground
            link.check_crashes()
            print("landed and disarmed")
            return
    raise VehicleError(f"still armed after {max_time_s:g} s")


def wait_takeoff(link: Link, max_time_s: float) -> None:
    """Until the vehicle leaves the Takeoff mode (PX4 AUTO.TAKEOFF → Hold at the altitude)."""
    deadline = time.monotonic() + max_time_s
    seen_takeoff = False
    while time.monotonic() < deadline:
        hb = heartbeat(link)
        in_takeoff = decode_custom_mode(hb.custom_mode) == (4, 2)
        seen_takeoff |= in_takeoff
        if seen_takeoff and not in_takeoff:
            pos = link.recv("GLOBAL_POSITION_INT", 2.0)
            alt = f" at {pos.relative_alt * 1e-3:.1f} m above home" if pos is not None else ""
            print(f"takeoff complete{alt}")
            return
        if not hb.base_mode & SAFETY_ARMED:
            raise VehicleError("disarmed during the takeoff")
    raise VehicleError(f"takeoff not complete after {max_time_s:g} s")


# -- subcommands ---------------------------------------------------------------------------------------------
def cmd_arm(args, link: Link) -> int:
    ml = link.mavutil.mavlink
    send(link, "arm", ml.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, FORCE_MAGIC if args.force else 0.0)
    return 0


def cmd_disarm(args, link: Link) -> int:
    ml = link.mavutil.mavlink
    send(link, "disarm", ml.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE_MAGIC if args.force else 0.0)
    return 0


def cmd_takeoff(args, link: Link) -> int:
    ml = link.mavutil.mavlink
    if not is_armed(link):
        send(link, "arm", ml.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    if args.altitude is None:
        send(link, "takeoff", ml.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, NAN, NAN, NAN, NAN)
    else:  # above home whatever the vehicle reads a COMMAND_LONG's param7 as (PX4: AMSL)
        send(link, f"takeoff to {args.altitude:g} m", ml.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, NAN, NAN, NAN,
             args.altitude, frame=ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    if args.wait:
        wait_takeoff(link, args.max_time)
    return 0


def cmd_land(args, link: Link) -> int:
    send(link, "land", link.mavutil.mavlink.MAV_CMD_NAV_LAND, 0.0, 0.0, 0.0, NAN, NAN, NAN, NAN)
    if args.wait:
        wait_disarmed(link, args.max_time)
    return 0


def cmd_rtl(args, link: Link) -> int:
    send(link, "return to launch", link.mavutil.mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    if args.wait:
        wait_disarmed(link, args.max_time)
    return 0


def cmd_mode(args, link: Link) -> int:
    mode = mode_from_name(args.name)
    if mode.sub_mode == 0 and heartbeat(link).autopilot != link.mavutil.mavlink.MAV_AUTOPILOT_PX4:
        # the generic profile reads a DO_SET_MODE with sub mode 0 as ArduCopter's mode number (POSHOLD 16)
        number = next((n for n, m in ARDUCOPTER_MODES.items() if m is mode), None)
        if number is None:
            raise VehicleError(f"mode {mode.mavsdk_name}: not selectable by DO_SET_MODE in the generic profile")
        send(link, f"mode {mode.mavsdk_name} (ArduCopter {number})", link.mavutil.mavlink.MAV_CMD_DO_SET_MODE,
             float(CUSTOM_MODE_ENABLED), float(number), 0.0)
        return 0
    send(link, f"mode {mode.mavsdk_name} ({mode.px4_name})", link.mavutil.mavlink.MAV_CMD_DO_SET_MODE,
         float(CUSTOM_MODE_ENABLED), float(mode.main_mode), float(mode.sub_mode))
    return 0


COMMANDS = {"arm": cmd_arm, "disarm": cmd_disarm, "takeoff": cmd_takeoff, "land": cmd_land, "rtl": cmd_rtl,
            "mode": cmd_mode}
MODE_NAMES = ", ".join(m.mavsdk_name for m in SELECTABLE_MODES)


def run(args) -> int:
    name = args.command
    if name == "mode" and mode_from_name(args.name) is None:
        print(f"sitl mode: error: unknown mode {args.name!r}; choose one of {MODE_NAMES}", file=sys.stderr)
        return 2
    if name == "takeoff" and args.altitude is not None and not (math.isfinite(args.altitude)
                                                                and 0.0 < args.altitude <= 10_000.0):
        print(f"sitl takeoff: error: ALT must be in (0, 10000] m above home (got {args.altitude:g})",
              file=sys.stderr)
        return 2
    try:
        link = Link(args.connect, args.timeout, args.sysid, signing_key(args))
    except VehicleError as exc:
        print(f"sitl {name}: error: {exc}", file=sys.stderr)
        return 1
    try:
        return COMMANDS[name](args, link)
    except VehicleError as exc:
        print(f"sitl {name}: error: {exc}", file=sys.stderr)
        return 1
    finally:
        link.close()


def register(sub) -> None:
    common = link_arguments()
    waiting = argparse.ArgumentParser(add_help=False)
    waiting.add_argument("--wait", action="store_true", help="follow the vehicle until the action is done")
    waiting.add_argument("--max-time", type=float, default=300.0, metavar="S", help="give up waiting after S")
    def parser(name: str, parents: list, help_text: str):
        return sub.add_parser(name, parents=parents, help=help_text, description=DESCRIPTIONS[name], epilog=COMMON)

    p = parser("arm", [common], "arm the vehicle (pre-arm checks)")
    p.add_argument("--force", action="store_true", help="skip the pre-arm checks (param2 = 21196)")
    p = parser("disarm", [common], "disarm (on the ground; --force: in the air too)")
    p.add_argument("--force", action="store_true", help="disarm even in the air: the motors stop")
    p = parser("takeoff", [common, waiting], "arm if needed and take off to ALT m")
    p.add_argument("altitude", nargs="?", type=float, metavar="ALT",
                   help="metres above home (default: the vehicle's MIS_TAKEOFF_ALT)")
    parser("land", [common, waiting], "land here")
    parser("rtl", [common, waiting], "return to launch and land")
    p = parser("mode", [common], "set the flight mode")
    p.add_argument("name", metavar="NAME", help=f"one of {MODE_NAMES} (or PX4 names: AUTO.LOITER, AUTO.RTL, ...)")
    for name in COMMANDS:
        sub.choices[name].set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import main_for

    return main_for(register, argv)


if __name__ == "__main__":
    sys.exit(main())
