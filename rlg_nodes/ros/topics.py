"""What the nodes that talk over a topic must agree on beyond its type: the QoS of the latched
and the per-sample touchdown topics and the layout of touchdown/state (the detector publishes
them, the level controller and the monitors subscribe)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: Reliable + transient local: the touchdown state is latched for subscribers that join late.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: touchdown/state (std_msgs/Float64MultiArray, one per accepted joint_states): the stamp of
#: the joint_states it has processed (sec, nanosec, exact in doubles) and the state after it.
TOUCHDOWN_STATE_LABELS = ("stamp_sec", "stamp_nanosec", "touchdown", "left_contact",
                          "right_contact")
#: touchdown/state's QoS: every sample, in order (the level controller may wait for one).
STATE_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
