"""The node graph as processes on an isolated domain: a landing, and nodes killed mid-landing."""

import math
import signal
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nodeproc import CONFIG, Client
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool

from rlg_nodes.commands.launch import run_sim_graph, summarize
from rlg_nodes.ros.node_processes import start_nodes, stop_nodes
from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.loop.metrics import print_summary as _print_summary
from rlg_sim.loop.metrics import settle_time

P = load_params()


@pytest.fixture
def domain(ros_env, monkeypatch):
    for key in ("ROS_DOMAIN_ID", "ROS_LOG_DIR", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    return ros_env


def _config_with(tmp_path, law: str, terrain: str):
    """The prototype's parameter file with another level-controller law and terrain kind."""
    text = CONFIG.read_text()
    for line in ("      law: pi   ", "      kind: slope\n"):
        assert text.count(line) == 1, line
    text = text.replace("      law: pi   ", f"      law: {law}   ")
    text = text.replace("      kind: slope\n", f"      kind: {terrain}\n")
    path = tmp_path / f"prototype_{law}_{terrain}.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("law", "terrain"), [("pi", "slope"), ("pi_rate_load", "slope"),
                                              ("pi", "rough"), ("pi", "deck")])
def test_graph_landing_levels_as_the_headless_run_does(domain, tmp_path, capsys, law, terrain):
    duration = 4.0
    config = _config_with(tmp_path, law, terrain)
    params = load_params(config)
    assert params.level.law == law and params.terrain.kind == terrain
    series, wall, codes = run_sim_graph(config, duration, 0.5, tmp_path, env=domain)
    assert codes == {"sim_plant": 0, "touchdown_detector": 0, "level_controller": 0,
                     "gear_visualizer": 0}
    graph = summarize(series, params, duration, wall)
    ref = run_landing(params, roll_sensor=ImuRollSensor(**imu_options_from_config(config)),
                      duration_s=duration)
    head = ref.summary()
    assert graph["level_law"] == head["level_law"] == law
    # The same summary as `rlg sim`, key for key, and it prints as `rlg sim` prints it.
    assert set(head) <= set(graph)
    assert graph["outcome"] == head["outcome"]
    _print_summary(graph)
    assert f"outcome {head['outcome']}" in capsys.readouterr().out
    if terrain == "slope":
        assert head["outcome"] == "levelled"
    if law == "pi":  # the law on the roll alone: the graph's loop is the headless one
        # (the graph sees saturation in joint_states at 200 Hz, rlg sim at 1 kHz: on rough
        # ground its 0.15 s come in a dozen stretches, each counted to 5 ms)
        assert graph["torque_saturated_s"] == pytest.approx(head["torque_saturated_s"],
                                                            abs=0.04)
        assert graph["reach_saturated_s"] == pytest.approx(head["reach_saturated_s"], abs=0.02)
        assert graph["final_height_change_m"] == pytest.approx(head["final_height_change_m"],
                                                               abs=0.003)
        for leg in ("left", "right"):
            assert graph["slide_path_m"][leg] == pytest.approx(head["slide_path_m"][leg],
                                                               abs=0.005)
            assert graph["leg_height_change_m"][leg] == pytest.approx(
                head["leg_height_change_m"][leg], abs=0.003)
    # pi_rate_load also acts on the hip efforts, which reach the node over joint_states at
    # 200 Hz outside the lockstep, where rlg sim feeds the law the plant's torques at 1 kHz:
    # its graph landing agrees on the outcome, touchdown, settle time and roll (below), not
    # on each foot's millimetres of slide (3 against 13 mm on the left).
    assert graph["first_contact"] == head["first_contact"]
    # Touchdown within one control period: the graph sees contact on sim/contact/* at the
    # truth rate, so at the first of its samples at or after the headless touchdown.
    truth_period = 1.0 / 200.0
    seen = math.ceil(head["touchdown_s"] / truth_period - 1e-6) * truth_period
    assert graph["touchdown_s"] == pytest.approx(seen, abs=params.control_dt)
    assert graph["lc_trigger_s"] - graph["touchdown_s"] < 0.05
    assert graph["tipped_over"] == head["tipped_over"]
    assert graph["final_roll_deg"] == pytest.approx(head["final_roll_deg"], abs=0.5)
    assert graph["roll_estimate_rms_error_deg"] <= 0.5
    t = np.array([r[0] for r in series["roll"]])
    roll = np.array([r[1] for r in series["roll"]])
    # Settled alike: each run's settle time is within 0.1 s of the other's once the band is
    # a tenth of a degree wider. On rough ground the roll rocks about the 1 degree line
    # (headless peaks of 1.04 and 1.02 degrees at 2.9 and 3.1 s that the graph's stay just
    # under), so the settle time proper, a threshold crossing, jumps by a rocking period
    # (1.19 against 1.37 s) for traces a few hundredths of a degree apart.
    td = head["touchdown_s"]
    wide = math.radians(1.1)
    ht, hr = ref.series["t"], ref.series["roll"][:, 0]
    assert settle_time(t, roll, wide, since=td) <= head["level_settle_s"] + 0.1
    assert settle_time(ht, hr, wide, since=td) <= graph["level_settle_s"] + 0.1
    if terrain != "rough":  # and where it does not rock on the line, the settle time itself
        assert graph["level_settle_s"] == pytest.approx(head["level_settle_s"], abs=0.1)
    # The roll traces agree sample by sample.
    after = t > head["touchdown_s"]
    head_roll = np.interp(t[after], ref.series["t"], ref.series["roll"][:, 0])
    assert math.degrees(np.sqrt(np.mean((roll[after] - head_roll) ** 2))) < 0.3


