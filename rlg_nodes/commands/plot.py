"""`rlg plot`: the paper's Figures 5-7 from recorded bags and run directories, overlaid."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: Help for an input, shared by `rlg plot` and `rlg compare`.
INPUT_HELP = ("a bag directory, or a run directory of `rlg sim --out` (landing.csv) or "
              "`rlg launch ... --out` (bag/)")
#: Help for the labels, shared by `rlg plot` and `rlg compare`.
LABEL_HELP = ("legend label of the next input; give it once per input, in order (default: "
              "the run directory's name, or the bag's)")


def add_landing_options(p: argparse.ArgumentParser, verb: str) -> None:
    """--label, --labels, --no-align and --roll-source: how `rlg plot` and `rlg animate`
    name, align and read their landings (`verb`: what the command does to them)."""
    p.add_argument("--label", action="append", default=None, metavar="NAME", help=LABEL_HELP)
    p.add_argument("--labels", default=None, metavar="A,B,...",
                   help="all legend labels at once, comma-separated (instead of --label)")
    p.add_argument("--no-align", action="store_true",
                   help=f"{verb} each landing on its own clock instead of aligning at "
                   "touchdown")
    p.add_argument("--roll-source", choices=("auto", "sim", "imu"), default="auto",
                   help="roll from sim/roll (true), imu/data (measured) or auto (sim/roll "
                   "when recorded); in a run: its true roll, or imu its roll estimate")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot", help="draw Figures 5-7 from recorded bags and simulation runs",
        description="Draw the paper's Figures 5-7 (base inclination with the level-controller "
        "trigger and leg lengths; joint angles; joint torques) from one or more landings, "
        "each in its own colour with a legend, aligned at the detected touchdown. A landing "
        "is a bag or a run directory (`rlg sim --out`, `rlg launch ... --out`), so two "
        "simulations, or a simulation and a prototype's bag, overlay. Uses the same drawing "
        "code as `rlg sim --out`.")
    p.add_argument("inputs", type=Path, nargs="+", metavar="INPUT", help=INPUT_HELP)
    p.add_argument("--out", type=Path, default=Path("."), metavar="DIR",
                   help="directory for the figures (default: the current one)")
    p.add_argument("--format", choices=("png", "svg"), default="png", help="figure format")
    add_landing_options(p, "plot")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file with the leg lengths for bags (default: the "
                   "package's; a run has its own)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, given_labels, load_traces
    from rlg_sim.params.config import ConfigError
    from rlg_sim.views.figures import TIME_FROM_TOUCHDOWN, TIME_LABEL, write_figures

    try:
        labels = given_labels(args.label, args.labels, len(args.inputs))
        traces = load_traces(args.inputs, labels, align=not args.no_align,
                             roll_source=args.roll_source, config=args.config)
        files = write_figures(traces, args.out, args.format,
                              TIME_LABEL if args.no_align else TIME_FROM_TOUCHDOWN)
    except (BagError, ConfigError) as exc:
        print(f"rlg plot: {exc}", file=sys.stderr)
        return 2
    for f in files:
        print(f"wrote {f}")
    return 0
