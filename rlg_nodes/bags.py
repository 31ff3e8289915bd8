"""rosbag2 bags of landing tests, without ROS: writing, reading, repairing, comparing.

A bag is a rosbag2 directory (``metadata.yaml`` version 9 plus one MCAP file, the layout ROS 2
Jazzy writes), written and read with the ``rosbags`` library; a bag whose writer died (no
``metadata.yaml``, no MCAP summary) is recovered with the ``mcap`` library's stream reader.

- :class:`BagWriter`: rosbags' writer plus a :meth:`BagWriter.flush` that closes the pending
  MCAP chunk and syncs it to disk, so a killed recorder loses at most one flush period.
- :func:`read_landing`: the signals of Figures 5-7 from a bag (roll, leg lengths through the
  forward kinematics, joint angles and efforts, level-controller trigger, touchdown).
- :func:`compare`: two landings aligned at touchdown, per signal RMS and peak difference, lag
  by cross-correlation and the settle time of each.
- :func:`repair`: rewrite a valid bag from the complete chunks of a damaged one.

Times are nanoseconds in the bag and seconds in the signals; angles are radians, lengths
metres, efforts N m.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import shutil
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from rlg_sim.figures import Trace
from rlg_sim.plant import JOINT_NAMES, LEGS

#: Largest chunk rosbags' MCAP writer builds before closing it itself [bytes].
MAX_CHUNK_BYTES = 2**20

#: |roll| at or below this counts as level [rad] (rlg sim's definition, 1 degree).
LEVEL_TOLERANCE_RAD = math.radians(1.0)


class BagError(RuntimeError):
    """A bag cannot be written, read or repaired; the message names the bag and the reason."""


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def mcap_path(bag: Path) -> Path:
    """The MCAP file a rosbags writer creates in bag directory `bag`: ``bag/<name>.mcap``."""
    return bag / f"{bag.name}.mcap"


# -- writing ------------------------------------------------------------------------------------
def _flushing_storage(chunk_bytes: int, fsync: bool):
    """rosbags' MCAP storage with a smaller chunk size and a flush() that ends the chunk."""
    from rosbags.rosbag2.storage_mcap import McapWriter

    class FlushingMcapWriter(McapWriter):
        def write(self, connection, timestamp: int, data) -> None:
            super().write(connection, timestamp, data)
            if self.chunk.bio.tell() > chunk_bytes:
                self.close_chunk()

        def flush(self) -> None:
            # A chunk with only schema/channel records waits for its first message: chunk
            # start/end times are only meaningful with messages in it.
            if self.chunk.msgs:
                self.close_chunk()
            self.bio.flush()
            if fsync:
                os.fsync(self.bio.fileno())

        def abandon(self) -> None:
            # After a write error: close the file as it is (readable up to the last complete
            # chunk; `repair` makes it a bag again). No summary, no metadata.yaml.
            with contextlib.suppress(OSError):
                self.bio.close()

    return FlushingMcapWriter


