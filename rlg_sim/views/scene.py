"""What the gear_visualizer draws, as plain arrays: the gear's transform tree, its stick figure,
the ground under each foot, the contact forces and the roll lines. No ROS.

Every position comes from rlg_sim.model.gear_geometry (the planar model's forward kinematics and
the URDF's link poses); this module only arranges it for display. Frames: REP 103's
``world`` (x forward, y left, z up) for everything a node publishes; the planar model's world
(x right, y up; a point (x, y) is (0, -x, y) in ``world``) where the model's functions take it.
Quaternions are (x, y, z, w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rlg_sim.model.gear_geometry import link_poses, planar_to_world, stick_figure
from rlg_sim.model.plant_arrays import LEGS
from rlg_sim.model.terrain import Terrain, ground_frame
from rlg_sim.params.params import Params

#: The fixed frame everything is drawn in.
WORLD = "world"
#: Each frame of the gear's URDF and its parent (the URDF's joints), tree order: base_link on
#: `world`, imu_link fixed on base_link at its origin, per leg upper, lower and foot.
FRAME_PARENTS: dict[str, str] = {"base_link": WORLD, "imu_link": "base_link"}
for _leg in LEGS:
    FRAME_PARENTS.update({f"{_leg}_upper": "base_link", f"{_leg}_lower": f"{_leg}_upper",
                          f"{_leg}_foot": f"{_leg}_lower"})
del _leg


def quat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray:
    """Hamilton product a b of quaternions (..., 4) as (x, y, z, w)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    # (filled column by column: np.stack costs more than the arithmetic at a tick's sizes)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 1] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 2] = aw * bz + ax * by - ay * bx + az * bw
    out[..., 3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def quat_conjugate(q: ArrayLike) -> NDArray:
    """The inverse (..., 4) of unit quaternions q (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_rotate(q: ArrayLike, v: ArrayLike) -> NDArray:
    """Vectors v (..., 3) rotated by unit quaternions q (..., 4)."""
    v = np.asarray(v, dtype=float)
    pure = np.concatenate([v, np.zeros(v.shape[:-1] + (1,))], axis=-1)
    return quat_multiply(quat_multiply(q, pure), quat_conjugate(q))[..., :3]


def frame_poses(params: Params, base_xy: ArrayLike, roll: float,
                q: ArrayLike) -> dict[str, tuple[NDArray, NDArray]]:
    """Every frame of FRAME_PARENTS in ``world``: {frame: (position (3,) [m], quaternion
    (4,))}. base_xy (2,) is the base's centre in the planar world [m], roll [rad] REP 103's
    about x, q (2, 2) [rad] as (leg, joint) (rlg_sim.model.gear_geometry)."""
    poses = link_poses(params, base_xy, roll, q)
    poses["imu_link"] = poses["base_link"]  # fixed at base_link's origin (rlg_sim.views.urdf)
    return {frame: poses[frame] for frame in FRAME_PARENTS}


@dataclass(frozen=True)
class Transform:
    """One edge of the transform tree: `child`'s pose in `parent` [m] and its rotation."""

    parent: str
    child: str
    translation: NDArray  # (3,)
    rotation: NDArray  # (4,) x, y, z, w


def tree_transforms(poses: dict[str, tuple[NDArray, NDArray]]) -> list[Transform]:
    """The transforms of FRAME_PARENTS' tree (parent -> child, as the URDF's joints, and
    `world` -> base_link) from the frames' world poses (frame_poses), in tree order."""
    identity = (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
    children = list(FRAME_PARENTS)
    parents = [poses[p] if p != WORLD else identity for p in FRAME_PARENTS.values()]
    # every edge at once: a tick's cost is numpy's per call, not per element
    pos = np.array([poses[c][0] for c in children])
    rot = np.array([poses[c][1] for c in children])
    inverse = quat_conjugate(np.array([r for _, r in parents]))
    translation = quat_rotate(inverse, pos - np.array([p for p, _ in parents]))
    rotation = quat_multiply(inverse, rot)
    return [Transform(parent, child, translation[k], rotation[k])
            for k, (child, parent) in enumerate(FRAME_PARENTS.items())]


def resting_base(params: Params, roll: float, q: ArrayLike) -> NDArray:
    """The base's centre (planar world, (2,) [m]) of a gear rolled by `roll` [rad], with
    joint angles q (2, 2) [rad], standing with its lowest foot on y = 0: the base at x = 0,
    at the height that puts the lower foot on the ground. For a gear whose base position
    nobody measures (the prototype)."""
    feet = stick_figure(params, np.zeros(2), roll, q).feet
    return np.array([0.0, -float(np.min(feet[:, 1]))])


def ground_polylines(terrain: Terrain, foot_x: ArrayLike, t: float, half_width: float,
                     points: int = 41) -> NDArray:
    """The ground under each foot as a polyline in ``world`` [m], shape (2, points, 3):
    `points` samples of `terrain` (batch of one) at time t [s] from foot_x - half_width to
    foot_x + half_width, foot_x (2,) the feet's planar x [m] (left, right)."""
    offsets = np.linspace(-half_width, half_width, points)
    x = np.asarray(foot_x, dtype=float)[None, :] + offsets[:, None]  # (points, foot)
    h = terrain.height(x, t)
    planar = np.stack([x, h], axis=-1)  # (points, foot, xy)
    return planar_to_world(np.swapaxes(planar, 0, 1))


def contact_forces(terrain: Terrain, feet_xy: ArrayLike, t: float, friction: ArrayLike,
                   normal: ArrayLike) -> NDArray:
    """Each foot's ground force in ``world`` [N], shape (2, 3): friction [N] along and normal
    [N] to the ground under each foot (2,) as sim_plant's sim/contact/* give them, turned
    by the local surface (slope, bump or deck at time t [s]) under feet_xy (2, 2) [m], the
    feet in the planar world, as the plant turns them (rlg_sim.model.plant)."""
    feet = np.asarray(feet_xy, dtype=float)
    pos = (feet[:, 0] + 1j * feet[:, 1])[None, :]
    _, _, to_world = ground_frame(
        pos, np.zeros_like(pos), float(t), terrain.line_height(feet[None, :, 0]),
        terrain.to_ground, terrain.to_world, terrain.has_rough, terrain.rough_amp,
        terrain.rough_k, terrain.rough_phase, terrain.has_deck, terrain.deck_roll_amp,
        terrain.deck_roll_omega, terrain.deck_heave_amp, terrain.deck_heave_omega,
        terrain.deck_depth)
    force = (np.asarray(friction, dtype=float) + 1j * np.asarray(normal, dtype=float)) \
        * to_world[0]
    return planar_to_world(np.stack([force.real, force.imag], axis=-1))


def roll_line(centre: ArrayLike, roll: float, half_length: float) -> NDArray:
    """A segment (2, 3) [m] in ``world`` through `centre` (3,) along a base rolled by `roll`
    [rad] (its y axis): how a roll reads at a glance, estimate beside truth."""
    axis = np.array([0.0, np.cos(roll), np.sin(roll)])
    c = np.asarray(centre, dtype=float)
    return np.stack([c - half_length * axis, c + half_length * axis])


@dataclass(frozen=True)
class Figure:
    """The gear's stick figure in ``world`` [m]: base (2, 3) from the left hip to the right,
    links (8, 3) as segment pairs (hip-knee, knee-foot per leg), joints (4, 3) hips and
    knees, feet (2, 3), centre (3,) the base's centre."""

    centre: NDArray
    base: NDArray
    links: NDArray
    joints: NDArray
    feet: NDArray
    feet_planar: NDArray  # (2, 2) the feet in the planar world


def figure(poses: dict[str, tuple[NDArray, NDArray]]) -> Figure:
    """The stick figure in ``world`` from the frames' world poses (frame_poses: each link
    frame sits at its joint, each foot frame at the foot), so a tick runs the kinematics
    once."""
    hips, knees, feet = (np.stack([poses[f"{leg}_{part}"][0] for leg in LEGS])
                         for part in ("upper", "lower", "foot"))
    links = np.stack([hips, knees, knees, feet], axis=1).reshape(-1, 3)  # per leg 2 segments
    return Figure(centre=np.asarray(poses["base_link"][0]), base=hips, links=links,
                  joints=np.concatenate([hips, knees]), feet=feet,
                  feet_planar=np.stack([-feet[:, 1], feet[:, 2]], axis=-1))


__all__ = ["FRAME_PARENTS", "WORLD", "Figure", "Transform", "contact_forces",
           "figure", "frame_poses", "ground_polylines", "quat_conjugate", "quat_multiply",
           "quat_rotate", "resting_base", "roll_line", "tree_transforms"]
