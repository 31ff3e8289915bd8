"""Loading and validating the parameter file (ROS 2 parameter YAML) without ROS.

The file has one section per node, `<node>: ros__parameters: {...}`, with values shared by all
nodes under `/**`. The model reads `/**` and `sim_plant`; sections of the other nodes are
checked only for their names here (the nodes validate their own parameters with descriptors).
Every key the model reads has a spec below: its type, allowed range and unit. Unknown keys,
wrong types, NaN and out-of-range values raise :class:`ConfigError` naming the key and the
allowed range, so a bad file stops start-up instead of running a wrong model.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

#: Top-level sections a parameter file may hold: the shared one and one per node.
KNOWN_SECTIONS = (
    "/**",
    "sim_plant",
    "imu_node",
    "servo_bridge",
    "touchdown_detector",
    "level_controller",
    "bag_recorder",
)

#: Sections the model itself reads.
MODEL_SECTIONS = ("/**", "sim_plant")

INF = math.inf

#: Ground under the gear (sim_plant terrain.kind), see rlg_sim.terrain.
TERRAIN_KINDS = ("slope", "step", "per_foot", "rough", "deck")
#: Level-controller laws (level_controller.law), see rlg_sim.controllers.LevelController.
LEVEL_LAWS = ("pi", "pi_rate_load")
#: Executors a node can spin on (its `executor` parameter, rlg_nodes.ros_util.run_node).
EXECUTORS = ("events", "single")
#: Keys every node takes, not model parameters: allowed in the model's sections too, so that
#: "/**" can set them for the whole gear. {key: allowed values}.
NODE_KEYS: dict[str, tuple[Any, ...]] = {"executor": EXECUTORS, "use_sim_time": (True, False)}


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message names the key."""


@dataclass(frozen=True)
class Spec:
    """What one parameter may hold.

    kind is "float", "int", "str" or "bool"; lo/hi bound numbers (open or closed ends),
    choices bounds strings.
    """

    section: str
    key: str
    kind: str
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()

    def describe(self) -> str:
        if self.kind == "str":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "bool":
            return "true or false"
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        return f"a finite {self.kind} in {left}{self.lo:g}, {self.hi:g}{right}"

    def check(self, value: Any) -> Any:
        """Return the value converted to its kind, or raise ConfigError."""
        where = f"{self.section}: {self.key}"
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where} = {value!r}: expected {self.describe()}")
            return value
        if self.kind == "str":
            if not isinstance(value, str) or value not in self.choices:
                raise ConfigError(f"{where} = {value!r}: expected {self.describe()}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} = {value!r}: expected {self.describe()}")
        if self.kind == "int" and not float(value).is_integer():
            raise ConfigError(f"{where} = {value!r}: expected {self.describe()}")
        x = float(value)
        if not math.isfinite(x):
            raise ConfigError(f"{where} = {value!r}: expected {self.describe()}")
        too_low = x <= self.lo if self.lo_open else x < self.lo
        too_high = x >= self.hi if self.hi_open else x > self.hi
        if too_low or too_high:
            raise ConfigError(f"{where} = {value!r}: out of range, expected {self.describe()}")
        return int(x) if self.kind == "int" else x


def _pos(section: str, key: str, hi: float = INF) -> Spec:
    """A strictly positive float."""
    return Spec(section, key, "float", 0.0, hi, lo_open=True)


def _nonneg(section: str, key: str, hi: float = INF) -> Spec:
    return Spec(section, key, "float", 0.0, hi)


def _span(section: str, key: str, lo: float, hi: float, open_: bool = False) -> Spec:
    return Spec(section, key, "float", lo, hi, lo_open=open_, hi_open=open_)


_S, _P = "/**", "sim_plant"
_HALF_PI = math.pi / 2

