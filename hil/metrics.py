"""Flight metrics of a bench run, and its outputs (metrics.json, trajectories CSV).

Metrics that cannot flatter:

* Slot errors are measured against the TRUE leader (not what the follower believed), in the
  leader's frame, for every aircraft for all the time it is a follower (not only the
  scenario's followers): against the leader it follows in its current formation, as
  recorded per sample (``Sample.leader_id``).
* While the formation is split (two or more live supervisors each believe they lead; a
  dead supervisor believes nothing), every aircraft outside the main group (the original
  leader's group, else the largest) is out of the formation, its slot error taken against
  its slot in the scenario's formation relative to the main group's leader.
* A follower "loses the formation" when its slot error exceeds ``loss_threshold`` after the
  join phase, or when it is outside the main group; each such excursion counts once.
* Turns are the main leader's own turns: its course rate, smoothed over ``TURN_SMOOTH_S``,
  above a fraction of the flight's peak leader turn rate (with a small floor) for at least
  ``TURN_MIN_S``, plus ``TURN_SETTLE_S`` of recovery, so a large formation's slow turns are
  turns too and the course wobble turbulence gives the leader in straight flight is not.
* The minimum separation is reported for the whole flight and after the join.
* Formation splits: episodes, time split, time to re-merge of each; time each aircraft
  spent as leader.
"""

from __future__ import annotations

import bisect
import csv
import itertools
import json
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil.bench import VIRTUAL_ID, BenchResult, Sample, build_formation, slot_error
from hil.mission_metrics import mission_metrics
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.spec import FormationSpec

MODES = ("unattended", "synchronization", "maintain", "collision_avoidance", "navigation",
         "failsafe")


def loss_threshold(spacing: float) -> float:
    """Slot error (m) beyond which a follower is out of the formation."""
    return max(50.0, 1.5 * spacing)


TURN_FRACTION = 0.3
"""A turn: the leader's smoothed course rate above this fraction of its peak in the flight."""
TURN_FLOOR = math.radians(0.25)
"""...and above this floor (rad/s), so turbulence in straight flight is no turn."""
TURN_SMOOTH_S = 10.0
"""Width (s) of the central difference that smooths the leader's course rate. In 8 m/s
wind with light turbulence the leader's course swings by a few degrees every few seconds:
over 2 s that reads as 1-3 deg/s, a turn's rate, over 10 s under 1 deg/s."""
TURN_MIN_S = 4.0
"""A turn lasts at least this long above the threshold (s); shorter excursions are
turbulence."""
TURN_SETTLE_S = 15.0
"""Recovery after a turn that still belongs to it (s)."""


def course_rates(samples: list[Sample]) -> list[tuple[float, float]]:
    """``(t, |course rate|)`` of one aircraft's samples (sorted by time), each rate the
    central difference over ``TURN_SMOOTH_S`` (shorter at the ends)."""
    ss = sorted(samples, key=lambda s: s.t)
    ts = [s.t for s in ss]
    out = []
    half = 0.5 * TURN_SMOOTH_S
    for s in ss:
        a = bisect.bisect_left(ts, s.t - half - 1e-9)
        b = bisect.bisect_right(ts, s.t + half + 1e-9) - 1
        dt = ts[b] - ts[a]
        rate = abs(math.remainder(ss[b].course - ss[a].course, 2 * math.pi)) / dt \
            if dt > 0 else 0.0
        out.append((s.t, rate))
    return out


