"""Ground contact: the normal force never pulls, and friction sticks or slips where it should."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.model.contact import contact_forces, ground_force_world
from rlg_sim.model.plant_arrays import ContactState
from rlg_sim.params.params import GroundParams

GROUND = load_params().ground
RNG = np.random.default_rng(11)


def test_normal_force_is_never_negative_and_zero_in_the_air():
    n = 20000
    yn = RNG.uniform(-0.05, 0.05, (n, 2))
    vn = RNG.uniform(-5.0, 5.0, (n, 2))
    w = RNG.uniform(-1, 1, (n, 2)) + 1j * yn
    vw = RNG.uniform(-1, 1, (n, 2)) + 1j * vn
    normal, friction, _ = contact_forces(w, vw, ContactState.zeros(n), GROUND)
    assert np.all(normal >= 0.0)
    assert np.all(normal[yn > 0] == 0.0) and np.all(friction[yn > 0] == 0.0)
    # A penetrating foot that moves out fast enough feels no force at all (no sticking).
    pulling = (yn <= 0) & (-GROUND.k * yn - GROUND.b * vn < 0)
    assert pulling.any() and np.all(normal[pulling] == 0.0)
    pressing = (yn <= 0) & (-GROUND.k * yn - GROUND.b * vn > 0)
    assert np.allclose(normal[pressing], (-GROUND.k * yn - GROUND.b * vn)[pressing])


def test_friction_never_exceeds_the_static_limit():
    n = 5000
    state = ContactState.zeros(n)
    w = 1j * RNG.uniform(-0.02, 0.0, (n, 2))
    contact_forces(w, np.zeros((n, 2), complex), state, GROUND)  # anchor the feet
    w2 = w + RNG.uniform(-0.05, 0.05, (n, 2))
    vw = RNG.uniform(-2, 2, (n, 2)) + 0j
    normal, friction, sliding = contact_forces(w2, vw, state, GROUND)
    assert np.all(np.abs(friction) <= GROUND.mu_s * normal + 1e-12)
    assert np.allclose(np.abs(friction[sliding]), GROUND.mu_d * normal[sliding])
    assert sliding.any() and (~sliding).any()


def _block_on_slope(slope_rad: float, ground: GroundParams, seconds: float = 1.5):
    """A 1 kg point mass resting on a slope (eq. 15-24 as the plant applies them).

    Returns its displacement along the slope [m] (positive downhill), the final speed and
    the distance its stick anchor moved (slip).
    """
    m, g, h = 1.0, 9.81, 1e-4
    # Ground line through the origin rising to the left by slope_rad (alpha = -slope).
    to_ground = np.exp(1j * slope_rad) * np.ones((1, 2))
    to_world = to_ground.conj()
    sink = m * g * math.cos(slope_rad) / ground.k  # static penetration
    p = np.full((1, 2), -sink * 1j * np.exp(-1j * slope_rad))  # on the line, pressed in
    v = np.zeros((1, 2), complex)
    state = ContactState.zeros(1)
    start = p.copy()
    for _ in range(int(seconds / h)):
        w, vw = p * to_ground, v * to_ground
        normal, friction, _ = contact_forces(w, vw, state, ground)
        force = ground_force_world(normal, friction, to_world) - 1j * m * g
        v = v + h * force / m
        p = p + h * v
    downhill = np.exp(-1j * slope_rad)  # unit vector down the slope (toward +x)
    moved = float(((p - start) * downhill.conjugate()).real[0, 0])
    return moved, float(abs(v[0, 0])), float(state.slip_path[0, 0])


def test_block_sticks_below_the_friction_limit():
    slope = math.radians(12.0)  # tan = 0.21 < mu_s = 0.6
    moved, speed, slip = _block_on_slope(slope, GROUND)
    assert slip == 0.0 and speed < 1e-3
    # It only leans into the stick spring: m g sin(alpha) / k_t.
    assert moved == pytest.approx(9.81 * math.sin(slope) / GROUND.k_t, rel=0.05)


def test_block_slides_above_the_friction_limit_at_the_dynamic_rate():
    ground = GroundParams(k=1500.0, b=30.0, mu_s=0.3, mu_d=0.2, k_t=1500.0, b_t=30.0)
    slope = math.radians(25.0)  # tan = 0.47 > mu_s
    seconds = 1.0
    moved, speed, slip = _block_on_slope(slope, ground, seconds)
    a = 9.81 * (math.sin(slope) - ground.mu_d * math.cos(slope))
    assert moved > 0.3 and slip == pytest.approx(moved, abs=0.01)
    assert speed == pytest.approx(a * seconds, rel=0.05)
