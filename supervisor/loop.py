"""The real-time control loop of ``supervisor run``.

A fixed-rate loop (deadline-based, so the rate does not drift with tick cost; overruns are
counted and the schedule skips ahead rather than bursting). The loop itself sends systemd's
``WATCHDOG=1`` every tick, so a stalled loop stops the pings and systemd restarts the
service; so does a tick that keeps failing: after ``fault_after`` consecutive failed ticks
the loop *latches* a fault (control released, ``SUP_Status`` says FAULT, the traceback is
logged once with the count, ``STATUS=`` says why) and stops pinging, so systemd's watchdog
restarts a fresh process. A failure below that bound releases control for that tick only,
logged in one line. ``READY=1`` is sent once the bus is open and the first telemetry has arrived, or
after the configured grace period with the reason in ``STATUS=``. SIGHUP asks for a rules
reload, which happens in the loop's own thread (a CLIPS environment has one owner).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from supervisor.app import Supervisor
from supervisor.model import SupState
from supervisor.notify import ServiceNotifier

log = logging.getLogger("supervisor.loop")

#: Consecutive failed ticks (1 s at 10 Hz) after which the loop latches a fault and stops
#: pinging the watchdog: a tick that always raises is a bug a restart may clear, and an
#: aircraft whose supervisor cannot tick must not look alive to systemd.
FAULT_AFTER_FAILURES = 10


@dataclass
class LoopStats:
    """How the loop kept time."""

    ticks: int = 0
    overruns: int = 0
    max_tick_s: float = 0.0
    reloads: int = 0
    failed_reloads: int = 0
    tick_errors: int = 0
    consecutive_errors: int = 0
    faulted: bool = False
    gaps: list[float] = field(default_factory=list)


class ControlLoop:
    """Runs ``supervisor.tick`` at ``rate_hz`` until ``stop`` is set.

    ``clock`` and ``sleep`` are injectable so tests can drive it; the defaults are the
    monotonic clock and ``stop.wait``.
    """

    def __init__(self, supervisor: Supervisor, notifier: ServiceNotifier, *, rate_hz: float,
                 ready_grace_s: float, stop: threading.Event | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 before_tick: Callable[[float], None] | None = None,
                 fault_after: int = FAULT_AFTER_FAILURES) -> None:
        if fault_after < 1:
            raise ValueError(f"fault_after must be >= 1, got {fault_after}")
        self.sup = supervisor
        self.notifier = notifier
        self.period = 1.0 / rate_hz
        self.ready_grace_s = ready_grace_s
        self.stop = stop or threading.Event()
        self.reload_requested = threading.Event()
        self.clock = clock
        self.before_tick = before_tick
        self.fault_after = fault_after
        self.stats = LoopStats()
        self._status = ""
        self._fault_text = ""

    def _maybe_ready(self, now: float, started: float) -> None:
        if self.notifier.is_ready:
            return
        if not self.sup.io.health.up:
            if now - started >= self.ready_grace_s:
                self.notifier.ready(f"degraded: CAN bus not open after {self.ready_grace_s:g} s: "
                                    f"{self.sup.io.health.last_error}")
            return
        if self.sup.state.own is not None:
            self.notifier.ready(self.sup.status_text())
        elif now - started >= self.ready_grace_s:
            self.notifier.ready(f"degraded: no telemetry from the autopilot after "
                                f"{self.ready_grace_s:g} s")

    def _reload(self) -> None:
        self.reload_requested.clear()
        if self.sup.engine.reload():  # the engine's own rules directory, checked first
            self.stats.reloads += 1
            log.warning("rules reloaded from %s", self.sup.engine.rules_dir)
        else:
            self.stats.failed_reloads += 1
            log.error("rules reload failed, keeping the last good rules: %s",
                      self.sup.engine.last_reload_error)

    def _tick(self, now: float) -> None:
        """One supervisor tick; a failure releases control, and ``fault_after`` of them in
        a row latch the fault (see the module's docstring)."""
        st = self.stats
        try:
            self.sup.tick(now)
        except Exception as exc:  # a bug must not take the aircraft's supervisor down
            st.tick_errors += 1
            st.consecutive_errors += 1
            self.sup.release(now, SupState.FAULT)
            if st.consecutive_errors == 1:
                log.error("control tick failed (%s: %s); control released for this tick",
                          type(exc).__name__, exc)
            if st.consecutive_errors >= self.fault_after:
                st.faulted = True
                self._fault_text = (f"fault: control tick failed {st.consecutive_errors} "
                                    f"times in a row ({type(exc).__name__}: {exc}); control "
                                    "released, watchdog pings stopped")
                log.critical("control tick failed %d times in a row, the last with this "
                             "traceback; FAULT: control released, watchdog pings stopped so "
                             "systemd restarts the service", st.consecutive_errors,
                             exc_info=True)
            return
        if st.consecutive_errors:
            log.warning("control tick recovered after %d failed ticks", st.consecutive_errors)
            st.consecutive_errors = 0

    def run(self) -> LoopStats:
        """Run until ``stop`` is set; then release control and say STOPPING."""
        started = self.clock()
        deadline = started
        last = None
        try:
            while not self.stop.is_set():
                now = self.clock()
                if self.reload_requested.is_set():
                    self._reload()
                if self.before_tick is not None:
                    self.before_tick(now)
                t0 = self.clock()
                if self.stats.faulted:
                    self.sup.release(now, SupState.FAULT)  # latched: wait for the restart
                else:
                    self._tick(now)
                if not self.stats.faulted:
                    self.notifier.watchdog(now)
                self._maybe_ready(now, started)
                status = self._fault_text or self.sup.status_text()
                if status != self._status:
                    self._status = status
                    self.notifier.status(status)
                dt = self.clock() - t0
                self.stats.ticks += 1
                self.stats.max_tick_s = max(self.stats.max_tick_s, dt)
                if last is not None and len(self.stats.gaps) < 10_000:
                    self.stats.gaps.append(now - last)
                last = now
                deadline += self.period
                wait = deadline - self.clock()
                if wait < 0:
                    self.stats.overruns += 1
                    deadline = self.clock()
                    continue
                self.stop.wait(wait)
        finally:
            self.sup.release()
            self.notifier.stopping("stopping: control released to the autopilot")
        return self.stats
