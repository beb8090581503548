"""``supervisor run``: the on-board service."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import threading
from collections.abc import Mapping
from types import FrameType

from supervisor.errors import SupervisorError

log = logging.getLogger("supervisor")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run the supervisor (the on-board service)",
        description="Run the mission supervisor: open the CAN bus, read the autopilot's "
                    "telemetry and the radio's peer states, and send arbitrated targets at the "
                    "configured rate until SIGTERM or SIGINT. SIGHUP reloads the rules (after "
                    "checking them). Refuses to start on a config, formation, mission or rules "
                    "that do not check. Under systemd (Type=notify) it reports READY, WATCHDOG, "
                    "STATUS and STOPPING.")
    p.add_argument("--config", "-c", required=True, help="path to supervisor.toml")
    p.add_argument("--log-level", default="info", help="debug, info, warning, error")
    p.set_defaults(func=run)


def rejected_summary(io_counters: Mapping[str, int], state_counters: Mapping[str, int]) -> str:
    """One line: the frames rejected by the IO manager and the data rejected by the state
    manager during the run, by kind, most first (``none`` if nothing was), then the CAN
    error frames by class (``rx_error_<class>``) if there were any."""
    kinds = {k.removeprefix("rx_bad_"): v for k, v in io_counters.items()
             if k.startswith("rx_bad_") and k != "rx_bad_total" and v}
    kinds.update({k: v for k, v in state_counters.items() if v})
    classes = {k.removeprefix("rx_error_"): v for k, v in io_counters.items()
               if k.startswith("rx_error_") and v}
    if not kinds:
        return "rejected frames: none"
    line = f"rejected frames: {sum(kinds.values())} ({_most_first(kinds)})"
    if classes:
        line += f"; error frames by class: {_most_first(classes)}"
    return line


def _most_first(counts: Mapping[str, int]) -> str:
    """``a 40, b 5``: the counts, largest first."""
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))


def run(args: argparse.Namespace) -> int:
    from supervisor.logs import print_problem, setup_logging

    setup_logging(args.log_level)
    from supervisor.cli.cmd_check import check_all

    problems = check_all(args.config)
    if problems:
        for line in problems:
            print_problem(line)
        print_problem(f"supervisor: not started: {len(problems)} problem(s) in "
                      f"{args.config} (exit status 2)")
        return 2
    from supervisor.app import Supervisor, make_contract
    from supervisor.config import load_config
    from supervisor.io.manager import IOManager
    from supervisor.loop import ControlLoop
    from supervisor.notify import ServiceNotifier
    from supervisor.rules.engine import freeze_startup_objects

    cfg = load_config(args.config, state_directory=os.environ.get("STATE_DIRECTORY"))
    notifier = ServiceNotifier.from_env()
    io = IOManager(make_contract(cfg), cfg.can)
    if not io.start():
        log.warning("CAN bus not open yet (%s); retrying with back-off", io.health.last_error)
    sup = None
    # A stop asked for while the supervisor is still starting (rules loading, a slow
    # board) is honoured like one asked for later: the loop returns at once and the
    # service exits cleanly, instead of dying of the signal's default action.
    stop = threading.Event()
    reload_requested = threading.Event()

    def on_stop(signum: int, frame: FrameType | None) -> None:
        log.info("signal %d: stopping", signum)
        stop.set()

    def on_hup(signum: int, frame: FrameType | None) -> None:
        reload_requested.set()

    signal.signal(signal.SIGTERM, on_stop)
    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGHUP, on_hup)
    try:
        try:
            sup = Supervisor(cfg, io)
        except SupervisorError as exc:
            print_problem(f"supervisor: error: {exc}")
            return 2
        loop = ControlLoop(sup, notifier, rate_hz=cfg.loop_hz,
                           ready_grace_s=cfg.timeouts.ready_grace_s, stop=stop)
        loop.reload_requested = reload_requested
        # start-up objects (DBC, rules, modules) live until exit: keep them out of the
        # full collections that would otherwise cost the loop 10-20 ms now and then
        frozen = freeze_startup_objects()
        log.debug("%d start-up objects frozen out of garbage collection", frozen)
        log.info("supervisor %s (aircraft %d) on %s:%s at %g Hz", cfg.name, cfg.aircraft_id,
                 cfg.can.interface, cfg.can.channel, cfg.loop_hz)
        stats = loop.run()
        log.info("stopped after %d ticks (%d overruns, max tick %.1f ms)", stats.ticks,
                 stats.overruns, stats.max_tick_s * 1e3)
        log.info("%s", rejected_summary(io.counters, sup.state.counters))
        return 0
    finally:
        if sup is not None:
            sup.shutdown()
        io.shutdown()
        notifier.close()
