"""One exception tree for the supervisor.

Every class also inherits the matching built-in (``ValueError``, ``TimeoutError``,
``OSError``) so that callers who only know the standard library can still catch them, in the
manner of python-can's ``can.exceptions``. Messages say what is wrong and where (file, line,
field or frame) so a user can act on them; causes are chained with ``raise ... from``.
"""

from __future__ import annotations


class SupervisorError(Exception):
    """Base class of every error the supervisor raises on purpose."""


class ConfigError(SupervisorError, ValueError):
    """A configuration file or value is invalid.

    ``source`` names the file (and line or field where known) so the one-line message that
    reaches the user points at the problem.
    """

    def __init__(self, message: str, source: str | None = None) -> None:
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


class FormationError(ConfigError):
    """A formation specification is invalid (broken JSON, unknown drone, cycle, ...)."""


class MissionError(ConfigError):
    """A mission or route file is invalid."""


class ScenarioError(ConfigError):
    """A bench scenario file is invalid."""


class RuleError(SupervisorError, ValueError):
    """A rule file does not load, or a rule fails at run time."""


class ContractError(SupervisorError, ValueError):
    """The CAN contract (DBC) is missing a frame or signal the supervisor needs."""


class FrameError(SupervisorError, ValueError):
    """A received CAN frame is rejected.

    ``kind`` is the counter it is booked under (``unknown_id``, ``bad_length``, ``crc``,
    ``counter``, ``out_of_range``, ``not_finite``, ``decode``, ``error_frame``).
    """

    def __init__(self, kind: str, arbitration_id: int, message: str) -> None:
        self.kind = kind
        self.arbitration_id = arbitration_id
        super().__init__(f"frame 0x{arbitration_id:03X}: {kind}: {message}")


class BusError(SupervisorError, OSError):
    """The CAN interface cannot be opened, or sending on it failed."""


class StaleDataError(SupervisorError, TimeoutError):
    """Data needed for a decision is older than its allowed age."""


class LogError(SupervisorError, ValueError):
    """A recorded CAN log cannot be replayed (unreadable, corrupt, cut off, or without the
    frames a replay needs); the message names the file and the line or frame."""


class GroundLinkError(SupervisorError, OSError):
    """The MAVLink ground link cannot be opened, used or closed."""


def os_error_text(exc: OSError) -> str:
    """``exc`` as a user reads it: a permission error met by a user other than root says
    what keeps them out and what to do, e.g. ``Permission denied: needs root or membership
    of group 'uav-supervisor' (/etc/uav-supervisor is root:uav-supervisor, mode 0750);
    run: sudo /opt/uav-supervisor/venv/bin/supervisor check --config ...``."""
    from supervisor.privilege import denied_cause, needs_root, running_as_root

    text = exc.strerror or str(exc)
    denied = denied_cause(exc)
    if denied is not None and not running_as_root():
        return f"{text}: {needs_root(denied.filename)}"
    return text
