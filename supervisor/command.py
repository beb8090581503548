"""Turning an arbitration decision into autopilot targets, and targets into frames.

Pure functions: the blend of several modules' proposals (weighted circular mean for
heading, weighted mean for altitude and speed), and the clamping of targets into the
contract's ranges before strict encoding.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from supervisor.model import Command, Module, Proposal, wrap_2pi


def blend(proposals: Mapping[Module, Proposal], weights: Mapping[Module, float]) -> Command:
    """The weighted blend of the proposals that have an opinion on each target.

    A module with weight 0, or with no target for a quantity, does not take part for that
    quantity. Headings blend on the circle (a mean of 350° and 10° is 0°, not 180°).
    """
    hx = hy = hw = 0.0
    alt = altw = spd = spdw = 0.0
    for module, w in weights.items():
        p = proposals.get(module)
        if p is None or w <= 0.0:
            continue
        if p.heading is not None:
            hx += w * math.sin(p.heading)
            hy += w * math.cos(p.heading)
            hw += w
        if p.altitude is not None:
            alt += w * p.altitude
            altw += w
        if p.speed is not None:
            spd += w * p.speed
            spdw += w
    heading = wrap_2pi(math.atan2(hx, hy)) if hw > 0 and math.hypot(hx, hy) > 1e-9 else None
    return Command(heading, alt / altw if altw else None, spd / spdw if spdw else None,
                   in_control=hw > 0 or altw > 0 or spdw > 0)


def from_proposal(p: Proposal | None) -> Command:
    """The command that carries one proposal's targets (release if it has none)."""
    if p is None or (p.heading is None and p.altitude is None and p.speed is None):
        return Command.release()
    return Command(p.heading, p.altitude, p.speed, in_control=True)


def heading_deg(angle: float) -> float:
    """A heading (rad) as the contract carries it: degrees in ``[0, 359.99]``, 0.01 steps."""
    return min(round(math.degrees(wrap_2pi(angle)), 2), 359.99)


def command_values(cmd: Command) -> dict[str, float]:
    """``SUP_Command`` signal values (degrees and metres at the CAN edge), clamped."""
    return {
        "InControl": 1 if cmd.in_control else 0,
        "HoldHeading": 1 if cmd.in_control and cmd.heading is not None else 0,
        "HoldAltitude": 1 if cmd.in_control and cmd.altitude is not None else 0,
        "HoldSpeed": 1 if cmd.in_control and cmd.speed is not None else 0,
        "TargetHeading": heading_deg(cmd.heading or 0.0),
        "TargetAltitude": min(max(cmd.altitude or 0.0, -500.0), 12607.0),
        "TargetSpeed": min(max(cmd.speed or 0.0, 0.0), 100.0),
    }
