"""What the rules decided in one tick, and the safe decision used when they cannot decide.

The command encoder turns a :class:`Decision` into ``SUP_Command``:

* ``module`` names whose proposal reaches the autopilot; ``BLEND`` mixes proposals with
  ``weights`` (summing to 1); ``FAILSAFE`` flies ``action`` (``hold_heading`` with the
  targets in ``heading``/``altitude``/``speed``, ``loiter``, ``return_home``);
  ``NONE`` commands nothing;
* ``in_control`` False releases the autopilot to fly its own plan (``Command.release()``);
* ``new_leader_id`` / ``formation_index`` are one-tick requests (succession, operator);
  ``leader_reason`` says why the leader changes (logged); ``rank_first`` re-ranks the
  succession list (the operator's change-leader: that aircraft becomes rank 0);
* ``loiter_seq`` is the ``seq`` of the operator's loiter here in force (the rules'
  ``operator-loiter`` fact; None: none): the host captures the loiter centre once per
  command and keeps it while this stays the same, whatever wins meanwhile; the claim
  that flies it has ``action`` ``loiter_here``;
* ``fallback`` True means the rules failed this tick and :func:`safe_default` decided.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from supervisor.model import Mode, Module, Zone
from supervisor.rules.facts import TickInput

ACTIONS = ("none", "hold_heading", "loiter", "return_home", "release", "loiter_here")


@dataclass(frozen=True, slots=True)
class Decision:
    """The outcome of one decision tick (see the module docstring)."""

    module: Module
    mode: Mode
    in_control: bool
    action: str = "none"
    weights: Mapping[Module, float] = field(default_factory=dict)
    heading: float | None = None
    altitude: float | None = None
    speed: float | None = None
    new_leader_id: int | None = None
    formation_index: int | None = None
    rank_first: int | None = None
    leader_reason: str = ""
    agent_enabled: bool = True
    loiter_seq: int | None = None
    fallback: bool = False
    reason: str = ""
    rule: str = ""
    priority: int = 0
    mode_times: Mapping[Mode, float] = field(default_factory=dict)


def safe_default(inp: TickInput | None, *, agent_enabled: bool, reason: str,
                 mode_times: Mapping[Mode, float] | None = None) -> Decision:
    """The decision when the rules failed this tick (runtime error, no settling, no decision).

    Choice: hand control back to the autopilot (``in_control`` False), which then flies its
    own plan and its own failsafes; that is the state a supervisor crash would also leave,
    and the one the autopilot is certified for. One exception: when a peer is inside the
    emergency space and the collision avoidance module has a proposal, releasing could fly
    into the peer, so collision avoidance alone is kept in control. Never when the agent is
    switched off or the own telemetry is stale (then nothing we command can be trusted).
    """
    times = dict(mode_times or {})
    release = Decision(Module.NONE, Mode.FAILSAFE, False, "release",
                       agent_enabled=agent_enabled, fallback=True, reason=reason,
                       rule="safe-default", mode_times=times)
    if inp is None or not agent_enabled:
        return release
    if not inp.own.telemetry_age <= inp.config.telemetry_stale_s:  # also catches NaN
        return release
    emergency = any(str(p.zone) == Zone.EMERGENCY.value for p in inp.peers)
    ca = next((p for p in inp.proposals if p.source == Module.COLLISION_AVOIDANCE), None)
    if emergency and ca is not None and any(
            v is not None for v in (ca.heading, ca.altitude, ca.speed)):
        return Decision(Module.COLLISION_AVOIDANCE, Mode.COLLISION_AVOIDANCE, True, "none",
                        weights={Module.COLLISION_AVOIDANCE: 1.0}, agent_enabled=True,
                        fallback=True, reason=f"{reason}; emergency space: collision "
                        "avoidance kept in control", rule="safe-default", mode_times=times)
    return release
