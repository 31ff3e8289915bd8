"""rlg_sim.views.scene: the visualizer's transform tree is the URDF's, the drawn ground and forces
are the terrain's, the placed base stands on its lowest foot."""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pytest
import yourdfpy

from rlg_sim import load_params
from rlg_sim.model.gear_geometry import link_poses, planar_to_world, stick_figure
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.model.terrain import terrain_from_params
from rlg_sim.params.params import Params
from rlg_sim.views.scene import (
    FRAME_PARENTS,
    WORLD,
    contact_forces,
    figure,
    frame_poses,
    ground_polylines,
    quat_multiply,
    quat_rotate,
    resting_base,
    roll_line,
    tree_transforms,
)
from rlg_sim.views.urdf import gear_urdf


def _matrix(position, quat) -> np.ndarray:
    x, y, z, w = quat
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    out[:3, 3] = position
    return out


@pytest.fixture(scope="module")
def params() -> Params:
    return load_params()


def _with_terrain(params: Params, **changes) -> Params:
    return dataclasses.replace(params, terrain=dataclasses.replace(params.terrain, **changes))


def test_the_tree_is_the_urdfs_joints_and_its_transforms_are_the_urdfs(params):
    robot = yourdfpy.URDF.load(io.StringIO(gear_urdf(params)), load_meshes=False,
                               build_collision_scene_graph=False)
    urdf_edges = {(j.parent, j.child) for j in robot.joint_map.values()}
    ours = {(p, c) for c, p in FRAME_PARENTS.items() if p != WORLD}
    assert ours == urdf_edges
    assert set(FRAME_PARENTS) == set(robot.link_map)
    rng = np.random.default_rng(515)
    for _ in range(10):
        base, roll = rng.uniform(-1, 1, size=2), rng.uniform(-1, 1)
        q = rng.uniform(-math.pi, math.pi, size=(2, 2))
        tree = tree_transforms(frame_poses(params, base, roll, q))
        assert [t.child for t in tree] == list(FRAME_PARENTS)
        robot.update_cfg(dict(zip(JOINT_NAMES, q.reshape(-1), strict=True)))
        world = {WORLD: np.eye(4)}
        for t in tree:
            edge = _matrix(t.translation, t.rotation)
            if t.parent != WORLD:  # each edge is the URDF's joint at these angles
                np.testing.assert_allclose(edge, robot.get_transform(t.child, t.parent),
                                           atol=1e-12, err_msg=t.child)
            world[t.child] = world[t.parent] @ edge
        # and the composed tree puts every frame where link_poses does
        poses = link_poses(params, base, roll, q)
        for frame, (pos, rot) in poses.items():
            np.testing.assert_allclose(world[frame], _matrix(pos, rot), atol=1e-12)


def test_quaternion_helpers_are_rotation_matrices():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(2, 4))
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v = rng.normal(size=3)
    np.testing.assert_allclose(quat_rotate(a, v), _matrix(np.zeros(3), a)[:3, :3] @ v,
                               atol=1e-12)
    np.testing.assert_allclose(_matrix(np.zeros(3), quat_multiply(a, b)),
                               _matrix(np.zeros(3), a) @ _matrix(np.zeros(3), b), atol=1e-12)


