"""`rlg sweep`: the landing envelope, every combination of conditions in one batch (no ROS)."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from rlg_sim.params.config import LEVEL_LAWS, TERRAIN_KINDS, ConfigError


def parse_axis(text: str, name: str) -> list[float]:
    """Values of a numeric axis: START:STOP:STEP (STOP included), a comma list, or one value."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not step > 0 or stop < start or not all(map(math.isfinite, parts)):
                raise ValueError
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            if n > 1_000_000:
                raise ValueError
            return [round(start + k * step, 10) for k in range(n)]
        values = [float(v) for v in text.split(",") if v.strip()]
        if not values or not all(map(math.isfinite, values)):
            raise ValueError
        return values
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--{name} {text!r}: expected START:STOP:STEP with STEP > 0 and STOP >= START, "
            "a comma-separated list, or one number") from None


def _choices(text: str, name: str, allowed: tuple[str, ...]) -> list[str]:
    values = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in values if v not in allowed]
    if not values or bad:
        raise argparse.ArgumentTypeError(
            f"--{name} {text!r}: expected a comma-separated list of {', '.join(allowed)}")
    return values


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="map the landing envelope: many landings in one vectorised batch (no ROS)",
        description="Run every combination of the given slopes, descent rates, friction "
        "coefficients, terrain kinds and level-controller laws as one batch through the "
        "same plant and controllers as `rlg sim` (true roll, no IMU emulation), split over "
        "worker processes. Prints the envelope report; --out writes results.json, "
        "results.csv and heat maps. Ranges are START:STOP:STEP with STOP included.",
    )
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: the package's config/prototype.yaml)")
    p.add_argument("--slope", type=lambda t: parse_axis(t, "slope"), metavar="DEG",
                   default=None, help="ground slopes [deg], e.g. 0:25:1 (default: the file's)")
    p.add_argument("--descent-rate", type=lambda t: parse_axis(t, "descent-rate"),
                   metavar="M_S", default=None,
                   help="descent rates [m/s], e.g. 0.1:1.0:0.1 (default: the file's)")
    p.add_argument("--friction", type=lambda t: parse_axis(t, "friction"), metavar="MU",
                   default=None, help="static friction coefficients; the dynamic one keeps "
                   "the file's mu_d/mu_s ratio (default: the file's)")
    p.add_argument("--terrain", type=lambda t: _choices(t, "terrain", TERRAIN_KINDS),
                   metavar="KINDS", default=None,
                   help=f"terrain kinds, comma-separated: {', '.join(TERRAIN_KINDS)} "
                   "(the slope axis applies to slope, rough and deck)")
    p.add_argument("--controller", type=lambda t: _choices(t, "controller", LEVEL_LAWS),
                   metavar="LAWS", default=None,
                   help=f"level-controller laws, comma-separated: {', '.join(LEVEL_LAWS)} "
                   "(compared side by side on the same conditions)")
    p.add_argument("--duration", type=float, metavar="S", default=None,
                   help="simulated time of each landing [s] (default: the file's)")
    p.add_argument("--workers", type=int, metavar="N", default=None,
                   help="worker processes (default: the number of CPU cores)")
    p.add_argument("--out", type=Path, metavar="DIR", default=None,
                   help="write results.json, results.csv and envelope_*.png into DIR")
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object on stdout")
    p.set_defaults(func=run)


