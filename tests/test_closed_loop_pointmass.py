"""Closed loop on point-mass aircraft: ``predictive`` vs ``thesis``, a V of 3 through a 90° turn.

The leader flies north at 20 m/s climbing 3 ft/s (as in the thesis's runs), turns 90° right
at 60 s banking 20°, and flies on; two followers hold slots 30 m behind and 30 m either side.
They see the leader through a 5 Hz radio link delivering each sample 0, 1 or 3 s late. Errors
are measured against the *true* leader. ``test_report`` prints the table (visible with
``-s`` or ``-rA``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from hil.pointmass import FT, FormationRun, PointMassAircraft, simulate_formation
from supervisor.model import AircraftLimits, G, LocalState, Mode

DELAYS = (0.0, 1.0, 3.0)
ALGORITHMS = ("thesis", "predictive")
FOLLOWERS = ("right", "left")  # right = inside of the right turn, left = outside
CLIMB = 3.0 * FT

Runs = dict[tuple[str, float], FormationRun]


@pytest.fixture(scope="module")
def runs() -> Runs:
    return {(alg, d): simulate_formation(alg, delay=d, climb_rate=CLIMB)
            for alg in ALGORITHMS for d in DELAYS}


def worst(run: FormationRun, window: str, attr: str = "rms_total") -> float:
    return max(getattr(run.metrics(f, window), attr) for f in FOLLOWERS)


def table(runs: Runs) -> str:
    head = (f"{'algorithm':<11}{'delay':>6} {'follower':<9}{'turn RMS':>9}{'turn max':>9}"
            f"{'all RMS':>8}{'after':>7}{'along':>7}{'cross':>7}{'up':>6}"
            f"{'maint%':>7}{'min sep':>8}")
    lines = [head, "-" * len(head)]
    for (alg, d), run in runs.items():
        for f in FOLLOWERS:
            t, a, s = run.metrics(f, "turn"), run.metrics(f, "all"), run.metrics(f, "after")
            lines.append(
                f"{alg:<11}{d:>5.0f}s {f:<9}{t.rms_total:>9.2f}{t.max_total:>9.2f}"
                f"{a.rms_total:>8.2f}{s.rms_total:>7.2f}{a.rms_along:>7.2f}{a.rms_cross:>7.2f}"
                f"{a.rms_up:>6.2f}{100 * a.mode_fraction['maintain']:>7.0f}"
                f"{a.min_separation:>8.1f}")
    lines.append("")
    for d in DELAYS:
        th, pr = runs[("thesis", d)], runs[("predictive", d)]
        lines.append(f"delay {d:.0f} s: worst-follower RMS, predictive/thesis = "
                     f"turn {worst(pr, 'turn'):.2f}/{worst(th, 'turn'):.2f} m "
                     f"(x{worst(pr, 'turn') / worst(th, 'turn'):.2f}), "
                     f"whole flight {worst(pr, 'all'):.2f}/{worst(th, 'all'):.2f} m "
                     f"(x{worst(pr, 'all') / worst(th, 'all'):.2f})")
    return "\n".join(lines)


def test_report(runs: Runs, capsys: pytest.CaptureFixture[str],
                record_property: Callable[[str, object], None]) -> None:
    text = table(runs)
    record_property("closed_loop_table", text)
    with capsys.disabled():
        print("\n\nV of 3, 90 deg turn at 20 deg bank, leader climbing 3 ft/s, 5 Hz link; "
              "slot errors (m) against the true leader, windows: turn = 40 s from the "
              "turn's start, after = straight flight after it, all = from 15 s\n" + text)
    lines = text.splitlines()
    assert len(lines) == 2 + len(runs) * len(FOLLOWERS) + 1 + len(DELAYS)
    # every row says what the run measured (not only how many rows there are)
    rows = {(r[0], float(r[1].removesuffix("s")), r[2]): [float(v) for v in r[3:]]
            for r in (line.split() for line in lines[2:2 + len(runs) * len(FOLLOWERS)])}
    assert len(rows) == len(runs) * len(FOLLOWERS)
    for (alg, d), run in runs.items():
        for f in FOLLOWERS:
            t, a, s = run.metrics(f, "turn"), run.metrics(f, "all"), run.metrics(f, "after")
            want = [t.rms_total, t.max_total, a.rms_total, s.rms_total, a.rms_along,
                    a.rms_cross, a.rms_up]
            assert rows[(alg, d, f)][:7] == pytest.approx(want, abs=0.006), (alg, d, f)
            assert rows[(alg, d, f)][8] == pytest.approx(a.min_separation, abs=0.06)
    for d, line in zip(DELAYS, lines[-len(DELAYS):], strict=True):
        th, pr = runs[("thesis", d)], runs[("predictive", d)]
        assert line.startswith(f"delay {d:.0f} s:")
        assert f"(x{worst(pr, 'turn') / worst(th, 'turn'):.2f})" in line


@pytest.mark.parametrize("delay", DELAYS)
def test_predictive_far_smaller_slot_error_than_thesis(runs: Runs, delay: float) -> None:
    th, pr = runs[("thesis", delay)], runs[("predictive", delay)]
    for window in ("turn", "all"):
        assert worst(pr, window) < worst(th, window) / 3.0, window
    for f in FOLLOWERS:  # follower by follower, too
        assert pr.metrics(f, "turn").rms_total < th.metrics(f, "turn").rms_total / 3.0


def test_thesis_baseline_loses_the_slot_in_the_turn(runs: Runs) -> None:
    """The baseline reproduces the thesis's trouble: fixed offsets and the leader's speed
    cannot follow a turning slot, and late data makes it worse."""
    for d in DELAYS:
        assert worst(runs[("thesis", d)], "turn") > 25.0
        assert worst(runs[("thesis", d)], "after") > 25.0  # and it never gets it back
    assert worst(runs[("thesis", 3.0)], "turn", "max_total") > 70.0


@pytest.mark.parametrize(("delay", "turn_rms", "turn_max"),
                         [(0.0, 5.0, 10.0), (1.0, 8.0, 16.0), (3.0, 15.0, 35.0)])
def test_predictive_holds_the_v_through_the_turn(runs: Runs, delay: float, turn_rms: float,
                                                 turn_max: float) -> None:
    pr = runs[("predictive", delay)]
    assert worst(pr, "turn") < turn_rms
    assert worst(pr, "turn", "max_total") < turn_max
    assert worst(pr, "all", "max_total") < 50.0  # never loses the formation
    for f in FOLLOWERS:
        m = pr.metrics(f, "all")
        assert m.min_separation > 20.0  # well outside the personal space (10 m)
        assert m.mode_fraction["unattended"] == 0.0
        assert m.mode_fraction["maintain"] > 0.8


@pytest.mark.parametrize("delay", DELAYS)
def test_predictive_straight_flight_and_climb(runs: Runs, delay: float) -> None:
    pr, th = runs[("predictive", delay)], runs[("thesis", delay)]
    for f in FOLLOWERS:
        for window in ("before", "after"):
            m = pr.metrics(f, window)
            assert m.rms_total < 3.0 and m.mode_fraction["maintain"] == 1.0
        # the climbing leader: dead-reckoned altitude plus lag feed-forward
        assert pr.metrics(f, "all").rms_up < 0.5
        assert th.metrics(f, "all").rms_up > CLIMB * (delay + 1.0)


def test_predictive_the_inside_follower_meets_10_m_with_3_s_late_data(runs: Runs) -> None:
    """The inside follower keeps under 10 m RMS through the turn with 3 s old data; the
    outside one cannot quite (see docs/formation-algorithms.md: it must fly 26 of its 28 m/s
    maximum around the turn and learns of the turn 3 s late), but stays under 15 m."""
    assert runs[("predictive", 3.0)].metrics("right", "turn").rms_total < 10.0


def test_predictive_joins_from_afar() -> None:
    """Thesis §4.3: from far behind, close faster than the leader, then hold the slot."""
    offsets = {"right": (150.0, -400.0, -30.0), "left": (-200.0, -300.0, 20.0)}
    pr = simulate_formation("predictive", duration=150.0, start_offsets=offsets,
                            turn_at=100.0, settle_s=0.0, turn_window_s=20.0)
    th = simulate_formation("thesis", duration=150.0, start_offsets=offsets,
                            turn_at=100.0, settle_s=0.0, turn_window_s=20.0)
    for f in FOLLOWERS:
        errs = [math.hypot(*e) for e in pr.errors[f]]
        joined = next(i for i, e in enumerate(errs) if e < 5.0)
        assert pr.times[joined] < 80.0
        assert pr.modes[f][-1] == Mode.MAINTAIN
        assert pr.metrics(f, "before").min_separation > 15.0
        assert max(errs[joined:]) < 30.0
        # the thesis flies the leader's speed: it cannot close the along-track gap
        assert math.hypot(*th.errors[f][-1]) > 100.0


# ------------------------------------------------------------------ the point mass itself


def test_point_mass_turn_is_coordinated_and_bank_limited() -> None:
    lim = AircraftLimits(max_bank=math.radians(30.0))
    ac = PointMassAircraft(LocalState(0, 0, 100, 20, 0, 0, 0), lim)
    ac.set_targets(heading=math.radians(170.0))
    banks = []
    for _ in range(200):
        ac.step(0.02)
        banks.append(ac.bank)
    assert max(banks) <= lim.max_bank
    assert max(banks) == pytest.approx(lim.max_bank, rel=1e-3)
    assert ac.turn_rate == pytest.approx(G * math.tan(ac.bank) / 20.0)
    assert ac.state().turn_rate == pytest.approx(ac.turn_rate)
    for _ in range(1500):
        ac.step(0.02)
    assert ac.state().course == pytest.approx(math.radians(170.0), abs=1e-3)


def test_point_mass_speed_and_climb_limits_and_wind() -> None:
    lim = AircraftLimits()
    ac = PointMassAircraft(LocalState(0, 0, 100, 20, 0, 0, 0), lim, wind=(5.0, 0.0))
    ac.set_targets(speed=99.0, altitude=400.0)
    vs = []
    for _ in range(1000):
        ac.step(0.02)
        vs.append(ac.climb)
    assert ac.airspeed == pytest.approx(lim.max_speed, abs=0.05)
    assert max(vs) == pytest.approx(lim.max_climb_rate, rel=1e-3)
    s = ac.state()
    assert s.ve == pytest.approx(ac.airspeed * math.sin(ac.heading) + 5.0)
    assert s.vn == pytest.approx(ac.airspeed * math.cos(ac.heading))
    assert s.ground_speed > ac.airspeed - 5.0
    with pytest.raises(ValueError, match="not finite"):
        ac.set_targets(heading=math.nan)
    with pytest.raises(ValueError, match="dt"):
        ac.step(0.0)


def test_predictive_under_10_m_with_3_s_late_data_in_a_15_deg_bank_turn() -> None:
    """With a gentler leader turn (15° bank, 7.5°/s) both followers keep under 10 m RMS
    through the turn with 3 s old data, and the thesis is still far off."""
    pr = simulate_formation("predictive", delay=3.0, climb_rate=CLIMB,
                            leader_bank=math.radians(15.0))
    th = simulate_formation("thesis", delay=3.0, climb_rate=CLIMB,
                            leader_bank=math.radians(15.0))
    assert worst(pr, "turn") < 10.0
    assert worst(pr, "turn") < worst(th, "turn") / 3.0
