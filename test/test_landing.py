"""Closed-loop landings: the paper's scenario, equilibrium, convergence, terrain, batches."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import LEVEL_TOLERANCE_RAD, run_landing
from rlg_sim.model.leg import forward_kinematics
from rlg_sim.model.terrain import terrain_from_params

PARAMS = load_params()


@pytest.fixture(scope="module")
def paper():
    return run_landing(PARAMS)


def test_paper_scenario_outcome(paper):
    s = paper.summary()
    assert s["first_contact"] == "left"  # the uphill leg
    assert 1.55 < s["touchdown_s"] < 1.8  # Figure 5: about 1.7 s
    assert s["lc_trigger_s"] - s["touchdown_s"] < 0.02  # detected from the joint efforts
    assert not s["tipped_over"]
    assert s["level_settle_s"] is not None and s["level_settle_s"] < 1.0
    assert abs(s["final_roll_deg"]) <= 1.0
    # It really had to level: the slope tilts the base by several degrees first.
    assert s["max_abs_roll_deg"] > 2.0
    left, right = s["leg_height_change_m"]["left"], s["leg_height_change_m"]["right"]
    assert left < -0.01 and right > 0.01  # uphill leg shortens, downhill leg lengthens
    assert abs(left + right) < 0.1 * abs(left)  # by about the same amount
    assert s["peak_joint_torque_nm"] <= PARAMS.joint_pid.max_torque
    assert max(s["slip_m"].values()) < 0.02


def test_level_stays_within_tolerance_after_settling(paper):
    s = paper.summary()
    t = paper.series["t"]
    after = t >= s["touchdown_s"] + s["level_settle_s"] + 1e-9
    assert np.all(np.abs(paper.series["roll"][after, 0]) <= LEVEL_TOLERANCE_RAD)


def test_final_stance_is_level_on_the_slope_geometry(paper):
    """At rest both feet are on the 12 degree plane and the base is level: the difference of
    the leg lengths equals the height difference of the ground under the feet."""
    q = paper.series["q"][-1, 0].reshape(2, 2)
    x, y = forward_kinematics(q, PARAMS.leg)
    hip_x = np.array([-PARAMS.base.length / 2, PARAMS.base.length / 2])
    foot_x = hip_x + np.array([1.0, -1.0]) * x  # mirror of the right leg
    drop = (foot_x[1] - foot_x[0]) * math.tan(PARAMS.terrain.slope)
    assert (y[0] - y[1]) == pytest.approx(drop, rel=0.05)


def test_flat_ground_static_equilibrium():
    p = PARAMS.with_overrides({"terrain.slope_rad": 0.0})
    run = run_landing(p)
    se = run.series
    late = se["t"] > 3.0
    normal = se["normal"][late, 0]
    weight = p.base.mass * p.leg.g
    # The weight is shared equally by both feet, and nothing moves.
    assert np.allclose(normal, weight / 2, rtol=0.01)
    assert np.all(se["base"][:, 0].real == 0.0)  # no sideways drift at all
    # The base rests where the posture and the ground spring put it (the joint integrators
    # take out the servos' static deflection slowly, time constant Kp / Ki = 1.9 s).
    sink = weight / 2 / p.ground.k
    assert se["base"][-1, 0].imag == pytest.approx(-p.foot_y - sink, abs=5e-4)
    height = se["base"][late, 0].imag
    assert abs(height[-1] - height[-101]) < 1e-5  # under 0.1 mm/s at the end
    assert np.all(np.abs(se["roll"][:, 0]) < 1e-9)
    assert np.all(np.abs(se["friction"][late, 0]) < 0.05 * weight)
    assert run.summary()["first_contact"] in ("left", "right")


def test_halving_the_physics_step_changes_results_by_less_than_2_percent(paper):
    fine = run_landing(PARAMS.with_overrides({"physics_substeps": 2 * PARAMS.physics_substeps}),
                       record=False).summary()
    coarse = paper.summary()
    for key in ("touchdown_s", "lc_trigger_s", "level_settle_s", "max_abs_roll_deg",
                "peak_joint_torque_nm"):
        assert fine[key] == pytest.approx(coarse[key], rel=0.02), key
    for group in ("leg_height_change_m", "slip_m"):
        for leg in ("left", "right"):
            assert fine[group][leg] == pytest.approx(coarse[group][leg], rel=0.02), group
    assert fine["final_roll_deg"] == pytest.approx(coarse["final_roll_deg"], abs=0.05)


def test_derivative_on_measurement_lags_and_loses_the_slope_landing():
    """The reason for the configured `derivative_on: error` (config comment)."""
    p = PARAMS.with_overrides({"joint_pid.derivative_on": "measurement"})
    s = run_landing(p, record=False).summary()
    assert s["tipped_over"] or s["level_settle_s"] is None or s["level_settle_s"] > 1.0


@pytest.mark.parametrize(
    "overrides",
    [
        # The right foot lands 3 cm lower than the left on flat ground.
        {"terrain.kind": "per_foot", "terrain.left_height_m": 0.0,
         "terrain.right_height_m": -0.03},
        # A 2.5 cm step up under the left foot.
        {"terrain.kind": "step", "terrain.step_x_m": -0.05, "terrain.step_height_m": -0.025},
    ],
)
def test_uneven_ground_is_levelled(overrides):
    s = run_landing(PARAMS.with_overrides(overrides), record=False).summary()
    assert not s["tipped_over"]
    assert s["first_contact"] == "left"
    assert abs(s["final_roll_deg"]) <= 1.0 and s["level_settle_s"] < 1.5
    assert s["leg_height_change_m"]["left"] < -0.005 < 0.005 < s["leg_height_change_m"]["right"]


def test_terrain_step_height_under_each_foot():
    tp = PARAMS.with_overrides({"terrain.kind": "step", "terrain.step_x_m": 0.0,
                                "terrain.step_height_m": 0.02}).terrain
    terrain = terrain_from_params(tp)
    h = terrain.height(np.array([[-0.1, 0.1]]))
    assert h.tolist() == [[0.0, 0.02]]


def test_batch_entries_equal_single_runs():
    slopes = [0.0, math.radians(8.0), math.radians(12.0)]
    params = [PARAMS.with_overrides({"terrain.slope_rad": a}) for a in slopes]
    singles = [run_landing(p, record=False, duration_s=2.5).metrics for p in params]
    batch = 3
    from rlg_sim.model.terrain import Terrain

    parts = [terrain_from_params(p.terrain) for p in params]
    terrain = Terrain(
        z0=np.concatenate([t.z0 for t in parts]),
        grad=np.concatenate([t.grad for t in parts]),
        step_x=np.concatenate([t.step_x for t in parts]),
        step_height=np.concatenate([t.step_height for t in parts]),
    )
    together = run_landing(PARAMS, batch=batch, terrain=terrain, record=False,
                           duration_s=2.5).metrics
    for i, single in enumerate(singles):
        for key, value in single.items():
            assert np.allclose(together[key][i], value[0], rtol=0, atol=1e-9,
                               equal_nan=True), (i, key)
