"""The gear's URDF (rlg_sim.views.urdf, `rlg urdf`, urdf/rlg.urdf) as a URDF library reads it:
its joints, its masses, and its feet where the model puts them."""

from __future__ import annotations

import io
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
import yourdfpy
from conftest import REPO

from rlg_sim import load_params
from rlg_sim.model.leg import foot_point
from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS, MIRROR
from rlg_sim.params.config import default_config_path
from rlg_sim.views.urdf import gear_urdf

CHECKED_IN = REPO / "urdf" / "rlg.urdf"


def _rlg_urdf(*args: str) -> str:
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "urdf", *args],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _load(text: str) -> yourdfpy.URDF:
    robot = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False,
                               build_collision_scene_graph=False)
    assert robot.validate(), robot.errors
    return robot


def _model_points(q: np.ndarray, params) -> dict[str, np.ndarray]:
    """Knee and foot of each leg by rlg_sim.model.leg.foot_point (base level at the origin),
    mapped into base_link: planar (x right, y up) -> (0, -x, y)."""
    leg, hips = params.leg, (-params.base.length / 2, params.base.length / 2)
    out = {}
    for i, name in enumerate(LEGS):
        q1, q2 = q[2 * i], q[2 * i + 1]
        foot = foot_point(q1, q2, 0.0, 0.0, 0j, 0j, 1 + 0j, 0.0, complex(hips[i]),
                          MIRROR[i], leg.L1, leg.L2)[0]
        # The knee is the foot of a leg whose lower link has no length.
        knee = foot_point(q1, q2, 0.0, 0.0, 0j, 0j, 1 + 0j, 0.0, complex(hips[i]),
                          MIRROR[i], leg.L1, 0.0)[0]
        out[f"{name}_foot"] = np.array([0.0, -foot.real, foot.imag])
        out[f"{name}_lower"] = np.array([0.0, -knee.real, knee.imag])
    return out


def _urdf_points(robot: yourdfpy.URDF, q: np.ndarray) -> dict[str, np.ndarray]:
    robot.update_cfg(dict(zip(JOINT_NAMES, q, strict=True)))
    return {link: robot.get_transform(link, "base_link")[:3, 3]
            for name in LEGS for link in (f"{name}_foot", f"{name}_lower")}


@pytest.fixture(scope="module")
def default_text() -> str:
    return _rlg_urdf()


def test_checked_in_urdf_is_what_rlg_urdf_prints(default_text):
    """urdf/rlg.urdf cannot go stale: regenerate it with `rlg urdf > urdf/rlg.urdf`."""
    assert CHECKED_IN.read_text() == default_text
    assert "from prototype.yaml" in default_text


def test_joints_are_the_joint_states_names_with_servo_bridge_limits(default_text):
    robot = _load(default_text)
    assert tuple(robot.actuated_joint_names) == JOINT_NAMES
    bridge = yaml.safe_load(default_config_path().read_text())["servo_bridge"][
        "ros__parameters"]
    for name, lo, hi in zip(JOINT_NAMES, bridge["lower_limits_rad"],
                            bridge["upper_limits_rad"], strict=True):
        joint = robot.joint_map[name]
        assert joint.type == "revolute"
        assert (joint.limit.lower, joint.limit.upper) == (lo, hi)
        assert joint.limit.effort == load_params().joint_pid.max_torque
    assert robot.base_link == "base_link"
    assert {"imu_link", "left_foot", "right_foot"} <= set(robot.link_map)
    # imu/data's frame is at the base's CoM with the base's axes.
    np.testing.assert_array_equal(robot.get_transform("imu_link", "base_link"), np.eye(4))


def test_feet_and_knees_are_where_the_model_puts_them(default_text):
    """At seeded random joint angles (full turns, not only the limits' range: the mapping
    holds everywhere), both legs, through the frame convention planar (x, y) -> (0, -x, y)."""
    params = load_params()
    robot = _load(default_text)
    rng = np.random.default_rng(15)
    for q in rng.uniform(-math.pi, math.pi, size=(50, 4)):
        want, got = _model_points(q, params), _urdf_points(robot, q)
        for link in want:
            np.testing.assert_allclose(got[link], want[link], atol=1e-12, err_msg=link)


def test_descent_posture_puts_the_feet_below_and_outward_of_the_hips(default_text):
    """The servo centres (servo_bridge's zero offsets) are the descent posture: the left foot
    5 cm outward (+y) and 15 cm below its hip, the right one mirrored."""
    params = load_params()
    robot = _load(default_text)
    t1, t2 = 2.58, -1.29  # the file's descent posture, rounded as in its zero offsets
    got = _urdf_points(robot, np.array([t1, t2, t1, t2]))
    for name, sign in (("left", 1.0), ("right", -1.0)):
        y_hip = sign * params.base.length / 2
        np.testing.assert_allclose(got[f"{name}_foot"] - [0.0, y_hip, 0.0],
                                   [0.0, sign * 0.05, -0.15], atol=2e-3)


