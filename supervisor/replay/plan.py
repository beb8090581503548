"""A recorded log cut into the aircraft's ticks, with what the aircraft recorded at each.

The aircraft's own frames (those the DBC says the supervisor sends: ``SUP_*``) are not input
to the replay: a supervisor never receives its own frames. Each recorded ``SUP_Command`` is
one tick of the supervisor that flew (it sends one per tick), at the frame's time; the
frames logged before it are that tick's input, and the ``SUP_Status`` logged after it (the
2 Hz heartbeat) belongs to it. A log without ``SUP_Command`` frames (the supervisor was
off, or not yet installed) is replayed at the config's loop rate from its first frame, with
nothing recorded to compare against.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import can

from supervisor.errors import LogError
from supervisor.io.contract import Contract
from supervisor.io.replay import log_position

#: The DBC node of the supervisor: frames it sends are the aircraft's own record.
OWN_NODE = "SUP"
#: The autopilot's telemetry: a log without any of it has nothing to replay.
TELEMETRY_FRAMES = ("AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status")
#: Signals of protected frames that are not decisions (end-to-end protection).
E2E_SIGNALS = ("AliveCounter", "CRC")


@dataclass(frozen=True, slots=True)
class Recorded:
    """What the aircraft sent at one tick: ``SUP_Command``'s values (every tick) and
    ``SUP_Status``'s (heartbeat ticks only; None between), without counter and CRC."""

    command: dict[str, float] | None = None
    status: dict[str, float] | None = None


@dataclass(frozen=True, slots=True)
class TickPlan:
    """One tick to replay: at time ``t`` (s, the log's clock), after the input frames
    ``[0, upto)`` have been received."""

    t: float
    upto: int
    recorded: Recorded


@dataclass(frozen=True, slots=True)
class LogPlan:
    """A log ready to replay: its input frames and its ticks."""

    path: Path
    inputs: list[can.Message]
    ticks: list[TickPlan]
    has_record: bool
    recorded_aircraft: int | None


def _decode(contract: Contract, path: Path, index: int, msg: can.Message
            ) -> dict[str, float]:
    spec = contract.specs[msg.arbitration_id]
    try:
        values = spec.message.decode(bytes(msg.data), decode_choices=False, scaling=True)
    except Exception as exc:  # cantools raises several types for a bad payload
        raise LogError(f"{log_position(path, index)}: cannot decode the aircraft's own "
                       f"{spec.name}: {exc}") from exc
    return {k: float(v) for k, v in values.items()  # type: ignore[union-attr, arg-type]
            if k not in E2E_SIGNALS}


def plan_replay(path: Path, frames: Sequence[can.Message], contract: Contract, *,
                aircraft_id: int, aircraft_name: str, loop_hz: float) -> LogPlan:
    """Cut ``frames`` (read from ``path``) into ticks (see the module docstring).

    Raises ``LogError`` when the log holds no telemetry, or holds another aircraft's
    record (its ``SUP_Status.AircraftId`` is not ``aircraft_id``).
    """
    own_ids = {fid for fid, spec in contract.specs.items()
               if OWN_NODE in (spec.message.senders or [])}
    command_id = contract.frame_id("SUP_Command")
    status_id = contract.frame_id("SUP_Status")
    telemetry = {contract.frame_id(n) for n in TELEMETRY_FRAMES}
    inputs: list[can.Message] = []
    ticks: list[TickPlan] = []
    pending: tuple[float, int, dict[str, float]] | None = None
    recorded_id: int | None = None
    seen_telemetry = False
    for index, msg in enumerate(frames):
        fid = msg.arbitration_id
        own = (fid in own_ids and not msg.is_extended_id and not msg.is_error_frame
               and not msg.is_remote_frame)
        if not own:
            inputs.append(msg)
            seen_telemetry = seen_telemetry or fid in telemetry
            continue
        if fid == command_id:
            if pending is not None:
                ticks.append(TickPlan(pending[0], pending[1], Recorded(pending[2])))
            pending = (msg.timestamp, len(inputs), _decode(contract, path, index, msg))
        elif fid == status_id:
            status = _decode(contract, path, index, msg)
            if recorded_id is None:
                recorded_id = int(status["AircraftId"])
                if recorded_id != aircraft_id:
                    raise LogError(
                        f"{log_position(path, index)}: this is aircraft {recorded_id}'s log "
                        f"(SUP_Status.AircraftId), the config is aircraft {aircraft_id} "
                        f"({aircraft_name})")
            if pending is not None:
                ticks.append(TickPlan(pending[0], pending[1], Recorded(pending[2], status)))
                pending = None
    if pending is not None:
        ticks.append(TickPlan(pending[0], pending[1], Recorded(pending[2])))
    if not seen_telemetry:
        raise LogError(f"{path}: no autopilot telemetry ({', '.join(TELEMETRY_FRAMES)}) in "
                       f"{len(frames)} frames: nothing to replay for aircraft {aircraft_id} "
                       f"({aircraft_name})")
    has_record = bool(ticks)
    if not has_record:
        ticks = _fixed_rate_ticks(inputs, loop_hz)
    return LogPlan(path, inputs, ticks, has_record, recorded_id)


def _fixed_rate_ticks(inputs: Sequence[can.Message], loop_hz: float) -> list[TickPlan]:
    """Ticks at ``loop_hz`` from the first frame to the last (no recorded ticks)."""
    times = [m.timestamp for m in inputs]
    t0, t1 = times[0], times[-1]
    n = int((t1 - t0) * loop_hz + 1e-9)
    out = []
    for k in range(n + 1):
        t = t0 + k / loop_hz
        out.append(TickPlan(t, bisect.bisect_right(times, t), Recorded()))
    return out
