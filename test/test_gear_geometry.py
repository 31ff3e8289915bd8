"""rlg_sim.model.gear_geometry: the planar stick figure is the plant's forward kinematics, and the
REP 103 link poses are the URDF's own, on a base that moves and rolls."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import yourdfpy

from rlg_sim import load_params
from rlg_sim.model.gear_geometry import LINK_FRAMES, link_poses, quaternion_about_x, stick_figure
from rlg_sim.model.leg import foot_point
from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS, MIRROR
from rlg_sim.views.urdf import gear_urdf


def _matrix(position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    x, y, z, w = quat
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot, position
    return out


@pytest.fixture(scope="module")
def params():
    return load_params()


def test_feet_and_knees_are_the_plants(params):
    """At seeded random base poses and joint angles (a batch of 40), each foot and knee of
    the stick figure is rlg_sim.model.leg.foot_point's."""
    rng = np.random.default_rng(21)
    n = 40
    base = rng.uniform(-1, 1, size=(n, 2))
    roll = rng.uniform(-1, 1, size=n)
    q = rng.uniform(-math.pi, math.pi, size=(n, 2, 2))
    fig = stick_figure(params, base, roll, q)
    assert fig.feet.shape == fig.knees.shape == fig.hips.shape == (n, 2, 2)
    hips = (-params.base.length / 2, params.base.length / 2)
    for k in range(n):
        rot = complex(math.cos(roll[k]), -math.sin(roll[k]))
        pos = complex(*base[k])
        for i in range(2):
            for length, got in ((params.leg.L2, fig.feet), (0.0, fig.knees)):
                p = foot_point(q[k, i, 0], q[k, i, 1], 0.0, 0.0, pos, 0j, rot, 0.0,
                               complex(hips[i]), MIRROR[i], params.leg.L1, length)[0]
                np.testing.assert_allclose(got[k, i], [p.real, p.imag], atol=1e-12)
    # The hips are the base's ends, base.length_m apart, about its centre.
    np.testing.assert_allclose(np.linalg.norm(fig.hips[:, 1] - fig.hips[:, 0], axis=-1),
                               params.base.length)
    np.testing.assert_allclose(fig.hips.mean(axis=1), base, atol=1e-12)


def test_link_poses_are_the_urdfs_forward_kinematics(params):
    """Each frame of LINK_FRAMES, composed from the world pose of base_link by the URDF's
    own tree (yourdfpy), lands where link_poses puts it, position and orientation."""
    robot = yourdfpy.URDF.load(io.StringIO(gear_urdf(params)), load_meshes=False,
                               build_collision_scene_graph=False)
    rng = np.random.default_rng(1521)
    for _ in range(20):
        base, roll = rng.uniform(-1, 1, size=2), rng.uniform(-1, 1)
        q = rng.uniform(-math.pi, math.pi, size=(2, 2))
        poses = link_poses(params, base, roll, q)
        assert tuple(poses) == LINK_FRAMES
        world_base = _matrix(*poses["base_link"])
        robot.update_cfg(dict(zip(JOINT_NAMES, q.reshape(-1), strict=True)))
        for frame in LINK_FRAMES:
            want = world_base @ robot.get_transform(frame, "base_link")
            np.testing.assert_allclose(_matrix(*poses[frame]), want, atol=1e-12,
                                       err_msg=frame)


def test_batch_shapes_broadcast_and_match_one_at_a_time(params):
    rng = np.random.default_rng(7)
    base, roll = rng.normal(size=(5, 2)), rng.normal(size=5)
    q = rng.normal(size=(5, 2, 2))
    batch = link_poses(params, base, roll, q)
    for k in range(5):
        one = link_poses(params, base[k], roll[k], q[k])
        for frame in LINK_FRAMES:
            np.testing.assert_allclose(batch[frame][0][k], one[frame][0], atol=1e-15)
            np.testing.assert_allclose(batch[frame][1][k], one[frame][1], atol=1e-15)
    # One base pose for many joint configurations broadcasts.
    shared = link_poses(params, base[0], roll[0], q)
    assert shared["base_link"][0].shape == (5, 3)
    assert shared[f"{LEGS[1]}_foot"][1].shape == (5, 4)


def test_quaternions_are_unit_and_turn_about_x():
    quat = quaternion_about_x(np.array([0.0, math.pi / 2, -2.0]))
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0)
    np.testing.assert_allclose(_matrix(np.zeros(3), quat[1])[:3, :3] @ [0, 1, 0], [0, 0, 1],
                               atol=1e-15)


def test_bad_shapes_are_refused_with_what_was_expected(params):
    with pytest.raises(ValueError, match=r"q \(\.\.\., 2, 2\)|\(\.\.\., 2, 2\)"):
        stick_figure(params, [0.0, 0.0], 0.0, np.zeros(4))
