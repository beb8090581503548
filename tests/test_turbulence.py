"""The bench's shared turbulence field: the intensity and length scales of MIL-F-8785C's
low-altitude model, the correlation of one field between two points, frozen in the air."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.scenario import load_scenario
from hil.turbulence import TurbulenceField, milspec_low_altitude, w20_for
from hil.weather import WindField


def test_milspec_low_altitude_numbers_at_300_m_in_an_8_m_s_wind() -> None:
    sh, sw, lh, lw = milspec_low_altitude(w20_for(1.0, 8.0), 300.0)
    assert sw == pytest.approx(0.8)  # 0.1 W20
    assert sh == pytest.approx(0.8 / (0.177 + 0.000823 * 300 / 0.3048) ** 0.4)
    assert lh == pytest.approx(300.0 / (0.177 + 0.000823 * 300 / 0.3048) ** 1.2, rel=1e-6)
    assert lw == pytest.approx(150.0)
    # a light wind: the severity's floor (light: 15 kt at 20 ft)
    assert w20_for(1.0, 1.0) == pytest.approx(7.5 * 0.514444)
    with pytest.raises(ValueError, match="severity"):
        w20_for(8.0, 1.0)


def test_one_field_is_correlated_over_its_length_scale_and_has_its_intensity() -> None:
    # over many fields (seeds): the variance is sigma^2 and the correlation exp(-r / L)
    for r in (40.0, 300.0):
        a, b = [], []
        for seed in range(300):
            f = TurbulenceField(1.0, 0.5, 300.0, 150.0, seed)
            a.append(f.at(0.0, 0.0))
            b.append(f.at(r, 0.0))
        x, y = np.array(a), np.array(b)
        assert x[:, 0].std() == pytest.approx(1.0, rel=0.15)
        assert x[:, 2].std() == pytest.approx(0.5, rel=0.15)
        for comp, length in ((0, 300.0), (1, 300.0), (2, 150.0)):
            rho = np.corrcoef(x[:, comp], y[:, comp])[0, 1]
            assert rho == pytest.approx(math.exp(-r / length), abs=0.12), (r, comp)


def test_the_field_is_frozen_in_the_air_and_drifts_with_the_wind() -> None:
    f = TurbulenceField(1.0, 1.0, 300.0, 150.0, 3)
    here = f.at(100.0, 50.0)
    assert f.at(100.0, 50.0) == here  # deterministic
    g = TurbulenceField(1.0, 1.0, 300.0, 150.0, 3)
    assert g.at(100.0, 50.0) == here  # the same seed, the same field
    # 10 s of 8 m/s wind toward the east: the air that was at (100, 50) is at (180, 50)
    f.drift(10.0, 0.0, 8.0)
    assert f.at(180.0, 50.0) == pytest.approx(here)
    assert f.at(100.0, 50.0) != pytest.approx(here)
    f.drift(5.0, 0.0, 8.0)  # time does not go back
    assert f.at(180.0, 50.0) == pytest.approx(here)
    with pytest.raises(ValueError, match="length_h"):
        TurbulenceField(1.0, 1.0, 0.0, 150.0, 1)


def test_wind_field_gives_each_position_its_own_turbulence_only_with_the_field_model() -> None:
    sc = load_scenario("crosswind_turns")
    assert sc.turbulence > 0.0 and sc.turbulence_model == "field"
    wind = WindField(sc)
    assert wind.turbulence is not None
    a = wind.turbulence_at(10.0, 0.0, 0.0)
    b = wind.turbulence_at(10.0, 500.0, 0.0)
    assert a != b and a != (0.0, 0.0, 0.0)
    # JSBSim's own turbulence: none from the bench (JSBSim adds its own), the same wind
    # everywhere
    js = WindField(sc.with_(turbulence_model="jsbsim"))
    assert js.turbulence is None
    assert js.turbulence_at(10.0, 0.0, 0.0) == js.turbulence_at(10.0, 500.0, 0.0) == (
        0.0, 0.0, 0.0)
