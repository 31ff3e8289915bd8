"""The same detector and controller against the real servo_bridge on the simulator's servos.

sim_plant exposes its servos as emulated AX-18As on a pty (servo_interface: pty); the real
servo_bridge talks Protocol 1.0 to them through dynamixel_sdk, publishes joint_states from
the load registers and forwards joint_commands as goal positions.
"""

import math
import time

import numpy as np
from nodeproc import Client, start, stop
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim import load_params

P = load_params()


def test_landing_through_servo_bridge_on_the_emulated_servos(ros_env, tmp_path):
    link = tmp_path / "ttySIM"
    plant = start("rlg_nodes.sim_plant", ros_env, tmp_path, "sim_plant", overrides={
        "servo_interface": "pty", "servo_link_path": str(link), "autostart": False,
        "real_time_factor": 0.25})
    procs = [plant]
    client = Client(ros_env, "bridge_watch")
    try:
        deadline = time.monotonic() + 60
        while not link.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert link.exists(), (tmp_path / "sim_plant.log").read_text()
        procs.append(start("rlg_nodes.servo_bridge", ros_env, tmp_path, "servo_bridge",
                           overrides={"port": str(link), "latency_timer_ms": 50}))
        procs.append(start("rlg_nodes.touchdown_detector", ros_env, tmp_path,
                           "touchdown_detector", sim_time=True))
        procs.append(start("rlg_nodes.level_controller", ros_env, tmp_path,
                           "level_controller", sim_time=True))
        seen = {"touchdown": [], "roll": [], "q": []}
        client.node.create_subscription(JointState, "joint_states",
                                        lambda m: seen["q"].append(list(m.position)), 10)
        client.node.create_subscription(Bool, "touchdown",
                                        lambda m: seen["touchdown"].append(m.data), LATCHED_QOS)
        client.node.create_subscription(Float64, "sim/roll",
                                        lambda m: seen["roll"].append(m.data), 10)
        node = client.node
        ready = client.spin_until(lambda: node.count_publishers("joint_states") >= 1
                                  and node.count_publishers("joint_commands") >= 1
                                  and node.count_publishers("touchdown") >= 1, 60)
        assert ready
        from std_srvs.srv import Trigger

        deadline = time.monotonic() + 30.0  # sim/start refuses until discovery has matched
        while not (answer := client.call(Trigger, "sim/start", Trigger.Request())).success:
            assert time.monotonic() < deadline, answer.message
            time.sleep(0.1)
        # The landing happens at 1.66 s of sim time (6.6 s of wall time at quarter speed).
        assert client.spin_until(lambda: seen["touchdown"][-1:] == [True], 60), \
            (tmp_path / "touchdown_detector.log").read_text()
        touched_at = len(seen["roll"]) / 200.0  # sim/roll comes at 200 Hz of sim time
        assert touched_at > 1.5, "touchdown reported before the gear reached the ground"
        # Then 2.5 s of sim time more.
        assert client.spin_until(lambda: len(seen["roll"]) > 200 * 4.2, 60)
        roll = [abs(math.degrees(r)) for r in seen["roll"]]
        assert max(roll) > 2.0  # it did tilt onto the slope, did not tip over ...
        assert max(roll) < 15.0
        # ... and the controller's commands reached the plant through the bridge: the uphill
        # leg is shorter than the downhill one by about the slope under the stance.
        q = np.array(seen["q"][-1]).reshape(2, 2)
        length = P.leg.L1 * np.sin(q[:, 0]) + P.leg.L2 * np.sin(q[:, 0] + q[:, 1])
        assert length[1] - length[0] > 0.03
        assert all(p.poll() is None for p in procs)
    finally:
        client.close()
        codes = [stop(p) for p in reversed(procs)]
    assert codes[-1] == 0
