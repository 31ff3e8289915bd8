"""Kinematics and Lagrange dynamics of one two-link leg (paper Section II-A).

Hip frame (eq. 7-8): origin at the hip joint, x along the base, y up, so the foot of a leg
hanging down has y < 0. theta1 is the hip angle of link 1 from +x, theta2 the knee angle of
link 2 relative to link 1; with eq. 7-8's signs a positive angle turns a link from +x
toward -y. Masses are points at the link ends: m1 at the knee, m2 at the foot.

Derivation (done here rather than taken from the printed eq. 3):
    p1 = (L1 c1, -L1 s1),  p2 = p1 + (L2 c12, -L2 s12)
    K  = 1/2 m1 |p1'|^2 + 1/2 m2 |p2'|^2 = 1/2 qd^T M(q) qd
    M  = [[(m1+m2) L1^2 + m2 L2^2 + 2 m2 L1 L2 c2,  m2 L2^2 + m2 L1 L2 c2],
          [m2 L2^2 + m2 L1 L2 c2,                   m2 L2^2             ]]
    P  = -(m1 p1 + m2 p2) . g_vec,  with g_vec = (0, -g) for gravity along -y
    Euler-Lagrange: M qdd + C(q, qd) qd + G(q) = tau + J^T F
    C qd = [-m2 L1 L2 s2 (2 qd1 qd2 + qd2^2),  m2 L1 L2 s2 qd1^2]
    G    = [-(m1+m2) g L1 c1 - m2 g L2 c12,  -m2 g L2 c12]
The printed eq. 3 has (m1 - m2) and the opposite sign in the gravity term; eq. 3-4's
velocity terms agree with the above. J = d(x2, y2)/d(theta1, theta2) (eq. 6 prints J^T).

Every function accepts arrays with any leading (batch) shape: q has shape (..., 2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from rlg_sim.params.params import LegParams
from rlg_sim.params.posture import leg_angles


class UnreachableTargetError(ValueError):
    """A foot target outside the leg's annulus of reach."""


def _angles(q: ArrayLike) -> tuple[NDArray, NDArray]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (2,):
        raise ValueError(f"q must have shape (..., 2) (theta1, theta2) in rad, got {q.shape}")
    return q[..., 0], q[..., 1]


def forward_kinematics(q: ArrayLike, leg: LegParams) -> tuple[NDArray, NDArray]:
    """Foot position (x, y) [m] in the hip frame for joint angles q = (theta1, theta2) [rad]."""
    t1, t2 = _angles(q)
    t12 = t1 + t2
    x = leg.L1 * np.cos(t1) + leg.L2 * np.cos(t12)
    y = -leg.L1 * np.sin(t1) - leg.L2 * np.sin(t12)
    return x, y


def knee_position(q: ArrayLike, leg: LegParams) -> tuple[NDArray, NDArray]:
    """Knee position (x, y) [m] in the hip frame."""
    t1, _ = _angles(q)
    return leg.L1 * np.cos(t1), -leg.L1 * np.sin(t1)