@pytest.mark.parametrize("roll", [0.0, 0.2, -0.35])
def test_the_placed_base_stands_on_its_lowest_foot(params, roll):
    q = np.array([[2.58, -1.29], [2.4, -1.1]])  # about the descent posture, legs apart
    base = resting_base(params, roll, q)
    feet = figure(frame_poses(params, base, roll, q)).feet  # world: z up
    assert base[0] == 0.0
    assert feet[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert feet[:, 2].max() >= -1e-12
    assert base[1] > 0.1  # the base above its feet


def test_figure_is_the_link_poses(params):
    rng = np.random.default_rng(9)
    base, roll, q = rng.uniform(-1, 1, 2), 0.3, rng.uniform(-2, 2, (2, 2))
    fig = figure(frame_poses(params, base, roll, q))
    poses = link_poses(params, base, roll, q)
    planar = stick_figure(params, base, roll, q)  # the plant's frame, for the drawn ground
    np.testing.assert_allclose(fig.feet_planar, planar.feet, atol=1e-12)
    np.testing.assert_allclose(fig.base, planar_to_world(planar.hips), atol=1e-12)
    np.testing.assert_allclose(fig.joints[2:], planar_to_world(planar.knees), atol=1e-12)
    for i, leg in enumerate(("left", "right")):
        np.testing.assert_allclose(fig.feet[i], poses[f"{leg}_foot"][0], atol=1e-12)
        np.testing.assert_allclose(fig.links[4 * i], poses[f"{leg}_upper"][0], atol=1e-12)
        np.testing.assert_allclose(fig.links[4 * i + 1], poses[f"{leg}_lower"][0], atol=1e-12)
        np.testing.assert_allclose(fig.links[4 * i + 3], fig.feet[i])
    np.testing.assert_allclose(fig.centre, poses["base_link"][0], atol=1e-12)
    assert np.linalg.norm(fig.base[1] - fig.base[0]) == pytest.approx(params.base.length)


def test_ground_on_a_slope_is_the_slope_and_a_step_has_its_height(params):
    slope = params.terrain.slope
    lines = ground_polylines(terrain_from_params(params.terrain), [-0.1, 0.1], 0.0, 0.05, 11)
    assert lines.shape == (2, 11, 3)
    # planar x is -y in world, and the paper's slope rises to the left (+y): z = y tan(slope)
    np.testing.assert_allclose(lines[..., 2], lines[..., 1] * math.tan(slope), atol=1e-12)
    np.testing.assert_allclose(-lines[0, [0, -1], 1], [-0.15, -0.05], atol=1e-12)
    step = _with_terrain(params, kind="step", step_x=0.0, step_height=0.03)
    lines = ground_polylines(terrain_from_params(step.terrain), [-0.1, 0.1], 0.0, 0.05, 11)
    assert np.all(lines[0, :, 2] == 0.0) and np.all(lines[1, :, 2] == 0.03)


def test_the_deck_moves_and_the_ground_is_the_terrains(params):
    deck = terrain_from_params(_with_terrain(params, kind="deck").terrain)
    a = ground_polylines(deck, [-0.1, 0.1], 0.0, 0.05, 5)
    b = ground_polylines(deck, [-0.1, 0.1], 1.0, 0.05, 5)
    assert np.abs(a[..., 2] - b[..., 2]).max() > 1e-3  # it heaves and rolls
    x = -b[..., 1].T  # planar x, (points, foot)
    np.testing.assert_allclose(b[..., 2].T, deck.height(x, 1.0), atol=1e-12)


@pytest.mark.parametrize("kind", ["slope", "rough", "deck"])
def test_contact_forces_are_normal_and_along_the_local_ground(params, kind):
    terrain = terrain_from_params(_with_terrain(params, kind=kind).terrain)
    t = 0.7
    x = np.array([-0.12, 0.08])
    feet = np.stack([x, terrain.height(x[None, :], t)[0]], axis=-1)  # on the ground
    h = 1e-6  # the local surface from the drawn ground's own finite difference
    for i in range(2):
        x = feet[i, 0] + np.array([-h, h])
        xs = np.tile(x[:, None], (1, 2))
        z = terrain.height(xs, t)[:, i]
        tangent = np.array([2 * h, z[1] - z[0]])
        tangent /= np.linalg.norm(tangent)
        normal = contact_forces(terrain, feet, t, [0.0, 0.0], [10.0, 20.0])[i]
        along = contact_forces(terrain, feet, t, [3.0, -4.0], [0.0, 0.0])[i]
        planar_n, planar_f = np.array([-normal[1], normal[2]]), np.array([-along[1], along[2]])
        assert normal[0] == 0.0
        assert np.linalg.norm(planar_n) == pytest.approx([10.0, 20.0][i])
        # within 1 mrad (Terrain.height takes the bumps to first order in their slope, ~0.3)
        assert planar_n @ tangent == pytest.approx(0.0, abs=1e-3 * 20)
        assert planar_n[1] > 0  # pushes up
        np.testing.assert_allclose(planar_f, [3.0, -4.0][i] * tangent, atol=1e-3 * 4)


def test_roll_line_turns_with_the_roll():
    line = roll_line([1.0, 2.0, 3.0], 0.3, 0.1)
    d = line[1] - line[0]
    assert np.linalg.norm(d) == pytest.approx(0.2)
    assert math.atan2(d[2], d[1]) == pytest.approx(0.3)
    np.testing.assert_allclose(line.mean(axis=0), [1.0, 2.0, 3.0])
