"""On-board mission supervisor for fixed-wing UAV formation flight.

The supervisor sits between an aircraft's own autopilot and the other aircraft of the
formation. Everything it knows arrives as CAN frames (telemetry, peer state relayed by the
radio, operator commands) and everything it does leaves as CAN frames (targets for the
autopilot, its heartbeat, its own state for the radio).
"""

__version__ = "0.1.0"