#: Every parameter the model reads, by (section, dotted key).
SPECS: dict[tuple[str, str], Spec] = {
    (s.section, s.key): s
    for s in [
        _pos(_S, "gravity_m_s2", 100.0),
        _pos(_S, "leg.m1_kg", 100.0),
        _pos(_S, "leg.m2_kg", 100.0),
        _pos(_S, "leg.l1_m", 10.0),
        _pos(_S, "leg.l2_m", 10.0),
        _pos(_S, "base.length_m", 10.0),
        _pos(_S, "base.mass_kg", 1e4),
        _pos(_S, "base.inertia_kg_m2", 1e4),
        _pos(_S, "motor.max_torque_nm", 1e4),
        _nonneg(_S, "motor.armature_kg_m2", 10.0),
        _nonneg(_S, "joint_pid.kp_nm_per_rad", 1e5),
        _nonneg(_S, "joint_pid.ki_nm_per_rad_s", 1e5),
        _nonneg(_S, "joint_pid.kd_nm_s_per_rad", 1e4),
        Spec(_S, "joint_pid.derivative_on", "str", choices=("error", "measurement")),
        _nonneg(_S, "joint_pid.reference_rate_filter_s", 1.0),
        _nonneg(_S, "level_controller.kp_m_per_rad", 100.0),
        _nonneg(_S, "level_controller.ki_m_per_rad_s", 1000.0),
        _pos(_S, "level_controller.max_height_change_m", 1.0),
        Spec(_S, "level_controller.law", "str", choices=LEVEL_LAWS),
        _nonneg(_S, "level_controller.rate_gain_m_per_rad_s", 10.0),
        _nonneg(_S, "level_controller.load_gain_m_per_nm", 10.0),
        _nonneg(_S, "level_controller.load_filter_s", 1.0),
        _span(_S, "posture.foot_x_m", -10.0, 10.0),
        Spec(_S, "posture.foot_y_m", "float", -10.0, 0.0, hi_open=True),
        Spec(_S, "control_rate_hz", "float", 1.0, 20000.0),
        _pos(_S, "touchdown.effort_threshold_nm", 100.0),
        _nonneg(_S, "touchdown.effort_release_nm", 100.0),
        _nonneg(_S, "touchdown.debounce_s", 1.0),
        _pos(_P, "ground.stiffness_n_m", 1e7),
        _nonneg(_P, "ground.damping_n_s_m", 1e5),
        _nonneg(_P, "ground.mu_static", 10.0),
        _nonneg(_P, "ground.mu_dynamic", 10.0),
        _pos(_P, "ground.tangential_stiffness_n_m", 1e7),
        _nonneg(_P, "ground.tangential_damping_n_s_m", 1e5),
        Spec(_P, "terrain.kind", "str", choices=TERRAIN_KINDS),
        # 90 degrees is a wall, not ground: slopes stay strictly inside +-60 degrees.
        _span(_P, "terrain.slope_rad", -math.pi / 3, math.pi / 3, open_=True),
        _span(_P, "terrain.step_x_m", -10.0, 10.0),
        _span(_P, "terrain.step_height_m", -1.0, 1.0),
        _span(_P, "terrain.left_height_m", -1.0, 1.0),
        _span(_P, "terrain.right_height_m", -1.0, 1.0),
        _span(_P, "terrain.left_slope_rad", -math.pi / 3, math.pi / 3, open_=True),
        _span(_P, "terrain.right_slope_rad", -math.pi / 3, math.pi / 3, open_=True),
        _nonneg(_P, "terrain.rough_amplitude_m", 0.1),
        Spec(_P, "terrain.rough_wavelength_m", "float", 0.005, 100.0),
        Spec(_P, "terrain.rough_seed", "int", 0, 2**31 - 1),
        _nonneg(_P, "terrain.deck_roll_amplitude_rad", math.pi / 6),
        _pos(_P, "terrain.deck_roll_period_s", 1000.0),
        _nonneg(_P, "terrain.deck_heave_amplitude_m", 1.0),
        _pos(_P, "terrain.deck_heave_period_s", 1000.0),
        _span(_P, "terrain.deck_roll_axis_depth_m", -100.0, 100.0),
        _span(_P, "wind.force_n", -1e3, 1e3),
        _span(_P, "wind.moment_nm", -1e3, 1e3),
        _span(_P, "wind.gust_force_n", -1e3, 1e3),
        _span(_P, "wind.gust_moment_nm", -1e3, 1e3),
        _nonneg(_P, "wind.gust_start_s", 3600.0),
        _pos(_P, "wind.gust_duration_s", 3600.0),
        _pos(_P, "envelope.slide_limit_m", 10.0),
        _pos(_P, "envelope.torque_saturation_limit_s", 3600.0),
        _pos(_P, "envelope.reach_saturation_limit_s", 3600.0),
        _nonneg(_P, "scenario.descent_rate_m_s", 20.0),
        _pos(_P, "scenario.start_height_m", 1000.0),
        _pos(_P, "scenario.duration_s", 3600.0),
        _nonneg(_P, "scenario.thrust_gain_n_s_m", 1e5),
        _nonneg(_P, "scenario.thrust_release_s", 60.0),
        Spec(_P, "scenario.tip_over_roll_rad", "float", 0.0, _HALF_PI, lo_open=True),
        Spec(_P, "physics_substeps", "int", 1, 1000),
    ]
}


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tree.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def read_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into {section: {dotted.key: value}} (no validation of values)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read parameter file {path}: {exc.strerror}") from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path}: expected a mapping of node names to ros__parameters")
    sections: dict[str, dict[str, Any]] = {}
    for name, body in doc.items():
        if name not in KNOWN_SECTIONS:
            raise ConfigError(
                f"{path}: unknown section {name!r}: expected one of {', '.join(KNOWN_SECTIONS)}"
            )
        if not isinstance(body, Mapping) or set(body) != {"ros__parameters"}:
            raise ConfigError(f"{path}: section {name!r} must hold exactly 'ros__parameters'")
        params = body["ros__parameters"] or {}
        if not isinstance(params, Mapping):
            raise ConfigError(f"{path}: {name}: ros__parameters must be a mapping")
        sections[name] = _flatten(params)
    return sections