def turn_times(samples: list[Sample], leader_id: int,
               leaders: dict[float, int] | None = None) -> set[float]:
    """Sample times in the leader's turns: while its smoothed course rate exceeds
    ``max(TURN_FLOOR, TURN_FRACTION * peak)`` (peak: the flight's fastest leader turn), and
    for ``TURN_SETTLE_S`` after (the followers' recovery belongs to the turn).

    ``leaders`` maps a time to the aircraft leading the main group then (succession);
    default ``leader_id`` throughout."""
    by_ac: dict[int, list[Sample]] = defaultdict(list)
    for s in samples:
        by_ac[s.aircraft].append(s)
    rates = {i: dict(course_rates(ss)) for i, ss in by_ac.items()}
    times = sorted({s.t for s in samples})
    series = []
    for t in times:
        lead = leaders.get(t, leader_id) if leaders else leader_id
        r = rates.get(lead, {}).get(t)
        if r is not None:
            series.append((t, r))
    peak = max((r for _, r in series), default=0.0)
    threshold = max(TURN_FLOOR, TURN_FRACTION * peak)
    spans: list[tuple[float, float]] = []  # (first, last) time above the threshold
    start: float | None = None
    last = -math.inf
    for t, r in series:
        if r > threshold:
            start = t if start is None else start
            last = t
        elif start is not None:
            spans.append((start, last))
            start = None
    if start is not None:
        spans.append((start, last))
    spans = [(a, b) for a, b in spans if b - a >= TURN_MIN_S]
    out: set[float] = set()
    k = 0
    for t, _ in series:
        while k < len(spans) and t > spans[k][1] + TURN_SETTLE_S:
            k += 1
        if k < len(spans) and spans[k][0] <= t:
            out.add(t)
    return out


def _phase(errors: list[float]) -> dict[str, float]:
    return {"rms": _rms(errors), "max": max(errors, default=math.nan), "samples": len(errors)}


def _rms(v: list[float]) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else math.nan


@dataclass(frozen=True, slots=True)
class Instant:
    """Who leads whom at one sample time."""

    main_leader: int
    leaders: frozenset[int]
    main_group: frozenset[int]

    @property
    def split(self) -> bool:
        """Two or more aircraft believe they lead."""
        return len(self.leaders) >= 2


def formation_at(ss: list[Sample], original_leader: int) -> Instant:
    """The formation's groups at one instant from the samples ``ss`` of that time.

    A live supervisor belongs to the group of the leader it follows (``leader_id``); a dead
    one (``leader_id`` None) believes nothing. The main group is the largest; of groups as
    large, the original leader's, else the lowest leader id's (a leader cut off from its
    followers, whose radio died, does not make the formation that re-formed without it the
    splinter). Dead aircraft are counted with the main group (their slot errors decide)."""
    group: dict[int, int] = {s.aircraft: s.leader_id for s in ss if s.leader_id is not None}
    leaders = frozenset(i for i, lead in group.items() if lead == i)
    if not group:
        main = original_leader
    else:
        sizes: defaultdict[int, int] = defaultdict(int)
        for lead in group.values():
            sizes[lead] += 1
        pool = leaders or frozenset(sizes)
        main = min(pool, key=lambda i: (-sizes.get(i, 0), i != original_leader, i))
    members = frozenset(s.aircraft for s in ss
                        if s.leader_id is None or s.leader_id == main or s.aircraft == main)
    return Instant(main, leaders, members)


class _Slots:
    """Slot geometry of the scenario's formation led by a given aircraft (cached)."""

    def __init__(self, res: BenchResult) -> None:
        self.res = res
        self._base: FormationSpec | None = None
        self._cache: dict[tuple[int, int], SlotGeometry | None] = {}

    def get(self, leader: int, aircraft: int) -> SlotGeometry | None:
        key = (leader, aircraft)
        if key not in self._cache:
            g = None
            try:
                if self._base is None:
                    self._base = build_formation(self.res.scenario)
                f = self._base
                if leader != self.res.leader_id:
                    f = f.with_leader(self.res.names[leader])
                g = f.slot_geometry(self.res.names[aircraft])
            except Exception:
                g = None
            self._cache[key] = g
        return self._cache[key]


