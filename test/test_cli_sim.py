"""`rlg sim` as a user runs it: a separate process, its JSON, its files, its errors."""

import csv
import json
import subprocess
import sys

import pytest

from rlg_nodes.cli import COMMAND_MODULES, build_parser
from rlg_sim import load_params

REQUIRED = {
    "touchdown_s", "first_contact", "level_settle_s", "final_roll_deg", "max_abs_roll_deg",
    "peak_joint_torque_nm", "leg_height_change_m", "slip_m", "sim_duration_s", "wall_s",
    "physics_steps",
}


def _rlg(*args, **kw):
    return subprocess.run([sys.executable, "-m", "rlg_nodes.cli", *args], capture_output=True,
                          text=True, timeout=300, **kw)


def test_json_is_exactly_one_object_with_the_summary_keys():
    res = _rlg("sim", "--json", "--duration", "2.5")
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)  # the whole stdout is one JSON document
    assert set(summary) >= REQUIRED
    substeps = load_params().physics_substeps
    assert summary["sim_duration_s"] == 2.5 and summary["physics_steps"] == 2500 * substeps
    assert summary["first_contact"] == "left"
    assert set(summary["leg_height_change_m"]) == {"left", "right"}


def test_out_writes_csv_and_the_three_figures(tmp_path):
    res = _rlg("sim", "--duration", "2.2", "--slope", "8", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    assert "touchdown" in res.stdout
    for name in ("fig5_inclination_legs.png", "fig6_joint_angles.png",
                 "fig7_joint_torques.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with (tmp_path / "landing.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2200
    assert float(rows[-1]["t_s"]) == pytest.approx(2.2)
    assert {"roll_rad", "left_hip_effort_nm", "right_leg_length_m"} <= set(rows[0])
    assert json.loads((tmp_path / "summary.json").read_text())["touchdown_s"] > 0


def test_ax18a_landing_csv_shows_the_joints_inside_the_compliance_band(tmp_path):
    """`rlg sim --servo-model ax18a --out DIR`: the paper's landing levels, and at rest the
    CSV's joint positions sit within margin + slope ticks of their references, off by more
    than the margin (the law holds the load with a position error), their duties below the
    limit."""
    import math

    res = _rlg("sim", "--servo-model", "ax18a", "--true-roll", "--duration", "6",
               "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "levelled"
    with (tmp_path / "landing.csv").open() as fh:
        rest = list(csv.DictReader(fh))[-300:]
    p = load_params().servo
    band = p.cw_compliance_margin + 32  # the factory slope 32 acts as 32 ticks
    tick = math.radians(300) / 1023
    for joint in ("left_hip", "left_knee", "right_hip", "right_knee"):
        errors = [abs(float(r[f"{joint}_position_rad"]) - float(r[f"{joint}_reference_rad"]))
                  / tick for r in rest]
        assert p.cw_compliance_margin < max(errors) < band, joint
        assert max(abs(float(r[f"{joint}_duty"])) for r in rest) < p.max_torque / 1023


def test_descent_rate_changes_touchdown_time():
    fast = json.loads(_rlg("sim", "--json", "--duration", "2.0", "--descent-rate", "0.8").stdout)
    assert fast["touchdown_s"] < 1.2  # 0.83 m to fall at 0.8 m/s


def test_bad_value_exits_2_naming_the_key():
    res = _rlg("sim", "--slope", "90")
    assert res.returncode == 2
    assert "terrain.slope_rad" in res.stderr and "expected" in res.stderr


def test_set_changes_any_model_key_and_refuses_an_unknown_one():
    base = json.loads(_rlg("sim", "--json", "--true-roll", "--duration", "2.0").stdout)
    heavy = _rlg("sim", "--json", "--true-roll", "--duration", "2.0",
                 "--set", "scenario.start_height_m=0.8")
    assert heavy.returncode == 0, heavy.stderr
    moved = json.loads(heavy.stdout)
    assert moved["touchdown_s"] < base["touchdown_s"] - 0.2  # 0.2 m less to fall at 0.5 m/s
    bad = _rlg("sim", "--set", "ground.mu_statik=0.4")
    assert bad.returncode == 2 and "ground.mu_statik" in bad.stderr
    worse = _rlg("sim", "--set", "ground.mu_static")
    assert worse.returncode == 2 and "KEY=VALUE" in worse.stderr


def test_every_subcommand_has_help(capsys):
    parser = build_parser()
    for name in COMMAND_MODULES:
        with pytest.raises(SystemExit) as done:
            parser.parse_args([name.replace("_", "-"), "--help"])
        assert done.value.code == 0
        assert "usage: rlg" in capsys.readouterr().out
