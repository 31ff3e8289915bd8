"""`rlg fit`: recovering changed parameters from recorded landings, predicting a held-out
landing, the --json object, calibrated.yaml, and bad inputs.

The data are synthetic: landings from a parameter file with changed ground, slope and
descent rate, recorded through the node graph (one `rlg launch sim` landing, its bag cut
down to what the prototype records) and by `rlg sim --out` (its emulated MPU-6050 and Kalman
filter in the loop); the fits start from the package's file.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlg_nodes.bags import BagWriter, bag_info, iter_messages
from rlg_nodes.bags.reading import _suffix_match
from rlg_sim.params.config import default_config_path
from rlg_sim.params.config_edit import set_values
from rlg_sim.params.params import load_params

#: The changed values the data are recorded with (the package's: 1500, 30, 0.2094, 0.5).
TRUE = {"ground.stiffness_n_m": 2200.0, "ground.damping_n_s_m": 42.0,
        "terrain.slope_rad": 0.19, "scenario.descent_rate_m_s": 0.58}
PROTOTYPE_TOPICS = ("imu/data", "joint_states", "touchdown")
JSON_KEYS = {"fitted", "initial", "uncertainty", "identifiable", "rms_before", "rms_after",
             "landings", "evaluations", "wall_s"}


def rlg(*args: str, env: dict | None = None, timeout: float = 600.0
        ) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlg_nodes.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def keep_topics(src: Path, dst: Path, wanted: tuple[str, ...]) -> Path:
    """A copy of bag src with only the `wanted` topics (the prototype's)."""
    writer = BagWriter(dst)
    writer.open()
    conns = {}
    for k, (topic, msgtype, t_ns, data) in enumerate(iter_messages(src)):
        if any(_suffix_match(topic, c) for c in wanted):
            if topic not in conns:
                conns[topic] = writer.add_topic(topic, msgtype)
            writer.write(conns[topic], t_ns, data)
        if k % 200 == 199:
            writer.flush()  # chunks as the recorder closes them, so a cut bag keeps some
    writer.close()
    return dst


def record_graph(root: Path, config: Path) -> Path:
    """A 2.6 s `rlg launch sim --config config` landing into root/graph (a domain of its
    own), its bag cut to the prototype's topics: root/prototype_bag, returned."""
    from conftest import _next_domain_id

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(_next_domain_id()), ROS_LOG_DIR=str(root / "roslog"))
    graph = root / "graph"
    res = rlg("launch", "sim", "--config", str(config), "--out", str(graph), "--duration",
              "2.6", "--json", "--log-dir", str(root / "logs"), env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    return keep_topics(graph / "bag", root / "prototype_bag", PROTOTYPE_TOPICS)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """The changed file, a graph recording with the prototype's topics only, and two
    `rlg sim --out` runs of the changed ground: A at the file's 12 degrees and 0.5 m/s,
    B at 6 degrees and 0.35 m/s (held out)."""
    root = tmp_path_factory.mktemp("fit")
    text = set_values(default_config_path().read_text(), "sim_plant", TRUE, note="changed")
    changed = root / "changed.yaml"
    changed.write_text(text)
    ground_only = root / "ground.yaml"
    ground_only.write_text(set_values(default_config_path().read_text(), "sim_plant", {
        k: v for k, v in TRUE.items() if k.startswith("ground.")}, note="changed"))
    bag = record_graph(root, changed)
    runs = {}
    for name, extra in (("A", []), ("B", ["--slope", "6", "--descent-rate", "0.35"])):
        runs[name] = root / name
        res = rlg("sim", "--config", str(ground_only), "--out", str(runs[name]),
                  "--duration", "2.8", *extra)
        assert res.returncode == 0, res.stderr
    return {"root": root, "bag": bag, "runs": runs, "graph_bag": root / "graph" / "bag"}


def test_the_bag_holds_only_what_the_prototype_records(data):
    assert sorted(t.lstrip("/") for t in bag_info(data["bag"]).topics) == sorted(
        PROTOTYPE_TOPICS)


def test_a_bag_with_imu_roll_instead_of_imu_data_is_read_alike(data, tmp_path):
    from rlg_nodes.bags import read_landing
    from rlg_nodes.commands.fit import read_recorded

    leg = load_params().leg
    other = keep_topics(data["graph_bag"], tmp_path / "roll_only",
                        ("imu/roll", "joint_states", "touchdown"))
    a, b = read_landing(data["bag"], roll_source="imu"), read_landing(other, roll_source="imu")
    assert (a.roll_source, b.roll_source) == ("imu/data", "imu/roll")
    # the same estimates (imu/roll is the orientation's roll; best effort, so a message
    # may be missing from either); only their times differ: unstamped, imu/roll is timed
    # by the joint_states before it
    assert len(b.roll) >= 0.95 * len(a.roll)
    # (an imu/roll whose imu/data twin was dropped finds only a neighbour sample's estimate)
    twin = np.abs(b.roll[:, None] - a.roll[None, :]).min(axis=1) < 1e-9
    assert np.mean(twin) >= 0.95
    assert np.max(np.abs(b.roll)) > math.radians(3)
    landing = read_recorded(other, "b", leg, tmp_path, [])
    assert np.isfinite(landing.roll).all() and landing.t[0] < 0 < landing.t[-1]


def test_fit_recovers_the_changed_values_from_a_graph_recording(data):
    """Each of the four changed values within 10 % and within three of its reported
    (1 sigma) uncertainties; measured on such recordings: about one of them or less. The
    fit finishes on the IMU chain, the graph's level controller acts on the estimate."""
    res = rlg("fit", str(data["bag"]), "--params", ",".join(TRUE), "--json", "--maxiter", "8")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert set(doc) == JSON_KEYS and doc["landings"] == 1
    for key, true in TRUE.items():
        assert doc["initial"][key] == pytest.approx(load_params().flat[
            next(k for k in load_params().flat if k[1] == key)])
        assert doc["identifiable"][key], key
        err = abs(doc["fitted"][key] - true)
        assert err <= 0.10 * abs(true), (key, doc["fitted"][key], true)
        assert err <= 3 * doc["uncertainty"][key], (key, doc["fitted"][key],
                                                    doc["uncertainty"])
    assert doc["rms_after"]["roll_rad"] * 5 <= doc["rms_before"]["roll_rad"]


SLOPES = ("servo.cw_compliance_slope", "servo.ccw_compliance_slope")


@pytest.fixture(scope="module")
def ax_graph(tmp_path_factory):
    """One `rlg launch sim` landing with the AX-18A servo model and both compliance slope
    registers at 64 (the factory's: 32), its bag cut to the prototype's topics, and the
    package's file with the AX-18A model (the fit's start)."""
    root = tmp_path_factory.mktemp("fit_ax")
    ax = set_values(default_config_path().read_text(), "/**", {"servo.model": "ax18a"},
                    note="the prototype's servos")
    start = root / "ax.yaml"
    start.write_text(ax)
    changed = root / "ax_changed.yaml"
    changed.write_text(set_values(ax, "/**", dict.fromkeys(SLOPES, 64), note="changed"))
    return {"root": root, "start": start, "bag": record_graph(root, changed)}


def test_fit_recovers_the_ax18a_compliance_slopes_from_a_graph_recording(ax_graph):
    """The slopes are fitted as the slope they act as [ticks], continuous between the
    register's steps, and written back as the register of the nearest step; each within
    10 % and three reported uncertainties (measured: 0.5 % and 0.3 of one, with the
    finish on the IMU chain, whose level law answers each sample as level_controller
    does)."""
    out = ax_graph["root"] / "fit"
    res = rlg("fit", str(ax_graph["bag"]), "--config", str(ax_graph["start"]), "--params",
              ",".join(SLOPES), "--json", "--maxiter", "8", "--out", str(out))
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    for key in SLOPES:
        assert doc["initial"][key] == 32.0 and doc["identifiable"][key], key
        err = abs(doc["fitted"][key] - 64.0)
        assert err <= 0.10 * 64.0, (key, doc["fitted"])
        assert err <= 3.0 * doc["uncertainty"][key], (key, doc["fitted"], doc["uncertainty"])
    assert doc["rms_after"]["roll_rad"] * 5 <= doc["rms_before"]["roll_rad"]
    params = load_params(out / "calibrated.yaml")
    assert (params.servo.cw_compliance_slope, params.servo.ccw_compliance_slope) == (64, 64)
    # with the PID servo model the slopes change nothing: refused, naming why
    res = rlg("fit", str(ax_graph["bag"]), "--params", SLOPES[0])
    assert res.returncode == 2 and "servo.model ax18a only" in res.stderr, res.stderr


def test_rlg_sim_lands_as_the_graph_with_the_ax18a(ax_graph):
    """The headless loop is the graph's: `rlg sim` of the same file follows the graph's true
    roll (sim/base_pose) through the landing within 2e-4 rad RMS (measured: 4e-5). That
    needs its level law to answer each IMU sample once, as level_controller does, and its
    AX-18A model to quantise on the file's servo calibration, as sim_plant's does (with
    neither: 5e-3 rad RMS, 1.5e-2 at most)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    truth = []
    for topic, msgtype, _, raw in iter_messages(ax_graph["root"] / "graph" / "bag"):
        if topic.endswith("sim/base_pose"):
            m = store.deserialize_cdr(raw, msgtype)
            q = m.pose.orientation
            truth.append((m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                          2.0 * math.atan2(q.x, q.w)))
    truth = np.array(truth)
    run = ax_graph["root"] / "headless"
    res = rlg("sim", "--config", str(ax_graph["root"] / "ax_changed.yaml"), "--out", str(run),
              "--duration", "2.6")
    assert res.returncode == 0, res.stderr
    with open(run / "landing.csv") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t_s"]) for r in rows])
    roll = np.array([float(r["roll_rad"]) for r in rows])
    during = (truth[:, 0] > 0.9) & (truth[:, 0] < t[-1])  # from before the touchdown on
    assert np.ptp(truth[during, 1]) > 0.1  # (the landing tilts the base)
    diff = np.interp(truth[during, 0], t, roll) - truth[during, 1]
    assert np.sqrt(np.mean(diff ** 2)) < 2e-4, (np.sqrt(np.mean(diff ** 2)), np.abs(diff).max())


FRICTION = {"ground.mu_static": 0.45, "ground.mu_dynamic": 0.35}  # the file's: 0.6, 0.5


@pytest.fixture(scope="module")
def friction_graph(tmp_path_factory):
    """One `rlg launch sim` landing on ground of less friction than the file's (the feet
    slide more), its bag cut to the prototype's topics."""
    root = tmp_path_factory.mktemp("fit_friction")
    changed = root / "friction.yaml"
    changed.write_text(set_values(default_config_path().read_text(), "sim_plant", FRICTION,
                                  note="changed"))
    return record_graph(root, changed)


