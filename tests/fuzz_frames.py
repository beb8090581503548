"""A frame fuzzer for the receive path: the IO manager and the state manager together.

Own telemetry and three peers fly a known truth (straight and turning) at 10 Hz on a
virtual bus; between and over their frames go mutated ones: random ids (mostly the
contract's), random lengths and payloads, and single bit-flips of the valid frames just sent.
After every frame the IO manager is drained and the state manager updated, as a control
tick would, so a garbage frame gets every chance to be the latest one. What is measured:

* exceptions: any escapes and fails the run (none may);
* valid frames delivered: after each valid frame, the IO manager's latest of that name holds
  its values (a protected frame may be lost after a garbage frame with a colliding CRC set
  its receiver's counter; those losses are counted apart);
* peer states trusted by the state manager that are not near the truth at their time of
  validity (none may be): within ``TRUTH_TOLERANCE_M`` horizontally, ``TRUTH_ALT_M`` in
  altitude, ``TRUTH_SPEED`` in ground speed.

Used by ``tests/test_fuzz.py`` (a short run) and ``benchmarks/bench_fuzz.py`` (10^6 frames).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import can

from supervisor.geodesy import LocalFrame
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, GeoState, LocalState
from supervisor.state import StateManager

TOW0 = 345_600_000
HOME = (45.0, 27.9, 300.0)
TRUTH_TOLERANCE_M = 60.0
TRUTH_ALT_M = 20.0
TRUTH_SPEED = 10.0
PEERS = (2, 3, 4)


@dataclass
class FuzzResult:
    """What one fuzz run counted."""

    frames: int = 0
    valid: int = 0
    mutated: int = 0
    mutated_accepted_by_io: int = 0
    valid_delivered: int = 0
    valid_lost_after_crc_collision: int = 0
    valid_lost_other: int = 0
    peer_states_trusted: int = 0
    implausible_trusted: list[str] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def line(self) -> str:
        rej = sum(self.rejected.values())
        return (f"{self.frames} frames ({self.mutated} mutated, {self.mutated_accepted_by_io} "
                f"of them passed the IO checks): valid delivered {self.valid_delivered}/"
                f"{self.valid} (lost after a CRC collision {self.valid_lost_after_crc_collision}"
                f", otherwise {self.valid_lost_other}); peer states trusted "
                f"{self.peer_states_trusted}, implausible among them "
                f"{len(self.implausible_trusted)}; state manager rejections {rej}")


def _truth(pid: int, t: float) -> LocalState:
    """Peer ``pid``'s true state at ``t``: circles of different radii at 20 m/s."""
    v, r = 20.0, 150.0 + 50.0 * pid
    w = v / r
    a = w * t + pid
    cx, cy = 400.0 * pid, 200.0
    x, y = cx + r * math.sin(a), cy + r * math.cos(a)
    course = (a + math.pi / 2) % (2 * math.pi)
    return LocalState(x, y, 320.0 + 10.0 * math.sin(0.05 * t), v, course, 0.0, t)


