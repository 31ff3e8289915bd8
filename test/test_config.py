"""The parameter file: the prototype's values load, bad values stop start-up by name."""

import math
import re
from pathlib import Path

import pytest
import yaml

from rlg_sim import ConfigError, load_params
from rlg_sim.params.config import default_config_path

DEFAULT = default_config_path()


def _write(tmp_path: Path, edit) -> Path:
    doc = yaml.safe_load(DEFAULT.read_text())
    edit(doc)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _shared(doc):
    return doc["/**"]["ros__parameters"]


def _plant(doc):
    return doc["sim_plant"]["ros__parameters"]


def test_prototype_values_from_tables_1_and_2():
    p = load_params()
    assert (p.leg.m1, p.leg.m2, p.leg.L1, p.leg.L2) == (0.1, 0.15, 0.0935, 0.1045)
    assert (p.base.mass, p.base.inertia, p.base.length) == (3.0, 0.08, 0.1)
    assert (p.joint_pid.kp, p.joint_pid.ki, p.joint_pid.kd) == (75.0, 40.0, 4.5)
    assert p.joint_pid.max_torque == 1.76
    assert p.level.kp == pytest.approx(0.0025 * 180 / math.pi, rel=1e-6)
    assert p.level.ki == pytest.approx(0.025 * 180 / math.pi, rel=1e-6)
    assert (p.ground.k, p.ground.b) == (1500.0, 30.0)
    assert p.terrain.slope == pytest.approx(math.radians(12.0), rel=1e-6)
    assert p.scenario.descent_rate == 0.5
    assert p.control_dt == pytest.approx(1e-3)


@pytest.mark.parametrize(
    ("edit", "key", "expect"),
    [
        (lambda d: _shared(d)["leg"].update(m1_kg=-0.1), "leg.m1_kg", r"\(0, 100\]"),
        (lambda d: _shared(d)["leg"].update(l2_m=0.0), "leg.l2_m", r"\(0, 10\]"),
        (lambda d: _shared(d)["base"].update(inertia_kg_m2=float("nan")), "base.inertia_kg_m2",
         "finite"),
        (lambda d: _plant(d)["terrain"].update(slope_rad=math.pi / 2), "terrain.slope_rad",
         r"\(-1.0472, 1.0472\)"),
        (lambda d: _plant(d)["ground"].update(mu_static="high"), "ground.mu_static", "finite"),
        (lambda d: _plant(d).update(physics_substeps=1.5), "physics_substeps", "int"),
        (lambda d: _plant(d)["terrain"].update(kind="cliff"), "terrain.kind", "slope"),
        (lambda d: _shared(d)["leg"].update(m3_kg=0.1), "leg.m3_kg", "unknown key"),
        (lambda d: _plant(d)["ground"].update(mu_dynamic=0.9), "ground.mu_dynamic",
         "at most ground.mu_static"),
        (lambda d: _shared(d)["posture"].update(foot_y_m=-0.25), "posture", "reach"),
        (lambda d: _shared(d)["joint_pid"].pop("kp_nm_per_rad"), "joint_pid.kp_nm_per_rad",
         "missing"),
    ],
)
def test_bad_value_is_rejected_naming_key_and_range(tmp_path, edit, key, expect):
    path = _write(tmp_path, edit)
    with pytest.raises(ConfigError) as err:
        load_params(path)
    msg = str(err.value)
    assert key in msg and re.search(expect, msg), msg


def test_unknown_section_is_rejected(tmp_path):
    path = _write(tmp_path, lambda d: d.update({"sim_plnat": {"ros__parameters": {}}}))
    with pytest.raises(ConfigError, match="unknown section 'sim_plnat'"):
        load_params(path)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_params(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_params(bad)


def test_overrides_are_validated_like_the_file():
    p = load_params()
    assert p.with_overrides({"terrain.slope_rad": 0.1}).terrain.slope == 0.1
    with pytest.raises(ConfigError, match="scenario.descent_rate_m_s"):
        p.with_overrides({"scenario.descent_rate_m_s": -1.0})
    with pytest.raises(ConfigError, match="unknown parameter"):
        p.with_overrides({"scenario.speed": 1.0})


def test_other_nodes_sections_are_accepted(tmp_path):
    path = _write(tmp_path, lambda d: d.update({"imu_node": {"ros__parameters": {"x": 1}}}))
    assert load_params(path).leg.m1 == 0.1


def test_keys_every_node_takes_may_go_in_the_shared_section(tmp_path):
    path = _write(tmp_path, lambda d: d["/**"]["ros__parameters"].update(
        executor="single", use_sim_time=False))
    assert load_params(path) == load_params()
    path = _write(tmp_path, lambda d: d["/**"]["ros__parameters"].update(executor="multi"))
    with pytest.raises(ConfigError, match=r"executor = 'multi': expected one of events, single"):
        load_params(path)


def test_the_models_servo_grid_is_the_files_servo_calibration(tmp_path):
    """load_model_params: the servo_bridge section's zero offsets and directions become the
    AX-18A model's position grid (the plant's, kept through overrides); a file that sets
    none leaves the model's own (centred on the descent posture); a bad one is refused
    naming the key."""
    from rlg_nodes.ros.node_params import load_model_params
    from rlg_sim.model.plant import Plant

    params = load_model_params(None)
    assert params.servo_calibration == ((-2.58, 1.29, 2.58, -1.29), (1.0, 1.0, -1.0, -1.0))
    moved = params.with_overrides({"ground.stiffness_n_m": 2000.0})
    assert moved.servo_calibration == params.servo_calibration
    assert Plant(moved).servos.settings.offset.tolist() == [-2.58, 1.29, 2.58, -1.29]
    doc = yaml.safe_load(default_config_path().read_text())
    del doc["servo_bridge"]["ros__parameters"]["zero_offsets_rad"]
    path = tmp_path / "no_offsets.yaml"
    path.write_text(yaml.safe_dump(doc))
    own = load_model_params(path)
    assert own.servo_calibration is None
    centred = Plant(own).servos.settings.offset
    assert centred[0] == pytest.approx(-Plant(own).posture_angles()[0]) and centred[0] != -2.58
    doc["servo_bridge"]["ros__parameters"]["zero_offsets_rad"] = [0.0, 0.0, 9.0, 0.0]
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="zero_offsets_rad"):
        load_model_params(path)
