"""The model's parameter set as typed, immutable objects, built from the validated file."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

from rlg_sim.params.config import (
    SPECS,
    ConfigError,
    default_config_path,
    load_flat,
    validate_model_values,
)
from rlg_sim.params.posture import leg_angles


@dataclass(frozen=True)
class LegParams:
    """One leg (Table 1): point masses at the link ends.

    m1 [kg] at the knee, m2 [kg] at the foot, L1/L2 [m] link lengths, g [m/s^2],
    armature [kg m^2] reflected motor inertia added to each joint.
    """

    m1: float
    m2: float
    L1: float
    L2: float
    g: float
    armature: float = 0.0

    @property
    def reach_min(self) -> float:
        """Shortest hip-to-foot distance [m] (knee fully folded)."""
        return abs(self.L1 - self.L2)

    @property
    def reach_max(self) -> float:
        """Longest hip-to-foot distance [m] (knee straight)."""
        return self.L1 + self.L2


@dataclass(frozen=True)
class BaseParams:
    """The base link and the whole gear's mass.

    length: D [m], hip to hip; mass: m [kg], the whole system (legs included); inertia: I
    [kg m^2], roll inertia of the whole system about the base's centre; dynamics:
    "point_mass" (the paper's: m and I at the base's centre, the legs' motion does not act
    on the base) or "multibody" (rlg_sim.model.multibody: the legs' point masses are part of the
    system and the base body keeps the rest of m and I at the descent posture).
    """

    length: float
    mass: float
    inertia: float
    dynamics: str = "point_mass"


@dataclass(frozen=True)
class JointPidParams:
    kp: float  # N m/rad
    ki: float  # N m/(rad s)
    kd: float  # N m s/rad
    max_torque: float  # N m, saturation
    derivative_on: str  # "error": Kd (qd_ref - qd); "measurement": -Kd qd
    reference_rate_filter_s: float  # low-pass time constant of qd_ref


@dataclass(frozen=True)
class ServoParams:
    """Which servo model drives the joints, and the AX-18A's registers and motor.

    model: "pid" (Table 2's PID, the paper's simulation) or "ax18a" (rlg_sim.model.ax18a: the
    compliance law of the prototype's servos). Registers in their raw units (margins in
    ticks, slopes and punch as written, max_torque of 1023); supply_v [V]; stall_torque_nm
    [N m] and no_load_speed_rad_s [rad/s] at 12 V; friction_nm [N m], viscous_nm_s
    [N m s/rad]; overload_s [s]; alarm_shutdown the register's bits.
    """

    model: str
    cw_compliance_margin: int
    ccw_compliance_margin: int
    cw_compliance_slope: int
    ccw_compliance_slope: int
    punch: int
    max_torque: int
    alarm_shutdown: int
    supply_v: float
    stall_torque_nm: float
    no_load_speed_rad_s: float
    friction_nm: float
    viscous_nm_s: float
    overload_s: float


@dataclass(frozen=True)
class LevelParams:
    kp: float  # m/rad
    ki: float  # m/(rad s)
    max_height_change: float  # m
    law: str  # "pi" (eq. 25) or "pi_rate_load"
    rate_gain: float  # m/(rad/s), roll-rate feedback (pi_rate_load only)
    load_gain: float  # m/(N m), hip-load balance (pi_rate_load only)
    load_filter_s: float  # s, low-pass time constant of the hip efforts
    reach_margin_m: float  # foot targets stay this far inside the reach

    @property
    def effective_rate_gain(self) -> float:
        """The rate gain the law uses [m/(rad/s)]: zero for the plain PI."""
        return self.rate_gain if self.law == "pi_rate_load" else 0.0

    @property
    def effective_load_gain(self) -> float:
        """The load gain the law uses [m/(N m)]: zero for the plain PI."""
        return self.load_gain if self.law == "pi_rate_load" else 0.0


@dataclass(frozen=True)
class TouchdownParams:
    threshold: float  # N m
    release: float  # N m
    debounce_s: float
    baseline_tau_s: float  # s, the in-flight effort baseline's time constant
    watch_knees: bool  # the knees' efforts too (False: the hips only)


@dataclass(frozen=True)
class GroundParams:
    k: float  # N/m
    b: float  # N s/m
    mu_s: float
    mu_d: float
    k_t: float  # N/m, stick spring
    b_t: float  # N s/m, stick damper


@dataclass(frozen=True)
class TerrainParams:
    kind: str
    slope: float  # rad, rising toward the left
    step_x: float
    step_height: float
    left_height: float
    right_height: float
    left_slope: float
    right_slope: float
    rough_amplitude: float = 0.0  # m, RMS height of the bumps
    rough_wavelength: float = 0.1  # m
    rough_seed: int = 0
    deck_roll_amplitude: float = 0.0  # rad
    deck_roll_period: float = 1.0  # s
    deck_heave_amplitude: float = 0.0  # m
    deck_heave_period: float = 1.0  # s
    deck_roll_axis_depth: float = 0.0  # m below the deck


@dataclass(frozen=True)
class WindParams:
    """Disturbance on the base: steady part plus a (1 - cos) gust.

    force [N] along world +x, moment [N m] clockwise (right side down) positive.
    """

    force: float
    moment: float
    gust_force: float
    gust_moment: float
    gust_start: float  # s
    gust_duration: float  # s


@dataclass(frozen=True)
class EnvelopeParams:
    """Limits that classify a landing's outcome (rlg_sim.loop.landing.classify_outcome)."""

    slide_limit: float  # m of total sliding, worst foot
    torque_saturation_limit: float  # s with some joint at the motor limit
    reach_saturation_limit: float  # s with the leg travel or reach exhausted