def _mutate(rng: random.Random, valid: list[can.Message], ids: list[int]) -> can.Message:
    """A random frame (half the time a bit-flip of a frame just sent)."""
    if valid and rng.random() < 0.5:
        m = rng.choice(valid)
        data = bytearray(m.data)
        bit = rng.randrange(8 * len(data))
        data[bit // 8] ^= 1 << (bit % 8)
        return can.Message(arbitration_id=m.arbitration_id, data=bytes(data),
                           is_extended_id=False)
    fid = rng.choice(ids) if rng.random() < 0.9 else rng.randrange(0x800)
    n = 8 if rng.random() < 0.8 else rng.randrange(9)
    return can.Message(arbitration_id=fid, data=bytes(rng.randrange(256) for _ in range(n)),
                       is_extended_id=False)


def run(steps: int, mutated_per_step: int, seed: int = 0, channel: str = "fuzz") -> FuzzResult:
    """``steps`` 100 ms steps of valid traffic, each with ``mutated_per_step`` garbage frames."""
    rng = random.Random(seed)
    tx = Contract.load()
    frame = LocalFrame(*HOME)
    clock = [100.0]
    sender = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    io = IOManager(Contract.load(), BusConfig("virtual", channel, kernel_filters=False),
                   clock=lambda: clock[0], threaded=False)
    io.start()
    sm = StateManager(io, own_id=1, limits=AircraftLimits(), frame=frame)
    ids = tx.frame_ids
    res = FuzzResult()
    seen: dict[int, float] = {}

    def check_peers() -> None:
        for pid, track in sm.peers.items():
            if seen.get(pid) == track.local.t:
                continue
            seen[pid] = track.local.t
            res.peer_states_trusted += 1
            truth = _truth(pid, track.local.t)
            off = math.hypot(track.local.x - truth.x, track.local.y - truth.y)
            bad = (off > TRUTH_TOLERANCE_M or abs(track.local.z - truth.z) > TRUTH_ALT_M
                   or abs(track.local.ground_speed - truth.ground_speed) > TRUTH_SPEED
                   or track.local.t > clock[0] + 0.5)
            if bad:
                res.implausible_trusted.append(
                    f"peer {pid} at t={track.local.t:.3f}: {off:.0f} m from the truth, "
                    f"alt {track.local.z:.1f} (truth {truth.z:.1f}), speed "
                    f"{track.local.ground_speed:.1f}")

    try:
        for step in range(steps):
            t = 100.0 + 0.1 * step
            clock[0] = t
            tow = TOW0 + round((t - 100.0) * 1000)
            own = frame.to_geo(LocalState(0.0, 20.0 * (t - 100.0), 300.0, 20.0, 0.0, 0.0, t))
            valid: list[tuple[str, dict[str, float]]] = [
                ("AP_Position", {"Latitude": own.lat_deg, "Longitude": own.lon_deg}),
                ("AP_Kinematics", {"Altitude": 300.0, "GroundSpeed": 20.0, "Course": 0.0,
                                   "VerticalSpeed": 0.0}),
                ("AP_Attitude", {"Airspeed": 20.0, "TrueHeading": 0.0, "Pitch": 1.0,
                                 "Roll": 0.0}),
                ("AP_Status", {"BatteryVoltage": 16.0, "BatteryPercent": 80, "Armed": 1,
                               "GpsFix": 3, "AutopilotMode": 4, "GpsTimeOfWeek": tow}),
            ]
            for pid in PEERS:
                truth = _truth(pid, t - 0.05)
                g: GeoState = frame.to_geo(truth)
                pos, mot = tx.peer_frame_names(pid)
                valid.append((pos, {"Latitude": g.lat_deg, "Longitude": g.lon_deg}))
                valid.append((mot, {"TimeOfValidity": (tow - 50) % 65_536, "GroundSpeed":
                                    truth.ground_speed, "Course": math.degrees(truth.course)
                                    % 360.0, "Altitude": truth.z}))
            msgs = []
            for name, values in valid:
                fid, data = tx.encode(name, tx.clamp(name, values))
                msgs.append((name, can.Message(arbitration_id=fid, data=data,
                                               is_extended_id=False)))
            queue: list[tuple[str | None, can.Message]] = list(msgs)
            for _ in range(mutated_per_step):
                queue.insert(rng.randrange(len(queue) + 1),
                             (None, _mutate(rng, [m for _, m in msgs], ids)))
            for frame_name, msg in queue:
                before = io.counters["rx_frames"]
                crc_before = io.counters["rx_bad_counter"]
                sender.send(msg)
                io.poll()
                res.frames += 1
                if frame_name is None:
                    res.mutated += 1
                    res.mutated_accepted_by_io += io.counters["rx_frames"] - before
                else:
                    res.valid += 1
                    got = io.latest(frame_name)
                    spec = tx.specs[msg.arbitration_id]
                    if got is not None and io.counters["rx_frames"] > before and \
                            got.values == tx.decode(msg.arbitration_id, msg.data)[1]:
                        res.valid_delivered += 1
                    elif spec.protected and io.counters["rx_bad_counter"] > crc_before:
                        res.valid_lost_after_crc_collision += 1
                    else:
                        res.valid_lost_other += 1
                sm.update(clock[0])
                check_peers()
    finally:
        io.shutdown()
        sender.shutdown()
    res.rejected = {k: v for k, v in sm.counters.items() if v}
    return res
