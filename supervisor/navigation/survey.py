"""Survey of a polygon (concave too) by a formation: lanes, their order and the route.

Pure geometry in the mission's local ENU frame (metres, x east, y north), polygons with
shapely. What a pass covers is the formation's own swath: every aircraft's footprint
centred on its slot's cross offset (:func:`formation_sweep`); a line abreast, echelon or V
of N whose slots are a footprint less the overlap apart covers N footprints per pass. Lanes
(the swath's centre line) are ``swath - overlap * footprint`` apart, so that neighbouring
passes overlap by the same fraction of one footprint as an aircraft's own images would.

The formation turns as a rigid body about its leader (:mod:`supervisor.formation.turns`): at
its turn-rate limit the leader's U-turn has radius ``r = V / w`` and its outer slot flies
``r + max|cross|``. Two passes flown one after the other must have their leader tracks at
least ``2 r`` apart, so when adjacent lanes are closer, lanes are skipped (as Mission
Planner does): the lanes of a cell are flown in an order whose every step is wide enough to
turn in, found by a depth-first search. A concave polygon is split along the sweep into
cells whose lanes do not fork; each cell is flown back and forth, cells in nearest-first
order. Each pass starts ``lead_in`` metres before the area (to settle the formation on the
lane) and ends ``run_out`` (default: the lead-in) after it. A U-turn between passes is drawn
as waypoints on a half circle through the two passes' ends (its radius half their distance,
at least the turn radius, as the skipping guarantees), after padding the pass that ends
nearer the area so that both ends are level; the route follower flies the arc's chords
at the formation's turn-rate limit. The first pass is entered from an approach point
``APPROACH_RADII`` turn radii further out, so that the turn onto it from wherever the
aircraft come from is over before the lead-in.

The transect angle (the lanes' course) defaults to the one with the fewest passes, then the
shortest lanes, scanned in 1 degree steps.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon, box
from shapely.geometry.base import BaseGeometry

from supervisor.errors import MissionError

#: Depth-first search budget (visited states) for a lane order with turnable steps.
ORDER_SEARCH_BUDGET = 50_000
#: The first pass is entered this many turn radii before its lead-in.
APPROACH_RADII = 2.0
#: Waypoints on a U-turn's half circle (besides its ends).
ARC_POINTS = 3
#: Waypoints on a bulb turn's big arc, and on each of its two side arcs.
BULB_POINTS = 9
BULB_SIDE_POINTS = 2
#: How a survey turns between passes closer than two turn radii (``plan_survey(turns=)``).
TURNS = ("skip", "bulb")
_MIN_PIECE_AREA_M2 = 1.0


@dataclass(frozen=True, slots=True)
class FormationSweep:
    """What one pass of the formation sees and how tightly it turns.

    ``lo``/``hi``: the swath's edges in the leader's frame (m, right of the track
    positive); ``footprint``: one aircraft's footprint across the track (m);
    ``turn_radius``: the leader's radius at the formation's turn-rate limit (m);
    ``outer``: the largest slot cross offset (m), so the outer slot's arc is
    ``turn_radius + outer``; ``count``: aircraft in the formation.
    """

    lo: float
    hi: float
    footprint: float
    turn_radius: float
    outer: float
    count: int

    @property
    def width(self) -> float:
        """The swath's width (m)."""
        return self.hi - self.lo

    @property
    def centre(self) -> float:
        """The swath centre's offset right of the leader (m)."""
        return 0.5 * (self.lo + self.hi)


