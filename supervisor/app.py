"""The mission supervisor of one aircraft: state in, arbitrated targets out, every tick.

``Supervisor.tick(now)`` is one control step, with time passed in, so the same object runs
under the real-time loop of ``supervisor run`` and lock-step on the bench:

1. the IO manager is serviced (bus reopened if it failed) and the state manager pulls the
   latest frames into own and peer states;
2. each module proposes: formation (followers), collision avoidance (everyone), navigation
   (the leader's route, and the failsafe manoeuvres);
3. the CLIPS rule engine arbitrates (which module, or which blend, or which failsafe);
4. the decision is encoded as ``SUP_Command``; own state goes to the radio and the heartbeat
   to the bus at their rates.

With ``[gcs]`` enabled the ground link (:mod:`supervisor.gcs`) is read before the rules (its
commands join the CAN operator commands) and sent the tick's telemetry after them.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from supervisor import command as cmdlib
from supervisor import inflight
from supervisor.assembly import assemble
from supervisor.avoidance import CollisionAvoidance, Threat
from supervisor.config import Config
from supervisor.errors import FormationError
from supervisor.faults import fault_signals, fault_values
from supervisor.fleet.identity import ConfigId, ConfigWatch
from supervisor.formation import templates
from supervisor.formation.base import FormationOutput
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.intent import (
    AnnouncedPath,
    Intent,
    IntentParams,
    IntentTracker,
    intent_values,
    within,
)
from supervisor.formation.joinlayer import layer_altitude, layer_band
from supervisor.formation.spec import DroneSpec, FormationSpec
from supervisor.formation.turns import SPEED_RESERVE, course_rate_limit, leader_turn_limit
from supervisor.formation.virtual import make_virtual_leader
from supervisor.geodesy import LocalFrame
from supervisor.home import HomeStore
from supervisor.inflight import Setting
from supervisor.io.codes import status_codes
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.logs import RateLimitedLogger, log_once
from supervisor.model import (
    Command,
    LocalState,
    Mode,
    Module,
    Proposal,
    SupState,
    Zone,
    wrap_2pi,
    wrap_pi,
)
from supervisor.navigation import RouteFollower, loiter, return_home
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.guidance import clamp_speed, loiter_radius
from supervisor.navigation.plan import ALT_RANGE_M, GeofenceSpec, Home, LoiterSpec, Mission
from supervisor.navigation.route_intent import TURN_EPS, route_intent
from supervisor.navigation.virtual_leader import VirtualLeader
from supervisor.periodic import Periodic
from supervisor.posfilter import PositionFilterParams
from supervisor.rules import (
    Decision,
    HeardFacts,
    LeaderFacts,
    LinkFacts,
    OperatorCommand,
    OwnFacts,
    PeerFacts,
    RuleConfig,
    RuleEngine,
    TickInput,
)
from supervisor.rules.facts import BIG
from supervisor.state import OwnTelemetry, StateManager
from supervisor.wind import Wind, WindEstimator, air_targets, ground_speed_bounds

if TYPE_CHECKING:  # pymavlink is imported only when a ground link is configured
    from supervisor.gcs.commands import LoiterPlan, LoiterShape
    from supervisor.gcs.route_store import RouteStore
    from supervisor.gcs.station import GroundStation
    from supervisor.gcs.telemetry import Snapshot

#: How far (m) a peer's announced path may put it from its reports' straight projection for
#: collision avoidance (the formation controller has its own ``intent_max_offset_m``).
INTENT_MAX_OFFSET_M = 3.0

log = logging.getLogger("supervisor")

#: The shipped rules: ``rules/`` of the repository, packaged as ``supervisor/data/rules``
#: (a link in the source tree, real files in an installed wheel).
SHIPPED_RULES = Path(__file__).resolve().parent / "data" / "rules"


def rules_dir(config: Config) -> Path:
    """The rules a config runs with: its ``rules.dir``, else the shipped ``rules/``."""
    return config.rules_dir or SHIPPED_RULES

NO_LEADER = 31


@dataclass
class TickReport:
    """What one tick decided, for the loop, the bench's metrics and the service status."""

    now: float
    state: SupState
    decision: Decision | None
    command: Command
    formation: FormationOutput | None
    threats: int
    worst_zone: Zone
    faults: set[str] = field(default_factory=set)

    @property
    def mode(self) -> Mode:
        """The flight mode of this tick (thesis Figure 8.3)."""
        return self.decision.mode if self.decision is not None else Mode.UNATTENDED

    @property
    def module(self) -> Module:
        """The module whose output reached the autopilot."""
        return self.decision.module if self.decision is not None else Module.NONE


