"""Figures and comparisons from bags of real simulated landings; repair of a torn bag.

Two landings (8 and 12 degree slopes) are simulated with rlg_sim, published as the node graph's
topic contract by test/bag_publishers.py and recorded by bag_recorder, each pair on its own ROS
domain, once for the module. The CLI commands run as subprocesses on those bags.
"""

from __future__ import annotations

import bisect
import json
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import BIN, record_landing
from conftest import REPO, _next_domain_id
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from rlg_nodes.bags import (
    BagError,
    BagWriter,
    compare,
    mcap_path,
    read_landing,
    repair,
    to_trace,
)
from rlg_sim import load_params
from rlg_sim.views.figures import Trace

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SLOPES = (8.0, 12.0)
DURATION_S = 3.0
RATE_HZ = 200.0


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(_next_domain_id()),
               ROS_LOG_DIR=str(tmp / "ros_log"), PYTHONUNBUFFERED="1",
               AMENT_PREFIX_PATH=env.get("AMENT_PREFIX_PATH", sys.prefix),
               PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]))
    return env


@pytest.fixture(scope="module")
def landings(tmp_path_factory) -> dict[float, tuple[Path, dict]]:
    """{slope_deg: (bag, publisher JSON)}, the two landings recorded side by side."""
    root = tmp_path_factory.mktemp("landings")

    def one(slope: float):
        d = root / f"s{slope:g}"
        d.mkdir()
        return record_landing(_env(d), d, f"slope{slope:g}", slope, DURATION_S, RATE_HZ)

    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(one, SLOPES))
    return dict(zip(SLOPES, results, strict=True))


def _rlg(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "rlg"), *args], capture_output=True, text=True,
                          timeout=120, env=env)


def test_landing_bags_hold_the_whole_topic_contract(landings):
    for bag, result in landings.values():
        published = {"/" + t.lstrip("/"): n for t, n in result["published"].items()}
        with Reader(bag) as reader:
            conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(published)
        expected_types = {"/imu/data": "sensor_msgs/msg/Imu",
                          "/joint_states": "sensor_msgs/msg/JointState",
                          "/touchdown": "std_msgs/msg/Bool",
                          "/level_controller/state": "std_msgs/msg/Float64MultiArray",
                          "/sim/base_pose": "geometry_msgs/msg/PoseStamped",
                          "/sim/contact/left": "geometry_msgs/msg/WrenchStamped",
                          "/sim/contact/right": "geometry_msgs/msg/WrenchStamped",
                          "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
                          "/clock": "rosgraph_msgs/msg/Clock"}
        for topic, msgtype in expected_types.items():
            assert conns[topic].msgtype == msgtype
        for topic, n in published.items():
            if topic.startswith("/imu/") or topic == "/joint_commands":  # best effort
                assert conns[topic].msgcount >= 0.95 * n, topic
            else:
                assert conns[topic].msgcount == n, topic


