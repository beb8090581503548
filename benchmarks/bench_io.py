"""IO throughput: frames/s through receive + decode + check + store (the IO manager) against
plain python-can receive on the same kind of bus, in the same run.

A realistic mix of the contract's frames (telemetry, peers, protected status frames) is
queued on a python-can virtual bus, then drained (a) with bare ``bus.recv`` and (b) through
``IOManager.poll`` (recv, decode with the contract's compiled decoders, length, range,
finiteness and E2E checks, latest-store), by two receivers on the same channel. The two
drains alternate in chunks (``--chunk`` frames each) and each is timed on its own, so both
see the same machine load even when other work shares the CPU; each run's ratio compares
the two within that run. Prints each run, the best rates, and the spread of the per-run
ratios. Targets: >= 60,000 frames/s and >= 40 % of plain receive, judged on the median run.

Run: ``.venv/bin/python benchmarks/bench_io.py [--frames 200000] [--repeat 3] [--chunk 5000]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import can

from supervisor.faults import fault_signals, fault_values
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager

NO_FAULTS = fault_values(fault_signals(Contract.load().by_name["SUP_Status"]), set())



def frames(n: int) -> list[can.Message]:
    """``n`` frames of the mix, encoded by the contract (protected ones with counter and CRC)."""
    tx = Contract.load()
    out = []
    mix = ["AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status", "RADIO_PeerPosition01",
           "RADIO_PeerMotion01", "RADIO_PeerPosition02", "RADIO_PeerMotion02", "SUP_Status"]
    vals: dict[str, dict[str, float]] = {
        "AP_Position": {"Latitude": 45.1, "Longitude": 27.9},
        "AP_Kinematics": {"Altitude": 300, "GroundSpeed": 20, "Course": 45, "VerticalSpeed": 0},
        "AP_Attitude": {"Roll": 1, "Pitch": 2, "TrueHeading": 44, "Airspeed": 20},
        "AP_Status": {"GpsTimeOfWeek": 1000, "AutopilotMode": 4, "GpsFix": 3, "Armed": 1,
                      "BatteryPercent": 90, "BatteryVoltage": 16},
        "SUP_Status": {"SupState": 2, "ActiveModule": 1, "FormationMode": 2, **NO_FAULTS,
                       "LeaderId": 0, "AircraftId": 1, "Role": 2},
    }
    for k in range(n):
        name = mix[k % len(mix)]
        v = vals.get(name) or ({"Latitude": 45.1, "Longitude": 27.9} if "Position" in name
                               else {"Altitude": 300, "Course": 45, "GroundSpeed": 20,
                                     "TimeOfValidity": k % 65536})
        fid, data = tx.encode(name, v)
        out.append(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
    return out


def run_once(msgs: list[can.Message], channel: str, chunk: int) -> tuple[float, float]:
    """Frames/s of plain receive and of the IO manager on the same queued frames."""
    sender = can.Bus(interface="virtual", channel=channel)
    plain = can.Bus(interface="virtual", channel=channel)
    io = IOManager(Contract.load(), BusConfig("virtual", channel), threaded=False)
    io.start()
    try:
        for m in msgs:
            sender.send(m)
        t_plain = t_io = 0.0
        n = got = 0
        recv = plain.recv
        while n < len(msgs) or got < len(msgs):
            t0 = time.perf_counter()
            k = 0
            while k < chunk and recv(0.0) is not None:
                k += 1
            t_plain += time.perf_counter() - t0
            n += k
            t0 = time.perf_counter()
            polled = io.poll(max_frames=chunk)
            t_io += time.perf_counter() - t0
            got += polled
            if k == 0 and polled == 0:
                break  # both drained (or frames went missing: the assert below says so)
        assert n == len(msgs) and got == len(msgs), (n, got)
        assert io.counters["rx_bad_total"] == 0, io.counters
        assert io.counters["rx_frames"] == len(msgs), io.counters
        return len(msgs) / t_plain, len(msgs) / t_io
    finally:
        io.shutdown()
        plain.shutdown()
        sender.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=5_000,
                    help="frames per alternating drain (default 5000)")
    args = ap.parse_args()
    msgs = frames(args.frames)
    runs = []
    print(f"frames per run             {args.frames}")
    for r in range(args.repeat):
        p, i = run_once(msgs, f"bench-io-{r}", args.chunk)
        runs.append((p, i))
        print(f"run {r + 1}: plain {p:10,.0f}  IO manager {i:10,.0f} frames/s  ratio {i / p:.2f}")
    ratios = sorted(i / p for p, i in runs)
    io_rates = sorted(i for _, i in runs)
    median_ratio = statistics.median(ratios)
    median_io = statistics.median(io_rates)
    print(f"plain python-can receive   {max(p for p, _ in runs):10,.0f} frames/s (best)")
    print(f"IO manager (recv+decode+check+store) {max(io_rates):10,.0f} frames/s (best), "
          f"{median_io:,.0f} (median)")
    print(f"ratio IO manager / plain   {median_ratio:10.2f} (median of runs; "
          f"range {ratios[0]:.2f}-{ratios[-1]:.2f})")
    print(f"target >= 60,000 frames/s: {'met' if median_io >= 60_000 else 'NOT met'}; "
          f">= 40 % of plain: {'met' if median_ratio >= 0.4 else 'NOT met'}")


if __name__ == "__main__":
    main()
