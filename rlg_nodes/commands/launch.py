"""`rlg launch sim|hardware`: start a profile's nodes as processes; for sim, run one landing.

The profile's nodes (rlg_nodes.ros.launch_profiles) run as separate processes with the parameter
file. Both profiles include the gear_visualizer
(RViz/Foxglove topics) unless `--no-visualizer`. `sim` runs until the scenario's duration in
sim time has passed, stops every node
(SIGINT, then SIGTERM, then SIGKILL), and prints the landing summary of `rlg sim`, measured
from the topics of the run (sim/base_pose, sim/contact/*, sim/slip, joint_states, touchdown,
imu/roll). `hardware` brings imu_node and servo_bridge up through their lifecycle, one
transition at a time (rlg_nodes.bringup.lifecycle), runs until Ctrl-C or --duration, and
takes them down in reverse order. Node output goes to log files (path on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rlg_nodes.ros.node_processes import (
    STOPPED_CODES,
    exit_report,
    start_nodes,
    stop_nodes,
    wait_started_or_exited,
)
from rlg_sim.params.config import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "launch",
        help="start the node graph (sim: one landing, with its summary; hardware: the prototype)",
        description="Start the nodes of a profile as separate processes. sim: sim_plant, "
        "touchdown_detector and level_controller on sim time; runs one landing, stops the "
        "nodes and prints the summary measured from the topics. hardware: imu_node, "
        "servo_bridge, touchdown_detector and level_controller; configures and activates "
        "imu_node then servo_bridge (a line per transition on stdout), runs until Ctrl-C "
        "or --duration, then deactivates and cleans them up in reverse order. Both also "
        "start gear_visualizer (robot_description, gear/markers, gear/transforms for RViz "
        "and Foxglove) unless --no-visualizer.",
    )
    p.add_argument("profile", choices=("sim", "hardware"))
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: the package's config/prototype.yaml)")
    p.add_argument("--duration", type=float, metavar="S", default=None,
                   help="sim: simulated seconds to run (default: scenario.duration_s); "
                   "hardware: wall seconds before the nodes are taken down (default: Ctrl-C)")
    p.add_argument("--real-time-factor", type=float, default=1.0, metavar="X",
                   help="sim: simulated seconds per wall second (default 1)")
    p.add_argument("--log-dir", type=Path, default=None, help="where the nodes' logs go")
    p.add_argument("--record", type=Path, metavar="BAG", default=None,
                   help="also run bag_recorder, writing the rosbag2 bag BAG (must not exist)")
    p.add_argument("--no-lockstep", action="store_true",
                   help="sim: let the clock run on while commands travel (free-running, as "
                   "on hardware) instead of holding it for each command")
    p.add_argument("--no-visualizer", action="store_true",
                   help="leave out gear_visualizer (no robot_description, gear/markers, "
                   "gear/transforms; a recorded bag then has no /tf)")
    p.add_argument("--json", action="store_true", help="sim: print exactly one JSON object")
    p.add_argument("--out", type=Path, metavar="DIR", default=None,
                   help="sim: record the run as DIR/bag (replacing it; or the --record bag) "
                   "and write Figures 5-7 drawn from it and summary.json into DIR")
    p.set_defaults(func=run)


# -- monitoring and the summary ---------------------------------------------------------------

class Recorder:
    """Collects the signals the summary needs.

    The simulator's truth (base pose, contact) is timed by its header stamps, the sim time of
    the state it carries: timing it by arrival would shift it by however long this monitor was
    kept waiting (its sim clock jumps to the newest /clock while older messages queue), which
    on a loaded machine moved the measured touchdown by 20 ms. The controller's switch-on is
    timed by the detector's stamped verdicts (touchdown/state: the controller engages on the
    sample the verdict covers); the latched touchdown, timed by arrival, only where they are
    missing (it once read 0.37 s late). Topics without a stamp (imu/roll,
    level_controller/state, sim/slip) are stamped on arrival.
    """

    def __init__(self, node: Any) -> None:
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Float64, Float64MultiArray

        from rlg_nodes.ros.topics import LATCHED_QOS, STATE_QOS
        from rlg_sim.model.plant_arrays import LEGS

        self.node = node
        self.series: dict[str, list] = {k: [] for k in (
            "roll", "roll_est", "contact_left", "contact_right", "slip", "q", "effort",
            "touchdown", "verdict", "lc_state")}
        best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        sub = node.create_subscription
        sub(PoseStamped, "sim/base_pose", self._on_pose, 100)
        sub(Float64, "imu/roll", lambda m: self._add("roll_est", m.data), qos_profile_sensor_data)
        for leg in LEGS:
            sub(WrenchStamped, f"sim/contact/{leg}",
                lambda m, key=f"contact_{leg}": self.series[key].append(
                    (_stamp_s(m), [m.wrench.force.z, m.wrench.force.x])), 100)
        sub(Float64MultiArray, "sim/slip", lambda m: self._add("slip", list(m.data)), 100)
        sub(JointState, "joint_states", self._on_js, best_effort)
        sub(Bool, "touchdown", lambda m: self._add("touchdown", m.data), LATCHED_QOS)
        sub(Float64MultiArray, "touchdown/state", lambda m: self.series["verdict"].append(
            (m.data[0] + 1e-9 * m.data[1], m.data[2] > 0.5)) if len(m.data) >= 3 else None,
            STATE_QOS)
        sub(Float64MultiArray, "level_controller/state",
            lambda m: self._add("lc_state", list(m.data)), 100)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _add(self, key: str, value: Any) -> None:
        self.series[key].append((self.now(), value))

    def _on_pose(self, msg: Any) -> None:
        from rlg_nodes.ros.imu_msgs import roll_from_quaternion

        o = msg.pose.orientation
        self.series["roll"].append((_stamp_s(msg), roll_from_quaternion(o.x, o.y, o.z, o.w)))

    def _on_js(self, msg: Any) -> None:
        from rlg_sim.model.plant_arrays import JOINT_NAMES

        index = {n: i for i, n in enumerate(msg.name)}
        if all(n in index for n in JOINT_NAMES):
            t = _stamp_s(msg)
            self.series["q"].append((t, [msg.position[index[n]] for n in JOINT_NAMES]))
            self.series["effort"].append((t, [msg.effort[index[n]] for n in JOINT_NAMES]))


def _stamp_s(msg: Any) -> float:
    """A message's header stamp [s]."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def summarize(series: dict[str, list], params: Any, duration: float, wall_s: float) -> dict:
    """The `rlg sim` summary from recorded topics (times in sim seconds).

    The topics' samples go to rlg_sim.loop.metrics.summarize, the headless run's own formulas.
    """
    import numpy as np  # start-up time: `rlg --help` lists this command without numpy

    from rlg_sim.loop import metrics

    def arr(key: str, width: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        rows = series[key]
        t = np.array([r[0] for r in rows], dtype=float)
        v = np.array([r[1] for r in rows], dtype=float)
        return t, (v.reshape(len(rows), width) if width else v)

    t_r, roll = arr("roll")
    t_q, q = arr("q", 4)
    _, effort = arr("effort", 4)
    contacts = [arr(f"contact_{leg}", 2) for leg in ("left", "right")]
    lc_rows = series["lc_state"]
    # the first stamped verdict of touchdown, else the latched message's arrival, else (a
    # detector lost, the controller's own load rule) the controller's first active state
    td_rows = ([t for t, v in series.get("verdict", []) if v]
               or [t for t, v in series["touchdown"] if v]
               or [t for t, v in lc_rows if len(v) > 7 and v[7] > 0.5][:1])
    slip_rows = series["slip"]
    slip = list(slip_rows[-1][1]) if slip_rows else []
    slip = (slip + [math.nan] * 4)[:4]
    # active (7) and clamped (8) in level_controller/state's layout
    pinned = [len(v) > 8 and v[7] > 0.5 and v[8] > 0.5 for _, v in lc_rows]
    t_e, est = arr("roll_est")
    summary = metrics.summarize(
        params,
        roll_t=t_r, roll=roll,
        contact_t=tuple(t for t, _ in contacts), normal=tuple(c[:, 0] for _, c in contacts),
        joint_t=t_q, q=q, effort=effort,
        lc_trigger_s=min(td_rows) if td_rows else math.inf,
        slip=slip[:2], slide_path=slip[2:],
        final_height_change=float(lc_rows[-1][1][2]) if lc_rows else math.nan,
        lc_t=[t for t, _ in lc_rows], lc_pinned=pinned,
        torque_tolerance=1.0 / 1023,  # efforts come through the load register
        estimate_t=t_e, estimate=est,
        run={
            "sim_duration_s": metrics.json_number(float(t_r[-1]) if len(t_r) else 0.0, 3),
            "wall_s": round(wall_s, 4),
            "physics_steps": int(round(duration / params.physics_dt)),
            "physics_dt_s": params.physics_dt,
            "control_rate_hz": params.control_rate_hz,
            "roll_source": "imu",
            "samples": {k: len(v) for k, v in series.items()},
        })
    # the nodes that stopped before the landing ended (a node graph can lose one; rlg sim can't)
    summary["lost_nodes"] = [{"node": name, "sim_time_s": round(t, 4), "exit_code": code}
                             for t, name, code in series.get("lost_nodes", [])]
    return summary


class GraphNotReadyError(RuntimeError):
    """The sim profile's nodes did not connect in time, or `exited` ({name: exit code})
    before the landing started."""

    def __init__(self, message: str, exited: dict[str, int] | None = None) -> None:
        super().__init__(message)
        self.exited = exited or {}


def wait_until_connected(node: Any, procs: dict[str, subprocess.Popen],
                         timeout_s: float, recording: bool = False,
                         executor: Any = None) -> None:
    """Wait until every node of the sim profile is up and connected, then start the clock.

    Up means: the controller publishes joint_commands, the detector subscribes joint_states
    (as do this monitor and, among `procs`, the visualizer and the recorder) and publishes
    touchdown, and sim/start answers. sim_plant refuses
    sim/start until DDS has matched those endpoints to its own; this asks again until it
    accepts.
    """
    import rclpy
    from std_srvs.srv import Trigger

    def spin_once(timeout_sec: float) -> None:
        if executor is None:
            rclpy.spin_once(node, timeout_sec=timeout_sec)
        else:
            executor.spin_once(timeout_sec=timeout_sec)

    client = node.create_client(Trigger, "sim/start")
    deadline = time.monotonic() + timeout_s
    last = ""
    while time.monotonic() < deadline:
        spin_once(0.05)
        dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
        if dead:
            raise GraphNotReadyError(f"nodes exited before the landing started: {dead}", dead)
        # the recorder subscribes everything too, the visualizer joint_states and the truth
        extra = (1 if recording else 0) + (1 if "gear_visualizer" in procs else 0)
        ready = (node.count_publishers("joint_commands") >= 1
                 and node.count_subscribers("joint_states") >= 2 + extra
                 and node.count_subscribers("sim/base_pose") >= 1 + extra
                 and node.count_publishers("touchdown") >= 1
                 and node.count_publishers("sim/base_pose") >= 1
                 and client.service_is_ready())
        if ready:
            future = client.call_async(Trigger.Request())
            answer_by = time.monotonic() + 5.0
            while not future.done() and time.monotonic() < answer_by:
                spin_once(0.05)
            answer = future.result() if future.done() else None
            if answer is not None and answer.success:
                return
            last = answer.message if answer is not None else "sim/start did not answer"
            time.sleep(0.05)
    raise GraphNotReadyError(f"the sim profile's nodes did not connect within {timeout_s:g} s"
                             + (f": {last}" if last else ""))


def run_sim_graph(params_file: Path, duration: float, rtf: float, log_dir: Path,
                  env: dict[str, str] | None = None, timeout_s: float | None = None,
                  on_tick: Any = None, record: Path | None = None, lockstep: bool = True,
                  visualizer: bool = True
                  ) -> tuple[dict[str, list], float, dict[str, int]]:
    """Run the sim profile for `duration` sim seconds; returns (series, wall_s, exit codes).

    on_tick(sim_time, procs) is called while it runs (tests use it to inject faults).
    lockstep: sim_plant holds its clock for each command (see sim_plant), so the landing does
    not depend on message latency or load. visualizer: False leaves the gear_visualizer out.
    """
    import rclpy
    from rclpy.parameter import Parameter

    from rlg_nodes.ros import launch_profiles as lp
    from rlg_nodes.ros.ros_util import make_executor

    procs = start_nodes("sim", params_file, log_dir, env=env, record=record,
                        visualizer=visualizer, extra={
        "sim_plant": [*lp.override("sim_plant", "real_time_factor", rtf),
                      *lp.override("sim_plant", "autostart", False),
                      *lp.override("sim_plant", "lockstep", lockstep)],
        # in lockstep the controller also waits for the detector's verdict on each sample
        "level_controller": lp.override("level_controller", "wait_for_detector", lockstep)})

    lp.apply_discovery_range("sim")  # the monitor below is a participant too
    rclpy.init()
    node = rclpy.create_node("launch_monitor", parameter_overrides=[
        Parameter("use_sim_time", value=True)])
    # The monitor takes every topic of the landing (about 1,500 messages a second at real
    # time): on the events executor, which builds no wait set per message, it keeps up.
    executor = make_executor("events")
    executor.add_node(node)
    rec = Recorder(node)
    try:
        wait_until_connected(node, procs, timeout_s=60.0, recording=record is not None,
                             executor=executor)
    except Exception as exc:
        if isinstance(exc, GraphNotReadyError) and exc.exited:
            wait_started_or_exited(procs, log_dir)
        codes = stop_nodes(procs)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        if isinstance(exc, GraphNotReadyError) and exc.exited:
            # the ones that stopped by themselves, also while the others were stopped
            failed = {n: c for n, c in codes.items() if n in exc.exited or c not in STOPPED_CODES}
            raise GraphNotReadyError("\n  ".join(
                ["nodes exited before the landing started:", *exit_report(failed, log_dir)]),
                failed) from exc
        raise
    started = time.monotonic()
    limit = timeout_s if timeout_s is not None else 60.0 + 3.0 * duration / max(rtf, 0.05)
    lost = rec.series.setdefault("lost_nodes", [])  # (sim time, node, exit code)
    try:
        while time.monotonic() - started < limit:
            executor.spin_once(timeout_sec=0.02)
            if on_tick is not None:
                on_tick(rec.now(), procs)
            # The sim clock, not the newest sample taken: samples may still be queued.
            if rec.now() >= duration:
                break
            for name, proc in procs.items():
                if proc.poll() is not None and name not in {n for _, n, _ in lost}:
                    lost.append((rec.now(), name, proc.returncode))
                    print(f"rlg launch: {name} stopped at sim time {rec.now():.3f} s "
                          f"(exit code {proc.returncode}) before the landing ended",
                          file=sys.stderr)
            if "sim_plant" in {n for _, n, _ in lost}:
                break
    finally:
        wall = time.monotonic() - started
        codes = stop_nodes(procs)
        _drain(rec, executor)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return to_the_end(rec.series, duration), wall, codes


#: The monitor's series that end with the landing: stamped with the state's sim time, or
#: on arrival by the monitor's clock (which runs ahead of queued messages). Not the latched
#: touchdown (a fallback, whenever it came) nor the lost nodes.
_TIMED = ("roll", "contact_left", "contact_right", "q", "effort", "verdict", "roll_est",
          "slip", "lc_state")


def to_the_end(series: dict[str, list], duration: float) -> dict[str, list]:
    """series with each timed one's rows (sim time [s], value) cut at `duration`: not what
    came while the monitor was still stopping the nodes. In lockstep the plant runs on
    until then: under a flaky-hunt's load 0.6 s on, and the deck landing's final height
    change (level_controller/state, timed on arrival) was that of 4.6 s, not 4 s."""
    for key in _TIMED:
        if key in series:
            series[key] = [r for r in series[key] if r[0] <= duration + 1e-9]
    return series


def _drain(rec: Recorder, executor: Any, quiet_s: float = 0.3, limit_s: float = 10.0) -> None:
    """Take what is still queued for the monitor, until nothing has come for quiet_s."""
    end = time.monotonic() + limit_s
    last, size = time.monotonic(), -1
    while time.monotonic() < end and time.monotonic() - last < quiet_s:
        executor.spin_once(timeout_sec=0.02)
        n = sum(len(v) for v in rec.series.values())
        if n != size:
            last, size = time.monotonic(), n


def run(args: argparse.Namespace) -> int:
    from rlg_sim.params.config import default_config_path
    from rlg_sim.params.params import load_params

    params_file = args.config if args.config is not None else default_config_path()
    try:
        params = load_params(params_file)
    except ConfigError as exc:
        print(f"rlg launch: {exc}", file=sys.stderr)
        return 2
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix=f"rlg-launch-{args.profile}-"))
    print(f"rlg launch: node logs in {log_dir}", file=sys.stderr)
    if args.profile == "hardware":  # the managed bring-up (rlg_nodes.bringup.lifecycle)
        from rlg_nodes.bringup.lifecycle import run_hardware

        return run_hardware(Path(params_file), log_dir, record=args.record,
                            duration_s=args.duration, visualizer=not args.no_visualizer)
    duration = args.duration if args.duration is not None else params.scenario.duration
    bag = args.record
    if args.out is not None and bag is None:
        bag = args.out / "bag"
        if bag.exists():  # the output directory's own bag, from an earlier run
            shutil.rmtree(bag)
        args.out.mkdir(parents=True, exist_ok=True)
    try:
        series, wall, codes = run_sim_graph(Path(params_file), duration, args.real_time_factor,
                                            log_dir, record=bag, lockstep=not args.no_lockstep,
                                            visualizer=not args.no_visualizer)
    except GraphNotReadyError as exc:
        print(f"rlg launch: {exc}", file=sys.stderr)
        return 1
    summary = summarize(series, params, duration, wall)
    summary["exit_codes"] = codes
    if bag is not None:
        summary["bag"] = str(bag)
    if args.out is not None:
        summary["files"] = [str(f) for f in _write_outputs(bag, args.out, params, summary)]
    if args.json:
        print(json.dumps(summary))
    else:
        from rlg_sim.loop.metrics import print_summary

        print_summary(summary)
        print(f"node exit codes: {codes}")
        for f in summary.get("files", []):
            print(f"wrote {f}")
    return 0 if summary["samples"]["roll"] > 0 else 1


def _write_outputs(bag: Path, out: Path, params: Any, summary: dict) -> list[Path]:
    """Figures 5-7 from the recorded bag (`rlg plot`'s reading and drawing), params.yaml
    (the model's parameters the graph ran, as `rlg sim --out` keeps them: `rlg animate`
    draws the run's own terrain from it) and summary.json."""
    from rlg_nodes.bags import read_landing, to_trace
    from rlg_nodes.bags.runs import RUN_PARAMS
    from rlg_sim.params.params import save_params
    from rlg_sim.views.figures import write_figures

    trace = to_trace(read_landing(bag, leg=params.leg), "node graph", align=False)
    files = [*write_figures([trace], out), save_params(params, out / RUN_PARAMS)]
    path = out / "summary.json"
    path.write_text(json.dumps({**summary, "files": [str(f) for f in [*files, path]]},
                               indent=2) + "\n")
    return [*files, path]
