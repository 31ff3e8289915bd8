"""Recorder throughput and `rlg plot` time for a 60 s bag; prints its figures.

    .venv/bin/python bench/bench_bags.py

1. bag_recorder (a real process) records one reliable topic published by a second process
   at increasing rates (sensor_msgs/JointState, about 150 B) and at a high byte rate
   (Float64MultiArray of 10,000 doubles, 80 kB): per run the achieved publish rate, the share
   of messages in the bag, MB/s written and the recorder's CPU use (one core = 100 %).
2. A 60 s landing at the graph's rates (1 kHz joint_states, sim/*, level_controller/state,
   joint_commands, /clock; 200 Hz imu/*) is written as a bag and `rlg plot` is timed on it,
   as a whole process and split into reading and drawing.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "test"))
sys.path.insert(0, str(REPO))

from bag_helpers import (  # noqa: E402
    BIN,
    publisher_result,
    start_publisher,
    start_recorder,
    stop,
    wait_for_file,
)

from rlg_nodes.bags import BagWriter, mcap_path, scan_counts  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               # its own domain: RLG_BENCH_DOMAIN, else 50 past the tests' base
               ROS_DOMAIN_ID=os.environ.get(
                   "RLG_BENCH_DOMAIN", str(1 + (49 + int(os.environ.get("RLG_TEST_DOMAIN_BASE",
                                                                  "27"))) % 100)),
               ROS_LOG_DIR=str(tmp / "log"), AMENT_PREFIX_PATH=sys.prefix,
               PYTHONPATH=str(REPO))
    return env


def throughput(tmp: Path) -> None:
    print("recorder throughput (one reliable topic, 5 s a run)")
    print(f"{'message':<22}{'asked/s':>9}{'sent/s':>9}{'in bag':>9}{'MB/s':>8}{'CPU':>7}")
    env = _env(tmp)
    runs = [("joint_states", 1000, 5000, []), ("joint_states", 2000, 10000, []),
            ("joint_states", 4000, 20000, []), ("joint_states", 6000, 30000, []),
            ("joint_states", 8000, 40000, []),
            ("array", 200, 1000, ["--size", "10000"])]
    for i, (kind, rate, count, extra) in enumerate(runs):
        name = f"tp{i}"
        rec = start_recorder(env, tmp, name, "fsync:=true")
        wait_for_file(mcap_path(tmp / name), rec)
        pub = start_publisher(env, "stream", "--topic", "joint_states" if kind != "array"
                              else "sim/slip", "--kind", kind, "--rate-hz",
                              str(rate), "--count", str(count), *extra)
        # CPU from the moment the publisher has a subscriber (its start-up excluded)
        topic = "/joint_states" if kind != "array" else "/sim/slip"
        while pub.poll() is None and not scan_counts(mcap_path(tmp / name)).get(topic):
            time.sleep(0.02)
        cpu0, t0 = _cpu_s(rec.pid), time.monotonic()
        res = publisher_result(pub)
        # until the bag stops growing: the recorder's backlog counts, the idle time after not
        got, cpu1, t1 = 0, cpu0, t0
        while True:
            now = scan_counts(mcap_path(tmp / name)).get(topic, 0)
            if now > got:
                got, cpu1, t1 = now, _cpu_s(rec.pid), time.monotonic()
            elif now >= count or time.monotonic() - t1 > 1.5:
                break
            time.sleep(0.1)
        stop(rec)
        sent_rate = count / ((res["last_ns"] - res["first_ns"]) * 1e-9)
        size = mcap_path(tmp / name).stat().st_size
        label = "JointState" if kind != "array" else "Float64MultiArray 80kB"
        print(f"{label:<22}{rate:>9}{sent_rate:>9.0f}{100 * got / count:>8.1f}%"
              f"{size / 1e6 / ((res['last_ns'] - res['first_ns']) * 1e-9):>8.2f}"
              f"{100 * (cpu1 - cpu0) / (t1 - t0):>6.0f}%")


def write_60s_bag(bag: Path) -> int:
    """A 60 s simulated landing as a bag at the node graph's rates; returns messages written."""
    import numpy as np
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState
    from std_msgs.msg import Bool, Float64, Float64MultiArray, MultiArrayDimension

    from rlg_sim.loop.landing import run_landing
    from rlg_sim.params.params import load_params

    params = load_params().with_overrides({"scenario.duration_s": 60.0})
    s = run_landing(params, record=True).series
    w = BagWriter(bag, fsync=False)
    w.open()
    names = ["left_hip", "left_knee", "right_hip", "right_knee"]
    types = {"/joint_states": "sensor_msgs/msg/JointState",
             "/joint_commands": "sensor_msgs/msg/JointState",
             "/sim/roll": "std_msgs/msg/Float64",
             "/sim/slip": "std_msgs/msg/Float64MultiArray",
             "/level_controller/state": "std_msgs/msg/Float64MultiArray",
             "/clock": "rosgraph_msgs/msg/Clock", "/imu/data": "sensor_msgs/msg/Imu",
             "/imu/data_raw": "sensor_msgs/msg/Imu", "/imu/roll": "std_msgs/msg/Float64",
             "/imu/pitch": "std_msgs/msg/Float64", "/touchdown": "std_msgs/msg/Bool"}
    conns = {t: w.add_topic(t, ty) for t, ty in types.items()}
    lc_dims = [MultiArrayDimension(label=n, size=1, stride=1) for n in (
        "error_rad", "integral_rad_s", "height_change_m", "left_foot_x_m", "left_foot_y_m",
        "right_foot_x_m", "right_foot_y_m", "active")]
    detect = int(np.argmax(s["lc_active"][:, 0]))
    n = 0
    for k, t in enumerate(s["t"]):
        ns = int(round(t * 1e9))
        q, tau, r = s["q"][k, 0].tolist(), s["tau"][k, 0].tolist(), float(s["roll"][k, 0])
        out = [("/joint_states", JointState(name=names, position=q, velocity=[0.0] * 4,
                                             effort=tau)),
               ("/joint_commands", JointState(name=names, position=s["q_ref"][k, 0].tolist())),
               ("/sim/roll", Float64(data=r)),
               ("/sim/slip", Float64MultiArray(data=[
                   float(s["normal"][k, 0, 0]), float(s["friction"][k, 0, 0]),
                   float(s["normal"][k, 0, 1]), float(s["friction"][k, 0, 1])])),
               ("/clock", Clock())]
        lc = Float64MultiArray(data=[-r, 0.0, float(s["y_inc"][k, 0]), 0.0, 0.0, 0.0, 0.0,
                                     float(s["lc_active"][k, 0])])
        lc.layout.dim = lc_dims
        out.append(("/level_controller/state", lc))
        if k % 5 == 0:
            imu = Imu()
            imu.orientation.x, imu.orientation.w = math.sin(r / 2), math.cos(r / 2)
            out += [("/imu/data", imu), ("/imu/data_raw", Imu()),
                    ("/imu/roll", Float64(data=r)), ("/imu/pitch", Float64())]
        if k in (0, detect):
            out.append(("/touchdown", Bool(data=k == detect)))
        for topic, msg in out:
            w.write(conns[topic], ns, serialize_message(msg))
            n += 1
    w.close()
    return n


