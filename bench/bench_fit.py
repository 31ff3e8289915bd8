"""`rlg fit`'s speed: candidate evaluations per second and a 3-parameter fit on one landing.

Run: .venv/bin/python bench/bench_fit.py
Records one landing with `rlg sim --out` (emulated IMU in its loop) from a parameter file
whose ground stiffness, damping and slope are changed, then, in this process, times
rlg_sim.studies.fit: one batch of P candidates on that landing (evaluations per second: P / wall,
for P = 1, 24, 96; the first call, which loads the kernels, is not timed), and the whole
3-parameter fit as `rlg fit` runs it (differential evolution, least_squares, the
uncertainty with three IMU-chain runs). Target: under 60 s for the fit (issue 17).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

TRUE = {"ground.stiffness_n_m": 2200.0, "ground.damping_n_s_m": 42.0,
        "terrain.slope_rad": 0.19}
TARGET_S = 60.0


def main() -> None:
    from rlg_nodes.commands.fit import read_recorded, touchdown_detector_of
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
    from rlg_sim.params.config import default_config_path
    from rlg_sim.params.config_edit import set_values
    from rlg_sim.params.params import load_params
    from rlg_sim.studies.fit import FitProblem, fit, landing_params, noise_scales, parse_keys

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        changed = root / "changed.yaml"
        changed.write_text(set_values(default_config_path().read_text(), "sim_plant", TRUE))
        run = root / "run"
        subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "sim", "--config", str(changed),
                        "--out", str(run), "--duration", "3"], check=True,
                       capture_output=True)
        params = load_params()
        landing = read_recorded(run, "run", params.leg, root, [],
                                touchdown_detector_of(None, params))
        keys = parse_keys(list(TRUE), params)
        prob = FitProblem([landing], [landing_params(params, landing, keys)], keys,
                          (-0.05, 1.0), noise_scales([landing]))
        rng = np.random.default_rng(0)
        prob.residuals(prob.to_x(rng.random((2, 3))))  # load the kernels
        print("candidates per batch   wall [s]   evaluations/s")
        for p in (1, 24, 96):
            X = prob.to_x(rng.random((p, 3)))
            t0 = time.perf_counter()
            prob.residuals(X)
            wall = time.perf_counter() - t0
            print(f"{p:20d}   {wall:8.3f}   {p / wall:13.1f}")
        options = imu_options_from_config(None)
        t0 = time.perf_counter()
        result = fit([landing], params, keys,
                     imu_sensor=lambda i, phase: ImuRollSensor(seed=1000 + i, phase=phase,
                                                               **options))
        wall = time.perf_counter() - t0
        doc = result.as_json()
        print(f"3-parameter fit on one landing: {wall:.1f} s, {doc['evaluations']} evaluations "
              f"({doc['evaluations'] / wall:.1f}/s overall); target < {TARGET_S:g} s: "
              f"{'met' if wall < TARGET_S else 'NOT met'}")
        for key, true in TRUE.items():
            print(f"  {key:22s} true {true:<8g} fitted {doc['fitted'][key]:<10.5g} "
                  f"+- {doc['uncertainty'][key]:.3g}")
        print(f"  roll RMS residual {doc['rms_before']['roll_rad']:.3g} -> "
              f"{doc['rms_after']['roll_rad']:.3g} rad")


if __name__ == "__main__":
    main()
