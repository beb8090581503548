"""What the ground link costs: radio bandwidth per aircraft, and CPU per tick.

Prints the bytes per second one aircraft sends at the default ``[gcs] rates`` (each message
packed as it goes out: MAVLink 2, signed, 13 bytes of signature), the bit rate on a serial
radio (8N1: 10 bits a byte) and how many aircraft one 57.6 kbit/s radio channel carries at
most (before the radio's own framing, ECC and duty cycle, which on a SiK radio with ECC on
can halve it). Then the wall time of ``GroundStation.receive`` + ``publish`` per tick with a
UDP link to a port where nobody listens, against a 100 ms tick.

Usage: ``python benchmarks/bench_gcs.py [--ticks 20000]``
"""

from __future__ import annotations

import argparse
import math
import socket
import statistics
import time

from pymavlink.dialects.v20 import common as mav

from supervisor.gcs import telemetry as tm
from supervisor.gcs.settings import DEFAULT_RATES, GcsSettings
from supervisor.gcs.station import BUILDERS, GroundStation
from supervisor.model import SupState

RADIO_BPS = 57_600


def snapshot(now: float) -> tm.Snapshot:
    own = tm.Own(48.1, 11.5, 600.0, 100.0, 20.0, math.radians(90.0), 1.5, 21.0, 0.1, 0.05,
                 math.radians(95.0), 77.0, 15.9)
    return tm.Snapshot(now=now, state=SupState.ACTIVE, mode="maintain", mode_code=2,
                       module="formation", reason="", own=own)


def bandwidth() -> None:
    packer = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    packer.signing.secret_key = bytes(32)
    packer.signing.sign_outgoing = True
    total = 0.0
    print(f"{'message':<22}{'bytes':>6}{'Hz':>6}{'B/s':>8}")
    for name, rate in DEFAULT_RATES.items():
        msg = BUILDERS[name](snapshot(1.0))
        size = len(msg.pack(packer))
        total += size * rate
        print(f"{name:<22}{size:>6}{rate:>6g}{size * rate:>8.1f}")
    bits = total * 10
    print(f"one aircraft: {total:.0f} B/s, {bits / 1000:.2f} kbit/s on a serial radio (8N1); "
          f"a {RADIO_BPS / 1000:g} kbit/s channel carries at most {int(RADIO_BPS // bits)} "
          "aircraft (before the radio's own overhead)")


def cpu(ticks: int) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    station = GroundStation(GcsSettings(enabled=True, url=f"udpout:127.0.0.1:{port}"),
                            key=bytes(32))
    times = []
    try:
        for i in range(ticks):
            now = i * 0.1
            t0 = time.perf_counter()
            station.receive(now)
            station.publish(snapshot(now))
            times.append(time.perf_counter() - t0)
    finally:
        station.close()
    times.sort()
    p50 = statistics.median(times) * 1e6
    p99 = times[int(0.99 * len(times))] * 1e6
    print(f"receive+publish per tick over {ticks} ticks (dead UDP endpoint): median "
          f"{p50:.0f} us, p99 {p99:.0f} us, max {times[-1] * 1e6:.0f} us "
          f"({100 * p99 / 100_000:.2f} % of a 100 ms tick at p99)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20_000)
    args = parser.parse_args()
    bandwidth()
    cpu(args.ticks)


if __name__ == "__main__":
    main()