def test_a_detector_lost_before_touchdown_is_reported_and_the_gear_still_levels(domain,
                                                                                tmp_path):
    """touchdown_detector killed at 1.0 s (sim), before the left foot lands at 1.66 s: the
    controller sees its heartbeat stop, says so, engages on its own copy of the load rule,
    and the gear levels; rlg launch names the node it lost."""
    killed = []

    def on_tick(t: float, procs) -> None:
        if t >= 1.0 and not killed:
            procs["touchdown_detector"].send_signal(signal.SIGKILL)
            procs["touchdown_detector"].wait()
            killed.append(t)

    duration = 4.0
    series, wall, codes = run_sim_graph(CONFIG, duration, 0.5, tmp_path, env=domain,
                                        on_tick=on_tick)
    graph = summarize(series, P, duration, wall)
    assert killed and codes["touchdown_detector"] == -signal.SIGKILL
    assert [(d["node"], d["exit_code"]) for d in graph["lost_nodes"]] == [
        ("touchdown_detector", -signal.SIGKILL)]
    assert graph["lost_nodes"][0]["sim_time_s"] == pytest.approx(killed[0], abs=0.1)
    assert graph["touchdown_s"] > killed[0] + 0.5, "the kill came before touchdown"
    assert graph["lc_trigger_s"] - graph["touchdown_s"] < 0.05
    assert graph["outcome"] == "levelled" and not graph["tipped_over"]
    assert abs(graph["final_roll_deg"]) < 1.0
    log = (tmp_path / "level_controller.log").read_text()
    assert "touchdown by the controller's own load rule: touchdown_detector lost" in log
    assert codes["sim_plant"] == 0 and codes["level_controller"] == 0


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _fault_watch(domain):
    """A client that records joint_commands (at the test's sim time), joint_states, the
    latched touchdown and the level controller's diagnostics; and that sim time."""
    client = Client(domain, "fault_watch")
    seen = {"cmd": [], "js": [], "touchdown": [], "lc_diag": []}
    node = client.node
    clock_now = [0.0]  # sim time on the test's side: the newest stamp or clock it has seen
    node.create_subscription(JointState, "joint_commands",
                             lambda m: seen["cmd"].append(clock_now[0]), 10)

    def on_js(m):
        clock_now[0] = max(clock_now[0], _stamp(m))
        seen["js"].append((_stamp(m), list(m.position)))

    node.create_subscription(JointState, "joint_states", on_js, 10)
    node.create_subscription(Bool, "touchdown", lambda m: seen["touchdown"].append(m.data),
                             LATCHED_QOS)
    node.create_subscription(DiagnosticArray, "diagnostics", lambda m: seen["lc_diag"].extend(
        (clock_now[0], st.message) for st in m.status if st.name == "level_controller"), 50)
    return client, seen, clock_now


