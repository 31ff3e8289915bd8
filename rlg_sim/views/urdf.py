"""The gear as a URDF, built from the parameter file (issue 15). No ROS: plain ElementTree.

Frames (REP 103 and the topic contract)
- ``base_link``: the base's centre, which is its CoM (Section II-B); x forward (the roll
  axis), y left, z up. The planar model's world x (to the right) is -y here, its y (up) is z,
  and its roll (clockwise in the figure seen from behind, right side down) is the positive
  rotation about x. ``imu_link`` coincides with it: the frame of ``imu/data`` at the base's
  CoM, with the base's axes (imu_node applies the sensor's mounting).
- Hips at y = +D/2 (left) and -D/2 (right), D = ``base.length_m``, z = 0.
- Each leg's links hang from its hip with the base's orientation at zero joint angles, and
  the link runs from the link frame's origin to the next joint along -y (left) or +y (right):
  eq. 7-8's hip-frame +x, which for the left leg points to world +x (-y) and for the mirrored
  right leg to world -x (+y). eq. 7-8 turn a link from the hip frame's +x toward its -y (down)
  for a positive angle, which is a positive rotation about +x for the left leg and about -x
  for the right one. With those axes and zeros the URDF joint angle is the model's theta1
  (hip) and theta2 (knee), as joint_states reports them, and a foot at hip-frame (x, y) of
  its leg is at base_link (0, -(hip_x + s x), y) with hip_x = -D/2 (left) or +D/2 (right) and
  s = +1 (left), -1 (right) (rlg_sim.model.plant.foot_point with the base level at the origin).
- ``<leg>_foot`` is at the foot point, the model's point foot, as the centre of its sphere.

Masses (the model's, and the file's totals)
- m1 (``leg.m1_kg``) is at the knee, the end of ``<leg>_upper``; m2 (``leg.m2_kg``) at the
  foot, the end of ``<leg>_lower``: point masses, given the tiny inertia of a solid sphere of
  POINT_MASS_RADIUS_M so that every link's inertia is positive definite, as URDF tools want.
- ``base_link`` keeps the rest, as the multibody model splits it (issue 14): mass
  m - 2 (m1 + m2) and roll inertia I - sum_k (m_k |r_k|^2 + i_k), r_k the point masses' offsets
  from the base's centre at the descent posture (``posture.foot_*_m``) and i_k their own tiny
  inertia about x. So at the descent posture the URDF's total mass is ``base.mass_kg`` and its
  inertia about the roll axis through the base's centre is ``base.inertia_kg_m2``. The planar
  model has no pitch or yaw: the base's iyy and izz are given its ixx (CHOICE: isotropic, the
  simplest inertia that is physically valid).

Limits: each joint's position range is servo_bridge's lower/upper limit for it (joint frame,
which is the model's angles) when the caller gives them (`rlg urdf` does); otherwise the
model's own range (hip [-pi, pi], the knee branch [-pi, 0]). Effort: ``motor.max_torque_nm``.
Velocity: the AX-18A's no-load speed at the servo supply (``servo.no_load_speed_rad_s`` at
12 V, scaled with ``servo.supply_voltage_v``).

Shapes are for display and a contact sketch only (box, cylinders, spheres; sizes in the
module's constants, CHOICE: of the order of the prototype's parts): the model's links are
lines and its feet points.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import numpy as np

from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS, MIRROR
from rlg_sim.params.params import Params
from rlg_sim.params.posture import leg_angles

#: The robot's name in the URDF.
ROBOT_NAME = "rlg"
#: Base box [m] along x (forward), z (up); along y it spans hip to hip (base.length_m).
BASE_DEPTH_M = 0.06
BASE_HEIGHT_M = 0.03
#: Leg link cylinders' radius [m].
LINK_RADIUS_M = 0.008
#: Foot sphere radius [m] (the model's foot is a point at its centre).
FOOT_RADIUS_M = 0.01
#: Radius [m] of the solid sphere whose inertia the knee and foot point masses get.
POINT_MASS_RADIUS_M = 0.01
#: Servo supply [V] at which servo.no_load_speed_rad_s is given (rlg_sim.model.ax18a).
NO_LOAD_SPEED_AT_V = 12.0
#: Position range [rad] of each joint when no servo limits are given: the model's own.
MODEL_RANGE = {"hip": (-math.pi, math.pi), "knee": (-math.pi, 0.0)}


def hip_y(leg: str, params: Params) -> float:
    """The hip's y [m] in base_link: +D/2 for the left leg, -D/2 for the right one."""
    return params.base.length / 2 if leg == "left" else -params.base.length / 2


