"""Is there room to fly this formation safely? Spacing against slot error and the spheres.

Every pair of aircraft in a formation is nominally ``d`` apart (their resolved slots). In
flight each follower is off its slot by up to ``e`` (the slot error envelope: it grows with
the link's delay, the wind and the GPS error), and collision avoidance grows both spheres
by its age margin (``margin_per_second_of_age`` times the data's age: link latency, jitter and
half a broadcast period). So a pair can come as close as ``d - sqrt(e_a^2 + e_b^2)`` (the
errors of two followers are independent, so they add in quadrature; a leader has no slot
error: it is the reference), and:

* closer than the emergency space plus the age margin: **refused** (the formation cannot be
  flown safely; avoidance would have to take full control as part of normal formation
  keeping);
* closer than the personal space plus the age margin: **warned** (avoidance will blend
  into formation keeping often, and the slots will be ragged);
* a nominal slot inside personal space is warned of on its own.

The slot error envelope :func:`expected_slot_error` is the envelope of the *maximum* slot
errors flown on the bench (JSBSim, ``predictive``, after the join), not a guarantee:
``6.5 m + 2 m per second of link latency and jitter + 0.9 m per m/s of wind + 2 sigma of
GPS noise`` (v3: 5.8 m max at 0.1 s; v3_delay3: 12.1 m at 3 s; an 8 m/s wind with
turbulence: 12.8 m at 0.1 s, 11.1 m at 1.5 s and 30 % loss). Pure computation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from supervisor.formation.spec import FormationSpec

#: Metres per second of data age by which collision avoidance grows both spheres: the
#: supervisor's default ``avoidance.margin_per_second_of_age`` (``supervisor.app``).
AGE_MARGIN_PER_S = 1.5


@dataclass(frozen=True, slots=True)
class Conditions:
    """What the formation will fly in: link latency, jitter and broadcast rate, wind speed
    (m/s), GPS noise (sigma, m)."""

    latency_s: float = 0.5
    jitter_s: float = 0.0
    rate_hz: float = 5.0
    wind_mps: float = 0.0
    gps_sigma_m: float = 0.0

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0.0 and all(math.isfinite(v) and v >= 0.0 for v in (
                self.latency_s, self.jitter_s, self.gps_sigma_m, abs(self.wind_mps)))):
            raise ValueError(f"conditions must be finite and non-negative, rate > 0: {self}")

    @property
    def data_age_s(self) -> float:
        """Typical age of a peer's data when used: delay plus half a broadcast period."""
        return self.latency_s + self.jitter_s + 0.5 / self.rate_hz


def expected_slot_error(c: Conditions) -> float:
    """The envelope (m) of a follower's maximum slot error in these conditions."""
    return 6.5 + 2.0 * (c.latency_s + c.jitter_s) + 0.9 * abs(c.wind_mps) + 2.0 * c.gps_sigma_m


@dataclass(frozen=True, slots=True)
class PairMargin:
    """One pair of aircraft: nominal distance, the closest they may come, and the limits."""

    a: str
    b: str
    nominal: float
    closest: float
    emergency: float
    personal: float

    @property
    def level(self) -> str:
        """``refuse``, ``warn`` or ``ok``."""
        if self.closest < self.emergency:
            return "refuse"
        if self.closest < self.personal or self.nominal < self.personal:
            return "warn"
        return "ok"

    def explain(self, error_a: float, error_b: float, age_margin: float) -> str:
        """One line saying the numbers."""
        errs = " and ".join(f"{e:.1f}" for e in (error_a, error_b) if e > 0.0) or "0"
        base = (f"{self.a} and {self.b}: slots {self.nominal:.1f} m apart, as close as "
                f"{self.closest:.1f} m with the expected slot error ({errs} m)")
        lim_e, lim_p = self.emergency - age_margin, self.personal - age_margin
        if self.level == "refuse":
            return (f"{base}: inside the emergency space ({lim_e:g} m + {age_margin:.1f} m "
                    f"age margin = {self.emergency:.1f} m): cannot be flown safely; these slots "
                    f"need at least {math.ceil(self.nominal + self.emergency - self.closest)} m "
                    "between them")
        if self.nominal < self.personal:
            return (f"{base}; the slots themselves are inside the personal space ({lim_p:g} m "
                    f"+ {age_margin:.1f} m age margin): collision avoidance will be active "
                    "all the time")
        return (f"{base}: inside the personal space ({lim_p:g} m + {age_margin:.1f} m age "
                f"margin = {self.personal:.1f} m): collision avoidance will often take part "
                f"in formation keeping; "
                f"{math.ceil(self.nominal + self.personal - self.closest)} m between these slots "
                "avoids it")


@dataclass(frozen=True, slots=True)
class MarginReport:
    """The pairs of a formation in some conditions."""

    conditions: Conditions
    slot_error: float
    age_margin: float
    pairs: tuple[PairMargin, ...]
    errors: dict[str, float]

    @property
    def refused(self) -> list[PairMargin]:
        return [p for p in self.pairs if p.level == "refuse"]

    @property
    def warned(self) -> list[PairMargin]:
        return [p for p in self.pairs if p.level == "warn"]

    def lines(self) -> list[str]:
        """One line per refused or warned pair, worst first."""
        out = []
        for p in sorted(self.refused + self.warned, key=lambda p: p.closest - p.emergency):
            out.append(("refused: " if p.level == "refuse" else "warning: ")
                       + p.explain(self.errors[p.a], self.errors[p.b], self.age_margin))
        return out


def check_margins(spec: FormationSpec, conditions: Conditions | None = None) -> MarginReport:
    """Every pair of placed aircraft of ``spec`` against its spheres in ``conditions``."""
    c = conditions or Conditions()
    e = expected_slot_error(c)
    age_margin = AGE_MARGIN_PER_S * c.data_age_s
    placed = [d for d in spec.drones if d.is_leader or d.name in spec.slots]
    errors = {d.name: 0.0 if d.is_leader else e for d in placed}
    pos = {d.name: spec.position(d.name) for d in placed}
    pairs = []
    for i, a in enumerate(placed):
        for b in placed[i + 1:]:
            nominal = math.dist(pos[a.name], pos[b.name])
            pairs.append(PairMargin(
                a.name, b.name, nominal, nominal - math.hypot(errors[a.name], errors[b.name]),
                max(a.emergency_space, b.emergency_space) + age_margin,
                max(a.personal_space, b.personal_space) + age_margin))
    return MarginReport(c, e, age_margin, tuple(pairs), errors)
