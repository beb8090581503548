"""The one set of default timeouts and thresholds, for the config and the rules alike.

``[timeouts]`` of a supervisor config (``supervisor.config``) and the rule engine's
``config`` fact (``supervisor.rules.RuleConfig``) both default to these, and so do the rule
test cases of ``rules/tests`` (``supervisor rules test``): a rule is tested under the values
it flies with.

The stale-leader stages follow one another: leader data older than ``leader_stale_s``
starts the hold of its last heading, ``leader_hold_s`` later the loiter, ``loiter_s`` later
the return home; at ``leader_lost_s`` of silence succession replaces the leader, which ends
the chain. The shipped values make the hold last until succession (5 + 10 = 15 s): a blind
formation keeps its shape by every follower holding the same heading, and it re-forms on a
successor; loitering before that would send every follower round its own circle (on the
bench, a 20 s blackout in a turn then leaves followers 11.8 m from their slots 40 s later,
against under 10 m). The loiter and the return home are what an aircraft flies when nobody
can succeed (it is not in the succession list, or ``leader_lost_s`` is raised above the
chain).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Timeouts:
    """Data ages (s) that trigger the failsafe stages (see the module's docstring).

    Succession (``rules/succession.clp``): the k-th successor of a lost leader elects itself
    after ``leader_lost_s + (k - 1) * succession_grace_s`` (the grace must exceed a radio
    broadcast period plus the link latency, so the first successor is heard first); a
    better-ranked aircraft heard with fresh data for ``rejoin_confirm_s`` takes the lead
    back (against flapping on a lossy link). ``ready_grace_s``: systemd is told READY at the
    latest this long after start.
    """

    telemetry_stale_s: float = 1.0
    leader_stale_s: float = 5.0
    leader_hold_s: float = 10.0
    loiter_s: float = 60.0
    leader_lost_s: float = 15.0
    ready_grace_s: float = 10.0
    succession_grace_s: float = 3.0
    rejoin_confirm_s: float = 2.0


#: Battery below this (percent) makes the rules return home (``[battery] low_percent``).
LOW_BATTERY_PERCENT = 20.0

DEFAULTS = Timeouts()