class ProgressBar:
    """A one-line bar on stderr, drawn only when stderr is a terminal; `unit` names what
    `total` counts (None: say no total, e.g. `rlg fit`'s stages)."""

    def __init__(self, total: int, stream=None, unit: str | None = "landings") -> None:
        self.stream = sys.stderr if stream is None else stream
        self.unit = unit
        self.enabled = self.stream.isatty()
        self.total = total
        self.started = time.perf_counter()
        self._last = -1

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        pct = int(100 * fraction)
        if pct == self._last:
            return
        self._last = pct
        width = 30
        fill = int(width * fraction)
        elapsed = time.perf_counter() - self.started
        of = f" of {self.total} {self.unit}" if self.unit else ""
        self.stream.write(f"\r[{'#' * fill}{' ' * (width - fill)}] {pct:3d}%{of}, "
                          f"{elapsed:.1f} s")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def _print_report(doc: dict) -> None:
    rep = doc["report"]
    print(f"{doc['landings']} landings of {doc['duration_s']:g} s, "
          f"{doc['physics_steps_total']:.3g} physics steps in {doc['wall_s']:.2f} s "
          f"({doc['landing_steps_per_s']:.3g} landing-steps/s, {doc['workers']} workers)")
    print(f"largest slope levelled (every slope up to it) at {rep['reference_descent_rate_m_s']:g}"
          f" m/s, largest descent rate at {rep['reference_slope_deg']:g} deg:")
    for g in rep["groups"]:
        def fmt(x, unit):
            return "none" if x is None else f"{x:g} {unit}"
        outcomes = ", ".join(f"{k} {v}" for k, v in g["outcomes"].items())
        print(f"  {g['controller']:13s} {g['terrain']:8s} mu {g['mu_static']:<5g} "
              f"slope {fmt(g['largest_slope_deg'], 'deg'):9s} "
              f"descent {fmt(g['largest_descent_rate_m_s'], 'm/s'):9s} "
              f"settle {fmt(g['median_settle_s'], 's'):9s} (median) "
              f"peak {fmt(g['max_peak_torque_nm'], 'N m')}  [{outcomes}]")


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.ros.node_params import load_model_params
    from rlg_sim.studies.sweep import SweepSpec, envelope_report, expand_grid, run_sweep

    try:
        params = load_model_params(args.config)
    except ConfigError as exc:
        print(f"rlg sweep: {exc}", file=sys.stderr)
        return 2
    if args.duration is not None and not args.duration > 0:
        print(f"rlg sweep: --duration {args.duration!r}: expected a time > 0 s", file=sys.stderr)
        return 2
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        print(f"rlg sweep: --workers {workers}: expected at least 1", file=sys.stderr)
        return 2
    spec = SweepSpec(slopes_deg=args.slope, descent_rates=args.descent_rate,
                     frictions=args.friction, terrains=args.terrain, laws=args.controller,
                     duration_s=args.duration)
    try:
        grid, _ = expand_grid(params, spec)
    except ValueError as exc:
        print(f"rlg sweep: {exc}", file=sys.stderr)
        return 2
    bar = ProgressBar(len(grid))
    try:
        result = run_sweep(params, spec, workers=workers, progress=bar)
    finally:
        bar.close()
    doc = {
        "landings": result.landings,
        "physics_steps_total": result.physics_steps_total,
        "physics_steps_each": result.physics_steps_each,
        "duration_s": result.duration_s,
        "wall_s": round(result.wall_s, 4),
        "landing_steps_per_s": result.physics_steps_total / max(result.wall_s, 1e-9),
        "workers": result.workers,
        "roll_source": "true",
        "axes": result.axes,
        "limits": {
            "slide_limit_m": params.envelope.slide_limit,
            "torque_saturation_limit_s": params.envelope.torque_saturation_limit,
            "reach_saturation_limit_s": params.envelope.reach_saturation_limit,
            "tip_over_roll_deg": math.degrees(params.scenario.tip_over_roll),
        },
        "report": envelope_report(result),
        "results": [{"condition": c, "outcome": s["outcome"], "metrics": s}
                    for c, s in zip(result.conditions, result.summaries, strict=True)],
    }
    if args.out is not None:
        from rlg_sim.studies.sweep_figures import write_heatmaps, write_tables

        files = write_heatmaps(result, args.out)
        doc["files"] = [str(f) for f in files] + [str(args.out / n)
                                                   for n in ("results.json", "results.csv")]
        write_tables(result, doc, args.out)
    if args.json:
        print(json.dumps(doc))
    else:
        _print_report(doc)
        for f in doc.get("files", []):
            print(f"wrote {f}")
    return 0
