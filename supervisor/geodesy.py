"""WGS84 geodesy: LLA <-> ECEF <-> local ENU, via pymap3d.

All formation geometry is done in a local East-North-Up frame around a reference point
(the thesis decided left/right from ECEF x/y, which is only right near its test site). The
conversions are pymap3d's (well kept, exact to well under a millimetre at formation ranges);
this module only fixes the conventions (degrees at the edge, metres inside) and vectorises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pymap3d

from supervisor.model import GeoState, LocalState

_ELL = pymap3d.Ellipsoid.from_name("wgs84")
# pymap3d's geodetic2ecef terms, as it computes them
_A = _ELL.semimajor_axis
_B = _ELL.semiminor_axis
_A2 = _ELL.semimajor_axis**2
_B_OVER_A2 = (_ELL.semiminor_axis / _ELL.semimajor_axis) ** 2
_E2 = 1.0 - _B_OVER_A2  # first eccentricity squared
# The scalar path's functions. math's sin, cos and radians give the very bits numpy's give
# on a float64 (checked on this project's platforms by tests/test_geodesy.py), at a twentieth
# of the cost of a numpy call on one number; hypot stays numpy's (libm's): math.hypot uses
# its own algorithm and differs from it in the last bit for about one pair in 200.
_radians, _cos, _sin, _hypot = math.radians, math.cos, math.sin, np.hypot

FloatOrArray = float | npt.NDArray[np.float64]


def _broadcast(a: FloatOrArray, b: FloatOrArray, c: FloatOrArray
               ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """Give mixed scalar/array inputs one common shape.

    pymap3d's ``ecef2geodetic`` (used by ``ecef2geodetic`` and ``enu2geodetic``) indexes its
    inputs with a mask built from another input, so a scalar next to an array raises
    ``IndexError``; broadcasting first makes "arrays broadcast" true. All-scalar input is
    passed through untouched.
    """
    if np.ndim(a) == 0 and np.ndim(b) == 0 and np.ndim(c) == 0:
        return a, b, c
    x, y, z = np.broadcast_arrays(np.asarray(a, dtype=np.float64),
                                  np.asarray(b, dtype=np.float64),
                                  np.asarray(c, dtype=np.float64))
    return x, y, z


def lla_to_ecef(lat_deg: FloatOrArray, lon_deg: FloatOrArray, alt_m: FloatOrArray
                ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """Geodetic WGS84 (degrees, metres above the ellipsoid) to ECEF metres."""
    return pymap3d.geodetic2ecef(lat_deg, lon_deg, alt_m, ell=_ELL, deg=True)


def ecef_to_lla(x: FloatOrArray, y: FloatOrArray, z: FloatOrArray
                ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
    """ECEF metres to geodetic WGS84 (degrees, metres); arrays broadcast."""
    x, y, z = _broadcast(x, y, z)
    return pymap3d.ecef2geodetic(x, y, z, ell=_ELL, deg=True)


def shifted(geo: GeoState, east: float, north: float) -> GeoState:
    """``geo`` moved by a few metres east and north, along the meridian and prime-vertical
    radii of curvature at its latitude and height (exact to well under a millimetre over
    tens of metres): the own position filter's correction, without a round trip through the
    local frame."""
    s = math.sin(math.radians(geo.lat_deg))
    w = math.sqrt(1.0 - _E2 * s * s)
    h = geo.alt_m  # the radii at the fix's height, not on the ellipsoid (0.15 mm in 3 m at 300 m)
    meridian, normal = _A * (1.0 - _E2) / (w * w * w) + h, _A / w + h
    lat = geo.lat_deg + math.degrees(north / meridian)
    lon = geo.lon_deg + math.degrees(east / (normal * math.cos(math.radians(geo.lat_deg))))
    return GeoState(lat, lon, geo.alt_m, geo.ground_speed, geo.course, geo.vertical_speed,
                    geo.t_valid)


@dataclass(frozen=True, slots=True)
class LocalFrame:
    """A local ENU tangent frame at a reference point (degrees, metres).

    Heights are treated as WGS84 ellipsoidal heights; the bench and the autopilot both report
    the same kind of altitude, so the geoid offset cancels out of every relative quantity.
    """

    lat0_deg: float
    lon0_deg: float
    alt0_m: float = 0.0
    #: what :meth:`to_enu`'s scalar path reuses: the reference point's ECEF position and
    #: the sines and cosines of its latitude and longitude, and the last point converted
    #: (the state manager converts the same fix twice). Same values as pymap3d computes.
    _ref: tuple[Any, ...] = field(init=False, repr=False, compare=False, hash=False)
    _last: list[Any] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat0_deg) and -90.0 <= self.lat0_deg <= 90.0):
            raise ValueError(f"reference latitude {self.lat0_deg!r} is not in [-90, 90] deg")
        if not (math.isfinite(self.lon0_deg) and -180.0 <= self.lon0_deg <= 180.0):
            raise ValueError(f"reference longitude {self.lon0_deg!r} is not in [-180, 180] deg")
        if not math.isfinite(self.alt0_m):
            raise ValueError(f"reference altitude {self.alt0_m!r} is not finite")
        x0, y0, z0 = pymap3d.geodetic2ecef(self.lat0_deg, self.lon0_deg, self.alt0_m,
                                           ell=_ELL, deg=True)
        lat0, lon0 = np.radians(self.lat0_deg), np.radians(self.lon0_deg)
        # as Python floats (the same values): the scalar path's arithmetic on them is then
        # plain float arithmetic, IEEE double as numpy's float64 is, without numpy's overhead
        object.__setattr__(self, "_ref", tuple(float(v) for v in (
            x0, y0, z0, np.cos(lat0), np.sin(lat0), np.cos(lon0), np.sin(lon0))))
        object.__setattr__(self, "_last", [None])

    def __getstate__(self) -> tuple[float, float, float]:
        return (self.lat0_deg, self.lon0_deg, self.alt0_m)

    def __setstate__(self, state: tuple[float, float, float]) -> None:
        for name, value in zip(("lat0_deg", "lon0_deg", "alt0_m"), state, strict=True):
            object.__setattr__(self, name, value)
        self.__post_init__()

    def to_enu(self, lat_deg: FloatOrArray, lon_deg: FloatOrArray, alt_m: FloatOrArray
               ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
        """Geodetic (deg, deg, m) to local (east, north, up) metres; arrays broadcast."""
        if type(lat_deg) is float and type(lon_deg) is float and type(alt_m) is float:
            return self._scalar_enu(lat_deg, lon_deg, alt_m)
        return pymap3d.geodetic2enu(
            lat_deg, lon_deg, alt_m, self.lat0_deg, self.lon0_deg, self.alt0_m, ell=_ELL, deg=True
        )

    def _scalar_enu(self, lat_deg: float, lon_deg: float, alt_m: float
                    ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
        """:meth:`to_enu` of one point: pymap3d's ``geodetic2enu`` step for step (the same
        operations on the same values, so the same bits: math's sin, cos and radians for
        numpy's, which agree bit for bit, numpy's hypot), in Python floats, with the
        reference point's part computed once per frame and the last answer reused for the
        same point."""
        last = self._last[0]  # one tuple, replaced whole (atomic for other threads)
        if last is not None and last[0] is lat_deg and last[1] is lon_deg \
                and last[2] is alt_m:  # the very same floats: the same answer
            return last[3]
        x0, y0, z0, cos_lat0, sin_lat0, cos_lon0, sin_lon0 = self._ref
        lat = _radians(lat_deg)
        lon = _radians(lon_deg)
        cos_lat = _cos(lat)
        sin_lat = _sin(lat)
        n = _A2 / float(_hypot(_A * cos_lat, _B * sin_lat))
        u = (n + alt_m) * cos_lat * _cos(lon) - x0
        v = (n + alt_m) * cos_lat * _sin(lon) - y0
        w = (n * _B_OVER_A2 + alt_m) * sin_lat - z0
        t = cos_lon0 * u + sin_lon0 * v
        east = -sin_lon0 * u + cos_lon0 * v
        up = cos_lat0 * t + sin_lat0 * w
        north = -sin_lat0 * t + cos_lat0 * w
        out = (east, north, up)
        self._last[0] = (lat_deg, lon_deg, alt_m, out)
        return out

    def to_lla(self, east: FloatOrArray, north: FloatOrArray, up: FloatOrArray
               ) -> tuple[FloatOrArray, FloatOrArray, FloatOrArray]:
        """Local (east, north, up) metres to geodetic (deg, deg, m); arrays broadcast."""
        east, north, up = _broadcast(east, north, up)
        return pymap3d.enu2geodetic(
            east, north, up, self.lat0_deg, self.lon0_deg, self.alt0_m, ell=_ELL, deg=True
        )

    def to_local(self, geo: GeoState, turn_rate: float = 0.0) -> LocalState:
        """A geodetic state as a local state (courses are unchanged near the reference)."""
        e, n, u = self.to_enu(geo.lat_deg, geo.lon_deg, geo.alt_m)
        return LocalState(float(e), float(n), float(u), geo.ground_speed, geo.course,
                          geo.vertical_speed, geo.t_valid, turn_rate)

    def to_geo(self, state: LocalState) -> GeoState:
        """A local state as a geodetic state."""
        lat, lon, alt = self.to_lla(state.x, state.y, state.z)
        return GeoState(float(lat), float(lon), float(alt), state.ground_speed, state.course,
                        state.vertical_speed, state.t)
