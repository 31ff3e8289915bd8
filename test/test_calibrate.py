"""`rlg calibrate` against the emulated devices (the MPU-6050 register emulator behind the
smbus2 interface, the AX-18A Protocol 1.0 emulator on a pty through the real dynamixel_sdk),
its arithmetic (rlg_nodes.bringup.calibration) on seeded data, and the parameter-file edit
that writes the results (rlg_sim.params.config_edit)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from rlg_nodes.bringup.calibration import (
    CalibrationRefusedError,
    calibrate_imu,
    calibrate_joints,
    calibrate_touchdown,
    named_pose,
    value_lines,
)
from rlg_nodes.cli import build_parser
from rlg_nodes.commands import calibrate
from rlg_nodes.drivers.mpu6050 import Mounting
from rlg_nodes.emulators.ax18 import ServoBusEmulator
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator
from rlg_sim import load_params
from rlg_sim.model.touchdown import TouchdownDetector
from rlg_sim.params.config import default_config_path
from rlg_sim.params.config_edit import ConfigEditError, set_values

G = 9.81
IDS = (1, 2, 3, 4)
OFFSETS = np.array([-2.4, 1.2, 2.65, -1.35])  # the servo angles at joint zero [rad]
DIRECTIONS = np.array([1, 1, -1, -1])
TICK_RAD = math.radians(300.0) / 1023


@pytest.fixture(scope="module")
def params():
    return load_params()


def _run(argv: list[str], **kw) -> int:
    return calibrate.run(build_parser().parse_args(["calibrate", *argv]), **kw)


# -- the parameter-file edit --------------------------------------------------------------------
def test_set_values_changes_only_those_lines_and_keeps_the_comments():
    text = default_config_path().read_text()
    new = set_values(text, "servo_bridge", {"zero_offsets_rad": [-2.5, 1.3, 2.6, -1.2],
                                            "baud_rate": 57600})
    new = set_values(new, "/**", {"touchdown.effort_threshold_nm": 0.3}, note="measured")
    new = set_values(new, "bag_recorder", {"topics": ["joint_states", "imu/data"]})
    old_lines, new_lines = text.splitlines(), new.splitlines()
    changed = [ln for ln in new_lines if ln not in old_lines]
    assert changed == [
        "      # measured",
        "      effort_threshold_nm: 0.3",
        "    baud_rate: 57600           # AX-18A factory rate (baud register 1)",
        "    zero_offsets_rad: [-2.5, 1.3, 2.6, -1.2]",
        "    topics: [joint_states, imu/data]",
    ]
    # Every comment of the file is still there, and the rest parses as before.
    assert [ln for ln in old_lines if ln.lstrip().startswith("#")] == [
        ln for ln in new_lines if ln.lstrip().startswith("#") and ln.strip() != "# measured"]
    doc = yaml.safe_load(new)
    assert doc["servo_bridge"]["ros__parameters"]["baud_rate"] == 57600
    assert doc["/**"]["ros__parameters"]["touchdown"]["effort_threshold_nm"] == 0.3
    assert doc["/**"]["ros__parameters"]["touchdown"]["effort_release_nm"] == 0.1


def test_set_values_refuses_keys_it_does_not_find_by_name():
    text = default_config_path().read_text()
    with pytest.raises(ConfigEditError, match="no key 'zero_offset_rad'"):
        set_values(text, "servo_bridge", {"zero_offset_rad": [0.0] * 4})
    with pytest.raises(ConfigEditError, match="no key 'touchdwn'"):
        set_values(text, "/**", {"touchdwn.effort_threshold_nm": 0.3})
    with pytest.raises(ConfigEditError, match="group of keys"):
        set_values(text, "/**", {"touchdown": 0.3})
    with pytest.raises(ConfigEditError, match="finite"):
        set_values(text, "/**", {"touchdown.effort_threshold_nm": math.nan})


# -- IMU ------------------------------------------------------------------------------------------
def _rest_samples(rng, n, mean_accel, gyro_bias, sd_a=0.03, sd_w=0.001):
    return (rng.normal(mean_accel, sd_a, (n, 3)), rng.normal(gyro_bias, sd_w, (n, 3)))


def test_imu_offsets_are_what_is_left_of_gravity_along_the_mounting():
    rng = np.random.default_rng(16)
    offset, bias = np.array([0.12, -0.08, 0.15]), np.array([0.02, -0.01, 0.005])
    # Mounted with the sensor's -y up and +z forward: gravity reads along -y.
    mounting = Mounting("+z", "-y")
    up = np.asarray(mounting.to_sensor((0, 0, 1)))
    a, w = _rest_samples(rng, 2000, G * up + offset, bias)
    cal = calibrate_imu(a, w, mounting, G, 0.01, 0.2)
    assert cal.problems == [] and cal.up_axis_found == "-y"
    np.testing.assert_allclose(cal.accel_offset_mps2, offset, atol=4 * 0.03 / math.sqrt(2000))
    np.testing.assert_allclose(cal.gyro_mean, bias, atol=4 * 0.001 / math.sqrt(2000))
    assert cal.values == {"imu_node": {"accel_offset_mps2": [
        round(float(v), 4) for v in cal.accel_offset_mps2]}}


def test_imu_names_a_wrong_mounting_and_a_tilt_instead_of_writing_an_offset():
    rng = np.random.default_rng(17)
    a, w = _rest_samples(rng, 500, (0.0, -G, 0.0), (0.0, 0.0, 0.0))
    cal = calibrate_imu(a, w, Mounting(), G, 0.01, 0.2)
    assert cal.accel_offset_mps2 is None and cal.up_axis_found == "-y"
    assert "mount_up_axis" in cal.problems[0] and '"-y"' in cal.problems[0]
    assert cal.values == {"imu_node": {"mount_up_axis": "-y"}}
    tilt = math.radians(5.0)
    a, w = _rest_samples(rng, 500, (0.0, G * math.sin(tilt), G * math.cos(tilt)), (0, 0, 0))
    cal = calibrate_imu(a, w, Mounting(), G, 0.01, 0.2)
    assert cal.accel_offset_mps2 is None and "5.0 deg from level" in cal.problems[0]
    assert cal.tilt_rad == pytest.approx(tilt, abs=0.01)


def test_imu_refuses_when_the_gear_moves():
    rng = np.random.default_rng(18)
    a, w = _rest_samples(rng, 500, (0.0, 0.0, G), (0.0, 0.0, 0.0))
    w[:, 0] += 0.05 * np.sin(np.linspace(0, 20, 500))  # rocking about x
    with pytest.raises(CalibrationRefusedError, match="the gear moved.*rate.*sensor x"):
        calibrate_imu(a, w, Mounting(), G, 0.01, 0.2)


def test_rlg_calibrate_imu_finds_the_emulated_chips_offsets_and_bias(tmp_path, capsys):
    """Through the real driver: the emulator's accelerometer bias is the offset found, its
    gyro zero-rate offset the bias, and --write puts the offset into the file."""
    bias = (0.15, -0.1, 0.2)
    chip = Mpu6050Emulator(seed=3, accel_bias_mps2=bias, time_mode="per_read")
    chip.set_motion((0.0, 0.0, G), (0.0, 0.0, 0.0))
    path = tmp_path / "gear.yaml"
    path.write_text(default_config_path().read_text())
    code = _run(["imu", "--config", str(path), "--samples", "400", "--json", "--write",
                 str(path)], imu_bus=chip)
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["ok"] and out["problems"] == []
    np.testing.assert_allclose(out["values"]["imu_node"]["accel_offset_mps2"], bias, atol=0.02)
    np.testing.assert_allclose(out["measured"]["gyro_bias_rad_s"], chip.gyro_bias_rad_s,
                               atol=0.003)
    written = yaml.safe_load(path.read_text())["imu_node"]["ros__parameters"]
    assert written["accel_offset_mps2"] == out["values"]["imu_node"]["accel_offset_mps2"]
    assert "# rlg calibrate imu" in path.read_text()


class ShakenChip(Mpu6050Emulator):
    """An MPU-6050 on a gear that rocks about x while it is read (the emulator, moved)."""

    reads = 0

    def read_i2c_block_data(self, i2c_addr, register, length, force=None):
        self.reads += 1
        self.set_motion((0.0, 0.0, G), (0.3 * math.sin(self.reads / 5.0), 0.0, 0.0))
        return super().read_i2c_block_data(i2c_addr, register, length, force)


def test_rlg_calibrate_imu_refuses_a_moving_gear_and_writes_nothing(tmp_path, capsys):
    path = tmp_path / "gear.yaml"
    path.write_text(default_config_path().read_text())
    before = path.read_text()
    code = _run(["imu", "--config", str(path), "--samples", "200", "--write", str(path)],
                imu_bus=ShakenChip(seed=4, time_mode="per_read"))
    out = capsys.readouterr().out
    assert code == 1 and "refused: the gear moved" in out
    assert path.read_text() == before


def test_rlg_calibrate_imu_names_a_chip_that_is_not_an_mpu6050(capsys):
    chip = Mpu6050Emulator(seed=5, time_mode="per_read")
    chip.set_who_am_i(0x70)
    assert _run(["imu", "--samples", "20"], imu_bus=chip) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rlg calibrate imu: ") and "0x70" in err and "\n" not in err


# -- joints ---------------------------------------------------------------------------------------
def test_joint_offsets_and_directions_from_two_poses(params):
    a, b = named_pose("straight-down", params), named_pose("descent", params)
    servo_a, servo_b = OFFSETS + DIRECTIONS * a, OFFSETS + DIRECTIONS * b
    lo, hi = [1.2, -2.6, 1.2, -2.6], [3.0, -0.2, 3.0, -0.2]
    cal = calibrate_joints(servo_a, a, [1, 1, 1, 1], lo, hi, params, servo_b, b)
    np.testing.assert_allclose(cal.offsets, OFFSETS, atol=1e-12)
    np.testing.assert_array_equal(cal.directions, DIRECTIONS)
    assert cal.measured_directions.all() and cal.problems == []
    # One pose only: the file's directions are kept (and wrong ones give wrong offsets).
    cal = calibrate_joints(servo_a, a, DIRECTIONS, lo, hi, params)
    np.testing.assert_allclose(cal.offsets, OFFSETS, atol=1e-12)
    assert not cal.measured_directions.any()


def test_joint_limits_are_checked_against_the_servo_and_the_level_controllers_reach(params):
    a = named_pose("straight-down", params)
    # A hip horn 2.5 rad round: its upper limit falls outside the servo's 300 degrees.
    offsets = OFFSETS + np.array([2.5, 0.0, 0.0, 0.0])
    cal = calibrate_joints(offsets + DIRECTIONS * a, a, DIRECTIONS, [1.2, -2.6, 1.2, -2.6],
                           [3.0, -0.2, 3.0, -0.2], params)
    assert any(p.startswith("left_hip: its upper limit") for p in cal.problems)
    # A knee limit that cuts off the descent posture (-1.29 rad).
    cal = calibrate_joints(OFFSETS + DIRECTIONS * a, a, DIRECTIONS, [1.2, -2.6, 1.2, -1.0],
                           [3.0, -0.2, 3.0, -0.2], params)
    assert any(p.startswith("right_knee: the descent posture needs") for p in cal.problems)


def test_a_second_pose_the_servo_did_not_follow_is_named(params):
    a, b = named_pose("straight-down", params), named_pose("descent", params)
    servo_a, servo_b = OFFSETS + DIRECTIONS * a, OFFSETS + DIRECTIONS * b
    servo_b[1] = servo_a[1] + 0.3  # the left knee turned 0.3 rad for a 1.29 rad pose change
    cal = calibrate_joints(servo_a, a, DIRECTIONS, [1.2, -2.6, 1.2, -2.6],
                           [3.0, -0.2, 3.0, -0.2], params, servo_b, b)
    assert len(cal.problems) == 1 and cal.problems[0].startswith("left_knee: the poses")
    assert not cal.measured_directions[1] and cal.measured_directions[[0, 2, 3]].all()


@pytest.fixture
def servos(tmp_path):
    emu = ServoBusEmulator(IDS, link_path=tmp_path / "ttyDXL").start()
    yield emu
    emu.close()


def _pose(emu, q):
    for k, i in enumerate(IDS):
        emu.set_position(i, OFFSETS[k] + DIRECTIONS[k] * q[k])


def test_rlg_calibrate_joints_on_the_emulated_servos_writes_the_file(servos, tmp_path, params,
                                                                      capsys):
    """The servos as mounted (OFFSETS, DIRECTIONS), the file's offsets wrong and its
    directions all +1: two poses give both, to the position register's resolution."""
    path = tmp_path / "gear.yaml"
    doc_text = default_config_path().read_text()
    path.write_text(set_values(doc_text, "servo_bridge", {"directions": [1, 1, 1, 1]}))
    prompts = []

    def wait(prompt):
        prompts.append(prompt)
        _pose(servos, named_pose("straight-down" if len(prompts) == 1 else "descent", params))

    code = _run(["joints", "--config", str(path), "--port", str(tmp_path / "ttyDXL"),
                 "--pose", "straight-down", "--then", "descent", "--write", str(path)],
                wait=wait)
    cap = capsys.readouterr()
    out = cap.out
    assert code == 0, cap
    assert len(prompts) == 2 and "Torque is off" in prompts[0]
    bridge = yaml.safe_load(path.read_text())["servo_bridge"]["ros__parameters"]
    np.testing.assert_allclose(bridge["zero_offsets_rad"], OFFSETS, atol=TICK_RAD)
    assert bridge["directions"] == list(DIRECTIONS)
    assert "zero_offsets_rad: [" in out and "written into" in out
    # The servos were left limp, as posed by hand.
    assert all(servos.register(i, "torque_enable") == 0 for i in IDS)