class BagWriter:
    """A rosbag2 bag being recorded: rosbags' Writer (version 9, MCAP) with periodic flushes.

    `path` is the bag directory; it must not exist (an existing bag is never touched).
    compression "zstd" compresses each chunk (MCAP chunk compression, as ``ros2 bag record
    --storage-preset-profile zstd_fast`` does); chunk_bytes bounds a chunk's size; fsync makes
    each flush durable against power loss, not only against a killed process.
    """

    def __init__(self, path: Path, *, compression: str = "none",
                 chunk_bytes: int = MAX_CHUNK_BYTES, fsync: bool = True) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        if compression not in ("none", "zstd"):
            raise BagError(f"compression {compression!r}: expected 'none' or 'zstd'")
        if not 1024 <= chunk_bytes <= MAX_CHUNK_BYTES:
            raise BagError(f"chunk size {chunk_bytes} bytes: expected 1024 to {MAX_CHUNK_BYTES}")
        self.path = Path(path)
        storage = _flushing_storage(chunk_bytes, fsync)

        class _Writer(Writer):
            STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: storage}

        if self.path.exists():
            raise BagError(f"{self.path} exists already: a bag is never overwritten or appended "
                           "to; choose another bag name")
        self._writer = _Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            from rosbags.rosbag2 import CompressionFormat, CompressionMode

            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.counts: dict[str, int] = {}
        self._open = False

    def open(self) -> None:
        """Create the directory and the MCAP file; BagError says why when it cannot."""
        parent = self.path.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._writer.open()
        except OSError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc.strerror or exc} "
                           f"(need a writable directory {parent})") from exc
        except Exception as exc:  # rosbags' WriterError (directory appeared meanwhile)
            raise BagError(f"cannot create bag {self.path}: {exc}") from exc
        self._open = True

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence = ()):
        """Register `topic` of `msgtype` ("sensor_msgs/msg/Imu"); returns the connection.

        The message definition and RIHS01 type hash come from the Jazzy type store (the same
        hashes rclpy reports); a type it does not know raises BagError.
        """
        ts = _typestore()
        if msgtype not in ts.fielddefs:
            raise BagError(f"topic {topic}: message type {msgtype} is unknown to the ROS 2 "
                           "Jazzy type store, cannot write its definition")
        conn = self._writer.add_connection(topic, msgtype, typestore=ts,
                                           offered_qos_profiles=list(offered_qos))
        self.counts.setdefault(topic, 0)
        return conn

    def write(self, connection, t_ns: int, data: bytes | memoryview) -> None:
        """Append one CDR-serialized message received at t_ns [ns]; OSError on a write error."""
        self._writer.write(connection, t_ns, data)
        self.counts[connection.topic] += 1

    def flush(self) -> None:
        """End the pending chunk and push it to disk (fsync if asked); OSError on failure."""
        if self._open and self._writer.storage is not None:
            self._writer.storage.flush()

    def close(self) -> None:
        """Finish the MCAP file (summary, index) and write metadata.yaml."""
        if self._open and self._writer.storage is not None:
            self._writer.close()
        self._open = False

    def abandon(self) -> None:
        """Stop after a write error without finishing: the file stays repairable."""
        storage = self._writer.storage if self._writer is not None else None
        if storage is not None:
            storage.abandon()
            self._writer.storage = None
        self._open = False


def qos_from_rclpy(profile) -> object:
    """A rosbags Qos from an rclpy QoSProfile (the enum values are the rmw ones in both)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def time(d) -> QosTime:
        ns = int(d.nanoseconds)
        if ns >= 2**63 - 1 or ns < 0:  # rmw's "infinite", as rosbag2 writes it
            return QosTime(2147483647, 4294967295)
        return QosTime(ns // 10**9, ns % 10**9)

    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        time(profile.deadline),
        time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


# -- reading ------------------------------------------------------------------------------------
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
    return _typestore().deserialize_cdr(data, msgtype)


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
    "sim/roll" or "imu/data"; lc_t, lc_active step samples of the level controller's state;
    touchdown_s the first time `touchdown` was true (None when never).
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
    quaternion, what the prototype measures) or "auto" (sim/roll when recorded, else imu).
    Topics are matched by their contract name under any namespace.
    """
    from rlg_sim.leg import forward_kinematics

    if roll_source not in ("auto", "sim", "imu"):
        raise BagError(f"roll source {roll_source!r}: expected auto, sim or imu")
    if leg is None:
        from rlg_sim.params import load_params

        leg = load_params().leg
    info = bag_info(path)
    names = {}
    for topic in info.topics:
        for contract in ("joint_states", "sim/roll", "imu/data", "touchdown",
                         "level_controller/state", "sim/contact/left", "sim/contact/right",
                         "sim/contact_forces"):
            if _suffix_match(topic, contract):
                names[topic] = contract
    if "joint_states" not in names.values():
        raise BagError(f"{path}: no joint_states topic in the bag (topics: "
                       f"{', '.join(sorted(info.topics)) or 'none'}); cannot draw the legs")
    has_sim_roll = "sim/roll" in names.values()
    if roll_source == "auto":
        roll_source = "sim" if has_sim_roll else "imu"
    roll_topic = "sim/roll" if roll_source == "sim" else "imu/data"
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
        elif kind == roll_topic == "sim/roll":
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
            if msg.wrench.force.z > 0.0:  # the normal force, stamped with its sim time
                contact.append((t[0], _stamp_s(msg.header.stamp) or None, newest))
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
    _, y = forward_kinematics(q.reshape(-1, 2, 2), leg)
    leg_length = -np.asarray(y)  # vertical length: -y of eq. 8 in each hip frame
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
    )


def _step_at(t: NDArray, event_t: NDArray, event_v: NDArray) -> NDArray:
    """Value of a step signal (last event at or before each t; False before the first)."""
    if len(event_t) == 0:
        return np.zeros(len(t), dtype=bool)
    k = np.searchsorted(event_t, t, side="right") - 1
    return np.where(k >= 0, event_v[np.clip(k, 0, None)], False)


