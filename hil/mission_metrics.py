"""Mission metrics of a bench run: area coverage, time to cover, geofence breaches, modes.

Computed from the recorded true trajectories, never from what a supervisor believed:

* **Coverage**: the share of the scenario's area (``[mission] area``) that the aircraft's
  footprints (``[mission] swath_m`` across the track, a nadir sensor) swept. A sample counts
  only while the aircraft is level enough to image: its turn needs a bank under
  ``MAX_IMAGING_BANK_DEG`` (``tan(bank) = V * course rate / g``), since a banked camera
  looks off to the side and the nadir strip is not seen. Each run of imaging samples is a
  polyline buffered by half the swath with flat ends (shapely).
* **Time to cover**: the first time the coverage reaches ``COVER_TARGET`` of the area
  (bisection: coverage only grows with time), or None.
* **Geofence breaches**: per aircraft, the number of times it went from inside the
  mission's fence to outside (``Geofence.violation``), and the time outside.
* **Separation while covering**: the smallest distance between two aircraft from the end
  of the join to the time the area is covered (the survey itself, not the flight home).
* **Re-form time**: after each ``change-formation`` of the ``[[operator]]`` timeline, the
  time until every follower is within twice its slot tolerance (the template's distance
  range, ``spacing * OFFSET_RANGE_TOLERANCE``) of its new slot and stays there
  ``REFORM_HOLD_S``.
* **Modes**: per aircraft, the sequence of modes flown (each kept for at least
  ``MODE_DWELL_S``; shorter flickers are left out of the sequence), and the time in each.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from typing import Any

import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from hil.bench import VIRTUAL_ID, BenchResult, Sample
from supervisor.formation.spec import OFFSET_RANGE_TOLERANCE
from supervisor.geodesy import LocalFrame
from supervisor.model import G
from supervisor.navigation.area import load_area
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.mission import load_mission

MAX_IMAGING_BANK_DEG = 10.0
COVER_TARGET = 0.98
MODE_DWELL_S = 1.0
#: A formation counts as re-formed once every follower stays in its slot this long (s).
REFORM_HOLD_S = 5.0


def _by_aircraft(samples: list[Sample]) -> dict[int, list[Sample]]:
    out: dict[int, list[Sample]] = defaultdict(list)
    for s in samples:
        if s.aircraft != VIRTUAL_ID:
            out[s.aircraft].append(s)
    for ss in out.values():
        ss.sort(key=lambda s: s.t)
    return out


def imaging_runs(ss: list[Sample], until: float = math.inf,
                 max_bank_deg: float = MAX_IMAGING_BANK_DEG) -> list[list[tuple[float, float]]]:
    """The polylines (x, y) one aircraft imaged along up to time ``until``: runs of
    consecutive samples whose turn needs less than ``max_bank_deg`` of bank."""
    lim = math.tan(math.radians(max_bank_deg))
    runs: list[list[tuple[float, float]]] = []
    cur: list[tuple[float, float]] = []
    for a, b in itertools.pairwise(ss):
        if b.t > until:
            break
        dt = b.t - a.t
        rate = abs(math.remainder(b.course - a.course, 2 * math.pi)) / dt if dt > 0 else 0.0
        level = b.speed * rate / G < lim
        if level:
            if not cur:
                cur.append((a.x, a.y))
            cur.append((b.x, b.y))
        elif cur:
            runs.append(cur)
            cur = []
    if cur:
        runs.append(cur)
    return [r for r in runs if len(r) >= 2]


def seen(by_ac: dict[int, list[Sample]], swath: float, until: float = math.inf
         ) -> BaseGeometry:
    """The ground the aircraft's footprints swept up to ``until``."""
    parts = [LineString(run).buffer(0.5 * swath, cap_style="flat")
             for ss in by_ac.values() for run in imaging_runs(ss, until)]
    return shapely.union_all(parts) if parts else Polygon()


def coverage(by_ac: dict[int, list[Sample]], area: Polygon, swath: float,
             until: float = math.inf) -> float:
    """Fraction of ``area`` swept by the footprints up to ``until``."""
    return float(seen(by_ac, swath, until).intersection(area).area / area.area)


def time_to_cover(by_ac: dict[int, list[Sample]], area: Polygon, swath: float,
                  target: float = COVER_TARGET, tol_s: float = 1.0) -> float | None:
    """The first time (s) the coverage reaches ``target``, to ``tol_s``; None if never."""
    end = max(s.t for ss in by_ac.values() for s in ss)
    if coverage(by_ac, area, swath, end) < target:
        return None
    lo, hi = 0.0, end
    while hi - lo > tol_s:
        mid = 0.5 * (lo + hi)
        if coverage(by_ac, area, swath, mid) >= target:
            hi = mid
        else:
            lo = mid
    return hi