def test_rlg_calibrate_joints_names_a_missing_servo_and_a_bad_pose(tmp_path, capsys):
    emu = ServoBusEmulator((1, 2, 4), link_path=tmp_path / "ttyDXL").start()
    try:
        code = _run(["joints", "--port", str(tmp_path / "ttyDXL")], wait=lambda _: None)
    finally:
        emu.close()
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("rlg calibrate joints: ") and "3" in err
    assert _run(["joints", "--pose", "1.5,0"]) == 2
    err = capsys.readouterr().err.strip()
    assert "pose '1.5,0'" in err and "straight-down" in err and "\n" not in err
    assert _run(["joints", "--port", str(tmp_path / "nothing")]) == 2
    assert "nothing" in capsys.readouterr().err


# -- touchdown ------------------------------------------------------------------------------------
def test_the_suggested_threshold_keeps_the_detector_quiet_on_its_own_noise(params):
    """Seeded in-flight noise: at the suggested threshold the detector (the nodes' own)
    never declares contact over a fresh minute of the same noise, and a landing's load
    (0.4 N m at the hip, the file's figure) still trips it."""
    rng = np.random.default_rng(19)
    dt, sd = 0.01, 0.02
    hold = np.array([0.08, 0.05, -0.08, -0.05])
    cal = calibrate_touchdown(rng.normal(hold, sd, (1000, 4)), dt, params)
    assert cal.threshold >= 6 * sd and cal.threshold == round(cal.threshold, 2)
    assert cal.release == pytest.approx(cal.threshold * 0.1 / 0.25, abs=1e-3)
    np.testing.assert_allclose(cal.mean, hold, atol=0.005)
    np.testing.assert_allclose(cal.std, sd, rtol=0.1)
    tuned = params.with_overrides({"touchdown.effort_threshold_nm": cal.threshold,
                                   "touchdown.effort_release_nm": cal.release})
    det = TouchdownDetector(tuned.touchdown)
    for row in rng.normal(hold, sd, (6000, 4)):
        det.update(row.reshape(1, 2, 2), dt)
    assert not det.touchdown[0]
    for row in rng.normal(hold + [0.4, 0.0, 0.0, 0.0], sd, (50, 4)):
        det.update(row.reshape(1, 2, 2), dt)
    assert det.touchdown[0] and det.first_leg[0] == 0
    # The file's 0.25 N m is above this noise's need: no problem reported.
    assert cal.problems == [] and cal.threshold < 0.25


