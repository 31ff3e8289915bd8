"""What a missing servo costs DynamixelBus in wall time, against the emulator in its own process.

Prints:
1. the SDK reply timeout a read of a missing servo waits, at the factory LATENCY_TIMER (16)
   and at 4: measured wall time of one read_register (1 + retries attempts) next to the
   SDK's 2 L + 2 ms per attempt (target: within 1.5x of it; the test suite checks only the
   timeout the SDK sets, test_dynamixel_bus.py::test_latency_timer_sets_the_sdk_timeout);
2. read_feedback cycles per second with the four servos present, and with a fifth id that
   does not answer once it is only probed every probe_interval_s (target: at most one
   timeout per probe interval, not one per cycle).

The emulator runs as `rlg emulate-servos --timing` (1 Mbps wire timing), as hardware would.

    .venv/bin/python bench/bench_dynamixel_bus.py [--reads 20] [--seconds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from bench_servo_bridge import start_emulator, stop  # noqa: E402

IDS = (1, 2, 3, 4)  # what `rlg emulate-servos` emulates by default
MISSING = 5
PROBE_INTERVAL_S = 0.25


def bench_timeout(port: str, latency_timer_ms: int, reads: int) -> tuple[float, float]:
    """(measured ms, model ms) of one read of a missing servo with one retry."""
    import dynamixel_sdk.port_handler as sdk_port

    from rlg_nodes.drivers.dynamixel_bus import BusConfig, DynamixelBus

    saved = sdk_port.LATENCY_TIMER
    try:
        bus = DynamixelBus(BusConfig(port=port, servo_ids=(9,), retries=1,
                                     latency_timer_ms=latency_timer_ms))
        bus.open()
        start = time.perf_counter()
        for _ in range(reads):
            bus.read_register(9, "present_position")
        elapsed = time.perf_counter() - start
        bus.close()
        timeouts = bus.comm[9].results["timeout"]
    finally:
        sdk_port.LATENCY_TIMER = saved
    if timeouts != 2 * reads:
        print(f"  note: {timeouts} timeouts in {reads} reads (expected {2 * reads})")
    # each attempt waits for a READ of 2 bytes: 8 status bytes at 0.01 ms, + 2 L + 2 ms
    model = 2 * (8 * 0.01 + 2 * latency_timer_ms + 2.0)
    return 1e3 * elapsed / reads, model


def bench_cycles(port: str, ids: tuple[int, ...], seconds: float) -> tuple[float, int]:
    """(read_feedback cycles/s, timeouts) over `seconds` of back-to-back cycles."""
    from rlg_nodes.drivers.dynamixel_bus import BusConfig, DynamixelBus

    bus = DynamixelBus(BusConfig(port=port, servo_ids=ids, probe_interval_s=PROBE_INTERVAL_S))
    bus.open()
    for _ in range(bus.config.offline_after):  # a missing servo is offline after these
        bus.read_feedback()
    before = sum(c.results["timeout"] for c in bus.comm.values())
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        bus.read_feedback()
        n += 1
    elapsed = time.perf_counter() - start
    bus.close()
    return n / elapsed, sum(c.results["timeout"] for c in bus.comm.values()) - before


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reads", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        link = f"{tmp}/ttyDXL"
        emu = start_emulator(link, dict(os.environ))  # ids 1 2 3 4
        try:
            timeouts = [(latency, *bench_timeout(link, latency, args.reads))
                        for latency in (16, 4)]
            rate_all, _ = bench_cycles(link, IDS, args.seconds)
            rate_missing, missed = bench_cycles(link, (*IDS, MISSING), args.seconds)
        finally:
            stop(emu)
    print("read of a missing servo (1 retry), emulator in its own process at 1 Mbps:")
    for latency, ms, model in timeouts:
        verdict = "met" if ms / model <= 1.5 else "NOT met"
        print(f"  LATENCY_TIMER {latency:2d}: {ms:6.1f} ms, SDK model {model:5.1f} ms "
              f"(ratio {ms / model:.2f}; target <= 1.5: {verdict})")
    probes = args.seconds / PROBE_INTERVAL_S
    print(f"read_feedback, servos {' '.join(map(str, IDS))}:")
    print(f"  all present          {rate_all:8.1f} cycles/s")
    print(f"  id {MISSING} missing too     {rate_missing:8.1f} cycles/s, {missed} timeouts in "
          f"{args.seconds:g} s (target: at most one a probe interval, {probes:.0f}: "
          f"{'met' if missed <= probes + 1 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
