"""Writing bags: rosbags' MCAP writer with flushes that bound what a killed recorder loses.

- :class:`BagWriter`: rosbags' writer (bag version 9, MCAP storage) plus a
  :meth:`BagWriter.flush` that closes the pending MCAP chunk and syncs it to disk, so a killed
  recorder loses at most one flush period.
- :func:`qos_from_rclpy`: the offered QoS of a topic, as rosbag2 stores it in the metadata.

Times are nanoseconds; sizes bytes.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from pathlib import Path

from .format import BagError, typestore

#: Largest chunk rosbags' MCAP writer builds before closing it itself [bytes].
MAX_CHUNK_BYTES = 2**20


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
        ts = typestore()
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