def test_fit_recovers_the_ground_friction_from_a_graph_recording(friction_graph):
    """Both coefficients from the package's file, within 10 % and three reported
    uncertainties (measured: 1.3 % and 0.6 %, half an uncertainty each), the search kept
    to sliding friction at most sticking friction."""
    res = rlg("fit", str(friction_graph), "--params", ",".join(FRICTION), "--json",
              "--maxiter", "8")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    for key, true in FRICTION.items():
        err = abs(doc["fitted"][key] - true)
        assert doc["identifiable"][key], key
        assert err <= 0.10 * true, (key, doc["fitted"])
        assert err <= 3.0 * doc["uncertainty"][key], (key, doc["fitted"], doc["uncertainty"])
    assert doc["rms_after"]["roll_rad"] * 5 <= doc["rms_before"]["roll_rad"]
    # mu_static alone: the calibrated file holds the dynamic coefficient the model ran with
    out = friction_graph.parent / "fit_static"
    res = rlg("fit", str(friction_graph), "--params", "ground.mu_static", "--json",
              "--maxiter", "3", "--imu-runs", "0", "--out", str(out))
    assert res.returncode == 0, res.stderr
    mu_s = json.loads(res.stdout)["fitted"]["ground.mu_static"]
    ground = load_params(out / "calibrated.yaml").ground
    assert ground.mu_s == pytest.approx(mu_s, rel=1e-5) and mu_s < 0.5  # (under the file's mu_d)
    assert ground.mu_d == pytest.approx(mu_s * 0.5 / 0.6, rel=1e-5)