def formation_sweep(slot_cross: Sequence[float], footprint: float, turn_radius: float
                    ) -> FormationSweep:
    """The swath of a formation whose followers fly at ``slot_cross`` (m right of the
    leader; the leader at 0 is added), each seeing ``footprint`` metres across the track.

    Raises :class:`MissionError` when the footprints leave a gap between slots (the
    formation is too wide for the sensor: that strip would never be seen).
    """
    if not (math.isfinite(footprint) and footprint > 0.0):
        raise MissionError(f"footprint must be > 0 m, not {footprint!r}")
    if not (math.isfinite(turn_radius) and turn_radius > 0.0):
        raise MissionError(f"turn radius must be > 0 m, not {turn_radius!r}")
    xs = sorted({0.0, *(float(c) for c in slot_cross)})
    for a, b in itertools.pairwise(xs):
        if b - a > footprint + 1e-9:
            raise MissionError(
                f"the slots {a:.1f} m and {b:.1f} m across are {b - a:.1f} m apart, wider "
                f"than the {footprint:.1f} m footprint: a {b - a - footprint:.1f} m strip "
                f"between them is never seen (close the formation up or fly higher)")
    half = 0.5 * footprint
    return FormationSweep(xs[0] - half, xs[-1] + half, footprint, turn_radius,
                          max(abs(x) for x in xs), len(xs))


@dataclass(frozen=True, slots=True)
class Pass:
    """One pass: the leader flies from ``start`` to ``end`` (local x, y, m) on lane
    ``lane`` of cell ``cell``; ``area_start``/``area_end`` bound the part over the area."""

    cell: int
    lane: int
    start: tuple[float, float]
    end: tuple[float, float]
    area_start: tuple[float, float]
    area_end: tuple[float, float]


@dataclass(frozen=True, slots=True)
class SurveyPlan:
    """A planned survey: the passes in flying order and the figures the summary prints."""

    passes: tuple[Pass, ...]
    angle_deg: float
    lane_spacing: float
    skip: int
    cells: int
    sweep: FormationSweep
    lead_in: float
    run_out: float
    #: how it turns between lanes closer than two turn radii: ``skip`` or ``bulb``
    turns: str = "skip"

    def route(self) -> list[tuple[float, float]]:
        """The leader's waypoints (x, y): the approach point, then each pass's start and
        end with the U-turn's arc to the next (see the module's docstring)."""
        if not self.passes:
            return []
        first = self.passes[0]
        u = _unit(first.start, first.end)
        back = APPROACH_RADII * self.sweep.turn_radius
        out: list[tuple[float, float]] = [(first.start[0] - back * u[0],
                                           first.start[1] - back * u[1])]
        for a, b in itertools.pairwise(self.passes):
            out.extend((a.start, a.end))
            out.extend(_u_turn(a, b, self.sweep.turn_radius))
        out.extend((self.passes[-1].start, self.passes[-1].end))
        return out

    def length(self) -> float:
        """Length (m) of the route from the approach point (arcs as their chords)."""
        return sum(math.dist(a, b) for a, b in itertools.pairwise(self.route()))

    def lane_length(self) -> float:
        """Length (m) of the passes over the area."""
        return sum(math.dist(p.area_start, p.area_end) for p in self.passes)

    def turn_extent(self) -> float:
        """How far (m) beyond the area the outer slot's turn reaches: the widest U-turn's
        radius beyond the farther of lead-in and run-out (a bulb turn's reach beyond the
        pass end), plus the outer slot's offset."""
        r = self.sweep.turn_radius

        def reach(a: Pass, b: Pass) -> float:
            half = 0.5 * math.dist(a.end, b.start)
            if half >= r:
                return half
            ca = min(1.0, (half + r) / (2.0 * r))
            return 2.0 * r * math.sqrt(1.0 - ca * ca) + r

        widest = max([r, *(reach(a, b) for a, b in itertools.pairwise(self.passes))])
        return max(self.lead_in, self.run_out) + widest + self.sweep.outer


