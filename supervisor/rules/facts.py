"""The facts the rules reason about: their templates, the tick's inputs, and sanitising.

The templates are the contract between the supervisor and the rule files, so they are defined
here, by the host, and built into every rule environment before any rule file
(``supervisor rules templates`` prints them; ``rules/README.md`` documents them). Rule files
may define templates of their own for their own bookkeeping, but never redefine these.

Three kinds of fact:

* **input** facts are written by the host every tick (``clock``, ``config``, ``own``,
  ``leader``, ``peer``, ``heard``, ``link``, ``proposal``, ``succession``,
  ``operator-command``);
* **state** facts persist across ticks, are created by the rules' ``deffacts`` and changed
  only by rules (``agent``, ``leader-failsafe``, ``return-home``, ``operator-loiter``,
  ``leadership``, ``mode-time``, ``mode-clock``); they are carried over when the rules are
  reloaded;
* **output** facts are what the host reads back (``claim``, ``decision``, ``request``).

CLIPS cannot read NaN or infinity back, and a NaN compared in a rule is neither above nor below
a threshold, so every number is sanitised before it is asserted: see :class:`Sanitiser`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import clips

from supervisor.errors import RuleError
from supervisor.model import Proposal, Zone
from supervisor.timeouts import DEFAULTS, LOW_BATTERY_PERCENT, Timeouts

#: Stands for "never" or "unknown and far": the value a non-finite age, time or distance
#: becomes. Large enough to exceed every timeout, small enough for CLIPS to print and read.
BIG = 1.0e9
_isfinite = math.isfinite

#: Roles of the own aircraft.
ROLES = ("leader", "follower", "none")

#: Operator commands the shipped rules understand (others reach the rules too, and are
#: counted as unhandled if no rule consumes them).
OPERATOR_COMMANDS = (
    "agent-off",
    "agent-on",
    "return-home",
    "resume",
    "change-formation",
    "change-leader",
    "loiter-here",
)

#: The slots of a claim and of the decision copied from the winning claim (one list, so
#: that ``select-decision`` can copy every slot and the host read what a rule set).
_DECISION_SLOTS = r"""  (slot priority (type INTEGER))
  (slot source (type SYMBOL))             ; the claiming rule's name
  (slot module (type SYMBOL)
    (allowed-symbols none formation collision_avoidance navigation blend failsafe))
  (slot mode (type SYMBOL)
    (allowed-symbols unattended synchronization maintain collision_avoidance navigation
                     failsafe))
  (slot in-control (type SYMBOL) (allowed-symbols TRUE FALSE))
  (slot action (type SYMBOL) (allowed-symbols none hold_heading loiter return_home release
                                                 loiter_here)
    (default none))
  (slot w-formation (type FLOAT) (default 0.0))
  (slot w-collision-avoidance (type FLOAT) (default 0.0))
  (slot w-navigation (type FLOAT) (default 0.0))
  (slot heading (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot altitude (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot speed (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot reason (type STRING) (default "")))"""

HOST_TEMPLATES = r"""
;;; ---------------------------------------------------------------- inputs (host, every tick)
(deftemplate clock "The supervisor's time for this tick."
  (slot now (type FLOAT))                 ; s, supervisor monotonic clock
  (slot dt (type FLOAT) (default 0.0))    ; s since the previous tick (0 on the first)
  (slot tick (type INTEGER) (default 0))) ; tick counter, +1 every tick

(deftemplate config "Timeouts and thresholds, from the supervisor's configuration."
  (slot leader-stale-s (type FLOAT))      ; leader data older than this: failsafe hold
  (slot leader-lost-s (type FLOAT))       ; leader data older than this: succession
  (slot succession-grace-s (type FLOAT) (default 3.0))  ; per rank behind the first successor
  (slot rejoin-confirm-s (type FLOAT) (default 2.0))    ; fresh this long: a better rank is back
  (slot hold-s (type FLOAT))              ; hold the leader's last heading this long
  (slot loiter-s (type FLOAT))            ; then loiter this long, then return home
  (slot telemetry-stale-s (type FLOAT))   ; own telemetry older than this: stop commanding
  (slot low-battery-percent (type FLOAT)))

(deftemplate own "This aircraft."
  (slot id (type INTEGER))
  (slot role (type SYMBOL) (allowed-symbols leader follower none))
  (slot in-formation (type SYMBOL) (allowed-symbols TRUE FALSE))
  (slot telemetry-age (type FLOAT))       ; s since the autopilot's last telemetry
  (slot x (type FLOAT)) (slot y (type FLOAT)) (slot z (type FLOAT))  ; m, local ENU
  (slot speed (type FLOAT))               ; m/s ground speed
  (slot course (type FLOAT))              ; rad, true
  (slot altitude (type FLOAT))            ; m
  (slot battery-percent (type FLOAT))     ; -1.0 when unknown
  (slot geofence-breach (type SYMBOL) (allowed-symbols TRUE FALSE)))

(deftemplate leader "The formation's leader, as last heard (absent when there is none)."
  (slot id (type INTEGER))
  (slot age (type FLOAT))                 ; s since its last broadcast
  (slot heading (type FLOAT))             ; rad, last known true heading
  (slot altitude (type FLOAT))            ; m, last known
  (slot hold-altitude (type FLOAT))       ; m, where this follower holds while it is unheard:
                                          ; altitude + its slot's height + its join layer
  (slot speed (type FLOAT)))              ; m/s, last known

(deftemplate peer "Another aircraft (the leader is also a peer)."
  (slot id (type INTEGER))
  (slot distance (type FLOAT))            ; m, now (predicted)
  (slot zone (type SYMBOL) (allowed-symbols emergency personal synchronization far))
  (slot tcpa (type FLOAT))                ; s to closest approach (BIG when never)
  (slot dcpa (type FLOAT))                ; m at closest approach
  (slot age (type FLOAT)))                ; s since its last broadcast

(deftemplate heard "An aircraft heard on the radio, however long ago (coasted peers too)."
  (slot id (type INTEGER))
  (slot age (type FLOAT))                 ; s since its last broadcast
  (slot config (type SYMBOL) (allowed-symbols unknown same different) (default unknown)))
                                          ; its formation and mission against this aircraft's

(deftemplate link "Health of the radio link and the CAN bus."
  (slot peers-heard (type INTEGER))
  (slot worst-age (type FLOAT))
  (slot bus-ok (type SYMBOL) (allowed-symbols TRUE FALSE)))

(deftemplate proposal "One module's suggestion; always present for each of the 3 modules."
  (slot module (type SYMBOL) (allowed-symbols formation collision_avoidance navigation))
  (slot opinion (type SYMBOL) (allowed-symbols TRUE FALSE))  ; FALSE: no opinion
  (slot heading (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot altitude (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot speed (type FLOAT SYMBOL) (allowed-symbols nil) (default nil))
  (slot urgency (type FLOAT) (default 0.0))  ; 0..1
  (slot mode (type SYMBOL) (default nil)
    (allowed-symbols nil unattended synchronization maintain collision_avoidance navigation
                     failsafe))
  (slot reason (type STRING) (default "")))

(deftemplate succession "The succession list this aircraft uses, best rank first."
  (multislot order (type INTEGER)))       ; the flight plan's, re-ranked by change-leader

(deftemplate operator-command "An operator command received this tick (retracted after it)."
  (slot seq (type INTEGER))
  (slot command (type SYMBOL))  ; agent-off agent-on return-home resume change-formation ...
  (slot argument (type INTEGER FLOAT SYMBOL) (default nil)))

;;; ---------------------------------------------------------------- state (rules, persistent)
(deftemplate agent "Whether the operator has the AI agent switched on."
  (slot enabled (type SYMBOL) (allowed-symbols TRUE FALSE) (default TRUE)))

(deftemplate leader-failsafe "Stage of the stale-leader chain: hold, loiter, return home."
  (slot stage (type SYMBOL) (allowed-symbols none hold loiter return_home) (default none))
  (slot since (type FLOAT) (default 0.0)))

(deftemplate return-home "Latched return-home request, cleared by the operator's resume."
  (slot active (type SYMBOL) (allowed-symbols TRUE FALSE) (default FALSE))
  (slot cause (type STRING) (default ""))
  (slot since (type FLOAT) (default 0.0)))

(deftemplate operator-loiter "The operator's loiter here, in force until resume."
  (slot active (type SYMBOL) (allowed-symbols TRUE FALSE) (default FALSE))
  (slot seq (type INTEGER) (default 0))   ; the command's seq: a new command re-centres
  (slot since (type FLOAT) (default 0.0)))

(deftemplate leadership "Succession bookkeeping."
  (slot lost-leader (type INTEGER SYMBOL) (allowed-symbols nil) (default nil))
  (slot elected (type INTEGER SYMBOL) (allowed-symbols nil) (default nil)))

(deftemplate mode-time "Seconds spent in each mode (thesis Figure 8.3)."
  (slot mode (type SYMBOL))
  (slot seconds (type FLOAT) (default 0.0)))

(deftemplate mode-clock "The mode decided at the previous tick, and when."
  (slot mode (type SYMBOL) (default unattended))
  (slot at (type FLOAT SYMBOL) (allowed-symbols nil) (default nil)))

;;; ---------------------------------------------------------------- outputs (rules -> host)
(deftemplate claim "A rule's bid for the decision; the highest priority wins."
""" + _DECISION_SLOTS + r"""

(deftemplate decision "The winning claim, copied by select-decision; read by the host."
""" + _DECISION_SLOTS + r"""

(deftemplate request "A one-tick request to the host (retracted after it is read)."
  (slot kind (type SYMBOL) (allowed-symbols change-leader change-formation rank-first))
  (slot value (type INTEGER))
  (slot reason (type STRING) (default "")))  ; why (logged by the host)
"""

INPUT_TEMPLATES = (
    "clock", "config", "own", "leader", "peer", "heard", "link", "proposal", "succession",
    "operator-command",
)
STATE_TEMPLATES = ("agent", "leader-failsafe", "return-home", "operator-loiter", "leadership",
                   "mode-time", "mode-clock")
OUTPUT_TEMPLATES = ("claim", "decision", "request")
HOST_TEMPLATE_NAMES = frozenset(INPUT_TEMPLATES + STATE_TEMPLATES + OUTPUT_TEMPLATES)

#: The slots of a ``peer`` and of a ``heard`` fact in the order of
#: :meth:`Sanitiser.peer_row` and :meth:`Sanitiser.heard_row`.
PEER_SLOTS = ("id", "distance", "zone", "tcpa", "dcpa", "age")
HEARD_SLOTS = ("id", "age", "config")
#: The slots of the ``own``, ``link`` and ``clock`` facts in the order of
#: :meth:`Sanitiser.own_row`, :meth:`Sanitiser.link_row` and the engine's clock row.
OWN_SLOTS = ("id", "role", "in-formation", "telemetry-age", "x", "y", "z", "speed", "course",
             "altitude", "battery-percent", "geofence-breach")
LINK_SLOTS = ("peers-heard", "worst-age", "bus-ok")
CLOCK_SLOTS = ("now", "dt", "tick")

#: Modules that make proposals, as their fact symbols.
PROPOSING_MODULES = ("formation", "collision_avoidance", "navigation")


@dataclass(frozen=True, slots=True)
class RuleConfig:
    """Timeouts and thresholds the rules compare against (seconds, percent).

    The defaults are the config's (``supervisor.timeouts``, one source): the rule tests run
    under the values the supervisor flies with. Hold the leader's heading, then loiter (so a
    short radio outage does not end the mission), then return home, unless succession
    replaces the leader at ``leader_lost_s`` first. Succession: the k-th
    successor elects itself only after ``leader_lost_s + (k - 1) * succession_grace_s``, and a
    better-ranked aircraft heard fresh (age <= ``leader_stale_s``) for ``rejoin_confirm_s``
    takes the lead back (``rules/succession.clp``).
    """

    leader_stale_s: float = DEFAULTS.leader_stale_s
    leader_lost_s: float = DEFAULTS.leader_lost_s
    hold_s: float = DEFAULTS.leader_hold_s
    loiter_s: float = DEFAULTS.loiter_s
    telemetry_stale_s: float = DEFAULTS.telemetry_stale_s
    low_battery_percent: float = LOW_BATTERY_PERCENT
    succession_grace_s: float = DEFAULTS.succession_grace_s
    rejoin_confirm_s: float = DEFAULTS.rejoin_confirm_s

    @classmethod
    def from_timeouts(cls, t: Timeouts, low_battery_percent: float = LOW_BATTERY_PERCENT
                      ) -> RuleConfig:
        """The rules' view of a config's ``[timeouts]`` and ``[battery]``."""
        return cls(leader_stale_s=t.leader_stale_s, leader_lost_s=t.leader_lost_s,
                   hold_s=t.leader_hold_s, loiter_s=t.loiter_s,
                   telemetry_stale_s=t.telemetry_stale_s,
                   low_battery_percent=low_battery_percent,
                   succession_grace_s=t.succession_grace_s,
                   rejoin_confirm_s=t.rejoin_confirm_s)

    def __post_init__(self) -> None:
        for name in ("leader_stale_s", "leader_lost_s", "hold_s", "loiter_s",
                     "telemetry_stale_s", "low_battery_percent", "succession_grace_s",
                     "rejoin_confirm_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise RuleError(f"rule config: {name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class OwnFacts:
    """This aircraft, as the state manager knows it (SI units, ENU metres)."""

    aircraft_id: int
    role: str = "follower"
    in_formation: bool = True
    telemetry_age: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    speed: float = 0.0
    course: float = 0.0
    altitude: float = 0.0
    battery_percent: float = 100.0
    geofence_breach: bool = False


@dataclass(frozen=True, slots=True)
class LeaderFacts:
    """The leader's last broadcast: who, how old, and what it last said; and
    ``hold_altitude``, where this follower flies while the leader is not heard (the
    stale-leader hold): the leader's altitude plus the follower's slot height and, when its
    formation algorithm flies them, its join layer (``supervisor.formation.joinlayer``),
    so that followers blind to a leader that may still be turning are stacked off its
    level. None: ``altitude``."""

    id: int
    age: float
    heading: float = 0.0
    altitude: float = 0.0
    speed: float = 0.0
    hold_altitude: float | None = None


@dataclass(frozen=True, slots=True)
class PeerFacts:
    """Another aircraft relative to this one."""

    id: int
    distance: float
    zone: Zone | str = Zone.FAR
    tcpa: float = BIG
    dcpa: float = BIG
    age: float = 0.0


@dataclass(frozen=True, slots=True)
class HeardFacts:
    """An aircraft heard on the radio: who, and how long ago (s), however long that is.

    Unlike :class:`PeerFacts` (the collision-avoidance threats, which drop a peer that has
    coasted too long) this covers every aircraft ever heard: succession needs to know how
    long a silent aircraft has been silent.
    """

    id: int
    age: float
    #: its formation and mission against this aircraft's (``SUP_OwnConfig``):
    #: ``unknown`` (not heard yet), ``same`` or ``different``
    config: str = "unknown"


@dataclass(frozen=True, slots=True)
class LinkFacts:
    """Radio and bus health."""

    peers_heard: int = 0
    worst_age: float = 0.0
    bus_ok: bool = True


@dataclass(frozen=True, slots=True)
class OperatorCommand:
    """A command from the ground station, received this tick.

    ``seq`` identifies the command so a retransmission is acted on once (the ground link's
    are numbered from ``GCS_SEQ_BASE`` up, apart from the radio's 16-bit sequence).
    ``center`` is for the host only, never asserted: the centre (local east, north, m) a
    ground station gave a ``loiter-here`` (already checked inside the geofence); None: where
    the aircraft is when the rules take the command.
    """

    seq: int
    command: str
    argument: int | float | None = None
    center: tuple[float, float] | None = None
    #: for the host only too: a ground station's loiter radius (m), direction (+1
    #: clockwise) and altitude (m AMSL), each None for the default (already checked)
    shape: tuple[float | None, int | None, float | None] | None = None
    #: where it came from: ``radio`` (a ``GND_OperatorCommand`` frame) or ``gcs`` (the
    #: MAVLink ground link): each source is numbered on its own, so each has its own
    #: retransmission and replay bookkeeping (``supervisor.command_filter``); never asserted
    source: str = "radio"


#: The ground link's operator commands are numbered from here up, so that a rule telling
#: commands apart by ``seq`` (the operator's loiter here re-centres on a new one) never takes
#: one for a radio command of the same 16-bit number.
GCS_SEQ_BASE = 65536


@dataclass(frozen=True, slots=True)
class TickInput:
    """Everything the rules see in one decision tick. ``now`` is the supervisor's clock (s)."""

    now: float
    own: OwnFacts
    leader: LeaderFacts | None = None
    peers: Sequence[PeerFacts] = ()
    link: LinkFacts = field(default_factory=LinkFacts)
    proposals: Sequence[Proposal] = ()
    operator: Sequence[OperatorCommand] = ()
    succession: Sequence[int] = ()
    config: RuleConfig = field(default_factory=RuleConfig)
    heard: Sequence[HeardFacts] | None = None

    def heard_facts(self) -> list[HeardFacts]:
        """``heard`` if given; else what ``peers`` and ``leader`` say (rule test cases)."""
        if self.heard is not None:
            return list(self.heard)
        out = {int(p.id): HeardFacts(int(p.id), p.age) for p in self.peers}
        if self.leader is not None and int(self.leader.id) not in out:
            out[int(self.leader.id)] = HeardFacts(int(self.leader.id), self.leader.age)
        return list(out.values())


class Sanitiser:
    """Turns input values into values CLIPS can hold and rules can compare safely.

    Non-finite numbers never reach CLIPS:

    * an age, time or distance that is NaN or infinite becomes :data:`BIG` ("never" /
      "far"), so every staleness rule treats it as stale;
    * a non-finite own position, speed, course or altitude makes the own telemetry stale
      (``telemetry-age`` = BIG): the rules then stop commanding;
    * a non-finite leader heading, altitude or speed makes the leader data stale (age = BIG);
    * a non-finite proposal target becomes "no target" (``nil``); urgency becomes 0;
    * a non-finite battery level becomes -1 ("unknown": no low-battery return home).

    Each replacement is counted in :attr:`count` and named in :attr:`last` so the engine can
    log it once and report it.
    """

    def __init__(self) -> None:
        self.count = 0
        self.fields: set[str] = set()

    def _bad(self, name: str) -> None:
        self.count += 1
        self.fields.add(name)

    def age(self, value: float, name: str) -> float:
        """An age/time/distance: non-finite or negative-infinite becomes BIG."""
        v = float(value)
        if _isfinite(v):
            return BIG if v > BIG else v  # min(v, BIG), without the call
        self._bad(name)
        return BIG

    def finite(self, value: float, name: str) -> float | None:
        """A value that must be finite; None (and counted) when it is not."""
        v = float(value)
        if math.isfinite(v):
            return v
        self._bad(name)
        return None

    def own(self, own: OwnFacts) -> dict[str, object]:
        """Slots of the ``own`` fact."""
        return dict(zip(OWN_SLOTS, self.own_row(own), strict=True))

    def own_row(self, own: OwnFacts) -> tuple[object, ...]:
        """Slots of the ``own`` fact as a tuple in :data:`OWN_SLOTS` order (every tick:
        as :meth:`peer_row`, each slot always of one type, so equal rows are equal facts)."""
        if own.role not in ROLES:
            raise RuleError(f"own.role must be one of {', '.join(ROLES)}, got {own.role!r}")
        age = self.age(own.telemetry_age, "own.telemetry_age")
        kin: list[float] = []
        for name in ("x", "y", "z", "speed", "course", "altitude"):
            v = getattr(own, name)
            v = float(v)  # self.finite, inlined on the good path
            if not _isfinite(v):
                self._bad(f"own.{name}")
                age = BIG
                v = 0.0
            kin.append(v)
        battery = self.finite(own.battery_percent, "own.battery_percent")
        return (int(own.aircraft_id), _sym(own.role), _bool(own.in_formation), age, *kin,
                -1.0 if battery is None else battery, _bool(own.geofence_breach))

    def leader(self, leader: LeaderFacts) -> dict[str, object]:
        """Slots of the ``leader`` fact."""
        age = self.age(leader.age, "leader.age")
        out: dict[str, object] = {"id": int(leader.id)}
        for name in ("heading", "altitude", "speed"):
            v = self.finite(getattr(leader, name), f"leader.{name}")
            if v is None:
                age = BIG
                v = 0.0
            out[name] = v
        hold = leader.hold_altitude
        hold = None if hold is None else self.finite(hold, "leader.hold_altitude")
        out["hold-altitude"] = out["altitude"] if hold is None else hold
        out["age"] = age
        return out

    def peer(self, peer: PeerFacts) -> dict[str, object]:
        """Slots of a ``peer`` fact."""
        return dict(zip(PEER_SLOTS, self.peer_row(peer), strict=True))

    def peer_row(self, peer: PeerFacts) -> tuple[object, ...]:
        """Slots of a ``peer`` fact as a tuple in :data:`PEER_SLOTS` order (the host's per
        tick path: two facts per peer, every tick). Each slot always has the same type (int,
        float or symbol), so two rows are equal exactly when CLIPS would hold the same."""
        zone = str(peer.zone)
        if zone not in _ZONES:
            raise RuleError(f"peer {peer.id}: unknown zone {zone!r}")
        d, tcpa, dcpa, a = (float(peer.distance), float(peer.tcpa), float(peer.dcpa),
                            float(peer.age))
        if _isfinite(d) and _isfinite(tcpa) and _isfinite(dcpa) and _isfinite(a):
            # :meth:`age` of each, inlined on the good path (several peers, every tick)
            return (int(peer.id), BIG if d > BIG else d, _sym(zone),
                    BIG if tcpa > BIG else tcpa, BIG if dcpa > BIG else dcpa,
                    BIG if a > BIG else a)
        age = self.age
        return (int(peer.id), age(d, "peer.distance"), _sym(zone), age(tcpa, "peer.tcpa"),
                age(dcpa, "peer.dcpa"), age(a, "peer.age"))

    def heard(self, heard: HeardFacts) -> dict[str, object]:
        """Slots of a ``heard`` fact."""
        return dict(zip(HEARD_SLOTS, self.heard_row(heard), strict=True))

    def heard_row(self, heard: HeardFacts) -> tuple[object, ...]:
        """Slots of a ``heard`` fact as a tuple in :data:`HEARD_SLOTS` order (as
        :meth:`peer_row`: each slot always of one type)."""
        config = str(heard.config)
        if config not in _CONFIG_VERDICTS:
            raise RuleError(f"heard {heard.id}: unknown config verdict {config!r}")
        return (int(heard.id), self.age(heard.age, "heard.age"), _sym(config))

    def link(self, link: LinkFacts) -> dict[str, object]:
        """Slots of the ``link`` fact."""
        return dict(zip(LINK_SLOTS, self.link_row(link), strict=True))

    def link_row(self, link: LinkFacts) -> tuple[object, ...]:
        """Slots of the ``link`` fact as a tuple in :data:`LINK_SLOTS` order (as
        :meth:`peer_row`: each slot always of one type)."""
        return (int(link.peers_heard), self.age(link.worst_age, "link.worst_age"),
                _bool(link.bus_ok))

    def proposal(self, module: str, p: Proposal | None) -> dict[str, object]:
        """Slots of the ``proposal`` fact of ``module`` (``p`` None: no opinion)."""
        nil = _sym("nil")
        if p is None:
            return {"module": _sym(module), "opinion": _bool(False), "heading": nil,
                    "altitude": nil, "speed": nil, "urgency": 0.0, "mode": nil, "reason": ""}
        targets: dict[str, object] = {}
        for name in ("heading", "altitude", "speed"):
            raw = getattr(p, name)
            v = None if raw is None else self.finite(raw, f"proposal.{module}.{name}")
            targets[name] = nil if v is None else v
        urgency = self.finite(p.urgency, f"proposal.{module}.urgency")
        opinion = any(v is not nil for v in targets.values())
        return {
            "module": _sym(module),
            "opinion": _bool(opinion),
            **targets,
            "urgency": 0.0 if urgency is None else min(max(urgency, 0.0), 1.0),
            "mode": _sym(str(p.mode)) if p.mode is not None else nil,
            "reason": p.reason,
        }

    def config(self, cfg: RuleConfig) -> dict[str, object]:
        """Slots of the ``config`` fact."""
        return {
            "leader-stale-s": float(cfg.leader_stale_s),
            "leader-lost-s": float(cfg.leader_lost_s),
            "succession-grace-s": float(cfg.succession_grace_s),
            "rejoin-confirm-s": float(cfg.rejoin_confirm_s),
            "hold-s": float(cfg.hold_s),
            "loiter-s": float(cfg.loiter_s),
            "telemetry-stale-s": float(cfg.telemetry_stale_s),
            "low-battery-percent": float(cfg.low_battery_percent),
        }

    def command(self, cmd: OperatorCommand) -> dict[str, object]:
        """Slots of an ``operator-command`` fact."""
        arg: object
        if cmd.argument is None:
            arg = _sym("nil")
        elif isinstance(cmd.argument, bool):
            raise RuleError(f"operator command {cmd.seq}: argument must be a number")
        elif isinstance(cmd.argument, int):
            arg = int(cmd.argument)
        else:
            f = self.finite(cmd.argument, "operator.argument")
            arg = _sym("nil") if f is None else f
        name = cmd.command.strip().lower()
        if not name or any(c.isspace() or c in '()";&|~<>?$' for c in name):
            raise RuleError(f"operator command {cmd.seq}: invalid command name {cmd.command!r}")
        return {"seq": int(cmd.seq), "command": _sym(name), "argument": arg}


_ZONES = frozenset(z.value for z in Zone)
_SYMBOLS: dict[str, clips.Symbol] = {}


def _sym(text: str) -> object:
    """``text`` as a CLIPS symbol; one object per name (a tick asserts the same few names
    over and over, and an equal, identical object makes the host's "changed?" check cheap)."""
    sym = _SYMBOLS.get(text)
    if sym is None:
        sym = clips.Symbol(text)
        if len(_SYMBOLS) < 4096:  # names come from templates, modules and commands: few
            _SYMBOLS[text] = sym
    return sym


_CONFIG_VERDICTS = ("unknown", "same", "different")
_TRUE = clips.Symbol("TRUE")
_FALSE = clips.Symbol("FALSE")


def _bool(flag: bool) -> object:
    return _TRUE if flag else _FALSE
