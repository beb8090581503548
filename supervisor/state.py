"""The UAV state manager: turns decoded frames into the aircraft's and its peers' states.

It is the one place that knows how frames fit together (the autopilot's four telemetry
frames form one sample, closed by ``AP_Status``; a peer's position and motion frames form
one state), how old each state is (GPS time of validity against the aircraft's own GPS time),
and whether a value is plausible. Implausible or incomplete data is counted by kind and not
used, so modules only ever see states they can trust, each with its time of validity.

Peer states come over an unprotected radio, so each is checked against the peer's last
trusted state (``supervisor.plausibility``: speed, position jump, climb, acceleration, turn,
time order). A peer's first state, and the first after its track was lost, has nothing to be
checked against; it is held as a *candidate* and trusted only once a second state agrees
with it (one radio period later). Three states in a row that agree with each other but not
with the track restart it: the peer really moved (a GPS glitch that recovered, a restarted
radio), and stray frames cannot lock a peer out. A state is one new position frame with one
new motion frame: one garbage position frame paired with several motion frames would
otherwise agree with itself. A peer whose states keep failing is reported
(``failing_peers``, one warning) until one is trusted again.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass

from supervisor.fleet.identity import ConfigId
from supervisor.formation.intent import Intent, intent_from_values
from supervisor.geodesy import LocalFrame, shifted
from supervisor.home import MAX_HOME_DISTANCE_M, HomeStore
from supervisor.io.manager import IOManager, Received
from supervisor.logs import RateLimitedLogger
from supervisor.model import AircraftLimits, GeoState, LocalState, wrap_pi
from supervisor.plausibility import Envelope, implausible
from supervisor.posfilter import PositionFilter, PositionFilterParams

log = logging.getLogger("supervisor.state")

GPS_WEEK_MS = 604_800_000
TOW16 = 65_536
SAMPLE_SKEW_S = 0.5  # telemetry frames older than this at AP_Status are not part of the sample
MAX_PEER_AGE_S = 30.0  # a state claiming to be older is not worth dead-reckoning
MAX_FUTURE_S = 0.5  # clock skew tolerated before a peer's time of validity is implausible
MAX_PEERS = 16
FAILING_AFTER = 10  # consecutive untrusted states (1 s at 10 Hz) before a peer is reported
CONFIRM_START = 2  # agreeing states that start a peer's track
CONFIRM_RESTART = 3  # agreeing states that replace a track they contradict


@dataclass(frozen=True, slots=True)
class OwnTelemetry:
    """One complete telemetry sample from the autopilot."""

    geo: GeoState
    local: LocalState
    airspeed: float
    roll: float
    pitch: float
    heading: float
    battery_percent: float
    battery_voltage: float
    autopilot_mode: int
    gps_fix: int
    gps_tow_ms: int
    received_at: float
    armed: bool = False


@dataclass(frozen=True, slots=True)
class PeerTrack:
    """The latest trusted state of a peer aircraft (time of validity in ``local.t``)."""

    peer_id: int
    geo: GeoState
    local: LocalState
    received_at: float


def _local(frame: LocalFrame, geo: GeoState, turn_rate: float = 0.0) -> LocalState:
    """East/north from the local frame, ``z`` the altitude itself (m AMSL): every module's
    altitude is then directly an autopilot target, and the curvature drop of the tangent
    plane (8 cm at 1 km) never leaks into altitude commands."""
    s = frame.to_local(geo, turn_rate)
    return LocalState(s.x, s.y, geo.alt_m, s.ground_speed, s.course, s.vertical_speed, s.t,
                      turn_rate)


class StateManager:
    """Keeps own and peer states from an ``IOManager``'s latest frames.

    The local frame is ``frame`` if given (the configured home), else the first own fix,
    kept in ``home_store`` when given (and taken back from it when the first fix is armed:
    see :mod:`supervisor.home`). Local states have x east and y north of the frame's
    origin, and z the altitude (m AMSL).
    """

    def __init__(self, io: IOManager, own_id: int, limits: AircraftLimits,
                 frame: LocalFrame | None = None, envelope: Envelope | None = None,
                 home_store: HomeStore | None = None,
                 position_filter: PositionFilterParams | None = None) -> None:
        self.io = io
        self.own_id = own_id
        self.limits = limits
        self.frame = frame
        self.envelope = envelope or Envelope.for_limits(limits)
        self.home_store = home_store
        #: where the frame's origin came from: "given", "first fix" or "stored"
        self.home_source = "given" if frame is not None else ""
        self.own: OwnTelemetry | None = None
        self.peers: dict[int, PeerTrack] = {}
        #: rejected or unusable data by kind (their sum goes into SUP_Counters.RxBadFrames)
        self.counters: Counter[str] = Counter()
        #: what happened to tracks: ``peer_tracks_started``, ``peer_tracks_restarted``
        self.track_events: Counter[str] = Counter()
        self._candidates: dict[int, list[PeerTrack]] = {}
        self._failures: dict[int, Counter[str]] = {}
        self._failing: set[int] = set()
        self._limited = RateLimitedLogger(log, interval_s=30.0)
        #: the own position smoothed with the own velocity (``supervisor.posfilter``)
        self.position_filter = PositionFilter(position_filter)
        self._status_seq = 0
        self._peer_seq: dict[int, int] = {}
        self._peer_pos_seq: dict[int, int] = {}
        self._tow_ref: tuple[float, int] | None = None  # (supervisor time, GPS tow ms)
        self._peer_names = {pid: io.contract.peer_frame_names(pid)
                            for pid in range(MAX_PEERS) if pid != own_id}
        #: each peer's latest intent (``RADIO_PeerIntent<kk>``), its time of validity
        #: unwrapped like a state's: whether to believe it is
        #: :class:`supervisor.formation.intent.IntentTracker`'s business
        self.intents: dict[int, Intent] = {}
        self._intent_names = {pid: f"RADIO_PeerIntent{pid:02d}" for pid in self._peer_names
                              if f"RADIO_PeerIntent{pid:02d}" in io.contract.by_name}
        self._intent_seq: dict[int, int] = {}
        #: each peer's last heard configuration identity (``RADIO_PeerConfig<kk>``): which
        #: formation and mission it flies (``supervisor.fleet.identity``)
        self.configs: dict[int, ConfigId] = {}
        self._config_names = {pid: f"RADIO_PeerConfig{pid:02d}" for pid in self._peer_names
                              if f"RADIO_PeerConfig{pid:02d}" in io.contract.by_name}
        self._config_seq: dict[int, int] = {}

    # -- time -------------------------------------------------------------------------
    def gps_time_ms(self, now: float) -> float | None:
        """The GPS time of week (ms) at supervisor time ``now``, from the last sample."""
        if self._tow_ref is None:
            return None
        t0, tow = self._tow_ref
        return (tow + (now - t0) * 1000.0) % GPS_WEEK_MS

    def own_age(self, now: float) -> float:
        """Seconds since the last complete own telemetry sample (infinity if none)."""
        return math.inf if self.own is None else now - self.own.received_at

    # -- update -----------------------------------------------------------------------
    def update(self, now: float) -> None:
        """Pull new frames from the IO manager."""
        io = self.io
        # a frame's seq is its count of accepted frames: equal, nothing new
        seq = io.seqs.get  # io.seq, without a method call per frame (16 peers x 3 frames)
        if seq("AP_Status", 0) != self._status_seq:
            status = io.latest("AP_Status")
            if status is not None and status.seq != self._status_seq:
                self._status_seq = status.seq
                self._take_sample(status)
        peer_seq = self._peer_seq
        for peer_id, (pos_name, mot_name) in self._peer_names.items():
            if seq(mot_name, 0) == peer_seq.get(peer_id, 0):  # 0: never heard
                continue
            motion = io.latest(mot_name)
            if motion is None or motion.seq == peer_seq.get(peer_id):
                continue
            position = self.io.latest(pos_name)
            if position is None or abs(motion.t - position.t) > SAMPLE_SKEW_S:
                self._peer_seq[peer_id] = motion.seq
                self.counters["peer_incomplete"] += 1
                continue
            if position.seq == self._peer_pos_seq.get(peer_id):
                continue  # a state is a new position with a new motion: wait for its position
            self._peer_seq[peer_id] = motion.seq
            self._peer_pos_seq[peer_id] = position.seq
            self._take_peer(peer_id, position, motion, now)
        for peer_id, frame in self._new_frames(self._intent_names, self._intent_seq):
            self._take_intent(peer_id, frame)
        for peer_id, frame in self._new_frames(self._config_names, self._config_seq):
            self.configs[peer_id] = ConfigId.from_values(frame.values)

    def _new_frames(self, names: dict[int, str], seen: dict[int, int]
                    ) -> list[tuple[int, Received]]:
        """Each peer's frame of ``names`` that is new since the sequence number ``seen``
        holds for it (updated): the cheap count first, then the frame itself."""
        io, out = self.io, []
        seq = io.seqs.get
        for peer_id, name in names.items():
            if seq(name, 0) == seen.get(peer_id, 0):
                continue
            frame = io.latest(name)
            if frame is None or frame.seq == seen.get(peer_id):
                continue
            seen[peer_id] = frame.seq
            out.append((peer_id, frame))
        return out

    def _valid_time(self, tov_ms: int, received_at: float) -> float | None:
        """Supervisor time of a peer frame's ``TimeOfValidity`` (ms mod 65536) received at
        ``received_at``, or None when it is implausible or there is no GPS time yet."""
        gps_now = self.gps_time_ms(received_at)
        if gps_now is None:
            return None
        diff = (tov_ms - int(gps_now) % TOW16 + TOW16 // 2) % TOW16 - TOW16 // 2
        age_at_rx = -diff / 1000.0
        if age_at_rx < -MAX_FUTURE_S or age_at_rx > MAX_PEER_AGE_S:
            return None
        return received_at - max(age_at_rx, 0.0)

    def _take_intent(self, peer_id: int, frame: Received) -> None:
        t_valid = self._valid_time(int(frame.values["TimeOfValidity"]), frame.t)
        if t_valid is None:
            self.counters["peer_intent_bad_time"] += 1
            return
        self.intents[peer_id] = intent_from_values(frame.values, t_valid)

    def _take_sample(self, status: Received) -> None:
        parts = [self.io.latest(n) for n in ("AP_Position", "AP_Kinematics", "AP_Attitude")]
        if any(p is None or status.t - p.t > SAMPLE_SKEW_S for p in parts):
            self.counters["telemetry_incomplete"] += 1
            return
        pos, kin, att = (p.values for p in parts if p is not None)
        s = status.values
        if int(s["GpsFix"]) < 2:
            self.counters["telemetry_no_fix"] += 1
            return
        tow = int(s["GpsTimeOfWeek"])
        geo = GeoState(pos["Latitude"], pos["Longitude"], kin["Altitude"], kin["GroundSpeed"],
                       math.radians(kin["Course"]), kin["VerticalSpeed"], status.t)
        if self.frame is None:
            self.frame = self._origin(geo, bool(int(s["Armed"])))
        prev = self.own
        turn_rate = 0.0
        local = _local(self.frame, geo)
        if prev is not None:
            dt = (tow - prev.gps_tow_ms) % GPS_WEEK_MS / 1000.0
            if dt <= 0.0:
                self.counters["telemetry_repeated_time"] += 1
                return
            jump = math.hypot(local.x - prev.local.x, local.y - prev.local.y)
            if jump > 2.0 * self.limits.max_speed * dt + 30.0:
                self.counters["telemetry_position_jump"] += 1
                return
            if dt < 2.0:
                turn_rate = wrap_pi(geo.course - prev.geo.course) / dt
        fx, fy = self.position_filter.update(tow / 1000.0, local.x, local.y, geo.ground_speed,
                                             geo.course)
        if fx != local.x or fy != local.y:
            geo = shifted(geo, fx - local.x, fy - local.y)
        self._tow_ref = (status.t, tow)
        self.own = OwnTelemetry(
            geo=geo,
            local=LocalState(fx, fy, local.z, local.ground_speed, local.course,
                             local.vertical_speed, local.t, turn_rate),
            airspeed=att["Airspeed"], roll=math.radians(att["Roll"]),
            pitch=math.radians(att["Pitch"]), heading=math.radians(att["TrueHeading"]),
            battery_percent=s["BatteryPercent"], battery_voltage=s["BatteryVoltage"],
            autopilot_mode=int(s["AutopilotMode"]), gps_fix=int(s["GpsFix"]), gps_tow_ms=tow,
            received_at=status.t, armed=bool(int(s["Armed"])),
        )

    def _origin(self, fix: GeoState, armed: bool) -> LocalFrame:
        """The local frame at the first fix: the stored home when the autopilot is armed
        (a restart in flight) and it is near, else the fix itself, then stored."""
        store = self.home_store
        if store is not None and armed:
            stored = store.load()
            if stored is not None:
                frame = LocalFrame(*stored)
                e, n, _ = frame.to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m)
                if math.hypot(e, n) <= MAX_HOME_DISTANCE_M:
                    self.home_source = "stored"
                    return frame
                self.counters["home_stored_too_far"] += 1
        self.home_source = "first fix"
        if store is not None:
            store.save(fix.lat_deg, fix.lon_deg, fix.alt_m)
        return LocalFrame(fix.lat_deg, fix.lon_deg, fix.alt_m)

    def _take_peer(self, peer_id: int, position: Received, motion: Received, now: float) -> None:
        m = motion.values
        gps_now = self.gps_time_ms(motion.t)
        if gps_now is None:
            self.counters["peer_no_own_time"] += 1
            return
        # The frame carries the time of validity modulo 65.536 s; unwrap it against our own
        # GPS time: the difference is the state's age when it was received.
        diff = (int(m["TimeOfValidity"]) - int(gps_now) % TOW16 + TOW16 // 2) % TOW16 - TOW16 // 2
        age_at_rx = -diff / 1000.0
        if age_at_rx < -MAX_FUTURE_S or age_at_rx > MAX_PEER_AGE_S:
            self._reject(peer_id, "implausible_time", now)
            return
        t_valid = motion.t - max(age_at_rx, 0.0)
        if self.frame is None:
            self.counters["peer_no_frame"] += 1
            return
        geo = GeoState(position.values["Latitude"], position.values["Longitude"], m["Altitude"],
                       m["GroundSpeed"], math.radians(m["Course"]), 0.0, t_valid)
        state = _local(self.frame, geo)
        track = self.peers.get(peer_id)
        kind = implausible(track.local if track is not None else None, state, self.envelope)
        if kind is None and track is not None:
            self._trust(peer_id, track, geo, motion.t, now)
            return
        if kind is not None:
            self._reject(peer_id, kind, now)
            if kind in ("implausible_speed", "out_of_order"):
                return  # never a candidate: impossible on its own, or older than the track
        # Untrusted states that agree with each other, oldest first: a peer's first track
        # needs CONFIRM_START of them, replacing a track that they contradict CONFIRM_RESTART
        chain = self._candidates.get(peer_id, [])
        if chain and implausible(chain[-1].local, state, self.envelope) is not None:
            if track is None:
                self._reject(peer_id, "unconfirmed", now)  # the chain is never trusted
            chain = []
        candidate = PeerTrack(peer_id, geo, state, motion.t)
        chain = [*chain[-(CONFIRM_RESTART - 1):], candidate]
        need = CONFIRM_START if track is None else CONFIRM_RESTART
        if len(chain) < need:
            self._candidates[peer_id] = chain
            return
        event = "peer_tracks_restarted" if track is not None else "peer_tracks_started"
        self.track_events[event] += 1
        if track is not None:
            log.warning("peer %d: track restarted: %d states agree with each other but not "
                        "with the old track (%s)", peer_id, len(chain), kind)
        self._trust(peer_id, chain[-2], geo, motion.t, now)

    def _trust(self, peer_id: int, prev: PeerTrack, geo: GeoState, received_at: float,
               now: float) -> None:
        """Make ``geo`` peer ``peer_id``'s track, its turn and climb rates estimated from the
        trusted (or agreeing candidate) state ``prev`` before it."""
        assert self.frame is not None
        turn_rate = vertical = 0.0
        dt = geo.t_valid - prev.local.t
        if 0.0 < dt < 3.0:
            turn_rate = wrap_pi(geo.course - prev.geo.course) / dt
            vertical = (geo.alt_m - prev.geo.alt_m) / dt
            # smooth the estimates: the radio delivers at a few hertz with jitter
            # (altitude is quantised to 0.2 m: the climb rate needs a longer filter)
            turn_rate = 0.5 * turn_rate + 0.5 * prev.local.turn_rate
            vertical = 0.15 * vertical + 0.85 * prev.local.vertical_speed
        geo = GeoState(geo.lat_deg, geo.lon_deg, geo.alt_m, geo.ground_speed, geo.course,
                       vertical, geo.t_valid)
        self.peers[peer_id] = PeerTrack(peer_id, geo, _local(self.frame, geo, turn_rate),
                                        received_at)
        self._candidates.pop(peer_id, None)
        self._failures.pop(peer_id, None)
        if peer_id in self._failing:
            self._failing.discard(peer_id)
            log.warning("peer %d: its states are plausible again", peer_id)

    def _reject(self, peer_id: int, kind: str, now: float) -> None:
        """Count an untrusted state of ``peer_id``; report the peer once it keeps failing."""
        self.counters[f"peer_{kind}"] += 1
        fails = self._failures.setdefault(peer_id, Counter())
        fails[kind] += 1
        if sum(fails.values()) >= FAILING_AFTER and peer_id not in self._failing:
            self._failing.add(peer_id)
            why = ", ".join(f"{k.replace('_', ' ')} {n}" for k, n in fails.most_common())
            self._limited.warning(("failing", peer_id), "peer %d: its last %d states were "
                                  "implausible (%s): not used", peer_id, sum(fails.values()),
                                  why, now=now)

    @property
    def failing_peers(self) -> frozenset[int]:
        """Peers whose last ``FAILING_AFTER`` or more states were all rejected."""
        return frozenset(self._failing)

    def peer_age(self, peer_id: int, now: float) -> float:
        """Age (s) of a peer's state at ``now`` (infinity if never heard)."""
        p = self.peers.get(peer_id)
        return math.inf if p is None else now - p.local.t
