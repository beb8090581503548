"""What one aircraft's sensor sees on flat ground: the footprint a survey is planned from.

A nadir camera of sensor width ``w`` and height ``h`` (mm) behind a lens of focal length
``f`` (mm), flown at ``H`` metres above ground, sees a rectangle ``H*w/f`` across the track
by ``H*h/f`` along it (the pinhole model Mission Planner and QGroundControl plan surveys
with). A sensor that is not a camera (a radar, a lidar, a search pattern flown by eye) is
given by its swath width alone. The survey spaces its lanes from the across-track width and
the side overlap (:mod:`supervisor.navigation.survey`); coverage is measured from the same
footprint (:mod:`supervisor.navigation.coverage`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from supervisor.errors import MissionError


@dataclass(frozen=True, slots=True)
class Sensor:
    """A nadir sensor: a camera (``sensor_width_mm``, ``sensor_height_mm``,
    ``focal_length_mm``) or a fixed swath (``swath_m``, with ``length_m`` along the track).

    Build with :func:`camera` or :func:`swath`, which check the numbers.
    """

    swath_m: float | None = None
    length_m: float | None = None
    sensor_width_mm: float | None = None
    sensor_height_mm: float | None = None
    focal_length_mm: float | None = None

    def footprint(self, height_agl_m: float) -> tuple[float, float]:
        """``(across, along)`` size (m) of the footprint at ``height_agl_m`` above ground."""
        if self.swath_m is not None:
            return self.swath_m, (self.length_m if self.length_m is not None
                                  else self.swath_m)
        assert (self.sensor_width_mm is not None and self.sensor_height_mm is not None
                and self.focal_length_mm is not None)
        if not (math.isfinite(height_agl_m) and height_agl_m > 0.0):
            raise MissionError(f"a camera needs a height above ground > 0 m, not "
                               f"{height_agl_m:g} m")
        k = height_agl_m / self.focal_length_mm
        return self.sensor_width_mm * k, self.sensor_height_mm * k

    def describe(self, height_agl_m: float) -> str:
        """One line for the plan's summary."""
        across, along = self.footprint(height_agl_m)
        if self.swath_m is not None:
            return f"swath {across:.1f} m"
        return (f"camera {self.sensor_width_mm:g}x{self.sensor_height_mm:g} mm, "
                f"f {self.focal_length_mm:g} mm at {height_agl_m:.0f} m AGL: footprint "
                f"{across:.1f} x {along:.1f} m")


def _positive(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise MissionError(f"{name} must be a number > 0, not {v!r}")
    return float(v)


def camera(sensor_width_mm: float, sensor_height_mm: float, focal_length_mm: float) -> Sensor:
    """A nadir camera; raises :class:`MissionError` for a size or focal length not > 0."""
    return Sensor(sensor_width_mm=_positive("sensor width", sensor_width_mm),
                  sensor_height_mm=_positive("sensor height", sensor_height_mm),
                  focal_length_mm=_positive("focal length", focal_length_mm))


def swath(width_m: float, length_m: float | None = None) -> Sensor:
    """A sensor seeing ``width_m`` across the track (and ``length_m`` along it, default the
    same); raises :class:`MissionError` for a width not > 0."""
    return Sensor(swath_m=_positive("swath", width_m),
                  length_m=None if length_m is None else _positive("footprint length",
                                                                   length_m))
