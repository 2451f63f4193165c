"""`sitl health autopilot | plant | router` — is the service doing its job? The compose health checks.

    sitl health SERVICE [options]      or, lighter (what the compose file runs):
    python -m gcs_tools.health SERVICE [options]

Exit status 0 with one line saying what was seen, or 1 with one line saying what is wrong (Docker keeps the
line in ``docker inspect``'s health log). Each check asks the service to do its work, not only to be there:

- ``autopilot``: the vehicle's ``sitl/<id>/snapshot`` (Zenoh) reports its HIL loop (``"loop"``: ticks answered,
  seconds since the last): healthy while ticks arrive from the plant and are answered, the last one at most
  ``--max-age`` s ago. An autopilot whose plant is gone (the sensor failsafe flying it blind) is not healthy.
- ``plant``: the UDP datagrams in and out of its network namespace (``/proc/net/snmp``) over ``--window`` s:
  healthy while both flow at no less than ``--min-rate-hz`` (default half the configured tick rate), i.e. an
  autopilot answers its ticks. In its own container the plant holds the only UDP sockets. A plant waiting for
  an autopilot, or paused after losing it (it resends the tick at 2 Hz), is not healthy.
- ``router``: two client sessions reach the Zenoh router at ``--connect`` and a query from one is routed to a
  queryable of the other.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import uuid

SNMP = "/proc/net/snmp"
# gcs_tools.monitor (zenoh, rich) is imported by the checks that use it: the plant check stays light.


def fail(what: str, why: str) -> int:
    print(f"sitl health {what}: unhealthy: {why}", file=sys.stderr)
    return 1


def ok(what: str, seen: str) -> int:
    print(f"sitl health {what}: healthy: {seen}")
    return 0


# ---------------------------------------------------------------------------------------------- autopilot
def loop_verdict(snapshot: dict, max_age_s: float) -> tuple[bool, str]:
    """(healthy, reason) from a vehicle's snapshot: its ``loop`` (autopilot.telemetry.zenoh_bridge)."""
    loop = snapshot.get("loop")
    if not isinstance(loop, dict):
        return False, "the snapshot has no loop state (an autopilot without it, or not an autopilot)"
    ticks, since = loop.get("ticks"), loop.get("since_tick_s")
    status = snapshot.get("status") or {}
    extra = f", failsafe {status['failsafe']}" if status.get("failsafe") else ""
    if not ticks or since is None:
        return False, f"no HIL tick answered yet (is the plant up?){extra}"
    if since > max_age_s:
        return False, f"last HIL tick {since:.1f} s ago (limit {max_age_s:g} s) after {ticks} ticks{extra}"
    mode = f", {status.get('mode')}" if status.get("mode") else ""
    return True, f"{ticks} HIL ticks answered, the last {since * 1e3:.0f} ms ago{mode}{extra}"


def check_autopilot(args: argparse.Namespace) -> int:
    from gcs_tools.monitor import open_client

    what = f"autopilot {args.vehicle}"
    session = open_client(args.connect, "sitl health")
    if session is None:
        return 1
    with session:
        snapshot = None
        for reply in session.get(f"sitl/{args.vehicle}/snapshot", timeout=args.timeout):
            if reply.ok is not None:
                try:
                    snapshot = json.loads(reply.ok.payload.to_bytes())
                except ValueError:
                    continue
                break
    if not isinstance(snapshot, dict):
        return fail(what, f"no snapshot from sitl/{args.vehicle} within {args.timeout:g} s")
    healthy, reason = loop_verdict(snapshot, args.max_age)
    return (ok if healthy else fail)(what, reason)


# ---------------------------------------------------------------------------------------------- plant
def udp_counters(path: str = SNMP) -> dict[str, int]:
    """The ``Udp:`` counters of this network namespace (InDatagrams, OutDatagrams, RcvbufErrors, ...)."""
    with open(path) as f:
        rows = [line.split() for line in f if line.startswith("Udp:")]
    names, values = rows[0][1:], rows[1][1:]
    return dict(zip(names, map(int, values)))


def default_min_rate_hz(environ=None) -> float:
    """Half the plant's tick rate as its configuration (environment included) gives it."""
    from sitl_plant.config import load_config

    config = load_config(environ=os.environ if environ is None else environ)
    factor = config.link.speed_factor if not config.link.lockstep else 1.0
    return 0.5 * config.sim.control_rate_hz * min(1.0, factor)