def test_friction_keys_stay_in_order():
    """mu_dynamic <= mu_static, which the file's check holds and no key's range can: a lone
    mu_dynamic's bounds stop at the file's mu_static (bounds wholly past it are refused,
    naming both); a lone mu_static brings mu_dynamic at the file's ratio, in the batch and
    in the finish's landings alike; with both fitted a candidate out of order costs as much
    as one that never lands, and the finish's steps are put back in order."""
    from rlg_sim.studies.fit import (
        NO_TOUCHDOWN_RESIDUAL,
        FitError,
        FitProblem,
        RecordedLanding,
        model_inputs,
        parse_keys,
    )

    params = load_params()  # mu_static 0.6, mu_dynamic 0.5
    (dyn,) = parse_keys(["ground.mu_dynamic"], params)
    assert (dyn.lo, dyn.hi) == (0.25, 0.6)  # [x0 / 2, x0 * 2] cut at mu_static
    (sta,) = parse_keys(["ground.mu_static"], params)
    assert (sta.lo, sta.hi) == (0.3, 1.2)
    low, _ = model_inputs(params, {"ground.mu_static": 0.42})
    assert (low.ground.mu_s, low.ground.mu_d) == pytest.approx((0.42, 0.35))
    with pytest.raises(FitError, match="ground.mu_dynamic.*ground.mu_static = 0.6"):
        parse_keys(["ground.mu_dynamic=0.7:0.9"], params)
    keys = parse_keys(["ground.mu_static", "ground.mu_dynamic"], params)
    assert [(k.lo, k.hi) for k in keys] == [(0.3, 1.2), (0.25, 1.0)]  # both free
    t = np.arange(-0.05, 0.3, 0.005)
    rec = RecordedLanding("flat", t, np.zeros(len(t)), np.zeros((len(t), 4)),
                          np.zeros((len(t), 4)))
    prob = FitProblem([rec], [params], keys, (-0.05, 0.25), {
        "roll_rad": 0.01, "joint_position_rad": 0.01, "effort_nm": 0.1})
    r = prob.residuals(np.array([[0.5, 0.4], [0.4, 0.5]]))
    assert np.all(r[1] == NO_TOUCHDOWN_RESIDUAL) and np.all(np.abs(r[0]) < NO_TOUCHDOWN_RESIDUAL)
    assert prob.into_order(np.array([0.4, 0.5])).tolist() == [0.4, 0.4]
    assert prob.into_order(np.array([0.5, 0.4])).tolist() == [0.5, 0.4]


