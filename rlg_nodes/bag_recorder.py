"""bag_recorder: records the gear's topics into a rosbag2 bag (MCAP storage, metadata v9).

Subscribes to the configured topics as serialized (CDR) messages, so nothing is decoded on the
way to disk, and writes them with rlg_nodes.bags.BagWriter (rosbags). Topics that appear later
are picked up by a periodic graph query; each subscription takes the QoS its publishers offer
(all reliable -> reliable, else best effort; all transient local -> transient local, so the
latched `touchdown` is recorded even when it was published before the recorder started).

Crash safety: every `flush_period_s` the pending MCAP chunk is closed and synced to disk, so a
SIGKILL or power loss loses at most that much (`rlg bag repair BAG` then rewrites the bag from
the complete chunks). SIGINT / SIGTERM finish the bag (summary and metadata.yaml). A bag path
that exists is refused (an existing bag is never touched); an unwritable directory stops the
node at start-up with the reason; a write error while recording (disk full) stops the
recording with a clear error and exit status 1, leaving a repairable bag.

Message times in the bag are reception times on the node's clock (sim time when
use_sim_time is true), as `ros2 bag record` writes them.

With ``write_tf`` (the default) the bag also gets ``/tf`` (tf2_msgs/msg/TFMessage, which
rclpy from PyPI lacks but rosbags' type store has): one message per gear_visualizer tick,
built from the ``gear/transforms`` it records (rlg_nodes.bags.TfBuilder), timed when the
tick's last transform arrived. With ``robot_description`` (transient local, so it is
recorded whenever the recorder joins) Foxglove's 3D panel then animates the gear from the
bag. Not when ``/tf`` itself is among the topics (a full ROS install's robot_state_publisher
publishes it): that one is recorded as it is.
"""

from __future__ import annotations

import time
from datetime import datetime
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rlg_nodes.bags import TF_TOPIC, TF_TYPE, BagError, BagWriter, TfBuilder, qos_from_rclpy
from rlg_nodes.ros.node_params import DEFAULT_BAG_TOPICS, node_params
from rlg_nodes.ros.ros_util import StartupError, declare_parameters, run_node

#: The topic contract of the node graph (relative names) plus /clock and the truth.
DEFAULT_TOPICS = DEFAULT_BAG_TOPICS

