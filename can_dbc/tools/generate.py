"""Regenerate ``can_dbc/uav_formation.dbc`` from the table below.

The DBC is the contract and is committed; this script exists because the per-peer frames
repeat 16 times and writing them by hand invites typos. ``tests/test_contract.py`` checks that
the committed DBC equals what this script produces, so the two never drift.

Run: ``python can_dbc/tools/generate.py > can_dbc/uav_formation.dbc``
"""

from __future__ import annotations

import sys

from cantools.database import Database, Message, Node, Signal
from cantools.database.can.formats.dbc import DbcSpecifics
from cantools.database.conversion import BaseConversion

MAX_PEERS = 16
PEER_POSITION_BASE = 0x200
PEER_MOTION_BASE = 0x220
PEER_INTENT_BASE = 0x240
PEER_CONFIG_BASE = 0x260

# name, start, length, signed, scale, offset, min, max, unit, comment, choices
S = tuple


def sig(name, start, length, signed=False, scale=1, offset=0, lo=None, hi=None, unit=None,
        comment=None, choices=None, receivers=None):
    return Signal(
        name=name, start=start, length=length, byte_order="little_endian", is_signed=signed,
        conversion=BaseConversion.factory(scale=scale, offset=offset, choices=choices),
        minimum=lo, maximum=hi, unit=unit, comment=comment, receivers=receivers or [],
    )


def e2e(receivers):
    return [
        sig("CRC", 0, 8, lo=0, hi=255, comment="CRC-8 SAE J1850 over data id (CAN id, low byte "
            "first) and bytes 1..7, AUTOSAR E2E profile 1 style", receivers=receivers),
        sig("AliveCounter", 8, 4, lo=0, hi=14, comment="Increments by 1 modulo 15 per frame",
            receivers=receivers),
    ]


def lat_lon(receivers):
    return [
        sig("Latitude", 0, 32, True, 1e-7, 0, -90, 90, "deg", "WGS84 latitude",
            receivers=receivers),
        sig("Longitude", 32, 32, True, 1e-7, 0, -180, 180, "deg", "WGS84 longitude",
            receivers=receivers),
    ]


def motion(receivers):
    return [
        sig("Altitude", 0, 16, False, 0.2, -500, -500, 12607, "m", "Altitude above mean sea level",
            receivers=receivers),
        sig("Course", 16, 16, False, 0.01, 0, 0, 359.99, "deg", "True course over ground",
            receivers=receivers),
        sig("GroundSpeed", 32, 16, False, 0.01, 0, 0, 100, "m/s", "Ground speed",
            receivers=receivers),
        sig("TimeOfValidity", 48, 16, False, 1, 0, 0, 65535, "ms",
            "GPS time of week of this state, modulo 65536 ms", receivers=receivers),
    ]


def intent(receivers):
    """What a supervisor commands now and its next turn (can_dbc/README.md, "Intent")."""
    return e2e(receivers) + [
        sig("TurnRight", 12, 1, lo=0, hi=1, comment="Direction of the announced turn: 1 "
            "right (clockwise), 0 left", receivers=receivers),
        sig("TurnIn", 13, 6, False, 0.25, 0, 0, 15.75, "s", "Time from TimeOfValidity to "
            "the start of the announced turn; 0: the turn is under way", receivers=receivers),
        sig("TurnRate", 19, 6, False, 0.25, 0, 0, 15.75, "deg/s", "Heading rate of the announced "
            "turn; 0: no turn announced (straight on, or not known)", receivers=receivers),
        sig("TimeOfValidity", 25, 16, False, 1, 0, 0, 65535, "ms", "GPS time of week of the "
            "state this intent goes with (its SUP_OwnMotion), modulo 65536 ms",
            receivers=receivers),
        sig("CmdTurnRate", 41, 8, True, 0.25, 0, -32, 31.75, "deg/s", "Heading rate "
            "commanded now, positive right (clockwise)", receivers=receivers),
        sig("CmdSpeed", 49, 6, False, 0.5, 10, 10, 41.5, "m/s", "Airspeed commanded now",
            receivers=receivers),
        sig("TurnHeading", 55, 9, False, 0.703125, 0, 0, 359.296875, "deg", "True heading at "
            "the end of the announced turn", receivers=receivers),
    ]


