"""The parameter table: every key the model reads, defined once (ROS-free).

A :class:`ParamDef` says everything about one key: where it lives in the parameter file
(section and dotted key), its default (whose type is the parameter's type), its unit (in the
key's name and the description), its allowed range or choices, and whether it may change
while a node runs (``dynamic``; read-only unless said otherwise). The file loader
(rlg_sim.params.config), the typed parameter objects (rlg_sim.params.params) and every node's
declared ROS parameters (rlg_nodes.ros.node_params, rlg_nodes.ros.ros_util) are derived from
these definitions: no range or default is written a second time.

This module holds the model's keys (sections ``/**`` and ``sim_plant``); the keys only a
node reads (ports, rates, timeouts) are defined in rlg_nodes.ros.node_params, with the same type.
``/**`` keys list the nodes besides sim_plant that declare them (``readers``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

INF = math.inf

#: Ground under the gear (sim_plant terrain.kind), see rlg_sim.model.terrain.
TERRAIN_KINDS = ("slope", "step", "per_foot", "rough", "deck")
#: Level-controller laws (level_controller.law), see rlg_sim.model.controllers.LevelController.
LEVEL_LAWS = ("pi", "pi_rate_load")
#: Servo models of the simulated joints (servo.model), see rlg_sim.model.ax18a.
SERVO_MODELS = ("pid", "ax18a")
#: Dynamics of the base and legs (base.dynamics), see rlg_sim.model.plant and
#: rlg_sim.model.multibody.
BASE_DYNAMICS = ("point_mass", "multibody")
#: Executors a node can spin on (its `executor` parameter, rlg_nodes.ros.ros_util.run_node).
EXECUTORS = ("events", "single")


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message names the key."""


@dataclass(frozen=True)
class ParamDef:
    """One parameter: where it lives, its default and type, unit, range and mutability.

    lo/hi bound numbers (and each element of a list), closed unless lo_open/hi_open;
    choices bound strings or numbers; length fixes a list's length, unique forbids repeats,
    nonempty refuses "" and []. dynamic: may be set while the node runs (the node must then
    apply it); otherwise read-only. readers: for a ``/**`` key, the nodes that declare it
    besides sim_plant.
    """

    section: str
    key: str
    default: Any
    description: str
    lo: float = -INF
    hi: float = INF
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[Any, ...] = ()
    length: int | None = None
    unique: bool = False
    nonempty: bool = False
    dynamic: bool = False
    readers: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The ROS parameter name (the dotted key)."""
        return self.key

    @property
    def kind(self) -> str:
        """bool, int, float or str, with a "_list" suffix for arrays."""
        value = self.default
        if isinstance(value, list | tuple):
            element = value[0] if value else ""
            return type(element).__name__ + "_list"
        return type(value).__name__

    def allowed(self) -> str:
        """The allowed values, in words (what an error message says was expected)."""
        kind = self.kind.removesuffix("_list")
        if self.choices:
            text = "one of " + ", ".join(str(c) for c in self.choices)
        elif kind == "bool":
            text = "true or false"
        elif kind == "str":
            text = "a non-empty string" if self.nonempty else "a string"
        elif self.lo == -INF and self.hi == INF:
            text = f"a finite {kind}"
        else:
            left = "(" if self.lo_open else "["
            right = ")" if self.hi_open else "]"
            text = f"a finite {kind} in {left}{self.lo:g}, {self.hi:g}{right}"
        if self.kind.endswith("_list"):
            size = f"{self.length} values" if self.length else "a list of values"
            text = f"{size}, each {text}" + (", no repeats" if self.unique else "")
        return text

    def error(self, value: Any) -> str | None:
        """Why `value` is not acceptable (naming the key and what is expected), or None.

        Accepts an int where a float is expected (a file may say 10 for 10.0)."""
        where = f"{self.key} = {value!r}"
        expected = f"{where}: expected {self.allowed()}"
        is_list = self.kind.endswith("_list")
        # (ROS hands arrays over as array.array, a file as a list)
        if is_list != (isinstance(value, Sequence) and not isinstance(value, str)):
            return expected
        values = list(value) if is_list else [value]
        if is_list:
            if self.length is not None and len(values) != self.length:
                return f"{where}: expected {self.length} values, got {len(values)}"
            if self.nonempty and not values:
                return expected
            if self.unique and len(set(values)) != len(values):
                return f"{where}: expected no repeated values"
        kind = self.kind.removesuffix("_list")
        for v in values:
            if kind == "bool" or isinstance(v, bool):
                if kind != "bool" or not isinstance(v, bool):
                    return expected
            elif kind == "str":
                if not isinstance(v, str) or (self.nonempty and not v.strip()):
                    return expected
            else:
                if not isinstance(v, int | float):
                    return expected
                if kind == "int" and not float(v).is_integer():
                    return expected
                if not math.isfinite(v):
                    return expected
                too_low = v <= self.lo if self.lo_open else v < self.lo
                too_high = v >= self.hi if self.hi_open else v > self.hi
                if too_low or too_high:
                    return f"{where}: out of range, expected {self.allowed()}"
            if self.choices and v not in self.choices:
                return expected
        return None

    def check(self, value: Any) -> Any:
        """`value` converted to this parameter's type; ConfigError naming section and key."""
        why = self.error(value)
        if why:
            raise ConfigError(f"{self.section}: {why}")
        kind = self.kind.removesuffix("_list")
        convert = {"float": float, "int": int}.get(kind)
        is_list = isinstance(value, Sequence) and not isinstance(value, str)
        if convert is None:
            return list(value) if is_list else value
        if is_list:
            return [convert(v) for v in value]
        return convert(value)


