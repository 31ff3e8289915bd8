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

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .params import GroundParams


class ContactState(NamedTuple):
    """Per-foot contact memory, shape (B, 2) each; a named tuple so that compiled code takes
    it as one argument (its arrays change in place, never the fields)."""

    anchor: NDArray  # m, tangential coordinate of the stick anchor x0
    anchored: NDArray  # bool, foot in contact at the previous step
    slip_path: NDArray  # m, total distance the anchor has moved (sliding distance)
    ever: NDArray  # bool, foot has touched the ground at least once
    first_anchor: NDArray  # m, tangential coordinate where the foot first landed

    @classmethod
    def zeros(cls, batch: int) -> ContactState:
        return cls(
            anchor=np.zeros((batch, 2)),
            anchored=np.zeros((batch, 2), dtype=bool),
            slip_path=np.zeros((batch, 2)),
            ever=np.zeros((batch, 2), dtype=bool),
            first_anchor=np.zeros((batch, 2)),
        )

    def net_slip(self) -> NDArray:
        """Distance [m] along the ground from the first landing point to the anchor now."""
        return np.abs(self.anchor - self.first_anchor) * self.ever


def contact_forces(
    w: NDArray, vw: NDArray, state: ContactState, ground: GroundParams
) -> tuple[NDArray, NDArray, NDArray]:
    """Normal and friction force of each foot in ground coordinates; updates `state`.

    w, vw: foot position / velocity in ground coordinates (complex: real = tangential x_t,
    imag = normal y_n), shape (B, 2). Returns (F_N, F_F, sliding): F_N >= 0 along the ground
    normal [N], F_F along the ground tangent [N], sliding a bool array.
    """
    return contact_kernel(
        w, vw, state.anchor, state.anchored, state.ever, state.first_anchor, state.slip_path,
        ground.k, ground.b, ground.mu_s, ground.mu_d, ground.k_t, ground.b_t,
    )


@njit(cache=True)
def contact_kernel(w, vw, anchor, anchored, ever, first_anchor, slip_path,
                   k, b, mu_s, mu_d, k_t, b_t):  # pragma: no cover - compiled
    """contact_forces on plain arrays (compiled; the plant's step calls it directly)."""
    xt, yn = w.real, w.imag
    vt, vn = vw.real, vw.imag
    touching = yn <= 0.0
    normal = np.maximum(-k * yn - b * vn, 0.0) * touching
    # New contacts anchor where they landed; feet in the air forget their anchor.
    landed = touching & ~anchored
    anchor[:] = np.where(landed, xt, anchor)
    first_anchor[:] = np.where(landed & ~ever, xt, first_anchor)
    anchored[:] = touching
    ever[:] = ever | touching
    stick = -k_t * (xt - anchor) - b_t * vt
    sliding = (np.abs(stick) > mu_s * normal) & touching
    friction = np.where(sliding, np.copysign(mu_d * normal, stick), stick * touching)
    if sliding.any():
        moved = np.where(sliding, xt + friction / k_t, anchor)
        slip_path += np.abs(moved - anchor)
        anchor[:] = moved
    return normal, friction, sliding


def ground_force_world(normal: NDArray, friction: NDArray, to_world: NDArray) -> NDArray:
    """World force vector (complex, N) from normal and friction components (eq. 21-24)."""
    return (friction + 1j * normal) * to_world
