"""The same detector and controller against the real servo_bridge on the simulator's servos.

sim_plant exposes its servos as emulated AX-18As on a pty (servo_interface: pty); the real
servo_bridge talks Protocol 1.0 to them through dynamixel_sdk, publishes joint_states from
the load registers and forwards joint_commands as goal positions.

Sim time is read from the stamps of sim/base_pose (the plant's truth, stamped with the sim
time of its state), never from message counts or wall time: a loaded machine that drops or
delays messages only makes the test slower.
"""

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nodeproc import Client, start, stop
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim import load_params
from rlg_sim.loop.metrics import leg_vertical_length

P = load_params()


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def roll_of(pose: PoseStamped) -> float:
    """Roll [rad] of the base: sim_plant's orientation is a rotation about x alone."""
    q = pose.pose.orientation
    return 2.0 * math.atan2(q.x, q.w)


@pytest.mark.parametrize("servo_model", ["pid", "ax18a"])
def test_landing_through_servo_bridge_on_the_emulated_servos(ros_env, tmp_path, servo_model):
    """With ax18a the plant runs the AX-18A law on the registers the bridge wrote (its
    compliance settings, torque enable), the load registers report the law's duty, and the
    bridge's back-EMF-corrected effort is what the detector fires on."""
    link = tmp_path / "ttySIM"
    plant = start("rlg_nodes.sim_plant", ros_env, tmp_path, "sim_plant", overrides={
        "servo_interface": "pty", "servo_link_path": str(link), "autostart": False,
        "real_time_factor": 0.25, "servo.model": servo_model})
    procs = [plant]
    client = Client(ros_env, "bridge_watch")
    try:
        procs.append(start("rlg_nodes.touchdown_detector", ros_env, tmp_path,
                           "touchdown_detector", sim_time=True))
        procs.append(start("rlg_nodes.level_controller", ros_env, tmp_path,
                           "level_controller", sim_time=True))
        # The plant makes the pty early in its start-up, and its emulator answers only as fast
        # as the rest of the start-up (loading the compiled kernels) lets its thread run: on
        # a loaded machine the bridge's start-up check then finds no servos. Its diagnostics
        # (a 1 s timer) say it is up and spinning.
        plant_up = []
        client.node.create_subscription(
            DiagnosticArray, "diagnostics",
            lambda m: plant_up.extend(s for s in m.status if s.name == "sim_plant"), 10)
        assert client.spin_until(lambda: plant_up, 60), (tmp_path / "sim_plant.log").read_text()
        assert link.exists()
        # On sim time like the other nodes: its watchdog and tracking timeout are about the
        # servos' motion, which is the plant's, at a quarter of real time (or less, loaded).
        procs.append(start("rlg_nodes.servo_bridge", ros_env, tmp_path, "servo_bridge",
                           overrides={"port": str(link), "latency_timer_ms": 50},
                           sim_time=True))
        seen = {"touchdown": [], "roll": [], "q": []}
        sim_now = [0.0]  # the newest sim time stamp received

        def on_pose(m):
            sim_now[0] = max(sim_now[0], stamp_s(m))
            seen["roll"].append((stamp_s(m), roll_of(m)))

        def on_touchdown(m):
            # when the detector's report came, by the newest plant stamp received so far
            seen["touchdown"].append((m.data, sim_now[0]))

        client.node.create_subscription(PoseStamped, "sim/base_pose", on_pose, 10)
        client.node.create_subscription(JointState, "joint_states",
                                        lambda m: seen["q"].append(list(m.position)), 10)
        client.node.create_subscription(Bool, "touchdown", on_touchdown, LATCHED_QOS)
        node = client.node
        # The bridge is up once it subscribes joint_commands: it does so after its start-up
        # checks (the plant has a joint_states publisher of its own, so that count says
        # nothing about the bridge; and on sim time it publishes only once the clock runs).
        ready = client.spin_until(lambda: node.count_subscribers("joint_commands") >= 1
                                  and node.count_publishers("joint_states") >= 2
                                  and node.count_publishers("joint_commands") >= 1
                                  and node.count_publishers("touchdown") >= 1, 60)
        assert ready, [p.poll() for p in procs]
        start_sim = node.create_client(Trigger, "sim/start")
        assert client.spin_until(start_sim.service_is_ready, 60)
        deadline = time.monotonic() + 60.0
        while True:
            answer = start_sim.call_async(Trigger.Request())
            # sim/start refuses until discovery has matched, and an answer sent before the
            # plant has matched this client is lost: ask again in either case
            client.spin_until(answer.done, 5)
            if answer.done() and answer.result().success:
                break
            assert time.monotonic() < deadline, (
                answer.result().message if answer.done() else "sim/start: no answer")
            client.spin_for(0.1)
        # The landing happens at 1.66 s of sim time (6.6 s of wall time at quarter speed).
        assert client.spin_until(lambda: [d for d, _ in seen["touchdown"][-1:]] == [True], 60), \
            (tmp_path / "touchdown_detector.log").read_text()
        touched_at = seen["touchdown"][-1][1]
        assert touched_at > 1.5, \
            f"touchdown reported by {touched_at:.3f} s, before the gear reached the ground"
        # Then 2.5 s of sim time more.
        assert client.spin_until(lambda: sim_now[0] > 4.2, 60)
        roll = [abs(math.degrees(r)) for _, r in seen["roll"]]
        assert max(roll) > 2.0  # it did tilt onto the slope, did not tip over ...
        # (how far it tilts depends on how promptly the bridge's cycles run: 5-7 degrees on a
        # quiet machine, 15 under a flaky-hunt's load, where commands reach the plant late
        # in sim time; the tip-over limit is what this bounds)
        assert max(roll) < math.degrees(P.scenario.tip_over_roll)
        # ... and the controller's commands reached the plant through the bridge: the uphill
        # leg is shorter than the downhill one, on the way to the slope under the stance
        # (42 mm levelled). Not more than 20 mm asked: with the AX-18A's factory slopes the
        # gear levels 2.7 s after touchdown, after this check, and how far it has got by
        # then depends on the bridge's timing (28-30 mm measured on loaded runs).
        length = leg_vertical_length(np.array(seen["q"][-1]).reshape(2, 2), P.leg)
        assert length[1] - length[0] > 0.02
        assert all(p.poll() is None for p in procs)
    finally:
        client.close()
        codes = [stop(p) for p in reversed(procs)]
    assert codes[-1] == 0
