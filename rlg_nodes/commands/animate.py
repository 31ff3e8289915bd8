"""`rlg animate`: landings (bags and run directories) as a GIF or MP4 animation, overlaid."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from rlg_sim.views.playback import DEFAULT_FPS, DEFAULT_SIZE

from .plot import INPUT_HELP, add_landing_options


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"(\d+)x(\d+)", text.strip())
    if not m:
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT in pixels, e.g. "
                                         "720x640")
    return int(m.group(1)), int(m.group(2))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "animate", help="animate landings (stick figure, contact forces, roll) as GIF or MP4",
        description="Draw one or more landings as an animation: the gear as a stick figure on "
        "its terrain (from each run's own parameter file, else --config) with the contact "
        "forces as arrows where the input has them, and the roll of every landing below with "
        "a moving time cursor. Several landings are overlaid, each in its own colour with its "
        "label, aligned at the detected touchdown. A landing is a bag or a run directory "
        "(`rlg sim --out`, `rlg launch ... --out`), as for `rlg plot`; where a bag has no "
        "base position (a prototype's), the base is placed so that its lower foot rests on "
        "the ground under the measured roll. Plays in real time by default.")
    p.add_argument("inputs", type=Path, nargs="+", metavar="INPUT", help=INPUT_HELP)
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the animation to write: FILE.gif (Pillow) or FILE.mp4 (H.264 through "
                   "imageio-ffmpeg's ffmpeg); FILE.png writes one still frame (--at)")
    p.add_argument("--at", type=float, default=0.0, metavar="S",
                   help="for a .png: the time of the still [s] (from touchdown, or on the "
                   "landings' own clock with --no-align; default 0)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="playback speed: landing seconds per second (default 1, real time; "
                   "2 = twice as fast)")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, metavar="N",
                   help=f"frames per second of playback (default {DEFAULT_FPS:g})")
    p.add_argument("--size", type=_size, default=DEFAULT_SIZE, metavar="WxH",
                   help=f"frame size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    add_landing_options(p, "play")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file with the geometry and terrain for inputs that have "
                   "no params.yaml of their own (default: the package's)")
    p.set_defaults(func=run)


def progress_printer(stream=None):
    """A progress(done, total) callback: a bar redrawn in place when `stream` (default
    stderr) is a terminal, nothing otherwise (a log gets only the final line)."""
    stream = sys.stderr if stream is None else stream
    if not stream.isatty():
        return None

    def show(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / total)
        stream.write(f"\rrlg animate: [{'#' * filled}{'.' * (width - filled)}] "
                     f"{done}/{total} frames")
        if done == total:
            stream.write("\n")
        stream.flush()

    return show


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, given_labels, load_landings
    from rlg_sim.params.config import ConfigError
    from rlg_sim.views.animation import (
        AnimationError,
        animate,
        check_playback,
        check_size,
        output_format,
    )

    fps, size = args.fps, args.size
    try:
        # The cheap checks first: a bad name or speed is refused before any input is read.
        still = output_format(args.out) == ".png"
        check_playback(args.speed, fps)
        check_size(size)
        labels = given_labels(args.label, args.labels, len(args.inputs))
        landings = load_landings(args.inputs, labels, align=False,
                                 roll_source=args.roll_source, config=args.config)
        n = animate(landings, args.out, align=not args.no_align, speed=args.speed,
                    fps=fps, size=size, progress=progress_printer(),
                    still_at=args.at)
    except (BagError, ConfigError, AnimationError) as exc:
        print(f"rlg animate: {exc}", file=sys.stderr)
        return 2
    if still:
        print(f"wrote {args.out} (the frame at {args.at:g} s)")
    else:
        print(f"wrote {args.out} ({n} frames at {fps:g} fps, {args.speed:g}x real time)")
    return 0