def table(defs: Sequence[ParamDef]) -> dict[tuple[str, str], ParamDef]:
    """{(section, key): definition}; a key defined twice is a programming error."""
    out: dict[tuple[str, str], ParamDef] = {}
    for d in defs:
        if (d.section, d.key) in out:
            raise ValueError(f"parameter {d.section}: {d.key} defined twice")
        why = d.error(d.default)
        if why:
            raise ValueError(f"parameter {d.section}: default {why}")
        out[(d.section, d.key)] = d
    return out


_S, _P = "/**", "sim_plant"
#: The node sections some of whose keys the closed loop reads (the rest are the node's).
_TDS, _LCS = "touchdown_detector", "level_controller"
_HALF_PI = math.pi / 2
_SLOPE = math.pi / 3  # 90 degrees is a wall, not ground: slopes stay inside +-60 degrees
_LC = ("level_controller",)
_TD = ("touchdown_detector",)
#: The detector's thresholds: the level controller's fallback detector reads them too.
_TDF = ("touchdown_detector", "level_controller")
#: The AX-18A registers: servo_bridge writes them to the prototype's servos.
_SB = ("servo_bridge",)


def _pos(section: str, key: str, default: float, description: str, hi: float = INF,
         **kw: Any) -> ParamDef:
    """A strictly positive float."""
    return ParamDef(section, key, default, description, 0.0, hi, lo_open=True, **kw)


def _nonneg(section: str, key: str, default: float, description: str, hi: float = INF,
            **kw: Any) -> ParamDef:
    return ParamDef(section, key, default, description, 0.0, hi, **kw)


def _span(section: str, key: str, default: float, description: str, lo: float, hi: float,
          open_: bool = False, **kw: Any) -> ParamDef:
    return ParamDef(section, key, default, description, lo, hi, lo_open=open_, hi_open=open_,
                    **kw)