GROUND = "ground.stiffness_n_m,ground.damping_n_s_m"


@pytest.fixture(scope="module")
def fitted_a(data):
    """`rlg fit A --params GROUND --json --out DIR`: (the printed object, DIR)."""
    out = data["root"] / "fitA"
    res = rlg("fit", str(data["runs"]["A"]), "--params", GROUND, "--json", "--out", str(out),
              "--maxiter", "8")
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout), out


def test_fit_of_a_run_recovers_the_ground_within_its_uncertainty(data, fitted_a):
    """A run of `rlg sim` (emulated IMU in its loop), fitted on the IMU chain at the end:
    within three reported (1 sigma) uncertainties (measured: about half of one)."""
    doc, out = fitted_a
    keys = GROUND
    for key in keys.split(","):
        err = abs(doc["fitted"][key] - TRUE[key])
        assert err <= 3 * doc["uncertainty"][key], (key, doc["fitted"][key],
                                                    doc["uncertainty"])
        assert err <= 0.10 * TRUE[key]
    assert doc["rms_after"]["roll_rad"] * 5 <= doc["rms_before"]["roll_rad"]
    # --out: fit.json holds the printed object (and more), the calibrated file loads with
    # the fitted values in place, each marked, the file's comments kept; the figures.
    saved = json.loads((out / "fit.json").read_text())
    assert {k: saved[k] for k in JSON_KEYS} == {**doc, "wall_s": saved["wall_s"]}
    cal = (out / "calibrated.yaml").read_text()
    params = load_params(out / "calibrated.yaml")
    assert params.ground.k == pytest.approx(doc["fitted"]["ground.stiffness_n_m"], rel=1e-5)
    assert params.ground.b == pytest.approx(doc["fitted"]["ground.damping_n_s_m"], rel=1e-5)
    assert cal.count(f"# fitted by rlg fit from {data['runs']['A']}") == 2
    original = default_config_path().read_text()
    comments = [ln.strip() for ln in original.splitlines() if ln.strip().startswith("#")]
    assert all(c in cal for c in comments)
    assert "# k, Section VI-A" in cal.split("stiffness_n_m:")[1].splitlines()[0]
    for name in ("fig5_inclination_legs.png", "fig6_joint_angles.png", "fig7_joint_torques.png"):
        assert (out / name).stat().st_size > 10_000


