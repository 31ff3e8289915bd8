"""What the legs' reaction on the base changes: point mass, multibody and MuJoCo (issue 14).

Run: .venv/bin/pip install -r bench/requirements.txt
     .venv/bin/python bench/bench_multibody.py [--out DIR] [--repeat N]

The same gear three ways:
- rlg, base.dynamics point_mass (the paper's, the default): the whole mass at the base's
  centre, the legs' motion does not act on the base;
- rlg, base.dynamics multibody (rlg_sim.model.multibody): base and legs as one system;
- MuJoCo, bench_vs_mujoco.py's MJCF gear: legs as bodies of their own with the multibody
  model's masses, but MuJoCo's soft contact and its <pid> servos (see that docstring).
Three cases:
- in the air (no gravity, no contact, no thrust), the left leg's servos swinging it by
  AIR_SWING rad at AIR_OMEGA rad/s: the base's roll is the legs' reaction alone (no contact
  model in it);
- the paper's landing (level controller on, 0.5 m/s) on 8 and 12 degree slopes: the roll
  0.2 s after touchdown;
- the same landings with a clockwise roll gust (GUST_NM, (1 - cos) over GUST_S from
  GUST_START_S, just after touchdown) that tips the gear over: the time from touchdown to
  |roll| > scenario.tip_over_roll_rad.
Touchdown is each model's own first foot contact. It prints the table, the multibody
model's cost (the 5 s landing loop on the true roll, best of N, one core, both models in
the same process) and draws roll(t) into DIR/multibody_vs_mujoco.png.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "bench"))

from bench_vs_mujoco import MUJOCO_DT, MujocoGear  # noqa: E402

from rlg_sim import load_params  # noqa: E402
from rlg_sim.loop.landing import run_landing  # noqa: E402

SLOPES_DEG = (8.0, 12.0)
AFTER_S = 0.2  # roll this long after touchdown
#: The tipping gust [N m], clockwise: from 6 N m all three models tip over during the gust
#: on both slopes; at 5 N m MuJoCo's gear on 12 degrees tips only after it (1.2 s from
#: touchdown), at 4 N m not at all (rlg's two models tip at 4 N m too).
GUST_NM = 6.0
GUST_START_S = 1.9  # s, 0.23-0.24 s after touchdown
GUST_S = 0.5
AIR_SWING = 0.3  # rad, both joints of the left leg
AIR_OMEGA = 15.0  # rad/s
AIR_S = 0.5
MODELS = ("point_mass", "multibody", "mujoco")


#: The two landings: name -> parameter overrides.
SCENARIOS = {"paper": {},
             "gust": {"wind.gust_moment_nm": GUST_NM, "wind.gust_start_s": GUST_START_S,
                      "wind.gust_duration_s": GUST_S}}


def in_the_air(params, model: str) -> dict:
    """The swinging leg in free space: roll [rad] at times t [s], 1 ms steps, the servos'
    P and D only (no integral, no weight to hold)."""
    h = MUJOCO_DT
    n = int(round(AIR_S / h))
    t = np.arange(n) * h
    swing = AIR_SWING * np.sin(AIR_OMEGA * t)
    rate = AIR_SWING * AIR_OMEGA * np.cos(AIR_OMEGA * t)
    roll = np.empty(n)
    if model == "mujoco":
        import mujoco

        gear = MujocoGear(params)
        m, d = gear.model, gear.data
        gear.reset()
        m.opt.gravity[:] = 0.0
        d.act[:] = 0.0
        d.qvel[:] = 0.0
        d.ctrl[gear.ctrl_thrust] = 0.0
        q0 = [d.qpos[j] for j in gear.joints]
        for k in range(n):
            for j in range(2):
                d.ctrl[gear.ctrl_pos[j]] = q0[j] + swing[k]
                d.ctrl[gear.ctrl_pos[j] + 1] = rate[k]
            mujoco.mj_step(m, d)
            roll[k] = d.qpos[gear.roll_q]
        return {"t": t + h, "roll": roll}
    from rlg_sim.model.plant import Plant

    plant = Plant(params.with_overrides({"base.dynamics": model}))
    plant.model = plant.model._replace(g=0.0)
    s = plant.state
    s.pos[:] = 10j
    s.vel[:] = 0.0
    q0 = s.q.copy()
    zero = np.zeros_like(q0)
    for k in range(n):
        q_ref, qd_ref = q0.copy(), zero.copy()
        q_ref[0, 0] += swing[k]
        qd_ref[0, 0] = rate[k]
        plant.step(h, q_ref, qd_ref, zero, np.zeros(1))
        roll[k] = s.roll[0]
    return {"t": t + h, "roll": roll}


def landing(params, model: str) -> dict:
    """One landing of `model` (MODELS): its roll [rad] at times t [s] (after each control
    period or MuJoCo step) and its touchdown [s]."""
    if model == "mujoco":
        gear = MujocoGear(params)
        run = gear.land(params.scenario.duration, record_roll=True)
        roll = run["roll"]
        return {"t": (np.arange(roll.size) + 1) * MUJOCO_DT, "roll": roll,
                "touchdown_s": run["touchdown_s"]}
    run = run_landing(params.with_overrides({"base.dynamics": model}))
    return {"t": run.series["t"], "roll": run.series["roll"][:, 0],
            "touchdown_s": run.summary()["touchdown_s"]}


def roll_after(run: dict, after: float) -> float:
    """Roll [deg] `after` seconds after touchdown (linear between samples)."""
    return math.degrees(float(np.interp(run["touchdown_s"] + after, run["t"], run["roll"])))


def first_peak(run: dict, within: float = 0.5) -> tuple[float, float]:
    """The largest roll [deg] within `within` s of touchdown, and when [s from touchdown]."""
    t = run["t"] - run["touchdown_s"]
    window = (t >= 0) & (t <= within)
    k = int(np.argmax(run["roll"][window]))
    return math.degrees(run["roll"][window][k]), float(t[window][k])


def tip_time(run: dict, limit: float) -> float | None:
    """Seconds from touchdown to |roll| > limit [rad], None if it never tips."""
    over = np.flatnonzero(np.abs(run["roll"]) > limit)
    return None if over.size == 0 else float(run["t"][over[0]] - run["touchdown_s"])


def loop_cost(params, repeat: int) -> dict[str, float]:
    """Best wall time [s] of the 5 s true-roll landing loop per rlg model, each model's runs
    in a row (interleaved, each run evicts the other's code and data and both slow down)."""
    out = {}
    for m in MODELS[:2]:
        p = params.with_overrides({"base.dynamics": m})
        run_landing(p, record=False, duration_s=0.01)  # compile or load the kernels
        out[m] = min(run_landing(p, record=False).wall_s for _ in range(repeat))
    return out


def figure(runs: dict, air: dict, params, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(14, 7))
    styles = {"point_mass": ("C0", "-"), "multibody": ("C1", "-"), "mujoco": ("k", "--")}
    for r, name in enumerate(SCENARIOS):
        for c, deg in enumerate(SLOPES_DEG):
            ax = axes[r, c]
            for model in MODELS:
                run = runs[name, deg, model]
                color, line = styles[model]
                ax.plot(run["t"] - run["touchdown_s"], np.degrees(run["roll"]), line,
                        color=color, label=model)
            if name == "paper":
                ax.axvline(AFTER_S, color="0.7", lw=0.8)
                ax.set_xlim(-0.1, 1.0)
                ax.set_title(f"the paper's landing, {deg:g} deg slope")
            else:
                ax.set_xlim(-0.1, 1.0)
                ax.set_ylim(-5, 1.2 * math.degrees(params.scenario.tip_over_roll))
                ax.set_title(f"{GUST_NM:g} N m roll gust, {deg:g} deg slope")
            ax.set_xlabel("time from touchdown [s]")
            ax.set_ylabel("roll [deg]")
            ax.grid(alpha=0.3)
    ax = axes[0, 2]
    for model in MODELS:
        color, line = styles[model]
        ax.plot(air[model]["t"], np.degrees(air[model]["roll"]), line, color=color,
                label=model)
    ax.set_title(f"in the air: left leg swung {AIR_SWING:g} rad at {AIR_OMEGA:g} rad/s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("roll [deg]")
    ax.grid(alpha=0.3)
    ax.legend()
    axes[1, 2].axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("."), help="directory of the figure")
    ap.add_argument("--repeat", type=int, default=5, help="best of N for the loop's cost")
    args = ap.parse_args()
    core = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    base = load_params()
    limit = base.scenario.tip_over_roll
    runs = {}
    t0 = time.perf_counter()
    air = {m: in_the_air(base, m) for m in MODELS}
    for name, overrides in SCENARIOS.items():
        for deg in SLOPES_DEG:
            p = base.with_overrides({"terrain.slope_rad": math.radians(deg), **overrides})
            for model in MODELS:
                runs[name, deg, model] = landing(p, model)
    print(f"{len(runs)} landings in {time.perf_counter() - t0:.1f} s")
    print()
    peak = {m: math.degrees(np.abs(air[m]["roll"]).max()) for m in MODELS}
    diff = math.degrees(np.abs(air["multibody"]["roll"] - air["mujoco"]["roll"]).max())
    print(f"in the air, the left leg swung by {AIR_SWING:g} rad at {AIR_OMEGA:g} rad/s: peak "
          "|roll| [deg] " + ", ".join(f"{m} {peak[m]:.3f}" for m in MODELS)
          + f"; multibody - MuJoCo at most {diff:.3f}")
    print(f"roll {AFTER_S:g} s after touchdown [deg], the paper's landing; time from "
          f"touchdown to |roll| > {math.degrees(limit):g} deg [s] with a {GUST_NM:g} N m "
          f"roll gust from {GUST_START_S:g} s")
    print(f"  {'':28s}" + "".join(f"{m:>14s}" for m in MODELS))
    for deg in SLOPES_DEG:
        print(f"  {f'{deg:g} deg, roll':28s}" + "".join(
            f"{roll_after(runs['paper', deg, m], AFTER_S):14.2f}" for m in MODELS))
        peaks = [first_peak(runs["paper", deg, m]) for m in MODELS]
        print(f"  {f'{deg:g} deg, peak roll (at s)':28s}" + "".join(
            f"{f'{r:.2f} ({t:.3f})':>14s}" for r, t in peaks))
        tips = [tip_time(runs["gust", deg, m], limit) for m in MODELS]
        print(f"  {f'{deg:g} deg, tip-over after':28s}" + "".join(
            f"{'never':>14s}" if t is None else f"{t:14.3f}" for t in tips))
    for deg in SLOPES_DEG:
        pm, mb, mj = (roll_after(runs["paper", deg, m], AFTER_S) for m in MODELS)
        print(f"  {deg:g} deg: multibody moves the roll by {mb - pm:+.2f} deg; MuJoCo is "
              f"{mj - pm:+.2f} deg from the point mass")
    path = args.out / "multibody_vs_mujoco.png"
    figure(runs, air, base, path)
    print(f"figure: {path}")
    print()
    cost = loop_cost(base, args.repeat)
    steps = int(round(base.scenario.duration / base.physics_dt))
    print(f"the 5 s landing loop on the true roll, one core (cpu {core}), best of "
          f"{args.repeat}:")
    for m, wall in cost.items():
        print(f"  {m:12s} {wall:.4f} s -> {base.scenario.duration / wall:6.1f}x real time "
              f"({1e9 * wall / steps:.0f} ns per physics step)")


if __name__ == "__main__":
    main()