def config_id(receivers):
    """Which formation and mission a supervisor flies (can_dbc/README.md, "Configuration")."""
    return e2e(receivers) + [
        sig("FormationHash", 16, 24, lo=0, hi=16777215, comment="First 24 bits of the SHA-256 "
            "of the formation the supervisor was started with (its canonical form, not the "
            "file's bytes); 0: no formation", receivers=receivers),
        sig("MissionHash", 40, 24, lo=0, hi=16777215, comment="First 24 bits of the SHA-256 "
            "of the mission it was started with (canonical form); 0: no mission",
            receivers=receivers),
    ]


MODE_CHOICES = {0: "UNKNOWN", 1: "MANUAL", 2: "STABILIZE", 3: "MISSION", 4: "GUIDED",
                5: "LOITER", 6: "RETURN_HOME", 7: "FAILSAFE"}
SUP_STATE = {0: "INIT", 1: "STANDBY", 2: "ACTIVE", 3: "FAILSAFE", 4: "AGENT_OFF", 5: "FAULT"}
MODULES = {0: "NONE", 1: "FORMATION", 2: "COLLISION_AVOIDANCE", 3: "NAVIGATION", 4: "BLEND",
           5: "FAILSAFE"}
FMODES = {0: "UNATTENDED", 1: "SYNCHRONIZATION", 2: "MAINTAIN", 3: "COLLISION_AVOIDANCE",
          4: "NAVIGATION", 5: "FAILSAFE"}
OPS = {0: "NONE", 1: "AGENT_ON", 2: "AGENT_OFF", 3: "RETURN_HOME", 4: "CHANGE_FORMATION",
       5: "CHANGE_LEADER", 6: "RESUME", 7: "LOITER_HERE"}

#: The supervisor's faults in SUP_Status, one 1-bit signal each from bit 24 in this order
#: (the bits of the former 16-bit FaultBits, so the payload is unchanged). The supervisor
#: takes the names from the DBC (supervisor/faults.py: FaultTelemetryStale is the fault
#: "telemetry_stale"); can_dbc/README.md says what each means.
FAULTS = [
    ("TelemetryStale", "No complete autopilot telemetry for timeouts.telemetry_stale_s: "
                       "control released"),
    ("LeaderStale", "The leader's state is older than timeouts.leader_stale_s"),
    ("TxFailing", "A frame could not be sent since the last heartbeat"),
    ("BusDown", "The CAN bus is down; the supervisor is reopening it"),
    ("RulesFallback", "The rule engine failed this tick; the safe default decided"),
    ("RulesReloadFailed", "Reserved: a rules reload failed (not raised by this version)"),
    ("Geofence", "Outside the mission's geofence"),
    ("LowBattery", "Battery below low_battery_percent"),
    ("CollisionAvoidance", "A peer inside personal or emergency space"),
    ("LinkDegraded", "Reserved: radio link degraded (not raised by this version)"),
    ("AgentOff", "The operator's agent-off: control released"),
    ("NoGpsTime", "No GPS time yet: peer states cannot be dated"),
    ("PeerImplausible", "A peer's last states were all implausible and are not used"),
    ("BusOff", "The CAN controller went bus-off since the last heartbeat, or has not "
               "restarted since"),
    ("ConfigMismatch", "A peer heard on the radio flies another formation or mission (its "
                       "RADIO_PeerConfig hashes differ from this aircraft's SUP_OwnConfig)"),
]
FAULT_CHOICES = {0: "OK", 1: "FAULT"}


def msg(frame_id, name, senders, signals, cycle_ms, comment):
    return Message(frame_id=frame_id, name=name, length=8, signals=signals, senders=senders,
                   cycle_time=cycle_ms, comment=comment, strict=True)


