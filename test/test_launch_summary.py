"""`rlg launch sim`'s summary from topics is the headless run's, on the same samples (no ROS)."""

import pytest

from rlg_nodes.commands.launch import summarize
from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing

# A fast descent: some joint sits at the motor limit for a while, so that time counts too.
PARAMS = load_params().with_overrides({"scenario.descent_rate_m_s": 1.6})
DURATION = 3.0


def _topics(run) -> dict[str, list]:
    """What launch's Recorder would have collected, one sample per control period."""
    s, m = run.series, run.metrics
    t = s["t"]
    contact = {f"contact_{leg}": [(a, [n, f]) for a, n, f in zip(
        t, s["normal"][:, 0, k], s["friction"][:, 0, k], strict=True)]
        for k, leg in enumerate(("left", "right"))}
    return {
        "roll": list(zip(t, s["roll"][:, 0], strict=True)),
        "roll_est": [],
        **contact,
        "slip": [(t[-1], [*m["slip_m"][0], *m["slide_path_m"][0]])],
        "q": [(a, list(v)) for a, v in zip(t, s["q"][:, 0], strict=True)],
        "effort": [(a, list(v)) for a, v in zip(t, s["tau"][:, 0], strict=True)],
        "touchdown": [(m["lc_trigger_s"][0], True)],
        "lc_state": [(a, [0.0, 0.0, y, 0.0, 0.0, 0.0, 0.0, float(on), float(c)])
                     for a, y, on, c in zip(t, s["y_inc"][:, 0], s["lc_active"][:, 0],
                                            s["lc_clamped"][:, 0], strict=True)],
    }


def test_graph_summary_of_the_headless_samples_is_the_headless_summary():
    run = run_landing(PARAMS, duration_s=DURATION)
    head = run.summary()
    graph = summarize(_topics(run), PARAMS, DURATION, wall_s=1.0)
    assert head["torque_saturated_s"] > 0.05 and head["outcome"] == "levelled"
    assert head["leg_height_change_m"]["left"] < -0.01
    for key in ("touchdown_s", "first_contact", "lc_trigger_s", "level_settle_s",
                "final_roll_deg", "max_abs_roll_deg", "tipped_over", "peak_joint_torque_nm",
                "peak_joint_torque_by_joint_nm", "torque_limit_nm", "leg_height_change_m",
                "slip_m", "slide_path_m", "final_height_change_m", "outcome", "level_law",
                "sim_duration_s", "physics_dt_s", "control_rate_hz"):
        assert graph[key] == head[key], key
    assert graph["reach_saturated_s"] == pytest.approx(head["reach_saturated_s"], abs=1e-9)
    # Efforts that came through the load register count at the limit within a register step.
    assert graph["torque_saturated_s"] == pytest.approx(head["torque_saturated_s"], abs=0.01)
    assert graph["physics_steps"] == head["physics_steps"]
    assert graph["samples"]["q"] == len(run.series["t"])


def test_the_graphs_series_end_with_the_landing():
    """What the monitor took while it was still stopping the nodes (the plant runs on in
    lockstep until then) is not the landing's: its stamped and arrival-timed series are cut
    at the duration, the latched touchdown and the lost nodes kept."""
    from rlg_nodes.commands.launch import to_the_end

    rows = [(t, [t]) for t in (3.9, 4.0, 4.3, 4.6)]
    series = {"lc_state": list(rows), "slip": list(rows), "roll": list(rows),
              "verdict": [(1.7, True), (4.2, True)], "touchdown": [(4.5, True)],
              "lost_nodes": [(4.4, "sim_plant", -9)]}
    out = to_the_end(series, 4.0)
    for key in ("lc_state", "slip", "roll"):
        assert [t for t, _ in out[key]] == [3.9, 4.0], key
    assert out["lc_state"][-1][1] == [4.0]  # the final height change is the one at the end
    assert out["verdict"] == [(1.7, True)]
    assert out["touchdown"] == [(4.5, True)] and out["lost_nodes"] == [(4.4, "sim_plant", -9)]
