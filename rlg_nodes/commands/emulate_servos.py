"""`rlg emulate-servos`: AX-18A servos on a pseudo-terminal for the servo bridge to talk to."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "emulate-servos",
        help="emulate AX-18A servos (Dynamixel Protocol 1.0) on a pseudo-terminal",
        description="Opens a pseudo-terminal, prints its device path and answers Dynamixel "
        "Protocol 1.0 on it like AX-18A servos until Ctrl-C. Point servo_bridge's `port` "
        "parameter at the printed path (or at --link).",
    )
    p.add_argument("--ids", type=int, nargs="+", default=[1, 2, 3, 4], metavar="ID",
                   help="servo ids on the bus (default: 1 2 3 4)")
    p.add_argument("--baud", type=int, default=1_000_000,
                   help="the bus's baud rate [bit/s]: every servo's baud register, and the "
                   "wire time with --timing (default: 1000000)")
    p.add_argument("--return-delay-us", type=float, default=None, metavar="N",
                   help="return delay written to every servo's EEPROM [us, 0..508] "
                   "(default: the factory 500 us)")
    p.add_argument("--timing", action="store_true",
                   help="realistic wire timing: replies take their bytes' time at --baud plus "
                   "the return delay")
    p.add_argument("--link", default=None, metavar="PATH",
                   help="also keep a symlink at PATH pointing to the pty")
    p.add_argument("--law", choices=("first_order", "ax18a"), default="first_order",
                   help="how the servos move: first_order (a time constant, the default) or "
                   "ax18a (the simulation's AX-18A model: the compliance registers as written, "
                   "PWM duty, the motor; the load register then reports the duty)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rlg_nodes.ros.stop_signals import StopRequest

    # SIGINT and SIGTERM (launchers and test harnesses send both) only set a flag from here
    # on: one that comes while the pty is being set up, or while the path is being printed,
    # waits for the loop instead of skipping the clean-up, and a second one cannot interrupt
    # close() halfway (no link left behind). (A sigwait() here once waited forever: the
    # signal had gone to a numpy thread, which does not block it.)
    stop = StopRequest(second_interrupts=False).install()
    from rlg_nodes.emulators.ax18 import ServoBusEmulator, ServoModel

    try:
        emulator = ServoBusEmulator(args.ids, baud=args.baud,
                                    return_delay_us=args.return_delay_us,
                                    realistic_timing=args.timing, link_path=args.link,
                                    model=ServoModel(law=args.law))
    except ValueError as exc:
        stop.restore()
        print(f"rlg emulate-servos: {exc}", file=sys.stderr)
        return 2
    try:
        emulator.start()
        # the path is printed once the servos answer: a reader may use it at once
        print(emulator.port, flush=True)
        print(f"emulating AX-18A ids {' '.join(map(str, args.ids))} on {emulator.device}; "
              "Ctrl-C to stop", file=sys.stderr, flush=True)
        stop.wait()
    finally:
        emulator.close()
        stop.restore()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command without the rest of `rlg` (python -m rlg_nodes.commands.emulate_servos)."""
    parser = argparse.ArgumentParser(prog="rlg")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["emulate-servos", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
