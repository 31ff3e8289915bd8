"""`rlg bag`: look into and repair rosbag2 bags recorded by bag_recorder."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="inspect or repair a recorded bag",
                       description="Inspect or repair rosbag2 bags (MCAP storage).")
    bag_sub = p.add_subparsers(dest="bag_command", metavar="ACTION", required=True)
    info = bag_sub.add_parser("info", help="topics, types, counts and duration of a bag")
    info.add_argument("bag", type=Path, metavar="BAG", help="bag directory")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=run_info)
    rep = bag_sub.add_parser(
        "repair", help="make a bag whose recorder died readable again",
        description="Rewrite BAG (a bag directory without metadata.yaml, left by a killed "
        "recorder or a power loss) from the complete chunks of its MCAP file. The damaged "
        "file is kept as <name>.mcap.damaged unless --discard-damaged.")
    rep.add_argument("bag", type=Path, metavar="BAG", help="bag directory")
    rep.add_argument("--discard-damaged", action="store_true",
                     help="delete the damaged MCAP file after the repair")
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.set_defaults(func=run_repair)


def run_info(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, bag_info

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        print(f"rlg bag info: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({
            "path": str(info.path), "version": info.version, "storage": info.storage,
            "start_ns": info.start_ns, "duration_s": info.duration_ns * 1e-9,
            "message_count": info.message_count,
            "topics": {t: {"type": ty, "count": n} for t, (ty, n) in info.topics.items()}}))
        return 0
    print(f"bag       {info.path} (rosbag2 version {info.version}, {info.storage})")
    print(f"duration  {info.duration_ns * 1e-9:.3f} s, {info.message_count} messages")
    width = max((len(t) for t in info.topics), default=5)
    for topic, (msgtype, count) in sorted(info.topics.items()):
        print(f"  {topic:<{width}}  {count:>8}  {msgtype}")
    return 0


def run_repair(args: argparse.Namespace) -> int:
    from rlg_nodes.bags import BagError, BagWriteError, repair

    try:
        report = repair(args.bag, keep_damaged=not args.discard_damaged)
    except BagError as exc:  # one line; a full disk is 1 (as for bag_recorder), a bad bag 2
        print(f"rlg bag repair: {exc}", file=sys.stderr)
        return 1 if isinstance(exc, BagWriteError) else 2
    total = sum(report.counts.values())
    if args.json:
        print(json.dumps({"path": str(report.path), "counts": report.counts,
                          "message_count": total, "start_ns": report.start_ns,
                          "end_ns": report.end_ns,
                          "damaged_copy": str(report.damaged_copy) if report.damaged_copy
                          else None}))
        return 0
    span = (report.end_ns - report.start_ns) * 1e-9
    print(f"repaired {report.path}: {total} messages on {len(report.counts)} topics, "
          f"{span:.3f} s")
    if report.damaged_copy:
        print(f"damaged file kept as {report.damaged_copy}")
    return 0
