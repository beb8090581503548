"""A sender that restarts is heard at once (issue 11, item 6).

The alive counter of a restarted sender begins again at 0. A receiver that has not heard it
for longer than its timeout (``supervisor.io.contract.e2e_timeout_s``) takes the first frame
as a new stream, as AUTOSAR E2E does; within the timeout a jump is still a wrong sequence.
On the bench a supervisor back from ``kill_supervisor`` restarts its counters, and its
autopilot takes its first command.
"""

from __future__ import annotations

import pytest

from hil.bench import Bench
from hil.scenario import Fault, load_scenario
from supervisor.errors import FrameError
from supervisor.faults import fault_signals, fault_values
from supervisor.io import e2e
from supervisor.io.contract import Contract, e2e_timeout_s

NO_FAULTS = fault_values(fault_signals(Contract.load().by_name["SUP_Status"]), set())

STATUS: dict[str, float] = {"SupState": 2, "ActiveModule": 1, "FormationMode": 2, **NO_FAULTS,
          "LeaderId": 0, "AircraftId": 1, "Role": 2}


def frames(n: int) -> list[bytes]:
    """The first ``n`` SUP_Status frames of a freshly started sender."""
    tx = Contract.load()
    return [tx.encode("SUP_Status", STATUS)[1] for _ in range(n)]


def test_the_receiver_resynchronises_after_its_timeout() -> None:
    rx = e2e.E2EReceiver(0x90, timeout_s=1.0)
    first = frames(6)
    assert [rx.check(f, 0.1 * k) for k, f in enumerate(first)][-1] is e2e.Check.OK
    restarted = frames(2)
    # within the timeout a restart looks like a stray frame: rejected, as before
    assert rx.check(restarted[0], 0.9) is e2e.Check.WRONG_SEQUENCE
    rx2 = e2e.E2EReceiver(0x90, timeout_s=1.0)
    for k, f in enumerate(first):
        rx2.check(f, 0.1 * k)
    assert rx2.check(restarted[0], 2.0) is e2e.Check.INITIAL  # silent 1.5 s: a new stream
    assert rx2.check(restarted[1], 2.1) is e2e.Check.OK
    # without a time, no timeout (the old behaviour)
    rx3 = e2e.E2EReceiver(0x90, timeout_s=1.0)
    for f in first:
        rx3.check(f)
    assert rx3.check(restarted[0]) is e2e.Check.WRONG_SEQUENCE


def test_the_timeouts_follow_the_dbc_cycle_times() -> None:
    c = Contract.load()
    assert e2e_timeout_s(c.by_name["SUP_Command"]) == pytest.approx(0.5)  # 5 x 100 ms
    assert e2e_timeout_s(c.by_name["SUP_Status"]) == pytest.approx(2.5)
    assert e2e_timeout_s(c.by_name["GND_OperatorCommand"]) == pytest.approx(0.5)  # event


def test_a_restarted_sender_is_decoded_from_its_first_frame() -> None:
    rx = Contract.load()
    fid = rx.frame_id("SUP_Status")
    for k, f in enumerate(frames(5)):
        rx.decode(fid, f, now=10.0 + 0.5 * k)
    with pytest.raises(FrameError, match="alive counter"):
        rx.decode(fid, frames(1)[0], now=12.5)  # 0.5 s later: inside the 2.5 s timeout
    rx = Contract.load()
    for k, f in enumerate(frames(5)):
        rx.decode(fid, f, now=10.0 + 0.5 * k)
    rx.decode(fid, frames(1)[0], now=16.0)  # silent 4 s: accepted


def test_the_bench_autopilot_takes_a_revived_supervisors_first_command() -> None:
    """Killed after 63 commands (alive counter at 62 % 15 = 2), revived at counter 0: a jump
    of 13, a wrong sequence to a receiver without a timeout."""
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=16.0, join_s=2.0,
                                   faults=(Fault("kill_supervisor", 6.3, 9.0, 2),))
    with Bench(sc) as bench:
        bench.run()
        ap = bench.autopilots[2]
        assert ap.io.counters["rx_bad_counter"] == 0, ap.io.counters
        assert ap.in_control  # the revived supervisor flies it again