def test_calibrated_file_predicts_a_held_out_landing_better(data, fitted_a):
    """Calibrated on A (12 degrees, 0.5 m/s), the model predicts B (6 degrees, 0.35 m/s)
    better than the package's file: held-out residuals of every signal."""
    from rlg_nodes.commands.fit import read_recorded, touchdown_detector_of
    from rlg_sim.studies.fit import FitProblem, landing_params, noise_scales, parse_keys

    default = load_params()
    landing = read_recorded(data["runs"]["B"], "B", default.leg, data["root"], [],
                            touchdown_detector_of(None, default))
    assert landing.scenario["terrain.slope_rad"] == pytest.approx(math.radians(6))

    def held_out(path: Path | None) -> dict[str, float]:
        params = load_params(path)
        keys = parse_keys(GROUND.split(","), params)
        prob = FitProblem([landing], [landing_params(params, landing, keys)], keys,
                          (-0.05, 1.0), noise_scales([landing]))
        return prob.rms(np.array([k.initial for k in keys]))

    before, after = held_out(None), held_out(fitted_a[1] / "calibrated.yaml")
    assert after["roll_rad"] * 3 <= before["roll_rad"], (before, after)
    assert after["joint_position_rad"] < before["joint_position_rad"]
    assert after["effort_nm"] < before["effort_nm"]


def test_a_truncated_bag_is_read_as_far_as_readable_and_a_landing_without_touchdown_left_out(
        data, tmp_path):
    torn = tmp_path / "torn"
    torn.mkdir()
    (mcap,) = data["bag"].glob("*.mcap")
    raw = mcap.read_bytes()
    (torn / mcap.name).write_bytes(raw[: int(len(raw) * 0.85)])
    short = tmp_path / "short"
    assert rlg("sim", "--out", str(short), "--duration", "1.0").returncode == 0
    res = rlg("fit", str(torn), str(short), "--params", "ground.stiffness_n_m", "--json",
              "--maxiter", "2", "--imu-runs", "0")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["landings"] == 1 and set(doc) == JSON_KEYS
    assert f"{torn}: truncated bag, read as far as it is readable" in res.stderr
    assert f"left out {short}: no touchdown detected" in res.stderr
    assert not (torn / "metadata.yaml").exists()  # the input is not repaired in place
    only = rlg("fit", str(short), "--params", "ground.stiffness_n_m")
    assert only.returncode == 2
    assert str(short) in only.stderr and "no landing with a detected touchdown" in only.stderr


