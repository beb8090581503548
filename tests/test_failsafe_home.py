"""Failsafe manoeuvres from the mission and config, rally points, and a home that survives a
restart in the air."""

from __future__ import annotations

import math
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from supervisor import command as cmdlib
from supervisor.app import Supervisor
from supervisor.config import ConfigProblems, parse_config
from supervisor.home import HomeStore
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, LocalState, Mode, Module
from supervisor.navigation import loiter, return_home
from supervisor.navigation.mission import Mission, parse_mission
from supervisor.rules import Decision
from supervisor.state import StateManager

HOME = (45.27, 27.96, 300.0)
MISSION = {
    "version": 1, "name": "rally", "home": {"lat": HOME[0], "lon": HOME[1], "alt": HOME[2]},
    "loiter": {"radius": 150.0, "direction": "ccw"},
    "waypoints": [{"lat": 45.28, "lon": 27.96, "alt": 400.0}],
}


def _supervisor(stack: list[Any], *, mission: Mission | None = None,
                **sections: dict[str, Any]) -> Supervisor:
    raw: dict[str, Any] = {"aircraft": {"name": "a", "id": 1, "home": list(HOME)},
                           "can": {"interface": "virtual", "channel": uuid.uuid4().hex}}
    raw.update(sections)
    cfg = parse_config(raw, Path("<failsafe test>"))
    io = IOManager(Contract.load(), cfg.can, threaded=False)
    stack.append(io)
    sup = Supervisor(cfg, io, mission=mission)
    stack.append(sup)
    return sup


@pytest.fixture
def stack() -> Iterator[list[Any]]:
    objs: list[Any] = []
    yield objs
    for o in reversed(objs):
        o.shutdown()


def _fly(sup: Supervisor, action: str, own: LocalState) -> cmdlib.Command:
    d = Decision(Module.FAILSAFE, Mode.FAILSAFE, True, action=action)
    return sup._command(d, {}, own, None)


EAST = LocalState(0.0, 0.0, 320.0, 20.0, math.radians(90.0), 0.0, 0.0)


def test_loiter_takes_radius_and_direction_from_the_mission(stack: list[Any]) -> None:
    sup = _supervisor(stack, mission=parse_mission(MISSION, "<m>"))
    _fly(sup, "loiter", EAST)  # the centre: where the loiter began
    later = LocalState(300.0, 0.0, 318.0, 20.0, math.radians(90.0), 0.0, 1.0)
    lim = sup.config.limits
    want = loiter(later, (0.0, 0.0), 150.0, -1, 320.0, lim.cruise_speed, lim)
    assert _fly(sup, "loiter", later) == cmdlib.from_proposal(want)  # was 80 m, cw


def test_config_failsafe_overrides_the_mission_and_sets_the_altitude(
        stack: list[Any]) -> None:
    sup = _supervisor(stack, mission=parse_mission(MISSION, "<m>"),
                      failsafe={"loiter_radius_m": 200.0, "loiter_direction": "cw",
                                "altitude_m": 350.0})
    _fly(sup, "loiter", EAST)
    later = LocalState(300.0, 0.0, 318.0, 20.0, math.radians(90.0), 0.0, 1.0)
    lim = sup.config.limits
    cmd = _fly(sup, "loiter", later)
    assert cmd == cmdlib.from_proposal(loiter(later, (0.0, 0.0), 200.0, 1, 350.0,
                                              lim.cruise_speed, lim))
    assert cmd.altitude == 350.0


def test_failsafe_altitude_is_held_from_its_start(stack: list[Any]) -> None:
    """Without a configured altitude the loiter holds the altitude it began at (it used to
    take the current one every tick, so a sinking aircraft chased its own sink)."""
    sup = _supervisor(stack)
    _fly(sup, "loiter", EAST)
    sinking = LocalState(100.0, 0.0, 290.0, 20.0, math.radians(90.0), -2.0, 5.0)
    assert _fly(sup, "loiter", sinking).altitude == 320.0


def test_return_home_goes_to_the_nearest_rally_point(stack: list[Any]) -> None:
    m = parse_mission(MISSION, "<m>")
    near, far = (45.30, 27.96, 420.0), (45.24, 27.96, 380.0)
    m = Mission(**{**m.__dict__, "rally_points": (far, near)})
    sup = _supervisor(stack, mission=m)
    sup._frame_ready()
    frame = sup.state.frame
    assert frame is not None
    e, n, _ = frame.to_enu(*near)
    own = LocalState(0.0, 3000.0, 400.0, 20.0, 0.0, 0.0, 0.0)  # 3 km north of home
    lim = sup.config.limits
    want = return_home(own, (float(e), float(n)), 420.0, lim.cruise_speed, 150.0, -1, lim)
    assert _fly(sup, "return_home", own) == cmdlib.from_proposal(want)


