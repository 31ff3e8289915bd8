"""Every setting a node reads from the parameter file and the headless loop also uses, the
headless loop reads from the same file (issue 29, item 2): the touchdown detector's
baseline and joints, the level law's reach margin, the IMU filter's accelerometer trust.

Each case edits one key in a copy of the prototype file and checks (1) that the node would
start with that value (its section as the node validates it, rlg_nodes.ros.node_params), (2)
that `rlg sim`'s inputs carry the same value, and (3) that `rlg sim`'s landing changes with
it: a key the loop silently ignored would pass (1) and fail (2) and (3).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rlg_nodes import cli
from rlg_nodes.ros.node_params import load_model_params, section_values
from rlg_nodes.simulated_gear.imu import imu_options_from_config
from rlg_sim.loop.stepper import LandingStepper
from rlg_sim.params.config import default_config_path
from rlg_sim.params.config_edit import set_values

#: (node section, key, changed value, where rlg sim's inputs hold it, --true-roll or not)
CASES = [
    ("touchdown_detector", "baseline_tau_s", 0.003,
     lambda f: load_model_params(f).touchdown.baseline_tau_s, True),
    ("touchdown_detector", "watch_knees", False,
     lambda f: load_model_params(f).touchdown.watch_knees, True),
    ("level_controller", "reach_margin_m", 0.035,
     lambda f: load_model_params(f).level.reach_margin_m, True),
    ("imu_node", "filter_trust_full_below", 0.0,
     lambda f: imu_options_from_config(f)["trust_full_below"], False),
    ("imu_node", "filter_trust_none_above", 0.15,
     lambda f: imu_options_from_config(f)["trust_none_above"], False),
]


def _landing(capsys: pytest.CaptureFixture, config: Path, true_roll: bool) -> dict:
    args = ["sim", "--config", str(config), "--json", "--duration", "2.5"]
    assert cli.main(args + (["--true-roll"] if true_roll else [])) == 0
    summary = json.loads(capsys.readouterr().out)
    summary.pop("wall_s")
    return summary


@pytest.mark.parametrize("section,key,value,loop_value,true_roll", CASES,
                         ids=[f"{c[0]}.{c[1]}" for c in CASES])
def test_rlg_sim_reads_the_nodes_key(tmp_path, capsys, section, key, value, loop_value,
                                     true_roll):
    base = default_config_path()
    edited = tmp_path / "edited.yaml"
    edited.write_text(set_values(base.read_text(), section, {key: value}))
    before = section_values(base, section)[key]
    assert before != value
    assert section_values(edited, section)[key] == value  # what the node starts with
    assert loop_value(base) == before
    assert loop_value(edited) == value  # what rlg sim runs with
    if key == "watch_knees":
        # On the default landing the hips trip at the same sample as the knees, so the
        # summary cannot tell; the loop's detector watches what the file says instead.
        assert LandingStepper(load_model_params(edited)).detector.joints == [0]
        assert LandingStepper(load_model_params(base)).detector.joints == [0, 1]
    else:
        assert _landing(capsys, edited, true_roll) != _landing(capsys, base, true_roll)