def traffic_verdict(before: dict[str, int], after: dict[str, int], window_s: float,
                    min_rate_hz: float) -> tuple[bool, str]:
    """(healthy, reason) from two readings of :func:`udp_counters` ``window_s`` apart."""
    rate_in = (after["InDatagrams"] - before["InDatagrams"]) / window_s
    rate_out = (after["OutDatagrams"] - before["OutDatagrams"]) / window_s
    seen = f"UDP {rate_in:.0f} datagrams/s in, {rate_out:.0f} out over {window_s:g} s"
    if min(rate_in, rate_out) < min_rate_hz:
        return False, f"{seen}, under {min_rate_hz:g}/s: no autopilot is answering its ticks"
    return True, f"{seen}: HIL ticks exchanged with an autopilot"


def check_plant(args: argparse.Namespace) -> int:
    min_rate_hz = default_min_rate_hz() if args.min_rate_hz is None else args.min_rate_hz
    try:
        before = udp_counters()
        time.sleep(args.window)
        after = udp_counters()
    except (OSError, IndexError, ValueError) as exc:
        return fail("plant", f"cannot read UDP counters from {SNMP}: {exc}")
    healthy, reason = traffic_verdict(before, after, args.window, min_rate_hz)
    return (ok if healthy else fail)("plant", reason)


# ---------------------------------------------------------------------------------------------- router
def check_router(args: argparse.Namespace) -> int:
    from gcs_tools.monitor import DEFAULT_ENDPOINT, open_client

    endpoints = args.connect or [DEFAULT_ENDPOINT]
    where = ", ".join(endpoints)
    server = open_client(endpoints, "sitl health")
    if server is None:
        return 1
    key = f"@health/{uuid.uuid4().hex}"
    with server:
        routers = [str(z) for z in server.info.routers_zid()]
        if not routers:
            return fail("router", f"the node at {where} is not a router")
        queryable = server.declare_queryable(key, lambda q: q.reply(key, b"ok"))
        client = open_client(endpoints, "sitl health")
        if client is None:
            return 1
        with client:
            deadline = time.monotonic() + args.timeout
            answered = False
            while not answered and time.monotonic() < deadline:  # the queryable's declaration travels first
                answered = any(r.ok is not None for r in client.get(key, timeout=min(1.0, args.timeout)))
        queryable.undeclare()
    if not answered:
        return fail("router", f"router {routers[0]} at {where} did not route a query within {args.timeout:g} s")
    return ok("router", f"router {routers[0]} at {where} routes queries")


def positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {text})")
    return value


def add_services(parser: argparse.ArgumentParser) -> None:
    """The SERVICE subcommands under ``parser`` (``sitl health`` or ``python -m gcs_tools.health``)."""
    sub = parser.add_subparsers(dest="service", metavar="SERVICE")
    sub.required = True
    a = sub.add_parser("autopilot", description="Healthy when the autopilot's HIL loop is answered: its Zenoh snapshot's last tick is recent.", help="the vehicle's HIL loop is answered (its Zenoh snapshot)")
    a.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                   help="zenoh endpoint of the autopilot (default tcp/127.0.0.1:7447; repeatable)")
    a.add_argument("--vehicle", metavar="ID", default="1", help="vehicle id (default 1)")
    a.add_argument("--max-age", type=positive, default=1.0, metavar="S",
                   help="the last HIL tick at most S seconds ago (default 1)")
    a.add_argument("--timeout", type=positive, default=3.0, metavar="S",
                   help="snapshot query timeout (default 3)")
    a.set_defaults(func=check_autopilot)
    pl = sub.add_parser("plant", description="Healthy when HIL ticks flow both ways through this network namespace (UDP counters).", help="HIL ticks flow in and out of this network namespace")
    pl.add_argument("--window", type=positive, default=1.0, metavar="S", help="observe S seconds (default 1)")
    pl.add_argument("--min-rate-hz", type=float, default=None, metavar="HZ",
                    help="least datagrams per second each way (default: half the plant's configured tick rate)")
    pl.set_defaults(func=check_plant)
    r = sub.add_parser("router", description="Healthy when the zenoh router routes a query from one client to another.", help="the zenoh router routes a query between two clients")
    r.add_argument("--connect", metavar="ENDPOINT", action="append", default=None,
                   help="zenoh endpoint of the router (default tcp/127.0.0.1:7447; repeatable)")
    r.add_argument("--timeout", type=positive, default=3.0, metavar="S", help="query timeout (default 3)")
    r.set_defaults(func=check_router)


def register(subparsers) -> None:
    p = subparsers.add_parser("health", help="exit 0 if a service does its job (compose health checks)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_services(p)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sitl health", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_services(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    from gcs_tools.cli import dispatch

    return dispatch(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
