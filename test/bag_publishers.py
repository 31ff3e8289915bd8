"""Publishers for the recorder's tests and benchmark, run as a separate rclpy process.

    python test/bag_publishers.py landing --slope-deg 12 --rate-hz 200 --duration-s 3
    python test/bag_publishers.py stream --topic joint_states --kind joint_states \
        --rate-hz 1000 --count 2000

`landing` simulates one landing with rlg_sim (the emulated MPU-6050 and Kalman filter in
the loop) and publishes its time series in real time as the node graph's topic contract
(imu/*, joint_states, joint_commands, level_controller/state, touchdown*, sim/*, /clock,
diagnostics), decimated to --rate-hz, never more than WINDOW_ROWS rows ahead of the readers'
acknowledgements; the stamps of a row are its time on the landing's timeline (stamp0_ns in
the JSON line plus its sim time). `stream` publishes --count numbered
messages of one kind at --rate-hz (the number, from --start, is in position[0] of a
JointState, in data of a Float64).
Both wait until every topic has a subscriber, wait for the reliable ones to be acknowledged
at the end, and print one JSON line: messages published per topic and the wall-clock times.
A publisher that cannot do either within --timeout-s exits with status 1 and says why.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

JOINTS = ["left_hip", "left_knee", "right_hip", "right_knee"]
LC_LABELS = ["error_rad", "integral_rad_s", "height_change_m", "left_foot_x_m",
             "left_foot_y_m", "right_foot_x_m", "right_foot_y_m", "active"]
#: A writer keeps every message of a test's stream until acknowledged (KEEP_LAST drops the
#: oldest unacknowledged one when full): deeper than the longest stream (2000).
RELIABLE = QoSProfile(depth=4000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
SENSOR = qos_profile_sensor_data
#: landing: rows sent before the replay waits for every reliable message to be acknowledged.
#: 20 rows are about 320 messages, within what Fast DDS's shared-memory port holds for a
#: reader (512 by default): a recorder that falls behind (a loaded machine) then never has
#: messages dropped on the way, best effort ones lost and reliable ones resent out of order.
WINDOW_ROWS = 20


#: Fast DDS data-writer profile of these publishers (theirs only: the recorder keeps its
#: defaults). A reliable writer hears its readers' acknowledgements only in answer to its
#: heartbeats, by default every 3 s: the wait for them at the end would mostly be that wait.
WRITER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="rlg_bag_test_publisher" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def _use_writer_profile() -> None:
    """WRITER_PROFILE as Fast DDS's default profile file, unless one is set already (read
    when rclpy.init creates the participant)."""
    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return
    fd, path = tempfile.mkstemp(prefix="rlg_bag_publisher_", suffix=".xml")
    with os.fdopen(fd, "w") as f:
        f.write(WRITER_PROFILE)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = path


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


class Publishers:
    """Publishers by topic, with counts, a wait for subscribers and for acknowledgements."""

    def __init__(self, node) -> None:
        self.node = node
        self.pubs: dict = {}
        self.counts: dict[str, int] = {}
        self.reliable: set[str] = set()

    def add(self, topic: str, msg_type, qos: QoSProfile) -> None:
        self.pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        self.counts[topic] = 0
        if qos.reliability == ReliabilityPolicy.RELIABLE:
            self.reliable.add(topic)

    def publish(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)
        self.counts[topic] += 1

    def wait_subscribed(self, timeout_s: float) -> None:
        """Until every writer has matched a reader (polled; exit 1 after timeout_s).

        Our writers' match is enough for bag_recorder's readers: the recorder subscribes to a
        topic only once its graph shows the publisher, i.e. once its participant has
        discovered our writer, and DDS (Fast DDS: EDP::newLocalReaderProxyData) pairs a new
        reader with the writers already discovered when the reader is created, before the
        reader is announced. So by the time our writer learns of the reader, the reader has
        matched the writer, and no message sent from now on is dropped for want of a match.
        """
        deadline = time.monotonic() + timeout_s
        while any(p.get_subscription_count() < 1 for p in self.pubs.values()):
            if time.monotonic() > deadline:
                missing = [t for t, p in self.pubs.items() if p.get_subscription_count() < 1]
                sys.exit(f"no subscriber on {missing} after {timeout_s} s")
            time.sleep(0.02)

    def wait_acked(self, timeout_s: float) -> None:
        """Until every reliable message is acknowledged by every reader (exit 1 after timeout_s):
        a writer that goes away before that takes the unacknowledged ones with it."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        for topic in sorted(self.reliable):
            left = max(deadline - time.monotonic(), 0.0)
            if not self.pubs[topic].wait_for_all_acked(Duration(seconds=left)):
                sys.exit(f"{topic}: not every message acknowledged after {timeout_s} s")


