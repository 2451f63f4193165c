"""MAVLink mission microservice: upload, download, clear, set current (mavlink.io/en/services/mission.html).

Upload: MISSION_COUNT → MISSION_REQUEST_INT seq 0.. (re-requested after ``item_timeout_s``, 250 ms, at most
``retries``, 5, times; then cancelled with MAV_MISSION_OPERATION_CANCELLED) → MISSION_ACK. An item ahead of
the expected one is dropped and the expected one re-requested at once; a stale repeat of an earlier item is
dropped (the timeout re-requests). The new mission replaces the old only when every item arrived and is
valid; any error ACK leaves the old one. Download is served statelessly: MISSION_REQUEST_LIST → MISSION_COUNT,
MISSION_REQUEST_INT → MISSION_ITEM_INT and legacy MISSION_REQUEST → legacy MISSION_ITEM (in the form asked,
as PX4). The same transfers carry the geofence (mission_type 1: polygon vertices, circles, return point —
:mod:`autopilot.vehicle.geofence`) and the rally points (mission_type 2, :mod:`autopilot.vehicle.rally`), each
validated by its own module and atomic in the same way; one upload (of any type) at a time. MISSION_CLEAR_ALL
clears the type it names (MAV_MISSION_TYPE_ALL: all three). MISSION_CURRENT / MISSION_ITEM_REACHED builders are
here for the app.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.service import Peer, SendFn, addressed_to_us
from autopilot.mavlink.statustext import statustext
from autopilot.vehicle.geofence import FencePlan, fence_plan, validate_fence_item
from autopilot.vehicle.mission import (GLOBAL_FRAMES, NAN, Mission, MissionExecutor, MissionItem, MissionResult,
                                       validate_item, validate_mission)
from autopilot.vehicle.rally import RallyPlan, rally_plan, validate_rally_item

log = logging.getLogger(__name__)

INT32_MAX = 2**31 - 1  #: "not set" in MISSION_ITEM_INT x/y
TYPE_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
TYPE_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
TYPE_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
TYPE_ALL = mavlink2.MAV_MISSION_TYPE_ALL
TYPE_NAMES = {TYPE_MISSION: "mission", TYPE_FENCE: "fence", TYPE_RALLY: "rally"}
#: per mission_type: the check of one item as it arrives
_ITEM_CHECKS = {TYPE_MISSION: validate_item, TYPE_FENCE: validate_fence_item, TYPE_RALLY: validate_rally_item}


def item_from_message(msg) -> MissionItem:
    """MISSION_ITEM_INT (lat/lon ×1e7, INT32_MAX = not set) or legacy MISSION_ITEM (float) → MissionItem."""
    if msg.get_type() == "MISSION_ITEM_INT":
        scale = 1e-7 if msg.frame in GLOBAL_FRAMES else 1.0
        x = NAN if msg.x == INT32_MAX else msg.x * scale
        y = NAN if msg.y == INT32_MAX else msg.y * scale
    else:
        x, y = float(msg.x), float(msg.y)
    return MissionItem(command=msg.command, frame=msg.frame, param1=msg.param1, param2=msg.param2,
                       param3=msg.param3, param4=msg.param4, x_lat=x, y_lon=y, z_alt=msg.z, seq=msg.seq,
                       autocontinue=bool(msg.autocontinue), current=bool(msg.current))


def _to_int(value: float, scale: float) -> int:
    if not math.isfinite(value):
        return INT32_MAX
    return max(-INT32_MAX, min(INT32_MAX, round(value * scale)))


def item_message(mav, item: MissionItem, target_system: int, target_component: int, *, current: bool = False,
                 int_form: bool = True, mission_type: int = TYPE_MISSION):
    """MissionItem → MISSION_ITEM_INT (or legacy MISSION_ITEM with ``int_form=False``)."""
    args = (target_system, target_component, item.seq, item.frame, item.command, int(current),
            int(item.autocontinue), item.param1, item.param2, item.param3, item.param4)
    if int_form:
        scale = 1e7 if item.frame in GLOBAL_FRAMES else 1.0
        return mav.mission_item_int_encode(*args, _to_int(item.x_lat, scale), _to_int(item.y_lon, scale),
                                           item.z_alt, mission_type)
    return mav.mission_item_encode(*args, item.x_lat, item.y_lon, item.z_alt, mission_type)


def mission_current_msg(mav, seq: int, total: int, state: int, mode: int = 0):
    """MISSION_CURRENT (seq, total items, MISSION_STATE, mission_mode 1 when in mission mode)."""
    return mav.mission_current_encode(seq, total, state, mode)


@dataclass
class _Upload:
    peer: Peer
    target: tuple[int, int]  # the uploader's (sysid, compid)
    count: int
    int_form: bool
    mission_type: int = TYPE_MISSION
    items: list[MissionItem] = field(default_factory=list)
    deadline_s: float = 0.0
    retries_left: int = 0


class MissionService:
    """The mission protocol, an adapter of the vehicle's :class:`~autopilot.vehicle.mission.MissionExecutor`.

    A complete, valid upload (or a clear) is handed to ``executor.replace``; downloads and MISSION_CURRENT read
    the executor, which the Mission mode advances — the service keeps no mission state of its own beyond the
    upload in progress. ``set_current(seq) -> bool`` (the commander's, which may also re-target a flying
    mission) serves MISSION_SET_CURRENT; ``mission_mode()`` gives MISSION_CURRENT.mission_mode (1 while the
    vehicle is in Mission mode). MISSION_CURRENT is broadcast whenever it changes (:meth:`poll`) and streamed
    (:meth:`current_message`).
    """

    handles = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                         "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_CLEAR_ALL",
                         "MISSION_SET_CURRENT"})

    def __init__(self, send: SendFn, mav, executor: MissionExecutor | None = None, *, max_items: int = 500,
                 set_current: Callable[[int], bool] | None = None, mission_mode: Callable[[], int] | None = None,
                 item_timeout_s: float = 0.25, retries: int = 5, ack_replay_s: float = 3.0):
        self._send = send
        self.mav = mav
        self.max_items = max_items
        self.executor = executor if executor is not None else MissionExecutor()
        self._set_current = set_current or self.executor.set_current
        self._mission_mode = mission_mode or (lambda: 0)
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        self.ack_replay_s = ack_replay_s
        self._announced: tuple | None = None  # the MISSION_CURRENT content last broadcast
        self._upload: _Upload | None = None
        self._last_upload: tuple[Peer, int, int, float, int] | None = None  # peer, count, result, time, type
        self._now_s = 0.0
        self.counters = {"uploads": 0, "refused": 0, "cancelled": 0, "re_requests": 0}

    # -- app-facing ------------------------------------------------------------------------------

    @property
    def mission(self) -> Mission:
        return self.executor.mission

    def _current(self) -> tuple[int, int, int, int]:
        ex = self.executor
        return (ex.current, len(ex), int(ex.state), int(self._mission_mode()))

    def current_message(self):
        return mission_current_msg(self.mav, *self._current())

    def announce_progress(self) -> None:
        """Broadcast MISSION_CURRENT if it changed since it was last broadcast."""
        now = self._current()
        if now != self._announced:
            self._announced = now
            self._send(mission_current_msg(self.mav, *now), None)

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT / MAV_CMD_DO_SET_MISSION_CURRENT: MISSION_CURRENT on success, else STATUSTEXT."""
        ok = 0 <= seq < len(self.mission) and self._set_current(seq)
        if ok:
            self.announce_progress()
        else:
            text = f"Mission: cannot set current item {seq} ({len(self.mission)} items)"
            self._send(statustext(self.mav, mavlink2.MAV_SEVERITY_WARNING, text), None)
        return ok

    # -- protocol --------------------------------------------------------------------------------

    def _ack(self, peer: Peer, target: tuple[int, int], result: int, mission_type: int = TYPE_MISSION) -> None:
        self._send(self.mav.mission_ack_encode(target[0], target[1], int(result), mission_type), peer)

    def _request(self, up: _Upload, seq: int) -> None:
        enc = self.mav.mission_request_int_encode if up.int_form else self.mav.mission_request_encode
        self._send(enc(up.target[0], up.target[1], seq, up.mission_type), up.peer)
        up.deadline_s = self._now_s + self.item_timeout_s

    def _replace(self, mission: Mission) -> None:
        self.executor.replace(mission)  # MISSION_CURRENT follows at the next poll, after the final ACK

    def _stored(self, mission_type: int) -> tuple[MissionItem, ...]:
        ex = self.executor
        return {TYPE_MISSION: ex.mission.items, TYPE_FENCE: ex.fence.items, TYPE_RALLY: ex.rally.items}[mission_type]

    def _store(self, mission_type: int, items: tuple[MissionItem, ...]) -> MissionResult:
        """Validate a complete upload of ``mission_type`` and hand it to the executor; the old plan stays unless
        ACCEPTED."""
        if mission_type == TYPE_MISSION:
            result, _ = validate_mission(items, self.max_items)
            if result == MissionResult.ACCEPTED:
                self._replace(Mission(items))
            return result
        result, _, plan = (fence_plan if mission_type == TYPE_FENCE else rally_plan)(items)
        if result == MissionResult.ACCEPTED and mission_type == TYPE_FENCE:
            self.executor.fence = plan
        elif result == MissionResult.ACCEPTED:
            self.executor.rally = plan
        return result

    def _clear(self, mission_type: int) -> None:
        if mission_type in (TYPE_MISSION, TYPE_ALL):
            self._replace(Mission())
        if mission_type in (TYPE_FENCE, TYPE_ALL):
            self.executor.fence = FencePlan()
        if mission_type in (TYPE_RALLY, TYPE_ALL):
            self.executor.rally = RallyPlan()

    def handle(self, msg, peer: Peer, now_s: float) -> None:
        if not addressed_to_us(msg, self.mav.srcSystem):
            return
        self._now_s = now_s
        kind = msg.get_type()
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", TYPE_MISSION)
        if kind == "MISSION_COUNT":
            self._on_count(msg, peer, target, mission_type)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(msg, peer, target, mission_type)
        elif kind == "MISSION_REQUEST_LIST":
            if mission_type not in TYPE_NAMES:
                self._ack(peer, target, MissionResult.UNSUPPORTED, mission_type)
                return
            count = len(self._stored(mission_type))
            self._send(self.mav.mission_count_encode(target[0], target[1], count, mission_type), peer)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self._stored(mission_type) if mission_type in TYPE_NAMES else ()
            if 0 <= msg.seq < len(items):
                item = items[msg.seq]
                current = mission_type == TYPE_MISSION and item.seq == self.executor.current
                self._send(item_message(self.mav, item, *target, current=current,
                                        int_form=kind == "MISSION_REQUEST_INT", mission_type=mission_type), peer)
            else:
                self._ack(peer, target, MissionResult.INVALID_SEQUENCE, mission_type)
        elif kind == "MISSION_ACK":
            up = self._upload
            if up is not None and up.peer == peer and mission_type == up.mission_type \
                    and msg.type != MissionResult.ACCEPTED:
                log.info("%s upload cancelled by the ground station (%s)", TYPE_NAMES[up.mission_type], msg.type)
                self._upload = None
                self.counters["cancelled"] += 1
        elif kind == "MISSION_CLEAR_ALL":
            if mission_type not in TYPE_NAMES and mission_type != TYPE_ALL:
                self._ack(peer, target, MissionResult.UNSUPPORTED, mission_type)
                return
            self._clear(mission_type)
            self._ack(peer, target, MissionResult.ACCEPTED, mission_type)
        elif kind == "MISSION_SET_CURRENT":
            self.set_current(msg.seq)

    def _on_count(self, msg, peer: Peer, target, mission_type: int) -> None:
        count = msg.count
        if mission_type not in TYPE_NAMES:
            self._ack(peer, target, MissionResult.UNSUPPORTED, mission_type)
            return
        if self._upload is not None and self._upload.peer != peer:
            self._ack(peer, target, MissionResult.DENIED, mission_type)  # busy with another ground station
            return
        if count > self.max_items:
            self._finish(peer, target, count, MissionResult.NO_SPACE, mission_type)
            return
        if count == 0:  # an empty upload clears (spec)
            self._upload = None
            self._clear(mission_type)
            self._finish(peer, target, 0, MissionResult.ACCEPTED, mission_type)
            return
        self._upload = _Upload(peer, target, count, int_form=True, mission_type=mission_type,
                               retries_left=self.retries)
        self._request(self._upload, 0)

    def _on_item(self, msg, peer: Peer, target, mission_type: int) -> None:
        up = self._upload
        if up is None or up.peer != peer:
            last = self._last_upload
            if last is not None and last[0] == peer and msg.seq == last[1] - 1 and mission_type == last[4] \
                    and self._now_s - last[3] <= self.ack_replay_s:
                self._ack(peer, target, last[2], mission_type)  # our final ACK was lost: the GCS repeats its last item
            return
        if mission_type != up.mission_type:  # not part of this transfer: refused, the transfer goes on
            self._ack(peer, target, MissionResult.INVALID, mission_type)
            return
        expected = len(up.items)
        if msg.seq >= up.count:
            self._fail(MissionResult.INVALID_SEQUENCE)
            return
        if msg.seq != expected:
            if msg.seq > expected:  # out of sequence: drop it, re-request the one we need
                self.counters["re_requests"] += 1
                self._request(up, expected)
            return  # a stale repeat of an earlier item: the timeout re-requests if needed
        item = item_from_message(msg)
        result = _ITEM_CHECKS[up.mission_type](item)
        if result != MissionResult.ACCEPTED:
            self._fail(result)
            return
        up.items.append(item)
        up.int_form = msg.get_type() == "MISSION_ITEM_INT"
        up.retries_left = self.retries
        if len(up.items) < up.count:
            self._request(up, len(up.items))
            return
        result = self._store(up.mission_type, tuple(up.items))
        if result == MissionResult.ACCEPTED:
            self._upload = None
            self.counters["uploads"] += 1
            self._finish(up.peer, up.target, up.count, result, up.mission_type)
        else:
            self._fail(result)

    def _fail(self, result: MissionResult) -> None:
        up = self._upload
        self._upload = None
        log.info("%s upload refused: %s (item %d of %d); previous one kept", TYPE_NAMES[up.mission_type],
                 result.name, len(up.items), up.count)
        self._finish(up.peer, up.target, up.count, result, up.mission_type)

    def _finish(self, peer: Peer, target, count: int, result: MissionResult, mission_type: int = TYPE_MISSION) -> None:
        if result != MissionResult.ACCEPTED:
            self.counters["refused"] += 1
        self._last_upload = (peer, count, int(result), self._now_s, mission_type)
        self._ack(peer, target, result, mission_type)

    def poll(self, now_s: float) -> None:
        self._now_s = now_s
        self.announce_progress()
        up = self._upload
        if up is None or now_s < up.deadline_s:
            return
        if up.retries_left > 0:
            up.retries_left -= 1
            self.counters["re_requests"] += 1
            self._request(up, len(up.items))
        else:
            log.info("%s upload timed out at item %d of %d; previous one kept", TYPE_NAMES[up.mission_type],
                     len(up.items), up.count)
            self._upload = None
            self.counters["cancelled"] += 1
            self._ack(up.peer, up.target, MissionResult.OPERATION_CANCELLED, up.mission_type)

    # -- command adapters (register with the command service) ----------------------------------

    def do_set_mission_current(self, seq: float) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT param1 → MAV_RESULT (-1: keep the current item)."""
        if not math.isfinite(seq):
            return mavlink2.MAV_RESULT_DENIED
        if int(seq) == -1:
            return mavlink2.MAV_RESULT_ACCEPTED
        return mavlink2.MAV_RESULT_ACCEPTED if self.set_current(int(seq)) else mavlink2.MAV_RESULT_DENIED


__all__ = ["MissionService", "item_from_message", "item_message", "mission_current_msg", "INT32_MAX"]
