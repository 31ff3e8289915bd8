"""Start-up (issue 29): the commands a user waits on load neither numba, scipy nor filterpy.

Each command runs in its own process, as a user starts it; the process then prints which of
those packages it has loaded. `rlg --help` (not even numpy), `rlg doctor --help`, `rlg plot`
(its help and a real plot of a run directory) and `rlg urdf` need none of them. `rlg sim
--true-roll` needs numba but no filter: no filterpy, and of scipy only what numba itself
loads. The default `rlg sim`, with the simulated IMU and its Kalman filter, is the control
that shows the check can fail. Times are bench/bench_startup.py's, not asserted here.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rlg_sim.model import ax18a, ax18a_registers

HEAVY = ("numba", "scipy", "filterpy")
MARK = "LOADED "

_PROBE = """\
import json, sys
from rlg_nodes.cli import main
try:
    code = main({argv!r})
except SystemExit as exc:
    code = exc.code
print({mark!r} + json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in {heavy!r})))
sys.exit(code)
"""


def _loaded(*argv: str, heavy: tuple[str, ...] = HEAVY) -> list[str]:
    """The modules of `heavy`'s packages that `rlg ARGV` has loaded when it is done."""
    code = _PROBE.format(argv=list(argv), mark=MARK, heavy=heavy)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    last = res.stdout.rstrip("\n").rsplit("\n", 1)[-1]
    assert last.startswith(MARK), res.stdout
    return json.loads(last[len(MARK):])


def _packages(modules: list[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


@pytest.fixture(scope="module")
def numbas_own_scipy() -> set[str]:
    """The scipy modules numba loads by itself once it compiles or loads a kernel (its
    version check and its BLAS bindings): what a numba command cannot avoid."""
    code = ("import json, sys, numba\nnumba.njit(lambda x: x + 1)(1)\n"
            "print(json.dumps([m for m in sys.modules if m.split('.')[0] == 'scipy']))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    return set(json.loads(res.stdout))


@pytest.mark.parametrize("argv", [("--help",), ("doctor", "--help"), ("plot", "--help"),
                                  ("urdf", "--help")], ids=" ".join)
def test_help_loads_no_numba_scipy_or_filterpy(argv):
    assert _loaded(*argv) == []


def test_the_command_listing_loads_no_numpy():
    """`rlg --help` builds every command's parser; numpy alone would cost half of its 0.3 s."""
    assert _loaded("--help", heavy=("numpy",)) == []


def test_rlg_urdf_loads_no_numba_scipy_or_filterpy():
    assert _loaded("urdf") == []


def test_plot_of_a_run_directory_loads_no_numba_scipy_or_filterpy(tmp_path):
    run = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "sim", "--true-roll",
                          "--duration", "0.2", "--out", str(run)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert (run / "landing.csv").is_file()
    # a 0.2 s run has no touchdown to align at: its own clock
    assert _loaded("plot", str(run), "--no-align", "--out", str(tmp_path / "figs")) == []
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == [
        "fig5_inclination_legs.png", "fig6_joint_angles.png", "fig7_joint_torques.png"]


def test_sim_on_the_true_roll_loads_no_filter(numbas_own_scipy):
    loaded = _loaded("sim", "--true-roll", "--json", "--duration", "0.05")
    assert "numba" in _packages(loaded)
    assert "filterpy" not in _packages(loaded)
    assert {m for m in loaded if m.split(".")[0] == "scipy"} <= numbas_own_scipy


def test_control_sim_with_the_imu_loads_the_filter(numbas_own_scipy):
    """The check above can fail: the IMU's Kalman filter (filterpy) brings scipy.stats."""
    loaded = _loaded("sim", "--json", "--duration", "0.05")
    assert "filterpy" in _packages(loaded)
    assert not {m for m in loaded if m.split(".")[0] == "scipy"} <= numbas_own_scipy


def test_plain_register_encodings_are_the_compiled_ones():
    """ax18a_registers' plain Python (the driver's, without numba) and ax18a's compiled
    encodings (the physics step's) give the same value for every register and angle."""
    p, c = ax18a_registers, ax18a
    for raw in range(2048):
        assert p.register_value(raw) == c.register_value(raw), raw
    halves = (np.arange(-5, 1030) + 0.5 - p.TICK_CENTRE) * p.RAD_PER_TICK  # ties round
    for rad in [*np.linspace(-3.0, 3.0, 6001), *halves]:
        assert p.position_ticks(float(rad)) == c.position_ticks(float(rad)), rad
    for units in [*np.linspace(-1100.0, 1100.0, 4401), *(np.arange(-1030, 1030) + 0.5), -0.4]:
        assert p.signed_register(float(units)) == c.signed_register(float(units)), units
    for load in range(0, 2048, 31):
        for speed in range(0, 2048, 29):
            assert (p.torque_from_registers(load, speed, 1.76, 0.17)
                    == c.torque_from_registers(load, speed, 1.76, 0.17)), (load, speed)
