"""Loading and validating the parameter file (ROS 2 parameter YAML) without ROS.

The file has one section per node, `<node>: ros__parameters: {...}`, with values shared by all
nodes under `/**`. The model reads `/**` and `sim_plant`'s model keys; the other keys are the
nodes' own (rlg_nodes.ros.node_params validates them with the same definitions). Every key the
model reads is defined in rlg_sim.params.param_table (type, range, unit, default). Unknown keys,
wrong types, NaN and out-of-range values raise :class:`ConfigError` naming the key and the
allowed range, so a bad file stops start-up instead of running a wrong model.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from rlg_sim.params.param_table import (
    EXECUTORS,
    LEVEL_LAWS,
    MODEL,
    NODE_MODEL,
    SIM_PLANT_NODE,
    TERRAIN_KINDS,
    ConfigError,
    ParamDef,
)

__all__ = ["EXECUTORS", "LEVEL_LAWS", "TERRAIN_KINDS", "ConfigError", "KNOWN_SECTIONS",
           "MODEL_SECTIONS", "NODE_KEYS", "SPECS", "default_config_path", "load_flat",
           "read_sections", "validate_model_values"]

#: Top-level sections a parameter file may hold: the shared one and one per node.
KNOWN_SECTIONS = (
    "/**",
    "sim_plant",
    "imu_node",
    "servo_bridge",
    "touchdown_detector",
    "level_controller",
    "bag_recorder",
    "gear_visualizer",
)

#: Sections the model itself reads (sim_plant's own node keys, such as its rates, aside).
MODEL_SECTIONS = ("/**", "sim_plant")

#: Keys every node takes, not model parameters: allowed in the model's sections too, so that
#: "/**" can set them for the whole gear. {key: allowed values}.
NODE_KEYS: dict[str, tuple[Any, ...]] = {"executor": EXECUTORS, "use_sim_time": (True, False)}


_S, _P = "/**", "sim_plant"

#: Every parameter the model reads, by (section, dotted key) (rlg_sim.params.param_table.MODEL).
SPECS: dict[tuple[str, str], ParamDef] = {**MODEL, **NODE_MODEL}


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tree.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def read_yaml(path: str | Path, what: str = "parameter file") -> Any:
    """The YAML document in `path`; ConfigError naming the file (the `what`) and the problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} {path}: {exc.strerror}") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from exc


def read_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into {section: {dotted.key: value}} (no validation of values)."""
    path = Path(path)
    doc = read_yaml(path)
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
        raise ConfigError(f"{sec}: missing key {key!r}: expected {SPECS[(sec, key)].allowed()}")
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


def model_keys_of_nodes(sections: Mapping[str, Mapping[str, Any]]
                        ) -> dict[tuple[str, str], Any]:
    """The model's keys that live in a node's own section (touchdown_detector.baseline_tau_s,
    level_controller.reach_margin_m ...), as read_sections gives the file: the file's value
    or the table's default, {(section, key): value} (checked by validate_model_values). The
    section's other keys are the node's own, checked where the node's are."""
    return {(sec, key): sections.get(sec, {}).get(key, d.default)
            for (sec, key), d in SPECS.items() if sec not in MODEL_SECTIONS}


def load_flat(path: str | Path) -> dict[tuple[str, str], Any]:
    """Read and validate the model's parameters from a file: {(section, key): value}."""
    sections = read_sections(path)
    flat = {
        (sec, key): value
        for sec in MODEL_SECTIONS
        for key, value in sections.get(sec, {}).items()
    }
    flat.update(model_keys_of_nodes(sections))
    for name in [k for k in flat if k in SIM_PLANT_NODE]:  # the node's, not the model's
        try:
            SIM_PLANT_NODE[name].check(flat.pop(name))
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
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
    here = Path(__file__).resolve().parents[2] / "config" / "prototype.yaml"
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
