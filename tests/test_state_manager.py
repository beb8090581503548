"""The state manager: frames from a real (virtual) CAN bus into own and peer states."""

from __future__ import annotations

import math
import random
import time
from collections.abc import Iterator

import can
import pytest

from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits
from supervisor.state import StateManager

TOW0 = 345_600_000 + 12_345  # ms into the GPS week
LAT, LON, ALT = 45.27, 27.96, 312.4


class Rig:
    """A sender bus and a receiving IOManager + StateManager on one virtual channel."""

    def __init__(self, channel: str) -> None:
        self.t = 100.0
        self.tx = Contract.load()
        self.sender = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.io = IOManager(Contract.load(), BusConfig("virtual", channel, kernel_filters=False),
                            clock=lambda: self.t, threaded=False)
        assert self.io.start()
        self.sm = StateManager(self.io, own_id=1, limits=AircraftLimits())

    def send(self, name: str, values: dict[str, float]) -> None:
        fid, data = self.tx.encode(name, values)
        self.sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))

    def telemetry(self, *, lat: float = LAT, lon: float = LON, alt: float = ALT,
                  tow: int = TOW0, fix: int = 3, skip: str | None = None) -> None:
        frames = {
            "AP_Position": {"Latitude": lat, "Longitude": lon},
            "AP_Kinematics": {"Altitude": alt, "GroundSpeed": 21.5, "Course": 90.0,
                              "VerticalSpeed": 1.25},
            "AP_Attitude": {"Airspeed": 22.0, "TrueHeading": 88.0, "Pitch": 2.0, "Roll": -10.0},
            "AP_Status": {"BatteryVoltage": 12.3, "BatteryPercent": 76, "Armed": 1,
                          "GpsFix": fix, "AutopilotMode": 2, "GpsTimeOfWeek": tow},
        }
        for name, values in frames.items():
            if name != skip:
                self.send(name, values)

    def peer(self, peer_id: int, tov_ms: int, *, lat: float = LAT + 0.001,
             lon: float = LON, speed: float = 20.0, course: float = 45.0,
             alt: float = 305.0) -> None:
        pos, mot = self.tx.peer_frame_names(peer_id)
        self.send(pos, {"Latitude": lat, "Longitude": lon})
        self.send(mot, {"TimeOfValidity": tov_ms % 65_536, "GroundSpeed": speed,
                        "Course": course, "Altitude": alt})

    def peer_pair(self, peer_id: int, tov_ms: int, **kw: float) -> None:
        """Two agreeing states 100 ms apart, ending at ``tov_ms``: a trusted track."""
        self.peer(peer_id, tov_ms - 100, **kw)
        self.step()
        self.peer(peer_id, tov_ms, **kw)

    def step(self) -> None:
        self.io.poll()
        self.sm.update(self.t)

    def close(self) -> None:
        self.io.shutdown()
        self.sender.shutdown()


@pytest.fixture
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    r = Rig(f"sm-{request.node.name}-{time.monotonic_ns()}")
    yield r
    r.close()


def test_own_telemetry_from_four_frames(rig: Rig) -> None:
    assert rig.sm.own is None and math.isinf(rig.sm.own_age(rig.t))
    rig.telemetry()
    rig.step()
    own = rig.sm.own
    assert own is not None
    assert own.geo.lat_deg == pytest.approx(LAT, abs=1e-6)
    assert own.geo.lon_deg == pytest.approx(LON, abs=1e-6)
    assert own.local.z == pytest.approx(ALT, abs=0.2)  # z is altitude AMSL, not ENU up
    assert own.local.x == pytest.approx(0.0, abs=0.01)  # first fix is the frame origin
    assert own.local.ground_speed == pytest.approx(21.5)
    assert own.local.course == pytest.approx(math.pi / 2, abs=1e-3)
    assert own.local.t == rig.t and own.received_at == rig.t
    assert own.heading == pytest.approx(math.radians(88.0), abs=1e-3)
    assert own.roll == pytest.approx(math.radians(-10.0), abs=1e-3)
    assert own.battery_percent == 76 and own.gps_fix == 3 and own.autopilot_mode == 2
    assert own.gps_tow_ms == TOW0
    assert rig.sm.gps_time_ms(rig.t + 1.5) == pytest.approx(TOW0 + 1500)
    assert rig.sm.own_age(rig.t + 2.0) == pytest.approx(2.0)