def planar_to_base_link(x: float, y: float) -> tuple[float, float, float]:
    """A point of the planar model's base frame (x right, y up) [m] in base_link (x forward,
    y left, z up) [m]: (0, -x, y)."""
    return 0.0, -x, y


def point_masses(params: Params) -> list[tuple[float, float, float]]:
    """The legs' point masses at the descent posture: (mass [kg], y [m], z [m]) in base_link,
    knee then foot, left leg then right."""
    leg = params.leg
    # The plain-Python IK (no numba to load for `rlg urdf`); the knee is link 1's end (eq. 7).
    t1, _ = leg_angles(params.foot_x, params.foot_y, leg.L1, leg.L2)
    kx, ky = leg.L1 * np.cos(t1), -leg.L1 * np.sin(t1)
    out = []
    for i, _name in enumerate(LEGS):
        hip = -params.base.length / 2 if i == 0 else params.base.length / 2
        for mass, (px, py) in ((leg.m1, (float(kx), float(ky))),
                               (leg.m2, (params.foot_x, params.foot_y))):
            _, by, bz = planar_to_base_link(hip + MIRROR[i] * px, py)
            out.append((mass, by, bz))
    return out


def point_inertia(mass: float) -> float:
    """The own inertia [kg m^2] a point mass [kg] gets: a solid sphere of POINT_MASS_RADIUS_M."""
    return 0.4 * mass * POINT_MASS_RADIUS_M**2


def base_body(params: Params) -> tuple[float, float]:
    """base_link's share of the file's totals (module docstring): (mass [kg], roll inertia
    about its centre [kg m^2]). Raises ValueError if the legs leave it nothing."""
    masses = point_masses(params)
    mass = params.base.mass - sum(m for m, _, _ in masses)
    inertia = params.base.inertia - sum(m * (y * y + z * z) + point_inertia(m)
                                        for m, y, z in masses)
    if mass <= 0 or inertia <= 0:
        raise ValueError(
            f"the legs' point masses leave the base {mass:.4g} kg and {inertia:.4g} kg m^2 of "
            f"base.mass_kg {params.base.mass:g} and base.inertia_kg_m2 "
            f"{params.base.inertia:g}: expected both > 0")
    return mass, inertia


def _num(value: float) -> str:
    """A number as the URDF writes it: 10 significant digits, no negative zero."""
    text = f"{value:.10g}"
    return "0" if text == "-0" else text


def _vec(*values: float) -> str:
    return " ".join(_num(v) for v in values)


def _origin(parent: ET.Element, xyz: Sequence[float] = (0, 0, 0),
            rpy: Sequence[float] = (0, 0, 0)) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(*xyz), rpy=_vec(*rpy))


def _shape(link: ET.Element, geometry: tuple[str, dict[str, str]], material: str,
           xyz: Sequence[float] = (0, 0, 0), rpy: Sequence[float] = (0, 0, 0)) -> None:
    """The same simple shape as the link's visual and collision."""
    for kind in ("visual", "collision"):
        el = ET.SubElement(link, kind)
        _origin(el, xyz, rpy)
        geo = ET.SubElement(el, "geometry")
        ET.SubElement(geo, geometry[0], geometry[1])
        if kind == "visual":
            ET.SubElement(el, "material", name=material)


def _inertial(link: ET.Element, mass: float, ixx: float, iyy: float, izz: float,
              xyz: Sequence[float] = (0, 0, 0)) -> None:
    el = ET.SubElement(link, "inertial")
    _origin(el, xyz)
    ET.SubElement(el, "mass", value=_num(mass))
    ET.SubElement(el, "inertia", ixx=_num(ixx), ixy="0", ixz="0", iyy=_num(iyy), iyz="0",
                  izz=_num(izz))


