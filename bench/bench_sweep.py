"""Speed and memory of the batched landing: landing-steps per second and the 1000-landing sweep.

Run: .venv/bin/python bench/bench_sweep.py [--sizes 1,100,1000,10000]
For each batch size B, a fresh process runs B five-second landings of the paper's scenario
in one batch (one core, true roll, no recording) and reports the wall time, the
landing-steps per second (B x physics steps / wall) and its memory: peak RSS above the RSS
after start-up and warm kernels, which must grow linearly with B. Then it times a sweep of
1000 five-second landings (25 slopes x 10 descent rates x 2 laws x 2 terrains) over two
worker processes, as `rlg sweep` runs it. The reference is a MuJoCo model of the same gear
here: about 2.4e5 steps/s on one thread and 4.3e5 on two, with a 1 ms step (the issue).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

MUJOCO_ONE_THREAD = 2.4e5
MUJOCO_TWO_THREADS = 4.3e5
SWEEP_TARGET_S = 20.0


def _rss_kib() -> int:
    """Resident set size now [KiB] (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def child(batch: int) -> None:
    """Body of one measurement process: prints one JSON line."""
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    from rlg_sim import load_params
    from rlg_sim.loop.landing import run_landing

    params = load_params()
    run_landing(params, batch=2, record=False, duration_s=0.01)  # load the cached kernels
    base = _rss_kib()
    t0 = time.perf_counter()
    run = run_landing(params, batch=batch, record=False)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(json.dumps({"batch": batch, "wall_s": wall, "steps": run.physics_steps,
                      "rss_base_kib": base, "rss_peak_kib": peak,
                      "levelled": int((run.metrics["outcome"] == 6).sum())}))


def measure(batch: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", str(batch)], capture_output=True,
                         text=True, check=True, cwd=REPO)
    return json.loads(out.stdout.strip().splitlines()[-1])


def sweep_1000() -> tuple[float, int, int]:
    from rlg_sim import load_params
    from rlg_sim.studies.sweep import SweepSpec, run_sweep

    params = load_params()
    spec = SweepSpec(slopes_deg=[float(s) for s in range(25)],
                     descent_rates=[round(0.1 * k, 1) for k in range(1, 11)],
                     terrains=["slope", "rough"], laws=["pi", "pi_rate_load"])
    workers = min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    result = run_sweep(params, spec, workers=workers)
    return time.perf_counter() - t0, result.landings, result.physics_steps_total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000,10000")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        child(args.child)
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    from rlg_sim import load_params

    dt = load_params().physics_dt
    # MuJoCo was timed with a 1 ms step: compare simulated time, i.e. steps scaled to 1 ms.
    to_ms = dt / 1e-3
    print(f"batched landings, 5 s each at the default {1000 * dt:g} ms step, one core, true "
          "roll, no recording (fresh process per size); 'vs MuJoCo' compares simulated "
          "seconds per wall second (its steps are 1 ms)")
    print(f"  {'batch':>6s} {'wall s':>8s} {'landing-steps/s':>16s} {'vs MuJoCo 1 thread':>19s}"
          f" {'memory MiB':>11s} {'KiB/extra landing':>18s}")
    first = None
    for b in sizes:
        m = measure(b)
        rate = b * m["steps"] / m["wall_s"]
        mem = max(m["rss_peak_kib"] - m["rss_base_kib"], 0)
        # Above the fixed cost of one landing's loop (allocator arenas), per extra landing:
        # constant when memory grows linearly with the batch.
        if first is None:
            first = (b, mem)
        per = "" if b == first[0] else f"{(mem - first[1]) / (b - first[0]):18.2f}"
        print(f"  {b:6d} {m['wall_s']:8.2f} {rate:16.3g} "
              f"{rate * to_ms / MUJOCO_ONE_THREAD:18.1f}x"
              f" {mem / 1024:11.1f} {per}")
    wall, n, steps = sweep_1000()
    rate = steps / wall
    print(f"sweep of {n} five-second landings (25 slopes x 10 descent rates x 2 laws x "
          f"2 terrains), 2 workers: {wall:.2f} s wall (target < {SWEEP_TARGET_S:g} s: "
          f"{'met' if wall < SWEEP_TARGET_S else 'NOT met'}), {rate:.3g} landing-steps/s "
          f"= {rate * to_ms / MUJOCO_TWO_THREADS:.1f}x MuJoCo on two threads "
          f"({MUJOCO_TWO_THREADS:.2g} steps/s)")


if __name__ == "__main__":
    main()
