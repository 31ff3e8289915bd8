"""Compliant ground contact with stick-slip friction (paper Section III, eq. 15-18).

Normal force (eq. 15): F_N = -k y_n - b v_n while the foot penetrates (y_n <= 0), clamped at
zero so the damper never pulls the foot down (the paper's "has to be allowed to bounce").

Friction (eq. 16-18): at first contact an anchor x0 is set at the foot's tangential
coordinate. While the spring-damper force -k_t (x_t - x0) - b_t v_t stays below the static
limit mu_s F_N the foot sticks and that is the friction force. Above it the foot slips: the
friction is the dynamic force mu_d F_N against the stick force's direction, and the anchor
is moved to where the spring alone gives that force (x0 = x_t + F_F / k_t), so that once the
foot stops it sticks again at its new place. The distance the anchor moved is the slip.
All arrays have shape (B, 2): batch, foot.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.model.plant_arrays import ContactState
from rlg_sim.params.params import GroundParams


def contact_forces(
    w: NDArray, vw: NDArray, state: ContactState, ground: GroundParams
) -> tuple[NDArray, NDArray, NDArray]:
    """Normal and friction force of each foot in ground coordinates; updates `state`.

    w, vw: foot position / velocity in ground coordinates (complex: real = tangential x_t,
    imag = normal y_n), shape (B, 2). Returns (F_N, F_F, sliding): F_N >= 0 along the ground
    normal [N], F_F along the ground tangent [N], sliding a bool array.
    """
    mu_s, mu_d = (np.full((w.shape[0], 1), mu) for mu in (ground.mu_s, ground.mu_d))
    return contact_kernel(
        w, vw, state.anchor, state.anchored, state.ever, state.first_anchor, state.slip_path,
        ground.k, ground.b, mu_s, mu_d, ground.k_t, ground.b_t,
    )


@njit(cache=True)
def contact_kernel(w, vw, anchor, anchored, ever, first_anchor, slip_path,
                   k, b, mu_s, mu_d, k_t, b_t):  # pragma: no cover - compiled
    """contact_forces on plain arrays (B, 2); mu_s, mu_d (B, 1): contact_point per foot."""
    normal = np.zeros(w.shape)
    friction = np.zeros(w.shape)
    sliding = np.zeros(w.shape, dtype=np.bool_)
    ms, md = mu_s, mu_d
    for i in range(w.shape[0]):
        for j in range(w.shape[1]):
            (normal[i, j], friction[i, j], sliding[i, j], anchor[i, j], anchored[i, j],
             ever[i, j], first_anchor[i, j], slip_path[i, j]) = contact_point(
                w[i, j].real, w[i, j].imag, vw[i, j].real, vw[i, j].imag, anchor[i, j],
                anchored[i, j], ever[i, j], first_anchor[i, j], slip_path[i, j], k, b,
                ms[i, 0], md[i, 0], k_t, b_t)
    return normal, friction, sliding


@njit(cache=True)
def contact_point(xt, yn, vt, vn, anchor, anchored, ever, first_anchor, slip_path,
                  k, b, mu_s, mu_d, k_t, b_t):  # pragma: no cover - compiled
    """The contact law at one foot: position (xt tangential, yn normal) [m] and velocity
    [m/s] in ground coordinates, its memory (anchor, anchored, ever, first_anchor [m],
    slip_path [m]), the ground's k, b, mu_s, mu_d, k_t, b_t. Returns (normal [N] >= 0,
    friction [N], sliding, and the memory after the step)."""
    touching = yn <= 0.0
    normal = max(-k * yn - b * vn, 0.0) if touching else 0.0
    # A new contact anchors where it landed; a foot in the air forgets its anchor.
    if touching and not anchored:
        anchor = xt
        if not ever:
            first_anchor = xt
    anchored = touching
    ever = ever or touching
    stick = -k_t * (xt - anchor) - b_t * vt
    sliding = touching and abs(stick) > mu_s * normal
    if sliding:
        friction = math.copysign(mu_d * normal, stick)
        moved = xt + friction / k_t
        slip_path += abs(moved - anchor)
        anchor = moved
    else:
        friction = stick if touching else 0.0
    return normal, friction, sliding, anchor, anchored, ever, first_anchor, slip_path


def ground_force_world(normal: NDArray, friction: NDArray, to_world: NDArray) -> NDArray:
    """World force vector (complex, N) from normal and friction components (eq. 21-24)."""
    return (friction + 1j * normal) * to_world
