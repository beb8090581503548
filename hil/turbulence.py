"""Turbulence as a property of the air: one frozen, spatially correlated field that every
aircraft of the bench flies through.

JSBSim's own turbulence (``[wind] turbulence_model = "jsbsim"``) runs a Dryden filter per
aircraft on that aircraft's random stream, so two aircraft 40 m apart meet unrelated gusts.
Real turbulence at a formation's altitude is correlated over hundreds of metres (MIL-F-8785C
low-altitude length scales: 300 m along the wind at 300 m above ground): a follower meets
much the gust its leader met, and its neighbour a similar one. Independent streams give two
aircraft 40 m apart about three times the relative gust of one shared field (``sqrt(2)``
against ``sqrt(2 (1 - exp(-40/305)))`` times sigma), which is what formation keeping has to
absorb. This module is the shared field (``turbulence_model = "field"``).

The field: each wind component is a Gaussian random field in the horizontal plane with the
intensity of MIL-F-8785C's low-altitude model (the one JSBSim's Milspec option uses below
1000 ft: ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``;
``L_w = h / 2``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, h in feet, 10..1000 ft) and
the exponential correlation ``exp(-r / L)`` of Dryden's longitudinal form, built as a sum of
random Fourier modes: wavevectors drawn from the field's spectrum (for an exponential
correlation in two dimensions, a bivariate Cauchy distribution of scale ``1 / L``), phases
uniform. The field is frozen in the air mass (Taylor's hypothesis, as Dryden's model
assumes): it drifts with the mean wind, so an aircraft at ``p`` at time ``t`` samples it at
``p`` minus the air's displacement since the start. Deterministic for a given seed.
"""

from __future__ import annotations

import math

import numpy as np

FT = 0.3048

#: Random Fourier modes per wind component. 128 keep the sampled variance within a few per
#: cent of the target over a flight and cost about 10 us per aircraft and step.
MODES = 128

#: Wavelengths shorter than this (m) are not represented: the bench updates the wind every
#: 0.1 s, 2 m of flight, and JSBSim integrates the airframe as a point for the wind.
MIN_WAVELENGTH_M = 8.0

#: MIL-F-8785C's W20 floor per severity level (knots: light 15, moderate 30, severe 45),
#: for this field and for JSBSim's own Milspec turbulence (``hil.fdm``); a stronger mean
#: wind takes its place.
W20_FLOOR_KT = (0.0, 7.5, 10.0, 15.0, 30.0, 37.5, 45.0, 60.0)
KT = 0.514444


def w20_for(severity: float, wind_speed: float) -> float:
    """The wind at 20 ft (m/s) the low-altitude model scales with: the mean wind, at least
    the floor of ``severity`` (interpolated between the table's levels)."""
    if not 0.0 <= severity <= 7.0:
        raise ValueError(f"turbulence severity {severity!r} is not in 0..7")
    i = min(int(severity), 6)
    f = severity - i
    floor_kt = W20_FLOOR_KT[i] + f * (W20_FLOOR_KT[i + 1] - W20_FLOOR_KT[i])
    return max(wind_speed, floor_kt * KT)


def milspec_low_altitude(w20: float, h_agl_m: float) -> tuple[float, float, float, float]:
    """``(sigma_h, sigma_w, L_h, L_w)`` (m/s, m) of MIL-F-8785C's low-altitude turbulence
    for the wind ``w20`` (m/s) at 20 ft and the height ``h_agl_m`` above ground (clamped to
    the model's 10..1000 ft)."""
    h = min(max(h_agl_m / FT, 10.0), 1000.0)
    sigma_w = 0.1 * w20
    k = 0.177 + 0.000823 * h
    return sigma_w / k ** 0.4, sigma_w, h / k ** 1.2 * FT, h / 2.0 * FT


class TurbulenceField:
    """A frozen turbulence field: :meth:`at` gives the turbulent wind (north, east, down;
    m/s) at a horizontal position and time; :meth:`drift` must be told the mean wind as time
    goes on (the field moves with the air)."""

    def __init__(self, sigma_h: float, sigma_w: float, length_h: float, length_w: float,
                 seed: int, *, modes: int = MODES) -> None:
        for name, v in (("sigma_h", sigma_h), ("sigma_w", sigma_w)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} {v!r} m/s must be finite and >= 0")
        for name, v in (("length_h", length_h), ("length_w", length_w)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} {v!r} m must be finite and > 0")
        if modes < 1:
            raise ValueError(f"modes must be >= 1, got {modes}")
        rng = np.random.default_rng([seed, 0x7475726E])  # "turn": its own stream
        self.sigmas = np.array([sigma_h, sigma_h, sigma_w])
        k_max = 2.0 * math.pi / MIN_WAVELENGTH_M
        ks = []
        for length in (length_h, length_h, length_w):
            ks.append(_cauchy_wavevectors(rng, modes, length, k_max))
        self.k = np.stack(ks)  # (3 components, modes, 2: east, north)
        self.phase = rng.uniform(0.0, 2.0 * math.pi, size=(3, modes))
        self.amp = self.sigmas[:, None] * math.sqrt(2.0 / modes)
        self.t = 0.0
        self.offset = np.zeros(2)  # air displacement (east, north) since t = 0

    @classmethod
    def milspec(cls, severity: float, wind_speed: float, h_agl_m: float,
                seed: int) -> TurbulenceField:
        """The field of JSBSim's Milspec ``severity`` (the scenario's ``turbulence``) in a
        mean wind of ``wind_speed`` m/s at ``h_agl_m`` above ground."""
        sh, sw, lh, lw = milspec_low_altitude(w20_for(severity, wind_speed), h_agl_m)
        return cls(sh, sw, lh, lw, seed)

    def drift(self, t: float, wind_north: float, wind_east: float) -> None:
        """Move the field with the mean wind up to time ``t`` (the wind held since the last
        call). Time only moves forward; an earlier ``t`` is ignored."""
        if t > self.t:
            dt = t - self.t
            self.offset += (wind_east * dt, wind_north * dt)
            self.t = t

    def at(self, east: float, north: float) -> tuple[float, float, float]:
        """The turbulent wind (north, east, down; m/s) at the horizontal position
        ``(east, north)`` (m, the bench's local frame) now."""
        p = np.array((east, north)) - self.offset
        v = (self.amp * np.cos(self.k @ p + self.phase)).sum(axis=1)
        return float(v[0]), float(v[1]), float(v[2])


def _cauchy_wavevectors(rng: np.random.Generator, n: int, length: float,
                        k_max: float) -> np.ndarray:
    """``n`` wavevectors (rad/m) of the spectrum of ``exp(-r / length)`` in two dimensions
    (a bivariate Cauchy of scale ``1 / length``: a Gaussian over the root of a chi-square of
    one degree), those above ``k_max`` drawn again."""
    out = np.empty((0, 2))
    while len(out) < n:
        g = rng.standard_normal((2 * n, 2))
        s = np.abs(rng.standard_normal((2 * n, 1)))
        k = g / (length * np.maximum(s, 1e-12))
        k = k[np.hypot(k[:, 0], k[:, 1]) <= k_max]
        out = np.concatenate((out, k))
    return out[:n]