@dataclass(frozen=True)
class ScenarioParams:
    descent_rate: float  # m/s, positive down
    start_height: float  # m
    duration: float  # s
    thrust_gain: float  # C of eq. 14, N s/m
    thrust_release_s: float
    tip_over_roll: float  # rad


@dataclass(frozen=True)
class Params:
    """The whole parameter set; `flat` keeps the validated file values for overrides.

    servo_calibration: how the joints sit on their servos, (zero offsets [rad], directions)
    per joint (4,) each, joint = direction (servo angle - offset): the AX-18A model's
    position grid, as the file's servo_bridge section sets the prototype's (a node's key,
    so the shell reads it: rlg_nodes.ros.node_params.load_model_params); None: each servo
    centred on the descent posture.
    """

    leg: LegParams
    base: BaseParams
    joint_pid: JointPidParams
    level: LevelParams
    touchdown: TouchdownParams
    ground: GroundParams
    terrain: TerrainParams
    scenario: ScenarioParams
    foot_x: float  # m, descent posture in the hip frame
    foot_y: float  # m
    control_rate_hz: float
    physics_substeps: int
    wind: WindParams
    envelope: EnvelopeParams
    servo: ServoParams
    flat: Mapping[tuple[str, str], Any] = field(repr=False, compare=False, default_factory=dict)
    servo_calibration: tuple[tuple[float, ...], tuple[float, ...]] | None = None

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def physics_dt(self) -> float:
        return self.control_dt / self.physics_substeps

    def with_overrides(self, values: Mapping[str, Any]) -> Params:
        """A copy with some file keys replaced, e.g. {"terrain.slope_rad": 0.1}; validated.
        The servo calibration is kept."""
        flat = dict(self.flat)
        for key, value in values.items():
            matches = [name for name in flat if name[1] == key]
            if not matches:
                raise ConfigError(f"unknown parameter {key!r}")
            flat[matches[0]] = value
        return replace(_checked(from_flat(validate_model_values(flat))),
                       servo_calibration=self.servo_calibration)


def level_params(value: Callable[[str], Any]) -> LevelParams:
    """The level law's parameters from the table's keys, value(key) giving each key's value:
    the file's (from_flat), or a node's declared parameters (level_controller). One reading
    of the keys for both, so that the node and the loop cannot read them apart."""
    return LevelParams(
        value("level_controller.kp_m_per_rad"),
        value("level_controller.ki_m_per_rad_s"),
        value("level_controller.max_height_change_m"),
        value("level_controller.law"),
        value("level_controller.rate_gain_m_per_rad_s"),
        value("level_controller.load_gain_m_per_nm"),
        value("level_controller.load_filter_s"),
        value("reach_margin_m"),
    )


