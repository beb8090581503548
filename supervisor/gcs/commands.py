"""COMMAND_LONG, COMMAND_INT and SET_MODE from the ground station mapped to the supervisor's
operator commands.

The mapping (``docs/ground-station.md``); anything else is answered ``UNSUPPORTED``:

=================================  ===========================================
MAV_CMD_NAV_RETURN_TO_LAUNCH (20)  ``return-home``
MAV_CMD_NAV_LOITER_UNLIM (17)      ``loiter-here``; param5/6 (COMMAND_INT: x/y) the centre,
                                   0 or NaN (both): where the aircraft is; param3 the
                                   radius (< 0: counter-clockwise), param7 (z) the altitude
MAV_CMD_USER_1 (31010)             param1 = 1: ``agent-on``; 0: ``agent-off``
MAV_CMD_USER_2 (31011)             ``resume`` (clear a latched return home, a loiter)
MAV_CMD_USER_3 (31012)             ``change-formation``, param1 = template index
MAV_CMD_USER_4 (31013)             ``change-leader``, param1 = aircraft id
MAV_CMD_DO_SET_MODE (176)          param1 = base mode, param2 = custom mode, as SET_MODE
=================================  ===========================================

SET_MODE (and DO_SET_MODE) with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` in the base mode asks
for a custom mode: ``MODE_AGENT_OFF`` (100: the autopilot alone), ``MODE_AGENT_ON`` (101),
``MODE_RESUME`` (102), ``MODE_LOITER`` (103: loiter here, as ArduPilot's and PX4's LOITER /
HOLD switch does: circle where the aircraft is). These are requests, not the modes
HEARTBEAT reports (its custom mode is the formation mode, 0-5, which the rules choose: a
ground station cannot set it).

A mapped command enters the rules exactly as a CAN ``GND_OperatorCommand`` does (one
operator-command path, one set of rules). Parameters that are not finite whole numbers in
range are answered ``DENIED`` with the reason. A loiter centre that is given (both
coordinates non-zero and not NaN) must be finite and in range here, and the ground station
then asks the supervisor whether its circle is inside the geofence (DENIED with the reason
if not). param3 is the radius (m; negative: counter-clockwise, as ArduPilot; 0 or NaN: the
failsafe loiter's radius and direction), param7 the altitude (COMMAND_LONG: above home, as
ArduPilot takes a COMMAND_LONG's position; COMMAND_INT: in its frame, AMSL or relative to
home; 0 or NaN: the altitude when the command is taken); their range is checked here, what
the airframe, the formation and the geofence allow by the supervisor (the radius raised to
the minimum the formation can fly, the altitude refused outside the fence's floor and
ceiling). param4 (yaw) is ignored. Pure functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mav

CMD_AGENT = mav.MAV_CMD_USER_1
CMD_RESUME = mav.MAV_CMD_USER_2
CMD_FORMATION = mav.MAV_CMD_USER_3
CMD_LEADER = mav.MAV_CMD_USER_4
#: SET_MODE custom modes (requests; see the module's docstring).
MODE_AGENT_OFF = 100
MODE_AGENT_ON = 101
MODE_RESUME = 102
MODE_LOITER = 103
SET_MODES = {MODE_AGENT_OFF: "agent-off", MODE_AGENT_ON: "agent-on", MODE_RESUME: "resume",
             MODE_LOITER: "loiter-here"}
CMD_LOITER = mav.MAV_CMD_NAV_LOITER_UNLIM
#: COMMAND_INT frames whose x/y are latitude/longitude in degE7.
GLOBAL_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                           mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                           mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
#: COMMAND_INT frames whose z is above home (the others of ``GLOBAL_FRAMES``: AMSL or terrain).
RELATIVE_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT})
#: A loiter radius from the ground may be at most this (m; as ``failsafe.loiter_radius_m``).
MAX_LOITER_RADIUS_M = 5000.0
#: Aircraft ids the CAN contract carries (``aircraft.id`` in [0, 15]).
MAX_AIRCRAFT_ID = 15
#: Formation templates an index may name at most (the rules check the real count).
MAX_FORMATION_INDEX = 255


@dataclass(frozen=True, slots=True)
class LoiterShape:
    """What a ground station asked of a loiter besides its centre: ``radius`` (m) and
    ``direction`` (+1 clockwise, -1 counter-clockwise), None for the failsafe loiter's;
    ``altitude`` (m, above home if ``relative`` else AMSL), None for the altitude flown when
    the command is taken."""

    radius: float | None = None
    direction: int | None = None
    altitude: float | None = None
    relative: bool = True


@dataclass(frozen=True, slots=True)
class LoiterPlan:
    """A loiter from the ground as the supervisor will fly it, checked: ``center`` in local
    metres (east, north; None: where the aircraft is when the rules take it), ``radius``
    (m, already raised to the minimum; None: the failsafe loiter's), ``direction`` (+1
    clockwise; None: the failsafe loiter's), ``altitude`` (m AMSL; None: the altitude then);
    ``note`` what was changed (a radius raised), for a STATUSTEXT."""

    center: tuple[float, float] | None = None
    radius: float | None = None
    direction: int | None = None
    altitude: float | None = None
    note: str = ""


@dataclass(frozen=True, slots=True)
class Mapped:
    """A COMMAND_LONG's meaning: the operator command and its argument, or (``command`` None)
    the MAV_RESULT to answer with and why."""

    command: str | None
    argument: int
    result: int
    reason: str = ""
    #: a ``loiter-here``'s centre (latitude, longitude, deg) when one was given
    center: tuple[float, float] | None = None
    #: a ``loiter-here``'s radius, direction and altitude (None: none given)
    shape: LoiterShape | None = None


def _whole(value: float, lo: int, hi: int) -> int | None:
    """``value`` as a whole number in ``[lo, hi]``, else None."""
    if not math.isfinite(value) or value != math.floor(value) or not lo <= value <= hi:
        return None
    return int(value)


def _denied(reason: str) -> Mapped:
    return Mapped(None, 0, mav.MAV_RESULT_DENIED, reason)


def map_mode(base_mode: float, custom_mode: float) -> Mapped:
    """What SET_MODE (or DO_SET_MODE) with ``base_mode`` and ``custom_mode`` asks."""
    base = _whole(base_mode, 0, 255)
    if base is None or not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return _denied(f"set mode: base mode {base_mode!r} lacks CUSTOM_MODE_ENABLED")
    mode = _whole(custom_mode, 0, 0xFFFFFFFF)
    command = SET_MODES.get(mode) if mode is not None else None
    if command is None:
        return _denied(f"set mode: custom mode {custom_mode!r} is not 100 (agent off), "
                       "101 (agent on), 102 (resume) or 103 (loiter)")
    return Mapped(command, 0, mav.MAV_RESULT_ACCEPTED)


def _here(value: float) -> bool:
    return value == 0.0 or math.isnan(value)


def loiter_shape(radius: float, altitude: float, relative: bool = True
                 ) -> LoiterShape | str:
    """The :class:`LoiterShape` of a LOITER_UNLIM's param3 ``radius`` (negative:
    counter-clockwise; 0 or NaN: the default) and param7 ``altitude`` (0 or NaN: the
    altitude then), or why they are refused (not finite, a radius above
    ``MAX_LOITER_RADIUS_M``)."""
    r: float | None = None
    direction: int | None = None
    if not _here(radius):
        if not math.isfinite(radius) or abs(radius) > MAX_LOITER_RADIUS_M:
            return (f"loiter: radius {radius!r} (param3) is not a radius in metres up to "
                    f"{MAX_LOITER_RADIUS_M:g} (negative: counter-clockwise)")
        r, direction = abs(radius), (1 if radius > 0 else -1)
    alt: float | None = None
    if not _here(altitude):
        if not math.isfinite(altitude):
            return f"loiter: altitude {altitude!r} (param7) is not finite"
        alt = altitude
    return LoiterShape(r, direction, alt, relative)


def map_loiter(lat_deg: float, lon_deg: float, radius: float = math.nan,
               altitude: float = math.nan, relative: bool = True) -> Mapped:
    """MAV_CMD_NAV_LOITER_UNLIM with centre ``lat_deg``, ``lon_deg``: both 0 or NaN is
    "here"; else both must be finite and in range (whether the circle is inside the
    geofence only the supervisor knows: see the module's docstring). ``radius`` and
    ``altitude`` as :func:`loiter_shape` takes them."""
    found = loiter_shape(radius, altitude, relative)
    if isinstance(found, str):
        return _denied(found)
    # nothing asked but the centre: the failsafe loiter's shape, as before
    shape = None if found == LoiterShape(relative=relative) else found
    if _here(lat_deg) and _here(lon_deg):
        return Mapped("loiter-here", 0, mav.MAV_RESULT_ACCEPTED, shape=shape)
    if _here(lat_deg) or _here(lon_deg):
        return _denied(f"loiter: centre ({lat_deg!r}, {lon_deg!r}): give both latitude and "
                       "longitude, or neither (0 or NaN: here)")
    if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
        return _denied(f"loiter: centre ({lat_deg!r}, {lon_deg!r}) is not finite")
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0):
        return _denied(f"loiter: centre ({lat_deg!r}, {lon_deg!r}) is not a latitude, "
                       "longitude in degrees")
    return Mapped("loiter-here", 0, mav.MAV_RESULT_ACCEPTED, center=(lat_deg, lon_deg),
                  shape=shape)


def map_loiter_message(kind: str, msg: Any) -> Mapped:
    """What a COMMAND_LONG (centre in param5/6, deg; param7 above home) or COMMAND_INT
    (x/y, degE7, in a global frame; z in that frame, AMSL or relative) MAV_CMD_NAV_LOITER_UNLIM
    asks (:func:`map_loiter`); param3 is the radius either way."""
    radius = float(msg.param3)
    if kind != "COMMAND_INT":
        return map_loiter(float(msg.param5), float(msg.param6), radius, float(msg.param7))
    x, y, z = int(msg.x), int(msg.y), float(msg.z)
    frame = int(msg.frame)
    if not _here(z) and frame not in RELATIVE_FRAMES | AMSL_FRAMES:
        return _denied(f"loiter: COMMAND_INT frame {frame}: an altitude (z) must be AMSL "
                       "(frame 0 or 5) or above home (3 or 6)")
    relative = frame not in AMSL_FRAMES
    if x == 0 and y == 0:
        return map_loiter(0.0, 0.0, radius, z, relative)
    if frame not in GLOBAL_FRAMES:
        return _denied(f"loiter: COMMAND_INT frame {frame} is not a global frame (x, y as "
                       "latitude, longitude)")
    return map_loiter(x / 1e7, y / 1e7, radius, z, relative)


def map_command(command: int, param1: float, param2: float = 0.0) -> Mapped:
    """What COMMAND_LONG or COMMAND_INT ``command`` with parameters ``param1``, ``param2``
    asks of the supervisor."""
    if command == mav.MAV_CMD_DO_SET_MODE:
        return map_mode(param1, param2)
    if command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return Mapped("return-home", 0, mav.MAV_RESULT_ACCEPTED)
    if command == CMD_AGENT:
        on = _whole(param1, 0, 1)
        if on is None:
            return _denied(f"agent: param1 {param1!r} is not 0 (off) or 1 (on)")
        return Mapped("agent-on" if on else "agent-off", 0, mav.MAV_RESULT_ACCEPTED)
    if command == CMD_RESUME:
        return Mapped("resume", 0, mav.MAV_RESULT_ACCEPTED)
    if command == CMD_FORMATION:
        index = _whole(param1, 0, MAX_FORMATION_INDEX)
        if index is None:
            return _denied(f"formation: param1 {param1!r} is not an index in "
                           f"[0, {MAX_FORMATION_INDEX}]")
        return Mapped("change-formation", index, mav.MAV_RESULT_ACCEPTED)
    if command == CMD_LEADER:
        leader = _whole(param1, 0, MAX_AIRCRAFT_ID)
        if leader is None:
            return _denied(f"leader: param1 {param1!r} is not an aircraft id in "
                           f"[0, {MAX_AIRCRAFT_ID}]")
        return Mapped("change-leader", leader, mav.MAV_RESULT_ACCEPTED)
    return Mapped(None, 0, mav.MAV_RESULT_UNSUPPORTED, f"command {command} not supported")


def command_ack(command: int, result: int, target_system: int,
                target_component: int) -> mav.MAVLink_command_ack_message:
    """COMMAND_ACK for ``command`` to the station that sent it."""
    return mav.MAVLink_command_ack_message(command & 0xFFFF, result, 0, 0,
                                           target_system & 0xFF, target_component & 0xFF)