def test_second_sample_moves_in_local_frame(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.t += 1.0
    # about 21 m further east one second later
    dlon = 21.0 / (111_320.0 * math.cos(math.radians(LAT)))
    rig.telemetry(lon=LON + dlon, alt=ALT + 1.2, tow=TOW0 + 1000)
    rig.step()
    own = rig.sm.own
    assert own is not None and own.gps_tow_ms == TOW0 + 1000
    assert own.local.x == pytest.approx(21.0, abs=0.5)
    assert own.local.y == pytest.approx(0.0, abs=0.5)
    assert own.local.z == pytest.approx(ALT + 1.2, abs=0.2)
    assert sum(rig.sm.counters.values()) == 0


def test_incomplete_and_no_fix_samples_are_counted_not_used(rig: Rig) -> None:
    rig.telemetry(skip="AP_Attitude")
    rig.step()
    assert rig.sm.own is None
    assert rig.sm.counters["telemetry_incomplete"] == 1
    rig.t += 0.1
    rig.telemetry(fix=1, tow=TOW0 + 100)
    rig.step()
    assert rig.sm.own is None
    assert rig.sm.counters["telemetry_no_fix"] == 1
    # stale parts: AP_Position from long ago does not complete a new AP_Status
    rig.t += 0.1
    rig.telemetry(tow=TOW0 + 200)
    rig.step()
    assert rig.sm.own is not None
    rig.t += 5.0
    rig.send("AP_Status", {"BatteryVoltage": 12.0, "BatteryPercent": 70, "Armed": 1,
                           "GpsFix": 3, "AutopilotMode": 2, "GpsTimeOfWeek": TOW0 + 5200})
    rig.step()
    assert rig.sm.counters["telemetry_incomplete"] == 2
    assert rig.sm.own is not None and rig.sm.own.gps_tow_ms == TOW0 + 200


def test_position_jump_and_repeated_time_are_counted(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.t += 1.0
    rig.telemetry(lat=LAT + 0.1, tow=TOW0 + 1000)  # 11 km in one second
    rig.step()
    assert rig.sm.counters["telemetry_position_jump"] == 1
    rig.t += 0.1
    rig.telemetry(tow=TOW0)
    rig.step()
    assert rig.sm.counters["telemetry_repeated_time"] == 1
    assert rig.sm.own is not None and rig.sm.own.received_at == 100.0


def test_peer_state_is_dated_by_its_time_of_validity(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.t += 0.5
    rx = rig.t
    # own GPS time now is TOW0 + 500; the peer's state is 3000 ms older
    rig.peer_pair(0, TOW0 + 500 - 3000)
    rig.step()
    track = rig.sm.peers[0]
    assert track.received_at == rx
    assert track.local.t == pytest.approx(rx - 3.0, abs=0.002)
    assert rig.sm.peer_age(0, rx) == pytest.approx(3.0, abs=0.002)
    assert track.local.y == pytest.approx(111.1, abs=1.0)  # 0.001 deg north
    assert track.local.z == pytest.approx(305.0, abs=0.2)
    assert track.geo.ground_speed == pytest.approx(20.0)
    assert math.isinf(rig.sm.peer_age(5, rx))


def test_peer_time_across_the_16_bit_wrap(rig: Rig) -> None:
    tow = 65_536 * 5000 + 1000  # own time just past a 65.536 s wrap of the 16-bit field
    rig.telemetry(tow=tow)
    rig.step()
    rig.peer_pair(2, tow - 2000)  # 2 s old: the field value wrapped to ~64536
    rig.step()
    assert rig.sm.peers[2].local.t == pytest.approx(rig.t - 2.0, abs=0.002)


def test_implausible_peer_time_and_speed_are_counted(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer(0, TOW0 + 10_000)  # ten seconds in the future
    rig.step()
    rig.t += 0.1
    rig.peer(3, TOW0 + 100 - 31_000)  # older than MAX_PEER_AGE_S
    rig.step()
    rig.t += 0.1
    rig.peer(4, TOW0 + 200, speed=99.0)
    rig.step()
    assert rig.sm.counters["peer_implausible_time"] == 2
    assert rig.sm.counters["peer_implausible_speed"] == 1
    assert rig.sm.peers == {}


def test_peer_before_own_time_and_incomplete_peer_are_counted(rig: Rig) -> None:
    rig.peer(0, 1000)
    rig.step()
    assert rig.sm.counters["peer_no_own_time"] == 1
    rig.telemetry()
    rig.step()
    _, mot = rig.tx.peer_frame_names(6)
    rig.send(mot, {"TimeOfValidity": TOW0 % 65_536, "GroundSpeed": 20.0, "Course": 0.0,
                   "Altitude": 300.0})
    rig.step()
    assert rig.sm.counters["peer_incomplete"] == 1
    assert 6 not in rig.sm.peers


def test_own_id_frames_are_not_a_peer(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer_pair(1, TOW0)  # our own id echoed by the radio
    rig.step()
    assert 1 not in rig.sm.peers


# -- peer plausibility (issue 11, item 3) ----------------------------------------------------
M_PER_DEG = 111_320.0


def test_a_peer_first_state_is_trusted_only_when_a_second_agrees(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer(3, TOW0 - 200)
    rig.step()
    assert 3 not in rig.sm.peers  # nothing to check it against yet: a candidate
    rig.peer(3, TOW0 - 100)
    rig.step()
    assert 3 in rig.sm.peers and rig.sm.track_events["peer_tracks_started"] == 1
    assert sum(rig.sm.counters.values()) == 0


def test_garbage_on_a_trusted_track_is_rejected_by_kind(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer_pair(0, TOW0 - 100)
    rig.step()
    good = rig.sm.peers[0]
    cases = [
        ("position_jump", {"lat": LAT + 0.01}),  # 1.1 km in 100 ms
        ("implausible_speed", {"speed": 60.0}),  # above 28 m/s + 25 m/s of wind
        ("implausible_climb", {"alt": 340.0}),  # 35 m in 100 ms
        ("implausible_acceleration", {"speed": 35.0}),  # +15 m/s in 100 ms
        ("implausible_turn", {"course": 135.0}),  # 90 degrees in 100 ms
    ]
    for k, (kind, kw) in enumerate(cases):
        rig.t += 0.01
        rig.peer(0, TOW0 + k, **kw)
        rig.step()
        assert rig.sm.counters[f"peer_{kind}"] == 1, kind
        assert rig.sm.peers[0] is good, kind
    rig.peer(0, TOW0 - 150)  # older than the track
    rig.step()
    assert rig.sm.counters["peer_out_of_order"] == 1
    rig.peer(0, TOW0 + 2000)  # 2 s in the future
    rig.step()
    assert rig.sm.counters["peer_implausible_time"] == 1
    assert rig.sm.peers[0] is good
    # and the next good state is trusted again
    rig.peer(0, TOW0 + 100, lat=LAT + 0.001 + 2.0 / M_PER_DEG)
    rig.step()
    assert rig.sm.peers[0].local.t > good.local.t


def test_a_garbage_first_state_never_locks_the_peer_out(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer(5, TOW0 - 300, lat=12.0, lon=-40.0)  # garbage, as the first frame ever
    rig.step()
    for k in range(2):
        rig.peer(5, TOW0 - 200 + 100 * k)
        rig.step()
    track = rig.sm.peers[5]
    assert track.geo.lat_deg == pytest.approx(LAT + 0.001, abs=1e-6)
    assert rig.sm.counters["peer_unconfirmed"] == 1  # the garbage, never trusted


def test_a_peer_that_really_moved_gets_its_track_restarted(rig: Rig) -> None:
    rig.telemetry()
    rig.step()
    rig.peer_pair(2, TOW0 - 300)
    rig.step()
    moved = LAT + 0.01  # 1.1 km away: a GPS that was wrong and recovered
    for tov in (TOW0 - 200, TOW0 - 150):
        rig.peer(2, tov, lat=moved)
        rig.step()
        assert rig.sm.peers[2].geo.lat_deg == pytest.approx(LAT + 0.001, abs=1e-6)
    rig.peer(2, TOW0 - 100, lat=moved)  # the third that agrees
    rig.step()
    assert rig.sm.peers[2].geo.lat_deg == pytest.approx(moved, abs=1e-6)
    assert rig.sm.track_events["peer_tracks_restarted"] == 1


def test_one_position_frame_is_one_state(rig: Rig) -> None:
    """A garbage position frame followed by several motion frames is one state, not several
    that agree with each other."""
    rig.telemetry()
    rig.step()
    pos, mot = rig.tx.peer_frame_names(6)
    rig.send(pos, {"Latitude": 10.0, "Longitude": 10.0})
    for k in range(4):
        rig.send(mot, {"TimeOfValidity": (TOW0 - 400 + 100 * k) % 65_536, "GroundSpeed": 20.0,
                       "Course": 45.0, "Altitude": 305.0})
        rig.step()
    assert 6 not in rig.sm.peers


def test_a_peer_that_keeps_failing_is_reported_once(rig: Rig,
                                                     caplog: pytest.LogCaptureFixture) -> None:
    rig.telemetry()
    rig.step()
    rig.peer_pair(4, TOW0 - 2000)
    rig.step()
    caplog.set_level("WARNING", logger="supervisor.state")
    for k in range(30):  # alternating far-away garbage: never two that agree
        rig.peer(4, TOW0 - 1900 + 50 * k, lat=LAT + (0.05 if k % 2 else -0.05))
        rig.step()
    assert rig.sm.failing_peers == {4}
    lines = [r.getMessage() for r in caplog.records if "peer 4" in r.getMessage()]
    assert len(lines) == 1 and "position jump 30" not in lines[0]
    assert "implausible" in lines[0] and "position jump" in lines[0]
    rig.peer(4, TOW0 - 1900 + 50 * 30, lat=LAT + 0.001 + 30.0 / M_PER_DEG)
    rig.step()
    assert rig.sm.failing_peers == frozenset()
    assert any("plausible again" in r.getMessage() for r in caplog.records)



def test_own_position_is_smoothed_and_its_geo_agrees(rig: Rig) -> None:
    """Noisy fixes, 10 Hz, flying east at the reported 21.5 m/s: the own position (local and
    geodetic, which is what the aircraft broadcasts) is the filtered one, well inside the
    fixes' noise (``supervisor.posfilter``)."""
    rng = random.Random(3)
    m_per_deg_lon = 111_320.0 * math.cos(math.radians(LAT))
    raw = filt = 0.0
    for k in range(100):
        east = 2.15 * k  # 21.5 m/s for 0.1 s; the first fix (the origin) is exact
        ne, nn = (rng.gauss(0.0, 3.0), rng.gauss(0.0, 3.0)) if k else (0.0, 0.0)
        rig.telemetry(lat=LAT + nn / 111_320.0, lon=LON + (east + ne) / m_per_deg_lon,
                      tow=TOW0 + 100 * k)
        rig.step()
        rig.t += 0.1
        own, frame = rig.sm.own, rig.sm.frame
        assert own is not None and frame is not None
        back = frame.to_local(own.geo)
        assert math.hypot(back.x - own.local.x, back.y - own.local.y) < 0.01
        if k >= 30:
            raw += ne ** 2 + nn ** 2
            filt += (own.local.x - east) ** 2 + own.local.y ** 2
    assert math.sqrt(filt / 70) < 0.35 * math.sqrt(raw / 70)
    assert sum(rig.sm.counters.values()) == 0
