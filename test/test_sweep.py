"""The envelope sweep: batch entries equal single runs, outcomes, the second law, the CLI."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import OUTCOMES, run_landing
from rlg_sim.studies.sweep import SweepSpec, envelope_report, expand_grid, overrides_for, run_sweep

PARAMS = load_params()
DURATION = 2.5

SIM_KEYS = {
    "touchdown_s", "first_contact", "level_settle_s", "final_roll_deg", "max_abs_roll_deg",
    "peak_joint_torque_nm", "leg_height_change_m", "slip_m", "sim_duration_s", "physics_steps",
    "outcome", "torque_saturated_s", "reach_saturated_s", "level_law",
}


@pytest.fixture(scope="module")
def mixed():
    """Both laws on three kinds of ground, two friction values: one batch over 2 workers."""
    spec = SweepSpec(slopes_deg=[0.0, 12.0, 33.0], descent_rates=[0.4, 0.9],
                     frictions=[0.6, 0.9], terrains=["slope", "rough", "deck"],
                     laws=["pi", "pi_rate_load"], duration_s=DURATION)
    return run_sweep(PARAMS, spec, workers=2)


def test_batch_entries_equal_single_runs(mixed):
    assert mixed.landings == 2 * 3 * 2 * 2 * 3 and mixed.workers == 2
    rng = np.random.default_rng(3)
    sample = rng.choice(mixed.landings, size=5, replace=False)
    for i in sample:
        cond = mixed.conditions[i]
        single = run_landing(PARAMS.with_overrides(overrides_for(PARAMS, cond)), record=False,
                             duration_s=DURATION).metrics
        for key, value in single.items():
            assert np.allclose(mixed.metrics[key][i], value[0], rtol=0, atol=1e-9,
                               equal_nan=True), (cond, key)
        assert mixed.summaries[i]["outcome"] == OUTCOMES[int(single["outcome"][0])]


def test_one_worker_gives_the_same_numbers_as_two(mixed):
    spec = SweepSpec(slopes_deg=[12.0, 33.0], descent_rates=[0.9], frictions=[0.9],
                     terrains=["deck"], laws=["pi_rate_load"], duration_s=DURATION)
    one = run_sweep(PARAMS, spec, workers=1)
    for j, cond in enumerate(one.conditions):
        i = mixed.conditions.index(cond)
        assert one.metrics["max_abs_roll_rad"][j] == mixed.metrics["max_abs_roll_rad"][i]
        assert one.metrics["level_settle_s"][j] == mixed.metrics["level_settle_s"][i]


def test_slope_beyond_the_friction_limit_slides(mixed):
    # tan(33 deg) = 0.65 > mu_s = 0.6: both feet slide away whatever the controller does.
    for i, c in enumerate(mixed.conditions):
        if c["slope_deg"] == 33.0 and c["mu_static"] == 0.6 and c["terrain"] == "slope":
            assert mixed.summaries[i]["outcome"] == "slid", c
            slides = mixed.summaries[i]["slide_path_m"].values()
            assert min(slides) > 2 * PARAMS.envelope.slide_limit


def _outcome(overrides, duration=3.0):
    return run_landing(PARAMS.with_overrides(overrides), record=False,
                       duration_s=duration).summary()


def test_a_slope_steeper_than_the_leg_travel_cannot_be_levelled():
    # 27 deg on grippy ground: levelling needs 0.2 m * tan(27) = 10 cm of leg-length
    # difference, the legs have 2 x 4 cm. The feet hold, the legs run out of travel.
    s = _outcome({"terrain.slope_rad": math.radians(27), "ground.mu_static": 1.5,
                  "ground.mu_dynamic": 1.25})
    assert s["outcome"] == "out_of_reach"
    assert s["level_settle_s"] is None and abs(s["final_roll_deg"]) > 3.0
    assert s["final_height_change_m"] == pytest.approx(PARAMS.level.max_height_change)
    assert max(s["slide_path_m"].values()) < PARAMS.envelope.slide_limit


def test_uneven_ground_within_the_travel_levels_and_beyond_it_is_out_of_reach():
    base = {"terrain.kind": "per_foot", "terrain.left_height_m": 0.0}
    assert _outcome({**base, "terrain.right_height_m": -0.05})["outcome"] == "levelled"
    assert _outcome({**base, "terrain.right_height_m": -0.10})["outcome"] == "out_of_reach"


def test_a_hard_fast_landing_saturates_the_motors():
    s = _outcome({"scenario.descent_rate_m_s": 2.5, "ground.mu_static": 1.5,
                  "ground.mu_dynamic": 1.25})
    assert s["torque_saturated_s"] > PARAMS.envelope.torque_saturation_limit
    assert s["outcome"] == "torque_saturated"
    assert s["peak_joint_torque_nm"] == pytest.approx(PARAMS.joint_pid.max_torque)


def test_a_strong_roll_gust_after_touchdown_tips_the_gear_over():
    s = _outcome({"wind.gust_moment_nm": 8.0, "wind.gust_start_s": 1.8,
                  "wind.gust_duration_s": 0.5})
    assert s["tipped_over"] and s["outcome"] == "tipped_over"


def test_second_law_is_selectable_and_levels_the_papers_landing():
    pi = run_landing(PARAMS, record=False).summary()
    law = run_landing(PARAMS.with_overrides({"level_controller.law": "pi_rate_load"}),
                      record=False).summary()
    assert pi["level_law"] == "pi" and law["level_law"] == "pi_rate_load"
    assert law["outcome"] == "levelled" and law["level_settle_s"] < 1.0
    assert abs(law["final_roll_deg"]) <= 1.0 and not law["tipped_over"]
    assert law["first_contact"] == "left"
    # The roll-rate feedback damps the tilt onto the slope.
    assert law["max_abs_roll_deg"] < pi["max_abs_roll_deg"] - 0.5


def test_envelope_report_compares_the_laws_on_the_same_batch(mixed):
    rep = envelope_report(mixed, reference_rate=0.4)
    groups = {(g["controller"], g["terrain"], g["mu_static"]): g for g in rep["groups"]}
    assert set(groups) == {(law, k, mu) for law in ("pi", "pi_rate_load")
                           for k in ("slope", "rough", "deck") for mu in (0.6, 0.9)}
    for g in groups.values():
        assert g["landings"] == 6 and sum(g["outcomes"].values()) == 6
    # On slope ground with mu 0.6, 0 and 12 deg level and 33 deg slides: largest is 12.
    assert groups[("pi", "slope", 0.6)]["largest_slope_deg"] == 12.0


def test_grid_rejects_bad_axes_naming_them():
    with pytest.raises(ValueError, match="slope 75"):
        expand_grid(PARAMS, SweepSpec(slopes_deg=[75.0]))
    with pytest.raises(ValueError, match="controller 'pd'"):
        expand_grid(PARAMS, SweepSpec(laws=["pd"]))
    with pytest.raises(ValueError, match="terrain 'ice'"):
        expand_grid(PARAMS, SweepSpec(terrains=["ice"]))
    # Kinds without a slope run once per descent rate, not once per slope.
    grid, _ = expand_grid(PARAMS, SweepSpec(slopes_deg=[0, 5, 10], terrains=["step"]))
    assert len(grid) == 1 and grid[0]["slope_deg"] is None


def _rlg(*args):
    return subprocess.run([sys.executable, "-m", "rlg_nodes.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_json_shape_and_files(tmp_path):
    res = _rlg("sweep", "--slope", "0:12:6", "--descent-rate", "0.5", "--controller",
               "pi,pi_rate_load", "--duration", "2.2", "--workers", "2", "--json",
               "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)  # exactly one JSON document
    assert doc["landings"] == 6 and len(doc["results"]) == 6
    assert doc["physics_steps_total"] == 6 * 2200 * load_params().physics_substeps
    assert doc["wall_s"] > 0 and doc["workers"] == 2
    for r in doc["results"]:
        assert set(r) >= {"condition", "outcome", "metrics"}
        assert set(r["metrics"]) >= SIM_KEYS
        assert r["outcome"] in OUTCOMES and r["metrics"]["outcome"] == r["outcome"]
        assert r["metrics"]["level_law"] == r["condition"]["controller"]
    assert {r["condition"]["slope_deg"] for r in doc["results"]} == {0.0, 6.0, 12.0}
    png = (tmp_path / "envelope_slope_mu0.6.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert len(lines) == 7 and "outcome" in lines[0]
    assert json.loads((tmp_path / "results.json").read_text())["landings"] == 6


def test_cli_bad_range_exits_2_naming_the_option():
    res = _rlg("sweep", "--slope", "10:0:1")
    assert res.returncode == 2
    assert "--slope" in res.stderr and "START:STOP:STEP" in res.stderr
