"""`rlg compare`: two landings (bags or run directories) side by side, aligned at touchdown."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .plot import INPUT_HELP, LABEL_HELP


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="compare two landings (e.g. simulation vs test)",
        description="Align two landings at touchdown and report per signal (roll, leg "
        "lengths, joint angles and efforts) the RMS and peak difference of B - A, the lag of "
        "B behind A (cross-correlation; positive: B reacts later) and the settle time of "
        "each, as a table or JSON (SI units: rad, m, N m). Each landing is a bag or a run "
        "directory (`rlg sim --out`, `rlg launch ... --out`).")
    p.add_argument("a", type=Path, metavar="A", help=f"reference landing: {INPUT_HELP}")
    p.add_argument("b", type=Path, metavar="B", help="landing compared with it, the same kinds")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--label", action="append", default=None, metavar="NAME", help=LABEL_HELP)
    p.add_argument("--labels", default=None, metavar="A,B",
                   help="both names at once, comma-separated (instead of --label)")
    p.add_argument("--roll-source", choices=("auto", "sim", "imu"), default="auto",
                   help="roll from sim/roll, imu/data or auto (sim/roll when recorded); in "
                   "a run: its true roll, or imu its roll estimate")
    p.add_argument("--max-lag", type=float, default=0.3, metavar="S",
                   help="largest lag searched by the cross-correlation [s]")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file with the leg lengths for bags (default: the "
                   "package's; a run has its own)")
    p.set_defaults(func=run)


#: Table units: (scale from SI, unit shown) per SI unit.
_SHOWN = {"rad": (math.degrees(1.0), "deg"), "m": (1000.0, "mm"), "N m": (1.0, "N m")}


def _table(c: dict) -> str:
    la, lb = c["labels"]
    head = (f"{'signal':<22}{'unit':>5}{'rms diff':>10}{'peak diff':>11}{'lag ms':>8}"
            f"{'exc A':>9}{'exc B':>9}{'settle A':>10}{'settle B':>10}")
    lines = [f"A = {la}, B = {lb}; aligned at touchdown, window "
             f"{c['window_s'][0]:.3f} .. {c['window_s'][1]:.3f} s", head, "-" * len(head)]

    def st(x):
        return "never" if x is None else f"{x:.3f}"

    for name, s in c["signals"].items():
        k, unit = _SHOWN[s["unit"]]
        lines.append(
            f"{name:<22}{unit:>5}{k * s['rms_diff']:>10.3f}{k * s['peak_diff']:>11.3f}"
            f"{1000 * s['lag_s']:>8.0f}{k * s['a']['excursion']:>9.3f}"
            f"{k * s['b']['excursion']:>9.3f}{st(s['a']['settle_s']):>10}"
            f"{st(s['b']['settle_s']):>10}")
    lines.append("")
    lines += [f"- {v}" for v in c["verdicts"]]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, classify, compare, given_labels, load_traces
    from rlg_sim.params.config import ConfigError

    inputs = [args.a, args.b]
    try:
        labels = given_labels(args.label, args.labels, len(inputs))
        a, b = load_traces(inputs, labels, align=True, roll_source=args.roll_source,
                           config=args.config)
        result = compare(a, b, max_lag_s=args.max_lag)
    except (BagError, ConfigError) as exc:
        print(f"rlg compare: {exc}", file=sys.stderr)
        return 2
    result["bags"] = [str(p) for p in inputs]  # the inputs as given (the key predates runs)
    result["kinds"] = [classify(p).kind for p in inputs]
    print(json.dumps(result) if args.json else _table(result))
    return 0