def _pace(start: float, k: int, period: float) -> None:
    delay = start + k * period - time.monotonic()
    if delay > 0:
        time.sleep(delay)


def run_stream(args, node) -> dict:
    kinds = {"joint_states": JointState, "float64": Float64, "bool": Bool,
             "array": Float64MultiArray}
    qos = {"reliable": RELIABLE, "best_effort": BEST_EFFORT, "sensor": SENSOR,
           "latched": LATCHED}[args.qos]
    pubs = Publishers(node)
    pubs.add(args.topic, kinds[args.kind], qos)
    if args.wait_subscribers:
        pubs.wait_subscribed(args.timeout_s)
    period = 1.0 / args.rate_hz
    first = time.time_ns()
    start = time.monotonic()
    payload: list[float] = []
    for k in range(args.count):
        number = float(args.start + k)
        if args.kind == "joint_states":
            msg = JointState(name=JOINTS, position=[number, 0.0, 0.0, 0.0],
                             velocity=[0.0] * 4, effort=[0.0] * 4)
            msg.header.stamp = _stamp(time.time_ns())
        elif args.kind == "float64":
            msg = Float64(data=number)
        elif args.kind == "array":
            payload = payload if k else [0.0] * args.size
            msg = Float64MultiArray(data=payload)
        else:
            msg = Bool(data=True)
        pubs.publish(args.topic, msg)
        _pace(start, k + 1, period)
    last = time.time_ns()
    pubs.wait_acked(args.timeout_s)
    return {"published": pubs.counts, "first_ns": first, "last_ns": last}


