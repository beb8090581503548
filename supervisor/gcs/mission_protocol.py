"""The MAVLink mission protocol for the leader's route, as QGroundControl and MAVProxy speak it.

Download: MISSION_REQUEST_LIST is answered with MISSION_COUNT, each MISSION_REQUEST_INT (or
the older MISSION_REQUEST) with that MISSION_ITEM_INT (MISSION_ITEM); the items are those of
the route flown now (:func:`supervisor.gcs.mission_items.items_of`), fixed at the request
list so a download is consistent even if the route changes meanwhile.

Upload, timed as ArduPilot's ``MissionItemProtocol``: MISSION_COUNT starts it (more than
``MAX_ITEMS``: MISSION_ACK NO_SPACE at once), the aircraft asks for each item with
MISSION_REQUEST_INT, asks again after ``RESEND_S`` without it, and gives up after
``UPLOAD_TIMEOUT_S`` without any item (MISSION_ACK OPERATION_CANCELLED). An item out of
sequence is ignored (the request is resent); a MISSION_COUNT from another station during an
upload is DENIED, from the same station it starts again. An item that is wrong on its own
(frame, coordinates) stops the upload at once with the matching MISSION_ACK error; after the
last item the whole route is checked (:func:`supervisor.gcs.mission_items.route_from_items`:
the mission loader's checks and the geofence) and only then replaces the route. A refused
upload is a MISSION_ACK error, a STATUSTEXT and a log line; the old route stays.

The fence and rally lists (``mission_type`` FENCE, RALLY) go the same way, with their own
items (:func:`supervisor.gcs.mission_items.fence_items`, ``rally_items``): a download gives
the mission's geofence polygon and its rally points (home when it has none); an upload is
checked whole after its last item (``fence_from_items``: one simple inclusion polygon or
circle with home and the current route inside it, floor and ceiling kept;
``rally_from_items``) and then replaces the mission's fence or rally points, which the
geofence check and a return home use from the next tick. One upload at a time, of any type.

MISSION_CLEAR_ALL of the route, the fence or all is DENIED (a leader without a route has
nothing to fly, an aircraft without a fence nothing to keep it in: upload another); of the
rally points it is accepted (a return home then goes home). MISSION_SET_CURRENT makes the
route fly towards that item's waypoint and is answered with MISSION_CURRENT, which also goes
out with every heartbeat. Which messages need a signature is the station's business. Time is
passed in.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mav

from supervisor.gcs import mission_items as mi
from supervisor.logs import RateLimitedLogger
from supervisor.navigation.plan import GeofenceSpec, Home, Mission, MissionFileError

log = logging.getLogger("supervisor.gcs")

#: Without the item asked for, ask again after this long (s); ArduPilot: 1 s.
RESEND_S = 1.0
#: Without any item for this long (s), the upload is cancelled; ArduPilot: 8 s.
UPLOAD_TIMEOUT_S = 8.0

READS = frozenset({"MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST",
                   "MISSION_ACK"})
WRITES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_CLEAR_ALL",
                    "MISSION_SET_CURRENT"})
MISSION = mav.MAV_MISSION_TYPE_MISSION
FENCE = mav.MAV_MISSION_TYPE_FENCE
RALLY = mav.MAV_MISSION_TYPE_RALLY
#: The lists this protocol serves, by mission type, and what each is called in texts.
TYPES = {MISSION: "route", FENCE: "fence", RALLY: "rally points"}


class RouteHost(Protocol):
    """What the protocol needs of the supervisor: its route, to read and to replace."""

    def route_mission(self) -> Mission | None:
        """The mission whose route is flown (None: no route)."""

    def route_home(self) -> Home | None:
        """Home for a new route's relative altitudes (None: not known yet)."""

    def upload_refused(self) -> str | None:
        """Why no route may be uploaded now (None: it may)."""

    def replace_route(self, mission: Mission) -> str | None:
        """Fly ``mission`` from now on (already validated); why it will not survive a
        restart (None: it is kept)."""

    def route_index(self) -> int | None:
        """The waypoint flown towards (None: no route yet)."""

    def set_route_index(self, index: int) -> str | None:
        """Fly towards waypoint ``index`` now; why not, or None once done."""

    def replace_fence(self, fence: GeofenceSpec) -> str | None:
        """Keep the aircraft inside ``fence`` from now on (already validated against the
        route and home); why it will not survive a restart (None: it is kept)."""

    def replace_rally(self, points: tuple[tuple[float, float, float], ...]) -> str | None:
        """Return home to ``points`` (lat, lon, alt AMSL; validated) from now on; why it
        will not survive a restart (None: it is kept)."""