def build() -> Database:
    sup, ap, radio = ["SUP"], ["AP"], ["RADIO"]
    messages = [
        msg(0x070, "GND_OperatorCommand", ["RADIO"], e2e(sup) + [
            sig("Command", 12, 4, lo=0, hi=7, choices=OPS, receivers=sup,
                comment="What the operator asks; LOITER_HERE: circle the aircraft's position "
                "when taken, at its altitude, until RESUME"),
            sig("TargetAircraft", 16, 8, lo=0, hi=255, comment="Aircraft id, 255 = all",
                receivers=sup),
            sig("Argument", 24, 8, lo=0, hi=255,
                comment="Formation index for CHANGE_FORMATION, aircraft id for CHANGE_LEADER",
                receivers=sup),
            sig("Sequence", 32, 16, lo=0, hi=65535, comment="Operator command number",
                receivers=sup),
        ], 0, "Operator command from the ground link (event, repeated 3 times)"),
        msg(0x080, "SUP_Command", sup, e2e(ap) + [
            sig("InControl", 12, 1, lo=0, hi=1, comment="1: supervisor targets apply",
                receivers=ap),
            sig("HoldHeading", 13, 1, lo=0, hi=1, receivers=ap),
            sig("HoldAltitude", 14, 1, lo=0, hi=1, receivers=ap),
            sig("HoldSpeed", 15, 1, lo=0, hi=1, receivers=ap),
            sig("TargetHeading", 16, 16, False, 0.01, 0, 0, 359.99, "deg", "True heading target",
                receivers=ap),
            sig("TargetAltitude", 32, 16, False, 0.2, -500, -500, 12607, "m", "Altitude target",
                receivers=ap),
            sig("TargetSpeed", 48, 16, False, 0.01, 0, 0, 100, "m/s", "Airspeed target",
                receivers=ap),
        ], 100, "Targets for the autopilot"),
        msg(0x090, "SUP_Status", sup, e2e(["AP", "RADIO"]) + [
            sig("SupState", 12, 4, lo=0, hi=5, choices=SUP_STATE),
            sig("ActiveModule", 16, 4, lo=0, hi=5, choices=MODULES),
            sig("FormationMode", 20, 4, lo=0, hi=5, choices=FMODES),
            *(sig(f"Fault{name}", 24 + k, 1, lo=0, hi=1, comment=text, choices=FAULT_CHOICES)
              for k, (name, text) in enumerate(FAULTS)),
            sig("LeaderId", 40, 5, lo=0, hi=31, comment="31 = no leader"),
            sig("AircraftId", 45, 5, lo=0, hi=31),
            sig("Role", 50, 2, lo=0, hi=2, choices={0: "NONE", 1: "LEADER", 2: "FOLLOWER"}),
        ], 500, "Supervisor heartbeat"),
        msg(0x091, "SUP_Counters", sup, e2e(["AP", "RADIO"]) + [
            sig("IntentDistrusts", 12, 4, lo=0, hi=15,
                comment="Times a peer's announced intent was contradicted by its own reports "
                        "(that peer's intent then distrusted for a while); saturating"),
            sig("RxBadFrames", 16, 16, lo=0, hi=65535, comment="Saturating"),
            sig("TxFailures", 32, 16, lo=0, hi=65535, comment="Saturating"),
            sig("BusRestarts", 48, 8, lo=0, hi=255, comment="Saturating"),
            sig("RuleFaults", 56, 8, lo=0, hi=255, comment="Saturating"),
        ], 1000, "Supervisor counters"),
        msg(0x100, "AP_Position", ap, lat_lon(sup), 100, "Autopilot telemetry: position"),
        msg(0x101, "AP_Kinematics", ap, [
            sig("Altitude", 0, 16, False, 0.2, -500, -500, 12607, "m", receivers=sup),
            sig("GroundSpeed", 16, 16, False, 0.01, 0, 0, 100, "m/s", receivers=sup),
            sig("Course", 32, 16, False, 0.01, 0, 0, 359.99, "deg", "True course", receivers=sup),
            sig("VerticalSpeed", 48, 16, True, 0.01, 0, -50, 50, "m/s", "Up positive",
                receivers=sup),
        ], 100, "Autopilot telemetry: altitude and velocity"),
        msg(0x102, "AP_Attitude", ap, [
            sig("Roll", 0, 16, True, 0.01, 0, -180, 180, "deg", receivers=sup),
            sig("Pitch", 16, 16, True, 0.01, 0, -90, 90, "deg", receivers=sup),
            sig("TrueHeading", 32, 16, False, 0.01, 0, 0, 359.99, "deg", receivers=sup),
            sig("Airspeed", 48, 16, False, 0.01, 0, 0, 100, "m/s", receivers=sup),
        ], 100, "Autopilot telemetry: attitude and airspeed"),
        msg(0x103, "AP_Status", ap, [
            sig("GpsTimeOfWeek", 0, 32, False, 1, 0, 0, 604799999, "ms",
                "GPS time of validity of this sample", receivers=sup),
            sig("AutopilotMode", 32, 4, lo=0, hi=7, choices=MODE_CHOICES, receivers=sup),
            sig("GpsFix", 36, 3, lo=0, hi=6, comment="0 none, 2 2D, 3 3D, 4+ DGPS/RTK",
                receivers=sup),
            sig("Armed", 39, 1, lo=0, hi=1, receivers=sup),
            sig("BatteryPercent", 40, 7, False, 1, 0, 0, 100, "%", receivers=sup),
            sig("BatteryVoltage", 47, 9, False, 0.1, 0, 0, 51.1, "V", receivers=sup),
        ], 100, "Autopilot telemetry: time of validity and status; sent last, closes a sample"),
        msg(0x1F0, "SUP_OwnPosition", sup, lat_lon(radio), 100, "Own state for the radio"),
        msg(0x1F1, "SUP_OwnMotion", sup, motion(radio), 100, "Own state for the radio"),
        msg(0x1F2, "SUP_OwnIntent", sup, intent(radio), 100,
            "Own intent for the radio: the command now and the next turn, valid with the "
            "SUP_OwnMotion of the same TimeOfValidity"),
        msg(0x1F3, "SUP_OwnConfig", sup, config_id(radio), 1000,
            "Own configuration identity for the radio: the formation and mission flown"),
    ]
    for k in range(MAX_PEERS):
        messages.append(msg(PEER_POSITION_BASE + k, f"RADIO_PeerPosition{k:02d}", radio,
                            lat_lon(sup), 100, f"State of peer aircraft {k} from the radio"))
        messages.append(msg(PEER_MOTION_BASE + k, f"RADIO_PeerMotion{k:02d}", radio,
                            motion(sup), 100, f"State of peer aircraft {k} from the radio"))
        messages.append(msg(PEER_INTENT_BASE + k, f"RADIO_PeerIntent{k:02d}", radio,
                            intent(sup), 100, f"Intent of peer aircraft {k} from the radio "
                            "(its SUP_OwnIntent, re-protected by the radio)"))
        messages.append(msg(PEER_CONFIG_BASE + k, f"RADIO_PeerConfig{k:02d}", radio,
                            config_id(sup), 1000, f"Configuration identity of peer aircraft "
                            f"{k} from the radio (its SUP_OwnConfig, re-protected by the "
                            "radio)"))
    messages.sort(key=lambda m: m.frame_id)
    nodes = [Node("AP", "Aircraft autopilot"), Node("SUP", "Mission supervisor (Raspberry Pi)"),
             Node("RADIO", "Inter-aircraft radio modem and ground link")]
    return Database(messages=messages, nodes=nodes, version="1.0",
                    dbc_specifics=DbcSpecifics())


def main() -> None:
    sys.stdout.write(build().as_dbc_string())


if __name__ == "__main__":
    main()