#: Every parameter the model reads, by (section, dotted key); defaults are the prototype's
#: (config/prototype.yaml, where each value the paper does not give is explained).
MODEL: dict[tuple[str, str], ParamDef] = table([
    _pos(_S, "gravity_m_s2", 9.81, "local gravity acting on the gear, m/s^2", 100.0),
    _pos(_S, "leg.m1_kg", 0.1, "upper link mass, at the knee, kg", 100.0),
    _pos(_S, "leg.m2_kg", 0.15, "lower link mass, at the foot, kg", 100.0),
    _pos(_S, "leg.l1_m", 0.0935, "upper link length (hip to knee), m", 10.0, readers=_LC),
    _pos(_S, "leg.l2_m", 0.1045, "lower link length (knee to foot), m", 10.0, readers=_LC),
    _pos(_S, "base.length_m", 0.1, "hip-to-hip distance D, m", 10.0),
    _pos(_S, "base.mass_kg", 3.0, "whole system mass m (legs included), kg", 1e4),
    _pos(_S, "base.inertia_kg_m2", 0.08, "base roll inertia I, kg m^2", 1e4),
    ParamDef(_S, "base.dynamics", "point_mass", "point_mass = the paper's Section II-B (the "
             "whole mass and I at the base's centre, the legs' motion does not act on it); "
             "multibody = base and legs as one system (rlg_sim.model.multibody)",
             choices=BASE_DYNAMICS),
    _pos(_S, "motor.max_torque_nm", 1.76, "joint torque limit (AX-18A), N m", 1e4),
    _nonneg(_S, "motor.armature_kg_m2", 0.0, "rotor inertia reflected to the joint, kg m^2",
            10.0),
    ParamDef(_S, "servo.model", "pid", "the joints' servos: pid = Table 2's PID (the "
             "paper's simulation), ax18a = the AX-18A's compliance control, PWM duty and "
             "motor (rlg_sim.model.ax18a)", choices=SERVO_MODELS),
    ParamDef(_S, "servo.cw_compliance_margin", 1, "AX-18A register 26: dead band on the CW "
             "side, ticks", 0, 255, readers=_SB),
    ParamDef(_S, "servo.ccw_compliance_margin", 1, "AX-18A register 27: dead band on the CCW "
             "side, ticks", 0, 255, readers=_SB),
    ParamDef(_S, "servo.cw_compliance_slope", 32, "AX-18A register 28: CW ramp from punch to "
             "full duty (acts as 2, 4, ... 128 ticks)", 0, 254, readers=_SB),
    ParamDef(_S, "servo.ccw_compliance_slope", 32, "AX-18A register 29: CCW ramp from punch "
             "to full duty (acts as 2, 4, ... 128 ticks)", 0, 254, readers=_SB),
    ParamDef(_S, "servo.punch", 32, "AX-18A register 48: duty at the edge of the dead band, "
             "of 1023", 32, 1023, readers=_SB),
    ParamDef(_S, "servo.max_torque", 983, "AX-18A register 14 (EEPROM): the duty ceiling, of "
             "1023 (the bridge checks it)", 0, 1023, readers=_SB),
    ParamDef(_S, "servo.alarm_shutdown", 36, "AX-18A register 18 (EEPROM): error bits that "
             "switch the output off (36: overheating and overload)", 0, 127, readers=_SB),
    _pos(_S, "servo.supply_voltage_v", 12.0, "servo supply voltage (scales the stall "
         "torque), V", 20.0),
    _pos(_S, "servo.stall_torque_nm", 1.76, "AX-18A stall torque at 12 V (18 kgf cm), N m: "
         "the load register's full scale", 100.0, readers=_SB),
    _pos(_S, "servo.no_load_speed_rad_s", 10.16, "AX-18A no-load speed at 12 V (97 rpm, "
         "datasheet), rad/s", 1000.0, readers=_SB),
    _nonneg(_S, "servo.friction_nm", 0.03, "gear train Coulomb friction at the output, N m",
            10.0),
    _nonneg(_S, "servo.viscous_friction_nm_s_per_rad", 0.0, "viscous friction beyond the "
            "back-EMF, N m s/rad", 10.0),
    _pos(_S, "servo.overload_time_s", 1.0, "time at the duty limit before the overload "
         "error, s", 60.0),
    _nonneg(_S, "joint_pid.kp_nm_per_rad", 75.0, "joint servo proportional gain, N m/rad", 1e5),
    _nonneg(_S, "joint_pid.ki_nm_per_rad_s", 40.0, "joint servo integral gain, N m/(rad s)",
            1e5),
    _nonneg(_S, "joint_pid.kd_nm_s_per_rad", 4.5, "joint servo derivative gain, N m s/rad",
            1e4),
    ParamDef(_S, "joint_pid.derivative_on", "error", "what the D term differentiates",
             choices=("error", "measurement")),
    _nonneg(_S, "joint_pid.reference_rate_filter_s", 0.01, "low-pass time constant of the "
            "reference rate for the D term, s", 1.0),
    _nonneg(_S, "level_controller.kp_m_per_rad", 0.1432394, "level controller proportional "
            "gain, m/rad", 100.0, dynamic=True, readers=_LC),
    _nonneg(_S, "level_controller.ki_m_per_rad_s", 1.432394, "level controller integral "
            "gain, m/(rad s)", 1000.0, dynamic=True, readers=_LC),
    _pos(_S, "level_controller.max_height_change_m", 0.04, "clamp of the height change (the "
         "integral stops there), m", 1.0, dynamic=True, readers=_LC),
    ParamDef(_S, "level_controller.law", "pi", "pi: the paper's eq. 25 on the roll; "
             "pi_rate_load adds rate_gain * the gyro's roll rate and load_gain * the "
             "low-passed difference of the hip efforts", choices=LEVEL_LAWS, readers=_LC),
    _nonneg(_S, "level_controller.rate_gain_m_per_rad_s", 0.01, "pi_rate_load: roll-rate "
            "gain, m/(rad/s)", 10.0, dynamic=True, readers=_LC),
    _nonneg(_S, "level_controller.load_gain_m_per_nm", 0.005, "pi_rate_load: hip-load "
            "balance gain, m/(N m)", 10.0, dynamic=True, readers=_LC),
    _nonneg(_S, "level_controller.load_filter_s", 0.02, "pi_rate_load: low-pass time "
            "constant of the hip efforts, s", 1.0, dynamic=True, readers=_LC),
    _span(_S, "posture.foot_x_m", -0.05, "descent posture: foot x in the hip frame, m",
          -10.0, 10.0, readers=_LC),
    ParamDef(_S, "posture.foot_y_m", -0.15, "descent posture: foot y in the hip frame "
             "(below the hip, < 0), m", -10.0, 0.0, hi_open=True, readers=_LC),
    ParamDef(_S, "control_rate_hz", 1000.0, "control period of the simulated loop, Hz",
             1.0, 20000.0),
    _pos(_S, "touchdown.effort_threshold_nm", 0.25, "contact when a watched effort departs "
         "from its in-flight value by more, N m", 100.0, dynamic=True, readers=_TDF),
    _nonneg(_S, "touchdown.effort_release_nm", 0.1, "contact released below this "
            "departure, N m", 100.0, dynamic=True, readers=_TDF),
    _nonneg(_S, "touchdown.debounce_s", 0.005, "time above (below) the level before contact "
            "(release) is declared, s", 1.0, dynamic=True, readers=_TDF),
    _pos(_P, "ground.stiffness_n_m", 1500.0, "ground spring k, N/m", 1e7),
    _nonneg(_P, "ground.damping_n_s_m", 30.0, "ground damper b, N s/m", 1e5),
    _nonneg(_P, "ground.mu_static", 0.6, "static friction coefficient", 10.0),
    _nonneg(_P, "ground.mu_dynamic", 0.5, "dynamic friction coefficient (<= static)", 10.0),
    _pos(_P, "ground.tangential_stiffness_n_m", 1500.0, "stick-phase tangential spring, N/m",
         1e7),
    _nonneg(_P, "ground.tangential_damping_n_s_m", 30.0, "stick-phase tangential damper, "
            "N s/m", 1e5),
    ParamDef(_P, "terrain.kind", "slope", "ground under the gear", choices=TERRAIN_KINDS),
    _span(_P, "terrain.slope_rad", 0.2094395, "slope, rising toward the left, rad",
          -_SLOPE, _SLOPE, open_=True),
    _span(_P, "terrain.step_x_m", 0.0, "step: world x where the step starts, m", -10.0, 10.0),
    _span(_P, "terrain.step_height_m", 0.0, "step: height beyond step_x_m, m", -1.0, 1.0),
    _span(_P, "terrain.left_height_m", 0.0, "per_foot: left plane height, m", -1.0, 1.0),
    _span(_P, "terrain.right_height_m", 0.0, "per_foot: right plane height, m", -1.0, 1.0),
    _span(_P, "terrain.left_slope_rad", 0.0, "per_foot: left plane slope, rad", -_SLOPE,
          _SLOPE, open_=True),
    _span(_P, "terrain.right_slope_rad", 0.0, "per_foot: right plane slope, rad", -_SLOPE,
          _SLOPE, open_=True),
    _nonneg(_P, "terrain.rough_amplitude_m", 0.005, "rough: RMS height of the bumps, m", 0.1),
    ParamDef(_P, "terrain.rough_wavelength_m", 0.1, "rough: centre wavelength of the bumps, m",
             0.005, 100.0),
    ParamDef(_P, "terrain.rough_seed", 0, "rough: seed of the bump phases and wavelengths",
             0, 2**31 - 1),
    _nonneg(_P, "terrain.deck_roll_amplitude_rad", 0.0872665, "deck: roll amplitude, rad",
            math.pi / 6),
    _pos(_P, "terrain.deck_roll_period_s", 4.0, "deck: roll period, s", 1000.0),
    _nonneg(_P, "terrain.deck_heave_amplitude_m", 0.02, "deck: heave amplitude, m", 1.0),
    _pos(_P, "terrain.deck_heave_period_s", 2.5, "deck: heave period, s", 1000.0),
    _span(_P, "terrain.deck_roll_axis_depth_m", 0.0, "deck: roll axis depth below the deck "
          "point under the gear, m", -100.0, 100.0),
    _span(_P, "wind.force_n", 0.0, "steady lateral force on the base (+x), N", -1e3, 1e3),
    _span(_P, "wind.moment_nm", 0.0, "steady roll moment on the base (clockwise), N m",
          -1e3, 1e3),
    _span(_P, "wind.gust_force_n", 0.0, "gust: peak lateral force, N", -1e3, 1e3),
    _span(_P, "wind.gust_moment_nm", 0.0, "gust: peak roll moment, N m", -1e3, 1e3),
    _nonneg(_P, "wind.gust_start_s", 1.6, "gust: start time, s", 3600.0),
    _pos(_P, "wind.gust_duration_s", 0.5, "gust: duration, s", 3600.0),
    _pos(_P, "envelope.slide_limit_m", 0.05, "outcome slid: a foot slid farther in all, m",
         10.0),
    _pos(_P, "envelope.torque_saturation_limit_s", 0.2, "outcome torque_saturated: some "
         "joint at the limit longer, s", 3600.0),
    _pos(_P, "envelope.reach_saturation_limit_s", 0.5, "outcome out_of_reach: the level "
         "controller pinned longer, s", 3600.0),
    _nonneg(_P, "scenario.descent_rate_m_s", 0.5, "descent rate before touchdown, m/s", 20.0),
    _pos(_P, "scenario.start_height_m", 1.0, "base CoM height above the ground at the "
         "start, m", 1000.0),
    _pos(_P, "scenario.duration_s", 5.0, "simulated time of a landing, s", 3600.0),
    _nonneg(_P, "scenario.thrust_gain_n_s_m", 30.0, "thrust controller gain C (eq. 14), "
            "N s/m", 1e5),
    _nonneg(_P, "scenario.thrust_release_s", 0.3, "thrust falls to zero over this time "
            "after first contact, s", 60.0),
    ParamDef(_P, "scenario.tip_over_roll_rad", 0.7853982, "|roll| above this counts as "
             "tipped over, rad", 0.0, _HALF_PI, lo_open=True),
    ParamDef(_P, "physics_substeps", 2, "physics steps per control period", 1, 1000),
])

