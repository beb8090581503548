"""Sweeps over seeds and wind directions (``hil-bench compare --seeds --wind-from``)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil import sweep
from hil.scenario import load_scenario


def test_seeds_and_directions_parse_and_bad_ones_are_refused() -> None:
    assert sweep.parse_seeds("3", 7) == [7, 8, 9]
    assert sweep.parse_seeds("1,4,9", 7) == [1, 4, 9]
    assert sweep.parse_directions("4") == [0.0, 90.0, 180.0, 270.0]
    assert sweep.parse_directions("45,225") == [45.0, 225.0]
    for bad in ("0", "x", "1,y"):
        with pytest.raises(ValueError, match="--seeds"):
            sweep.parse_seeds(bad, 1)
    for bad in ("0", "400", "10,-5"):
        with pytest.raises(ValueError, match="--wind-from"):
            sweep.parse_directions(bad)


def test_wind_is_turned_to_blow_from_the_direction_asked_with_its_schedule() -> None:
    sc = load_scenario("gusty_long")  # from 240 deg, 6 m/s; changes to 200 deg, 8 m/s
    turned = sweep.with_wind_from(sc, 60.0)
    n, e, _ = turned.wind_ned
    assert math.hypot(n, e) == pytest.approx(6.0)
    assert math.degrees(math.atan2(-e, -n)) % 360.0 == pytest.approx(60.0)
    c = turned.wind_changes[0]
    assert math.hypot(c.north, c.east) == pytest.approx(8.0)
    assert math.degrees(math.atan2(-c.east, -c.north)) % 360.0 == pytest.approx(20.0)
    assert sweep.with_wind_from(load_scenario("v3"), 60.0) == load_scenario("v3")  # still air


def test_variants_cover_every_seed_direction_and_algorithm(tmp_path: Path) -> None:
    sc = load_scenario("wind_reversal")
    vs = sweep.variants(sc, [1, 2], [0.0, 90.0], ["thesis", "predictive"], tmp_path)
    assert len(vs) == 8 and len({v.out for v in vs}) == 8
    assert {(v.seed, v.wind_from, v.algorithm) for v in vs} == {
        (s, d, a) for s in (1, 2) for d in (0.0, 90.0) for a in ("thesis", "predictive")}
    assert all(v.scenario.seed == v.seed for v in vs)


def test_one_formation_is_timed_from_the_radio_coming_back(tmp_path: Path) -> None:
    sc = load_scenario("blackout_long")  # blackout 92-112 s
    v = sweep.Variant(sc, 1, None, "predictive", tmp_path)
    follower = {"role": "follower", "phases": {"straight": {"rms": 1.0}, "turn": {"rms": 2.0}},
                "slot_error_max": {"total": 3.0}, "formation_losses": 1}
    m = {"aircraft": {"2": follower}, "min_separation_m": 20.0,
         "min_separation_after_join_m": 21.0,
         "splits": {"episodes": 1, "list": [{"start_s": 107.0, "remerge_s": 9.0}]}}
    r = sweep.row(v, m)
    assert r["one_formation_after_s"] == pytest.approx(4.0)  # merged at 116 s
    m["splits"]["list"] = [{"start_s": 107.0, "remerge_s": None}]
    assert math.isinf(sweep.row(v, m)["one_formation_after_s"])
    text = sweep.table(sc, [sweep.row(v, m)])
    assert "never" in text and "predictive (worst)" in text


@pytest.mark.parametrize(("args", "message"), [
    (["--seeds", "x"], "--seeds 'x'"),
    (["--wind-from", "400"], "--wind-from '400'"),
    (["--seeds", "2", "--algorithms", "bogus"], "--algorithms 'bogus'"),
])
def test_bad_sweep_options_are_one_line_and_fly_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
        message: str) -> None:
    from hil.cli.main import main

    assert main(["compare", "v3", "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hil-bench compare: ") and message in err[0]
    assert not (tmp_path / "o").exists()