@dataclass
class _Upload:
    """An upload under way."""

    station: tuple[int, int]
    mtype: int
    count: int
    started: float
    last_rx: float
    last_request: float
    items: list[mi.Item] = field(default_factory=list)


class MissionProtocol:
    """The mission protocol of one aircraft. ``send`` puts a message on the link, ``text``
    queues a STATUSTEXT (severity, text)."""

    def __init__(self, host: RouteHost | None, send: Callable[[Any], object],
                 text: Callable[[int, str], None]) -> None:
        self.host = host
        self._send = send
        self._text = text
        self.counters: Counter[str] = Counter()
        self._upload: _Upload | None = None
        self._download: dict[int, list[mi.Item]] = {}
        self._cache: tuple[Mission | None, list[mi.Item]] = (None, [])
        self._limited = RateLimitedLogger(log, interval_s=10.0)

    @property
    def uploading(self) -> bool:
        """Whether an upload is under way."""
        return self._upload is not None

    def _items(self, mtype: int = MISSION) -> list[mi.Item]:
        """The items of list ``mtype`` now (the route's cached per mission)."""
        mission = self.host.route_mission() if self.host is not None else None
        if mtype == FENCE:
            return mi.fence_items(mission)
        if mtype == RALLY:
            return mi.rally_items(mission, self.host.route_home()
                                  if self.host is not None else None)
        if mission is not self._cache[0] or mission is None:
            self._cache = (mission, mi.items_of(mission))
        return self._cache[1]

    # -- in --------------------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> None:
        """Answer one mission message (one of ``READS`` or ``WRITES``)."""
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = int(getattr(msg, "mission_type", mav.MAV_MISSION_TYPE_MISSION))
        if kind == "MISSION_REQUEST_LIST":
            items = self._items(mtype) if mtype in TYPES else []
            self._download[mtype] = items
            self.counters["mission_downloads"] += 1
            self._send(mav.MAVLink_mission_count_message(*src, len(items), mtype))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._request(msg, src, mtype, kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_ACK":
            return  # the end of a download: nothing to do
        elif kind == "MISSION_COUNT":
            self._count(msg, src, mtype, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(msg, src, mtype, now)
        elif kind == "MISSION_CLEAR_ALL":
            self._clear(src, mtype, now)
        elif kind == "MISSION_SET_CURRENT":
            self.set_current(int(msg.seq), now)

    def _clear(self, src: tuple[int, int], mtype: int, now: float) -> None:
        """MISSION_CLEAR_ALL: of the rally points accepted, of anything else refused."""
        if mtype == RALLY and self.host is not None and self.host.route_mission() is not None:
            unkept = self.host.replace_rally(())
            self._download.pop(RALLY, None)
            self.counters["rally_cleared"] += 1
            log.info("ground link: rally points cleared by system %d", src[0])
            self._ack(src, mtype, mav.MAV_MISSION_ACCEPTED)
            self._text(mav.MAV_SEVERITY_INFO, "rally points cleared: return home goes home"
                       + (f" ({unkept})" if unkept is not None else ""))
        elif mtype in (MISSION, FENCE, mav.MAV_MISSION_TYPE_ALL):
            what = "fence" if mtype == FENCE else "route"
            self._refuse(src, mtype, mav.MAV_MISSION_DENIED,
                         f"{what} clear refused: upload a new {what}", now)
        else:
            self._ack(src, mtype, mav.MAV_MISSION_UNSUPPORTED)

    def _request(self, msg: Any, src: tuple[int, int], mtype: int, as_int: bool) -> None:
        seq = int(msg.seq)
        items = self._download.get(mtype) or self._items(mtype) if mtype in TYPES else []
        if not 0 <= seq < len(items):
            self.counters["mission_bad_request"] += 1
            self._ack(src, mtype, mav.MAV_MISSION_INVALID_SEQUENCE)
            return
        self._send(mi.item_message(items[seq], *src, as_int=as_int, mission_type=mtype))

    def _count(self, msg: Any, src: tuple[int, int], mtype: int, now: float) -> None:
        count = int(msg.count)
        up = self._upload
        what = TYPES.get(mtype, "list")
        if up is not None and up.station != src:
            self._refuse(src, mtype, mav.MAV_MISSION_DENIED,
                         f"{what} upload from {src[0]} refused: another under way", now)
            return
        self._upload = None  # the same station starting again
        if mtype not in TYPES:
            self._ack(src, mtype, mav.MAV_MISSION_UNSUPPORTED)
            return
        current = self.host.route_mission() if self.host is not None else None
        if mtype == MISSION:
            refused = "no route here" if self.host is None else self.host.upload_refused()
        else:  # a fence or rally points belong to a mission: there must be one
            refused = (f"no mission to hold the {what} (upload a route first)"
                       if current is None else None)
        home = self.host.route_home() if self.host is not None else None
        if refused is None and home is None:
            refused = "no home known yet"
        if refused is not None:
            self._refuse(src, mtype, mav.MAV_MISSION_DENIED, f"{what} upload refused: {refused}",
                         now)
        elif count > (most := mi.MAX_FENCE_ITEMS if mtype == FENCE else mi.MAX_ITEMS):
            self._refuse(src, mtype, mav.MAV_MISSION_NO_SPACE,
                         f"{what} of {count} items refused: at most {most}", now)
        elif count == 0 and mtype == RALLY:
            self._clear(src, mtype, now)  # QGroundControl sends no rally points as a count of 0
        elif count == 0:
            self._refuse(src, mtype, mav.MAV_MISSION_DENIED,
                         f"empty {what} refused: the {what} stays", now)
        else:
            if mtype == MISSION:
                mi.prepare(current)  # the fence's cost now, not with the whole route's check
            self._upload = _Upload(src, mtype, count, now, now, now)
            self.counters["mission_uploads" if mtype == MISSION else f"{what}_uploads"] += 1
            log.info("ground link: %s upload of %d items from system %d", what, count, src[0])
            self._ask(0, now)

    def _item(self, msg: Any, src: tuple[int, int], mtype: int, now: float) -> None:
        up = self._upload
        if up is None or up.station != src or mtype != up.mtype:
            self.counters["mission_item_unexpected"] += 1
            return
        item = mi.item_from_message(msg)
        if item.seq != len(up.items):
            self.counters["mission_out_of_sequence"] += 1
            return  # a duplicate or a gap: the request is sent again
        up.last_rx = now
        problem = mi.item_problem(item)
        if problem is not None:
            self._upload = None
            self._refuse(src, mtype, problem[0], f"{TYPES[mtype]} refused: {problem[1]}", now)
            return
        up.items.append(item)
        if len(up.items) < up.count:
            self._ask(len(up.items), now)
            return
        self._upload = None
        self._finish(up, now)

    def _finish(self, up: _Upload, now: float) -> None:
        assert self.host is not None  # an upload starts only with a host
        home = self.host.route_home()
        current = self.host.route_mission()
        what = TYPES[up.mtype]
        try:
            if home is None:
                raise MissionFileError([f"{mi.SOURCE}: no home known"])
            if up.mtype == MISSION:
                route = mi.route_from_items(up.items, current, home)
            elif current is None:
                raise MissionFileError([f"{mi.SOURCE}: no mission to hold the {what}"])
            elif up.mtype == FENCE:
                fence = mi.fence_from_items(up.items, current)
            else:
                rally = mi.rally_from_items(up.items, current, home)
        except MissionFileError as exc:
            self.counters["mission_refused"] += 1
            log.warning("ground link: %s upload from system %d refused, the %s stays: %s",
                        what, up.station[0], what, "; ".join(exc.problems))
            first = exc.problems[0]
            for prefix in (mi.SOURCE, mi.FENCE_SOURCE, mi.RALLY_SOURCE):
                first = first.removeprefix(f"{prefix}: ")
            self._ack(up.station, up.mtype, mav.MAV_MISSION_INVALID)
            self._text(mav.MAV_SEVERITY_WARNING, f"{what} refused: {first}")
            return
        self._download.pop(up.mtype, None)  # a download from now on is of the new list
        if up.mtype == MISSION:
            unkept = self.host.replace_route(route)
            self.counters["mission_accepted"] += 1
            log.info("ground link: new route of %d waypoints from system %d (end %s)",
                     len(route.waypoints), up.station[0], route.end)
            said = f"new route: {len(route.waypoints)} waypoints"
        elif up.mtype == FENCE:
            unkept = self.host.replace_fence(fence)
            self.counters["fence_accepted"] += 1
            log.info("ground link: new geofence of %d vertices from system %d",
                     len(fence.polygon), up.station[0])
            said = f"new fence: {len(fence.polygon)} vertices"
        else:
            unkept = self.host.replace_rally(rally)
            self.counters["rally_accepted"] += 1
            log.info("ground link: %d rally points from system %d", len(rally),
                     up.station[0])
            said = f"new rally points: {len(rally)}" if rally else \
                "rally points cleared: return home goes home"
        self._ack(up.station, up.mtype, mav.MAV_MISSION_ACCEPTED)
        self._text(mav.MAV_SEVERITY_INFO if unkept is None else mav.MAV_SEVERITY_WARNING,
                   said + (f" ({unkept})" if unkept is not None else ""))

    def set_current(self, seq: int, now: float) -> str | None:
        """Fly towards item ``seq``'s waypoint (MISSION_SET_CURRENT, or the command
        MAV_CMD_DO_SET_MISSION_CURRENT); answered with MISSION_CURRENT. Why not, or None."""
        items = self._items()
        nav = mi.waypoint_seqs(items)
        index = next((k for k, s in enumerate(nav) if s >= seq), None) if seq >= 0 else None
        why = ("no route" if self.host is None or not nav else
               f"item {seq} is not in the route" if index is None else
               self.host.set_route_index(index))
        if why is not None:
            self.counters["mission_set_current_refused"] += 1
            self._limited.info("set_current", "ground link: set current item %d refused: %s",
                               seq, why, now=now)
            self._text(mav.MAV_SEVERITY_WARNING, f"set current refused: {why}")
        else:
            log.info("ground link: flying to waypoint %d (item %d)", index, nav[index or 0])
        msg = self.current_message()
        if msg is not None:
            self._send(msg)
        return why

    # -- timers and out ----------------------------------------------------------------
    def update(self, now: float) -> None:
        """Ask again for the item an upload waits for, or give the upload up."""
        up = self._upload
        if up is None:
            return
        if now - up.last_rx > UPLOAD_TIMEOUT_S:
            self._upload = None
            self.counters["mission_timeouts"] += 1
            what = TYPES[up.mtype]
            self._refuse(up.station, up.mtype, mav.MAV_MISSION_OPERATION_CANCELLED,
                         f"{what} upload timed out at item {len(up.items)} of {up.count}: "
                         f"the {what} stays", now)
        elif now - up.last_request >= RESEND_S:
            self.counters["mission_resends"] += 1
            self._ask(len(up.items), now)

    def current_message(self) -> mav.MAVLink_mission_current_message | None:
        """MISSION_CURRENT: the item the route flies towards (None: no route yet)."""
        index = self.host.route_index() if self.host is not None else None
        items = self._items()
        nav = mi.waypoint_seqs(items)
        if index is None or not nav:
            return None
        seq = nav[min(index, len(nav) - 1)]
        return mav.MAVLink_mission_current_message(seq, len(items),
                                                   mav.MISSION_STATE_ACTIVE)

    def _ask(self, seq: int, now: float) -> None:
        up = self._upload
        assert up is not None
        up.last_request = now
        self._send(mav.MAVLink_mission_request_int_message(*up.station, seq, up.mtype))

    def _ack(self, station: tuple[int, int], mtype: int, result: int) -> None:
        self._send(mav.MAVLink_mission_ack_message(*station, result, mtype))

    def _refuse(self, station: tuple[int, int], mtype: int, result: int, why: str,
                now: float) -> None:
        self.counters["mission_refused"] += 1
        self._limited.warning(("mission", result), "ground link: %s (system %d)", why,
                              station[0], now=now)
        self._ack(station, mtype, result)
        self._text(mav.MAV_SEVERITY_WARNING, why)