def validate_model_values(flat: Mapping[tuple[str, str], Any]) -> dict[tuple[str, str], Any]:
    """Check every model parameter; return them converted. Raises ConfigError."""
    unknown = sorted(set(flat) - set(SPECS))
    if unknown:
        sec, key = unknown[0]
        raise ConfigError(f"{sec}: unknown key {key!r} (the model reads: "
                          + ", ".join(k for s, k in SPECS if s == sec) + ")")
    missing = sorted(set(SPECS) - set(flat))
    if missing:
        sec, key = missing[0]
        raise ConfigError(f"{sec}: missing key {key!r}: expected {SPECS[(sec, key)].describe()}")
    out = {name: SPECS[name].check(value) for name, value in flat.items()}
    # Cross-checks that no single range can express.
    if out[(_P, "ground.mu_dynamic")] > out[(_P, "ground.mu_static")]:
        raise ConfigError(
            f"{_P}: ground.mu_dynamic = {out[(_P, 'ground.mu_dynamic')]:g}: expected at most "
            f"ground.mu_static = {out[(_P, 'ground.mu_static')]:g}"
        )
    if out[(_S, "touchdown.effort_release_nm")] >= out[(_S, "touchdown.effort_threshold_nm")]:
        raise ConfigError(
            f"{_S}: touchdown.effort_release_nm must be below touchdown.effort_threshold_nm "
            "(hysteresis)"
        )
    return out


def load_flat(path: str | Path) -> dict[tuple[str, str], Any]:
    """Read and validate the model's parameters from a file: {(section, key): value}."""
    sections = read_sections(path)
    flat = {
        (sec, key): value
        for sec in MODEL_SECTIONS
        for key, value in sections.get(sec, {}).items()
    }
    for sec, key in [k for k in flat if k[1] in NODE_KEYS]:
        value, allowed = flat.pop((sec, key)), NODE_KEYS[key]
        if not any(value is a or (isinstance(a, str) and value == a) for a in allowed):
            raise ConfigError(f"{path}: {sec}: {key} = {value!r}: expected one of "
                              + ", ".join(str(a).lower() if isinstance(a, bool) else a
                                          for a in allowed))
    try:
        return validate_model_values(flat)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def default_config_path() -> Path:
    """The prototype's parameter file: in the source tree, or installed under share/rlg."""
    here = Path(__file__).resolve().parent.parent / "config" / "prototype.yaml"
    if here.is_file():
        return here
    import sys

    installed = Path(sys.prefix) / "share" / "rlg" / "config" / "prototype.yaml"
    if installed.is_file():
        return installed
    try:  # colcon install on a ROS 2 machine
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("rlg")) / "config" / "prototype.yaml"
    except Exception as exc:  # noqa: BLE001 - any failure means "not installed that way"
        raise ConfigError("cannot find config/prototype.yaml; pass --config PATH") from exc