#: The node's name (its logger's too, also for a start-up failure before it exists).
NODE_NAME = "bag_recorder"
PARAMS = node_params(NODE_NAME)
#: The visualizer's transforms, from which /tf is built (relative: in the node's namespace).
TRANSFORMS_TOPIC = "gear/transforms"
#: /tf's QoS in the bag's metadata: tf2's broadcaster's (reliable, volatile, depth 100).
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def subscription_qos(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """QoS that receives from every publisher in `offered` (rosbag2's adaptive choice)."""
    reliable = bool(offered) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class BagRecorder(Node):
    """Records the configured topics into one bag; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self.cfg = declare_parameters(self, PARAMS, self._on_change)
        name = self.cfg["bag_name"] or datetime.now().strftime("rlg_%Y%m%d-%H%M%S")
        self.bag_path = Path(self.cfg["output_dir"]).expanduser() / name
        try:
            self.writer = BagWriter(self.bag_path, compression=self.cfg["compression"],
                                    chunk_bytes=self.cfg["chunk_size_bytes"],
                                    fsync=self.cfg["fsync"])
            self.writer.open()
        except BagError as exc:
            raise StartupError(str(exc)) from exc
        self.exit_status = 0
        self._failed = False
        self._wanted = {self.resolve_topic_name(t) for t in self.cfg["topics"]}
        # /tf from the visualizer's transforms, unless /tf itself is recorded
        self._tf_source = (self.resolve_topic_name(TRANSFORMS_TOPIC)
                           if self.cfg["write_tf"] and TF_TOPIC not in self._wanted else None)
        self._tf: TfBuilder | None = None
        self._tf_conn = None
        self._last_ns = 0
        self._subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        # Discovery and flushing run on the wall clock: on sim time a paused /clock would stop
        # them, and a launcher waits for the recorder's subscriptions before it starts the clock.
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery = self.create_timer(self.cfg["discovery_period_s"], self._discover,
                                            clock=self._wall)
        self._flush_timer = self.create_timer(self.cfg["flush_period_s"], self._flush,
                                              clock=self._wall)
        self.get_logger().info(f"recording {len(self._wanted)} topics into {self.bag_path}")
        self._discover()

    # -- parameters -------------------------------------------------------------------------
    def _on_change(self, update: dict) -> str | None:
        if "flush_period_s" in update:
            self.cfg["flush_period_s"] = update["flush_period_s"]
            self._flush_timer.cancel()
            self.destroy_timer(self._flush_timer)
            self._flush_timer = self.create_timer(update["flush_period_s"], self._flush,
                                                  clock=self._wall)
        return None

    # -- graph ------------------------------------------------------------------------------
    def _discover(self) -> None:
        if self._failed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._wanted or topic in self._subs or topic in self._skipped:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:  # only subscribers so far: the QoS to use is not known yet
                continue
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; "
                                          f"recording {types[0]}")
            self._subscribe(topic, types[0], [i.qos_profile for i in infos])

    def _subscribe(self, topic: str, msgtype: str, offered: list[QoSProfile]) -> None:
        try:
            conn = self.writer.add_topic(topic, msgtype, [qos_from_rclpy(p) for p in offered])
        except BagError as exc:
            self.get_logger().error(f"not recording {topic}: {exc}")
            self._skipped.add(topic)
            return
        except OSError as exc:
            self._fail(exc)
            return
        try:
            msg_class = _import_type(msgtype)
        except (ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"not recording {topic}: cannot import {msgtype}: {exc}")
            self._skipped.add(topic)
            return
        qos = subscription_qos(offered, self.cfg["queue_depth"])
        clock = self.get_clock()
        write = self.writer.write
        tf = self._tf_builder() if topic == self._tf_source else None

        def on_message(data: bytes) -> None:
            if self._failed:
                return
            try:
                t_ns = clock.now().nanoseconds
                write(conn, t_ns, data)
                if tf is not None:
                    self._last_ns = t_ns
                    for message in tf.add(data):
                        write(self._tf_conn, t_ns, message)
            except OSError as exc:
                self._fail(exc)

        self._subs[topic] = self.create_subscription(msg_class, topic, on_message, qos, raw=True)
        self.get_logger().info(
            f"recording {topic} ({msgtype}, {qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()})")

    def _tf_builder(self) -> TfBuilder | None:
        """The /tf connection and its builder (None when the bag cannot take /tf)."""
        try:
            self._tf_conn = self.writer.add_topic(TF_TOPIC, TF_TYPE, [qos_from_rclpy(TF_QOS)])
        except BagError as exc:
            self.get_logger().error(f"not writing {TF_TOPIC}: {exc}")
            return None
        except OSError as exc:
            self._fail(exc)
            return None
        self._tf = TfBuilder()
        self.get_logger().info(f"writing {TF_TOPIC} ({TF_TYPE}) from {self._tf_source}")
        return self._tf

    # -- disk -------------------------------------------------------------------------------
    def _flush(self) -> None:
        if self._failed:
            return
        try:
            self.writer.flush()
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """A write failed (disk full, file too large, I/O error): stop recording, exit 1."""
        if self._failed:
            return
        self._failed = True
        self.exit_status = 1
        self.writer.abandon()
        self.get_logger().fatal(
            f"cannot write bag {self.bag_path}: {exc.strerror or exc}; recording stopped. "
            f"The bag holds the messages up to the last flushed chunk: run "
            f"`rlg bag repair {self.bag_path}` to make it readable")
        for sub in self._subs.values():
            self.destroy_subscription(sub)
        self._subs.clear()
        rclpy.try_shutdown(context=self.context)  # ends spin(); main() returns exit_status

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self.writer.counts)

    def destroy_node(self) -> None:
        # After SIGINT the context is shut down: log without the node's /rosout publisher.
        log = rclpy.logging.get_logger("bag_recorder.finish")
        if not self._failed:
            started = time.monotonic()
            try:
                if self._tf is not None:  # the last tick's transforms
                    for message in self._tf.flush():
                        self.writer.write(self._tf_conn, self._last_ns, message)
                self.writer.close()
            except OSError as exc:
                self._failed = True
                self.exit_status = 1
                self.writer.abandon()
                log.fatal(f"cannot finish bag {self.bag_path}: "
                                        f"{exc.strerror or exc}; run `rlg bag repair "
                                        f"{self.bag_path}`")
            else:
                total = sum(self.writer.counts.values())
                log.info(
                    f"bag {self.bag_path} finished: {total} messages on "
                    f"{len(self.writer.counts)} topics ({time.monotonic() - started:.2f} s)")
        super().destroy_node()


def _import_type(msgtype: str):
    """The rclpy message class of "pkg/msg/Name" (rosidl_runtime_py is not on PyPI)."""
    import importlib

    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def main(args: list[str] | None = None) -> int:
    holder: dict[str, BagRecorder] = {}

    def make() -> BagRecorder:
        holder["node"] = BagRecorder()
        return holder["node"]

    status = run_node(make, args, name=NODE_NAME)
    node = holder.get("node")
    return status or (node.exit_status if node is not None else 0)


if __name__ == "__main__":
    import sys

    sys.exit(main())
