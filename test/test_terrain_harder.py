"""Rough ground, a moving deck and wind: geometry and physics of the harder conditions."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.model.terrain import Terrain, ground_frame, rough_profile, terrain_from_params

PARAMS = load_params()
FLAT = PARAMS.with_overrides({"terrain.slope_rad": 0.0})


def _terrain(params, **overrides):
    return terrain_from_params(params.with_overrides(overrides).terrain)


def test_rough_profile_is_seeded_and_has_the_given_rms_height():
    a1, k1, p1 = rough_profile(0.005, 0.1, seed=4)
    a2, k2, p2 = rough_profile(0.005, 0.1, seed=4)
    assert np.array_equal(k1, k2) and np.array_equal(p1, p2)
    assert not np.array_equal(rough_profile(0.005, 0.1, seed=5)[2], p1)
    # Wavelengths within half an octave of the given one.
    lam = 2 * np.pi / k1
    assert np.all((lam > 0.1 / 2**0.5) & (lam < 0.1 * 2**0.5))
    t = _terrain(FLAT, **{"terrain.kind": "rough", "terrain.rough_seed": 4})
    x = np.linspace(-50.0, 50.0, 200_001)
    h = t.height(np.stack([x, x], axis=1)[None, :, 0].T.reshape(-1, 1) * np.ones((1, 2)))
    # A long stretch of level rough ground: zero mean, RMS height = amplitude.
    assert abs(h[:, 0].mean()) < 2e-4
    assert np.sqrt(np.mean(h[:, 0] ** 2)) == pytest.approx(0.005, rel=0.05)


def test_rough_surface_angle_is_the_slope_of_its_height():
    t = _terrain(PARAMS, **{"terrain.kind": "rough"})  # bumps on the 12 degree slope
    x = np.linspace(-0.3, 0.3, 61)
    pts = np.stack([x, x + 1e-3], axis=1)  # foot 0 at x, foot 1 just right of it
    xs = np.concatenate([pts[:, :1], pts[:, 1:]], axis=0)
    heights = t.height(np.repeat(xs, 2, axis=1)[:, :2])
    fd = (heights[61:, 0] - heights[:61, 0]) / 1e-3
    # Surface angle the contact uses, at the midpoints.
    mid = (x + 5e-4)[:, None] * np.ones((1, 2))
    p = mid + 1j * t.height(mid)
    _, _, to_world = ground_frame(p.astype(complex), np.zeros_like(p, dtype=complex), 0.0,
                                  t.line_height(mid) * np.ones((61, 2)), t.to_ground,
                                  t.to_world, True, t.rough_amp, t.rough_k, t.rough_phase,
                                  False, t.deck_roll_amp, t.deck_roll_omega, t.deck_heave_amp,
                                  t.deck_heave_omega, t.deck_depth)
    assert np.tan(np.angle(to_world[:, 0])) == pytest.approx(fd, abs=0.02)
    # It really is bumpy: local slopes depart from the plane's by more than 0.1.
    assert np.ptp(fd) > 0.2


def test_zero_amplitude_rough_ground_and_a_still_deck_are_the_plain_slope():
    plain = run_landing(PARAMS, record=False, duration_s=2.5).metrics
    for kind, still in (("rough", {"terrain.rough_amplitude_m": 0.0}),
                        ("deck", {"terrain.deck_roll_amplitude_rad": 0.0,
                                  "terrain.deck_heave_amplitude_m": 0.0})):
        p = PARAMS.with_overrides({"terrain.kind": kind, **still})
        other = run_landing(p, record=False, duration_s=2.5).metrics
        for key, value in plain.items():
            assert np.array_equal(value, other[key], equal_nan=True), (kind, key)


def test_deck_coordinates_move_with_the_deck():
    """A point fixed on the rolling, heaving deck keeps its deck coordinates and has zero
    velocity relative to the deck, including sway from a roll axis below the deck."""
    t = _terrain(FLAT, **{"terrain.kind": "deck", "terrain.deck_roll_axis_depth_m": 2.0})
    om_r, om_h = t.deck_roll_omega[0, 0], t.deck_heave_omega[0, 0]
    A, H, depth = t.deck_roll_amp[0, 0], t.deck_heave_amp[0, 0], 2.0
    s0 = np.array([[-0.1, 0.12]])  # material points on the deck under each foot
    for time in (0.0, 0.3, 1.1, 2.7):
        phi, phid = A * math.sin(om_r * time), A * om_r * math.cos(om_r * time)
        heave, heaved = H * math.sin(om_h * time), H * om_h * math.cos(om_h * time)
        axis = -1j * depth + 1j * heave  # the roll axis heaves with the ship
        origin = axis + 1j * depth * np.exp(1j * phi)
        p = origin + s0 * np.exp(1j * phi)
        v = 1j * phid * (p - axis) + 1j * heaved
        w, vw, to_world = ground_frame(p, v, time, np.zeros((1, 2)), t.to_ground, t.to_world,
                                       False, t.rough_amp, t.rough_k, t.rough_phase, True,
                                       t.deck_roll_amp, t.deck_roll_omega, t.deck_heave_amp,
                                       t.deck_heave_omega, t.deck_depth)
        assert np.allclose(w, s0, atol=1e-12)
        assert np.allclose(vw, 0.0, atol=1e-12)
        assert np.allclose(np.angle(to_world), phi)
    # The same point standing still in the world moves relative to the deck.
    _, vw, _ = ground_frame(p, np.zeros_like(p), time, np.zeros((1, 2)), t.to_ground,
                            t.to_world, False, t.rough_amp, t.rough_k, t.rough_phase, True,
                            t.deck_roll_amp, t.deck_roll_omega, t.deck_heave_amp,
                            t.deck_heave_omega, t.deck_depth)
    assert np.abs(vw).max() > 0.01


@pytest.fixture(scope="module")
def deck_landing():
    p = FLAT.with_overrides({"terrain.kind": "deck", "terrain.deck_roll_amplitude_rad": 0.0,
                             "terrain.deck_heave_amplitude_m": 0.03,
                             "terrain.deck_heave_period_s": 1.5})
    return p, run_landing(p, duration_s=5.0)


def test_heaving_deck_keeps_the_feet_loaded_and_the_force_non_negative(deck_landing):
    p, run = deck_landing
    se = run.series
    normal = se["normal"][:, 0]
    assert np.all(normal >= 0.0)
    late = se["t"] > 3.0
    # Both feet stay on the deck through the heave cycles, carrying the weight on average.
    assert np.all(normal[late] > 0.0)
    total = normal[late].sum(axis=1)
    weight = p.base.mass * p.leg.g
    assert total.mean() == pytest.approx(weight, rel=0.05)
    # The deck's heave acceleration (H w^2 = 0.53 m/s^2) shows in the foot load: m H w^2.
    swing = (total.max() - total.min()) / 2
    assert swing == pytest.approx(p.base.mass * 0.03 * (2 * math.pi / 1.5) ** 2, rel=0.3)
    # The gear rides the deck: its height follows the heave, it does not fall through or fly.
    base_y = se["base"][late, 0].imag
    assert np.ptp(base_y) == pytest.approx(0.06, rel=0.2)
    s = run.summary()
    assert not s["tipped_over"] and max(s["slide_path_m"].values()) < 0.01


def test_rolling_deck_is_levelled_by_both_laws():
    for law in ("pi", "pi_rate_load"):
        p = PARAMS.with_overrides({"terrain.kind": "deck", "level_controller.law": law})
        s = run_landing(p, record=False).summary()
        assert s["outcome"] == "levelled", law
        assert abs(s["final_roll_deg"]) < 1.0


def test_a_gust_that_has_not_started_changes_nothing():
    quiet = run_landing(PARAMS, record=False, duration_s=2.5).metrics
    late = PARAMS.with_overrides({"wind.gust_force_n": 4.0, "wind.gust_moment_nm": 0.5,
                                  "wind.gust_start_s": 10.0})
    gusty = run_landing(late, record=False, duration_s=2.5).metrics
    for key, value in quiet.items():
        assert np.array_equal(value, gusty[key], equal_nan=True), key


def test_lateral_gust_on_the_ground_is_taken_by_friction():
    """On level ground a 2 N gust at rest pushes the base to +x; the feet's friction takes
    it (sum of friction = -2 N at the peak) and the feet stay put."""
    start, dur = 3.0, 1.0
    p = FLAT.with_overrides({"wind.gust_force_n": 2.0, "wind.gust_start_s": start,
                             "wind.gust_duration_s": dur})
    run = run_landing(p, duration_s=4.5)
    se = run.series
    peak = np.argmin(np.abs(se["t"] - (start + dur / 2)))
    assert se["friction"][peak, 0].sum() == pytest.approx(-2.0, rel=0.1)
    assert se["base"][peak, 0].real > 1e-4  # leaning the way the wind blows
    assert run.summary()["outcome"] == "levelled"
    assert max(run.summary()["slide_path_m"].values()) < 1e-3


def test_roll_moment_gust_is_countered_by_the_level_controller():
    start, dur = 3.0, 0.6
    p = FLAT.with_overrides({"wind.gust_moment_nm": 0.6, "wind.gust_start_s": start,
                             "wind.gust_duration_s": dur})
    run = run_landing(p, duration_s=5.0)
    se = run.series
    during = (se["t"] > start) & (se["t"] < start + dur)
    roll = se["roll"][:, 0]
    assert roll[during].max() > math.radians(0.2)  # clockwise moment: right side down
    assert se["y_inc"][during, 0].max() > 0.0  # the controller shortens the left leg
    assert abs(roll[-1]) < math.radians(1.0)


def test_terrain_concat_and_take_keep_each_entry():
    a = _terrain(PARAMS, **{"terrain.kind": "rough"})
    b = _terrain(PARAMS, **{"terrain.kind": "deck"})
    c = terrain_from_params(PARAMS.terrain)
    both = Terrain.concat([a, b, c])
    assert both.batch == 3 and both.has_rough and both.has_deck
    x = np.array([[-0.1, 0.1]])
    for i, t in enumerate((a, b, c)):
        one = both.take(slice(i, i + 1))
        assert np.allclose(one.height(x, 0.7), t.height(x, 0.7), atol=1e-15)