def test_roll_is_rep103_roll_about_x():
    """The planar model's roll (clockwise, right side down) turns a base_link point as a
    positive rotation about x does."""
    params = load_params()
    roll, q = 0.3, (2.4, -1.1)
    hip = complex(params.base.length / 2)  # the right leg
    level = foot_point(*q, 0.0, 0.0, 0j, 0j, 1 + 0j, 0.0, hip, MIRROR[1], params.leg.L1,
                       params.leg.L2)[0]
    tilted = foot_point(*q, 0.0, 0.0, 0j, 0j, complex(math.cos(roll), -math.sin(roll)), 0.0,
                        hip, MIRROR[1], params.leg.L1, params.leg.L2)[0]
    c, s = math.cos(roll), math.sin(roll)
    rot_x = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    np.testing.assert_allclose(rot_x @ [0.0, -level.real, level.imag],
                               [0.0, -tilted.real, tilted.imag], atol=1e-12)


def test_total_mass_and_roll_inertia_are_the_files(default_text):
    """The links' masses add up to base.mass_kg, and at the descent posture the inertia about
    the roll axis through the base's centre is base.inertia_kg_m2 (the multibody split)."""
    params = load_params()
    robot = _load(default_text)
    links = [link for link in robot.robot.links if link.inertial is not None]
    assert sum(link.inertial.mass for link in links) == pytest.approx(params.base.mass,
                                                                      rel=1e-12)
    from rlg_sim.model.leg import inverse_kinematics

    t1, t2 = (float(a) for a in inverse_kinematics(params.foot_x, params.foot_y, params.leg))
    robot.update_cfg(dict(zip(JOINT_NAMES, (t1, t2, t1, t2), strict=True)))
    ixx = 0.0
    for link in links:
        pose = robot.get_transform(link.name, "base_link") @ link.inertial.origin
        rot, (_, y, z) = pose[:3, :3], pose[:3, 3]
        ixx += (rot @ link.inertial.inertia @ rot.T)[0, 0] + link.inertial.mass * (y * y + z * z)
    assert ixx == pytest.approx(params.base.inertia, rel=1e-9)


def test_other_link_lengths_move_the_feet(tmp_path, default_text):
    """A parameter file with longer legs: `rlg urdf --config` gives a URDF whose feet follow
    the model of that file, and not the default's."""
    doc = yaml.safe_load(default_config_path().read_text())
    leg = doc["/**"]["ros__parameters"]["leg"]
    leg["l1_m"], leg["l2_m"] = 0.12, 0.14
    path = tmp_path / "long_legs.yaml"
    path.write_text(yaml.safe_dump(doc))
    text = _rlg_urdf("--config", str(path))
    assert "long_legs.yaml" in text
    params, default = load_params(path), load_params()
    assert (params.leg.L1, params.leg.L2) == (0.12, 0.14)
    robot = _load(text)
    rng = np.random.default_rng(1515)
    for q in rng.uniform(-math.pi, math.pi, size=(10, 4)):
        got = _urdf_points(robot, q)
        for link, point in _model_points(q, params).items():
            np.testing.assert_allclose(got[link], point, atol=1e-12, err_msg=link)
    # Straight legs hanging down (theta1 = 90 degrees, theta2 = 0): the feet sit L1 + L2
    # below the hips, 6.2 cm lower than the default file's.
    hanging = np.array([math.pi / 2, 0.0, math.pi / 2, 0.0])
    got, before = _urdf_points(robot, hanging), _urdf_points(_load(default_text), hanging)
    for name in LEGS:
        assert got[f"{name}_foot"][2] == pytest.approx(-(0.12 + 0.14))
        assert got[f"{name}_foot"][2] - before[f"{name}_foot"][2] == pytest.approx(
            default.leg.L1 + default.leg.L2 - (0.12 + 0.14))


def test_a_bad_config_is_one_line_and_exit_2(tmp_path):
    path = tmp_path / "bad.yaml"
    doc = yaml.safe_load(default_config_path().read_text())
    doc["servo_bridge"]["ros__parameters"]["lower_limits_rad"] = [1.2, -2.6, 1.2]
    path.write_text(yaml.safe_dump(doc))
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "urdf", "--config",
                          str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.startswith("rlg urdf: ") and "lower_limits_rad" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_range_with_lower_above_upper_is_refused():
    limits = {name: (-1.0, 1.0) for name in JOINT_NAMES} | {"left_knee": (0.5, -0.5)}
    with pytest.raises(ValueError, match="left_knee"):
        gear_urdf(load_params(), limits)
