"""Formation flight module: two algorithms behind one interface, chosen in configuration.

``thesis`` is the 2013 thesis's algorithm (baseline); ``predictive`` (the default) dead-reckons
the leader and flies to its moving slot. Build one with :func:`make_controller`::

    ctrl = make_controller("predictive", AircraftLimits(), lookahead_s=3.0)
    out = ctrl.update(own, leader, slot, now)
"""

from __future__ import annotations

from typing import Any

from supervisor.errors import ConfigError
from supervisor.formation.base import FormationController, FormationOutput, build_params
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.predictive import PredictiveController, PredictiveParams
from supervisor.formation.thesis import ThesisController, ThesisParams
from supervisor.model import AircraftLimits

DEFAULT_ALGORITHM = "predictive"

_BACKENDS: dict[str, tuple[type[FormationController], type[Any]]] = {
    "thesis": (ThesisController, ThesisParams),
    "predictive": (PredictiveController, PredictiveParams),
}


def available_controllers() -> list[str]:
    """Names accepted by :func:`make_controller`."""
    return sorted(_BACKENDS)


def make_controller(name: str = DEFAULT_ALGORITHM, limits: AircraftLimits | None = None,
                    **params: Any) -> FormationController:
    """Build the formation controller called ``name`` with its parameters.

    Raises :class:`ConfigError` for an unknown name, unknown parameter, a value of the
    wrong type or out of range, or impossible aircraft limits.
    """
    try:
        cls, params_cls = _BACKENDS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            f"unknown formation algorithm {name!r}; known: {', '.join(available_controllers())}",
            "formation.algorithm") from None
    p = build_params(params_cls, params, f"formation.{name}")
    return cls(limits or AircraftLimits(), p)  # type: ignore[call-arg]


__all__ = [
    "DEFAULT_ALGORITHM",
    "FormationController",
    "FormationOutput",
    "PredictiveController",
    "PredictiveParams",
    "SlotGeometry",
    "ThesisController",
    "ThesisParams",
    "available_controllers",
    "make_controller",
]