def mode_sequence(ss: list[Sample], dwell_s: float = MODE_DWELL_S) -> list[str]:
    """The modes one aircraft flew, in order, each held at least ``dwell_s``."""
    out: list[str] = []
    for mode, group in itertools.groupby(ss, key=lambda s: s.mode):
        g = list(group)
        if g[-1].t - g[0].t + 0.1 >= dwell_s and (not out or out[-1] != mode):
            out.append(mode)
    return out


def mode_times(ss: list[Sample]) -> dict[str, float]:
    """Seconds one aircraft spent in each mode."""
    out: dict[str, float] = defaultdict(float)
    for a, b in itertools.pairwise(ss):
        out[a.mode] += b.t - a.t
    return {k: round(v, 1) for k, v in out.items()}


def fence_breaches(ss: list[Sample], fence: Geofence) -> tuple[int, float]:
    """(times the aircraft left the fence, seconds outside)."""
    n, outside_s, was_out = 0, 0.0, False
    for a, b in itertools.pairwise(ss):
        out = fence.violation(b.x, b.y, b.z) is not None
        if out and not was_out:
            n += 1
        if out:
            outside_s += b.t - a.t
        was_out = out
    return n, round(outside_s, 1)


def min_separation(by_ac: dict[int, list[Sample]], start: float = -math.inf,
                   until: float = math.inf) -> float:
    """The smallest 3-D distance (m) between two aircraft at one instant in
    ``[start, until]`` (inf with fewer than two)."""
    at: dict[float, list[Sample]] = defaultdict(list)
    for ss in by_ac.values():
        for s in ss:
            if start <= s.t <= until:
                at[s.t].append(s)
    best = math.inf
    for group in at.values():
        for a, b in itertools.combinations(group, 2):
            best = min(best, math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)))
    return best


def reform_time(by_ac: dict[int, list[Sample]], since: float, tolerance: float,
                hold_s: float = REFORM_HOLD_S) -> float | None:
    """Seconds after ``since`` until every follower is within ``2 * tolerance`` of its slot
    (the slot of the formation its supervisor flies) and all stay so for ``hold_s``;
    None if that never happens. A sample without a slot error (a leader, a dead
    supervisor) is left out."""
    at: dict[float, list[float]] = defaultdict(list)
    for ss in by_ac.values():
        for s in ss:
            if s.t >= since and not math.isnan(s.err_along):
                at[s.t].append(math.sqrt(s.err_along ** 2 + s.err_cross ** 2
                                         + s.err_up ** 2))
    start: float | None = None
    for t in sorted(at):
        ok = max(at[t]) <= 2.0 * tolerance
        if ok and start is None:
            start = t
        elif not ok:
            start = None
        if start is not None and t - start >= hold_s:
            return round(start - since, 1)
    return None


def mission_metrics(res: BenchResult) -> dict[str, Any]:
    """The mission block of ``metrics.json``: per aircraft its modes (and fence breaches
    with a mission fence); coverage with ``[mission] area``; the re-form time after each
    ``change-formation`` of ``[[operator]]``."""
    sc = res.scenario
    frame = LocalFrame(sc.lat, sc.lon, sc.alt)
    by_ac = _by_aircraft(res.samples)
    out: dict[str, Any] = {"mission": str(sc.mission_file) if sc.mission_file else None}
    mission = load_mission(sc.mission_file) if sc.mission_file is not None else None
    fence = Geofence.from_mission(mission, frame) if mission is not None else None
    per: dict[str, Any] = {}
    for i, ss in sorted(by_ac.items()):
        entry: dict[str, Any] = {"modes": mode_sequence(ss), "mode_time_s": mode_times(ss)}
        if fence is not None:
            n, t_out = fence_breaches(ss, fence)
            entry["geofence_breaches"] = n
            entry["time_outside_fence_s"] = t_out
        per[res.names[i]] = entry
    out["aircraft"] = per
    tol = sc.spacing * OFFSET_RANGE_TOLERANCE
    out["reform"] = [{"at_s": ev.at_s, "formation": ev.formation,
                      "reform_s": reform_time(by_ac, ev.at_s, tol),
                      "tolerance_m": round(tol, 2)}
                     for ev in sc.operator if ev.command == "change-formation"]
    if sc.area_file is not None and sc.swath_m is not None:
        area = load_area(sc.area_file).local_polygon(frame)
        out["coverage_percent"] = round(100.0 * coverage(by_ac, area, sc.swath_m), 2)
        covered_at = time_to_cover(by_ac, area, sc.swath_m)
        out["time_to_cover_s"] = covered_at
        out["cover_target_percent"] = 100.0 * COVER_TARGET
        if covered_at is not None:
            out["min_separation_while_covering_m"] = round(
                min_separation(by_ac, sc.join_s, covered_at), 2)
    return out
