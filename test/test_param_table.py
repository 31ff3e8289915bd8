"""The parameter table: one definition per key, the file holds them all, nodes derive theirs."""

from __future__ import annotations

import math

import pytest

from rlg_nodes.ros.node_params import NODE_NAMES, all_params, node_params, section_values
from rlg_sim.params.config import KNOWN_SECTIONS, ConfigError, default_config_path, read_sections
from rlg_sim.params.param_table import MODEL, ParamDef


def test_every_key_in_the_file_is_in_the_table_and_the_reverse():
    sections = read_sections(default_config_path())
    in_file = {(sec, key) for sec, keys in sections.items() for key in keys}
    table = set(all_params())
    assert in_file - table == set(), "keys in config/prototype.yaml the table does not define"
    assert table - in_file == set(), "table keys config/prototype.yaml leaves out"
    assert set(sections) == set(KNOWN_SECTIONS)


def test_the_files_values_are_valid_and_model_defaults_are_the_prototypes():
    sections = read_sections(default_config_path())
    for (sec, key), d in all_params().items():
        assert d.error(sections[sec][key]) is None, (sec, key)
    for (sec, key), d in MODEL.items():  # the model's defaults are the prototype's values
        assert sections[sec][key] == pytest.approx(d.default) if d.kind == "float" \
            else sections[sec][key] == d.default, (sec, key)


def test_each_node_declares_its_section_and_the_shared_keys_it_reads():
    for node in NODE_NAMES:
        names = [d.name for d in node_params(node)]
        assert len(names) == len(set(names)), node  # one declaration per name
        own = {k for (s, k) in all_params() if s == node}
        assert own <= set(names), node
    lc = {d.name for d in node_params("level_controller")}
    assert {"level_controller.kp_m_per_rad", "level_controller.law", "posture.foot_y_m",
            "leg.l1_m", "rate_hz", "trigger"} <= lc
    # the detector's thresholds: the controller's fallback detector reads them too
    assert "touchdown.debounce_s" in lc and "ground.mu_static" not in lc
    td = {d.name for d in node_params("touchdown_detector")}
    assert {"touchdown.effort_threshold_nm", "watch_knees"} <= td
    # sim_plant runs the whole model, so it declares every model key
    assert {k for (_, k) in MODEL} <= {d.name for d in node_params("sim_plant")}


def test_a_shared_key_has_one_range_wherever_it_is_declared():
    """The detector's threshold refuses what rlg sim's file loader refuses (one definition)."""
    td = {d.name: d for d in node_params("touchdown_detector")}
    d = td["touchdown.effort_threshold_nm"]
    assert d is MODEL[("/**", "touchdown.effort_threshold_nm")]
    assert "out of range" in d.error(0.0) and d.error(0.25) is None


@pytest.mark.parametrize("definition,good,bad,words", [
    (ParamDef("t", "ids", [1, 2, 3, 4], "ids", 0, 252, length=4, unique=True),
     [4, 3, 2, 1], [1, 1, 2, 3], "no repeated values"),
    (ParamDef("t", "ids", [1, 2, 3, 4], "ids", 0, 252, length=4), [1, 2, 3, 4], [1, 2, 3],
     "expected 4 values, got 3"),
    (ParamDef("t", "dirs", [1, -1], "directions", choices=(1, -1), length=2), [-1, -1],
     [1, 0], "one of 1, -1"),
    (ParamDef("t", "gain", 1.0, "gain", 0.0, 10.0, lo_open=True), 10, 0.0, "(0, 10]"),
    (ParamDef("t", "gain", 1.0, "gain", 0.0, 10.0), 2.5, math.nan, "finite float"),
    (ParamDef("t", "n", 3, "count", 0, 10), 10, 2.5, "finite int in [0, 10]"),
    (ParamDef("t", "on", True, "switch"), False, 1, "true or false"),
    (ParamDef("t", "frame", "imu_link", "frame", nonempty=True), "base", "", "non-empty"),
])
def test_a_definition_refuses_what_it_does_not_allow_and_says_what_it_expected(
        definition, good, bad, words):
    assert definition.error(good) is None
    why = definition.error(bad)
    assert why is not None and words in why and definition.key in why
    with pytest.raises(ConfigError, match=f"t: {definition.key}"):
        definition.check(bad)


def test_section_values_fill_defaults_and_refuse_a_bad_value(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("servo_bridge:\n  ros__parameters:\n    directions: [1, 1, -1, -1]\n")
    values = section_values(path, "servo_bridge")
    assert values["directions"] == [1, 1, -1, -1]
    assert values["servo_ids"] == [1, 2, 3, 4]  # the table's default
    path.write_text("servo_bridge:\n  ros__parameters:\n    directions: [1, 0, -1, -1]\n")
    with pytest.raises(ConfigError, match=r"servo_bridge: directions = \[1, 0, -1, -1\]"):
        section_values(path, "servo_bridge")
    path.write_text("servo_bridge:\n  ros__parameters:\n    prot: /dev/ttyACM0\n")
    with pytest.raises(ConfigError, match="unknown key 'prot'"):
        section_values(path, "servo_bridge")
