"""Start-up of `rlg` where a user waits: whole processes, from exec to exit (issue 29).

Run: .venv/bin/python bench/bench_startup.py [--repeat N]
Prints the wall time (median of N runs, after one warm-up run each, which also fills the
numba cache) of `python -c pass`, `python -c "import numba"`, `rlg --help` and
`rlg sim --true-roll --json`, and the two ratios issue 29 sets targets for:
- `rlg --help`: 0.3 s at most, printed in seconds and as a ratio to `python -c pass` (the
  interpreter's own start-up, which no change of ours removes);
- `rlg sim --true-roll --json` against `import numba`: at most 2 (a landing needs numba, so
  its start-up is measured in numba's; the IMU's Kalman filter, filterpy and scipy are not
  loaded on the true roll).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

#: Targets: `rlg --help` [s]; `rlg sim --true-roll --json` / `python -c "import numba"`.
TARGET_HELP_S = 0.3
TARGET_SIM_OVER_NUMBA = 2.0

RLG = [sys.executable, "-m", "rlg_nodes.cli"]
COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    'python -c "import numba"': [sys.executable, "-c", "import numba"],
    "rlg --help": [*RLG, "--help"],
    "rlg sim --true-roll --json": [*RLG, "sim", "--true-roll", "--json"],
}


def wall_s(cmd: list[str], repeat: int) -> float:
    """Median wall time [s] of `cmd` as a whole process, after one warm-up run."""
    subprocess.run(cmd, capture_output=True, check=True, cwd=REPO)
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True, cwd=REPO)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    walls = {name: wall_s(cmd, args.repeat) for name, cmd in COMMANDS.items()}
    print(f"whole processes, median of {args.repeat} after a warm-up run:")
    for name, wall in walls.items():
        print(f"  {name:28s} {wall:7.3f} s")
    python, numba = walls["python -c pass"], walls['python -c "import numba"']
    help_s, sim = walls["rlg --help"], walls["rlg sim --true-roll --json"]
    print(f"rlg --help                   : {help_s:.3f} s, {help_s / python:.1f}x python -c "
          f"pass (target <= {TARGET_HELP_S:g} s: {verdict(help_s <= TARGET_HELP_S)})")
    ratio = sim / numba
    print(f"rlg sim --true-roll --json   : {ratio:.2f}x import numba (target <= "
          f"{TARGET_SIM_OVER_NUMBA:g}: {verdict(ratio <= TARGET_SIM_OVER_NUMBA)}; "
          f"{sim - numba:.3f} s more than numba's import)")


if __name__ == "__main__":
    main()
