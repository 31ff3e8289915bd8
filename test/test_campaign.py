"""rlg campaign: specs, seeded sampling, chunked runs (local, Dask, resumed, stopped early),
and what the report says about them."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal

import numpy as np
import pytest
import yaml

from rlg_nodes.cli import main
from rlg_sim.loop.landing import OUTCOMES, run_landing
from rlg_sim.params.params import load_params
from rlg_sim.studies.campaign import (
    ci_narrow_enough,
    prepare,
    run_campaign,
    run_chunk,
    wilson,
)
from rlg_sim.studies.campaign_spec import METHODS, SpecError, parse_spec, unit_samples
from rlg_sim.studies.campaign_stats import (
    direction,
    drivers,
    probabilities,
    replay_command,
    report,
    sensitivity,
)

#: Landings short enough for tests: touchdown comes at about 2 s from the file's start.
DURATION = 3.0

SPEC = {
    "terrain.slope_rad": {"uniform": [0.0, 0.35]},
    "ground.mu_static": {"normal": [0.6, 0.15], "clip": [0.25, 1.0]},
    "terrain.kind": {"choice": ["slope", "deck"], "p": [0.8, 0.2]},
    "scenario.descent_rate_m_s": {"uniform": [0.4, 0.8]},
}


@pytest.fixture(scope="module")
def params():
    return load_params(None)


def campaign(params, samples=120, chunk=30, spec=SPEC, **kw):
    return prepare(params, parse_spec(spec), samples, chunk_size=chunk, duration_s=DURATION,
                   **kw)


def same_landings(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def reference(params):
    """The campaign run in this process, chunk by chunk: what every other way must give."""
    return run_campaign(campaign(params), workers=1)


# -- the spec -----------------------------------------------------------------------------

@pytest.mark.parametrize("entry, words", [
    ({"ground.mu_statik": {"uniform": [0.2, 0.8]}}, ["ground.mu_statik", "not a key"]),
    ({"terrain.slope_rad": {"uniform": [0.0, 2.0]}}, ["terrain.slope_rad", "2.0", "range",
                                                      "-1.0472"]),
    ({"ground.mu_static": {"normal": [0.6, -0.1], "clip": [0.2, 1]}},
     ["ground.mu_static", "sd", "expected sd > 0"]),
    ({"ground.mu_static": {"normal": [0.6, 0.1]}}, ["ground.mu_static", "clip", "[0, 10]"]),
    ({"ground.mu_static": {"normal": [0.6, 0.1], "clip": [-1, 1]}},
     ["ground.mu_static", "clip bound -1", "[0, 10]"]),
    ({"terrain.kind": {"choice": ["slope", "lava"]}}, ["terrain.kind", "lava", "one of"]),
    ({"terrain.kind": {"choice": ["slope", "deck"], "p": [0.5, 0.6]}},
     ["terrain.kind", "summing to 1"]),
    ({"terrain.kind": {"uniform": [0, 1]}}, ["terrain.kind", "choice"]),
    ({"base.mass_kg": {"uniform": [3.5, 2.5]}}, ["base.mass_kg", "lo < hi"]),
    ({"base.mass_kg": 3.0}, ["nothing varies"]),
])
def test_a_bad_spec_is_refused_naming_the_key_and_what_is_allowed(entry, words):
    with pytest.raises(SpecError) as err:
        parse_spec(entry)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_a_bad_spec_stops_the_command_before_anything_runs(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("# friction cannot be negative\nground.mu_static: {uniform: [-0.1, 0.5]}\n")
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out), "--json"]) == 2
    err = capsys.readouterr()
    assert err.out == ""
    assert "ground.mu_static" in err.err and "-0.1" in err.err and "[0, 10]" in err.err
    assert not out.exists()


def test_the_spec_takes_comments_and_every_documented_form(tmp_path):
    text = """