def test_touchdown_refuses_a_gear_that_touched_and_names_a_threshold_below_the_noise(params):
    rng = np.random.default_rng(20)
    e = rng.normal(0.0, 0.005, (300, 4))
    e[150:, 0] += 0.6  # a foot on the ground: the hip takes load
    with pytest.raises(CalibrationRefusedError,
                       match=r"load on left_hip changed by 0\.[56]\d\d N m"):
        calibrate_touchdown(e, 0.01, params)
    noisy = params.with_overrides({"touchdown.effort_threshold_nm": 0.1,
                                   "touchdown.effort_release_nm": 0.05})
    cal = calibrate_touchdown(rng.normal(0.0, 0.03, (300, 4)), 0.01, noisy)
    assert cal.threshold >= 0.18 and "in-flight touchdowns are likely" in cal.problems[0]
    with pytest.raises(CalibrationRefusedError, match="at least 1 s"):
        calibrate_touchdown(e[:50], 0.01, params)


def test_rlg_calibrate_touchdown_reads_the_holding_servos_loads(servos, tmp_path, capsys):
    """The legs' weight on the emulated servos (an external torque on each): the efforts'
    means carry it in the joint frame (direction applied), and the servos hold while read."""
    _pose(servos, [2.58, -1.29, 2.58, -1.29])
    weight = {1: -0.12, 2: 0.05, 3: 0.12, 4: -0.05}  # servo frame [N m]
    for i, nm in weight.items():
        servos.set_external_torque(i, nm)
    # 150 reads of 4 servos from an emulator thread of this process: on a loaded machine
    # a reply can take longer than the 16 ms latency timer's timeout (34 ms), as in the
    # servo_bridge graph test, so the reply timeout here is 102 ms
    config = tmp_path / "gear.yaml"
    config.write_text(set_values(default_config_path().read_text(), "servo_bridge",
                                 {"latency_timer_ms": 50}))
    code = _run(["touchdown", "--config", str(config), "--port", str(tmp_path / "ttyDXL"),
                 "--duration", "1.5", "--json"])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    out = json.loads(printed.out)
    # The servos hold against the weight: their effort is its opposite, in the joint frame.
    want = [-DIRECTIONS[k] * weight[i] for k, i in enumerate(IDS)]
    np.testing.assert_allclose(out["measured"]["effort_mean_nm"], want, atol=0.03)
    td = out["values"]["/**"]
    assert td["touchdown.effort_threshold_nm"] >= 0.05
    assert all(servos.register(i, "torque_enable") == 0 for i in IDS)  # left limp after


def test_value_lines_nest_dotted_keys_under_their_section():
    lines = value_lines({"/**": {"touchdown.effort_threshold_nm": 0.07,
                                 "touchdown.effort_release_nm": 0.03}})
    assert lines == ["/**:", "  ros__parameters:", "    touchdown:",
                     "      effort_threshold_nm: 0.07", "      effort_release_nm: 0.03"]
    assert yaml.safe_load("\n".join(lines))["/**"]["ros__parameters"]["touchdown"] == {
        "effort_threshold_nm": 0.07, "effort_release_nm": 0.03}