def test_bag_signals_are_the_simulated_landing(landings):
    """What read_landing gets back is the simulation's own series, sample for sample."""
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
    from rlg_sim.loop.landing import run_landing
    from rlg_sim.params.params import load_params

    bag, result = landings[12.0]
    params = load_params().with_overrides({
        "terrain.kind": "slope", "terrain.slope_rad": math.radians(12.0),
        "scenario.duration_s": DURATION_S})
    run = run_landing(params, record=True,
                      roll_sensor=ImuRollSensor(seed=0, **imu_options_from_config(None)))
    step = int(round(1.0 / (RATE_HZ * params.control_dt)))
    rows = np.arange(0, len(run.series["t"]), step)
    sig = read_landing(bag)
    assert sig.q.shape == (len(rows), 4)
    np.testing.assert_array_equal(sig.q, run.series["q"][rows, 0])
    np.testing.assert_array_equal(sig.effort, run.series["tau"][rows, 0])
    np.testing.assert_allclose(sig.leg_length, run.series["leg_length"][rows, 0], atol=1e-12)
    np.testing.assert_array_equal(sig.roll, run.series["roll"][rows, 0])
    # sim/base_pose in REP 103's world (planar x is -y), read back as the planar base
    base = run.series["base"][rows, 0]
    np.testing.assert_allclose(sig.base_xy, np.stack([base.real, base.imag], -1), atol=1e-12)
    # Times are the rows' on the landing's timeline (stamp0_ns plus sim time), read from the
    # joint_states stamps: exactly, however late the messages reached the recorder.
    def row_s(n: int) -> float:
        sec, nanosec = divmod(result["stamp0_ns"] + int(round(run.series["t"][rows[n]] * 1e9)),
                              10**9)
        return sec + 1e-9 * nanosec

    np.testing.assert_array_equal(sig.joint_t, [row_s(n) for n in range(len(rows))])
    msgs = _messages(bag, "/joint_states", "/touchdown", "/sim/contact/left",
                     "/sim/contact/right")
    # touchdown: the recorder received the one true touchdown after the publisher sent it,
    # and it is timed when it came, by the newest joint_states stamp the recorder had then:
    # that of the row it was sent in (the replay sends it after that row's joint_states
    # reached the recorder, and the next row only once it has)
    td_ns = [t for t, m in msgs["/touchdown"] if m.data]
    assert len(td_ns) == 1 and td_ns[0] >= result["touchdown_ns"]
    newest = bisect.bisect_left([t for t, _ in msgs["/joint_states"]], td_ns[0]) - 1
    assert newest == result["touchdown_row"]
    assert sig.touchdown_s == sig.joint_t[newest] == row_s(newest)
    # first contact: the stamp of the first replayed row with a foot on the ground, the
    # row where the simulation has one, sent before the touchdown
    contact = min((m.header.stamp.sec, m.header.stamp.nanosec, n)
                  for topic in ("/sim/contact/left", "/sim/contact/right")
                  for n, (_, m) in enumerate(msgs[topic]) if m.wrench.force.z > 0.0)
    sec, nanosec, contact_row = contact
    normal = run.series["normal"][rows, 0]
    assert contact_row == int(np.argmax((normal > 0.0).any(axis=1)))
    assert sig.first_contact_s == row_s(contact_row) == sec + 1e-9 * nanosec
    assert sec * 10**9 + nanosec == result["first_contact_ns"] <= result["touchdown_ns"]
    # The detector fires after first contact, within its debounce and one replayed sample
    # (on the simulation's clock: row period step * control_dt).
    period_s = step * params.control_dt
    gap_s = (result["touchdown_row"] - contact_row) * period_s
    assert 0.0 <= gap_s <= params.touchdown.debounce_s + period_s
    assert sig.lc_active[-1] and not sig.lc_active[0]
    # imu/data is best effort (sensor-data QoS, as the contract has it): a loaded machine may
    # drop a sample on the way, which no recorder can get back. So each recorded sample is
    # checked against its row, found by its stamp: the row's (reliable, complete)
    # joint_states carries the same one. The share that arrives is the contract test's.
    stamped = _messages(bag, "/joint_states", "/imu/data")
    row_of = {(m.header.stamp.sec, m.header.stamp.nanosec): n
              for n, (_, m) in enumerate(stamped["/joint_states"])}
    assert len(row_of) == len(rows)
    imu_rows = [row_of[(m.header.stamp.sec, m.header.stamp.nanosec)]
                for _, m in stamped["/imu/data"]]
    assert imu_rows == sorted(set(imu_rows))  # in order, none twice
    imu = read_landing(bag, roll_source="imu")
    np.testing.assert_allclose(imu.roll, run.series["roll_measured"][rows[imu_rows], 0],
                               atol=1e-12)
    np.testing.assert_array_equal(imu.roll_t, sig.joint_t[imu_rows])