def test_return_home_without_rally_points_goes_home(stack: list[Any]) -> None:
    sup = _supervisor(stack, mission=parse_mission(MISSION, "<m>"))
    sup._frame_ready()
    own = LocalState(0.0, 3000.0, 400.0, 20.0, 0.0, 0.0, 0.0)
    lim = sup.config.limits
    want = return_home(own, (0.0, 0.0), 400.0, lim.cruise_speed, 150.0, -1, lim)
    assert _fly(sup, "return_home", own) == cmdlib.from_proposal(want)


@pytest.mark.parametrize(("value", "key"), [
    ('{ loiter_direction = "left" }', "failsafe.loiter_direction"),
    ("{ loiter_radius_m = 5.0 }", "failsafe.loiter_radius_m"),
    ("{ altitude_m = true }", "failsafe.altitude_m"),
])
def test_bad_failsafe_keys_are_named(value: str, key: str) -> None:
    import tomllib

    data = tomllib.loads(f'[aircraft]\nname = "a"\nid = 1\n[failsafe]\n'
                        f'{value.strip("{} ").replace(", ", chr(10))}\n')
    with pytest.raises(ConfigProblems) as ei:
        parse_config(data, Path("cfg.toml"))
    assert any(p.startswith(f"cfg.toml: {key}") for p in ei.value.problems), ei.value.problems


# -- home across restarts ------------------------------------------------------------------

class Autopilot:
    """An autopilot's four telemetry frames on a virtual bus, and a state manager on it."""

    def __init__(self, store: HomeStore | None) -> None:
        channel = uuid.uuid4().hex
        self.tx = Contract.load()
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.io = IOManager(Contract.load(), parse_config(
            {"aircraft": {"name": "a", "id": 1}, "can": {"interface": "virtual",
                                                         "channel": channel}},
            Path("<ap>")).can, clock=lambda: 1.0, threaded=False)
        assert self.io.start()
        self.sm = StateManager(self.io, 1, AircraftLimits(), None, home_store=store)

    def fix(self, lat: float, lon: float, *, armed: bool) -> None:
        frames = {
            "AP_Position": {"Latitude": lat, "Longitude": lon},
            "AP_Kinematics": {"Altitude": 300.0, "GroundSpeed": 20.0, "Course": 0.0,
                              "VerticalSpeed": 0.0},
            "AP_Attitude": {"Airspeed": 20.0, "TrueHeading": 0.0, "Pitch": 0.0, "Roll": 0.0},
            "AP_Status": {"BatteryVoltage": 12.3, "BatteryPercent": 80, "Armed": int(armed),
                          "GpsFix": 3, "AutopilotMode": 3, "GpsTimeOfWeek": 1000},
        }
        for name, values in frames.items():
            fid, data = self.tx.encode(name, values)
            self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        self.io.poll()
        self.sm.update(1.0)

    def close(self) -> None:
        self.io.shutdown()
        self.bus.shutdown()


def _origin(store: HomeStore | None, lat: float, lon: float, *, armed: bool
            ) -> tuple[float, float]:
    ap = Autopilot(store)
    try:
        ap.fix(lat, lon, armed=armed)
        assert ap.sm.frame is not None
        return ap.sm.frame.lat0_deg, ap.sm.frame.lon0_deg
    finally:
        ap.close()


def test_a_restart_in_the_air_keeps_the_home_of_the_first_start(tmp_path: Path) -> None:
    store = HomeStore(tmp_path)
    assert _origin(store, 45.27, 27.96, armed=False) == pytest.approx((45.27, 27.96))
    # restarted 2 km north, autopilot armed: home is still where the flight began
    assert _origin(HomeStore(tmp_path), 45.288, 27.96, armed=True) == pytest.approx(
        (45.27, 27.96))
    # without the store, the restart point became home (the bug)
    assert _origin(None, 45.288, 27.96, armed=True) == pytest.approx((45.288, 27.96))


def test_disarmed_start_takes_a_new_home(tmp_path: Path) -> None:
    _origin(HomeStore(tmp_path), 45.27, 27.96, armed=False)
    assert _origin(HomeStore(tmp_path), 45.30, 27.90, armed=False) == pytest.approx(
        (45.30, 27.90))
    assert HomeStore(tmp_path).load() == pytest.approx((45.30, 27.90, 300.0))


def test_a_broken_home_file_is_not_trusted(tmp_path: Path) -> None:
    (tmp_path / "home.json").write_text("{not json")
    store = HomeStore(tmp_path)
    assert _origin(store, 45.288, 27.96, armed=True) == pytest.approx((45.288, 27.96))
    assert store.counters["home_unreadable"] == 1


def test_no_home_at_all_is_refused_at_check(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    from supervisor.cli.main import main

    cfg = tmp_path / "s.toml"
    cfg.write_text('[aircraft]\nname = "a"\nid = 1\n[can]\ninterface = "virtual"\n')
    assert main(["check", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"{cfg}: aircraft.home: no home"), err
    (tmp_path / "state").mkdir()
    cfg.write_text(cfg.read_text() + '[state]\ndir = "state"\n')
    assert main(["check", "--config", str(cfg)]) == 0