def touchdown_params(value: Callable[[str], Any]) -> TouchdownParams:
    """The touchdown detector's parameters from the table's keys (as level_params): the
    file's, or the touchdown_detector node's declared parameters."""
    return TouchdownParams(
        value("touchdown.effort_threshold_nm"),
        value("touchdown.effort_release_nm"),
        value("touchdown.debounce_s"),
        value("baseline_tau_s"),
        value("watch_knees"),
    )


def _section_of(key: str) -> str:
    """The file section of a model key (MODEL and NODE_MODEL name each key once)."""
    return _SECTION_OF[key]


_SECTION_OF = {key: section for (section, key) in SPECS}
if len(_SECTION_OF) != len(SPECS):  # a key named in two sections would be read from one
    raise RuntimeError("rlg_sim.params.param_table: a model key is named in two sections")


def from_flat(v: Mapping[tuple[str, str], Any]) -> Params:
    """Build Params from validated {(section, key): value}."""

    def s(key: str) -> Any:
        return v[("/**", key)]

    def p(key: str) -> Any:
        return v[("sim_plant", key)]

    return Params(
        leg=LegParams(
            m1=s("leg.m1_kg"),
            m2=s("leg.m2_kg"),
            L1=s("leg.l1_m"),
            L2=s("leg.l2_m"),
            g=s("gravity_m_s2"),
            armature=s("motor.armature_kg_m2"),
        ),
        base=BaseParams(s("base.length_m"), s("base.mass_kg"), s("base.inertia_kg_m2"),
                        s("base.dynamics")),
        joint_pid=JointPidParams(
            s("joint_pid.kp_nm_per_rad"),
            s("joint_pid.ki_nm_per_rad_s"),
            s("joint_pid.kd_nm_s_per_rad"),
            s("motor.max_torque_nm"),
            s("joint_pid.derivative_on"),
            s("joint_pid.reference_rate_filter_s"),
        ),
        level=level_params(lambda key: v[_section_of(key), key]),
        touchdown=touchdown_params(lambda key: v[_section_of(key), key]),
        ground=GroundParams(
            p("ground.stiffness_n_m"),
            p("ground.damping_n_s_m"),
            p("ground.mu_static"),
            p("ground.mu_dynamic"),
            p("ground.tangential_stiffness_n_m"),
            p("ground.tangential_damping_n_s_m"),
        ),
        terrain=TerrainParams(
            p("terrain.kind"),
            p("terrain.slope_rad"),
            p("terrain.step_x_m"),
            p("terrain.step_height_m"),
            p("terrain.left_height_m"),
            p("terrain.right_height_m"),
            p("terrain.left_slope_rad"),
            p("terrain.right_slope_rad"),
            p("terrain.rough_amplitude_m"),
            p("terrain.rough_wavelength_m"),
            p("terrain.rough_seed"),
            p("terrain.deck_roll_amplitude_rad"),
            p("terrain.deck_roll_period_s"),
            p("terrain.deck_heave_amplitude_m"),
            p("terrain.deck_heave_period_s"),
            p("terrain.deck_roll_axis_depth_m"),
        ),
        scenario=ScenarioParams(
            p("scenario.descent_rate_m_s"),
            p("scenario.start_height_m"),
            p("scenario.duration_s"),
            p("scenario.thrust_gain_n_s_m"),
            p("scenario.thrust_release_s"),
            p("scenario.tip_over_roll_rad"),
        ),
        foot_x=s("posture.foot_x_m"),
        foot_y=s("posture.foot_y_m"),
        control_rate_hz=s("control_rate_hz"),
        physics_substeps=p("physics_substeps"),
        wind=WindParams(
            p("wind.force_n"),
            p("wind.moment_nm"),
            p("wind.gust_force_n"),
            p("wind.gust_moment_nm"),
            p("wind.gust_start_s"),
            p("wind.gust_duration_s"),
        ),
        envelope=EnvelopeParams(
            p("envelope.slide_limit_m"),
            p("envelope.torque_saturation_limit_s"),
            p("envelope.reach_saturation_limit_s"),
        ),
        servo=ServoParams(
            s("servo.model"),
            s("servo.cw_compliance_margin"),
            s("servo.ccw_compliance_margin"),
            s("servo.cw_compliance_slope"),
            s("servo.ccw_compliance_slope"),
            s("servo.punch"),
            s("servo.max_torque"),
            s("servo.alarm_shutdown"),
            s("servo.supply_voltage_v"),
            s("servo.stall_torque_nm"),
            s("servo.no_load_speed_rad_s"),
            s("servo.friction_nm"),
            s("servo.viscous_friction_nm_s_per_rad"),
            s("servo.overload_time_s"),
        ),
        flat=dict(v),
    )


