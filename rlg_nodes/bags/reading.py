"""Reading bags: messages, what ``ros2 bag info`` shows, and the landing's signals.

- :func:`iter_messages`: every message (topic, type, log time, CDR bytes) in time order.
- :func:`bag_info`: topics, types, counts and time span of a finished bag.
- :func:`read_landing`: the signals of Figures 5-7 from a bag (roll, leg lengths through the
  forward kinematics, joint angles and efforts, level-controller trigger, touchdown), as
  :class:`LandingSignals`.

Times are nanoseconds in the bag and seconds in the signals; angles are radians, lengths
metres, efforts N m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS

from .format import BagError, typestore


def _require_bag(path: Path) -> Path:
    path = Path(path)
    if not path.is_dir():
        raise BagError(f"{path}: not a bag directory (expected a directory with metadata.yaml "
                       "and an .mcap file)")
    if not (path / "metadata.yaml").exists():
        raise BagError(f"{path}: no metadata.yaml, the recorder did not finish this bag; "
                       f"run `rlg bag repair {path}` to recover what was written")
    return path


def iter_messages(path: Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log time [ns], CDR bytes) of every message, in time order."""
    from rosbags.rosbag2 import Reader

    path = _require_bag(path)
    wanted = None if topics is None else set(topics)
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            for conn, t_ns, data in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, t_ns, data
    except BagError:
        raise
    except Exception as exc:  # rosbags' ReaderError and friends
        raise BagError(f"{path}: cannot read bag: {exc}") from exc


@dataclass
class BagInfo:
    """What `ros2 bag info` shows: per topic its type and message count; start and duration."""

    path: Path
    topics: dict[str, tuple[str, int]]
    start_ns: int
    duration_ns: int
    message_count: int
    storage: str
    version: int


def bag_info(path: Path) -> BagInfo:
    """Topics, types, counts and time span of a finished bag (from its metadata and index)."""
    from rosbags.rosbag2 import Reader

    path = _require_bag(path)
    try:
        with Reader(path) as reader:
            topics = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
            start, duration, count = reader.start_time, reader.duration, reader.message_count
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except Exception as exc:
        raise BagError(f"{path}: cannot read bag: {exc}") from exc
    return BagInfo(path, topics, start, duration, count, str(meta["storage_identifier"]),
                   int(meta["version"]))


def _deserialize(data: bytes, msgtype: str):
    return typestore().deserialize_cdr(data, msgtype)


@dataclass
class LandingSignals:
    """A landing read from a bag; times [s] on the clock of the joint_states stamps.

    Times are those of the states, not of their arrival at the recorder (which lags by
    whatever the machine's load makes it): a stamped message (joint_states, imu/data,
    sim/contact/*) is timed by its stamp; an unstamped one (touchdown, level_controller/state,
    sim/roll) by the newest joint_states stamp the recorder had received before it, i.e. when
    it came, on the plant's clock. A bag whose joint_states carry no stamps is timed by its
    log times (the recorder's clock) throughout.

    joint_t (n,), q and effort (n, 4) in JOINT_NAMES order [rad, N m]; leg_length (n, 2)
    vertical hip-to-foot length left/right [m]; roll_t, roll (m,) [rad] with roll_source
    "sim/roll", "imu/data" or "imu/roll"; lc_t, lc_active step samples of the level
    controller's state; touchdown_s the first time `touchdown` was true (None when never).
    What only a simulated graph records (empty where the bag has none, as a prototype's):
    base_t, base_xy (m,) and (m, 2): the base's centre from sim/base_pose in the planar world
    [m] (x right = -y of REP 103's world, y up = its z); contact: per leg (LEGS order) its
    sim/contact/<leg> samples (t, normal, friction), each (k,) [s, N, N], force.z the normal
    and force.x the friction along the ground in the foot's ground frame.
    """

    path: Path
    joint_t: NDArray
    q: NDArray
    effort: NDArray
    leg_length: NDArray
    roll_t: NDArray
    roll: NDArray
    roll_source: str
    lc_t: NDArray
    lc_active: NDArray
    touchdown_s: float | None
    first_contact_s: float | None = None
    counts: dict[str, int] = field(default_factory=dict)
    base_t: NDArray = field(default_factory=lambda: np.zeros(0))
    base_xy: NDArray = field(default_factory=lambda: np.zeros((0, 2)))
    contact: tuple[tuple[NDArray, NDArray, NDArray], ...] = ()