class Supervisor:
    """One aircraft's supervisor, assembled from a validated ``Config``.

    ``formation`` and ``mission`` may be given directly (bench, tests) instead of through the
    config's files. The rule engine is loaded from ``config.rules_dir`` (default: the shipped
    ``rules/``) and must check, or construction raises ``RuleError``. ``gcs`` is the ground
    link (default: the one ``[gcs]`` configures when enabled, else none); it belongs to the
    supervisor, which closes it in ``shutdown``.
    """

    def __init__(self, config: Config, io: IOManager, *, formation: FormationSpec | None = None,
                 mission: Mission | None = None, engine: RuleEngine | None = None,
                 gcs: GroundStation | None = None) -> None:
        self.config = config
        self.io = io
        #: the heartbeat's and the operator's code tables, from the contract's DBC
        self.codes = status_codes(io.contract)
        setup = assemble(config, formation=formation, mission=mission)
        # The flight plan's formation: the formation for any leader is derived from it
        # (``_formation_for``), so an old leader coming back gets its slots back.
        self._plan = setup.formation
        self.formation = self._plan
        #: this aircraft's entry in the formation (``supervisor.assembly.my_entry``)
        self.my_name = setup.me.name if setup.me is not None else None
        self._derived: dict[int, FormationSpec] = {}
        #: a virtual-leader formation (``has_leader: false``): every aircraft follows the
        #: point ``supervisor.formation.virtual`` computes; nobody leads, nobody succeeds
        self.virtual = self._plan is not None and not self._plan.has_leader
        self._virtual_leader: VirtualLeader | None = None
        # The succession list this aircraft uses (ids, best rank first): the plan's,
        # re-ranked only by the operator's change-leader (none with a virtual leader).
        self._order: list[int] = [self._plan.drone(n).aircraft_id
                                  for n in self._plan.succession] \
            if self._plan and not self.virtual else []
        self.mission = setup.mission
        frame = None
        if config.home is not None:
            frame = LocalFrame(*config.home)
        elif self.mission is not None:
            frame = self.mission.frame()
        store = HomeStore(config.state_dir) if config.state_dir and frame is None else None
        self.state = StateManager(io, config.aircraft_id, config.limits, frame, home_store=store,
                                  position_filter=PositionFilterParams(
                                      tau_s=config.position_tau_s))
        # fault name -> its SUP_Status signal, from the DBC (supervisor.faults)
        self.fault_signals = fault_signals(io.contract.by_name["SUP_Status"])
        self.engine = engine or RuleEngine(rules_dir(config))
        self.controller = setup.controller
        self.avoidance = CollisionAvoidance(config.aircraft_id, config.limits, setup.avoidance)
        self.route: RouteFollower | None = None
        self.geofence: Geofence | None = None
        self._set_altitude_band()
        self.leader_id: int | None = self._initial_leader()
        self.agent_enabled = True
        self.counters: Counter[str] = Counter()
        #: where an uploaded route is kept across a restart (``[state] dir`` with a ground
        #: link: :mod:`supervisor.gcs.route_store`), and what identifies the mission file
        #: it replaces; at start a kept route that still checks replaces the file's
        #: which formation and mission this aircraft was started with, broadcast as
        #: ``SUP_OwnConfig``, and the peers that fly others (``supervisor.fleet.identity``):
        #: the deployed files', before a kept upload replaces the mission below
        self.config_id = ConfigId.of(self._plan, self.mission)
        self.config_watch = ConfigWatch(self.config_id, config.aircraft_id)
        self._route_store: RouteStore | None = None
        self._mission_identity = ""
        #: the parts of the mission uploaded from the ground (route, fence, rally)
        self._uploaded: frozenset[str] = frozenset()
        if (config.gcs.enabled or gcs is not None) and config.state_dir is not None:
            self._restore_route(config, from_file=mission is None)
        # each frame at its own rate, scheduled from its previous target (supervisor.periodic)
        self._heartbeat = Periodic(1.0 / config.heartbeat_hz)
        self._counters_due = Periodic(1.0)
        self._own_state_due = Periodic(1.0 / config.own_state_hz)
        self._config_due = Periodic(1.0) if "SUP_OwnConfig" in io.contract.by_name else None
        self._last_tick: float | None = None
        self._loiter_center: tuple[float, float] | None = None
        self._loiter_direction = 1  # of the failsafe loiter under way (_break_away)
        self._flying_formation = False  # the last decision flew the formation (or avoided)
        #: the operator's loiter here in force: its command's seq, centre (local m) and
        #: altitude (m), captured once per command (``_track_operator_loiter``)
        self._op_loiter: tuple[int, float, float, float] | None = None
        #: and the radius (m) and direction a ground station gave it (None: the defaults)
        self._op_loiter_shape: tuple[float | None, int | None] = (None, None)
        self._failsafe_alt: float | None = None
        self._home_target: tuple[float, float, float | None] | None = None
        self._hold: Proposal | None = None
        self._lead_hold: Proposal | None = None
        #: the altitude offset (m) this aircraft flies as a leader it became without hearing
        #: its leader (a succession, a split in a blackout): its join layer in the formation
        #: it flew in, so the leaders of a split formation, blind to each other, are stacked
        #: apart (0: none)
        self._lead_layer = 0.0
        #: where a layer may go (``joinlayer.layer_band``): the avoidance floor, the fence
        self._layer_band = (-math.inf, math.inf)
        self.wind = WindEstimator()
        self._paced_heading: float | None = None
        self._wind_sample_t: float | None = None
        self._turn_limit: float | None = None
        self._turn_limit_wind = 0
        self._turn_limit_speed = self.config.limits.cruise_speed  # m/s, half a m/s steps
        self._refresh_leading()
        self.last: TickReport | None = None
        self._changes = RateLimitedLogger(log, interval_s=10.0)
        self._closed = False
        self._rule_config = RuleConfig.from_timeouts(config.timeouts,
                                                     config.low_battery_percent)
        if gcs is None and config.gcs.enabled:
            from supervisor.gcs.station import GroundStation

            gcs = GroundStation(config.gcs, key=setup.gcs_key)
        self.gcs = gcs
        #: the peers' announced intents and whether they are believed (only with an
        #: algorithm that uses intent: the thesis baseline flies without)
        self.intents = IntentTracker(IntentParams(
            lag_s=float(getattr(getattr(self.controller, "params", None), "heading_lead_s",
                                IntentParams().lag_s))))
        self._intents_seen: dict[int, Intent] = {}
        #: what this aircraft is about to do, for its ``SUP_OwnIntent`` (None: nothing
        #: announced): given its own state, the intent valid at that state's time
        self.intent_source: Callable[[LocalState], Intent | None] | None = None
        #: where ``intent_source`` has nothing to say, a leader flying its mission route
        #: announces its turns itself (``_route_intent``)
        self.announce_route = True
        self._route_target: tuple[float, float | None] | None = None  # route's course, speed
        self._route_rate: float | None = None  # the course rate the route's turns are flown at
        self._route_xtrack = 0.0  # m off the route's leg, as its guidance saw it
        self._route_passed = 0  # waypoints passed, as last seen
        self._route_turning = False  # onto a new leg, not yet rolled out on it
        self._route_turn_side = 0.0  # the sign of that turn, taken when it begins
        if gcs is not None:
            gcs.attach_route(self)
            gcs.attach_settings(self)
            gcs.attach_loiter(self)

    def _restore_route(self, config: Config, *, from_file: bool) -> None:
        """Open the route store and fly a route kept there instead of the mission file's,
        if it was uploaded over the same mission and still checks against it (else one log
        line and a counter: :meth:`RouteStore.load`). ``from_file``: the mission came from
        ``config.mission_file`` (its bytes identify it), not given directly."""
        from supervisor.gcs.route_store import RouteStore, mission_identity

        assert config.state_dir is not None
        store = RouteStore(config.state_dir)
        self._route_store = store
        self._mission_identity = mission_identity(
            self.mission, config.mission_file if from_file else None)
        restored = store.load(self.mission, self._mission_identity)
        if restored is not None and self.virtual and "route" in restored[1]:
            store.counters["route_restored"] -= 1
            store.counters["route_restore_refused"] += 1
            log.error("%s: uploads not flown again, flying the mission file: a virtual leader "
                      "flies the fleet's mission file, not an uploaded route", store.path)
            restored = None
        self.counters.update({k: v for k, v in store.counters.items()
                              if k in ("route_restored", "route_restore_refused",
                                       "route_file_corrupt")})
        if restored is not None:
            self.mission, self._uploaded = restored

    # -- formation bookkeeping ---------------------------------------------------------
    def _me(self) -> DroneSpec | None:
        """This aircraft's entry in the formation flown now (found by the name chosen at
        start-up: every derived or reshaped formation keeps the names)."""
        if self.formation is None or self.my_name is None:
            return None
        try:
            return self.formation.drone(self.my_name)
        except KeyError:
            return None

    def _initial_leader(self) -> int | None:
        if self.formation is None:
            return None
        lead = self.formation.leader()
        return lead.aircraft_id if lead is not None else None

    @property
    def role(self) -> str:
        """``leader``, ``follower`` or ``none`` (no formation); in a virtual-leader
        formation every aircraft is a follower."""
        if self.formation is None:
            return "none"
        if self.virtual:
            return "follower"
        if self.leader_id is None:
            return "none"
        return "leader" if self.leader_id == self.config.aircraft_id else "follower"

    def _frame_ready(self) -> LocalFrame | None:
        frame = self.state.frame
        if frame is not None and self.mission is not None and self.route is None:
            self.route = RouteFollower(self.mission, frame, self.config.limits)
            self.geofence = Geofence.from_mission(self.mission, frame, z_amsl=True)
            self._set_altitude_band()
            if self.virtual and self._plan is not None:
                self._virtual_leader = make_virtual_leader(self.mission, self._plan,
                                                           self.config.limits, frame)
        return frame

    def _virtual_now(self, now: float) -> LocalState | None:
        """The virtual leader at ``now`` (valid now: it is computed, not heard), from the
        GPS time the autopilot's telemetry gives; None before that."""
        gps_ms = self.state.gps_time_ms(now)
        if self._virtual_leader is None or gps_ms is None:
            return None
        return self._virtual_leader.state_at(gps_ms / 1000.0, t=now)

    # -- the tick ----------------------------------------------------------------------
    def tick(self, now: float) -> TickReport:
        """One control step at supervisor time ``now`` (seconds)."""
        self.io.service(now)
        ground_ops = self.gcs.receive(now) if self.gcs is not None else []
        self.state.update(now)
        self._frame_ready()
        own = self.state.own
        faults: set[str] = set()
        if self.config_watch.update(
                {pid: c for pid, c in self.state.configs.items() if pid in self.state.peers}):
            faults.add("config_mismatch")
        self.counters["config_mismatch_seen"] = self.config_watch.counters["config_mismatch_seen"]
        own_age = self.state.own_age(now)
        if own_age > self.config.timeouts.telemetry_stale_s:
            faults.add("telemetry_stale")
        own_now = own.local.predict(now) if own is not None else None
        if own is not None and own.geo.t_valid != self._wind_sample_t:
            self._wind_sample_t = own.geo.t_valid
            self.wind.update(own.geo.t_valid, own.geo.ground_speed, own.geo.course, own.airspeed,
                             own.heading)
        wind = self.wind.wind(now)  # every module and the wind triangle use this tick's

        # the peers, projected to now
        peers = {pid: p.local for pid, p in self.state.peers.items()}
        if self.virtual:
            leader = self._virtual_now(now)
        else:
            leader = peers.get(self.leader_id) if self.leader_id is not None else None
        leader_age = (now - leader.t) if leader is not None else math.inf
        announced = self._track_intents(peers, now, wind)
        if not self.virtual and self.leader_id is not None:
            self.controller.set_intent(announced.get(self.leader_id))

        # 1. the modules
        formation_out = None
        slot: SlotGeometry | None = None
        proposals: dict[Module, Proposal] = {}
        if own_now is not None and self.role == "follower" and self.formation is not None:
            me = self._me()
            if me is not None:
                slot = self._slot_geometry(me.name)
                if slot is not None:
                    formation_out = self.controller.update(own_now, leader, slot, now,
                                                           wind=wind)
                    proposals[Module.FORMATION] = formation_out.proposal
                    if formation_out.speed_limited:
                        self.counters["formation_speed_limited_ticks"] += 1
        threats: Sequence[Threat] = ()
        worst = Zone.FAR
        if own_now is not None:
            # The peers' data age is already margined by the avoidance module itself
            # (``margin_per_second_of_age``); adding the formation's own margin on top
            # would count the same age twice and put the slots inside personal space.
            # a peer's fresh, consistent announced path replaces the straight line
            # (never more than INTENT_MAX_OFFSET_M off the reports' own projection)
            estimates = {pid: within(path.state_at(now, wind), peers[pid].predict(now),
                                     INTENT_MAX_OFFSET_M)
                         for pid, path in announced.items()}
            if formation_out is not None and self.leader_id is not None:
                lead_now = self.controller.leader_estimate(now)
                if lead_now is not None:
                    estimates[self.leader_id] = lead_now
            # rejoining from further off its slot than twice the personal space, with the
            # formation the module it flies (not a return home it computes alongside)
            rejoining = self._flying_formation and formation_out is not None and \
                formation_out.slot_error > 2.0 * self.avoidance.params.personal_space
            av = self.avoidance.update(own_now, peers, now,
                                       preferred=proposals.get(Module.FORMATION),
                                       estimates=estimates, wind=wind, rejoining=rejoining)
            threats = av.threats
            worst = av.worst_zone
            if av.proposal is not None:
                proposals[Module.COLLISION_AVOIDANCE] = av.proposal
            nav = None
            if self.route is not None and self.role in ("leader", "none"):
                self._route_rate = self._course_limit(own_now, wind)
                out = self.route.update(own_now, now, turn_rate=self._route_rate)
                nav = out.proposal
                self._route_xtrack = out.cross_track_error
                if len(self.route.passed) != self._route_passed:  # onto a new leg: a turn
                    self._route_passed = len(self.route.passed)
                    if not self._route_turning:
                        self._route_turn_side = 0.0  # a new turn: its side is taken anew
                    self._route_turning = True
            elif self._lead_hold is not None and self.role == "leader":
                nav = self._lead_hold
            if nav is not None and self._lead_layer and nav.altitude is not None:
                nav = replace(nav, altitude=layer_altitude(nav.altitude, self._lead_layer,
                                                           self._layer_band))
            if nav is not None:
                proposals[Module.NAVIGATION] = self._paced(nav, own_now, now, wind)
        breach = None
        if own_now is not None and self.geofence is not None:
            breach = self.geofence.breach(own_now)
            if breach:
                faults.add("geofence")
        if own is not None and own.battery_percent < self.config.low_battery_percent:
            faults.add("low_battery")

        # 2. the rules
        inp = self._tick_input(now, own_now, own_age, leader, leader_age, threats, proposals,
                               breach is not None, ground_ops, slot)
        decision = self.engine.tick(inp)
        if decision.fallback:
            faults.add("rules_fallback")
        self._apply_bookkeeping(decision)
        self._track_operator_loiter(decision, own_now, ground_ops)

        # 3. the command
        cmd = self._air_command(self._command(decision, proposals, own_now, leader), wind,
                                in_air_mass=decision.module == Module.FORMATION
                                and self.controller.flies_in_air_mass)
        if "telemetry_stale" in faults or not self.agent_enabled:
            cmd = Command.release()
        self.io.send("SUP_Command", cmdlib.command_values(cmd))
        if own is not None and self._own_state_due.due(now):
            self._send_own_state(own, wind)
        if self._config_due is not None and self._config_due.due(now):
            self.io.send("SUP_OwnConfig", self.config_id.values())
        state = self._sup_state(decision, faults, own)
        health = self.io.health
        if not health.up:
            faults.add("bus_down")
        # held until a heartbeat carried it: a bus-off the controller restarts from in
        # 100 ms still shows in one
        if health.in_bus_off or health.bus_off > self.counters["bus_off_seen"]:
            faults.add("bus_off")
        tx_failures = self.io.tx_failures
        if tx_failures > self.counters["tx_failures_seen"]:
            faults.add("tx_failing")
            self.counters["tx_failures_seen"] = tx_failures
        if leader is not None and leader_age > self.config.timeouts.leader_stale_s:
            faults.add("leader_stale")
        if worst in (Zone.EMERGENCY, Zone.PERSONAL):
            faults.add("collision_avoidance")
        if not self.agent_enabled:
            faults.add("agent_off")
        if self.state.gps_time_ms(now) is None:
            faults.add("no_gps_time")
        if self.state.failing_peers:
            faults.add("peer_implausible")
        if self.engine.last_reload_error is not None:
            faults.add("rules_reload_failed")  # until a reload succeeds
        if self._silent_members(now):
            faults.add("link_degraded")
        report = TickReport(now, state, decision, cmd, formation_out, len(threats), worst,
                            faults)
        if self._heartbeat.due(now):
            self._send_status(report)
            self.counters["bus_off_seen"] = health.bus_off
        if self._counters_due.due(now):
            self._send_counters()
        self._log_change(report)
        if self.gcs is not None:
            self.gcs.publish(self._gcs_snapshot(report))
        self.last = report
        self._last_tick = now
        return report

    def _track_intents(self, peers: dict[int, LocalState], now: float,
                       wind: Wind | None) -> dict[int, AnnouncedPath]:
        """Feed the peers' new intents and trusted states to the intent tracker; the
        announced paths it believes, by peer (none with an algorithm that uses no intent)."""
        if not self.controller.uses_intent:
            return {}
        tracker = self.intents
        for pid, intent in self.state.intents.items():
            if self._intents_seen.get(pid) is not intent:
                self._intents_seen[pid] = intent
                tracker.intent(pid, intent)
        out: dict[int, AnnouncedPath] = {}
        for pid, s in peers.items():
            tracker.observe(pid, s, now, wind)
            path = tracker.path(pid, s, now)
            if path is not None:
                out[pid] = path
        for k in ("intent_contradicted", "intent_pairs", "intent_withdrawn", "intent_unsettled"):
            self.counters[k] = tracker.counters[k]
        return out

    def _log_change(self, r: TickReport) -> None:
        """One INFO line when the state, mode, module or control changes (ACTIVE, MAINTAIN,
        failsafe on telemetry loss, agent off...), so the journal says what the aircraft
        did and not only systemd's status line; a transition that flaps logs once per
        10 s with the count of the ones held back."""
        prev = self.last
        now_key = (r.state, r.mode, r.module, r.command.in_control)
        if prev is not None and now_key == (prev.state, prev.mode, prev.module,
                                            prev.command.in_control):
            return
        was = (f" (was {prev.state.name.lower()}, mode {prev.mode.value}, module "
               f"{prev.module.value})" if prev is not None else "")
        why = f": {r.decision.reason}" if r.decision is not None and r.decision.reason else ""
        self._changes.info(now_key, "aircraft %d: %s, mode %s, module %s, %s%s%s",
                           self.config.aircraft_id, r.state.name.lower(), r.mode.value,
                           r.module.value, "in control" if r.command.in_control
                           else "control released", was, why, now=r.now)

    def _silent_members(self, now: float) -> list[int]:
        """Aircraft of the formation plan heard on the radio before and silent now for
        longer than ``timeouts.leader_stale_s`` (the ``link_degraded`` fault: the picture
        the formation flies on has a hole, whether or not that aircraft is the leader)."""
        if self._plan is None:
            return []
        limit = self.config.timeouts.leader_stale_s
        me = self.config.aircraft_id
        return [d.aircraft_id for d in self._plan.drones
                if d.aircraft_id != me and d.aircraft_id in self.state.peers
                and now - self.state.peers[d.aircraft_id].local.t > limit]

    def _refresh_leading(self) -> None:
        """What leading the formation implies, recomputed whenever the formation or the
        leader changes: the followers give way to their leader (it leaves personal-space
        conflicts with them to them and still reacts in emergency space: a leader that
        dodged its followers would move the very reference they dead-reckon), and the leader
        turns no faster than they can follow (``supervisor.formation.turns``: in the
        wind estimate's speed, rounded up to whole m/s, at the speed its route is flown at,
        to half a m/s; recomputed when either changes).
        Avoidance also learns what each drone's autopilot flies when its supervisor falls
        silent (the formation file's ``offboard_loss``)."""
        led = self.formation if self.role == "leader" else None
        known = self.formation or self._plan
        self.avoidance.offboard_losses = {
            d.aircraft_id: d.offboard_loss for d in known.drones
            if d.offboard_loss is not None} if known is not None else {}
        self.avoidance.give_way = frozenset(
            d.aircraft_id for d in led.followers()) if led is not None else frozenset()
        self._turn_limit = None
        if led is not None:
            try:
                self._turn_limit = leader_turn_limit(led, self.config.limits,
                                                     self._turn_limit_speed,
                                                     self._turn_limit_wind)
            except (KeyError, FormationError) as exc:
                self.counters["slot_errors"] += 1
                log.warning("no turn-rate limit for formation %s: %s", led.name, exc)

    def _set_altitude_band(self) -> None:
        """Tell the formation controller where its join layer may go: above the avoidance's
        ``min_altitude`` and the geofence's floor, below its ceiling (local z is AMSL)."""
        floors = [self.avoidance.params.min_altitude]
        ceiling = None
        if self.geofence is not None:
            floors.append(self.geofence.floor_m)
            ceiling = self.geofence.ceiling_m
        known = [f for f in floors if f is not None]
        floor = max(known) if known else None
        self.controller.set_altitude_band(floor, ceiling)
        self._layer_band = layer_band(floor, ceiling)

    def _blind_altitude(self, leader_altitude: float, slot: SlotGeometry | None) -> float:
        """Where a follower holding on with its leader unheard (the stale-leader hold) flies:
        its slot's height below or above ``leader_altitude`` and, when the controller flies
        join layers, its layer on top (within the altitude band). The leader flies on
        blind too and may well still be turning; stacked, the followers cannot meet it
        or each other (campaign run 101: a blackout in a turn, the leader turning through
        the inner follower's held course, 13.2 m). ``slot`` is this aircraft's from the
        tick's formation step, None when that step had none (no own state yet)."""
        if slot is None:
            slot = self._own_slot()
        if slot is None:
            return leader_altitude
        base = leader_altitude + slot.up
        if not self.controller.flies_join_layers:
            return base
        return layer_altitude(base, slot.join_layer, self._layer_band)

    def _own_slot(self) -> SlotGeometry | None:
        """This aircraft's slot in the formation it flies now (None: it has none)."""
        me = self._me()
        if me is None or self.formation is None or me.name not in self.formation.slots:
            return None
        return self._slot_geometry(me.name)

    def _slot_geometry(self, name: str) -> SlotGeometry | None:
        try:
            return self.formation.slot_geometry(name) if self.formation else None
        except Exception as exc:
            self.counters["slot_errors"] += 1
            log.debug("no slot for %s: %s", name, exc)
            return None

    def _tick_input(self, now: float, own: LocalState | None, own_age: float,
                    leader: LocalState | None, leader_age: float,
                    threats: Sequence[Threat],
                    proposals: dict[Module, Proposal], breach: bool,
                    ground_ops: Sequence[OperatorCommand],
                    slot: SlotGeometry | None) -> TickInput:
        telem = self.state.own
        own_facts = OwnFacts(
            aircraft_id=self.config.aircraft_id, role=self.role,
            in_formation=self.formation is not None,
            telemetry_age=own_age,
            x=own.x if own else math.nan, y=own.y if own else math.nan,
            z=own.z if own else math.nan,
            speed=own.ground_speed if own else math.nan,
            course=own.course if own else math.nan,
            altitude=telem.geo.alt_m if telem else math.nan,
            battery_percent=telem.battery_percent if telem else -1.0,
            geofence_breach=breach,
        )
        leader_facts = None
        # A leader never heard of is not "lost": the follower waits, unattended (thesis §7.2:
        # "as long as the initial data is not present, the UAV flight is not influenced").
        if (self.leader_id is not None or self.virtual) and self.role == "follower" \
                and leader is not None:
            leader_facts = LeaderFacts(
                id=self.leader_id if self.leader_id is not None else NO_LEADER,
                age=leader_age, heading=leader.course, altitude=leader.z,
                speed=leader.ground_speed, hold_altitude=self._blind_altitude(leader.z, slot))
        peer_facts = [PeerFacts(id=t.peer_id, distance=t.distance, zone=t.zone, tcpa=t.tcpa,
                                dcpa=t.dcpa, age=t.age) for t in threats]
        heard = [HeardFacts(pid, now - p.local.t, self.config_watch.verdict(pid))
                 for pid, p in self.state.peers.items()]
        ages = [now - p.local.t for p in self.state.peers.values()]
        link = LinkFacts(peers_heard=len(self.state.peers),
                         worst_age=max(ages) if ages else BIG,
                         bus_ok=self.io.health.up)
        ops = []
        for ev in self.io.events("GND_OperatorCommand"):
            target = int(ev.values["TargetAircraft"])
            if target not in (255, self.config.aircraft_id):
                continue
            name = self.codes.operator.get(int(ev.values["Command"]))
            if name is None:
                self.counters["operator_unknown"] += 1
                continue
            ops.append(OperatorCommand(seq=int(ev.values["Sequence"]), command=name,
                                       argument=int(ev.values["Argument"])))
        ops.extend(ground_ops)  # the ground link's: the same path, the same rules
        return TickInput(
            now=now, own=own_facts, leader=leader_facts, peers=peer_facts, link=link,
            proposals=list(proposals.values()), operator=ops, succession=list(self._order),
            config=self._rule_config, heard=heard)

    def _apply_bookkeeping(self, d: Decision) -> None:
        self.agent_enabled = d.agent_enabled
        # whether the formation is what this aircraft flies (through avoidance episodes:
        # they return to what was flown before); a failsafe, a route or the operator's
        # loiter is not, and their formation proposal is no wish of the aircraft's
        if d.module in (Module.FORMATION, Module.BLEND):
            self._flying_formation = True
        elif d.module != Module.COLLISION_AVOIDANCE:
            self._flying_formation = False
        if d.formation_index is not None:
            self._change_formation(d.formation_index)
        if d.rank_first is not None:
            self._rank_first(d.rank_first)
        if d.new_leader_id is not None and d.new_leader_id != self.leader_id:
            operator = d.rank_first == d.new_leader_id
            why = d.leader_reason or ("the operator's change-leader" if operator
                                      else d.reason)
            self._change_leader(d.new_leader_id, why, blind=not operator)

    def _track_operator_loiter(self, d: Decision, own: LocalState | None,
                               ground_ops: Sequence[OperatorCommand]) -> None:
        """The operator's loiter centre, captured once per command: on the tick the rules
        take a ``loiter-here`` (a new ``seq``), the centre a ground station gave with it,
        else where the aircraft is now, at its altitude now; kept while that command is in
        force, whatever wins meanwhile (avoidance, a return home), so the loiter resumes
        round the same point; cleared when the rules end it (resume, agent off, return
        home). Not re-centred every tick: the circle is flown round a fixed point."""
        if d.loiter_seq is None:
            self._op_loiter = None
            return
        if self._op_loiter is not None and self._op_loiter[0] == d.loiter_seq:
            return
        if own is None:
            return  # no position yet: captured at the first tick with one
        op = next((op for op in ground_ops if op.seq == d.loiter_seq
                   and op.command == "loiter-here"), None)
        given = op.center if op is not None else None
        radius, direction, alt = op.shape if op is not None and op.shape else (None, None,
                                                                                None)
        x, y = given if given is not None else (own.x, own.y)
        z = alt if alt is not None else own.z
        self._op_loiter = (d.loiter_seq, x, y, z)
        self._op_loiter_shape = (radius, direction)
        log.info("aircraft %d: operator: loiter here round (%.0f, %.0f) m at %.0f m%s%s",
                 self.config.aircraft_id, x, y, z,
                 f", radius {radius:.0f} m" if radius is not None else "",
                 "" if self.role != "follower" else ", leaving its formation slot")

    def loiter_plan(self, center: tuple[float, float] | None,
                    shape: LoiterShape | None) -> LoiterPlan | str:
        """A ground station's loiter as it will be flown, or why it is refused.

        ``center`` (latitude, longitude) must be finite, with the circle flown round it
        inside the mission's geofence (without a fence or a local frame only "here", no
        centre, is accepted). A radius (``shape.radius``) tighter than the minimum this
        aircraft may fly (the airframe's safe turn, and for a formation leader, whose
        followers keep formation on it, the formation's turn-rate limit) is raised to that
        minimum, as ArduPilot flies the tightest circle it can, and ``note`` says so; a
        radius given for "here" must fit inside the geofence round where the aircraft is.
        An altitude (``shape.altitude``, above home when ``shape.relative``) must be in the
        mission altitude range and between the fence's floor and ceiling."""
        from supervisor.gcs.commands import LoiterPlan as Plan  # pymavlink: only with [gcs]

        frame = self._frame_ready()
        default_r, _ = self._loiter_spec()
        radius = shape.radius if shape is not None else None
        note = ""
        if radius is not None:
            minimum, whose = self._loiter_minimum()
            if radius < minimum:
                note = (f"loiter: radius {radius:.0f} m raised to {minimum:.0f} m, "
                        f"the {whose} minimum")
                radius = minimum
        altitude = None
        if shape is not None and shape.altitude is not None:
            home = self.route_home()
            if shape.relative and home is None:
                return "no home known yet for an altitude above home"
            altitude = shape.altitude + (home.alt_m if shape.relative and home else 0.0)
            if not ALT_RANGE_M[0] <= altitude <= ALT_RANGE_M[1]:
                return (f"altitude {altitude:.0f} m AMSL is out of range "
                        f"[{ALT_RANGE_M[0]:g}, {ALT_RANGE_M[1]:g}]")
            fence = self.geofence
            why = fence.altitude_violation(altitude) if fence is not None else None
            if why is not None and fence is not None:
                limit = fence.floor_m if why == "below floor" else fence.ceiling_m
                return (f"altitude {altitude:.0f} m AMSL is {why} of the geofence "
                        f"({limit:.0f} m)")
        flown = self._flown_loiter_radius(radius if radius is not None else default_r)
        xy: tuple[float, float] | None = None
        if center is not None:
            lat_deg, lon_deg = center
            if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
                return f"loiter centre ({lat_deg!r}, {lon_deg!r}) is not finite"
            if frame is None or self.geofence is None:
                return "no geofence to check a loiter centre against: send 0 or NaN for here"
            e, n, _ = frame.to_enu(lat_deg, lon_deg, frame.alt0_m)
            xy = (float(e), float(n))
            margin = self.geofence.distance_to_boundary(*xy)
            if margin < flown:
                where = "outside the geofence" if margin < 0 else \
                    f"{margin:.0f} m inside the geofence, less than the loiter radius " \
                    f"{flown:.0f} m"
                return f"loiter centre {lat_deg:.7f}, {lon_deg:.7f} is {where}"
        elif radius is not None and self.geofence is not None:
            own = self.state.own
            if own is not None:
                margin = self.geofence.distance_to_boundary(own.local.x, own.local.y)
                if margin < flown:
                    return (f"a {flown:.0f} m circle here leaves the geofence (the aircraft "
                            f"is {margin:.0f} m inside it)")
        return Plan(xy, radius, shape.direction if shape is not None else None,
                          altitude, note)

    def loiter_center(self, lat_deg: float, lon_deg: float) -> tuple[float, float] | str:
        """A ground station's loiter centre in local metres (the default radius), or why it
        is refused (:meth:`loiter_plan`)."""
        plan = self.loiter_plan((lat_deg, lon_deg), None)
        if isinstance(plan, str):
            return plan
        assert plan.center is not None
        return plan.center

    def _loiter_minimum(self) -> tuple[float, str]:
        """The tightest loiter radius (m) this aircraft may fly at cruise speed, and whose
        limit it is: the airframe's safe turn
        (:func:`supervisor.navigation.guidance.loiter_radius`), or, for a formation leader,
        the formation's turn-rate limit if that is wider (its followers keep formation on
        it: ``supervisor.formation.turns``)."""
        lim = self.config.limits
        v = clamp_speed(lim.cruise_speed, lim)
        airframe = loiter_radius(0.0, v, lim)
        rate = self._turn_limit
        if self.role == "leader" and rate is not None and rate > 0.0 and v / rate > airframe:
            return v / rate, "formation's"
        return airframe, "airframe's"

    def _formation_for(self, leader_id: int) -> FormationSpec | None:
        """The plan's formation re-formed around ``leader_id``: the plan itself for its own
        leader, else ``with_leader`` keeping the plan's leader in a slot at its old place
        (so it can come back, or fly under an operator-chosen leader). Every aircraft keeps
        its place relative to every other, so merging back restores the same slots. None
        when ``leader_id`` is not in the plan or the plan cannot be re-formed around it."""
        if self._plan is None:
            return None
        if leader_id in self._derived:
            return self._derived[leader_id]
        drone = self._plan.drone_by_id(leader_id)
        if drone is None:
            log.warning("cannot re-form around aircraft %s: not in formation %s", leader_id,
                        self._plan.name)
            return None
        if drone.is_leader:
            derived = self._plan
        else:
            try:
                derived = self._plan.with_leader(drone.name, keep_old_leader=True)
            except FormationError as exc:
                log.warning("cannot re-form around aircraft %s: %s", leader_id, exc)
                return None
        self._derived[leader_id] = derived
        return derived

    def _rank_first(self, aircraft_id: int) -> None:
        """The operator's change-leader re-ranks: ``aircraft_id`` becomes rank 0 of the
        succession list this aircraft uses, the others keep their order behind it."""
        if self._plan is None or self._plan.drone_by_id(aircraft_id) is None:
            log.warning("re-ranking %s ignored: not in the formation", aircraft_id)
            return
        self._order = [aircraft_id, *(i for i in self._order if i != aircraft_id)]

    def _change_leader(self, new_id: int, why: str, *, blind: bool = False) -> None:
        """Follow ``new_id`` (or lead, if it is this aircraft), in the formation derived for
        it. A leader that gives up the lead drops its leader hold and becomes a follower;
        either way the formation controller starts afresh on the new leader. ``blind``: the
        change is a succession (the leader is not heard), not the operator's; an aircraft
        that so takes the lead flies its join layer (``_lead_layer``)."""
        formation = None if self.virtual else self._formation_for(new_id)
        if formation is None:
            self.counters["leader_change_rejected"] += 1
            if self.virtual:
                log.warning("leader change to %s ignored: formation %s has a virtual leader",
                            new_id, self._plan.name if self._plan else "?")
            return
        me = self.config.aircraft_id
        was_leading = self.role == "leader"
        old = self.leader_id
        slot = self._own_slot()  # in the formation flown until now
        self.leader_id = new_id
        self.formation = formation
        self.counters["leader_changes"] += 1
        if new_id == me:
            self.counters["leader_elections"] += 1
            log.warning("aircraft %s: takes the lead from %s: %s", me, old, why)
            layered = blind and slot is not None and self.controller.flies_join_layers
            self._lead_layer = slot.join_layer if layered and slot is not None else 0.0
            self._take_the_lead(slot.up if layered and slot is not None else 0.0)
        else:
            if was_leading:
                self.counters["leader_yields"] += 1
                self._lead_hold = None
                self._lead_layer = 0.0
            log.warning("aircraft %s: %s leader %s (was %s): %s", me,
                        "yields the lead and follows" if was_leading else "follows", new_id,
                        old, why)
        self._refresh_leading()
        self.controller.reset()

    def _paced(self, nav: Proposal, own: LocalState, now: float,
               wind: Wind | None) -> Proposal:
        """A formation leader's navigation: heading slewed at the formation's turn-rate
        limit (``supervisor.formation.turns``), speed within what its followers can match.

        A leader that turns at its own bank limit throws its outer followers out of the
        formation, however good their guidance; so does one returning to its route after a
        collision-avoidance manoeuvre or a failsafe, so the slew restarts from the course
        flown whenever the last tick flew anything but navigation. The ground speed is kept
        where the airspeed leaves ``SPEED_RESERVE`` either side in the wind estimate
        ``wind``: a leader holding 20 m/s over the ground into an 8 m/s headwind flies at
        28 m/s, the airframe's limit, and no follower can catch up."""
        w_speed = wind.speed if wind is not None else 0.0
        # planned for the wind rounded up; lowered only 1.5 m/s below (no recomputing
        # every tick for an estimate that hovers about a whole number)
        refresh = False
        if w_speed > self._turn_limit_wind or w_speed < self._turn_limit_wind - 1.5:
            self._turn_limit_wind = math.ceil(w_speed)
            refresh = True
        # and at the speed the route is flown at (the survey planner sizes its turnarounds
        # at the mission's speed: at cruise instead a V of 3 planned for 21.5 m/s turned at
        # 3.8 deg/s, not 5.9, and overshot every lane end by up to 170 m)
        if nav.speed is not None and math.isfinite(nav.speed) and \
                abs(nav.speed - self._turn_limit_speed) > 0.25:
            self._turn_limit_speed = min(max(round(2.0 * nav.speed) / 2.0,
                                             self.config.limits.min_speed),
                                         self.config.limits.max_speed)
            refresh = True
        if refresh:
            self._refresh_leading()
        limit = self._course_limit(own, wind)
        if limit is None or nav.heading is None:
            self._paced_heading = None
            self._route_target = None
            return nav
        prev = self._paced_heading
        last = self.last
        if (prev is None or self._last_tick is None or last is None
                or last.module is not Module.NAVIGATION):
            prev = own.course
        dt = max(0.0, now - self._last_tick) if self._last_tick is not None else 0.0
        step = max(-limit * dt, min(limit * dt, wrap_pi(nav.heading - prev)))
        heading = wrap_2pi(prev + step)
        self._paced_heading = heading
        speed = nav.speed
        if speed is not None:
            lo, hi = ground_speed_bounds(heading, wind, self.config.limits,
                                         reserve=SPEED_RESERVE)
            if not lo <= speed <= hi:
                self.counters["formation_speed_limited_ticks"] += 1
                speed = min(max(speed, lo), hi)
        self._route_target = (nav.heading, speed)
        return replace(nav, heading=heading, speed=speed)

    def _air_command(self, cmd: Command, wind: Wind | None, *,
                     in_air_mass: bool = False) -> Command:
        """The modules' ground course and ground speed as the autopilot's true heading and
        airspeed, through the wind estimate ``wind`` (``supervisor.wind``); as they are in
        still air or before the estimate has settled.

        ``in_air_mass``: the command is a follower's slot keeping, whose ground velocity
        already carries the gust it and its leader fly in (the predictive follower
        dead-reckons the leader with it); converted through the recent wind (mean and gust)
        it is flown as meant, where the slow mean would make the follower fight a gust the
        leader rides. A leader's route, avoidance and the failsafes keep the mean wind: their
        aircraft ride the gusts, as its autopilot's airspeed hold does, which is what the
        followers' dead reckoning assumes of a leader."""
        if not cmd.in_control or cmd.heading is None or wind is None:
            return cmd
        own = self.state.own
        if in_air_mass:
            wind = wind.recent()
        heading, speed = air_targets(cmd.heading, cmd.speed, wind, self.config.limits,
                                     own.airspeed if own is not None else None)
        return Command(heading, cmd.altitude, speed, cmd.in_control)

    def _take_the_lead(self, up: float = 0.0) -> None:
        """This aircraft became the leader (succession or operator). Without a mission of
        its own it flies on what the formation was flying (the failsafe's hold of the lost
        leader's last heading, altitude and speed, or its own state, less its slot's
        height ``up`` above the leader), so the followers re-form around a predictable
        leader instead of one whose autopilot keeps whatever target it had last. Its join
        layer, if it took the lead blind, is added to its route's or its own state's
        altitude (``_lead_layer``, measured from its slot: those are at the formation's
        height, so the slot's is added too); a stale-leader hold is already at the height
        the rules give a blind follower (the leader fact's ``hold-altitude``)."""
        if self._lead_layer:
            self._lead_layer += up
        if self.route is not None:
            return
        ref = self._hold
        own = self.state.own
        if ref is not None:
            self._lead_layer = 0.0  # the hold already flies where the rule puts a blind one
        elif own is not None:
            ref = Proposal(Module.NAVIGATION, heading=own.local.course,
                           altitude=own.local.z - up, speed=own.local.ground_speed)
        if ref is None:
            return
        speed = ref.speed if ref.speed is not None else self.config.limits.cruise_speed
        self._lead_hold = Proposal(
            Module.NAVIGATION, heading=ref.heading, altitude=ref.altitude,
            speed=clamp_speed(speed, self.config.limits),
            urgency=0.5, mode=Mode.NAVIGATION, reason="new leader: flying on the formation's "
            "last heading, altitude and speed")
        log.warning("taking the lead with no mission: holding heading %.0f deg, altitude "
                    "%.0f m%s, %.1f m/s", math.degrees(ref.heading or 0.0), ref.altitude or 0.0,
                    f" {self._lead_layer:+.0f} m (its join layer: blind to the others)"
                    if self._lead_layer else "", speed)

    def _change_formation(self, index: int) -> None:
        """The operator's "change formation": ``index`` into the thesis's templates
        (``supervisor.formation.templates.KINDS``), re-arranging the same aircraft around the
        same leader at the same spacing. A bad index or a template that cannot take this
        formation is counted and logged; the current formation stays."""
        if self.formation is None:
            self.counters["formation_change_rejected"] += 1
            log.warning("change formation %d ignored: this aircraft flies no formation", index)
            return
        if not 0 <= index < len(templates.KINDS):
            self.counters["formation_change_rejected"] += 1
            log.warning("change formation %d ignored: index not in 0..%d (%s)", index,
                        len(templates.KINDS) - 1, ", ".join(templates.KINDS))
            return
        kind = templates.KINDS[index]
        current = self.formation
        lead = current.drone_by_id(self.leader_id) if self.leader_id is not None else None
        if lead is not None and not lead.is_leader:
            current = current.with_leader(lead.name)
        try:
            new = templates.reshaped(current, kind)
        except FormationError as exc:
            self.counters["formation_change_rejected"] += 1
            log.warning("change formation to %s ignored: %s", kind, exc)
            return
        if new.slots == self.formation.slots:
            return
        log.warning("formation changed from %s to %s by the operator", self.formation.name,
                    new.name)
        self.formation = new
        self._plan, self._derived = new, {}  # later leader changes derive from it
        self.counters["formation_changes"] += 1
        self._refresh_leading()
        self.controller.reset()

    def _command(self, d: Decision, proposals: dict[Module, Proposal], own: LocalState | None,
                 leader: LocalState | None) -> Command:
        if not d.in_control or d.action == "release":
            self._loiter_center = None
            self._failsafe_alt = None
            self._home_target = None
            self._hold = None
            return Command.release()
        lim = self.config.limits
        if d.action == "hold_heading":
            if any(v is not None for v in (d.heading, d.altitude, d.speed)):
                # the rule says what to hold (shipped: the leader's last report, at the
                # leader fact's hold altitude: this follower's slot and join layer)
                self._hold = Proposal(Module.FAILSAFE, heading=d.heading, altitude=d.altitude,
                                      speed=d.speed, reason=d.reason)
            elif self._hold is None:
                # hold what the leader was last doing (ArduPilot's plane follower does too)
                ref = leader or own
                self._hold = Proposal(
                    Module.FAILSAFE, heading=ref.course if ref else None,
                    altitude=ref.z if ref else None,
                    speed=leader.ground_speed if leader else lim.cruise_speed)
            return cmdlib.from_proposal(self._hold)
        self._hold = None
        if d.action == "loiter_here" and own is not None and self._op_loiter is not None:
            self._failsafe_alt = self._home_target = self._loiter_center = None
            _, cx, cy, alt = self._op_loiter
            radius, direction = self._loiter_spec()
            given_r, given_dir = self._op_loiter_shape
            radius = given_r if given_r is not None else radius
            direction = given_dir if given_dir is not None else direction
            return cmdlib.from_proposal(loiter(own, (cx, cy), radius, direction, alt,
                                               lim.cruise_speed, lim,
                                               reason="operator: loiter here"))
        if d.action in ("loiter", "return_home") and own is not None:
            radius, direction = self._loiter_spec()
            fs_alt = self.config.failsafe.altitude_m
            if self._failsafe_alt is None:
                self._failsafe_alt = own.z  # held, not re-read every tick
            alt = fs_alt if fs_alt is not None else self._failsafe_alt
            if d.action == "loiter":
                self._home_target = None
                if self._loiter_center is None:
                    self._loiter_center, self._loiter_direction = self._break_away(
                        own, radius, direction)
                p = loiter(own, self._loiter_center, radius, self._loiter_direction, alt,
                           lim.cruise_speed, lim)
            else:
                self._loiter_center = None
                if self._home_target is None:
                    self._home_target = self._nearest_home(own)
                hx, hy, h_alt = self._home_target
                if fs_alt is None and h_alt is not None:
                    alt = h_alt
                p = return_home(own, (hx, hy), alt, lim.cruise_speed, radius, direction, lim)
            return cmdlib.from_proposal(p)
        self._failsafe_alt = None
        self._home_target = None
        self._loiter_center = None
        if d.module == Module.BLEND:
            # Collision avoidance already chose the flyable command closest to the
            # formation's wish (its ``preferred``); blending that again with the formation's
            # own proposal would only weaken the escape. Blend only without its opinion.
            ca = proposals.get(Module.COLLISION_AVOIDANCE)
            if ca is not None and ca.heading is not None:
                return cmdlib.from_proposal(ca)
            return cmdlib.blend(proposals, d.weights)
        return cmdlib.from_proposal(proposals.get(d.module))

    def _break_away(self, own: LocalState, radius: float,
                    direction: int) -> tuple[tuple[float, float], int]:
        """Where a failsafe loiter goes round, and which way: a follower breaks away from
        its formation, turning to the side of its slot (a slot right of the leader turns
        right), on a circle beside its track whose edge it is on, so the whole circle lies
        on its own side and it turns away at once. Circling its own position instead, with
        the configured direction, sent a follower on the left of a V turning right across
        its neighbour, who was still holding the formation's heading, blind in a blackout
        (bench ``blackout_long``: 8 m). Followers on the same side turn the same way at the
        same rate, which keeps their offsets. A leader, a slot on the axis (line astern) or
        an aircraft without a slot circles its own position in ``direction``."""
        me = self._me() if self.role == "follower" else None
        slot = self._slot_geometry(me.name) if me is not None else None
        if slot is None or abs(slot.cross) < 1.0:
            return (own.x, own.y), direction
        side = 1 if slot.cross > 0.0 else -1
        flown = self._flown_loiter_radius(radius)
        rx, ry = math.cos(own.course), -math.sin(own.course)  # to the right of the track
        return (own.x + side * flown * rx, own.y + side * flown * ry), side

    def _flown_loiter_radius(self, radius: float) -> float:
        """The radius the loiter guidance flies for ``radius`` at cruise speed (raised to the
        safe minimum turn radius, :func:`supervisor.navigation.guidance.loiter_radius`)."""
        lim = self.config.limits
        return loiter_radius(radius, clamp_speed(lim.cruise_speed, lim), lim)

    def _loiter_spec(self) -> tuple[float, int]:
        """Failsafe loiter radius (m) and direction (+1 clockwise): ``[failsafe]`` of the
        config, else the mission's ``[loiter]``, else its defaults."""
        fs = self.config.failsafe
        spec = self.mission.loiter if self.mission is not None else LoiterSpec()
        radius = fs.loiter_radius_m if fs.loiter_radius_m is not None else spec.radius_m
        direction = (fs.loiter_direction if fs.loiter_direction is not None
                     else spec.direction)
        return radius, direction

    def _nearest_home(self, own: LocalState) -> tuple[float, float, float | None]:
        """Where a return home goes (local x, y and the altitude to fly there, None: keep
        the failsafe's): the mission's rally point nearest to ``own``, else home (the
        mission's, else the local frame's origin: ``aircraft.home``, the stored or the
        first fix)."""
        frame = self.state.frame
        if self.mission is not None and self.mission.rally_points and frame is not None:
            best = None
            for lat, lon, alt in self.mission.rally_points:
                e, n, _ = frame.to_enu(lat, lon, alt)
                d = math.hypot(float(e) - own.x, float(n) - own.y)
                if best is None or d < best[0]:
                    best = (d, float(e), float(n), alt)
            if best is not None:
                return best[1], best[2], best[3]
        hx, hy = self.route.home_xy if self.route is not None else (0.0, 0.0)
        return hx, hy, None

    def _sup_state(self, d: Decision, faults: set[str], own: object) -> SupState:
        if not self.agent_enabled:
            return SupState.AGENT_OFF
        if own is None:
            return SupState.STANDBY
        if "telemetry_stale" in faults or d.module == Module.FAILSAFE or \
                d.action not in ("none", "loiter_here"):  # the operator's loiter: ACTIVE
            return SupState.FAILSAFE
        return SupState.ACTIVE

    # -- frames out --------------------------------------------------------------------
    def _send_own_state(self, own: OwnTelemetry, wind: Wind | None) -> None:
        g = own.geo
        self.io.send("SUP_OwnPosition", {"Latitude": g.lat_deg, "Longitude": g.lon_deg})
        self.io.send("SUP_OwnMotion", self.io.contract.clamp("SUP_OwnMotion", {
            "Altitude": g.alt_m, "Course": cmdlib.heading_deg(g.course),
            "GroundSpeed": g.ground_speed, "TimeOfValidity": own.gps_tow_ms % 65536,
        }))
        intent = self.intent_source(own.local) if self.intent_source is not None else None
        if intent is None and self.announce_route:
            intent = self._route_intent(own.local, wind)
        if intent is not None and "SUP_OwnIntent" in self.io.contract.by_name:
            self.io.send("SUP_OwnIntent", intent_values(intent, own.gps_tow_ms))

    def _course_limit(self, own: LocalState, wind: Wind | None) -> float | None:
        """The ground-course rate (rad/s) a formation leader turns at: the formation's
        air-heading limit on its course in the wind; None without followers."""
        if self._turn_limit is None or self.role != "leader":
            return None
        telem = self.state.own
        return course_rate_limit(self._turn_limit, own.course, telem.airspeed
                                 if telem is not None else self.config.limits.cruise_speed,
                                 wind)

    def _route_intent(self, own: LocalState, wind: Wind | None) -> Intent | None:
        """What this aircraft, leading a formation along its mission route, is about to do
        (``supervisor.navigation.route_intent``): only while navigation is what it flies,
        paced at the formation's turn-rate limit; ``wind`` is this tick's estimate."""
        target, paced, last = self._route_target, self._paced_heading, self.last
        if (self.role != "leader" or self.route is None or target is None or paced is None
                or last is None or last.module is not Module.NAVIGATION):
            self._route_turning = False
            return None
        leg = self.route.leg_course
        # the course the turn under way ends on: this leg's, or further on through legs too
        # short to fly straight (a U-turn's chords), in the direction it was begun
        turn_end = leg
        if self._route_turning and leg is not None:
            if self._route_turn_side == 0.0:
                d = wrap_pi(leg - paced)
                self._route_turn_side = math.copysign(1.0, d) if d else 0.0
            turn_end = self.route.turn_end_course(own, self._route_rate,
                                                  self._route_turn_side)
        if self._route_turning and (turn_end is None
                                    or abs(wrap_pi(turn_end - paced)) <= TURN_EPS):
            self._route_turning = False  # rolled out on the leg (the chain's last)
        speed = target[1] if target[1] is not None else own.ground_speed
        return route_intent(own, target[0], paced, speed, self._turn_limit,
                            leg_course=leg, cross_track=self._route_xtrack,
                            in_turn=self._route_turning, turn_end=turn_end,
                            turn_side=self._route_turn_side,
                            upcoming=self.route.upcoming_turn(own, self._route_rate),
                            wind=wind, limits=self.config.limits)

    def status_values(self, r: TickReport) -> dict[str, float]:
        """``SUP_Status`` signal values for tick report ``r`` and the current leader and
        role (the heartbeat; ``supervisor replay`` compares them with a recorded one)."""
        unknown = r.faults - self.fault_signals.keys()
        if unknown:
            self.counters["faults_not_in_dbc"] += 1
            log_once(log, "faults_not_in_dbc", logging.ERROR, "faults %s have no Fault* signal "
                     "in SUP_Status of %s: not sent", ", ".join(sorted(unknown)),
                     self.io.contract.path)
        return {
            "SupState": self.codes.state[r.state], "ActiveModule": self.codes.module[r.module],
            "FormationMode": self.codes.mode[r.mode],
            **fault_values(self.fault_signals, r.faults),
            "LeaderId": self.leader_id if self.leader_id is not None else NO_LEADER,
            "AircraftId": self.config.aircraft_id,
            "Role": self.codes.role[self.role],
        }

    def _send_status(self, r: TickReport) -> None:
        self.io.send("SUP_Status", self.status_values(r))

    def _send_counters(self) -> None:
        c = self.io.counters
        self.io.send("SUP_Counters", {
            "RxBadFrames": min(c["rx_bad_total"] + sum(self.state.counters.values()), 65535),
            "TxFailures": min(c["tx_failures"], 65535),
            "BusRestarts": min(c["bus_restarts"], 255),
            "RuleFaults": min(self.engine.faults.fallbacks, 255),
            "IntentDistrusts": min(self.intents.counters["intent_contradicted"], 15),
        })

    def release(self, now: float | None = None, state: SupState = SupState.AGENT_OFF) -> None:
        """Hand control back to the autopilot: a release command, and a heartbeat with
        ``state``: AGENT_OFF when the service stops, FAULT when a tick failed (the loop's
        escalation). With ``now`` the heartbeat keeps its rate (a loop releasing every tick
        does not send ten heartbeats a second); without it, it goes now."""
        self.io.send("SUP_Command", cmdlib.command_values(Command.release()))
        if state is SupState.AGENT_OFF and self.last is None:
            return  # never ticked: nothing said yet that needs correcting
        if now is not None and not self._heartbeat.due(now):
            return
        last = self.last
        faults = set(last.faults) if last is not None else set()
        if state is SupState.AGENT_OFF:
            faults.add("agent_off")
        t = now if now is not None else (last.now if last is not None else 0.0)
        self._send_status(TickReport(t, state, None, Command.release(), None, 0, Zone.FAR,
                                     faults))

    def _gcs_snapshot(self, r: TickReport) -> Snapshot:
        """What the ground link sends for tick report ``r``: the aircraft's last telemetry
        (altitude above home: the local frame's up) and the supervisor's state and mode."""
        from supervisor.gcs.telemetry import Own, Snapshot

        t = self.state.own
        own = None
        if t is not None:
            g = t.geo
            own = Own(g.lat_deg, g.lon_deg, g.alt_m, t.local.z, g.ground_speed, g.course,
                      g.vertical_speed, t.airspeed, t.roll, t.pitch, t.heading,
                      t.battery_percent, t.battery_voltage, t.armed)
        assert self.gcs is not None
        return Snapshot(
            now=r.now, state=r.state, mode=r.mode.value, mode_code=self.codes.mode[r.mode],
            module=r.module.value, reason=r.decision.reason if r.decision is not None else "",
            own=own, faults=frozenset(r.faults),
            refused_signature=self.gcs.refused_signature,
            bad_messages=self.gcs.link.counters["bad_data"]
            + self.gcs.link.counters["parse_errors"])

    # -- the route, as the ground link's mission protocol sees it (gcs.mission_protocol) --
    def route_mission(self) -> Mission | None:
        """The mission whose route is flown (None: none)."""
        return self.mission

    def route_home(self) -> Home | None:
        """Home of a route uploaded from the ground: the mission's, else the local frame's
        origin (None: not known yet)."""
        if self.mission is not None:
            return self.mission.home
        frame = self.state.frame
        return Home(frame.lat0_deg, frame.lon0_deg, frame.alt0_m) if frame else None

    def upload_refused(self) -> str | None:
        """Why no route may come from the ground now (None: it may)."""
        if self.virtual:
            return "a virtual leader flies the fleet's mission file"
        return None

    def replace_route(self, mission: Mission) -> str | None:
        """Fly ``mission`` (validated) from the next tick, from waypoint 0, and keep it in
        the state directory for a restart; why it will not survive one (None: kept)."""
        self.mission = mission
        self.route = None
        self.geofence = None
        self._frame_ready()
        return self._keep("route")

    def replace_fence(self, fence: GeofenceSpec) -> str | None:
        """Keep the aircraft inside ``fence`` (validated against the route and home) from
        the next tick: the geofence check, loiter centres and later uploads use it; the
        route flown goes on where it is. Kept for a restart as :meth:`replace_route`."""
        if self.mission is None:
            return "no mission"  # (the protocol refuses a fence upload without one)
        self.mission = replace(self.mission, geofence=fence)
        frame = self.state.frame
        if frame is not None:
            self.geofence = Geofence.from_mission(self.mission, frame, z_amsl=True)
        log.warning("aircraft %d: new geofence of %d vertices from the ground",
                    self.config.aircraft_id, len(fence.polygon))
        return self._keep("fence")

    def replace_rally(self, points: tuple[tuple[float, float, float], ...]) -> str | None:
        """Return home to the nearest of ``points`` (validated; none: home) from the next
        return home on. Kept for a restart as :meth:`replace_route`."""
        if self.mission is None:
            return "no mission"
        self.mission = replace(self.mission, rally_points=points)
        log.info("aircraft %d: %d rally points from the ground", self.config.aircraft_id,
                 len(points))
        return self._keep("rally")

    def _keep(self, part: str) -> str | None:
        """Write the uploaded parts of the mission (now with ``part``) to the state
        directory; why they will not survive a restart, or None."""
        self._uploaded = self._uploaded | {part}
        if self._route_store is None or self.mission is None:
            return "not kept across a restart: no state directory"
        why = self._route_store.save(self.mission, self._mission_identity, self._uploaded)
        if why is not None:
            self.counters["route_not_saved"] += 1
        return why

    def route_index(self) -> int | None:
        """The waypoint flown towards (None: no route yet)."""
        return self.route.active_index if self.route is not None else None

    def set_route_index(self, index: int) -> str | None:
        """Fly towards waypoint ``index``; why not, or None."""
        if self.route is None:
            return "no route yet"
        try:
            self.route.reset(index)
        except ValueError as exc:
            return str(exc)
        return None

    # -- the settings the ground link reads and sets (supervisor.inflight) -------------
    def settings(self) -> list[tuple[Setting, float]]:
        """Every setting the ground may see, with its value now."""
        gains = getattr(self.controller, "params", None)
        return [(s, inflight.value_of(s, self.config, gains))
                for s in inflight.settings_for(self.config)]

    def set_setting(self, name: str, value: float) -> str | None:
        """Set parameter ``name`` to ``value`` from the next tick on, checked as the config
        file is; why it is refused, or None once set."""
        setting = next((s for s in inflight.settings_for(self.config) if s.name == name), None)
        if setting is None:
            return f"no parameter {name!r}"
        result = inflight.with_value(setting, value, self.config,
                                     getattr(self.controller, "params", None))
        if isinstance(result, str):
            return result
        self.config, gains = result
        if gains is not None:
            self.controller.params = gains  # type: ignore[attr-defined]
        self._rule_config = RuleConfig.from_timeouts(self.config.timeouts,
                                                     self.config.low_battery_percent)
        log.info("aircraft %d: %s (%s) set to %g in flight", self.config.aircraft_id, name,
                 setting.key, value)
        return None

    def status_text(self) -> str:
        """One line for systemd's STATUS= and the log."""
        r = self.last
        if r is None:
            return "starting"
        return (f"{r.state.name.lower()}: mode {r.mode.value}, module {r.module.value}, "
                f"role {self.role}, peers {len(self.state.peers)}"
                + (f", faults {','.join(sorted(r.faults))}" if r.faults else ""))

    def shutdown(self) -> None:
        """Close the rule engine and the ground link (the IO manager belongs to the caller)."""
        if not self._closed:
            self._closed = True
            self.engine.shutdown()
            if self.gcs is not None:
                self.gcs.close()


def make_contract(config: Config) -> Contract:
    """The contract the config names (default: the shipped DBC)."""
    return Contract.load(config.dbc)
