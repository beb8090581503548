"""WGS84 LLA <-> ECEF <-> local ENU (supervisor.geodesy) against published values and round trips.

The reference values come from outside this repository so the tests cannot pass merely by
agreeing with the implementation: the WGS84 defining constants (a = 6378137 m,
1/f = 298.257223563, hence b = 6356752.314245 m) and the worked examples printed in
GeographicLib's ``CartConvert(1)`` manual page (values printed to 1 cm).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.geodesy import LocalFrame, ecef_to_lla, lla_to_ecef, shifted
from supervisor.model import GeoState, LocalState

A = 6378137.0  # WGS84 semi-major axis (m), defining constant
F = 1.0 / 298.257223563  # WGS84 flattening, defining constant
B = A * (1.0 - F)  # semi-minor axis, 6356752.314245 m
MM = 1e-3

lat_st = st.floats(-90.0, 90.0, allow_nan=False)
lon_st = st.floats(-180.0, 180.0, allow_nan=False)
alt_st = st.floats(-500.0, 10_000.0, allow_nan=False)
# Formation-scale offsets (and then some): +-50 km horizontally, +-3 km vertically.
east_st = st.floats(-50_000.0, 50_000.0, allow_nan=False)
up_st = st.floats(-3_000.0, 3_000.0, allow_nan=False)


def _ecef_distance(p: tuple[float, ...], q: tuple[float, ...]) -> float:
    return math.dist(p, q)


# ---------------------------------------------------------------------------------------------
# Known reference points


@pytest.mark.parametrize(
    ("lat", "lon", "alt", "xyz"),
    [
        (0.0, 0.0, 0.0, (A, 0.0, 0.0)),
        (0.0, 90.0, 0.0, (0.0, A, 0.0)),
        (0.0, -90.0, 0.0, (0.0, -A, 0.0)),
        (0.0, 180.0, 0.0, (-A, 0.0, 0.0)),
        (90.0, 0.0, 0.0, (0.0, 0.0, B)),
        (-90.0, 0.0, 0.0, (0.0, 0.0, -B)),
        (90.0, 0.0, 1000.0, (0.0, 0.0, B + 1000.0)),
        (0.0, 0.0, 1000.0, (A + 1000.0, 0.0, 0.0)),
    ],
)
def test_lla_to_ecef_axis_points(lat: float, lon: float, alt: float,
                                 xyz: tuple[float, float, float]) -> None:
    got = tuple(float(v) for v in lla_to_ecef(lat, lon, alt))
    assert got == pytest.approx(xyz, abs=MM)


def test_semi_minor_axis_matches_published_value() -> None:
    # b is published as 6356752.3142 m; the pole must lie exactly there.
    _, _, z = lla_to_ecef(90.0, 0.0, 0.0)
    assert float(z) == pytest.approx(6356752.3142, abs=1e-4)


def test_lla_to_ecef_geographiclib_worked_example() -> None:
    # CartConvert(1): echo 33.3 44.4 6000 | CartConvert -> 3816209.60 3737108.55 3485109.57
    x, y, z = lla_to_ecef(33.3, 44.4, 6000.0)
    assert (float(x), float(y), float(z)) == pytest.approx(
        (3816209.60, 3737108.55, 3485109.57), abs=0.006
    )


def test_ecef_to_lla_geographiclib_worked_example() -> None:
    lat, lon, alt = ecef_to_lla(3816209.60, 3737108.55, 3485109.57)
    assert float(lat) == pytest.approx(33.3, abs=1e-7)
    assert float(lon) == pytest.approx(44.4, abs=1e-7)
    assert float(alt) == pytest.approx(6000.0, abs=0.01)


@pytest.mark.parametrize(
    ("xyz", "lla"),
    [
        ((A, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((0.0, A + 50.0, 0.0), (0.0, 90.0, 50.0)),
        ((0.0, 0.0, B + 250.0), (90.0, None, 250.0)),
        ((0.0, 0.0, -B), (-90.0, None, 0.0)),
    ],
)
def test_ecef_to_lla_axis_points(xyz: tuple[float, float, float],
                                 lla: tuple[float, float | None, float]) -> None:
    lat, lon, alt = (float(v) for v in ecef_to_lla(*xyz))
    assert lat == pytest.approx(lla[0], abs=1e-9)
    if lla[1] is not None:  # the longitude of a pole is arbitrary
        assert lon == pytest.approx(lla[1], abs=1e-9)
    assert alt == pytest.approx(lla[2], abs=MM)


def test_local_frame_geographiclib_worked_example() -> None:
    # CartConvert(1): echo 33.3 44.4 6000 | CartConvert -l 33 44 20 -> 37288.97 33374.29 5783.64
    frame = LocalFrame(33.0, 44.0, 20.0)
    e, n, u = frame.to_enu(33.3, 44.4, 6000.0)
    assert (float(e), float(n), float(u)) == pytest.approx((37288.97, 33374.29, 5783.64),
                                                           abs=0.01)
    lat, lon, alt = frame.to_lla(37288.97, 33374.29, 5783.64)
    assert (float(lat), float(lon)) == pytest.approx((33.3, 44.4), abs=1e-6)
    assert float(alt) == pytest.approx(6000.0, abs=0.02)


def test_enu_axes_point_east_north_up() -> None:
    frame = LocalFrame(47.0, 8.0, 400.0)
    lat, lon, alt = (float(v) for v in frame.to_lla(0.0, 100.0, 0.0))
    assert lat > 47.0 and lon == pytest.approx(8.0, abs=1e-12)
    lat, lon, alt = (float(v) for v in frame.to_lla(100.0, 0.0, 0.0))
    assert lon > 8.0 and lat == pytest.approx(47.0, abs=1e-5)
    # 100 m along the tangent plane: the ellipsoid drops away by ~0.8 mm only.
    assert alt == pytest.approx(400.0, abs=2e-3)
    lat, lon, alt = (float(v) for v in frame.to_lla(0.0, 0.0, 30.0))
    assert (lat, lon, alt) == pytest.approx((47.0, 8.0, 430.0), abs=1e-9)
    # One arc-minute of latitude is about 1852 m (the nautical mile) at 47 deg.
    e, n, _ = frame.to_enu(47.0 + 1.0 / 60.0, 8.0, 400.0)
    assert float(e) == pytest.approx(0.0, abs=MM)
    assert float(n) == pytest.approx(1853.0, abs=3.0)


def test_origin_maps_to_zero() -> None:
    frame = LocalFrame(-33.9, 151.2, 12.0)
    assert tuple(float(v) for v in frame.to_enu(-33.9, 151.2, 12.0)) == pytest.approx(
        (0.0, 0.0, 0.0), abs=1e-6
    )


def test_east_across_the_dateline_is_continuous() -> None:
    frame = LocalFrame(10.0, 179.999)
    lat, lon, _ = (float(v) for v in frame.to_lla(500.0, 0.0, 0.0))
    assert -180.0 <= lon < -179.99  # wrapped, not 180.003
    e, n, _ = frame.to_enu(lat, lon, 0.0)
    assert (float(e), float(n)) == pytest.approx((500.0, 0.0), abs=MM)
    # The point on the other side of the dateline is ~ 2 * 0.001 deg of longitude east.
    e, _, _ = frame.to_enu(10.0, -179.999, 0.0)
    expected = 2 * 0.001 * math.pi / 180.0 * A * math.cos(math.radians(10.0))
    assert float(e) == pytest.approx(expected, rel=5e-3)


# ---------------------------------------------------------------------------------------------
# Round trips


@settings(max_examples=300, deadline=None)
@given(lat_st, lon_st, alt_st)
def test_lla_ecef_round_trip_to_a_millimetre(lat: float, lon: float, alt: float) -> None:
    p = tuple(float(v) for v in lla_to_ecef(lat, lon, alt))
    lat2, lon2, alt2 = (float(v) for v in ecef_to_lla(*p))
    assert -90.0 <= lat2 <= 90.0 and -180.0 <= lon2 <= 180.0
    assert alt2 == pytest.approx(alt, abs=MM)
    q = tuple(float(v) for v in lla_to_ecef(lat2, lon2, alt2))
    assert _ecef_distance(p, q) < MM  # compared in metres: the pole's longitude is arbitrary


@settings(max_examples=300, deadline=None)
@given(lat_st, lon_st, alt_st, east_st, east_st, up_st)
def test_enu_round_trip_to_a_millimetre(lat0: float, lon0: float, alt0: float,
                                        e: float, n: float, u: float) -> None:
    frame = LocalFrame(lat0, lon0, alt0)
    lat, lon, alt = frame.to_lla(e, n, u)
    assert -90.0 <= float(lat) <= 90.0 and -180.0 <= float(lon) <= 180.0
    e2, n2, u2 = frame.to_enu(lat, lon, alt)
    assert math.dist((e, n, u), (float(e2), float(n2), float(u2))) < MM


@settings(max_examples=100, deadline=None)
@given(st.floats(89.0, 90.0), lon_st, st.floats(-89.0, 89.0), east_st, east_st)
def test_enu_round_trip_near_the_poles(lat0: float, lon0: float, bearing: float,
                                       e: float, n: float) -> None:
    for sign in (1.0, -1.0):
        frame = LocalFrame(sign * lat0, lon0, 100.0)
        lat, lon, alt = frame.to_lla(e, n, 50.0)
        e2, n2, u2 = frame.to_enu(lat, lon, alt)
        assert math.dist((e, n, 50.0), (float(e2), float(n2), float(u2))) < MM


@settings(max_examples=100, deadline=None)
@given(lat_st, st.floats(179.0, 180.0) | st.floats(-180.0, -179.0), east_st, east_st)
def test_enu_round_trip_near_the_dateline(lat0: float, lon0: float, e: float, n: float) -> None:
    frame = LocalFrame(lat0, lon0, 0.0)
    lat, lon, alt = frame.to_lla(e, n, 0.0)
    e2, n2, u2 = frame.to_enu(lat, lon, alt)
    assert math.dist((e, n, 0.0), (float(e2), float(n2), float(u2))) < MM


@settings(max_examples=100, deadline=None)
@given(lat_st, lon_st, east_st, east_st, up_st)
def test_enu_distance_matches_ecef_distance(lat0: float, lon0: float, e: float, n: float,
                                            u: float) -> None:
    # ENU is a rotation + translation of ECEF: it preserves distances exactly.
    frame = LocalFrame(lat0, lon0, 0.0)
    lat, lon, alt = frame.to_lla(e, n, u)
    p = tuple(float(v) for v in lla_to_ecef(lat, lon, alt))
    o = tuple(float(v) for v in lla_to_ecef(lat0, lon0, 0.0))
    assert _ecef_distance(p, o) == pytest.approx(math.sqrt(e * e + n * n + u * u), abs=MM)


# ---------------------------------------------------------------------------------------------
# Vectorised use


def test_arrays_broadcast_and_match_scalars() -> None:
    rng = np.random.default_rng(1234)
    frame = LocalFrame(45.5, -73.6, 30.0)
    east = rng.uniform(-5000, 5000, 200)
    north = rng.uniform(-5000, 5000, 200)
    up = rng.uniform(-100, 300, 200)
    lat, lon, alt = frame.to_lla(east, north, up)
    assert np.shape(lat) == (200,) and np.shape(lon) == (200,) and np.shape(alt) == (200,)
    lat, lon, alt = np.asarray(lat), np.asarray(lon), np.asarray(alt)
    for i in (0, 57, 199):
        s = frame.to_lla(float(east[i]), float(north[i]), float(up[i]))
        assert (float(lat[i]), float(lon[i]), float(alt[i])) == pytest.approx(
            tuple(float(v) for v in s), abs=1e-9
        )
    e2, n2, u2 = frame.to_enu(lat, lon, alt)
    err = np.sqrt((e2 - east) ** 2 + (n2 - north) ** 2 + (u2 - up) ** 2)
    assert float(np.max(err)) < MM
    x, y, z = lla_to_ecef(lat, lon, alt)
    lat3, lon3, alt3 = ecef_to_lla(x, y, z)
    assert np.allclose(lat3, lat, atol=1e-9) and np.allclose(lon3, lon, atol=1e-9)
    assert float(np.max(np.abs(alt3 - alt))) < MM


def test_scalar_broadcast_against_array() -> None:
    frame = LocalFrame(0.0, 0.0)
    # pymap3d alone raises IndexError here (a scalar next to an array); the module broadcasts.
    for args in ((np.array([0.0, 10.0, 20.0]), 0.0, 0.0), (0.0, np.array([0.0, 10.0, 20.0]), 0.0),
                 (0.0, 0.0, np.array([0.0, 10.0, 20.0]))):
        lat, lon, alt = (np.asarray(v) for v in frame.to_lla(*args))
        assert lat.shape == lon.shape == alt.shape == (3,)
        e, n, u = (np.asarray(v) for v in frame.to_enu(lat, lon, alt))
        assert np.allclose(np.stack([e, n, u]), np.stack(np.broadcast_arrays(*args)), atol=MM)
    lon = np.asarray(frame.to_lla(np.array([0.0, 10.0, 20.0]), 0.0, 0.0)[1])
    assert float(lon[0]) == 0.0 and float(lon[2]) > float(lon[1]) > 0.0
    lat, _, alt = (np.asarray(v) for v in ecef_to_lla(np.array([A, A + 10.0]), 0.0, 0.0))
    assert np.allclose(lat, 0.0) and np.allclose(alt, [0.0, 10.0], atol=MM)


# ---------------------------------------------------------------------------------------------
# States and validation


def test_states_round_trip_through_the_frame() -> None:
    frame = LocalFrame(44.43, 26.10, 80.0)  # Bucharest, near the thesis's test site
    geo = GeoState(44.431, 26.102, 180.0, 21.0, 1.2, -0.5, 12.5)
    local = frame.to_local(geo, turn_rate=0.05)
    assert isinstance(local, LocalState)
    assert local.x > 0.0 and local.y > 0.0 and local.z == pytest.approx(100.0, abs=0.1)
    assert (local.ground_speed, local.course, local.vertical_speed, local.t, local.turn_rate) == (
        21.0, 1.2, -0.5, 12.5, 0.05)
    back = frame.to_geo(local)
    assert back.lat_deg == pytest.approx(geo.lat_deg, abs=1e-10)
    assert back.lon_deg == pytest.approx(geo.lon_deg, abs=1e-10)
    assert back.alt_m == pytest.approx(geo.alt_m, abs=MM)
    assert (back.ground_speed, back.course, back.vertical_speed, back.t_valid) == (
        21.0, 1.2, -0.5, 12.5)


@pytest.mark.parametrize(
    ("lat", "lon", "alt", "word"),
    [
        (90.5, 0.0, 0.0, "latitude"),
        (-91.0, 0.0, 0.0, "latitude"),
        (math.nan, 0.0, 0.0, "latitude"),
        (0.0, 180.5, 0.0, "longitude"),
        (0.0, math.inf, 0.0, "longitude"),
        (0.0, 0.0, math.nan, "altitude"),
        (0.0, 0.0, -math.inf, "altitude"),
    ],
)
def test_frame_rejects_bad_reference(lat: float, lon: float, alt: float, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        LocalFrame(lat, lon, alt)


@pytest.mark.parametrize("lat", [-70.0, 0.0, 45.27, 80.0])
def test_shifted_moves_a_fix_by_metres_as_the_local_frame_measures_them(lat: float) -> None:
    frame = LocalFrame(lat, 27.96, 300.0)
    geo = GeoState(lat, 27.96, 300.0, 20.0, 1.0, 0.0, 5.0)
    moved = shifted(geo, 25.0, -30.0)
    e, n, _ = frame.to_enu(moved.lat_deg, moved.lon_deg, moved.alt_m)
    assert float(e) == pytest.approx(25.0, abs=1e-3)
    assert float(n) == pytest.approx(-30.0, abs=1e-3)
    assert (moved.alt_m, moved.ground_speed, moved.course, moved.t_valid) == (300.0, 20.0, 1.0,
                                                                              5.0)


def test_scalar_path_matches_pymap3d_on_random_points() -> None:
    """The one-point path (Python floats, math's trigonometry) against pymap3d's own
    ``geodetic2enu`` on random frames and points: under a micrometre (on this project's
    platforms the very same bits), and plain floats out."""
    import random

    import pymap3d

    rng = random.Random(14)
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    for _ in range(2000):
        frame = LocalFrame(rng.uniform(-89.0, 89.0), rng.uniform(-180.0, 180.0),
                           rng.uniform(-100.0, 3000.0))
        lat = min(90.0, max(-90.0, frame.lat0_deg + rng.uniform(-0.5, 0.5)))
        lon = frame.lon0_deg + rng.uniform(-0.5, 0.5)
        alt = rng.uniform(-100.0, 5000.0)
        got = frame.to_enu(lat, lon, alt)
        want = pymap3d.geodetic2enu(lat, lon, alt, frame.lat0_deg, frame.lon0_deg,
                                    frame.alt0_m, ell=ell, deg=True)
        assert all(type(v) is float for v in got)
        assert max(abs(g - float(w)) for g, w in zip(got, want, strict=True)) < 1e-6
