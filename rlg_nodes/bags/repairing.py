"""Repairing bags: recover the complete chunks of a bag whose recorder died.

A bag whose writer died has no ``metadata.yaml`` and no MCAP summary; its complete records
are read with the ``mcap`` library's stream reader (:func:`scan_counts` counts them) and
:func:`repair` rewrites them as a valid bag in place, keeping the damaged file beside it.

Times are nanoseconds.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from .format import BagError, BagWriteError, mcap_path, typestore
from .reading import bag_info
from .writing import BagWriter


@dataclass
class RepairReport:
    """What repair recovered: messages per topic, time span [ns], the damaged file kept."""

    path: Path
    counts: dict[str, int]
    start_ns: int
    end_ns: int
    damaged_copy: Path | None


def _scan(mcap_file: Path):
    """Schemas, channels and messages of the complete records of an MCAP file.

    Reading stops at the first truncated or unreadable record (where the writer died).
    Returns (schemas {id: Schema}, channels {id: Channel}, messages [(channel id, log time
    [ns], bytes)], complete), complete False when the stream ended early.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, object] = {}
    channels: dict[int, object] = {}
    messages: list[tuple[int, int, bytes]] = []
    complete = True
    with mcap_file.open("rb") as fh:
        reader = StreamReader(fh, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except Exception:  # EndOfFile, a torn record or a bad CRC: the writer died there
            complete = False
    return schemas, channels, messages, complete


def scan_counts(mcap_file: Path) -> dict[str, int]:
    """Messages per topic in the complete chunks of an MCAP file (finished or not)."""
    _, channels, messages, _ = _scan(mcap_file)
    counts = {ch.topic: 0 for ch in channels.values()}
    for cid, _, _ in messages:
        if cid in channels:
            counts[channels[cid].topic] += 1
    return counts


def repair(bag: Path, keep_damaged: bool = True) -> RepairReport:
    """Rewrite the bag at `bag` (a directory whose recorder died) as a valid bag, in place.

    Every message of the complete chunks is kept, with its topic, type, definition and QoS;
    the damaged MCAP file is kept beside it as ``<name>.mcap.damaged`` (keep_damaged) so
    nothing is destroyed. A bag that opens already is left alone (BagError says so).
    A write the filesystem refuses (a full disk) raises BagError naming the cause and where;
    the bag is then as it was and the temporary copy (``.<name>.repair`` beside it) removed.
    """
    from rosbags.rosbag2.metadata import parse_qos

    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    if (bag / "metadata.yaml").exists():
        try:
            bag_info(bag)
        except BagError:
            pass
        else:
            raise BagError(f"{bag}: the bag is complete (metadata.yaml present and readable); "
                           "nothing to repair")
    files = sorted(p for p in bag.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{bag}: expected one .mcap file to repair, found "
                       f"{len(files)} ({', '.join(p.name for p in files) or 'none'})")
    src = files[0]
    schemas, channels, messages, _ = _scan(src)
    if not channels:
        raise BagError(f"{src}: no complete chunk with a channel in it; nothing to recover")

    # The copy is written beside the bag (same filesystem: the swap is renames) and only
    # swapped in once complete; a write that fails leaves the bag as it was and no copy.
    tmp_parent = bag.parent / f".{bag.name}.repair"
    new = tmp_parent / bag.name
    try:
        if tmp_parent.exists():
            shutil.rmtree(tmp_parent)
        tmp_parent.mkdir()
        counts = _write_copy(new, schemas, channels, messages, parse_qos)
    except (OSError, BagError) as exc:
        shutil.rmtree(tmp_parent, ignore_errors=True)
        cause = exc if isinstance(exc, OSError) else exc.__cause__
        if not isinstance(cause, OSError):
            raise
        raise BagWriteError(write_failure(bag, f"write the repaired copy in {tmp_parent}",
                                          cause, tmp_parent.parent,
                                          src.stat().st_size)) from exc
    try:
        damaged = _swap_in(bag, src, new)
    except OSError as exc:
        shutil.rmtree(tmp_parent, ignore_errors=True)
        raise BagWriteError(write_failure(bag, f"move the repaired copy into {bag}", exc,
                                          bag)) from exc
    shutil.rmtree(tmp_parent, ignore_errors=True)
    if not keep_damaged:
        damaged.unlink()
    times = [m[1] for m in messages]
    return RepairReport(bag, counts, min(times, default=0), max(times, default=0),
                        damaged if keep_damaged else None)


def _write_copy(new: Path, schemas: dict, channels: dict, messages: list,
                parse_qos) -> dict[str, int]:
    """Write the recovered records as a complete bag at `new`; {topic: messages written}.
    OSError (or BagError from opening) when the filesystem refuses a write."""
    writer = BagWriter(new, fsync=True)
    writer.open()
    try:
        conns = {}
        ts = typestore()
        for cid, ch in sorted(channels.items()):
            schema = schemas.get(ch.schema_id)
            msgtype = schema.name if schema is not None else ""
            qos_text = ch.metadata.get("offered_qos_profiles", "")
            try:
                qos = parse_qos(qos_text) if qos_text else []
            except Exception:
                qos = []
            if msgtype not in ts.fielddefs and schema is not None:
                _register_schema(ts, msgtype, schema.data.decode())
            conns[cid] = writer.add_topic(ch.topic, msgtype, qos)
        messages.sort(key=lambda m: m[1])
        for cid, t_ns, data in messages:
            if cid in conns:
                writer.write(conns[cid], t_ns, data)
        writer.close()
    except BaseException:
        writer.abandon()  # close the file before the copy is removed
        raise
    return dict(writer.counts)


def _swap_in(bag: Path, src: Path, new: Path) -> Path:
    """Put the complete copy at `new` in place of the bag's damaged file `src`, which is kept
    as ``<name>.mcap.damaged`` (returned). Renames only; if one fails the bag is put back as
    it was (OSError)."""
    damaged = src.with_name(src.name + ".damaged")
    os.replace(src, damaged)
    placed = False
    try:
        os.replace(mcap_path(new), mcap_path(bag))
        placed = True
        os.replace(new / "metadata.yaml", bag / "metadata.yaml")  # last: it makes it a bag
    except OSError:
        with contextlib.suppress(OSError):
            if placed and mcap_path(bag) != src:
                mcap_path(bag).unlink()
            os.replace(damaged, src)
        raise
    return damaged


def write_failure(bag: Path, doing: str, exc: OSError, filesystem: Path,
                  needed_bytes: int | None = None) -> str:
    """One line: the repair of `bag` could not do `doing` ("write the repaired copy in
    DIR"), the cause in words (for a full disk with the space free on `filesystem` and the
    bytes needed), and that nothing was changed."""
    cause = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        free = shutil.disk_usage(filesystem).free
        need = "" if needed_bytes is None else f"the copy needs about {needed_bytes / 1e6:.1f} MB, "
        cause += f" ({need}{free / 1e6:.1f} MB free on the filesystem of {filesystem})"
    return (f"{bag}: cannot {doing}: {cause}; nothing was changed (the bag is as it was, no "
            "partial copy left)")


def _register_schema(ts, msgtype: str, text: str) -> None:
    """Teach the type store a type from a bag's ros2msg schema (with its dependencies)."""
    from rosbags.typesys import get_types_from_msg

    parts = text.split("\n" + "=" * 80 + "\n")
    types = get_types_from_msg(parts[0], msgtype)
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        if head.startswith("MSG: "):
            name = head[5:].strip()
            if "/msg/" not in name:
                pkg, _, base = name.partition("/")
                name = f"{pkg}/msg/{base}"
            types.update(get_types_from_msg(body, name))
    ts.register(types)