def _roll_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Roll [rad] about x of a unit quaternion (ZYX Euler angles, REP 103)."""
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


def _suffix_match(topic: str, name: str) -> bool:
    return topic == "/" + name or topic.endswith("/" + name)


def _stamp_s(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def read_landing(path: Path, leg=None, roll_source: str = "auto") -> LandingSignals:
    """The signals of Figures 5-7 from the bag at `path`.

    leg: the LegParams of the forward kinematics (default: the package's config);
    roll_source: "sim" (sim/roll, the simulator's true roll), "imu" (the imu/data filter
    quaternion, what the prototype measures; imu/roll in a bag without imu/data) or "auto"
    (sim/roll when recorded, else imu).
    Topics are matched by their contract name under any namespace.
    """
    from rlg_sim.loop.metrics import leg_vertical_length

    if roll_source not in ("auto", "sim", "imu"):
        raise BagError(f"roll source {roll_source!r}: expected auto, sim or imu")
    if leg is None:
        from rlg_sim.params.params import load_params

        leg = load_params().leg
    info = bag_info(path)
    names = {}
    for topic in info.topics:
        for contract in ("joint_states", "sim/roll", "imu/data", "imu/roll", "touchdown",
                         "level_controller/state", "sim/contact/left", "sim/contact/right",
                         "sim/contact_forces", "sim/base_pose"):
            if _suffix_match(topic, contract):
                names[topic] = contract
    if "joint_states" not in names.values():
        raise BagError(f"{path}: no joint_states topic in the bag (topics: "
                       f"{', '.join(sorted(info.topics)) or 'none'}); cannot draw the legs")
    has_sim_roll = "sim/roll" in names.values()
    if roll_source == "auto":
        roll_source = "sim" if has_sim_roll else "imu"
    roll_topic = "sim/roll" if roll_source == "sim" else "imu/data"
    if roll_topic == "imu/data" and roll_topic not in names.values() and (
            "imu/roll" in names.values()):
        roll_topic = "imu/roll"  # the imu_node's roll alone (unstamped Float64)
    if roll_topic not in names.values():
        raise BagError(f"{path}: no {roll_topic} topic in the bag for roll source "
                       f"{roll_source!r}")

    # Each time is kept as (log time, own stamp or None, newest joint_states stamp before it
    # or None) and settled after the loop, once it is known whether joint_states are stamped.
    joint_t: list[tuple] = []
    q_rows: list[list[float]] = []
    e_rows: list[list[float]] = []
    roll_t: list[tuple] = []
    roll: list[float] = []
    lc_t: list[tuple] = []
    lc: list[bool] = []
    td_t: list[tuple] = []
    td: list[bool] = []
    contact: list[tuple] = []
    base_t: list[tuple] = []
    base_xy: list[tuple[float, float]] = []
    forces: dict[str, tuple[list[tuple], list[float], list[float]]] = {
        leg: ([], [], []) for leg in LEGS}
    newest: float | None = None  # the newest joint_states stamp so far
    stamped = True  # every joint_states message carries a stamp
    counts: dict[str, int] = {}
    index = {n: j for j, n in enumerate(JOINT_NAMES)}
    for topic, msgtype, t_ns, data in iter_messages(path, names):
        kind = names[topic]
        counts[kind] = counts.get(kind, 0) + 1
        msg = _deserialize(data, msgtype)
        t = (t_ns * 1e-9, None, newest)  # an unstamped message's
        if kind == "joint_states":
            pos = [math.nan] * 4
            eff = [math.nan] * 4
            for k, name in enumerate(msg.name):
                j = index.get(name)
                if j is None:
                    continue
                if k < len(msg.position):
                    pos[j] = float(msg.position[k])
                if k < len(msg.effort):
                    eff[j] = float(msg.effort[k])
            stamp = _stamp_s(msg.header.stamp)
            stamped = stamped and stamp > 0.0
            newest = stamp
            joint_t.append((t[0], stamp, None))
            q_rows.append(pos)
            e_rows.append(eff)
        elif kind == roll_topic and kind in ("sim/roll", "imu/roll"):  # unstamped Float64
            roll_t.append(t)
            roll.append(float(msg.data))
        elif kind == roll_topic == "imu/data":
            o = msg.orientation
            roll_t.append((t[0], _stamp_s(msg.header.stamp) or None, newest))
            roll.append(_roll_from_quaternion(o.x, o.y, o.z, o.w))
        elif kind == "touchdown":
            td_t.append(t)
            td.append(bool(msg.data))
        elif kind == "level_controller/state":
            labels = [d.label for d in msg.layout.dim]
            values = list(msg.data)
            if "active" in labels and labels.index("active") < len(values):
                lc_t.append(t)
                lc.append(values[labels.index("active")] > 0.5)
        elif kind.startswith("sim/contact/"):
            when_msg = (t[0], _stamp_s(msg.header.stamp) or None, newest)
            if msg.wrench.force.z > 0.0:  # the normal force, stamped with its sim time
                contact.append(when_msg)
            f_t, f_n, f_f = forces[kind.rsplit("/", 1)[1]]
            f_t.append(when_msg)
            f_n.append(float(msg.wrench.force.z))
            f_f.append(float(msg.wrench.force.x))
        elif kind == "sim/base_pose":
            base_t.append((t[0], _stamp_s(msg.header.stamp) or None, newest))
            p = msg.pose.position
            base_xy.append((-float(p.y), float(p.z)))  # REP 103 world -> planar (x right, y up)
        elif kind == "sim/contact_forces" and not contact:  # bags before the stamps
            f = list(msg.data)
            if len(f) >= 3 and (f[0] > 0.0 or f[2] > 0.0):
                contact.append(t)
    if not joint_t:
        raise BagError(f"{path}: joint_states has no messages")
    first = joint_t[0][1]

    def when(entry: tuple) -> float:
        log_t, own, before = entry
        if not stamped:
            return log_t
        if own is not None:
            return own
        return before if before is not None else first  # before any joint_states: the start

    contact_s = min((when(c) for c in contact), default=None)
    q = np.asarray(q_rows, dtype=float)
    effort = np.asarray(e_rows, dtype=float)
    leg_length = leg_vertical_length(q.reshape(-1, 2, 2), leg)
    touchdown_s = next((when(t) for t, v in zip(td_t, td, strict=True) if v), None)
    if not lc_t:  # no controller state recorded: the trigger is the touchdown signal
        lc_t, lc = td_t, td
    return LandingSignals(
        path=Path(path),
        joint_t=np.asarray([when(t) for t in joint_t]),
        q=q,
        effort=effort,
        leg_length=leg_length,
        roll_t=np.asarray([when(t) for t in roll_t]),
        roll=np.asarray(roll),
        roll_source=roll_topic,
        lc_t=np.asarray([when(t) for t in lc_t], dtype=float),
        lc_active=np.asarray(lc, dtype=bool),
        touchdown_s=touchdown_s,
        first_contact_s=contact_s,
        counts=counts,
        base_t=np.asarray([when(t) for t in base_t], dtype=float),
        base_xy=np.asarray(base_xy, dtype=float).reshape(-1, 2),
        contact=tuple((np.asarray([when(t) for t in f_t], dtype=float), np.asarray(f_n),
                       np.asarray(f_f)) for f_t, f_n, f_f in (forces[leg] for leg in LEGS))
        if all(forces[leg][0] for leg in LEGS) else (),
    )
