"""The ground link: every aircraft a MAVLink 2 system that QGroundControl, MAVProxy or any
pymavlink script sees and commands (``[gcs]`` in ``supervisor.toml``, off by default).

``settings`` (the validated section, no pymavlink), ``keys`` (the signing key file),
``link`` (the connection, non-blocking, with back-off), ``telemetry`` (pure functions from a
tick's snapshot to messages), ``commands`` (COMMAND_LONG to operator commands),
``mission_items`` and ``mission_protocol`` (the leader's route over the mission protocol) and
``station`` (the three together, serviced once per tick with the tick's ``now``).
"""