def _unit(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    n = math.dist(a, b)
    return ((b[0] - a[0]) / n, (b[1] - a[1]) / n) if n > 0 else (1.0, 0.0)


def _u_turn(a: Pass, b: Pass, radius: float = 0.0) -> list[tuple[float, float]]:
    """Waypoints from the end of pass ``a`` to the start of pass ``b`` when ``b`` is
    flown the other way: the nearer end padded level with the farther, then a half circle
    bulging outwards; when the tracks are closer than two turn radii (``radius``), a bulb
    turn (:func:`_bulb`) instead. Passes flown the same way: none (a straight transit)."""
    u = _unit(a.start, a.end)
    v = _unit(b.start, b.end)
    if u[0] * v[0] + u[1] * v[1] >= 0.0:
        return []
    da = (b.start[0] - a.end[0]) * u[0] + (b.start[1] - a.end[1]) * u[1]
    t = max(0.0, da)
    e = (a.end[0] + t * u[0], a.end[1] + t * u[1])
    s = (b.start[0] + (t - da) * u[0], b.start[1] + (t - da) * u[1])
    c = (0.5 * (e[0] + s[0]), 0.5 * (e[1] + s[1]))
    r = 0.5 * math.dist(e, s)
    out: list[tuple[float, float]] = [e] if t > 1.0 else []
    if 0 < r < radius - 1e-6:
        out.extend(_bulb(e, s, u, radius))
    elif r > 0:
        w = ((e[0] - c[0]) / r, (e[1] - c[1]) / r)
        for k in range(1, ARC_POINTS + 1):
            th = math.pi * k / (ARC_POINTS + 1)
            out.append((c[0] + r * (math.cos(th) * w[0] + math.sin(th) * u[0]),
                        c[1] + r * (math.cos(th) * w[1] + math.sin(th) * u[1])))
    if t - da > 1.0:
        out.append(s)
    return out


def _bulb(e: tuple[float, float], s: tuple[float, float], u: tuple[float, float],
          radius: float) -> list[tuple[float, float]]:
    """The waypoints of a bulb (omega) turn from ``e`` (heading ``u``) onto the parallel
    track through ``s`` flown the other way, closer than ``2 radius``: turn away from it by
    ``a``, turn towards it by ``180 deg + 2 a``, turn away by ``a`` onto it, every arc at
    ``radius`` (the three circles tangent), as spraying aircraft turn between adjacent
    swaths. ``cos a = (d / 2 + r) / 2 r`` for tracks ``d`` apart."""
    d = math.dist(e, s)
    n = ((s[0] - e[0]) / d, (s[1] - e[1]) / d)  # across, towards the next track
    r = radius
    ca = (0.5 * d + r) / (2.0 * r)
    a = math.acos(min(1.0, ca))
    yc = 2.0 * r * math.sin(a)

    def at(x: float, y: float) -> tuple[float, float]:
        return (e[0] + x * n[0] + y * u[0], e[1] + x * n[1] + y * u[1])

    out: list[tuple[float, float]] = []
    for k in range(1, BULB_SIDE_POINTS + 1):  # away, round (-r, 0)
        th = a * k / BULB_SIDE_POINTS
        out.append(at(-r + r * math.cos(th), r * math.sin(th)))
    big = math.pi + 2.0 * a  # towards, round (d/2, yc), clockwise as seen from P1
    start = math.atan2(-0.5 * yc, -0.5 * d - r)  # P1 seen from the big circle's centre
    for k in range(1, BULB_POINTS + 1):
        th = start - big * k / (BULB_POINTS + 1)
        out.append(at(0.5 * d + r * math.cos(th), yc + r * math.sin(th)))
    for k in range(0, BULB_SIDE_POINTS):  # away again, round (d + r, 0), onto the track
        th = a * (BULB_SIDE_POINTS - k) / BULB_SIDE_POINTS
        out.append(at(d + r - r * math.cos(th), r * math.sin(th)))
    return out


def turnable(a: Pass, b: Pass, need: float) -> bool:
    """Whether the formation can fly from the end of pass ``a`` onto pass ``b``: a pass
    flown the other way needs its leader track ``need`` (two turn radii) or more to the
    side; one flown the same way must start ``need`` or more ahead (room to sidestep)."""
    ux, uy = a.end[0] - a.start[0], a.end[1] - a.start[1]
    n = math.hypot(ux, uy)
    ux, uy = ux / n, uy / n
    vx, vy = b.end[0] - b.start[0], b.end[1] - b.start[1]
    dx, dy = b.start[0] - a.end[0], b.start[1] - a.end[1]
    if ux * vx + uy * vy < 0.0:
        return abs(dx * uy - dy * ux) >= need - 1e-6
    return dx * ux + dy * uy >= need - 1e-6


def _course_vectors(angle_deg: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return math.sin(a), math.cos(a)


def _rotated(area: Polygon, angle_deg: float) -> BaseGeometry:
    # Rotate so that the lanes' course maps to +x: the course's math angle is 90 - course.
    return affinity.rotate(area, -(90.0 - angle_deg), origin=(0.0, 0.0))


def _pieces(g: BaseGeometry) -> list[Polygon]:
    if isinstance(g, Polygon):
        return [g] if g.area > _MIN_PIECE_AREA_M2 else []
    if isinstance(g, MultiPolygon) or hasattr(g, "geoms"):
        out: list[Polygon] = []
        for part in g.geoms:
            out.extend(_pieces(part))
        return out
    return []


def _lanes(rot: BaseGeometry, sweep: FormationSweep, spacing: float
           ) -> list[tuple[float, list[tuple[float, float]]]]:
    """(y, [(x0, x1), ...]) of each lane in the rotated frame: where its strip meets it."""
    xmin, ymin, xmax, ymax = rot.bounds
    height = ymax - ymin
    n = 1 if height <= sweep.width else math.ceil((height - sweep.width) / spacing) + 1
    first = ymin + 0.5 * height - 0.5 * (n - 1) * spacing
    out = []
    for k in range(n):
        y = first + k * spacing
        strip = box(xmin - 1.0, y - 0.5 * sweep.width, xmax + 1.0, y + 0.5 * sweep.width)
        segs = sorted((p.bounds[0], p.bounds[2]) for p in _pieces(rot.intersection(strip)))
        out.append((y, segs))
    return out


def _cells(lanes: list[tuple[float, list[tuple[float, float]]]]
           ) -> list[list[tuple[int, float, float, float]]]:
    """Split lanes into cells: runs of lanes whose segments overlap one-to-one from one
    lane to the next (a fork or a join starts new cells). Items: (lane, y, x0, x1)."""
    cells: list[list[tuple[int, float, float, float]]] = []
    prev: list[tuple[float, float, int]] = []  # (x0, x1, cell index) of the last lane
    for k, (y, segs) in enumerate(lanes):
        cur: list[tuple[float, float, int]] = []
        for x0, x1 in segs:
            over = [(a, b, c) for a, b, c in prev if a < x1 and x0 < b]
            if len(over) == 1:
                a, b, ci = over[0]
                if sum(1 for s0, s1 in segs if a < s1 and s0 < b) == 1:
                    cells[ci].append((k, y, x0, x1))
                    cur.append((x0, x1, ci))
                    continue
            cells.append([(k, y, x0, x1)])
            cur.append((x0, x1, len(cells) - 1))
        prev = cur
    return cells


def _order(ys: Sequence[float], centre: float, need: float, budget: int
           ) -> list[tuple[int, int]] | None:
    """An order of all lanes (index, direction +1 for +x / -1) flown alternately, in which
    consecutive leader tracks are at least ``need`` apart; None if the search finds none.

    Flying +x the leader is ``centre`` to the left (+y) of the swath centre, flying -x to
    the right, so the step between passes depends on the direction flown. Lanes are taken
    in blocks of about ``2 m`` (``m`` lanes: the smallest step that is wide enough), each
    ordered by a depth-first search that prefers short steps and must end in the block's
    lower part, so the next block can be entered: transits stay about ``m`` lanes long
    instead of crossing the whole area.
    """
    n = len(ys)
    if n == 1:
        return [(0, 1)]
    gap = min(abs(b - a) for a, b in itertools.pairwise(ys))
    m = max(1, math.ceil((need + 2.0 * abs(centre)) / max(gap, 1e-9) - 1e-9))
    bounds = list(range(0, n, 2 * m))
    if len(bounds) > 1 and n - bounds[-1] < 2 * m:
        bounds.pop()
    blocks = [(b, bounds[i + 1] if i + 1 < len(bounds) else n) for i, b in enumerate(bounds)]
    count = [0]

    def track(i: int, d: int) -> float:
        return ys[i] + centre * d

    def ok(i: int, d: int, j: int) -> bool:
        return abs(track(j, -d) - track(i, d)) >= need - 1e-6

    def dfs(path: list[tuple[int, int]], todo: set[int], end_below: int | None
            ) -> list[tuple[int, int]] | None:
        if not todo:
            return path if end_below is None or path[-1][0] < end_below else None
        count[0] += 1
        if count[0] > budget:
            return None
        i, d = path[-1]
        for j in sorted((j for j in todo if ok(i, d, j)), key=lambda j: (abs(j - i), j)):
            todo.discard(j)
            path.append((j, -d))
            r = dfs(path, todo, end_below)
            if r is not None:
                return r
            path.pop()
            todo.add(j)
        return None

    order: list[tuple[int, int]] = []
    for bi, (lo, hi) in enumerate(blocks):
        end_below = None if bi == len(blocks) - 1 else blocks[bi + 1][1] - m
        found = None
        starts = ([(j, dd) for j in range(lo, hi) for dd in (1, -1)] if not order else
                  [(j, -order[-1][1]) for j in range(lo, hi) if ok(*order[-1], j)])
        for j, dd in starts:
            found = dfs([(j, dd)], set(range(lo, hi)) - {j}, end_below)
            if found is not None or count[0] > budget:
                break
        if found is None:
            return None
        order.extend(found)
    return order


def _order_global(cells: list[list[tuple[int, float, float, float]]], centre: float,
                  need: float, lead: float, start: tuple[float, float], budget: int
                  ) -> list[tuple[int, int, int]] | None:
    """All passes of all cells in one order (cell, index in cell, direction), for when a
    cell has too few lanes to be flown on its own: consecutive passes fly opposite ways
    with leader tracks at least ``need`` apart, the next pass the nearest such (by the
    transit from one's end to the other's lead-in point, in the rotated frame)."""
    items = [(ci, i) for ci, cell in enumerate(cells) for i in range(len(cell))]
    count = [0]

    def ends(ci: int, i: int, d: int) -> tuple[tuple[float, float], tuple[float, float]]:
        _, y, x0, x1 = cells[ci][i]
        yl = y + centre * d
        return ((x0 - lead, yl), (x1, yl)) if d > 0 else ((x1 + lead, yl), (x0, yl))

    def dfs(path: list[tuple[int, int, int]], todo: set[tuple[int, int]]
            ) -> list[tuple[int, int, int]] | None:
        if not todo:
            return path
        count[0] += 1
        if count[0] > budget:
            return None
        ci, i, d = path[-1]
        here = ends(ci, i, d)
        cands = []
        for cj, j in todo:
            there = ends(cj, j, -d)
            if abs(there[0][1] - here[1][1]) >= need - 1e-6:
                cands.append((math.dist(here[1], there[0]), cj, j))
        for _, cj, j in sorted(cands):
            todo.discard((cj, j))
            path.append((cj, j, -d))
            r = dfs(path, todo)
            if r is not None:
                return r
            path.pop()
            todo.add((cj, j))
        return None

    firsts = sorted(((math.dist(start, ends(ci, i, d)[0]), ci, i, d)
                     for ci, i in items for d in (1, -1)))
    for _, ci, i, d in firsts:
        r = dfs([(ci, i, d)], set(items) - {(ci, i)})
        if r is not None or count[0] > budget:
            return r
    return None


def best_angle(area: Polygon, sweep: FormationSweep, spacing: float) -> float:
    """The transect course (degrees, 0..179) with the fewest passes, then the shortest."""
    def key(a: float) -> tuple[int, float, float]:
        lanes = _lanes(_rotated(area, a), sweep, spacing)
        n = sum(len(s) for _, s in lanes)
        return n, round(sum(x1 - x0 for _, s in lanes for x0, x1 in s), 1), a

    # a 5-degree scan, then 1-degree steps around its best (the count changes slowly)
    coarse = min(key(float(a)) for a in range(0, 180, 5))
    fine = min(key(float((coarse[2] + da) % 180)) for da in range(-4, 5))
    return fine[2]


def check_area(area: BaseGeometry, what: str = "area") -> Polygon:
    """``area`` as a valid polygon with an inside; raises :class:`MissionError` naming the
    problem (empty, self-intersecting, several parts)."""
    if not isinstance(area, Polygon) or area.is_empty:
        raise MissionError(f"{what} is empty (no area inside its polygon)")
    if not area.is_valid:
        why = shapely.is_valid_reason(area)
        raise MissionError(f"{what} polygon is not simple ({why}): a self-intersecting "
                           f"polygon has no meaningful inside")
    if area.area <= _MIN_PIECE_AREA_M2:
        raise MissionError(f"{what} is empty (no area inside its polygon)")
    return area


def plan_survey(area: Polygon, sweep: FormationSweep, *, side_overlap: float = 0.2,
                angle_deg: float | None = None, lead_in: float | None = None,
                run_out: float | None = None, footprint_along: float | None = None,
                start: tuple[float, float] = (0.0, 0.0), turns: str = "skip") -> SurveyPlan:
    """Plan the survey of ``area`` (local metres) by a formation with ``sweep``.

    ``side_overlap`` in [0, 1): fraction of a footprint neighbouring passes share;
    ``angle_deg``: the lanes' course (None: fewest passes); ``lead_in`` (default: 1.5
    turn radii, at least 50 m) and ``run_out`` (m, default: the lead-in) extend each
    pass before and after the area;
    ``footprint_along`` (m) with the across footprint checks the footprint is smaller than
    the area; ``start`` is where the aircraft come from (the first cell is the nearest);
    ``turns``: ``skip`` skips lanes closer than two turn radii (Mission Planner's way),
    ``bulb`` flies every lane in turn and turns between lanes that close in a bulb turn
    (:func:`_bulb`: longer turns, no transits; any lane spacing can be flown).

    Raises :class:`MissionError` for an empty or self-intersecting polygon, a footprint
    covering the whole area, an overlap out of range, or lanes the formation cannot turn
    between even skipping lanes.
    """
    area = check_area(area)
    if turns not in TURNS:
        raise MissionError(f"turns {turns!r} is not one of {', '.join(TURNS)}")
    if not (math.isfinite(side_overlap) and 0.0 <= side_overlap < 1.0):
        raise MissionError(f"side overlap must be in [0, 1), not {side_overlap!r}")
    rect = area.minimum_rotated_rectangle
    xy = list(rect.exterior.coords)
    sides = sorted((math.dist(xy[0], xy[1]), math.dist(xy[1], xy[2])))
    fp = sorted((sweep.footprint, footprint_along if footprint_along else sweep.footprint))
    if fp[0] >= sides[0] and fp[1] >= sides[1]:
        raise MissionError(f"the footprint ({sweep.footprint:.0f} m) is larger than the area "
                           f"({sides[0]:.0f} x {sides[1]:.0f} m): one image sees it all")
    spacing = sweep.width - side_overlap * sweep.footprint
    if spacing <= 0.0:
        raise MissionError(f"side overlap {side_overlap:g} leaves no lane spacing for a "
                           f"{sweep.width:.1f} m swath")
    angle = best_angle(area, sweep, spacing) if angle_deg is None else float(angle_deg) % 360
    lead = max(1.5 * sweep.turn_radius, 50.0) if lead_in is None else float(lead_in)
    run_out = lead if run_out is None else float(run_out)
    if not (math.isfinite(lead) and lead >= 0.0 and math.isfinite(run_out) and run_out >= 0):
        raise MissionError(f"lead-in and run-out must be >= 0 m, not {lead!r}, {run_out!r}")
    lanes = _lanes(_rotated(area, angle), sweep, spacing)
    cells = _cells(lanes)
    # the lateral step two consecutive passes need: two turn radii, or none with bulb turns
    need = 2.0 * sweep.turn_radius if turns == "skip" else 0.0
    ux, uy = _course_vectors(angle)

    def world(x: float, y: float) -> tuple[float, float]:
        # rotated frame (x along the course, y to its left) back to east/north
        return (x * ux - y * uy, x * uy + y * ux)

    def pass_of(ci: int, i: int, d: int) -> Pass:
        _, y, x0, x1 = cells[ci][i]
        yl = y + sweep.centre * d
        a, b = (x0, x1) if d > 0 else (x1, x0)
        return Pass(ci, i, world(a - d * lead, yl), world(b + d * run_out, yl),
                    world(a, yl), world(b, yl))

    orders: list[list[tuple[int, int]]] = []
    for cell in cells:
        order = _order([y for _, y, _, _ in cell], sweep.centre, need, ORDER_SEARCH_BUDGET)
        if order is None:
            break
        orders.append(order)
    passes: list[Pass] = []
    if len(orders) == len(cells):
        todo = list(range(len(cells)))
        while todo:
            def seq(ci: int, flip: bool) -> list[tuple[int, int]]:
                return [(i, -d) for i, d in reversed(orders[ci])] if flip else orders[ci]
            choices = [(ci, flip) for ci in todo for flip in (False, True)
                       if not passes or turnable(passes[-1], pass_of(ci, *seq(ci, flip)[0]),
                                                 need)]
            if not choices:
                break
            pos = passes[-1].end if passes else start
            ci, flip = min(choices,
                           key=lambda cf: math.dist(pos, pass_of(cf[0], *seq(*cf)[0]).start))
            todo.remove(ci)
            passes.extend(pass_of(ci, i, d) for i, d in seq(ci, flip))
        if todo:
            passes = []
    if not passes:
        ux_, uy_ = ux, uy  # start in the rotated frame: the inverse of world()
        rs = (start[0] * ux_ + start[1] * uy_, -start[0] * uy_ + start[1] * ux_)
        glob = _order_global(cells, sweep.centre, need, lead, rs, ORDER_SEARCH_BUDGET)
        if glob is None:
            n = sum(len(c) for c in cells)
            raise MissionError(
                f"lane spacing {spacing:.0f} m: the formation cannot turn between the "
                f"{n} passes even skipping lanes (its U-turn needs {need:.0f} m between "
                f"tracks at turn radius {sweep.turn_radius:.0f} m); fly a tighter "
                f"formation, slower, a larger area, or bulb turns (--turns bulb)")
        passes = [pass_of(ci, i, d) for ci, i, d in glob]
    skip = max([1, *(abs(b.lane - a.lane) for a, b in itertools.pairwise(passes)
                     if a.cell == b.cell)])
    return SurveyPlan(tuple(passes), angle, spacing, skip, len(cells), sweep, lead, run_out,
                      turns)


def swath_strips(tracks: Sequence[Sequence[tuple[float, float]]], width: float
                 ) -> BaseGeometry:
    """The ground seen along ``tracks`` (polylines, m) by a sensor ``width`` metres across:
    each track buffered by half the width with flat ends."""
    parts = [LineString(t).buffer(0.5 * width, cap_style="flat")
             for t in tracks if len(t) >= 2]
    return shapely.union_all(parts) if parts else Polygon()