def test_plot_draws_figures_5_to_7_from_bags_overlaid(landings, tmp_path):
    b8, b12 = landings[8.0][0], landings[12.0][0]
    out = tmp_path / "svg"
    r = _rlg("plot", str(b8), str(b12), "--out", str(out), "--format", "svg",
             "--labels", "8 deg,12 deg")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig5_inclination_legs.svg", "fig6_joint_angles.svg",
                     "fig7_joint_torques.svg"]
    for p in out.iterdir():
        text = p.read_text()
        assert "8 deg" in text and "12 deg" in text  # one legend entry per bag
        assert "time from touchdown [s]" in text
    assert "inclination [deg]" in (out / "fig5_inclination_legs.svg").read_text()
    assert "left_hip [N m]" in (out / "fig7_joint_torques.svg").read_text()

    png = tmp_path / "png"
    r = _rlg("plot", str(b12), "--out", str(png))
    assert r.returncode == 0, r.stderr
    for name in ("fig5_inclination_legs.png", "fig6_joint_angles.png",
                 "fig7_joint_torques.png"):
        assert (png / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_8_against_12_degrees_has_the_expected_signs(landings):
    (b8, r8), (b12, r12) = landings[8.0], landings[12.0]
    r = _rlg("compare", str(b8), str(b12), "--json", "--labels", "8 deg,12 deg")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    s = c["signals"]
    left, right, roll = s["left_leg_length"], s["right_leg_length"], s["roll"]
    # the uphill left leg shortens, the right one lengthens, both more on the steeper slope
    assert left["b"]["change"] < left["a"]["change"] < 0
    assert right["b"]["change"] > right["a"]["change"] > 0
    assert left["b"]["excursion"] > left["a"]["excursion"]
    assert roll["b"]["excursion"] > roll["a"]["excursion"]
    assert left["rms_diff"] > 0.002 and right["rms_diff"] > 0.002
    assert left["peak_diff"] < 0 < right["peak_diff"]
    assert roll["a"]["settle_s"] is not None and roll["b"]["settle_s"] is not None
    # the bag's height changes agree with the simulation's own summary
    for sig, res in (("a", r8), ("b", r12)):
        for leg in ("left", "right"):
            want = res["summary"]["leg_height_change_m"][leg]
            assert abs(s[f"{leg}_leg_length"][sig]["change"] - want) < 0.003
    assert any(v.startswith("the left leg moves more in 12 deg") for v in c["verdicts"])

    table = _rlg("compare", str(b8), str(b12))
    assert table.returncode == 0, table.stderr
    assert "left_leg_length" in table.stdout and "the right leg moves more" in table.stdout


def test_a_simulation_run_and_the_bag_of_its_landing_line_up(landings, tmp_path):
    """`rlg sim --out` of the landing the 12 degree bag replays: compared, the two differ by
    the bag's sampling only, and are aligned at the same detected touchdown."""
    bag, result = landings[12.0]
    run = tmp_path / "sim12"
    r = _rlg("sim", "--slope", "12", "--duration", f"{DURATION_S:g}", "--out", str(run))
    assert r.returncode == 0, r.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["lc_trigger_s"] == result["summary"]["lc_trigger_s"]  # the same landing
    r = _rlg("compare", str(run), str(bag), "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["kinds"] == ["sim_run", "bag"] and c["labels"] == ["sim12", "slope12"]
    # The bag's touchdown comes with the first replayed row at or after the run's detection
    # (rows every `step` control periods): the bag is aligned that much later, so it seems
    # to react that much earlier, and by nothing else.
    dt = load_params().control_dt
    step = int(round(1.0 / (RATE_HZ * dt)))
    detect = int(round(summary["lc_trigger_s"] / dt))
    late_s = (step * result["touchdown_row"] - detect) * dt
    assert 0.0 <= late_s < step * dt
    s = c["signals"]
    for name in ("roll", "left_leg_length", "right_leg_length"):
        assert s[name]["lag_s"] == pytest.approx(-late_s, abs=0.0011), name
    for leg in ("left", "right"):  # at the window's end, a few ms apart on the landing's clock
        key = f"{leg}_leg_length"
        assert s[key]["b"]["final"] == pytest.approx(s[key]["a"]["final"], abs=1e-4)
        assert s[key]["rms_diff"] < 5e-4
    assert s["roll"]["b"]["excursion"] == pytest.approx(s["roll"]["a"]["excursion"],
                                                        abs=math.radians(0.05))
    assert s["roll"]["b"]["settle_s"] == pytest.approx(s["roll"]["a"]["settle_s"],
                                                       abs=step * dt + late_s)
    out = tmp_path / "fig"
    r = _rlg("plot", str(run), str(bag), "--out", str(out), "--format", "svg")
    assert r.returncode == 0, r.stderr
    fig5 = (out / "fig5_inclination_legs.svg").read_text()
    assert "sim12 roll" in fig5 and "slope12 roll" in fig5


def test_launch_run_directories_are_named_after_the_run(landings, tmp_path):
    """Two `rlg launch sim --out runs/A` and `runs/B` directories (their bags at runs/*/bag)
    show as A and B, not bag and bag, in the JSON, the table and the verdicts."""
    runs = tmp_path / "runs"
    for name, slope in (("A", 8.0), ("B", 12.0)):
        shutil.copytree(landings[slope][0], runs / name / "bag")
        (runs / name / "summary.json").write_text(json.dumps(landings[slope][1]["summary"]))
    a, b = str(runs / "A" / "bag"), str(runs / "B" / "bag")
    r = _rlg("compare", a, b, "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["A", "B"] and c["kinds"] == ["bag", "bag"]
    assert any(v.startswith("the left leg moves more in B: ") for v in c["verdicts"])
    assert not any("bag" in v for v in c["verdicts"])
    table = _rlg("compare", a, b)
    assert table.returncode == 0, table.stderr
    assert table.stdout.startswith("A = A, B = B;")
    # the run directories themselves, as `rlg launch --out` names them
    r = _rlg("compare", str(runs / "A"), str(runs / "B"), "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["A", "B"] and c["kinds"] == ["launch_run", "launch_run"]
    out = tmp_path / "fig"
    r = _rlg("plot", a, b, "--out", str(out), "--format", "svg")
    assert r.returncode == 0, r.stderr
    fig5 = (out / "fig5_inclination_legs.svg").read_text()
    assert "A roll" in fig5 and "B roll" in fig5 and "bag roll" not in fig5
    # the same run name under two parents: told apart by the parent
    shutil.copytree(runs / "A", tmp_path / "other" / "A")
    r = _rlg("compare", a, str(tmp_path / "other" / "A" / "bag"), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["labels"] == ["runs/A", "other/A"]


def _messages(bag: Path, *topics: str) -> dict[str, list]:
    """(log time ns, decoded message) of `topics` in the bag, by topic, read by rosbags."""
    out: dict[str, list] = {t: [] for t in topics}
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in out]
        for conn, t_ns, data in reader.messages(connections=conns):
            out[conn.topic].append((t_ns, TYPESTORE.deserialize_cdr(data, conn.msgtype)))
    return out


def _shifted(tr: Trace, by_s: float, label: str) -> Trace:
    return Trace(label, tr.t + by_s, tr.roll, tr.leg_length, tr.q, tr.tau, tr.lc_active,
                 tr.touchdown_s)


def test_compare_measures_a_delay_and_nothing_between_equal_landings(landings):
    a = to_trace(read_landing(landings[12.0][0]), "sim")
    same = compare(a, _shifted(a, 0.0, "copy"))
    for entry in same["signals"].values():
        assert entry["rms_diff"] == pytest.approx(0.0, abs=1e-12)
        assert entry["lag_s"] == 0.0
    late = compare(a, _shifted(a, 0.040, "prototype"))
    assert late["signals"]["roll"]["lag_s"] == pytest.approx(0.040, abs=0.002)
    assert late["signals"]["left_leg_length"]["lag_s"] == pytest.approx(0.040, abs=0.002)
    assert late["verdicts"][0].startswith("prototype reacts slower than sim")
    early = compare(a, _shifted(a, -0.030, "prototype"))
    assert early["signals"]["roll"]["lag_s"] == pytest.approx(-0.030, abs=0.002)


def _float64(x: float) -> bytes:
    msg = TYPESTORE.types["std_msgs/msg/Float64"](data=x)
    return bytes(TYPESTORE.serialize_cdr(msg, "std_msgs/msg/Float64"))


def test_repair_recovers_every_flushed_chunk_of_a_torn_file(tmp_path):
    live = tmp_path / "live"
    w = BagWriter(live, chunk_bytes=4096)
    w.open()
    conn = w.add_topic("/sim/roll", "std_msgs/msg/Float64")
    for k in range(300):
        w.write(conn, 10**9 + k * 10**6, _float64(float(k)))
    w.flush()
    # what a SIGKILL now leaves on disk, plus half a record from a torn write
    torn = tmp_path / "torn"
    torn.mkdir()
    data = mcap_path(live).read_bytes()
    mcap_path(torn).write_bytes(data + b"\x06" + (5000).to_bytes(8, "little") + b"\x00" * 100)
    for k in range(300, 350):
        w.write(conn, 10**9 + k * 10**6, _float64(float(k)))
    w.close()

    with pytest.raises(BagError, match="rlg bag repair"):
        read_landing(torn)
    report = repair(torn)
    assert report.counts == {"/sim/roll": 300}
    assert report.start_ns == 10**9 and report.end_ns == 10**9 + 299 * 10**6
    with Reader(torn) as reader:
        values = [TYPESTORE.deserialize_cdr(d, c.msgtype).data for c, _, d in reader.messages()]
        conn_read = reader.connections[0]
    assert values == [float(k) for k in range(300)]
    assert conn_read.digest == TYPESTORE.hash_rihs01("std_msgs/msg/Float64")
    with pytest.raises(BagError, match="nothing to repair"):
        repair(torn)
    # the finished writer's bag is complete, with the 50 messages after the tear as well
    with Reader(live) as reader:
        assert reader.message_count == 350


def test_cli_refuses_what_is_not_a_landing_bag(tmp_path, landings):
    r = _rlg("plot", str(tmp_path / "missing"), "--out", str(tmp_path))
    assert r.returncode == 2 and "not a bag directory" in r.stderr
    only_roll = tmp_path / "roll_only"
    w = BagWriter(only_roll)
    w.open()
    w.write(w.add_topic("/sim/roll", "std_msgs/msg/Float64"), 1, _float64(0.0))
    w.close()
    r = _rlg("compare", str(only_roll), str(landings[8.0][0]))
    assert r.returncode == 2 and "no joint_states" in r.stderr
    r = _rlg("bag", "repair", str(landings[8.0][0]))
    assert r.returncode == 2 and "nothing to repair" in r.stderr
    info = _rlg("bag", "info", str(landings[8.0][0]), "--json")
    assert info.returncode == 0, info.stderr
    d = json.loads(info.stdout)
    assert d["version"] == 9 and d["topics"]["/joint_states"]["type"] == \
        "sensor_msgs/msg/JointState"
    copy = tmp_path / "copy"
    shutil.copytree(landings[8.0][0], copy)
    (copy / "metadata.yaml").unlink()
    r = _rlg("plot", str(copy), "--out", str(tmp_path / "f"))
    assert r.returncode == 2 and "rlg bag repair" in r.stderr
