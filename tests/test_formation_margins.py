"""``supervisor formation check`` against the flight conditions: spacing, slot error, spheres."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.formation.margins import Conditions, check_margins, expected_slot_error
from supervisor.formation.templates import make_formation

STRESS = Conditions(latency_s=1.5, jitter_s=0.3, rate_hz=5.0, wind_mps=0.0, gps_sigma_m=1.5)


def v3(spacing: float):
    return make_formation("v", 3, spacing, personal_space=20.0, emergency_space=10.0)


def test_slot_error_envelope_covers_the_bench_maxima() -> None:
    # the bench's measured maxima (module docstring) lie inside the envelope
    assert expected_slot_error(Conditions(0.1, 0.05)) >= 5.8
    assert expected_slot_error(Conditions(3.0)) >= 12.1
    assert expected_slot_error(Conditions(0.1, wind_mps=8.0)) >= 12.8
    assert expected_slot_error(Conditions(1.5, 0.3, wind_mps=8.0)) >= 11.1


def test_the_shipped_spacing_is_fine_in_stress() -> None:
    r = check_margins(v3(40.0), STRESS)
    assert not r.refused and not r.warned and r.lines() == []


def test_close_spacing_is_warned_in_calm_and_refused_under_link_stress() -> None:
    calm = check_margins(v3(25.0), Conditions(0.1, 0.05))
    assert not calm.refused
    assert {(p.a, p.b) for p in calm.warned} == {("1", "2"), ("1", "3")}
    stressed = check_margins(v3(25.0), STRESS)
    assert {(p.a, p.b) for p in stressed.refused} == {("1", "2"), ("1", "3")}
    line = stressed.lines()[0]
    # the numbers are explained: distance, closest approach, the spheres and the margin
    assert "slots 25.0 m apart" in line and "emergency space (10 m + 2.9 m age margin" in line
    assert "cannot be flown safely" in line
    # the spacing the line asks for is enough
    need = int(line.split("need at least ")[1].split(" m")[0])
    assert not check_margins(v3(float(need)), STRESS).refused


def test_a_leader_has_no_slot_error_and_two_followers_add_in_quadrature() -> None:
    r = check_margins(v3(40.0), STRESS)
    e = r.slot_error
    pairs = {(p.a, p.b): p for p in r.pairs}
    assert pairs[("1", "2")].closest == pytest.approx(40.0 - e)
    assert pairs[("2", "3")].closest == pytest.approx(pairs[("2", "3")].nominal - math.sqrt(2) * e)


def test_bad_conditions_raise() -> None:
    with pytest.raises(ValueError):
        check_margins(v3(40.0), Conditions(latency_s=-1.0))
    with pytest.raises(ValueError):
        check_margins(v3(40.0), Conditions(rate_hz=0.0))
    with pytest.raises(ValueError):
        check_margins(v3(40.0), Conditions(wind_mps=math.nan))


def test_cli_check_warns_refuses_and_exits_2(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "v25.json"
    f.write_text(v3(25.0).to_json())
    assert main(["formation", "check", str(f)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f"{f}: ok (v_3, 3 drones, 2 warning(s))"
    assert all(line.startswith(f"{f}: warning: ") for line in out[:-1])
    assert main(["formation", "check", str(f), "--latency", "1.5", "--jitter", "0.3",
                 "--gps-sigma", "1.5"]) == 2
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith(f"{f}: refused (v_3: 2 pair(s) may come inside emergency space")
    assert main(["formation", "check", str(f), "--latency", "-1"]) == 2
    assert "bad flight conditions" in capsys.readouterr().err


def test_the_bench_refuses_before_flight_what_formation_check_refuses() -> None:
    from hil.preflight import check_flyable
    from hil.scenario import parse_scenario
    from supervisor.errors import ScenarioError

    def scenario(latency: float, gps: float) -> dict:
        return {
            "name": "close", "duration_s": 60,
            "formation": {"template": "v", "count": 3, "spacing": 25.0,
                          "personal_space": 20.0, "emergency_space": 10.0},
            "leader": {"legs": [{"heading_deg": 45.0, "duration_s": 60.0}]},
            "link": {"latency_s": latency, "jitter_s": 0.3, "loss": 0.3},
            "wind": {"east": 3.0, "turbulence": 1.5},
            "faults": [{"kind": "gps_noise", "at_s": 0.0, "value": gps}],
        }

    # the close formation under link stress: 1.5 s, jitter, loss, 1.5 m GPS noise
    with pytest.raises(ScenarioError) as exc:
        check_flyable(parse_scenario(scenario(1.5, 1.5), "close.toml"))
    lines = str(exc.value).splitlines()
    assert len(lines) == 2
    assert all(line.startswith("close.toml: formation.spacing: refused in this scenario's "
                               "link, wind and GPS error: 1 and ") for line in lines)
    # the shipped close_link_stress conditions (1 s, 0.5 m GPS noise) are flown
    check_flyable(parse_scenario(scenario(1.0, 0.5), "close.toml"))
