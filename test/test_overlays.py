"""`rlg plot` and `rlg compare` on `rlg sim --out` run directories, as a user runs them.

Two landings (8 and 12 degree slopes, 0.8 m/s descent, 2 s) are simulated by the real
`rlg sim --out`, once for the module, in separate processes; the commands run on them as
subprocesses. Bags and `rlg launch --out` directories are in test_bags_analysis.py, which
records bags through the node graph's topics.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlg_nodes.bags import (
    InputError,
    classify,
    default_labels,
    given_labels,
    read_input,
    read_run_csv,
)
from rlg_sim import load_params
from rlg_sim.loop.metrics import LEVEL_TOLERANCE_RAD, leg_vertical_length, settle_time
from rlg_sim.model.plant_arrays import JOINT_NAMES

PARAMS = load_params()
DT = PARAMS.control_dt
SLOPES = (8.0, 12.0)
RUN_ARGS = ("--descent-rate", "0.8", "--duration", "2.0")


def _rlg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlg_nodes.cli", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[float, tuple[Path, dict]]:
    """{slope_deg: (run directory, its summary.json)}, written by `rlg sim --out`."""
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for slope in SLOPES:
        d = root / f"slope{slope:g}"
        res = _rlg("sim", "--slope", f"{slope:g}", *RUN_ARGS, "--out", str(d))
        assert res.returncode == 0, res.stderr
        out[slope] = d, json.loads((d / "summary.json").read_text())
    return out


def test_run_csv_trace_is_the_runs_landing(runs):
    """The trace read from landing.csv holds the landing summary.json describes."""
    d, s = runs[12.0]
    tr = read_run_csv(d / "landing.csv", "run")
    # touchdown is the detected one: the end of the period the level controller came on in
    assert tr.touchdown_s == pytest.approx(s["lc_trigger_s"] + DT, abs=1e-9)
    assert tr.touchdown_s - s["touchdown_s"] < 0.02  # after first contact, as in a bag
    assert not tr.lc_active[tr.t < tr.touchdown_s].any() and tr.lc_active[-1]
    assert math.degrees(np.max(np.abs(tr.roll))) == pytest.approx(s["max_abs_roll_deg"],
                                                                  abs=1e-6)
    assert math.degrees(tr.roll[-1]) == pytest.approx(s["final_roll_deg"], abs=1e-6)
    settle = settle_time(tr.t, tr.roll, LEVEL_TOLERANCE_RAD, 0.0, since=s["touchdown_s"])
    assert settle == pytest.approx(s["level_settle_s"], abs=DT)
    # leg lengths are the forward kinematics of the joint angles, as for a bag
    np.testing.assert_allclose(tr.leg_length,
                               leg_vertical_length(tr.q.reshape(-1, 2, 2), PARAMS.leg),
                               atol=1e-8)
    k0 = int(np.searchsorted(tr.t, s["touchdown_s"] - 1e-9))
    for j, leg in enumerate(("left", "right")):
        change = tr.leg_length[-1, j] - tr.leg_length[k0, j]
        assert change == pytest.approx(s["leg_height_change_m"][leg], abs=1e-6)
    assert np.max(np.abs(tr.tau)) == pytest.approx(s["peak_joint_torque_nm"], abs=1e-6)
    # the imu roll source is the controller's estimate: each row's is the one it used in
    # that period, off the true roll at the period's start (the row before) by its error
    est = read_run_csv(d / "landing.csv", "run", roll_source="imu")
    err = np.degrees(est.roll - np.concatenate(([0.0], tr.roll[:-1])))
    assert np.sqrt(np.mean(err ** 2)) == pytest.approx(s["roll_estimate_rms_error_deg"],
                                                       abs=1e-5)
    assert np.max(np.abs(err)) == pytest.approx(s["roll_estimate_max_error_deg"], abs=1e-5)
    # aligned: the same samples, touchdown at 0 s
    al = read_input(classify(d), "run")
    assert al.touchdown_s == 0.0
    np.testing.assert_allclose(al.t, tr.t - tr.touchdown_s, atol=1e-12)
    np.testing.assert_array_equal(al.roll, tr.roll)


def test_plot_overlays_two_simulation_runs(runs, tmp_path):
    (d8, _), (d12, _) = runs[8.0], runs[12.0]
    out = tmp_path / "fig"
    r = _rlg("plot", str(d8), str(d12), "--out", str(out), "--format", "svg")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "fig5_inclination_legs.svg", "fig6_joint_angles.svg", "fig7_joint_torques.svg"]
    fig5 = (out / "fig5_inclination_legs.svg").read_text()
    # one legend entry per run, named after its directory
    assert "slope8 roll" in fig5 and "slope12 roll" in fig5
    assert "time from touchdown [s]" in fig5
    r = _rlg("plot", str(d8), "--no-align", "--out", str(tmp_path / "own"), "--format", "svg")
    assert r.returncode == 0, r.stderr
    assert "time [s]" in (tmp_path / "own" / "fig6_joint_angles.svg").read_text()


def test_compare_two_simulation_runs(runs):
    (d8, s8), (d12, s12) = runs[8.0], runs[12.0]
    r = _rlg("compare", str(d8), str(d12), "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["slope8", "slope12"] and c["kinds"] == ["sim_run", "sim_run"]
    s = c["signals"]
    left, right, roll = s["left_leg_length"], s["right_leg_length"], s["roll"]
    assert left["b"]["change"] < left["a"]["change"] < 0  # the uphill leg shortens more
    assert right["b"]["change"] > right["a"]["change"] > 0
    assert roll["b"]["excursion"] > roll["a"]["excursion"]
    # the comparison's roll and legs are the runs' own summaries
    for sig, summary in (("a", s8), ("b", s12)):
        assert math.degrees(roll[sig]["excursion"]) == pytest.approx(
            summary["max_abs_roll_deg"], abs=0.05)
        assert roll[sig]["settle_s"] == pytest.approx(summary["level_settle_s"], abs=0.01)
        for leg in ("left", "right"):
            assert s[f"{leg}_leg_length"][sig]["change"] == pytest.approx(
                summary["leg_height_change_m"][leg], abs=0.001)
    assert any(v.startswith("the left leg moves more in slope12") for v in c["verdicts"])
    table = _rlg("compare", str(d8), str(d12))
    assert table.returncode == 0, table.stderr
    assert table.stdout.startswith("A = slope8, B = slope12;")


def test_compare_a_run_with_itself_finds_no_difference(runs):
    d, _ = runs[12.0]
    r = _rlg("compare", str(d), str(d), "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["slope12", "slope12 (2)"]  # told apart even so
    assert len(c["signals"]) == 11
    for entry in c["signals"].values():
        assert entry["rms_diff"] == 0.0 and entry["peak_diff"] == 0.0
        assert entry["lag_s"] == 0.0
    assert c["verdicts"][0].startswith("slope12 and slope12 (2) react at the same time")


def test_two_servo_models_compare_on_what_the_servos_report(runs, tmp_path):
    """A PID run against an AX-18A run of the same landing: the efforts compared are the
    servos' reported ones (as joint_states carries them in a bag), not the joint torque."""
    pid = runs[12.0][0]
    ax = tmp_path / "ax18a"
    r = _rlg("sim", "--slope", "12", *RUN_ARGS, "--servo-model", "ax18a", "--out", str(ax))
    assert r.returncode == 0, r.stderr
    with (ax / "landing.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    reported = np.array([[float(row[f"{j}_reported_effort_nm"]) for j in JOINT_NAMES]
                         for row in rows])
    torque = np.array([[float(row[f"{j}_effort_nm"]) for j in JOINT_NAMES] for row in rows])
    assert np.max(np.abs(reported - torque)) > 0.01  # the load register is not the torque
    tr = read_run_csv(ax / "landing.csv", "ax18a")
    np.testing.assert_array_equal(tr.tau, reported)
    r = _rlg("compare", str(pid), str(ax), "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["slope12", "ax18a"]
    assert c["signals"]["roll"]["rms_diff"] > 0.0  # the two models land differently
    # a CSV from before the servo models (no reported effort, no duty) reads its torque
    old = tmp_path / "old"
    old.mkdir()
    keep = [k for k in rows[0] if not k.endswith(("_reported_effort_nm", "_duty"))]
    with (old / "landing.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, keep, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    np.testing.assert_array_equal(read_run_csv(old / "landing.csv", "old").tau, torque)


def test_label_per_input_and_the_counts(runs, tmp_path):
    (d8, _), (d12, _) = runs[8.0], runs[12.0]
    r = _rlg("compare", str(d8), str(d12), "--json", "--label", "servo A", "--label", "servo B")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)
    assert c["labels"] == ["servo A", "servo B"]
    assert c["verdicts"][0].startswith(("servo B reacts slower than servo A",
                                        "servo A reacts slower than servo B"))
    r = _rlg("compare", str(d8), str(d12), "--json", "--labels", "8 deg,12 deg")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["labels"] == ["8 deg", "12 deg"]
    for cmd, extra, counts in (
            (("plot", str(d8), str(d12), "--out", str(tmp_path / "f")), ("--label", "one"),
             "--label given 1 label for 2 inputs"),
            (("compare", str(d8), str(d12)), ("--labels", "a,b,c"),
             "--labels has 3 labels for 2 inputs"),
            (("compare", str(d8), str(d12)), ("--label", "a", "--labels", "a,b"),
             "--label and --labels both given")):
        r = _rlg(*cmd, *extra)
        assert r.returncode == 2 and r.stdout == ""
        assert r.stderr.count("\n") == 1 and counts in r.stderr, r.stderr
    assert not (tmp_path / "f").exists()


def test_an_input_of_no_kind_is_refused_in_one_line(runs, tmp_path):
    good = str(runs[8.0][0])
    empty = tmp_path / "empty"
    empty.mkdir()
    a_file = tmp_path / "notes.txt"
    a_file.write_text("not a landing\n")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "landing.csv").write_text("t_s,roll_rad\n0.001,0.0\n")
    cases = ((empty, "no metadata.yaml, landing.csv or bag/"), (a_file, "a file"),
             (tmp_path / "missing", "does not exist"),
             (broken, "not a landing CSV of `rlg sim --out`"))
    for path, why in cases:
        for cmd in (("plot", str(path), good, "--out", str(tmp_path / "f")),
                    ("compare", good, str(path))):
            r = _rlg(*cmd)
            assert r.returncode == 2, (cmd, r.stdout, r.stderr)
            assert r.stderr.count("\n") == 1 and str(path) in r.stderr, r.stderr
            assert why in r.stderr, r.stderr
            if path != broken:
                assert "expected a bag directory" in r.stderr and "landing.csv" in r.stderr
    assert not (tmp_path / "f").exists()  # refused before anything was drawn


