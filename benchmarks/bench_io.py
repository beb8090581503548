"""IO throughput: frames/s through receive + decode + check + store (the IO manager) against
plain python-can receive on the same kind of bus, in the same run.

A realistic mix of the contract's frames (telemetry, peers, protected status frames) is
queued on a python-can virtual bus, then drained (a) with bare ``bus.recv`` and (b) through
``IOManager.poll`` (recv, cantools decode, range and E2E checks, latest-store). Prints both
rates and their ratio. Targets: >= 60,000 frames/s and >= 40 % of plain receive.

Run: ``.venv/bin/python benchmarks/bench_io.py [--frames 200000] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time

import can

from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager


def frames(n: int) -> list[can.Message]:
    tx = Contract.load()
    out = []
    mix = ["AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status", "RADIO_PeerPosition01",
           "RADIO_PeerMotion01", "RADIO_PeerPosition02", "RADIO_PeerMotion02", "SUP_Status"]
    vals = {
        "AP_Position": {"Latitude": 45.1, "Longitude": 27.9},
        "AP_Kinematics": {"Altitude": 300, "GroundSpeed": 20, "Course": 45, "VerticalSpeed": 0},
        "AP_Attitude": {"Roll": 1, "Pitch": 2, "TrueHeading": 44, "Airspeed": 20},
        "AP_Status": {"GpsTimeOfWeek": 1000, "AutopilotMode": 4, "GpsFix": 3, "Armed": 1,
                      "BatteryPercent": 90, "BatteryVoltage": 16},
        "SUP_Status": {"SupState": 2, "ActiveModule": 1, "FormationMode": 2, "FaultBits": 0,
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


def run_once(msgs: list[can.Message], channel: str) -> tuple[float, float]:
    sender = can.Bus(interface="virtual", channel=channel)
    plain = can.Bus(interface="virtual", channel=channel)
    io = IOManager(Contract.load(), BusConfig("virtual", channel), threaded=False)
    io.start()
    try:
        for m in msgs:
            sender.send(m)
        t0 = time.perf_counter()
        n = 0
        while plain.recv(0.0) is not None:
            n += 1
        t_plain = time.perf_counter() - t0
        t0 = time.perf_counter()
        got = io.poll(max_frames=len(msgs) + 1)
        t_io = time.perf_counter() - t0
        assert n == len(msgs) and got == len(msgs), (n, got)
        assert io.counters["rx_bad_total"] == 0, io.counters
        return len(msgs) / t_plain, len(msgs) / t_io
    finally:
        io.shutdown()
        plain.shutdown()
        sender.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    msgs = frames(args.frames)
    best_plain = best_io = 0.0
    for r in range(args.repeat):
        p, i = run_once(msgs, f"bench-io-{r}")
        best_plain, best_io = max(best_plain, p), max(best_io, i)
    print(f"frames per run             {args.frames}")
    print(f"plain python-can receive   {best_plain:10,.0f} frames/s")
    print(f"IO manager (recv+decode+check+store) {best_io:10,.0f} frames/s")
    print(f"ratio IO manager / plain   {best_io / best_plain:10.2f}")
    print(f"target >= 60,000 frames/s: {'met' if best_io >= 60_000 else 'NOT met'}; "
          f">= 40 % of plain: {'met' if best_io >= 0.4 * best_plain else 'NOT met'}")


if __name__ == "__main__":
    main()