def test_bad_inputs_are_refused_in_one_line(data, tmp_path):
    partial = keep_topics(data["bag"], tmp_path / "joints_only", ("joint_states",))
    res = rlg("fit", str(partial), "--params", "ground.stiffness_n_m")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0
    assert "lacks imu/data, touchdown" in res.stderr
    for spec, said in (("ground.stifness_n_m", "not a key of the parameter table"),
                       ("leg.l1_m", "cannot be fitted"),
                       ("ground.stiffness_n_m=0:1e9", "outside the table's range"),
                       ("ground.stiffness_n_m=2000:1000", "LO < HI")):
        res = rlg("fit", str(data["runs"]["A"]), "--params", spec)
        assert res.returncode == 2, spec
        assert said in res.stderr and res.stderr.strip().count("\n") == 0, res.stderr
        if "not a key" in said or "cannot be fitted" in said:
            assert "fittable keys: ground.stiffness_n_m, ground.damping_n_s_m" in res.stderr
    res = rlg("fit", str(tmp_path / "nowhere"), "--params", "ground.stiffness_n_m")
    assert res.returncode == 2 and "does not exist" in res.stderr
    res = rlg("fit", str(data["runs"]["A"]), "--params", "ground.stiffness_n_m",
              "--window=1:0")
    assert res.returncode == 2 and "START < END" in res.stderr
    res = rlg("fit", str(data["runs"]["A"]), "--params", "ground.stiffness_n_m",
              "--imu-runs", "-1")
    assert res.returncode == 2 and "--imu-runs -1" in res.stderr


def test_uncertainty_says_not_identifiable_for_a_key_the_data_cannot_see():
    from rlg_sim.studies.fit import uncertainty_from_jacobian

    rng = np.random.default_rng(3)
    J = np.column_stack([rng.normal(size=200), np.zeros(200), 1e-4 * rng.normal(size=200)])
    r = rng.normal(size=200)
    sigma, ok = uncertainty_from_jacobian(J, r, np.ones(3))
    assert ok.tolist() == [True, False, False]
    assert math.isfinite(sigma[0]) and sigma[0] < 0.5 and np.isinf(sigma[1:]).all()


def test_the_fitting_core_has_no_ros():
    import ast

    src = Path(__file__).parents[1] / "rlg_sim" / "studies" / "fit.py"
    names = {a.name.split(".")[0] for node in ast.walk(ast.parse(src.read_text()))
             if isinstance(node, ast.Import) for a in node.names}
    names |= {node.module.split(".")[0] for node in ast.walk(ast.parse(src.read_text()))
              if isinstance(node, ast.ImportFrom) and node.module}
    assert not names & {"rclpy", "rlg_nodes"}


def test_touchdown_is_found_again_on_the_recorded_efforts():
    """rlg fit aligns a bag at the sample the detector decided on, not at when the
    `touchdown` message arrived: on 200 Hz efforts that step up by 0.6 N m at the left hip
    at 1.0 s, first_touchdown fires after the debounce, on a sample's own time."""
    from rlg_sim.model.touchdown import first_touchdown

    td = load_params().touchdown
    rng = np.random.default_rng(17)
    t = np.arange(400) / 200.0
    effort = rng.normal(0.0, 0.005, (400, 4))
    effort[t >= 1.0, 0] += 0.6
    got = first_touchdown(t, effort, td)
    assert got in t and 1.0 <= got <= 1.0 + td.debounce_s + 1 / 200.0
    # the knees only watched when asked: a knee's step alone is seen with (0, 1), not (0,)
    knee = rng.normal(0.0, 0.005, (400, 4))
    knee[t >= 1.0, 1] += 0.6
    assert first_touchdown(t, knee, td, (0, 1)) is not None
    assert first_touchdown(t, knee, td, (0,)) is None
    assert first_touchdown(t, rng.normal(0.0, 0.005, (400, 4)), td) is None


