"""Fuzzed frames through the IO manager and the state manager (issue 11): no exception, every
valid frame delivered, no implausible peer state trusted. ``benchmarks/bench_fuzz.py`` runs the
same with 10^6 frames."""

from __future__ import annotations

import logging

import pytest
from fuzz_frames import run


@pytest.mark.parametrize("seed", [1, 2])
def test_fuzzed_frames_never_steer(seed: int, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.CRITICAL)
    r = run(steps=200, mutated_per_step=12, seed=seed, channel=f"fuzz-{seed}")
    assert r.mutated >= 2000 and r.mutated_accepted_by_io > 500  # garbage did get through IO
    assert r.implausible_trusted == [], r.implausible_trusted[:5]
    assert r.valid_lost_other == 0
    assert r.valid_delivered + r.valid_lost_after_crc_collision == r.valid
    assert r.valid_lost_after_crc_collision <= r.valid // 100
    # the real peers are still heard: 78-84 % of their 600 states over seeds 1-6 (garbage
    # that passes the IO checks costs some, by design); a starved track would be far fewer
    assert r.peer_states_trusted > 0.7 * 200 * 3
    assert r.rejected.get("peer_position_jump", 0) > 0