def _weights(times: list[float]) -> dict[float, float]:
    """Each sample time's share of the flight (s): the step to the next sample."""
    w: dict[float, float] = {}
    for a, b in itertools.pairwise(times):
        w[a] = b - a
    if times:
        steps = sorted(w.values())
        w[times[-1]] = steps[len(steps) // 2] if steps else 0.0
    return w


def _separation(by_t: dict[float, list[Sample]], names: dict[int, str], after: float
                ) -> tuple[float, float, tuple[str, str]]:
    min_sep, min_at, min_pair = math.inf, math.nan, ("", "")
    for t, ss in by_t.items():
        if t < after:
            continue
        for a, b in itertools.combinations([s for s in ss if s.aircraft != VIRTUAL_ID], 2):
            d = math.dist((a.x, a.y, a.z), (b.x, b.y, b.z))
            if d < min_sep:
                min_sep, min_at = d, t
                min_pair = (names[a.aircraft], names[b.aircraft])
    return min_sep, min_at, min_pair


def split_episodes(instants: list[tuple[float, Instant]], weights: dict[float, float]
                   ) -> dict[str, Any]:
    """Split episodes (two or more leaders at once): count, total time split, time to
    re-merge of each (None if still split at the end) and the worst."""
    episodes: list[dict[str, Any]] = []
    start: float | None = None
    total = 0.0
    for t, inst in instants:
        if inst.split:
            total += weights.get(t, 0.0)
            if start is None:
                start = t
        elif start is not None:
            episodes.append({"start_s": start, "remerge_s": round(t - start, 3)})
            start = None
    if start is not None:
        episodes.append({"start_s": start, "remerge_s": None})
    times = [e["remerge_s"] for e in episodes if e["remerge_s"] is not None]
    return {"episodes": len(episodes), "time_split_s": round(total, 3),
            "worst_remerge_s": max(times) if times else None,
            "unmerged_at_end": start is not None, "list": episodes}


def compute_metrics(res: BenchResult) -> dict[str, Any]:
    """Per aircraft: slot error RMS/max (along, cross, vertical, total) for the time it was a
    follower after the join, the total's RMS/max in straight flight and in the leader's
    turns (:func:`turn_times`), formation losses and time out of formation, time in each
    mode, time as leader, collision-avoidance activations; formation splits; minimum
    separation (whole flight and after the join); real-time factor."""
    sc = res.scenario
    by_ac: dict[int, list[Sample]] = defaultdict(list)
    by_t: dict[float, list[Sample]] = defaultdict(list)
    for s in res.samples:
        by_ac[s.aircraft].append(s)
        by_t[s.t].append(s)
    times = sorted(by_t)
    weights = _weights(times)
    instants = [(t, formation_at(by_t[t], res.leader_id)) for t in times]
    inst_at = dict(instants)
    has_beliefs = any(s.leader_id is not None for s in res.samples)
    threshold = loss_threshold(sc.spacing)
    turning = turn_times(res.samples, res.leader_id,
                         {t: i.main_leader for t, i in instants})
    slots = _Slots(res)
    out_aircraft: dict[str, Any] = {}
    for i, ss in sorted(by_ac.items()):
        if i == VIRTUAL_ID:  # a virtual leader is the reference, not an aircraft
            continue
        ss = sorted(ss, key=lambda s: s.t)
        name = res.names[i]
        modes: defaultdict[str, int] = defaultdict(int)
        for s in ss:
            modes[s.mode] += 1
        ca = sum(1 for a, b in itertools.pairwise(ss)
                 if b.module in ("collision_avoidance", "blend")
                 and a.module not in ("collision_avoidance", "blend"))
        as_leader = sum(weights.get(s.t, 0.0) for s in ss
                        if (s.leader_id == i if has_beliefs
                            else inst_at[s.t].main_leader == i))
        entry: dict[str, Any] = {
            "aircraft_id": i,
            "role": "leader" if i == res.leader_id else "follower",
            "mode_percent": {m: round(100.0 * modes.get(m, 0) / len(ss), 2) for m in MODES},
            "collision_avoidance_activations": ca,
            "time_as_leader_s": round(as_leader, 3),
        }
        # this aircraft's follower samples after the join: (sample, errors, forced out)
        flown: list[tuple[Sample, tuple[float, float, float], bool]] = []
        for s in ss:
            inst = inst_at[s.t]
            if s.t < sc.join_s or inst.main_leader == i:
                continue
            outside = inst.split and i not in inst.main_group
            err = (s.err_along, s.err_cross, s.err_up)
            if outside or math.isnan(s.err_along):
                err = _error_to(s, inst.main_leader, by_t[s.t], slots)
            if outside or not math.isnan(err[0]):
                flown.append((s, err, outside))
        if not flown and i == res.leader_id:
            out_aircraft[name] = entry
            continue
        measured = [(s, e) for s, e, _ in flown if not math.isnan(e[0])]
        along = [e[0] for _, e in measured]
        cross = [e[1] for _, e in measured]
        up = [e[2] for _, e in measured]
        total = [math.sqrt(a * a + c * c + u * u) for a, c, u in zip(along, cross, up,
                                                                    strict=True)]
        tot_at = {s.t: v for (s, _), v in zip(measured, total, strict=True)}
        losses, was_out, out_n, out_s = 0, False, 0, 0.0
        for s, _, outside in flown:
            is_out = outside or tot_at.get(s.t, 0.0) > threshold
            if is_out and not was_out:
                losses += 1
            was_out = is_out
            out_n += is_out
            out_s += weights.get(s.t, 0.0) if is_out else 0.0
        entry.update({
            "follower_s": round(sum(weights.get(s.t, 0.0) for s, _, _ in flown), 3),
            "slot_error_rms": {"along": _rms(along), "cross": _rms(cross), "up": _rms(up),
                               "total": _rms(total)},
            "slot_error_max": {"along": max(map(abs, along), default=math.nan),
                               "cross": max(map(abs, cross), default=math.nan),
                               "up": max(map(abs, up), default=math.nan),
                               "total": max(total, default=math.nan)},
            "phases": {
                "straight": _phase([v for (s, _), v in zip(measured, total, strict=True)
                                    if s.t not in turning]),
                "turn": _phase([v for (s, _), v in zip(measured, total, strict=True)
                                if s.t in turning]),
            },
            "formation_losses": losses,
            "time_out_of_formation_s": round(out_s, 3),
            "time_out_of_formation_percent": round(100.0 * out_n / max(len(flown), 1), 2),
        })
        out_aircraft[name] = entry
    min_sep, min_at, min_pair = _separation(by_t, res.names, -math.inf)
    join_sep, join_at, join_pair = _separation(by_t, res.names, sc.join_s)
    return {
        "scenario": sc.name,
        "algorithm": res.algorithm,
        "duration_s": sc.duration_s,
        "join_s": sc.join_s,
        "link": {"latency_s": sc.latency_s, "jitter_s": sc.jitter_s, "loss": sc.loss},
        "loss_threshold_m": threshold,
        "aircraft": out_aircraft,
        "turn_time_s": round(sum(weights.get(t, 0.0) for t in turning if t >= sc.join_s), 3),
        "splits": split_episodes(instants, weights),
        "min_separation_m": min_sep,
        "min_separation_at_s": min_at,
        "min_separation_pair": list(min_pair),
        "min_separation_after_join_m": join_sep,
        "min_separation_after_join_at_s": join_at,
        "min_separation_after_join_pair": list(join_pair),
        "emergency_space_m": sc.emergency_space,
        "real_time_factor": sc.duration_s / res.wall_s if res.wall_s > 0 else math.inf,
        "wall_s": res.wall_s,
        "radio": res.radio,
        "supervisor_counters": {res.names[i]: {k: v for k, v in c.items() if v}
                                for i, c in res.supervisor_counters.items()},
        **({"mission": mission_metrics(res)} if sc.mission_file is not None or sc.operator
           else {}),
    }


def _error_to(s: Sample, leader: int, now: list[Sample], slots: _Slots
              ) -> tuple[float, float, float]:
    """``s``'s slot error against its slot in the scenario's formation led by ``leader``."""
    lead = next((x for x in now if x.aircraft == leader), None)
    g = slots.get(leader, s.aircraft) if lead is not None else None
    if lead is None or g is None:
        return math.nan, math.nan, math.nan
    return slot_error((s.x, s.y, s.z), (lead.x, lead.y, lead.z), lead.course, g.along,
                      g.cross, g.up)


def write_outputs(res: BenchResult, metrics: dict[str, Any], out: Path) -> list[Path]:
    """Write metrics.json and trajectories.csv into ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    mpath = out / "metrics.json"
    mpath.write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    tpath = out / "trajectories.csv"
    with tpath.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "aircraft", "name", "east_m", "north_m", "up_m", "course_deg",
                    "speed_mps", "mode", "module", "err_along_m", "err_cross_m", "err_up_m",
                    "leader", "role"])
        for s in res.samples:
            w.writerow([f"{s.t:.2f}", s.aircraft, res.names[s.aircraft], f"{s.x:.2f}",
                        f"{s.y:.2f}", f"{s.z:.2f}", f"{math.degrees(s.course):.2f}",
                        f"{s.speed:.2f}", s.mode, s.module, f"{s.err_along:.2f}",
                        f"{s.err_cross:.2f}", f"{s.err_up:.2f}",
                        "" if s.leader_id is None else res.names.get(s.leader_id, s.leader_id),
                        s.role])
    return [mpath, tpath]


def _fmt_s(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f} s"


def summary_table(metrics: dict[str, Any]) -> str:
    """A one-screen summary of a run."""
    lines = [f"scenario {metrics['scenario']} · algorithm {metrics['algorithm']} · "
             f"{metrics['duration_s']:.0f} s · link {metrics['link']['latency_s']:g} s "
             f"· real-time factor {metrics['real_time_factor']:.1f}x",
             f"{'aircraft':<10}{'role':<10}{'RMS along':>10}{'cross':>8}{'up':>8}{'total':>8}"
             f"{'straight':>9}{'turn':>6}{'max':>8}{'losses':>8}{'maintain%':>10}{'sync%':>7}"
             f"{'CA':>4}{'lead s':>8}"]
    for name, a in metrics["aircraft"].items():
        lead_s = f"{a.get('time_as_leader_s', 0.0):>8.0f}"
        if "slot_error_rms" not in a:
            lines.append(f"{name:<10}{a['role']:<10}{'':>10}{'':>8}{'':>8}{'':>8}{'':>9}"
                         f"{'':>6}{'':>8}{'':>8}{'':>10}{'':>7}"
                         f"{a['collision_avoidance_activations']:>4}{lead_s}")
            continue
        r, m = a["slot_error_rms"], a["slot_error_max"]
        ph = a["phases"]
        lines.append(f"{name:<10}{a['role']:<10}{r['along']:>10.1f}{r['cross']:>8.1f}"
                     f"{r['up']:>8.1f}{r['total']:>8.1f}{ph['straight']['rms']:>9.1f}"
                     f"{ph['turn']['rms']:>6.1f}{m['total']:>8.1f}"
                     f"{a['formation_losses']:>8}{a['mode_percent']['maintain']:>10.1f}"
                     f"{a['mode_percent']['synchronization']:>7.1f}"
                     f"{a['collision_avoidance_activations']:>4}{lead_s}")
    lines.append("RMS in m after the join, while a follower; straight / turn: RMS in straight "
                 "flight and in the leader's turns; lead s: time as leader")
    sp = metrics["splits"]
    lines.append(f"formation splits {sp['episodes']} ({sp['time_split_s']:.1f} s split, "
                 f"worst re-merge {_fmt_s(sp['worst_remerge_s'])}"
                 f"{', still split at the end' if sp['unmerged_at_end'] else ''})")
    lines.append(f"minimum separation {metrics['min_separation_m']:.1f} m "
                 f"({' / '.join(metrics['min_separation_pair'])} at "
                 f"{metrics['min_separation_at_s']:.0f} s), after the join "
                 f"{metrics['min_separation_after_join_m']:.1f} m "
                 f"({' / '.join(metrics['min_separation_after_join_pair'])} at "
                 f"{metrics['min_separation_after_join_at_s']:.0f} s); emergency space "
                 f"{metrics['emergency_space_m']:g} m")
    return "\n".join(lines)
