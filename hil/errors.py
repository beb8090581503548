"""Errors raised by the hardware-in-the-loop bench.

They join the supervisor's exception tree (:class:`supervisor.errors.SupervisorError`) and also
inherit the matching built-in, so ``except RuntimeError`` or ``except ValueError`` still works
for callers who do not know the project's classes.
"""

from __future__ import annotations

from supervisor.errors import ConfigError, ScenarioError, SupervisorError


class SimulationError(SupervisorError, RuntimeError):
    """The flight dynamics model failed: it did not load, diverged, or is already shut down."""


class PropertyError(SimulationError, LookupError):
    """A JSBSim property the bench reads or writes does not exist in the loaded model.

    JSBSim silently creates a new property when a misspelt name is written, so the bench checks
    every name it uses right after loading the model and raises this instead.
    """


class SimulationInputError(SupervisorError, ValueError):
    """An argument given to the simulator is invalid (not finite, out of range)."""


class CampaignError(ConfigError):
    """A campaign spec is invalid (unknown factor, impossible distribution), or its output
    directory holds a different campaign; the message names the file and the key."""


class ExecutorError(SupervisorError, RuntimeError):
    """A campaign executor cannot start: Ray is not installed or its cluster unreachable."""


class UnsafeScenario(ScenarioError):
    """The bench refuses to fly a scenario whose formation cannot be flown safely in its
    link, wind and GPS conditions (:func:`hil.preflight.check_flyable`): a refusal the
    supervisor's own ``formation check`` would give, not a broken file."""
