"""Speed of `rlg sim` on the paper's scenario: real-time factor on one core, and convergence.

Run: .venv/bin/python bench/bench_sim.py [--repeat N]
Prints the simulated seconds per wall second of the landing loop (warm kernels, median of
N runs, pinned to one CPU core), the same for the whole `rlg sim --json` process, with and
without recording the time series, and how much the results move when the physics step is
halved (the convergence the model promises: under 2 %).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config  # noqa: E402
from rlg_sim import load_params  # noqa: E402
from rlg_sim.loop.landing import run_landing  # noqa: E402

TARGET_RTF = 20.0


def pin_to_one_core() -> int:
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def loop_rtf(params, record: bool, repeat: int, imu: bool = False) -> tuple[float, float]:
    walls = []
    for _ in range(repeat):
        sensor = ImuRollSensor(**imu_options_from_config(None)) if imu else None
        walls.append(run_landing(params, record=record, roll_sensor=sensor).wall_s)
    wall = statistics.median(walls)
    return params.scenario.duration / wall, wall


def process_rtf(repeat: int, core: int) -> tuple[float, float]:
    cmd = ["taskset", "-c", str(core), sys.executable, "-m", "rlg_nodes.cli", "sim", "--json"]
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=REPO)
        walls.append(time.perf_counter() - t0)
        json.loads(out.stdout)
    wall = statistics.median(walls)
    return load_params().scenario.duration / wall, wall


def convergence(params) -> list[tuple[str, float, float, float]]:
    keys = ["touchdown_s", "level_settle_s", "max_abs_roll_deg", "peak_joint_torque_nm"]
    base = params.physics_substeps
    steps = (base, 2 * base, 4 * base)
    runs = {n: run_landing(params.with_overrides({"physics_substeps": n}), record=False)
            .summary() for n in steps}
    rows = []
    for key in keys:
        a, b, c = (runs[n][key] for n in steps)
        rows.append((key, a, abs(b - a) / abs(b), abs(c - b) / abs(c)))
    for group in ("leg_height_change_m", "slip_m"):
        for leg in ("left", "right"):
            a, b, c = (runs[n][group][leg] for n in steps)
            rows.append((f"{group}.{leg}", a, abs(b - a) / abs(b), abs(c - b) / abs(c)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    core = pin_to_one_core()
    params = load_params()
    t0 = time.perf_counter()
    run_landing(params, duration_s=0.01)  # compile or load the cached kernels
    warm = time.perf_counter() - t0
    print(f"kernels ready in {warm:.2f} s (compiled once, then cached on disk)")
    print(f"scenario: {params.scenario.duration:g} s landing, control {params.control_rate_hz:g}"
          f" Hz, physics step {1000 * params.physics_dt:g} ms, one core (cpu {core})")
    rtf, wall = loop_rtf(params, record=False, repeat=args.repeat)
    print(f"landing loop, true roll     : {wall:.3f} s wall -> {rtf:5.1f}x real time "
          f"(target >= {TARGET_RTF:g}x: {'met' if rtf >= TARGET_RTF else 'NOT met'})")
    rtf, wall = loop_rtf(params, record=True, repeat=args.repeat)
    print(f"  ... recording the series  : {wall:.3f} s wall -> {rtf:5.1f}x real time")
    rtf, wall = loop_rtf(params, record=False, repeat=args.repeat, imu=True)
    print(f"landing loop, IMU in loop   : {wall:.3f} s wall -> {rtf:5.1f}x real time "
          "(emulated MPU-6050 + driver + Kalman filter at 200 Hz; the `rlg sim` default)")
    rtf, wall = process_rtf(max(1, args.repeat // 2), core)
    print(f"whole `rlg sim --json` run  : {wall:.3f} s wall -> {rtf:5.1f}x real time "
          "(IMU in loop; includes Python start-up, imports and the gyro calibration)")
    h = 1000 * params.physics_dt
    print("convergence, true roll (relative change when the physics step is halved):")
    print(f"  {'result':28s} {f'{h:g} ms value':>14s} {f'{h:g}->{h / 2:g} ms':>12s} "
          f"{f'{h / 2:g}->{h / 4:g} ms':>14s}")
    for key, value, d1, d2 in convergence(params):
        print(f"  {key:28s} {value:14.6g} {100 * d1:11.2f}% {100 * d2:13.2f}%")


if __name__ == "__main__":
    main()