def load_params(path: str | Path | None = None) -> Params:
    """Load and validate a parameter file (default: the prototype's config/prototype.yaml)."""
    return _checked(from_flat(load_flat(path if path is not None else default_config_path())))


def save_params(params: Params, path: str | Path) -> Path:
    """Write the model's parameters (`params.flat`, overrides included) as a ROS 2 parameter
    file that load_params reads back to equal Params: a run directory's own record of the
    gear and scenario it ran (`rlg sim --out` writes it as params.yaml). Node-only keys of
    the file it came from are not in it. Returns path."""
    import yaml

    sections: dict[str, dict[str, Any]] = {}
    for (section, key), value in params.flat.items():
        sections.setdefault(section, {})[key] = value
    doc = {section: {"ros__parameters": keys} for section, keys in sections.items()}
    path = Path(path)
    path.write_text("# The model's parameters of this run (rlg_sim.params.params.save_params).\n"
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


class MassSplit(NamedTuple):
    """How the file's total mass and inertia divide between base body and legs.

    body_mass [kg], body_inertia [kg m^2]: the base body's (about the base's centre);
    legs_inertia [kg m^2]: the legs' point masses about the base's centre at the descent
    posture; body_inertia + legs_inertia is the file's base.inertia_kg_m2."""

    body_mass: float
    body_inertia: float
    legs_inertia: float


def mass_split(params: Params) -> MassSplit:
    """The base body's share of base.mass_kg and base.inertia_kg_m2 with base.dynamics
    multibody (rlg_sim.model.multibody: the legs' point masses at the descent posture).

    Raises ValueError when the legs take all of either (a file whose legs are heavier than
    the gear)."""
    leg, base = params.leg, params.base
    t1, t2 = leg_angles(params.foot_x, params.foot_y, leg.L1, leg.L2)
    knee = complex(leg.L1 * math.cos(t1), -leg.L1 * math.sin(t1))
    foot = knee + complex(leg.L2 * math.cos(t1 + t2), -leg.L2 * math.sin(t1 + t2))
    legs_inertia = 0.0
    for hip, mirror in ((-base.length / 2, 1.0), (base.length / 2, -1.0)):
        for mass, p in ((leg.m1, knee), (leg.m2, foot)):
            legs_inertia += mass * abs(hip + complex(mirror * p.real, p.imag)) ** 2
    body_mass = base.mass - 2 * (leg.m1 + leg.m2)
    body_inertia = base.inertia - legs_inertia
    if body_mass <= 0 or body_inertia <= 0:
        raise ValueError(
            f"base.dynamics multibody: the legs' point masses (2 x ({leg.m1:g} + {leg.m2:g}) "
            f"kg, {legs_inertia:.4g} kg m^2 at the posture) leave the base body "
            f"{body_mass:.4g} kg and {body_inertia:.4g} kg m^2 of base.mass_kg "
            f"{base.mass:g} and base.inertia_kg_m2 {base.inertia:g}: expected both > 0")
    return MassSplit(body_mass, body_inertia, legs_inertia)


def _checked(params: Params) -> Params:
    """Cross-checks between sections: the descent posture must be reachable; the multibody
    model's base body must keep some of the mass and inertia (mass_split)."""
    reach = abs(complex(params.foot_x, params.foot_y))
    leg = params.leg
    if not leg.reach_min < reach < leg.reach_max:
        raise ConfigError(
            f"/**: posture (foot_x_m, foot_y_m) = ({params.foot_x:g}, {params.foot_y:g}) is "
            f"{reach:.4f} m from the hip: expected inside the reach "
            f"({leg.reach_min:.4f}, {leg.reach_max:.4f}) m"
        )
    if params.base.dynamics == "multibody":
        try:
            mass_split(params)
        except ValueError as e:
            raise ConfigError(f"/**: {e}") from None
    return params
