"""The named structures the compiled plant works on (numba takes each as one argument): the
model's constants, the ground, terrain and wind arrays, the feet's contact memory and the
plant's state; with the leg and joint order every (B, 2, ...) array follows. Data only (no
numba, so that the URDF, the figures and the bags read the names quickly): the step is
rlg_sim.model.plant's, the contact law rlg_sim.model.contact's."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

#: Leg index order used by every (B, 2, ...) array.
LEGS = ("left", "right")
#: Joint order within a leg.
JOINTS = ("hip", "knee")
#: ROS joint names in (leg, joint) order, flattened.
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEGS for joint in JOINTS)
#: Mirror sign of each leg's hip-frame x axis in the base frame.
MIRROR = np.array([1.0, -1.0])


# -- what physics_step works on besides the state: named structures numba compiles ----------
class ModelConstants(NamedTuple):
    """Links [m], masses [kg], gravity [m/s^2], base mass [kg] and inertia [kg m^2], the mass
    matrix constants (M11 = Ma + 2 Mc cos q2, M12 = Md + Mc cos q2, M22 = Me) [kg m^2], servo
    gains and torque limit [N m], hip positions in the base frame (2,) complex [m].

    multibody: base.dynamics is multibody (rlg_sim.model.multibody: base and legs coupled);
    body_mass [kg] and body_inertia [kg m^2]: the base body's share of mass and inertia
    there (rlg_sim.params.params.mass_split); the point-mass model's base carries mass and
    inertia (the totals) and reads neither."""

    L1: float
    L2: float
    m1: float
    m2: float
    g: float
    mass: float
    inertia: float
    Ma: float
    Mc: float
    Md: float
    Me: float
    kp: float
    kd: float
    tmax: float
    hip: NDArray
    multibody: bool = False
    body_mass: float = 0.0
    body_inertia: float = 0.0


class GroundModel(NamedTuple):
    """Contact spring [N/m] and damper [N s/m] and friction coefficients, each (B, 1) (per
    entry: rlg_sim.model.conditions), stick-phase tangential spring and damper."""

    k: NDArray
    b: NDArray
    mu_s: NDArray
    mu_d: NDArray
    k_t: float
    b_t: float


class TerrainArrays(NamedTuple):
    """The Terrain's arrays (rlg_sim.model.terrain): ground lines, rotations, rough and deck."""

    z0: NDArray
    step_x: NDArray
    step_height: NDArray
    to_ground: NDArray
    to_world: NDArray
    has_rough: bool
    has_deck: bool
    rough_amp: NDArray
    rough_k: NDArray
    rough_phase: NDArray
    deck_roll_amp: NDArray
    deck_roll_omega: NDArray
    deck_heave_amp: NDArray
    deck_heave_omega: NDArray
    deck_depth: NDArray


class WindArrays(NamedTuple):
    """Disturbance on the base (B,) each, applied when `on`: steady force [N] and moment
    [N m], gust peaks, gust start and duration [s]."""

    on: bool
    force: NDArray
    moment: NDArray
    gust_force: NDArray
    gust_moment: NDArray
    gust_start: NDArray
    gust_duration: NDArray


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


class PlantState(NamedTuple):
    """Everything that evolves, with a leading batch axis B; a named tuple, so that compiled
    code (physics_step) takes it as one argument; its arrays change in place, never the fields.

    q, qd: joint angles [rad] and rates [rad/s], (B, 2, 2) as (batch, leg, joint).
    pos, vel, acc: base CoM position [m], velocity [m/s], last acceleration [m/s^2],
    complex (B,). roll [rad], roll_rate [rad/s]: (B,), clockwise positive. The base's CoM
    is the centre of the base link in both models; with base.dynamics multibody it is the
    base body's, and the gear's CoM is lower by the legs' share (about 1.8 cm at the
    descent posture, rlg_sim.model.multibody.centre_of_mass).
    tau: joint torques applied in the last step [N m], (B, 2, 2).
    normal, friction: last foot forces in ground coordinates [N], (B, 2).
    foot: last foot positions (complex, world) [m], (B, 2).
    """

    q: NDArray
    qd: NDArray
    pos: NDArray
    vel: NDArray
    acc: NDArray
    roll: NDArray
    roll_rate: NDArray
    tau: NDArray
    normal: NDArray
    friction: NDArray
    foot: NDArray
    contact: ContactState

    @property
    def batch(self) -> int:
        return self.q.shape[0]