def _point_mass_link(robot: ET.Element, name: str, mass: float, length: float,
                     side: float) -> None:
    """A leg link of `length` [m] along `side` * y, its point mass [kg] at its end."""
    link = ET.SubElement(robot, "link", name=name)
    i = point_inertia(mass)
    _inertial(link, mass, i, i, i, (0, side * length, 0))
    # A cylinder's axis is its z: turned onto y, centred on the link.
    _shape(link, ("cylinder", {"radius": _num(LINK_RADIUS_M), "length": _num(length)}),
           "link", (0, side * length / 2, 0), (math.pi / 2, 0, 0))


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str,
           xyz: Sequence[float], axis: Sequence[float] | None = None,
           limit: Mapping[str, float] | None = None) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, xyz)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_vec(*axis))
    if limit is not None:
        ET.SubElement(joint, "limit", {k: _num(v) for k, v in limit.items()})


def gear_urdf(params: Params, limits: Mapping[str, tuple[float, float]] | None = None,
              source: str = "") -> str:
    """The gear's URDF as XML text (module docstring: frames, masses, limits).

    params: the model (rlg_sim.load_params). limits: {joint name: (lower, upper)} [rad,
    the model's joint angles] for each of JOINT_NAMES, e.g. servo_bridge's
    lower_limits_rad/upper_limits_rad; None: the model's own ranges (MODEL_RANGE).
    source: named in the header comment (the parameter file's name). Raises ValueError for
    a missing joint, a range with lower >= upper, or legs heavier than the base's totals.
    """
    ranges = {}
    for name in JOINT_NAMES:
        lo, hi = MODEL_RANGE[name.split("_")[1]] if limits is None else limits[name]
        if not lo < hi:
            raise ValueError(f"{name}: lower limit {lo:g} rad must be below upper {hi:g} rad")
        ranges[name] = (float(lo), float(hi))
    body_mass, body_inertia = base_body(params)
    leg = params.leg
    speed = params.servo.no_load_speed_rad_s * params.servo.supply_v / NO_LOAD_SPEED_AT_V

    robot = ET.Element("robot", name=ROBOT_NAME)
    robot.append(ET.Comment("\n".join((
        "",
        f"  Generated by `rlg urdf`{' from ' + source if source else ''} (rlg_sim/views/urdf.py):",
        "  edit the parameter file, not this file.",
        "  base_link: the base's centre and CoM; x forward (the roll axis), y left, z up",
        "  (REP 103). The planar model's x (to the right) is -y, its y (up) is z.",
        "  Joint angles are the model's theta1 (hip) and theta2 (knee) of eq. 7-8, as",
        "  joint_states reports them. Masses: m1 at each knee, m2 at each foot (point",
        "  masses); base_link has the rest of base.mass_kg, and of base.inertia_kg_m2",
        "  about the roll axis at the descent posture, so the totals there are the file's.",
        "  "))))
    for name, rgba in (("base", "0.3 0.3 0.35 1"), ("link", "0.75 0.75 0.8 1"),
                       ("foot", "0.1 0.1 0.1 1")):
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=rgba)

    base = ET.SubElement(robot, "link", name="base_link")
    _inertial(base, body_mass, body_inertia, body_inertia, body_inertia)
    _shape(base, ("box", {"size": _vec(BASE_DEPTH_M, params.base.length, BASE_HEIGHT_M)}),
           "base")
    ET.SubElement(robot, "link", name="imu_link")
    _joint(robot, "imu_joint", "fixed", "base_link", "imu_link", (0, 0, 0))

    for i, name in enumerate(LEGS):
        # eq. 7-8's hip-frame +x in base_link: -y for the left leg, +y for the mirrored right.
        side = -MIRROR[i]
        axis = (MIRROR[i], 0, 0)
        upper, lower, foot = f"{name}_upper", f"{name}_lower", f"{name}_foot"
        _point_mass_link(robot, upper, leg.m1, leg.L1, side)
        _point_mass_link(robot, lower, leg.m2, leg.L2, side)
        foot_link = ET.SubElement(robot, "link", name=foot)
        _shape(foot_link, ("sphere", {"radius": _num(FOOT_RADIUS_M)}), "foot")
        for joint, parent, child, xyz in (
                ("hip", "base_link", upper, (0, hip_y(name, params), 0)),
                ("knee", upper, lower, (0, side * leg.L1, 0))):
            lo, hi = ranges[f"{name}_{joint}"]
            _joint(robot, f"{name}_{joint}", "revolute", parent, child, xyz, axis,
                   {"lower": lo, "upper": hi, "effort": params.joint_pid.max_torque,
                    "velocity": speed})
        _joint(robot, f"{name}_foot_joint", "fixed", lower, foot, (0, side * leg.L2, 0))

    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
