"""The supervisor's fault flags, named by the DBC.

``SUP_Status`` carries one 1-bit signal per fault, ``Fault<Name>`` (``FaultTelemetryStale``),
each with a value table (``OK``/``FAULT``), so ``cantools decode`` shows every fault by
name. The DBC is the one list of faults: the supervisor derives each fault's name from its
signal (``telemetry_stale``) and sends the flags by signal, so a fault added to the DBC
(``can_dbc/tools/generate.py``) needs no second table here.
"""

from __future__ import annotations

import re

from cantools.database.can import Message

from supervisor.errors import ContractError

PREFIX = "Fault"
_CAMEL = re.compile(r"(?<!^)(?=[A-Z])")


def fault_name(signal: str) -> str:
    """``FaultNoGpsTime`` -> ``no_gps_time``."""
    return _CAMEL.sub("_", signal.removeprefix(PREFIX)).lower()


def fault_signals(status: Message) -> dict[str, str]:
    """Fault name -> its 1-bit signal in ``status`` (the DBC's ``SUP_Status``), in bit order.

    Raises ``ContractError`` if the message has no fault signals or one is wider than a bit.
    """
    out: dict[str, str] = {}
    for sig in sorted(status.signals, key=lambda s: s.start):
        if not sig.name.startswith(PREFIX):
            continue
        if sig.length != 1:
            raise ContractError(f"{status.name}.{sig.name}: a fault signal must be 1 bit, "
                                f"not {sig.length}")
        out[fault_name(sig.name)] = sig.name
    if not out:
        raise ContractError(f"{status.name} has no {PREFIX}* signals")
    return out


def fault_values(signals: dict[str, str], active: set[str]) -> dict[str, float]:
    """The fault signals' values for the faults in ``active`` (1) and the others (0)."""
    return {sig: 1 if name in active else 0 for name, sig in signals.items()}