# the paper's gear over uneven ground
terrain.slope_rad: {uniform: [0.0, 0.35]}     # 0-20 degrees
ground.mu_static: {normal: [0.6, 0.1], clip: [0.2, 1.0]}
terrain.kind: {choice: [slope, deck], p: [0.7, 0.3]}
level_controller.law: {choice: [pi, pi_rate_load]}
base.mass_kg: 3.0
"""
    spec = parse_spec(yaml.safe_load(text))
    assert [d.kind for d in spec.distributions] == ["uniform", "normal", "choice", "choice",
                                                    "fixed"]
    assert spec.dimensions == 4 and spec.fixed == {"base.mass_kg": 3.0}
    assert spec.distributions[3].p == (0.5, 0.5)
    # the normalised spec reads back as itself
    assert parse_spec(yaml.safe_load(spec.to_yaml())) == spec


# -- sampling -----------------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_the_same_seed_draws_the_same_points_in_any_partition(method):
    whole = unit_samples(method, 7, 3, 10000, 0, 10000)
    cuts = [0, 1, 333, 4096, 4097, 8191, 10000]
    parts = np.concatenate([unit_samples(method, 7, 3, 10000, a, b)
                            for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
    np.testing.assert_array_equal(whole, parts)
    assert whole.shape == (10000, 3) and np.all((whole >= 0) & (whole < 1))
    assert not np.array_equal(whole, unit_samples(method, 8, 3, 10000, 0, 10000))
    if method == "lhs":  # one point per stratum of every coordinate
        for j in range(3):
            assert sorted(np.floor(whole[:, j] * 10000).astype(int)) == list(range(10000))


def test_the_distributions_draw_what_they_say():
    spec = parse_spec({
        "terrain.slope_rad": {"uniform": [0.1, 0.3]},
        "ground.mu_static": {"normal": [0.6, 0.2], "clip": [0.3, 1.0]},
        "wind.force_n": {"normal": [1.0, 2.0], "clip": [-50.0, 50.0]},  # (25 sd: a normal)
        "terrain.kind": {"choice": ["slope", "deck", "rough"], "p": [0.5, 0.3, 0.2]},
    })
    n = 40000
    v = spec.values(unit_samples("random", 3, spec.dimensions, n, 0, n))
    s = v["terrain.slope_rad"]
    assert s.min() >= 0.1 and s.max() < 0.3 and abs(s.mean() - 0.2) < 0.002
    w = v["wind.force_n"]
    assert abs(w.mean() - 1.0) < 0.05 and abs(w.std() - 2.0) < 0.05
    mu = v["ground.mu_static"]
    from scipy.stats import truncnorm

    a, b = (0.3 - 0.6) / 0.2, (1.0 - 0.6) / 0.2
    assert mu.min() >= 0.3 and mu.max() <= 1.0
    assert abs(mu.mean() - truncnorm.mean(a, b, 0.6, 0.2)) < 0.004
    assert abs(mu.std() - truncnorm.std(a, b, 0.6, 0.2)) < 0.004
    # truncated, not clipped: no probability piled up at the bounds
    assert np.mean(mu < 0.301) < 0.01
    kinds = v["terrain.kind"]
    for k, p in (("slope", 0.5), ("deck", 0.3), ("rough", 0.2)):
        assert abs(np.mean(kinds == k) - p) < 4 * math.sqrt(p * (1 - p) / n)


# -- running ------------------------------------------------------------------------------

def test_every_landing_is_the_one_rlg_sim_lands_alone(params, reference):
    d = reference.data
    assert reference.samples == 120 and list(d["index"]) == list(range(120))
    i = int(np.flatnonzero(d["terrain.kind"] == "deck")[0])
    prm = params.with_overrides({"terrain.slope_rad": float(d["terrain.slope_rad"][i]),
                                 "ground.mu_static": float(d["ground.mu_static"][i]),
                                 "ground.mu_dynamic": float(d["ground.mu_static"][i]) * 0.5 / 0.6,
                                 "terrain.kind": "deck",
                                 "scenario.descent_rate_m_s": float(
                                     d["scenario.descent_rate_m_s"][i])})
    alone = run_landing(prm, record=False, duration_s=DURATION).metrics
    assert int(alone["outcome"][0]) == d["outcome"][i]
    assert alone["max_abs_roll_rad"][0] == pytest.approx(d["max_abs_roll_rad"][i], rel=1e-9)
    assert alone["touchdown_s"][0] == d["touchdown_s"][i]


def test_the_replay_command_lands_the_worst_case_again(reference, capsys):
    rep = report(reference)
    worst = rep["worst_cases"][0]
    i = worst["sample"]
    argv = worst["replay"].split()[1:] + ["--json"]
    assert argv[:2] == ["sim", "--true-roll"]
    assert main(argv) == 0
    alone = json.loads(capsys.readouterr().out)
    assert alone["outcome"] == OUTCOMES[reference.data["outcome"][i]]
    assert alone["max_abs_roll_deg"] == pytest.approx(
        math.degrees(reference.data["max_abs_roll_rad"][i]), abs=1e-3)


def test_local_workers_give_the_same_landings(params, reference):
    two = run_campaign(campaign(params), workers=2)
    same_landings(two.data, reference.data)
    assert two.where == "2 local workers" and two.chunks_run == 4


def test_a_key_the_plant_holds_per_batch_lands_each_value_as_its_own_batch(params):
    spec = {"base.mass_kg": {"choice": [2.5, 3.5]}, "terrain.slope_rad": {"uniform": [0, 0.2]}}
    c = campaign(params, samples=16, chunk=16, spec=spec)
    d = run_chunk(c, 0, 16)
    for i in (int(np.flatnonzero(d["base.mass_kg"] == m)[0]) for m in (2.5, 3.5)):
        prm = params.with_overrides({"base.mass_kg": float(d["base.mass_kg"][i]),
                                     "terrain.slope_rad": float(d["terrain.slope_rad"][i])})
        alone = run_landing(prm, record=False, duration_s=DURATION).metrics
        assert alone["touchdown_s"][0] == d["touchdown_s"][i]
        assert alone["max_abs_roll_rad"][0] == pytest.approx(d["max_abs_roll_rad"][i], rel=1e-9)
    heavy, light = (d["base.mass_kg"] == 3.5), (d["base.mass_kg"] == 2.5)
    assert heavy.any() and light.any()


def test_a_dask_cluster_gives_the_same_landings_even_when_a_worker_dies(params, reference):
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        assert len(pids) == 2
        killed: list[int] = []

        def kill_one(fraction: float) -> None:
            # after the first chunk is in, while the others run: its tasks are lost
            if fraction > 0 and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        result = run_campaign(campaign(params), client=client, progress=kill_one)
        assert killed and result.where.startswith("dask tcp://127.0.0.1:")
        # it really died (on_error: the scheduler may still list it, and the broadcast to a
        # dead worker's address fails: a flaky-hunt run raised CommClosedError here)
        assert pids[0] not in client.run(os.getpid, on_error="ignore").values()
    same_landings(result.data, reference.data)
    assert len(np.unique(result.data["index"])) == result.samples == 120


def test_an_interrupted_campaign_resumes_from_what_it_wrote(params, reference, tmp_path):
    c = campaign(params)

    class StopCampaignError(Exception):
        pass

    def stop_after_two(fraction: float) -> None:
        if fraction >= 0.5:
            raise StopCampaignError

    with pytest.raises(StopCampaignError):
        run_campaign(c, out_dir=tmp_path, progress=stop_after_two)
    assert len(list((tmp_path / "chunks").glob("chunk_*.npz"))) == 2
    resumed = run_campaign(c, out_dir=tmp_path, resume=True)
    assert resumed.chunks_loaded == 2 and resumed.chunks_run == 2
    same_landings(resumed.data, reference.data)
    # another campaign does not mix with it
    with pytest.raises(SpecError, match="seed"):
        run_campaign(campaign(params, seed=1), out_dir=tmp_path, resume=True)
    with pytest.raises(SpecError, match="--resume"):
        run_campaign(c, out_dir=tmp_path)


def test_the_command_writes_and_resumes_its_directory(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    out = tmp_path / "run"
    args = ["campaign", str(spec), "--samples", "60", "--chunk-size", "20", "--duration",
            str(DURATION), "--workers", "1", "--seed", "5"]
    assert main([*args, "--out", str(out), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    for name in ("samples.csv", "report.json", "failure_vs_inputs.png", "distributions.png",
                 "manifest.json", "spec.yaml", "params.yaml"):
        assert (out / name).is_file(), name
    assert first["samples"] == 60 and first["seed"] == 5
    assert set(first["probabilities"]) == set(OUTCOMES)
    assert sum(v["count"] for v in first["probabilities"].values()) == 60
    rows = (out / "samples.csv").read_text().splitlines()
    assert len(rows) == 61 and rows[0].startswith("index,terrain.slope_rad")
    # --resume DIR alone: everything was written, so nothing runs again and the answer holds
    assert main(["campaign", "--resume", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["chunks_loaded"] == 3 and again["chunks_run"] == 0
    assert again["probabilities"] == first["probabilities"]


def test_ctrl_c_keeps_the_finished_chunks_and_says_how_to_resume(tmp_path):
    import subprocess
    import sys
    import time

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlg_nodes.cli", "campaign", str(spec), "--samples", "40000",
         "--chunk-size", "20", "--duration", str(DURATION), "--workers", "2", "--out",
         str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)  # its own group: the cleanup below takes its workers too
    try:
        deadline = time.monotonic() + 240
        while not list(out.glob("chunks/chunk_*.npz")) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == 130, err
    kept = len(list(out.glob("chunks/chunk_*.npz")))
    # (2000 chunks: about a minute of work; the signal comes after the first)
    assert 1 <= kept < 2000 and f"--resume {out}" in err and f"{kept} chunks of 2000" in err


def test_early_stop_ends_at_the_first_chunk_whose_intervals_are_narrow_enough(params):
    # gentle ground: almost every landing levels, so the intervals narrow quickly
    spec = {"terrain.slope_rad": {"uniform": [0.0, 0.1]}}
    c = campaign(params, samples=2000, chunk=50, spec=spec)
    width = 0.08
    one = run_campaign(c, workers=1, until_ci=width)
    two = run_campaign(c, workers=2, until_ci=width)
    assert one.stopped_early and one.samples < 2000 and one.samples % 50 == 0
    same_landings(one.data, two.data)
    counts = np.bincount(one.data["outcome"], minlength=len(OUTCOMES))
    assert ci_narrow_enough(counts, one.samples, width)
    shorter = np.bincount(one.data["outcome"][:-50], minlength=len(OUTCOMES))
    assert not ci_narrow_enough(shorter, one.samples - 50, width)


# -- what the report says -----------------------------------------------------------------

def test_wilson_interval_matches_its_formula_at_known_points():
    p, lo, hi = wilson(np.array([0, 5, 10]), 10)
    np.testing.assert_allclose(p, [0.0, 0.5, 1.0])
    # Wilson score interval, z = 1.959964: 0/10 -> [0, 0.2775], 5/10 -> [0.2366, 0.7634]
    np.testing.assert_allclose(lo, [0.0, 0.23659, 0.72246], atol=1e-4)
    np.testing.assert_allclose(hi, [0.27754, 0.76341, 1.0], atol=1e-4)


def test_the_sensitivity_index_ranks_the_input_that_drives_a_failure():
    rng = np.random.default_rng(11)
    n = 4000
    x1, x2 = rng.random(n), rng.random(n)
    kind = rng.choice(["slope", "deck"], n)
    y = (x1 > 0.7) | ((kind == "deck") & (rng.random(n) < 0.2))
    s1, s2, sk = sensitivity(x1, y), sensitivity(x2, y), sensitivity(kind, y)
    assert s1 > 0.4 and sk > 0.01 and s2 < 0.005
    # a failure in the middle of the range counts as much as one at an end
    assert sensitivity(x1, np.abs(x1 - 0.5) < 0.15) > 0.4
    assert direction(x1, y) == 1 and direction(-x1, y) == -1
    # both ends failing is no direction; nor is a choice
    assert direction(x1, np.abs(x1 - 0.5) > 0.35) is None and direction(kind, y) is None


def test_the_report_names_the_slope_as_what_makes_the_gear_slide(params, reference):
    probs = probabilities(reference)
    assert sum(v["count"] for v in probs.values()) == reference.samples
    for v in probs.values():
        assert v["ci_low"] <= v["p"] <= v["ci_high"]
    dr = drivers(reference)
    assert "slid" in dr, probs
    assert dr["slid"][0]["key"] == "terrain.slope_rad" and dr["slid"][0]["direction"] == 1
    rep = report(reference, "config/prototype.yaml")
    assert rep["worst_cases"][0]["outcome"] != "levelled"
    assert "--config config/prototype.yaml" in rep["worst_cases"][0]["replay"]
    assert replay_command(reference, 0, None).startswith("rlg sim --true-roll --duration 3.0")
    assert json.loads(json.dumps(rep)) == rep  # one JSON object, nothing non-serialisable


def test_the_campaign_core_has_no_ros():
    import subprocess
    import sys

    code = ("import sys, rlg_sim.studies.campaign, rlg_sim.studies.campaign_stats, "
            "rlg_sim.studies.campaign_figures; "
            "sys.exit(1 if 'rclpy' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_the_command_runs_on_a_scheduler_given_by_address(tmp_path, capsys):
    import distributed

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    args = ["campaign", str(spec), "--samples", "40", "--chunk-size", "20", "--duration",
            str(DURATION), "--json"]
    assert main([*args, "--workers", "1"]) == 0
    local = json.loads(capsys.readouterr().out)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        assert main([*args, "--scheduler", cluster.scheduler_address]) == 0
    remote = json.loads(capsys.readouterr().out)
    assert remote["ran_on"] == f"dask {cluster.scheduler_address}"
    assert remote["probabilities"] == local["probabilities"]
    assert remote["worst_cases"] == local["worst_cases"]


def test_a_scheduler_that_does_not_answer_is_named(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    assert main(["campaign", str(spec), "--samples", "4", "--scheduler",
                 "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "tcp://127.0.0.1:9" in err and "cannot connect" in err
