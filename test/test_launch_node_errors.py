"""`rlg launch sim` whose nodes stop before the landing says why each one stopped, in the
node's own first error line, and exits non-zero without a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from rlg_nodes.ros.node_processes import exit_report, first_error_line

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent


def test_the_first_error_line_of_a_node_log():
    log = ("[INFO] [1.0] [x]: starting\n[FATAL] [1.1] [x]: cannot start: a\n"
           "[ERROR] [1.2] [x]: later\n")
    assert first_error_line(log) == "[FATAL] [1.1] [x]: cannot start: a"
    crash = ("[INFO] [1.0] [x]: ready\nTraceback (most recent call last):\n  File ...\n"
             "OSError: boom\n")
    assert first_error_line(crash) == "OSError: boom"
    assert first_error_line("") == "(no output)"


def test_exit_report_reads_each_nodes_log(tmp_path):
    (tmp_path / "a.log").write_text("[FATAL] [1.1] [a]: cannot start: why\n")
    assert exit_report({"a": 2, "b": 1}, tmp_path) == [
        "a exited with 2: [FATAL] [1.1] [a]: cannot start: why",
        "b exited with 1: (no output)"]


def test_a_launch_whose_nodes_refuse_their_parameters_shows_why(ros_env, tmp_path):
    """The model's sections load (so rlg launch starts the nodes), but the detector and the
    controller refuse their own sections: both lines are shown."""
    config = yaml.safe_load((REPO / "config" / "prototype.yaml").read_text())
    config["level_controller"]["ros__parameters"]["rate_hz"] = 0.0
    config["touchdown_detector"]["ros__parameters"]["max_sample_gap_z"] = 0.1
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(config))
    proc = subprocess.run(
        [str(BIN / "rlg"), "launch", "sim", "--config", str(bad), "--log-dir",
         str(tmp_path / "logs"), "--duration", "0.5"],
        env=ros_env, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    err = proc.stderr
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert "rlg launch: nodes exited before the landing started:" in err
    lines = {line.split(" exited with ")[0].strip(): line for line in err.splitlines()
             if " exited with " in line}
    assert set(lines) == {"level_controller", "touchdown_detector"}, err
    assert "exited with 2: [FATAL]" in lines["level_controller"]
    assert "[level_controller]: cannot start: " in lines["level_controller"]
    assert "rate_hz" in lines["level_controller"]
    assert "'max_sample_gap_z'" in lines["touchdown_detector"]
    assert "did you mean 'max_sample_gap_s'" in lines["touchdown_detector"]