def inverse_kinematics(x: ArrayLike, y: ArrayLike, leg: LegParams) -> tuple[NDArray, NDArray]:
    """Joint angles (theta1, theta2) [rad] that put the foot at (x, y) [m] in the hip frame.

    The paper's knee branch: theta2 in [-pi, 0] (eq. 10: interior knee angle minus 180 deg),
    theta1 = direction of the hip-to-foot line plus the triangle's angle at the hip (eq. 9).
    Written out: with r^2 = x^2 + y^2,
        theta2 = acos((L1^2 + L2^2 - r^2) / (2 L1 L2)) - pi
        theta1 = atan2(-y, x) + acos((L1^2 + r^2 - L2^2) / (2 L1 r))
    (the printed eq. 9-10 use L1^2 + L2^2 - L2^2 in both arccos, a constant).
    Raises UnreachableTargetError naming the target and the reachable range of r.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    r2 = x * x + y * y
    r = np.sqrt(r2)
    lo, hi = leg.reach_min, leg.reach_max
    tol = 1e-12
    bad = ~((r >= lo - tol) & (r <= hi + tol))
    if np.any(bad):
        i = np.flatnonzero(np.ravel(bad))[0]
        xs, ys = np.broadcast_arrays(x, y)
        bx, by, br = np.ravel(xs)[i], np.ravel(ys)[i], np.ravel(r)[i]
        raise UnreachableTargetError(
            f"foot target ({bx:.4f}, {by:.4f}) m is {br:.4f} m from the hip: "
            f"reachable distances are [{lo:.4f}, {hi:.4f}] m"
        )
    xs, ys = np.broadcast_arrays(x, y)
    t1, t2 = ik_kernel(np.ravel(xs), np.ravel(ys), leg.L1, leg.L2)
    return t1.reshape(xs.shape), t2.reshape(xs.shape)


@njit(cache=True)
def ik_kernel(x, y, L1, L2):  # pragma: no cover - compiled
    """inverse_kinematics without the reach check (targets already inside the reach), on
    1-D arrays: ik_point per target."""
    theta1 = np.empty(x.shape)
    theta2 = np.empty(x.shape)
    for i in range(x.shape[0]):
        theta1[i], theta2[i] = ik_point(x[i], y[i], L1, L2)
    return theta1, theta2


#: One foot target's (theta1, theta2) [rad], compiled: rlg_sim.params.posture.leg_angles (the
#: parameter checks run it uncompiled, below the model).
ik_point = njit(cache=True)(leg_angles)


def clamp_to_reach(
    x: ArrayLike, y: ArrayLike, leg: LegParams, margin: float = 0.005
) -> tuple[NDArray, NDArray, NDArray]:
    """Pull foot targets [m] into the reachable annulus shrunk by `margin` [m].

    Returns (x, y, clamped): targets scaled along the hip-to-foot line to a distance in
    [reach_min + margin, reach_max - margin], and a bool array marking the changed ones.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    cx, cy, clamped = clamp_kernel(np.ravel(x), np.ravel(y), leg.reach_min + margin,
                                   leg.reach_max - margin)
    return cx.reshape(x.shape), cy.reshape(x.shape), clamped.reshape(x.shape)


@njit(cache=True)
def clamp_kernel(x, y, lo, hi):  # pragma: no cover - compiled
    """clamp_to_reach on 1-D arrays, with the annulus [lo, hi] already shrunk."""
    cx = np.empty(x.shape)
    cy = np.empty(x.shape)
    clamped = np.empty(x.shape, dtype=np.bool_)
    for i in range(x.shape[0]):
        cx[i], cy[i], clamped[i] = clamp_point(x[i], y[i], lo, hi)
    return cx, cy, clamped


@njit(cache=True)
def clamp_point(x, y, lo, hi):  # pragma: no cover - compiled
    """One foot target [m] pulled into the annulus [lo, hi] [m] along the hip-to-foot line
    (a target at the hip goes straight down to lo); returns (x, y, clamped)."""
    r = math.sqrt(x * x + y * y)
    rc = min(max(r, lo), hi)
    if r > 0:
        scale = rc / r
        return x * scale, y * scale, rc != r
    return x, -rc, rc != r


def jacobian(q: ArrayLike, leg: LegParams) -> NDArray:
    """J = d(x2, y2)/d(theta1, theta2), shape (..., 2, 2): rows (x, y), columns joints."""
    t1, t2 = _angles(q)
    t12 = t1 + t2
    s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12)
    J = np.empty(t1.shape + (2, 2))
    J[..., 0, 0] = -leg.L1 * s1 - leg.L2 * s12
    J[..., 0, 1] = -leg.L2 * s12
    J[..., 1, 0] = -leg.L1 * c1 - leg.L2 * c12
    J[..., 1, 1] = -leg.L2 * c12
    return J