def run_landing(args, node) -> dict:
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
    from rlg_sim.loop.landing import run_landing as simulate
    from rlg_sim.model.leg import forward_kinematics
    from rlg_sim.params.params import load_params

    params = load_params().with_overrides({
        "terrain.kind": "slope", "terrain.slope_rad": math.radians(args.slope_deg),
        "scenario.duration_s": args.duration_s})
    sensor = ImuRollSensor(seed=args.seed, **imu_options_from_config(None))
    run = simulate(params, record=True, roll_sensor=sensor)
    s = {k: v[:, 0] if v.ndim > 1 else v for k, v in run.series.items() if k != "t"}
    t = run.series["t"]
    dt = params.control_dt
    step = max(1, int(round(1.0 / (args.rate_hz * dt))))
    g = params.leg.g
    roll_rate = np.gradient(s["roll_measured"], dt)
    qd = np.gradient(s["q"], dt, axis=0)
    acc = np.gradient(np.gradient(s["base"], dt), dt)
    force = acc + 1j * g
    integral = np.cumsum(np.where(s["lc_active"], -s["roll_measured"], 0.0)) * dt
    fx, fy = forward_kinematics(s["q_ref"].reshape(-1, 2, 2), params.leg)
    first_touch = [int(np.argmax(s["normal"][:, j] > 0)) if np.any(s["normal"][:, j] > 0)
                   else None for j in range(2)]
    detect = int(np.argmax(s["lc_active"])) if np.any(s["lc_active"]) else None

    pubs = Publishers(node)
    for topic in ("imu/data_raw", "imu/data"):
        pubs.add(topic, Imu, SENSOR)
    for topic in ("imu/roll", "imu/pitch"):
        pubs.add(topic, Float64, SENSOR)
    pubs.add("joint_states", JointState, RELIABLE)
    pubs.add("joint_commands", JointState, BEST_EFFORT)
    pubs.add("diagnostics", DiagnosticArray, RELIABLE)
    for topic in ("touchdown", "touchdown/left", "touchdown/right"):
        pubs.add(topic, Bool, LATCHED)
    pubs.add("level_controller/state", Float64MultiArray, RELIABLE)
    pubs.add("sim/roll", Float64, RELIABLE)
    pubs.add("sim/base_pose", PoseStamped, RELIABLE)
    for leg in ("left", "right"):
        pubs.add(f"sim/contact/{leg}", WrenchStamped, RELIABLE)
    pubs.add("/clock", Clock, RELIABLE)
    pubs.wait_subscribed(args.timeout_s)
    for topic in ("touchdown", "touchdown/left", "touchdown/right"):
        pubs.publish(topic, Bool(data=False))

    period = step * dt
    start = time.monotonic()
    wall = {"first_ns": time.time_ns()}
    # Stamps put each row on the landing's own timeline, the wall time at the start plus the
    # row's sim time (as sim_plant stamps each state with its sim time): they do not depend
    # on how well the replay keeps to real time on a loaded machine.
    wall["stamp0_ns"] = wall["first_ns"]
    rows = range(0, len(t), step)
    for n, k in enumerate(rows):
        if n and n % WINDOW_ROWS == 0:
            pubs.wait_acked(args.timeout_s)  # never more than a window ahead of the readers
        now = _stamp(wall["stamp0_ns"] + int(round(t[k] * 1e9)))
        pubs.publish("/clock", Clock(clock=_stamp(int(round(t[k] * 1e9)))))
        r = float(s["roll_measured"][k])
        raw = Imu()
        raw.header.stamp, raw.header.frame_id = now, "imu_link"
        c, sn = math.cos(float(s["roll"][k])), math.sin(float(s["roll"][k]))
        f = force[k]
        raw.linear_acceleration.y = float(-f.real * c + f.imag * sn)
        raw.linear_acceleration.z = float(f.real * sn + f.imag * c)
        raw.angular_velocity.x = float(roll_rate[k])
        raw.orientation_covariance[0] = -1.0
        pubs.publish("imu/data_raw", raw)
        imu = Imu(header=raw.header, linear_acceleration=raw.linear_acceleration,
                  angular_velocity=raw.angular_velocity)
        imu.orientation.x, imu.orientation.w = math.sin(r / 2), math.cos(r / 2)
        pubs.publish("imu/data", imu)
        pubs.publish("imu/roll", Float64(data=r))
        pubs.publish("imu/pitch", Float64(data=0.0))
        js = JointState(name=JOINTS, position=s["q"][k].tolist(), velocity=qd[k].tolist(),
                        effort=s["tau"][k].tolist())
        js.header.stamp = now
        pubs.publish("joint_states", js)
        cmd = JointState(name=JOINTS, position=s["q_ref"][k].tolist())
        cmd.header.stamp = now
        pubs.publish("joint_commands", cmd)
        lc = Float64MultiArray(data=[-r, float(integral[k]), float(s["y_inc"][k]),
                                     float(fx[k, 0]), float(fy[k, 0]), float(fx[k, 1]),
                                     float(fy[k, 1]), float(s["lc_active"][k])])
        lc.layout.dim = [MultiArrayDimension(label=name, size=1, stride=1) for name in LC_LABELS]
        pubs.publish("level_controller/state", lc)
        pubs.publish("sim/roll", Float64(data=float(s["roll"][k])))
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = now, "world"
        # world as the topic contract has it (REP 103): the planar x (right) is -y
        pose.pose.position.y = -float(s["base"][k].real)
        pose.pose.position.z = float(s["base"][k].imag)
        half = float(s["roll"][k]) / 2
        pose.pose.orientation.x, pose.pose.orientation.w = math.sin(half), math.cos(half)
        pubs.publish("sim/base_pose", pose)
        # each foot's contact in its ground frame, stamped like every other row message:
        # with the time of the row on the bag's clock (the recorder's)
        for j, leg in enumerate(("left", "right")):
            contact = WrenchStamped()
            contact.header.stamp, contact.header.frame_id = now, f"{leg}_foot_ground"
            contact.wrench.force.x = float(s["friction"][k, j])
            contact.wrench.force.z = float(s["normal"][k, j])
            pubs.publish(f"sim/contact/{leg}", contact)
            if "first_contact_ns" not in wall and contact.wrench.force.z > 0.0:
                wall["first_contact_ns"] = now.sec * 10**9 + now.nanosec
        for j, leg in enumerate(("left", "right")):
            if first_touch[j] is not None and first_touch[j] <= k < first_touch[j] + step:
                pubs.publish(f"touchdown/{leg}", Bool(data=True))
        if detect is not None and detect <= k < detect + step:
            # The unstamped touchdown reaches the readers after this row's joint_states and
            # before the next row's: a reader can time it by the joint_states before it.
            pubs.wait_acked(args.timeout_s)
            wall["touchdown_ns"] = time.time_ns()
            wall["touchdown_row"] = n
            pubs.publish("touchdown", Bool(data=True))
            pubs.wait_acked(args.timeout_s)
        if n % max(1, int(round(1.0 / period))) == 0:
            diag = DiagnosticArray()
            diag.header.stamp = now
            diag.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name="sim_plant",
                                            message="landing replay")]
            pubs.publish("diagnostics", diag)
        _pace(start, n + 1, period)
    wall["last_ns"] = time.time_ns()
    pubs.wait_acked(args.timeout_s)
    return {"published": pubs.counts, **wall, "summary": run.summary()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    la = sub.add_parser("landing")
    la.add_argument("--slope-deg", type=float, default=12.0)
    la.add_argument("--rate-hz", type=float, default=200.0)
    la.add_argument("--duration-s", type=float, default=3.0)
    la.add_argument("--seed", type=int, default=0)
    st = sub.add_parser("stream")
    st.add_argument("--topic", required=True)
    st.add_argument("--kind", choices=("joint_states", "float64", "bool", "array"),
                    required=True)
    st.add_argument("--size", type=int, default=1000, help="doubles per array message")
    st.add_argument("--qos", choices=("reliable", "best_effort", "sensor", "latched"),
                    default="reliable")
    st.add_argument("--rate-hz", type=float, default=100.0)
    st.add_argument("--count", type=int, default=100)
    st.add_argument("--start", type=int, default=0, help="number of the first message")
    st.add_argument("--no-wait", dest="wait_subscribers", action="store_false")
    for p in (la, st):
        p.add_argument("--timeout-s", type=float, default=60.0,
                       help="for the subscribers, and for the acknowledgements at the end")
        p.add_argument("--linger-s", type=float, default=0.0,
                       help="stay alive this long after printing the JSON line (latched "
                       "topics; SIGINT ends it early)")
    args = ap.parse_args()
    _use_writer_profile()
    rclpy.init()
    profile = os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"]
    node = rclpy.create_node("bag_test_publisher")
    try:
        result = run_landing(args, node) if args.mode == "landing" else run_stream(args, node)
        print(json.dumps(result), flush=True)
        time.sleep(args.linger_s)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if os.path.basename(profile).startswith("rlg_bag_publisher_"):
            os.unlink(profile)
    return 0


if __name__ == "__main__":
    sys.exit(main())