def plot_time(tmp: Path) -> None:
    bag = tmp / "sixty"
    t0 = time.perf_counter()
    n = write_60s_bag(bag)
    print(f"\n60 s landing bag: {n} messages, {mcap_path(bag).stat().st_size / 1e6:.1f} MB "
          f"(written in {time.perf_counter() - t0:.1f} s)")
    for fmt in ("png", "svg"):
        t0 = time.perf_counter()
        r = subprocess.run([str(BIN / "rlg"), "plot", str(bag), "--out", str(tmp / fmt),
                            "--format", fmt], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        print(f"rlg plot --format {fmt} (whole process): {time.perf_counter() - t0:.2f} s")
    from rlg_nodes.bags import read_landing, to_trace
    from rlg_sim.views.figures import TIME_FROM_TOUCHDOWN, write_figures

    t0 = time.perf_counter()
    trace = to_trace(read_landing(bag), "sixty")
    t1 = time.perf_counter()
    write_figures([trace], tmp / "inproc", "png", TIME_FROM_TOUCHDOWN)
    t2 = time.perf_counter()
    print(f"  reading the bag into signals {t1 - t0:.2f} s, drawing Figures 5-7 "
          f"{t2 - t1:.2f} s ({len(trace.t)} samples a signal)")


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        throughput(tmp)
        plot_time(tmp)


if __name__ == "__main__":
    main()
