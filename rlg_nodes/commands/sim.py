"""`rlg sim`: one closed-loop landing without ROS, summary on stdout, figures and CSV on disk."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from rlg_sim.params.config import LEVEL_LAWS, TERRAIN_KINDS, ConfigError
from rlg_sim.params.param_table import SERVO_MODELS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim",
        help="simulate one landing headless (no ROS)",
        description="Simulate one landing of the gear closed-loop (plant, joint PIDs, "
        "touchdown detection, level controller) without ROS. Defaults reproduce the "
        "paper's scenario: 12 degree slope, 0.5 m/s descent, 5 s, 1 kHz control.",
    )
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: the package's config/prototype.yaml)")
    p.add_argument("--slope", type=float, metavar="DEG", default=None,
                   help="constant ground slope in degrees, rising toward the left leg "
                   "(sets terrain.kind = slope unless --terrain is given)")
    p.add_argument("--descent-rate", type=float, metavar="M_S", default=None,
                   help="descent rate before touchdown [m/s]")
    p.add_argument("--duration", type=float, metavar="S", default=None,
                   help="simulated time [s]")
    p.add_argument("--terrain", choices=TERRAIN_KINDS, default=None,
                   help="ground kind (terrain.kind): rough adds seeded bumps to the slope, "
                   "deck makes it a rolling and heaving ship deck (terrain.rough_* / deck_*)")
    p.add_argument("--controller", choices=LEVEL_LAWS, default=None,
                   help="level-controller law (level_controller.law)")
    p.add_argument("--servo-model", choices=SERVO_MODELS, default=None,
                   help="the joints' servos (servo.model): pid = Table 2's PID, the paper's "
                   "simulation; ax18a = the AX-18A's compliance control, PWM duty and motor, "
                   "with the registers of the file's servo.* keys")
    p.add_argument("--wind-force", type=float, metavar="N", default=None,
                   help="steady lateral force on the base [N], +x to the right")
    p.add_argument("--wind-moment", type=float, metavar="NM", default=None,
                   help="steady roll moment on the base [N m], clockwise (right side down) +")
    p.add_argument("--gust-force", type=float, metavar="N", default=None,
                   help="peak lateral force of a (1 - cos) gust [N] (wind.gust_* timing)")
    p.add_argument("--gust-moment", type=float, metavar="NM", default=None,
                   help="peak roll moment of the gust [N m]")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", type=_key_value,
                   help="set any parameter-file key of the model (dotted, as in the file, e.g. "
                   "ground.mu_static=0.4); repeatable; applied after the options above "
                   "(`rlg campaign` prints its worst landings as such commands)")
    p.add_argument("--out", type=Path, metavar="DIR", default=None,
                   help="write landing.csv, the Figure 5-7 PNGs, summary.json and params.yaml "
                   "(the run's parameters) into DIR")
    p.add_argument("--animate", action="store_true",
                   help="with --out: also write landing.gif, the landing animated in real "
                   "time (as `rlg animate DIR --no-align --out DIR/landing.gif`)")
    p.add_argument("--true-roll", action="store_true",
                   help="feed the level controller the true base roll instead of the "
                   "emulated MPU-6050 + Kalman filter estimate")
    p.add_argument("--imu-seed", type=int, default=0,
                   help="noise seed of the emulated MPU-6050 (default 0)")
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object (the summary) on stdout")
    p.set_defaults(func=run)


def _key_value(text: str) -> tuple[str, object]:
    """`KEY=VALUE` -> (key, value), the value read as YAML reads it (0.4, true, slope)."""
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"--set {text!r}: expected KEY=VALUE, e.g. "
                                         "ground.mu_static=0.4")
    try:
        return key.strip(), yaml.safe_load(value)
    except yaml.YAMLError:
        raise argparse.ArgumentTypeError(f"--set {text!r}: the value is not readable") from None


def _overrides(args: argparse.Namespace) -> dict:
    out: dict = {}
    if args.slope is not None:
        out["terrain.kind"] = "slope"
        out["terrain.slope_rad"] = math.radians(args.slope)
    if args.descent_rate is not None:
        out["scenario.descent_rate_m_s"] = args.descent_rate
    if args.duration is not None:
        out["scenario.duration_s"] = args.duration
    if args.terrain is not None:
        out["terrain.kind"] = args.terrain
    if args.controller is not None:
        out["level_controller.law"] = args.controller
    if args.servo_model is not None:
        out["servo.model"] = args.servo_model
    for arg, key in (("wind_force", "wind.force_n"), ("wind_moment", "wind.moment_nm"),
                     ("gust_force", "wind.gust_force_n"), ("gust_moment", "wind.gust_moment_nm")):
        if getattr(args, arg) is not None:
            out[key] = getattr(args, arg)
    out.update(dict(args.set))
    return out


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.ros.node_params import load_model_params
    from rlg_sim.loop.landing import run_landing
    from rlg_sim.loop.metrics import print_summary

    if args.animate and args.out is None:
        print("rlg sim: --animate writes landing.gif into the --out directory: give --out DIR",
              file=sys.stderr)
        return 2
    try:
        params = load_model_params(args.config)
        overrides = _overrides(args)
        if overrides:
            params = params.with_overrides(overrides)
    except ConfigError as exc:
        print(f"rlg sim: {exc}", file=sys.stderr)
        return 2
    record = args.out is not None
    sensor = None
    if not args.true_roll:
        from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config

        options = imu_options_from_config(args.config)
        sensor = ImuRollSensor(seed=args.imu_seed, **options)
    run_ = run_landing(params, record=record, roll_sensor=sensor)
    summary = run_.summary()
    if record:
        from rlg_sim.params.params import save_params
        from rlg_sim.views.figures import trace_from_series, write_csv, write_figures

        out = args.out
        files = [write_csv(run_.series, out / "landing.csv")]
        trace = trace_from_series(run_.series, "simulation", summary["touchdown_s"])
        files += write_figures([trace], out)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        files.append(out / "summary.json")
        # The run's own parameters (overrides included): `rlg animate DIR` draws its terrain
        # and gear from them, and `rlg sim --config DIR/params.yaml` runs it again.
        files.append(save_params(params, out / "params.yaml"))
        if args.animate:
            from rlg_nodes.commands.animate import progress_printer
            from rlg_sim.views.animation import animate

            # On the run's own clock (no alignment), so the animation's times are the CSV's.
            animate([(trace, params)], out / "landing.gif", align=False,
                    progress=progress_printer())
            files.append(out / "landing.gif")
        summary["files"] = [str(f) for f in files]
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
        for f in summary.get("files", []):
            print(f"wrote {f}")
    return 0