def to_trace(sig: LandingSignals, label: str, align: bool = True) -> Trace:
    """The Trace of Figures 5-7 on the joint_states times, roll interpolated onto them.

    align=True shifts time so that touchdown is at 0 s (a bag without a touchdown cannot be
    aligned: BagError).
    """
    t0 = 0.0
    if align:
        if sig.touchdown_s is None:
            raise BagError(f"{sig.path}: touchdown never became true in the bag, cannot "
                           "align it at touchdown")
        t0 = sig.touchdown_s
    t = sig.joint_t
    roll = np.interp(t, sig.roll_t, sig.roll) if len(sig.roll_t) else np.full(len(t), np.nan)
    lc = _step_at(t, sig.lc_t, sig.lc_active)
    return Trace(
        label=label,
        t=t - t0,
        roll=roll,
        leg_length=sig.leg_length,
        q=sig.q,
        tau=sig.effort,
        lc_active=lc,
        touchdown_s=None if sig.touchdown_s is None else sig.touchdown_s - t0,
    )


# -- comparison ---------------------------------------------------------------------------------
#: Signals compared: name, unit, how to take it from a Trace.
SIGNALS: tuple[tuple[str, str], ...] = (
    ("roll", "rad"),
    ("left_leg_length", "m"),
    ("right_leg_length", "m"),
    *((f"{name}_position", "rad") for name in JOINT_NAMES),
    *((f"{name}_effort", "N m") for name in JOINT_NAMES),
)


def _signal(tr: Trace, name: str) -> NDArray:
    if name == "roll":
        return tr.roll
    for j, leg in enumerate(LEGS):
        if name == f"{leg}_leg_length":
            return tr.leg_length[:, j]
    for j, joint in enumerate(JOINT_NAMES):
        if name == f"{joint}_position":
            return tr.q[:, j]
        if name == f"{joint}_effort":
            return tr.tau[:, j]
    raise KeyError(name)