def test_killing_the_controller_mid_landing_leaves_the_gear_holding(domain, tmp_path):
    """Kill the controller: the plant runs on and the servos hold.

    Every wait is on sim time (message stamps) with a generous wall deadline, so a loaded
    machine that stalls a process only makes it slower, not different.
    """
    # (no visualizer: its subscriptions would count among those the test waits for)
    procs = start_nodes("sim", CONFIG, tmp_path, env=domain, visualizer=False,
                        extra={"sim_plant": ["-p", "sim_plant:real_time_factor:=0.5"]})
    client, seen, _ = _fault_watch(domain)
    try:
        # Landed and levelling (autostart: the plant runs from the start; the nodes catch up).
        assert client.spin_until(lambda: seen["touchdown"][-1:] == [True], 60)
        assert client.spin_until(lambda: seen["js"][-1][0] > 2.5, 60)
        procs["level_controller"].send_signal(signal.SIGKILL)
        procs["level_controller"].wait()
        killed = seen["js"][-1][0]
        # Past sim_plant's command_timeout_s (0.5 sim s), one more sim second of states.
        assert client.spin_until(lambda: seen["js"][-1][0] >= killed + 2.0, 60), \
            "the plant stopped when the controller died"
        held = np.array([q for t, q in seen["js"] if killed + 1.0 <= t <= killed + 2.0])
        assert len(held) > 20 and np.ptp(held, axis=0).max() < 0.02
        assert procs["sim_plant"].poll() is None and procs["touchdown_detector"].poll() is None
        assert seen["touchdown"][-1] is True  # the detector keeps its state
    finally:
        client.close()
        # A generous grace per signal: once a flaky-hunt run (2 CPU hogs) SIGKILLed a plant
        # that had not finished its clean stop within 3 x 5 s; the exit status is the point.
        codes = stop_nodes(procs, grace_s=15.0)
    assert codes["touchdown_detector"] == 0 and codes["sim_plant"] == 0


def test_killing_the_plant_mid_landing_quiets_the_controller(domain, tmp_path):
    """Kill the plant: the controller, still on a running clock (the test's), stops
    commanding on its stale IMU, says why, and fresh samples bring the commands back.

    (This once restarted a killed controller in the same graph first; on this machine's
    loopback DDS, under a full suite's load, a participant started in place of a SIGKILLed
    one was at times not discovered for a minute, or got every topic but /clock. The
    restart is not what the test is about: it now runs on a graph of its own.)
    """
    # (no visualizer: its subscriptions would count among those the test waits for)
    procs = start_nodes("sim", CONFIG, tmp_path, env=domain, visualizer=False,
                        extra={"sim_plant": ["-p", "sim_plant:real_time_factor:=0.5"]})
    client, seen, clock_now = _fault_watch(domain)
    node = client.node
    try:
        assert client.spin_until(lambda: seen["touchdown"][-1:] == [True], 60)
        # engaged by the touchdown: a controller that never heard it would hold the descent
        # posture on its timer, IMU or not
        assert client.spin_until(lambda: any(m == "levelling" for _, m in seen["lc_diag"]), 60)
        # The test will take over /clock from where the plant stops, so the controller's
        # sim-time timers keep running: only its stale-IMU guard can keep it quiet then.
        clock = node.create_publisher(Clock, "/clock", 10)
        imu = node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        assert client.spin_until(lambda: clock.get_subscription_count() >= 2  # lc, detector
                                 and imu.get_subscription_count() >= 1, 60)
        procs["sim_plant"].send_signal(signal.SIGKILL)
        procs["sim_plant"].wait()
        killed = clock_now[0] = clock_now[0] + 0.02  # just past the plant's last /clock

        def run_clock(until_s: float, feed_imu: bool = False, cond=lambda: False) -> bool:
            deadline = time.monotonic() + 60.0
            while clock_now[0] < until_s and not cond() and time.monotonic() < deadline:
                clock_now[0] += 0.005
                stamp = Time(nanoseconds=round(clock_now[0] * 1e9)).to_msg()
                clock.publish(Clock(clock=stamp))
                if feed_imu:
                    msg = Imu()
                    msg.header.stamp = stamp
                    msg.orientation.w = 1.0
                    imu.publish(msg)
                client.executor.spin_once(timeout_sec=0.005)
            return clock_now[0] >= until_s or cond()

        assert run_clock(killed + 3.0)
        # The controller's timers ran (its 1 s diagnostics came) and it said why it is
        # quiet. Under load a diagnostics message can trail the clock the test publishes:
        # wait for one on more clock, bounded.
        assert run_clock(killed + 8.0, cond=lambda: any(
            t > killed + 0.5 for t, _ in seen["lc_diag"])), "no diagnostics after the kill"
        late = [t for t in seen["cmd"] if t > killed + 0.5]
        assert not late, f"{len(late)} commands built on an IMU that stopped at {killed:.3f} s"
        stale = [m for t, m in seen["lc_diag"] if t > killed + 0.5]
        assert stale and all("stale" in m for m in stale), stale
        assert procs["level_controller"].poll() is None
        assert procs["touchdown_detector"].poll() is None
        # Fresh samples bring the commands back: the silence was the guard's.
        n_cmd = len(seen["cmd"])
        assert run_clock(math.inf, feed_imu=True, cond=lambda: len(seen["cmd"]) > n_cmd + 20)
    finally:
        client.close()
        codes = stop_nodes(procs, grace_s=15.0)  # (as in the controller test above)
    assert codes["touchdown_detector"] == 0 and codes["level_controller"] == 0