def _bag(path: Path) -> Path:
    """A directory classify takes for a bag (its files are not read here)."""
    path.mkdir(parents=True)
    (path / "metadata.yaml").write_text("")
    return path


def test_default_labels_name_the_run_not_its_bag(tmp_path):
    runs_a, runs_b = _bag(tmp_path / "runs" / "A" / "bag"), _bag(tmp_path / "runs" / "B" / "bag")
    plain = _bag(tmp_path / "bags" / "test-07")
    for paths, want in (
            ((runs_a, runs_b), ["A", "B"]),
            ((runs_a.parent, runs_b.parent), ["A", "B"]),  # the run directories themselves
            ((runs_a, plain), ["A", "test-07"]),
            ((runs_a, runs_a.parent), ["A", "A (2)"])):  # one run, given two ways
        assert default_labels([classify(p) for p in paths]) == want
    x, y = _bag(tmp_path / "x" / "A" / "bag"), _bag(tmp_path / "y" / "A" / "bag")
    assert default_labels([classify(x), classify(y), classify(runs_b)]) == ["x/A", "y/A", "B"]
    assert [classify(p).kind for p in (runs_a, runs_a.parent)] == ["bag", "launch_run"]
    assert classify(runs_a.parent).source == runs_a
    with pytest.raises(InputError, match="2 labels for 3 inputs"):
        given_labels(None, "a,b", 3)
    assert given_labels(["a"], None, 1) == ["a"] and given_labels(None, None, 2) is None
