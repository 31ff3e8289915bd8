"""The closed loop through ROS on this machine: control rate, loop latency, real-time factor.

Run: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python bench/bench_graph.py
     [--seconds 60] [--rates 200 500 1000] [--clock-rate HZ] [--executor events|single]
     [--visualizer on|off|both]
For each rate it runs the sim profile (sim_plant, touchdown_detector, level_controller as
processes, real time) with the IMU and the level controller at that rate, and prints: the
commands the plant received per simulated second, the latency from an IMU sample's
publication to the joint_commands built on it reaching the plant (median, p99, max; wall
clock, measured in sim_plant), the missed control periods (IMU samples no command came
back for), the real-time factor the simulation held, and each process's CPU use.
Target: 500 Hz with p99 under 3 ms and no missed periods over 60 s.
The profile's gear_visualizer runs too (as `rlg launch` runs it); `--visualizer off` leaves it
out (`--no-visualizer`), `both` runs each rate without it, then with it, so its cost on the
loop (issue 15: the same rate, p99 within 10 %) is read from one run of the benchmark.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rlg_nodes.commands.launch import wait_until_connected  # noqa: E402
from rlg_nodes.ros.node_processes import start_nodes, stop_nodes  # noqa: E402

CONFIG = REPO / "config" / "prototype.yaml"
TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def run(rate: float, seconds: float, workdir: Path, clock_rate: float,
        executor: str = "events", visualizer: bool = True) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    params = workdir / f"rate{int(rate)}.yaml"
    params.write_text(yaml.safe_dump({
        # joint_states at 200 Hz as the servos' own bus allows (the detector needs no more)
        "sim_plant": {"ros__parameters": {
            "imu_rate_hz": rate, "joint_states_rate_hz": min(rate, 200.0),
            "clock_rate_hz": clock_rate, "executor": executor}},
        "level_controller": {"ros__parameters": {"rate_hz": rate, "executor": executor}},
        "touchdown_detector": {"ros__parameters": {"executor": executor}},
        "gear_visualizer": {"ros__parameters": {"executor": executor}},
    }))
    procs = start_nodes("sim", CONFIG, workdir / f"logs{int(rate)}-{int(visualizer)}",
                        visualizer=visualizer,
                        extra={"sim_plant": ["--params-file", str(params), "-p",
                                             "sim_plant:autostart:=false"],
                               "level_controller": ["--params-file", str(params)],
                               "touchdown_detector": ["--params-file", str(params)],
                               "gear_visualizer": ["--params-file", str(params)]})
    rclpy.init()
    node = rclpy.create_node("bench_graph")
    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "sim_plant":  # its counters, and when they arrived
                plant.append((time.monotonic(), {kv.key: kv.value for kv in st.values}))

    def on_roll(msg: Float64) -> None:
        roll["last"] = msg.data
        roll["max_abs"] = max(roll["max_abs"], abs(msg.data))

    plant: list[tuple[float, dict[str, str]]] = []
    roll = {"last": math.nan, "max_abs": 0.0}
    node.create_subscription(DiagnosticArray, "diagnostics", on_diag, 50)
    node.create_subscription(Float64, "sim/roll", on_roll, 10)
    # wait_until_connected counts this process among joint_states' and sim/base_pose's
    # subscribers (it waits for rlg launch's monitor there; without one it never started)
    node.create_subscription(JointState, "joint_states", lambda msg: None, 10)
    node.create_subscription(PoseStamped, "sim/base_pose", lambda msg: None, 10)
    # As `rlg launch sim`: the clock starts once every node is connected, so the landing
    # never begins before the detector and the controller are up. The measurement covers
    # the run from there: descent, touchdown, levelling and holding.
    try:
        wait_until_connected(node, procs, timeout_s=60.0)
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        w0 = time.monotonic()
        while time.monotonic() - w0 < seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
        wall = time.monotonic() - w0
        cpu = {n: (cpu_seconds(p.pid) - cpu0[n]) / wall for n, p in procs.items()}
    finally:  # never leave nodes behind to disturb the next run
        node.destroy_node()
        rclpy.try_shutdown()
        stop_nodes(procs)
    (t_first, first), (t_last, last) = plant[0], plant[-1]
    # Counters are zero until the clock starts; each diagnostics message is self-consistent.
    return {
        "rate_hz": rate,
        "sim_s": float(last["sim_time_s"]),
        "commands_per_sim_s": int(last["commands_received"]) / float(last["sim_time_s"]),
        "rtf": (float(last["sim_time_s"]) - float(first["sim_time_s"])) / (t_last - t_first),
        "lat_median_ms": 1e3 * float(last.get("loop_latency_median_s", "nan")),
        "lat_p99_ms": 1e3 * float(last.get("loop_latency_p99_s", "nan")),
        "lat_max_ms": 1e3 * float(last.get("loop_latency_max_s", "nan")),
        # IMU samples (control periods) no command came back for (one may be in flight)
        "missed": max(int(last["imu_unanswered"]) - 1, 0),
        "final_roll_deg": math.degrees(roll["last"]),
        "max_roll_deg": math.degrees(roll["max_abs"]),
        "cpu": cpu,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[200.0, 500.0, 1000.0])
    ap.add_argument("--executor", choices=("events", "single"), default="events",
                    help="the nodes' executor parameter")
    ap.add_argument("--clock-rate", type=float, default=1000.0,
                    help="sim_plant's /clock rate, Hz (every sim-time node wakes for each)")
    ap.add_argument("--visualizer", choices=("on", "off", "both"), default="on",
                    help="run the gear_visualizer with the graph (on, as rlg launch), leave it "
                    "out (off), or each rate both ways (both: off first)")
    args = ap.parse_args()
    ways = {"on": [True], "off": [False], "both": [False, True]}[args.visualizer]
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    work = Path(tempfile.mkdtemp(prefix="rlg-bench-graph-"))
    print(f"{args.seconds:g} s per rate from the start of the landing, /clock at "
          f"{args.clock_rate:g} Hz, {args.executor} executor; latencies on the wall clock (IMU "
          "sample published -> joint_commands built on it received by sim_plant); missed: IMU "
          "samples no command "
          "came back for once the controller levels; roll: true base roll, final and max")
    print(f"{'rate':>6} {'viz':>4} {'cmd/sim s':>10} {'RTF':>6} {'median':>8} {'p99':>8} "
          f"{'max':>8} {'missed':>7} {'roll':>6} {'max':>6}  CPU (fraction of one core)")
    for rate in args.rates:
        for visualizer in ways:
            r = run(rate, args.seconds, work, args.clock_rate, args.executor, visualizer)
            cpu = ", ".join(f"{n} {c:.2f}" for n, c in r["cpu"].items())
            print(f"{r['rate_hz']:6g} {'on' if visualizer else 'off':>4} "
                  f"{r['commands_per_sim_s']:10.1f} {r['rtf']:6.3f} "
                  f"{r['lat_median_ms']:6.2f}ms {r['lat_p99_ms']:6.2f}ms "
                  f"{r['lat_max_ms']:6.2f}ms {r['missed']:7d} {r['final_roll_deg']:6.2f} "
                  f"{r['max_roll_deg']:6.2f}  {cpu}", flush=True)


if __name__ == "__main__":
    main()