def test_a_sampled_detectors_mean_decision_delay_over_its_phases():
    """expected_decision_delay: a signal above the threshold from row 10 on is declared
    by a detector seeing every 5th row (200 Hz on 1 kHz rows) 0-4 rows later, 2 on
    average; one row later when the first row after contact is still below; with every
    row seen and a debounce of 5 samples, 4 rows after; never: inf."""
    from rlg_sim.model.touchdown import expected_decision_delay

    sig = np.zeros((60, 3, 2))
    sig[10:, 0, 0] = 1.0
    sig[11:, 1, 1] = 1.0
    sig[10, 1, 1] = 0.2  # below the threshold of 0.25
    first = np.array([10, 10, 10])
    got = expected_decision_delay(sig, first, 5, 1, 0.25)
    assert got[:2].tolist() == [2.0, 3.0] and np.isinf(got[2])
    assert expected_decision_delay(sig, first, 1, 5, 0.25)[:2].tolist() == [4.0, 5.0]


def test_the_models_touchdown_moves_with_the_impact_without_period_steps():
    """The model's efforts change once per 1 ms period, so its own detector's decision
    moves in 1 ms steps as the descent rate moves the impact: the fit aligns each candidate
    at its first contact instead (interpolated between periods) plus the mean delay of the
    recording's detector. Over descent rates 1e-4 m/s apart (the impact about 0.25 ms),
    that touchdown moves by even amounts, and sits 2-3 ms after the contact for 200 Hz
    recordings (half a period plus the mean wait for a 5 ms sample)."""
    from rlg_sim.studies.fit import simulate_batch

    params = load_params()
    rates = 0.58 + 1e-4 * np.arange(12)
    batch = simulate_batch(params, {"scenario.descent_rate_m_s": rates}, until_s=0.05,
                           interval_s=0.005)
    steps = np.diff(batch.touchdown)
    assert np.all(steps < 0), steps  # faster: earlier
    assert np.ptp(steps) < 0.2 * abs(np.mean(steps)), steps  # no 1 ms jumps
    one_khz = simulate_batch(params, {"scenario.descent_rate_m_s": rates}, until_s=0.05,
                             interval_s=0.001)
    # every row seen, the debounce's 5 samples: 4 rows more than the first above, less
    # the mean wait for a 5 ms sample (2 rows)
    assert one_khz.touchdown - batch.touchdown == pytest.approx(np.full(12, 0.002), abs=1e-9)


def test_the_fit_finds_a_recordings_alignment_within_its_sample_interval():
    """A model landing sampled at 200 Hz whose touchdown was found 1.5 ms late (the
    detector's sample fell there): fitted with the stiffness changed, the alignment comes
    back as +1.5 ms and the stiffness as the model's, the alignment bounded by half the
    sample interval either side and held near its middle by a prior."""
    from rlg_sim.studies.fit import RecordedLanding, fit, parse_keys, simulate_batch

    params = load_params()
    batch = simulate_batch(params, {"ground.stiffness_n_m": np.array([1500.0])},
                           until_s=0.6, interval_s=0.005)
    t = np.arange(-0.05, 0.6, 0.005)
    sim = batch.at(np.array([0]), t + 0.0015)
    rec = RecordedLanding("model", t, sim["roll_rad"][0, :, 0], sim["joint_position_rad"][0],
                          sim["effort_nm"][0])
    keys = parse_keys(["ground.stiffness_n_m=1000:2500"], params)
    got = fit([rec], params.with_overrides({"ground.stiffness_n_m": 1200.0}), keys,
              window=(-0.05, 0.5), maxiter=6)
    assert got.problem.lo[-1] == pytest.approx(-0.0025)
    assert got.alignment_s[0] == pytest.approx(0.0015, abs=2e-4)
    assert got.fitted[0] == pytest.approx(1500.0, rel=0.01)
    # the shift's prior residual, last: the shift over a uniform phase's spread, T / sqrt 12
    prior = got.problem.residuals(np.array([[1500.0, 0.001]]))[0, -1]
    assert prior == pytest.approx(0.001 / (0.005 / math.sqrt(12.0)), rel=1e-3)
    # the RMS per signal [unit] read back from scaled residual rows (how a fit that finishes
    # on the IMU chain reports its chains') is the one of the landing itself
    x = np.array([1450.0, 0.001])
    assert got.problem.rms_of(got.problem.residuals(x[None])) == pytest.approx(
        got.problem.rms(x), rel=1e-9)
    assert got.problem.rms(x)["roll_rad"] > 0