def settle_time(t: NDArray, x: NDArray, band: float, target: float | None = None) -> float | None:
    """Time [s] from t = 0 after which |x - target| stays within band to the end.

    target defaults to the final value (mean of the last 5 % of samples); None when the
    signal is outside the band at the end. t is touchdown-aligned: settle before 0 counts 0.
    """
    if len(t) == 0:
        return None
    if target is None:
        target = float(np.mean(x[-max(1, len(x) // 20):]))
    outside = np.abs(x - target) > band
    if outside[-1]:
        return None
    idx = np.nonzero(outside)[0]
    if len(idx) == 0:
        return 0.0
    return max(float(t[idx[-1] + 1]), 0.0) if idx[-1] + 1 < len(t) else None


def lag_by_xcorr(a: NDArray, b: NDArray, dt: float, max_lag_s: float) -> float:
    """Delay [s] of b behind a that maximises their correlation (positive: b later).

    a and b are sampled at the same dt [s]. For each lag the correlation coefficient of the
    overlapping parts is taken (normalised, so a step-like signal is not pulled toward lag 0
    by the longer overlap there, and a constant offset does not count). 0 when either signal
    is constant.
    """
    n = len(a)
    max_k = min(int(round(max_lag_s / dt)), n // 2)
    if n < 4 or np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return 0.0
    best_k, best = 0, -np.inf
    for k in range(-max_k, max_k + 1):
        x, y = (a[: n - k], b[k:]) if k >= 0 else (a[-k:], b[: n + k])
        x = x - x.mean()
        y = y - y.mean()
        den = math.sqrt(float(x @ x) * float(y @ y))
        r = float(x @ y) / den if den > 0.0 else -np.inf
        if r > best + 1e-12 or (abs(r - best) <= 1e-12 and abs(k) < abs(best_k)):
            best_k, best = k, r
    return float(best_k * dt)


def compare(a: Trace, b: Trace, *, dt: float = 0.001, pre_s: float = 0.2,
            max_lag_s: float = 0.3) -> dict:
    """Compare landing b against landing a, both aligned at touchdown (t = 0).

    On a common grid of step dt [s] from -pre_s to the shorter landing's end, per signal in
    SI units (rad, m, N m): rms_diff and peak_diff (of b - a, after touchdown), lag_s (b
    behind a, by correlation over the whole window within +-max_lag_s; positive: b reacts
    later), and for each landing its
    excursion (largest |x - x(0)| after touchdown), change (final minus touchdown value) and
    settle_s (roll: until |roll| <= 1 degree to the end; others: until within 5 % of the
    excursion of the final value). "verdicts" says the differences in words.
    """
    start = max(a.t[0], b.t[0], -pre_s)
    end = min(a.t[-1], b.t[-1])
    if end <= max(start, 0.0) + 10 * dt:
        raise BagError(f"the landings overlap only from {start:.3f} s to {end:.3f} s around "
                       "touchdown: too short to compare")
    grid = np.arange(start, end, dt)
    after = grid >= 0.0
    out: dict = {"labels": [a.label, b.label], "window_s": [float(start), float(end)],
                 "dt_s": dt, "signals": {}}
    for name, unit in SIGNALS:
        xa = np.interp(grid, a.t, _signal(a, name))
        xb = np.interp(grid, b.t, _signal(b, name))
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(xb))):
            continue
        d = xb - xa
        entry = {"unit": unit,
                 "rms_diff": float(np.sqrt(np.mean(d[after] ** 2))),
                 "peak_diff": float(d[after][np.argmax(np.abs(d[after]))]),
                 "lag_s": lag_by_xcorr(xa, xb, dt, max_lag_s)}
        for key, x in (("a", xa), ("b", xb)):
            x0 = float(np.interp(0.0, grid, x))
            exc = float(np.max(np.abs(x[after] - x0)))
            if name == "roll":
                settle = settle_time(grid[after], x[after], LEVEL_TOLERANCE_RAD, target=0.0)
            else:
                settle = settle_time(grid[after], x[after], max(0.05 * exc, 1e-9))
            entry[key] = {"at_touchdown": x0, "final": float(x[-1]),
                          "change": float(x[-1] - x0), "excursion": exc, "settle_s": settle}
        out["signals"][name] = entry
    out["verdicts"] = _verdicts(out)
    return out


def _verdicts(c: dict) -> list[str]:
    """The paper's questions answered from a comparison: who reacts slower, which leg moves."""
    la, lb = c["labels"]
    s = c["signals"]
    lines = []
    if "roll" in s:
        r = s["roll"]
        lag = r["lag_s"]
        if abs(lag) >= c["dt_s"]:
            slow, fast = (lb, la) if lag > 0 else (la, lb)
            lines.append(f"{slow} reacts slower than {fast}: its roll lags by "
                         f"{1000 * abs(lag):.0f} ms (cross-correlation)")
        else:
            lines.append(f"{la} and {lb} react at the same time (roll lag under "
                         f"{1000 * c['dt_s']:.0f} ms)")
        sa, sb = r["a"]["settle_s"], r["b"]["settle_s"]
        fmt = lambda x: "never" if x is None else f"{x:.3f} s"  # noqa: E731
        lines.append(f"levelled within 1 deg after touchdown: {la} {fmt(sa)}, {lb} {fmt(sb)}; "
                     f"peak roll {math.degrees(r['a']['excursion']):.2f} vs "
                     f"{math.degrees(r['b']['excursion']):.2f} deg")
    for leg in LEGS:
        key = f"{leg}_leg_length"
        if key in s:
            ea, eb = s[key]["a"]["excursion"], s[key]["b"]["excursion"]
            more = lb if eb > ea else la
            lines.append(f"the {leg} leg moves more in {more}: {1000 * ea:.1f} mm ({la}) vs "
                         f"{1000 * eb:.1f} mm ({lb}), height change "
                         f"{1000 * s[key]['a']['change']:+.1f} vs "
                         f"{1000 * s[key]['b']['change']:+.1f} mm")
    return lines


# -- repair -------------------------------------------------------------------------------------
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

    tmp_parent = bag.parent / f".{bag.name}.repair"
    if tmp_parent.exists():
        shutil.rmtree(tmp_parent)
    tmp_parent.mkdir()
    new = tmp_parent / bag.name
    writer = BagWriter(new, fsync=True)
    writer.open()
    conns = {}
    ts = _typestore()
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

    damaged = None
    if keep_damaged:
        damaged = src.with_name(src.name + ".damaged")
        os.replace(src, damaged)
    else:
        src.unlink()
    os.replace(mcap_path(new), mcap_path(bag))
    os.replace(new / "metadata.yaml", bag / "metadata.yaml")
    shutil.rmtree(tmp_parent)
    times = [m[1] for m in messages]
    return RepairReport(bag, dict(writer.counts), min(times, default=0), max(times, default=0),
                        damaged)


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


def disk_error(exc: OSError) -> bool:
    """True for the errors of a full disk or a file-size limit (not a programming error)."""
    return exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)
