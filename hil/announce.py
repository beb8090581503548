"""The bench leader's intent: what its own plan is about to do, told the way a leader does.

A leader flying the scenario's legs (its autopilot's own plan, ``hil.nodes.OwnPlan``)
knows its turns before it flies them. :func:`plan_intent` says, at a state's time of
validity, what the plan commands then (heading rate, speed) and its current or next turn
(start, rate, end heading) as a :class:`supervisor.formation.intent.Intent`; the leader's
supervisor sends it as ``SUP_OwnIntent`` with that state (``Supervisor.intent_source``,
set by the bench). Scenario switch ``[leader] intent``: ``"on"``, ``"off"`` (nothing
announced: today's followers) or ``"lie"`` (every turn announced the other way round:
the followers' distrust path).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hil.nodes import AutopilotNode, OwnPlan
from supervisor.formation.intent import MAX_TURN_IN_S, AnnouncedTurn, Intent
from supervisor.model import LocalState

INTENT_MODES = ("on", "off", "lie")


def plan_intent(plan: OwnPlan, t: float, *, lie: bool = False) -> Intent | None:
    """The intent of ``plan`` at ``t`` (bench time, s): None when the plan has an unpaced
    turn (its rate is the autopilot's, not known) or a turn of a full circle or more (an
    end heading does not say how far). ``lie``: each turn mirrored (other direction, end
    heading mirrored about its start)."""
    legs = plan.leg_turns()
    if not legs or any(rate is None for _, _, _, rate, _ in legs):
        return None
    i = max((k for k, leg in enumerate(legs) if leg[0] <= t), default=0)
    t0, h_from, h_to, rate, speed = legs[i]
    assert rate is not None

    def turn(start: float, frm: float, to: float, r: float) -> AnnouncedTurn | None:
        d = to - frm
        if abs(d) < 1e-9 or abs(d) >= 2.0 * math.pi - 1e-6:
            return None
        if lie:
            d = -d
        return AnnouncedTurn(start, math.copysign(r, d), (frm + d) % (2.0 * math.pi))

    done = min(rate * max(t - t0, 0.0), abs(h_to - h_from))
    if t >= t0 and done < abs(h_to - h_from) - 1e-9:  # turning onto this leg
        now_turn = turn(t0, h_from, h_to, rate)
        if now_turn is None:
            return None
        return Intent(t, now_turn.rate, speed, now_turn)
    if i + 1 < len(legs) and legs[i + 1][0] - t <= MAX_TURN_IN_S:
        n0, nf, nto, nrate, _ = legs[i + 1]
        assert nrate is not None
        if abs(nto - nf) >= 2.0 * math.pi - 1e-6:
            return None
        return Intent(t, 0.0, speed, turn(n0, nf, nto, nrate))
    # the turn onto this leg is flown (its target held): still told, while the heading
    # settles onto it; None if the leg began without a turn
    return Intent(t, 0.0, speed, turn(t0, h_from, h_to, rate) if t >= t0 else None)


def intent_source(autopilot: AutopilotNode, mode: str
                  ) -> Callable[[LocalState], Intent | None] | None:
    """The leader supervisor's ``intent_source`` for ``mode`` (None for ``"off"``): the
    plan's intent at the state's time of validity while the autopilot flies its plan
    untouched (not while the supervisor steers it, nor on its slew back to the plan)."""
    if mode not in INTENT_MODES:
        raise ValueError(f"intent {mode!r} is not one of {', '.join(INTENT_MODES)}")
    plan = autopilot.plan
    if mode == "off" or plan is None:
        return None

    def source(own: LocalState) -> Intent | None:
        if not autopilot.flies_plan:
            return None
        return plan_intent(plan, own.t, lie=mode == "lie")

    return source
