"""Where each part of the gear is, from the base's pose and the joint angles: the one
geometry that the visualizer's markers and transforms, the bags' /tf and the animations draw.
No ROS.

Two views of the same forward kinematics (eq. 7-8, as rlg_sim.model.leg.foot_point computes it):
- ``stick_figure``: the planar model's world (x right, y up, roll clockwise seen from behind),
  for drawings: the hips, knees and feet of both legs.
- ``link_poses``: REP 103's ``world`` (x forward, y left, z up; the planar x is -y, its y is
  z), for ROS: the pose of every link frame of the URDF (rlg_sim.views.urdf), so that a transform
  tree built from them puts each link where the URDF's own forward kinematics does.

Every link of the gear turns about the roll axis (x), so each frame's orientation is one
angle about world x: the base's roll, plus MIRROR[leg] theta1 for the upper link, plus
MIRROR[leg] (theta1 + theta2) for the lower link and the foot (the URDF's joint axes).

Shapes: ``base_xy`` (..., 2) [m], ``roll`` (...) [rad], ``q`` (..., 2, 2) [rad] as
(leg, joint) with legs LEGS (left, right) and joints (hip, knee); any leading batch shape,
broadcast together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rlg_sim.model.plant_arrays import LEGS, MIRROR
from rlg_sim.params.params import Params

#: The URDF's link frames that move, in tree order (base_link first).
LINK_FRAMES = ("base_link",) + tuple(f"{leg}_{part}" for leg in LEGS
                                     for part in ("upper", "lower", "foot"))


@dataclass(frozen=True)
class StickFigure:
    """The gear's points in the planar world (x right, y up) [m], each of shape (..., 2, 2):
    (leg, xy) with legs LEGS. The base is the segment from hips[..., 0, :] to hips[..., 1, :]
    (the hips are its ends: base.length_m apart)."""

    centre: NDArray  # (..., 2) the base's centre (its CoM)
    hips: NDArray
    knees: NDArray
    feet: NDArray


def _hip_offsets(params: Params) -> NDArray:
    """Each hip's position in the planar base frame [m], shape (2,): -D/2 (left), +D/2."""
    half = params.base.length / 2
    return np.array([-half, half])


def stick_figure(params: Params, base_xy: ArrayLike, roll: ArrayLike,
                 q: ArrayLike) -> StickFigure:
    """The gear's hips, knees and feet in the planar world (module docstring: shapes)."""
    base_xy = np.asarray(base_xy, dtype=float)
    roll = np.asarray(roll, dtype=float)
    q = np.asarray(q, dtype=float)
    if base_xy.shape[-1:] != (2,) or q.shape[-2:] != (2, 2):
        raise ValueError(f"base_xy must be (..., 2) and q (..., 2, 2) [m, rad]; got "
                         f"{base_xy.shape} and {q.shape}")
    leg = params.leg
    t1, t12 = q[..., 0], q[..., 0] + q[..., 1]
    # Hip frame (eq. 7-8), mirrored for the right leg, then the hip's place on the base.
    kx, ky = leg.L1 * np.cos(t1), -leg.L1 * np.sin(t1)
    fx, fy = kx + leg.L2 * np.cos(t12), ky - leg.L2 * np.sin(t12)
    hip_x = _hip_offsets(params)
    c, s = np.cos(roll)[..., None], np.sin(roll)[..., None]

    def world(px: NDArray, py: NDArray) -> NDArray:
        # rot = e^{-i roll} as in rlg_sim.model.plant: clockwise for a positive roll.
        x = c * px + s * py
        y = -s * px + c * py
        return base_xy[..., None, :] + np.stack([x, y], axis=-1)

    zero = np.zeros_like(kx)
    return StickFigure(
        centre=np.broadcast_to(base_xy, np.broadcast_shapes(base_xy.shape,
                                                           roll.shape + (2,),
                                                           q.shape[:-2] + (2,))).copy(),
        hips=world(hip_x + zero, zero),
        knees=world(hip_x + MIRROR * kx, ky),
        feet=world(hip_x + MIRROR * fx, fy),
    )


def planar_to_world(xy: ArrayLike) -> NDArray:
    """Planar-world points (..., 2) [m] (x right, y up) in REP 103's world (..., 3) [m]:
    (0, -x, y)."""
    xy = np.asarray(xy, dtype=float)
    out = np.zeros(xy.shape[:-1] + (3,))
    out[..., 1] = -xy[..., 0]
    out[..., 2] = xy[..., 1]
    return out


def quaternion_about_x(angle: ArrayLike) -> NDArray:
    """The unit quaternion (..., 4) as (x, y, z, w) of a rotation by `angle` [rad] about x."""
    half = 0.5 * np.asarray(angle, dtype=float)
    out = np.zeros(half.shape + (4,))
    out[..., 0] = np.sin(half)
    out[..., 3] = np.cos(half)
    return out


def link_poses(params: Params, base_xy: ArrayLike, roll: ArrayLike,
               q: ArrayLike) -> dict[str, tuple[NDArray, NDArray]]:
    """Each URDF link frame's pose in REP 103's world: {frame: (position (..., 3) [m],
    quaternion (..., 4) as x, y, z, w)} for LINK_FRAMES. base_xy is the base's centre in the
    planar world, roll its roll (positive: right side down, a positive rotation about x)."""
    fig = stick_figure(params, base_xy, roll, q)
    roll = np.asarray(roll, dtype=float)
    q = np.asarray(q, dtype=float)
    poses = {"base_link": (planar_to_world(fig.centre),
                           quaternion_about_x(roll + np.zeros(fig.centre.shape[:-1])))}
    for i, leg in enumerate(LEGS):
        upper = roll + MIRROR[i] * q[..., i, 0]
        lower = upper + MIRROR[i] * q[..., i, 1]
        poses[f"{leg}_upper"] = (planar_to_world(fig.hips[..., i, :]), quaternion_about_x(upper))
        poses[f"{leg}_lower"] = (planar_to_world(fig.knees[..., i, :]), quaternion_about_x(lower))
        poses[f"{leg}_foot"] = (planar_to_world(fig.feet[..., i, :]), quaternion_about_x(lower))
    return poses