def mass_matrix(q: ArrayLike, leg: LegParams) -> NDArray:
    """M(q) [kg m^2], shape (..., 2, 2), including the motor armature on the diagonal."""
    _, t2 = _angles(q)
    m1, m2, L1, L2 = leg.m1, leg.m2, leg.L1, leg.L2
    c2 = np.cos(t2)
    M = np.empty(t2.shape + (2, 2))
    M[..., 0, 0] = (m1 + m2) * L1 * L1 + m2 * L2 * L2 + 2 * m2 * L1 * L2 * c2 + leg.armature
    M[..., 0, 1] = M[..., 1, 0] = m2 * L2 * L2 + m2 * L1 * L2 * c2
    M[..., 1, 1] = m2 * L2 * L2 + leg.armature
    return M


def bias_forces(
    q: ArrayLike, qd: ArrayLike, leg: LegParams, gravity: Sequence[float] | ArrayLike | None = None
) -> NDArray:
    """Coriolis/centrifugal plus gravity torques [N m], shape (..., 2).

    M(q) qdd + bias = tau + J^T F. `gravity` is the gravity vector in the hip frame [m/s^2],
    shape (2,) or (..., 2); default (0, -leg.g). In a moving hip frame pass the apparent
    gravity g_vec - a_hip (see rlg_sim.model.plant).
    """
    t1, t2 = _angles(q)
    w1, w2 = _angles(qd)
    g = np.array([0.0, -leg.g]) if gravity is None else np.asarray(gravity, dtype=float)
    gx, gy = g[..., 0], g[..., 1]
    m1, m2, L1, L2 = leg.m1, leg.m2, leg.L1, leg.L2
    t12 = t1 + t2
    s1, c1, s12, c12, s2 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12), np.sin(t2)
    h = m2 * L1 * L2 * s2
    out = np.empty(np.broadcast_shapes(t1.shape, w1.shape, gx.shape) + (2,))
    # Gravity: -sum_i m_i J_i^T g_vec, J_1 / J_2 the Jacobians of the knee and foot points.
    jx1, jy1 = -L1 * s1, -L1 * c1
    jx12, jy12 = -L2 * s12, -L2 * c12
    out[..., 0] = (
        -h * (2 * w1 * w2 + w2 * w2)
        - (m1 + m2) * (jx1 * gx + jy1 * gy)
        - m2 * (jx12 * gx + jy12 * gy)
    )
    out[..., 1] = h * w1 * w1 - m2 * (jx12 * gx + jy12 * gy)
    return out


def energy(q: ArrayLike, qd: ArrayLike, leg: LegParams) -> NDArray:
    """Kinetic plus potential energy [J] of the leg with a fixed hip, gravity along -y."""
    qd = np.asarray(qd, dtype=float)
    M = mass_matrix(q, leg)
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qd, M, qd)
    kx, ky = knee_position(q, leg)
    fx, fy = forward_kinematics(q, leg)
    return kinetic + leg.g * (leg.m1 * ky + leg.m2 * fy)


@njit(cache=True)
def foot_point(q1, q2, w1, w2, pos, vel, rot, roll_rate, hip, mirror, L1, L2):  # pragma: no cover
    """One foot: joint angles [rad] and rates [rad/s], the base's position and velocity
    (complex, world), rot = e^{-i roll}, roll rate, the hip's base-frame position and the
    leg's mirror sign. Returns (world position, world velocity, CoM-to-foot vector r (world),
    hip-to-foot f and knee-to-foot k2 in the hip frame, e^{-i q2}), eq. 7-8 as
    f = L1 e^{-i t1} + L2 e^{-i t12}."""
    e1 = complex(math.cos(q1), -math.sin(q1))
    e2 = complex(math.cos(q2), -math.sin(q2))
    k2 = L2 * (e1 * e2)
    f = L1 * e1 + k2
    # d f / dt = -i (f qd1 + k2 qd2): the Jacobian times qd, as one complex number.
    df = -1j * (f * w1 + k2 * w2)
    # Mirror into the base frame, then rotate into the world (roll is clockwise).
    b = hip + complex(mirror * f.real, f.imag)
    db = complex(mirror * df.real, df.imag)
    r = b * rot
    return pos + r, vel - 1j * roll_rate * r + db * rot, r, f, k2, e2
