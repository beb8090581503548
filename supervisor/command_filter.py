"""Which operator commands to act on: each once, a restarted ground station heard, replays not.

``GND_OperatorCommand`` carries a 16-bit sequence number and no authentication, so a command
is known by its sequence number *and* content (command, argument), and what it means to hear
one again depends on how long ago it was accepted:

* within ``retransmit_s`` of its acceptance it is the ground station's own retransmission
  (the DBC sends each command three times) or the radio's: dropped, counted, logged at debug;
* later, within ``replay_window_s``, and out of order (its number not after the last accepted
  one, RFC 1982 serial arithmetic over 16 bits), it is a replay: refused and logged once with
  the reason, except ``agent-off``, which is honoured (it only hands control back to the
  autopilot, which is where a refused real one would leave the aircraft anyway);
* in order it is the next command of a ground station that restarted its numbering and
  happens to repeat its last session: accepted;
* after ``replay_window_s`` it is forgotten: heard again, it is a new command.

A command whose number is not after the last accepted one and that is not an identical repeat
is a ground station that restarted its numbering: accepted, and logged. Without a message
authentication code the bytes of a replay and of a restarted station's identical first
command are the same: such a first command is refused with the reason (sent again, with the
next number, it is heard); a real defence against replays needs authenticated frames.

Pure bookkeeping with the time passed in; :class:`supervisor.rules.RuleEngine` uses it.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:  # the rule engine imports this module: no import cycle at run time
    from supervisor.rules.facts import OperatorCommand

log = logging.getLogger("supervisor.operator")

SEQ_MODULO = 1 << 16
#: Commands honoured even when they may be replays: they only make the aircraft safer.
ALWAYS_HONOURED = frozenset({"agent-off"})

Verdict = Literal["accept", "retransmission", "replay"]


def seq_after(a: int, b: int) -> bool:
    """Whether 16-bit sequence number ``a`` comes after ``b`` (RFC 1982)."""
    d = (a - b) % SEQ_MODULO
    return 0 < d < SEQ_MODULO // 2


class CommandFilter:
    """Decides, command by command, whether the rules get to see it (see the module)."""

    def __init__(self, *, retransmit_s: float = 2.0, replay_window_s: float = 60.0) -> None:
        if not 0.0 < retransmit_s <= replay_window_s:
            raise ValueError(f"need 0 < retransmit_s <= replay_window_s, not {retransmit_s}, "
                             f"{replay_window_s}")
        self.retransmit_s = retransmit_s
        self.replay_window_s = replay_window_s
        # (seq, command, argument) -> when it was accepted, for the last replay_window_s
        self._accepted: dict[tuple[int, str, int | float | None], float] = {}
        self._last_seq: int | None = None
        self._refused_logged: set[tuple[tuple[int, str, int | float | None], float]] = set()
        self.counts = {"accepted": 0, "retransmissions": 0, "replays": 0, "restarts": 0}

    def check(self, cmd: OperatorCommand, now: float) -> Verdict:
        """The verdict on ``cmd`` received at ``now``; an accepted one is remembered."""
        self._forget(now)
        seq = cmd.seq % SEQ_MODULO
        key = (seq, cmd.command, cmd.argument)
        prev = self._accepted.get(key)
        in_order = self._last_seq is None or seq_after(seq, self._last_seq)
        if prev is not None and (not in_order or now - prev <= self.retransmit_s):
            age = now - prev
            if age <= self.retransmit_s:
                self.counts["retransmissions"] += 1
                log.debug("operator command %s (seq %d) again after %.1f s: a retransmission",
                          cmd.command, seq, age)
                return "retransmission"
            if cmd.command not in ALWAYS_HONOURED:
                self.counts["replays"] += 1
                if (key, prev) not in self._refused_logged:
                    self._refused_logged.add((key, prev))
                    log.warning("operator command %s (seq %d) refused as a replay: the same "
                                "command was accepted %.0f s ago and the last accepted is seq "
                                "%d (a restarted ground station: send it again)", cmd.command,
                                seq, age, self._last_seq)
                return "replay"
            # honoured, but it does not move the numbering: a replayed agent-on behind it
            # stays out of order
            log.warning("operator command %s (seq %d) honoured %.0f s after the same one "
                        "although it may be a replay: it only releases control", cmd.command,
                        seq, age)
            self.counts["accepted"] += 1
            return "accept"
        elif not in_order:
            self.counts["restarts"] += 1
            log.warning("operator command %s (seq %d) after seq %d: the ground station "
                        "restarted its numbering; accepted", cmd.command, seq, self._last_seq)
        self._accepted[key] = now
        self._last_seq = seq
        self.counts["accepted"] += 1
        return "accept"

    def _forget(self, now: float) -> None:
        old = [k for k, t in self._accepted.items() if now - t > self.replay_window_s]
        for k in old:
            del self._accepted[k]
        if old:
            self._refused_logged = {k for k in self._refused_logged if k[0] in self._accepted}
