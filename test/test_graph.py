"""The node graph as processes on an isolated domain: a landing, and nodes killed mid-landing."""

import math
import signal
import time

import numpy as np
import pytest
from nodeproc import CONFIG, Client
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from rlg_nodes.commands.launch import run_sim_graph, start_nodes, stop_nodes, summarize
from rlg_nodes.commands.sim import _print_summary
from rlg_nodes.sim_imu import ImuRollSensor, imu_options_from_config
from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim import load_params
from rlg_sim.landing import run_landing

P = load_params()


@pytest.fixture
def domain(ros_env, monkeypatch):
    for key in ("ROS_DOMAIN_ID", "ROS_LOG_DIR", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    return ros_env


def test_graph_landing_levels_as_the_headless_run_does(domain, tmp_path, capsys):
    duration = 4.0
    series, wall, codes = run_sim_graph(CONFIG, duration, 0.5, tmp_path, env=domain)
    assert codes == {"sim_plant": 0, "touchdown_detector": 0, "level_controller": 0}
    graph = summarize(series, P, duration, wall)
    ref = run_landing(P, roll_sensor=ImuRollSensor(**imu_options_from_config(None)),
                      duration_s=duration)
    head = ref.summary()
    # The same summary as `rlg sim`, key for key, and it prints as `rlg sim` prints it.
    assert set(head) <= set(graph)
    assert graph["outcome"] == head["outcome"] == "levelled"
    assert graph["level_law"] == head["level_law"]
    assert graph["torque_saturated_s"] == head["torque_saturated_s"] == 0.0
    assert graph["reach_saturated_s"] == pytest.approx(head["reach_saturated_s"], abs=0.02)
    assert graph["final_height_change_m"] == pytest.approx(head["final_height_change_m"],
                                                           abs=0.003)
    for leg in ("left", "right"):
        assert graph["slide_path_m"][leg] == pytest.approx(head["slide_path_m"][leg], abs=0.005)
    _print_summary(graph)
    assert "outcome levelled" in capsys.readouterr().out
    assert graph["first_contact"] == head["first_contact"] == "left"
    assert graph["touchdown_s"] == pytest.approx(head["touchdown_s"], abs=0.01)
    assert graph["lc_trigger_s"] - graph["touchdown_s"] < 0.05
    assert not graph["tipped_over"]
    assert graph["level_settle_s"] == pytest.approx(head["level_settle_s"], abs=0.1)
    assert graph["final_roll_deg"] == pytest.approx(head["final_roll_deg"], abs=0.5)
    for leg in ("left", "right"):
        assert graph["leg_height_change_m"][leg] == pytest.approx(
            head["leg_height_change_m"][leg], abs=0.003)
    assert graph["roll_estimate_rms_error_deg"] <= 0.5
    # The roll traces agree sample by sample.
    t = np.array([r[0] for r in series["roll"]])
    roll = np.array([r[1] for r in series["roll"]])
    after = t > head["touchdown_s"]
    head_roll = np.interp(t[after], ref.series["t"], ref.series["roll"][:, 0])
    assert math.degrees(np.sqrt(np.mean((roll[after] - head_roll) ** 2))) < 0.3


def test_killing_nodes_mid_landing_leaves_the_rest_safe(domain, tmp_path):
    procs = start_nodes("sim", CONFIG, tmp_path, env=domain,
                        extra={"sim_plant": ["-p", "real_time_factor:=0.5"]})
    client = Client(domain, "fault_watch")
    try:
        seen = {"cmd": [], "js": [], "roll": [], "touchdown": []}
        node = client.node
        node.create_subscription(JointState, "joint_commands",
                                 lambda m: seen["cmd"].append(time.monotonic()), 10)
        node.create_subscription(JointState, "joint_states",
                                 lambda m: seen["js"].append(list(m.position)), 10)
        node.create_subscription(Float64, "sim/roll", lambda m: seen["roll"].append(m.data), 10)
        node.create_subscription(Bool, "touchdown", lambda m: seen["touchdown"].append(m.data),
                                 LATCHED_QOS)
        # Landed and levelling (autostart: the plant runs from the start; the nodes catch up).
        assert client.spin_until(lambda: seen["touchdown"][-1:] == [True], 60)
        client.spin_for(2.0)
        # 1. Kill the level controller: the servos hold their position, the plant runs on.
        procs["level_controller"].send_signal(signal.SIGKILL)
        procs["level_controller"].wait()
        client.spin_for(1.5)  # past sim_plant's command_timeout_s (0.5 sim s)
        n = len(seen["js"])
        client.spin_for(1.0)
        held = np.array(seen["js"][n:])
        assert len(held) > 20 and np.ptp(held, axis=0).max() < 0.02
        assert procs["sim_plant"].poll() is None and procs["touchdown_detector"].poll() is None
        assert seen["touchdown"][-1] is True  # the detector keeps its state
        # 2. Restart a controller, then kill the plant: the controller stops commanding.
        procs.update(start_nodes("sim", CONFIG, tmp_path / "restart", env=domain,
                                 only=("level_controller",)))
        assert client.spin_until(lambda: seen["cmd"] and time.monotonic() - seen["cmd"][-1] < 0.1,
                                 30)
        procs["sim_plant"].send_signal(signal.SIGKILL)
        procs["sim_plant"].wait()
        killed = time.monotonic()
        client.spin_for(1.5)
        assert procs["level_controller"].poll() is None
        assert not [t for t in seen["cmd"] if t > killed + 0.5]
        assert procs["touchdown_detector"].poll() is None
    finally:
        client.close()
        codes = stop_nodes(procs)
    assert codes["touchdown_detector"] == 0 and codes["level_controller"] == 0
