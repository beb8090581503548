"""``supervisor replay``: the supervisor run lock-step over a recorded CAN log.

* :mod:`supervisor.replay.plan` splits a log into the aircraft's ticks and what it recorded
  at each (its own ``SUP_Command`` and ``SUP_Status`` frames);
* :mod:`supervisor.replay.runner` runs a ``Supervisor`` over those ticks on the log's own
  clock (``supervisor.io.replay.ReplayBus``: no bus, no wall clock);
* :mod:`supervisor.replay.diff` finds the intervals where the replayed decision is not the
  recorded one;
* :mod:`supervisor.replay.output` writes the timeline, the diff and the rule coverage.
"""