#: Keys of a node's own section that the closed loop reads as well: rlg sim, the studies and
#: the node run the same detector and law, so the file's value reaches both. The node declares
#: them under these names (rlg_nodes.ros.node_params); load_params reads them from the node's
#: section into the typed parameters (TouchdownParams, LevelParams), the table's default where
#: the file has no such section.
NODE_MODEL: dict[tuple[str, str], ParamDef] = table([
    ParamDef(_TDS, "watch_knees", True, "also watch the knee efforts (the paper watches the "
             "hips)", dynamic=True),
    ParamDef(_TDS, "baseline_tau_s", 0.2, "time constant of the in-flight effort baseline, s",
             1e-3, 60.0, dynamic=True),
    ParamDef(_LCS, "reach_margin_m", 0.005, "foot targets stay this far inside the reach, m",
             0.0, 0.05, dynamic=True),
])

#: sim_plant's own keys (its section of the file, beside the model's): how the simulated
#: gear runs as a node. The servo calibration it exposes on a pty is servo_bridge's section.
SIM_PLANT_NODE: dict[tuple[str, str], ParamDef] = table([
    ParamDef(_P, "real_time_factor", 1.0, "simulated seconds per wall second (0: as fast as "
             "possible)", 0.0, 100.0, dynamic=True),
    ParamDef(_P, "joint_states_rate_hz", 200.0, "joint_states publish rate (sim time), Hz",
             1.0, 1000.0),
    ParamDef(_P, "truth_rate_hz", 200.0, "sim/* ground-truth publish rate (sim time), Hz",
             1.0, 1000.0),
    ParamDef(_P, "imu_rate_hz", 0.0, "IMU sample and publish rate (sim time), Hz; 0: the "
             "imu_node section's rate_hz, as rlg sim", 0.0, 1000.0),
    ParamDef(_P, "config_file", "", "parameter file whose imu_node section shapes the "
             "simulated MPU-6050 and its filter (ranges, DLPF, mounting, noises, rate) and "
             "whose servo_bridge section calibrates the simulated servos, as for rlg sim and "
             "servo_bridge; empty: the package's config/prototype.yaml. The sim launch profile "
             "passes the file it runs"),
    ParamDef(_P, "lockstep", False, "after each IMU sample, hold the clock until the "
             "joint_commands built on it arrive (once a controller answers samples): the "
             "landing then does not depend on message latency or machine load"),
    ParamDef(_P, "lockstep_timeout_s", 2.0, "lockstep: wall time to wait for a command before "
             "the clock goes on without it; lockstep then pauses until the controller answers "
             "again, so a dead controller costs this once, and a busy one (seconds on a loaded "
             "machine) still gets its answer in", 1e-3, 60.0),
    ParamDef(_P, "steps_per_tick", 0, "control periods simulated per wall-timer tick (0: one "
             "IMU period's worth). Fewer, larger ticks cost the executor less; commands that "
             "arrive between ticks take effect at the next one", 0, 1000),
    ParamDef(_P, "clock_rate_hz", 1000.0, "/clock publish rate (sim time), Hz: every node on "
             "sim time wakes for each /clock message, so a lower rate saves their CPU",
             10.0, 10000.0),
    ParamDef(_P, "imu_seed", 0, "noise seed of the emulated MPU-6050", 0, 2**31 - 1),
    ParamDef(_P, "imu_frame_id", "imu_link", "frame of the IMU messages", nonempty=True),
    ParamDef(_P, "command_timeout_s", 0.5, "no joint_commands for this long: hold position "
             "(sim s)", 0.01, 60.0, dynamic=True),
    ParamDef(_P, "autostart", True, "start simulating at once; false: wait for the sim/start "
             "service (launchers start the clock once every node is connected)"),
    ParamDef(_P, "autostart_wait_s", 0.0, "with autostart: wait up to this long (wall s) "
             "until a subscriber of joint_states (the detector) and, with servo_interface "
             "topics, a publisher of joint_commands (the controller) are in the graph and "
             "matched, so the landing does not start unobserved (the sim launch profile sets "
             "it); 0: at once", 0.0, 600.0),
    ParamDef(_P, "start_match_timeout_s", 10.0, "sim/start refuses while a subscriber or "
             "publisher the graph shows is not yet matched to ours (DDS discovery still "
             "running), for at most this long after the first request; then it starts anyway, "
             "with a warning", 0.0, 600.0),
    ParamDef(_P, "servo_interface", "topics", "topics: publish joint_states, take "
             "joint_commands; pty: expose the servos as emulated AX-18As on a pseudo-terminal "
             "for servo_bridge", choices=("topics", "pty")),
    ParamDef(_P, "servo_link_path", "/tmp/rlg_sim_servos", "pty mode: symlink to the "
             "pseudo-terminal (servo_bridge's port)", nonempty=True),
])
