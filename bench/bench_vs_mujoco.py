"""rlg against MuJoCo on the same gear, same step, same 5 s landing: issue 12's speed targets.

Run: .venv/bin/pip install -r bench/requirements.txt
     .venv/bin/python bench/bench_vs_mujoco.py [--repeat N] [--batch 256,1000]

One process run measures, best of N (the machine may be loaded: best-of-N takes the least
disturbed run), on one pinned core:
- MuJoCo (mujoco from PyPI) stepping an MJCF model of the gear built here from the parameter
  file: planar base (slide x, slide z, hinge roll) with the file's mass and inertia, two legs
  of two hinges with point masses at the knee and the foot, native <pid> actuators with
  Table 2's gains and the motor's torque limit, thrust as eq. 14 on the base, a sloped plane,
  1 ms step. Two figures: the closed landing loop from Python (PI level controller, IK,
  thrust release per 1 ms step, as a MuJoCo user would write it) and the engine alone (the
  same controls replayed through mujoco.rollout, no Python per step).
- rlg: one landing on the true roll, the paper's landing with the emulated MPU-6050 and Kalman
  filter in the loop, `rlg sim --json` as a whole process with a breakdown of where its wall
  time goes, and batch throughput in landing-steps/s.
It prints each figure next to issue 12's target and checks that both simulations land alike
(touchdown time, first foot, final roll). Nothing is asserted: a benchmark prints figures.

What the MJCF leaves out or does differently from rlg's model (rlg_sim/model/plant.py):
- Contact: MuJoCo's soft constraints, not rlg's force law. The file's k and b per foot are
  scaled by half the gear's mass into the contact's reference acceleration (direct solref),
  so touchdown has rlg's frequency and damping ratio, but the force is whatever the solver
  needs for that acceleration: the impact peaks higher (the servos saturate) and the foot
  sinks less at rest. Friction is one coefficient (mu_static) with a stiff regularised
  stick (elliptic cone, impratio, solreffriction), not stick-slip with an anchor spring and
  a dynamic coefficient: the feet creep a few millimetres instead of slipping.
- Masses: the legs are bodies of their own (their reaction acts on the base, which rlg's
  default base.dynamics point_mass leaves out); the base keeps the rest of the 3 kg and the
  base inertia less the legs' share at the posture, so the totals match the file at the
  descent posture; the CoM sits about 2 cm below the hips instead of at them. rlg's
  base.dynamics multibody has these masses (rlg_sim.params.params.mass_split; the two models
  side by side: bench/bench_multibody.py). The foot is a 5 mm sphere on a plane lowered by
  5 mm.
- Servos: the native <pid> actuator (MuJoCo >= 3.12): P and D on the error (the D input is
  rlg's filtered reference rate), implicit in the step (implicitfast), I in its activation
  with anti-windup by clamping the integral at max_torque / ki (rlg stops integrating while a
  joint sits at the limit); total torque clamped at motor.max_torque_nm. Armature 0.
- Control: the same PI level law, clamp and IK, switched on debounce_s after the first
  contact instead of by the effort-based touchdown detector; no IMU (true roll).
- Thrust: eq. 14 as an actuator on the base's vertical slide whose affine gain gives
  C (v_ref - v) + m g, times a control that ramps from 1 to 0 over thrust_release_s after the
  first contact (rlg's ThrustController); never negative.
- Terrain: one slope (terrain.kind slope; rough and deck are not modelled).
- Wind: the file's steady force and moment and their (1 - cos) gust on the base body
  (xfrc_applied at the base's centre; the roll hinge's +y is rlg's clockwise moment). The
  replay through mujoco.rollout has no wind: the speed figures run the paper's calm air.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rlg_sim import load_params  # noqa: E402
from rlg_sim.loop.landing import run_landing  # noqa: E402
from rlg_sim.model.leg import inverse_kinematics  # noqa: E402
from rlg_sim.params.params import mass_split  # noqa: E402

# Issue 12, item 3.
TARGET_RATIO = 2.0  # rlg true-roll landing RTF / MuJoCo RTF
TARGET_IMU_RTF = 40.0  # landing with the emulated IMU and Kalman filter in the loop
TARGET_PROCESS_S = 1.0  # `rlg sim --json`, whole process, warm
TARGET_BATCH = 1.7e6  # landing-steps/s, one core

MUJOCO_DT = 1e-3  # s, the MuJoCo step
FOOT_RADIUS = 0.005  # m, the MJCF foot sphere (the plane is lowered by it: contact at the point)
FRICTION_TIMECONST = 0.005  # s, solreffriction of the foot contacts
IMPRATIO = 10.0  # friction-to-normal impedance ratio (MuJoCo's advice against slow slippage)
TINY_INERTIA = 1e-7  # kg m^2, rotational inertia of the point masses (MuJoCo needs > 0)


# -- the MJCF model ---------------------------------------------------------------------------
def gear_mjcf(params) -> tuple[str, dict]:
    """MJCF text of the gear from the parameter file, and the numbers the loop needs.

    World x to the right, z up (rlg's y); the base rolls about +y, which turns its right side
    down: MuJoCo's hinge angle is rlg's roll. Each hip hinge turns its link from the base's
    x toward -z as eq. 7-8's angles do (the right leg mirrored: axis -y, link along -x), so
    the joint angles and torques are rlg's.
    """
    leg, base, pid, sc = params.leg, params.base, params.joint_pid, params.scenario
    m1, m2, L1, L2, D = leg.m1, leg.m2, leg.L1, leg.L2, base.length
    t1, t2 = (float(a) for a in inverse_kinematics(params.foot_x, params.foot_y, leg))
    # rlg's point-mass base carries the whole mass (legs included) for translation and I for
    # rotation; here the legs are bodies of their own: the base keeps the rest of the mass,
    # and the legs' point masses about the base's centre at the descent posture are taken
    # out of I (rlg's base.dynamics multibody splits them the same).
    base_mass, base_inertia, legs_inertia = mass_split(params)
    tp = params.terrain
    if tp.kind not in ("slope", "rough", "deck"):
        raise ValueError(f"terrain.kind {tp.kind!r}: this benchmark models one slope")
    slope = tp.slope  # rises toward -x: the plane turns about +y by +slope
    # The plane's normal is (sin slope, 0, cos slope); lowered along it by the foot radius,
    # the sphere touches when its centre (rlg's point foot) reaches rlg's ground line.
    plane_pos = f"{-FOOT_RADIUS * math.sin(slope):.9g} 0 {-FOOT_RADIUS * math.cos(slope):.9g}"
    g = params.leg.g
    gr = params.ground
    # MuJoCo's soft contact sets a reference acceleration in contact space: the file's
    # spring and damper per foot, divided by half the gear's mass (each foot's share), give
    # the same touchdown frequency and damping ratio as rlg's k and b (direct solref format).
    # Friction: one coefficient (mu_static; MuJoCo has no separate dynamic one), stiff
    # (solreffriction, elliptic cone, impratio) so that a loaded foot creeps by millimetres
    # rather than the decimetres the soft default lets it slide down the slope in 5 s.
    share = base.mass / 2
    solref = f"{-gr.k / share:.9g} {-gr.b / share:.9g}"
    contact = (f'condim="3" friction="{gr.mu_s:.9g} {gr.mu_s:.9g} 0.005 0.0001 0.0001" '
               f'solref="{solref}" solreffriction="{FRICTION_TIMECONST:g} 1"')
    imax = pid.max_torque / pid.ki if pid.ki > 0 else 0.0  # the I term alone within the limit
    tl = pid.max_torque
    # Thrust, eq. 14 with the release: force = ctrl * (C (v_ref - v) + m g), ctrl in [0, 1]
    # the release factor, never negative (affine gain in the base's vertical velocity).
    c = sc.thrust_gain
    thrust_gain = f"{base.mass * g - c * sc.descent_rate:.9g} 0 {-c:.9g}"

    point = f"{TINY_INERTIA:g} {TINY_INERTIA:g} {TINY_INERTIA:g}"

    def leg_xml(name: str, sign: float) -> str:
        axis = "0 1 0" if sign > 0 else "0 -1 0"
        return f"""
      <body name="{name}_thigh" pos="{-sign * D / 2:.9g} 0 0">
        <joint name="{name}_hip" type="hinge" axis="{axis}"/>
        <inertial pos="{sign * L1:.9g} 0 0" mass="{m1:.9g}" diaginertia="{point}"/>
        <geom type="capsule" fromto="0 0 0 {sign * L1:.9g} 0 0" size="0.004"/>
        <body name="{name}_shin" pos="{sign * L1:.9g} 0 0">
          <joint name="{name}_knee" type="hinge" axis="{axis}"/>
          <inertial pos="{sign * L2:.9g} 0 0" mass="{m2:.9g}" diaginertia="{point}"/>
          <geom type="capsule" fromto="0 0 0 {sign * L2:.9g} 0 0" size="0.004"/>
          <geom name="{name}_foot" type="sphere" pos="{sign * L2:.9g} 0 0" size="{FOOT_RADIUS}"/>
        </body>
      </body>"""

    def servo(joint: str) -> str:
        return (f'<pid name="{joint}" joint="{joint}" kp="{pid.kp:.9g}" kv="{pid.kd:.9g}" '
                f'ki="{pid.ki:.9g}" imax="{imax:.9g}" forcelimited="true" '
                f'forcerange="{-tl:.9g} {tl:.9g}"/>')

    bi = base_inertia
    xml = f"""<mujoco model="rlg gear">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{MUJOCO_DT}" gravity="0 0 {-g:.9g}" integrator="implicitfast"
          cone="elliptic" impratio="{IMPRATIO:g}"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" pos="{plane_pos}" euler="0 {slope:.9g} 0"/>
    <body name="base" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_z" type="slide" axis="0 0 1"/>
      <joint name="base_roll" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{base_mass:.9g}" diaginertia="{bi:.9g} {bi:.9g} {bi:.9g}"/>
      <geom type="box" size="{D / 2:.9g} 0.02 0.01"/>{leg_xml("left", 1.0)}{leg_xml("right", -1.0)}
    </body>
  </worldbody>
  <contact>
    <pair geom1="left_foot" geom2="ground" {contact}/>
    <pair geom1="right_foot" geom2="ground" {contact}/>
  </contact>
  <actuator>
    {servo("left_hip")}
    {servo("left_knee")}
    {servo("right_hip")}
    {servo("right_knee")}
    <general name="thrust" joint="base_z" gaintype="affine" gainprm="{thrust_gain}"
             ctrllimited="true" ctrlrange="0 1" forcelimited="true" forcerange="0 1e6"/>
  </actuator>
</mujoco>
"""
    return xml, {"posture": (t1, t2), "base_mass": base_mass, "base_inertia": base_inertia,
                 "legs_inertia": legs_inertia, "solref": solref}


def _ik(x: float, y: float, L1: float, L2: float) -> tuple[float, float]:
    """rlg's inverse kinematics (rlg_sim.model.leg), scalar, for the MuJoCo loop."""
    r2 = x * x + y * y
    r = math.sqrt(r2)
    c2 = min(max((L1 * L1 + L2 * L2 - r2) / (2 * L1 * L2), -1.0), 1.0)
    c1 = min(max((L1 * L1 + r2 - L2 * L2) / (2 * L1 * r), -1.0), 1.0)
    return math.atan2(-y, x) + math.acos(c1), math.acos(c2) - math.pi


class MujocoGear:
    """The MJCF gear and its landing loop (the same control law as rlg's, in Python)."""

    def __init__(self, params) -> None:
        import mujoco

        self.mj = mujoco
        self.params = params
        self.xml, self.info = gear_mjcf(params)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joints = [m.joint(n).qposadr[0] for n in
                       ("left_hip", "left_knee", "right_hip", "right_knee")]
        self.dofs = [m.joint(n).dofadr[0] for n in
                     ("left_hip", "left_knee", "right_hip", "right_knee")]
        self.ctrl_pos = [int(m.actuator_ctrladr[m.actuator(n).id]) for n in
                         ("left_hip", "left_knee", "right_hip", "right_knee")]
        self.act_int = [int(m.actuator_actadr[m.actuator(n).id]) for n in
                        ("left_hip", "left_knee", "right_hip", "right_knee")]
        self.ctrl_thrust = int(m.actuator_ctrladr[m.actuator("thrust").id])
        self.roll_q = m.joint("base_roll").qposadr[0]
        self.z_q = m.joint("base_z").qposadr[0]
        self.z_v = m.joint("base_z").dofadr[0]
        self.feet = {m.geom("left_foot").id: 0, m.geom("right_foot").id: 1}

    def reset(self) -> None:
        """Descent posture, level, start height above the ground at x = 0, descending, with
        the servos' integral holding the legs' weight (rlg starts them hovering the same)."""
        mj, m, d, p = self.mj, self.model, self.data, self.params
        mj.mj_resetData(m, d)
        t1, t2 = self.info["posture"]
        for k, q in enumerate(self.joints):
            d.qpos[q] = (t1, t2)[k % 2]
            d.ctrl[self.ctrl_pos[k]] = (t1, t2)[k % 2]
        d.qpos[self.z_q] = p.scenario.start_height  # the slope passes through 0 at x = 0
        mj.mj_forward(m, d)
        hold = [d.qfrc_bias[v] for v in self.dofs]  # legs' weight at rest in the posture
        ki = p.joint_pid.ki
        for k, a in enumerate(self.act_int):
            d.act[a] = hold[k] / ki if ki > 0 else 0.0
        d.qvel[self.z_v] = -p.scenario.descent_rate
        d.ctrl[self.ctrl_thrust] = 1.0
        mj.mj_forward(m, d)

    def land(self, duration: float, record_roll: bool = False) -> dict:
        """One closed-loop landing stepped from Python; returns timing, metrics and controls
        (and with record_roll the base's roll [rad] after each step, "roll" (n,)).

        Per 1 ms step, as rlg_sim.loop.landing does per control period: thrust release from the
        first foot contact, PI level controller (eq. 25-27, the file's gains and clamp)
        switched on `touchdown.debounce_s` after first contact (rlg detects it from the servo
        efforts, about 4 ms after contact), foot targets through the IK, the servos'
        reference rate filtered as rlg's, then mj_step.
        """
        mj, m, d, p = self.mj, self.model, self.data, self.params
        self.reset()
        initial = np.empty(mj.mj_stateSize(m, mj.mjtState.mjSTATE_FULLPHYSICS))
        mj.mj_getState(m, d, initial, mj.mjtState.mjSTATE_FULLPHYSICS)
        n = int(round(duration / MUJOCO_DT))
        dt = MUJOCO_DT
        lv, leg = p.level, p.leg
        kp, ki, limit = lv.kp, lv.ki, lv.max_height_change
        L1, L2, fx, fy = leg.L1, leg.L2, p.foot_x, p.foot_y
        ramp = p.scenario.thrust_release_s
        alpha = dt / (p.joint_pid.reference_rate_filter_s + dt)
        on_error = p.joint_pid.derivative_on == "error"
        engage_after = p.touchdown.debounce_s
        t1, t2 = self.info["posture"]
        q_ref = [t1, t2, t1, t2]
        qd_ref = [0.0] * 4
        cpos, cth, roll_q = self.ctrl_pos, self.ctrl_thrust, self.roll_q
        feet = self.feet
        controls = np.empty((n, d.ctrl.size))
        rolls = np.empty(n) if record_roll else None
        touchdown = math.inf
        first_leg = None
        integral = 0.0
        max_roll = 0.0
        peak_tau = 0.0
        ctrl = d.ctrl
        force = d.actuator_force
        wind = p.wind
        windy = any((wind.force, wind.moment, wind.gust_force, wind.gust_moment))
        base_force = d.xfrc_applied[m.body("base").id]
        step = mj.mj_step
        started = time.perf_counter()
        for k in range(n):
            t = k * dt
            if t >= touchdown + engage_after:
                e = d.qpos[roll_q]
                trial = integral + e * dt
                raw = kp * e + ki * trial
                if abs(raw) > limit:
                    raw = math.copysign(limit, raw)
                else:
                    integral = trial
                left = _ik(fx, fy + raw, L1, L2)
                right = _ik(fx, fy - raw, L1, L2)
                new = (left[0], left[1], right[0], right[1])
                for j in range(4):
                    if on_error:
                        qd_ref[j] += ((new[j] - q_ref[j]) / dt - qd_ref[j]) * alpha
                    q_ref[j] = new[j]
                    ctrl[cpos[j]] = new[j]
                    ctrl[cpos[j] + 1] = qd_ref[j]
            if t >= touchdown:
                ctrl[cth] = min(max(1.0 - (t - touchdown) / ramp, 0.0), 1.0) if ramp > 0 else 0.0
            controls[k] = ctrl
            if windy:  # rlg's wind (plant.wind_load): force along x, moment clockwise = +y
                since = t - wind.gust_start
                shape = (0.5 * (1.0 - math.cos(2.0 * math.pi * since / wind.gust_duration))
                         if 0.0 <= since <= wind.gust_duration else 0.0)
                base_force[0] = wind.force + wind.gust_force * shape
                base_force[4] = wind.moment + wind.gust_moment * shape
            step(m, d)
            if touchdown == math.inf and d.ncon > 0:
                touchdown = t + dt
                c = d.contact[0]
                first_leg = feet.get(c.geom1, feet.get(c.geom2))
            if rolls is not None:
                rolls[k] = d.qpos[roll_q]
            r = abs(d.qpos[roll_q])
            if r > max_roll:
                max_roll = r
            f = max(abs(force[0]), abs(force[1]), abs(force[2]), abs(force[3]))
            if f > peak_tau:
                peak_tau = float(f)
        wall = time.perf_counter() - started
        return {"wall_s": wall, "steps": n, "touchdown_s": touchdown,
                "first_contact": (None if first_leg is None else ("left", "right")[first_leg]),
                "final_roll_deg": math.degrees(d.qpos[roll_q]),
                "max_abs_roll_deg": math.degrees(max_roll), "peak_joint_torque_nm": peak_tau,
                "initial_state": initial, "controls": controls,
                "final_state": self.state(), "roll": rolls}

    def state(self) -> np.ndarray:
        mj = self.mj
        out = np.empty(mj.mj_stateSize(self.model, mj.mjtState.mjSTATE_FULLPHYSICS))
        mj.mj_getState(self.model, self.data, out, mj.mjtState.mjSTATE_FULLPHYSICS)
        return out

    def replay(self, initial: np.ndarray, controls: np.ndarray) -> tuple[float, np.ndarray]:
        """The same controls through mujoco.rollout (the engine alone, one thread)."""
        from mujoco import rollout

        t0 = time.perf_counter()
        states, _ = rollout.rollout(self.model, self.data, initial, controls)
        return time.perf_counter() - t0, states[0, -1]


# -- rlg ----------------------------------------------------------------------------------------
def pin_to_one_core() -> int:
    core = max(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def best(fn, repeat: int):
    """Run fn() repeat times; return the result with the smallest 'wall_s'."""
    runs = [fn() for _ in range(repeat)]
    return min(runs, key=lambda r: r["wall_s"])


def rlg_true_roll(params) -> dict:
    """One landing on the true roll (the `--true-roll` and sweep path)."""
    run = run_landing(params, record=False)
    return {"wall_s": run.wall_s, "summary": run.summary(), "steps": run.physics_steps}


def rlg_imu(params, repeat: int) -> dict:
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config

    def one():
        sensor = ImuRollSensor(seed=0, **imu_options_from_config(None))  # as `rlg sim` does
        run = run_landing(params, record=False, roll_sensor=sensor)
        return {"wall_s": run.wall_s, "summary": run.summary()}
    return best(one, repeat)


def rlg_imu_breakdown(params) -> dict:
    """Where one IMU landing's wall time goes [s]: each part's calls timed in place (a clock
    around the sensor's emulator, driver and filter calls and the loop's stretches)."""
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
    from rlg_sim.loop.stepper import LandingStepper

    spent: dict[str, float] = {}

    def clocked(obj, name: str, part: str) -> None:
        call = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                spent[part] = spent.get(part, 0.0) + time.perf_counter() - t0
        setattr(obj, name, timed)

    stepper = LandingStepper(params)
    sensor = ImuRollSensor(seed=0, **imu_options_from_config(None))
    imu = sensor.imus[0]
    clocked(imu.emulator, "advance", "emulator")
    clocked(imu.emulator, "set_motion", "emulator")
    clocked(imu.driver, "read", "driver")
    clocked(imu.filter, "update", "filter")
    clocked(stepper.plant, "imu_motion", "motion")
    clocked(stepper, "run", "loop")
    n, dt = int(round(params.scenario.duration / params.control_dt)), params.control_dt
    samples = 0
    t0 = time.perf_counter()
    while stepper.k < n:  # as run_landing's IMU case
        roll = sensor(stepper.t, stepper.plant)
        samples += 1
        held = 1
        while stepper.k + held < n and (stepper.k + held) * dt + 1e-12 < sensor.next_sample_s:
            held += 1
        stepper.run(held, roll, sensor.roll_rate)
    spent["total"] = time.perf_counter() - t0
    spent["samples"] = samples
    return spent


def rlg_batch(params, batch: int, repeat: int) -> dict:
    run_landing(params, batch=batch, record=False, duration_s=0.01)  # kernels for this shape

    def one():
        t0 = time.perf_counter()
        run = run_landing(params, batch=batch, record=False)
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "rate": batch * run.physics_steps / wall}
    return best(one, repeat)


def _timed(cmd: list[str], core: int, env: dict, repeat: int) -> tuple[float, str]:
    """Best wall time [s] of a command pinned to `core`, and the stdout of that run."""
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = subprocess.run(["taskset", "-c", str(core), *cmd], capture_output=True, text=True,
                             check=True, cwd=REPO, env=env)
        walls.append((time.perf_counter() - t0, out.stdout))
    return min(walls)


# What `rlg sim --json` does (rlg_nodes/commands/sim.py), step by step with a clock, in a
# fresh process: imports in dependency order (numpy, filterpy with scipy, numba, rlg), the
# parameter file, the emulated IMU with its gyro calibration, the numba kernels loaded from
# their cache (a 1 ms landing), the landing itself, its summary as JSON.
_PROBE = """
import json, time
c = [time.perf_counter()]
import numpy
c.append(time.perf_counter())
import filterpy.kalman
c.append(time.perf_counter())
import numba
c.append(time.perf_counter())
import rlg_nodes.cli, rlg_nodes.commands.sim
from rlg_sim.params.params import load_params
from rlg_sim.loop.landing import run_landing
from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
c.append(time.perf_counter())
params = load_params()
c.append(time.perf_counter())
sensor = ImuRollSensor(seed=0, **imu_options_from_config(None))
c.append(time.perf_counter())
run_landing(params, record=False, duration_s=0.001)
c.append(time.perf_counter())
run = run_landing(params, record=False, roll_sensor=sensor)
c.append(time.perf_counter())
text = json.dumps(run.summary())
c.append(time.perf_counter())
names = ["numpy", "filterpy", "numba", "rlg", "params", "imu_setup", "kernels", "landing",
         "summary"]
out = {n + "_s": c[i + 1] - c[i] for i, n in enumerate(names)}
out["landing_loop_s"] = run.wall_s
print(json.dumps(out))
"""


def rlg_process(core: int, repeat: int) -> dict:
    """`rlg sim --json` as a whole process (best of `repeat`), and where its time goes."""
    env = dict(os.environ, AMENT_PREFIX_PATH=str(Path(sys.executable).parent.parent))
    exe = Path(sys.executable).parent / "rlg"
    cmd = [str(exe), "sim", "--json"] if exe.exists() else [
        sys.executable, "-m", "rlg_nodes.cli", "sim", "--json"]
    _timed(cmd, core, env, 1)  # warm: kernels compiled/cached, files in the page cache
    total, out = _timed(cmd, core, env, repeat)
    summary = json.loads(out)
    interp, _ = _timed([sys.executable, "-c", "pass"], core, env, repeat)
    probe_wall, probe_out = _timed([sys.executable, "-c", _PROBE], core, env, repeat)
    return {"wall_s": total, "summary": summary, "interpreter_s": interp,
            "probe_wall_s": probe_wall, "probe": json.loads(probe_out)}


# -- report -----------------------------------------------------------------------------------
def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="best of N for each figure")
    ap.add_argument("--batch", default="256,1000",
                    help="landings per batch figure, comma-separated (1.7e6 was at 1000)")
    args = ap.parse_args()
    sizes = [int(b) for b in args.batch.split(",")]
    sys.stdout.reconfigure(line_buffering=True)  # progress shows when piped to a file
    core = pin_to_one_core()
    params = load_params()
    duration = params.scenario.duration
    try:
        import mujoco
    except ImportError:
        sys.exit("mujoco is not installed: .venv/bin/pip install -r bench/requirements.txt")

    print(f"rlg vs MuJoCo {mujoco.__version__}: the paper's landing ({duration:g} s, "
          f"{math.degrees(params.terrain.slope):g} deg slope, {params.scenario.descent_rate:g} "
          f"m/s), one core (cpu {core}), best of {args.repeat}")
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores: "
          "the machine may be loaded (other jobs share it); best-of-N keeps the least "
          "disturbed run, the figures may still be low")

    t0 = time.perf_counter()
    run_landing(params, duration_s=0.01, record=False)  # numba: compile or load the cache
    print(f"rlg kernels ready in {time.perf_counter() - t0:.2f} s")

    gear = MujocoGear(params)
    info = gear.info
    print(f"MJCF: nq {gear.model.nq}, nv {gear.model.nv}, nu {gear.model.nu}, na "
          f"{gear.model.na}; base {info['base_mass']:.3g} kg, I {info['base_inertia']:.4g} "
          f"kg m^2 (+{info['legs_inertia']:.4g} from the legs at the posture = "
          f"{params.base.inertia:g}); contact solref {info['solref']}; step "
          f"{1000 * MUJOCO_DT:g} ms, implicitfast, native <pid> servos")
    gear.land(duration)  # warm
    # Interleaved, one of each per round, so that a burst of load hits both sides alike.
    # rlg at its default step (what `rlg sim` runs) and at MuJoCo's 1 ms.
    same_step = params.with_overrides(
        {"physics_substeps": max(1, round(MUJOCO_DT / params.control_dt))})
    ax_params = params.with_overrides({"servo.model": "ax18a"})  # issue 14: within 20 %
    rlg_true_roll(ax_params)  # its kernels
    loops, replays, rlgs, rlgs_1ms, rlgs_ax = [], [], [], [], []
    for _ in range(args.repeat):
        loops.append(gear.land(duration))
        replays.append(gear.replay(loops[-1]["initial_state"], loops[-1]["controls"]))
        rlgs.append(rlg_true_roll(params))
        rlgs_1ms.append(rlg_true_roll(same_step))
        rlgs_ax.append(rlg_true_roll(ax_params))
    mj_loop = min(loops, key=lambda r: r["wall_s"])
    mj_engine_wall = min(w for w, _ in replays)
    replay_diff = float(np.max(np.abs(replays[0][1] - loops[0]["final_state"])))
    rlg = min(rlgs, key=lambda r: r["wall_s"])
    rlg_1ms = min(rlgs_1ms, key=lambda r: r["wall_s"])
    rlg_ax = min(rlgs_ax, key=lambda r: r["wall_s"])
    imu = rlg_imu(params, max(1, args.repeat // 2 + 1))
    imu_parts = min((rlg_imu_breakdown(params) for _ in range(max(1, args.repeat // 2 + 1))),
                    key=lambda r: r["total"])
    proc = rlg_process(core, min(args.repeat, 3))
    batches = [rlg_batch(params, b, max(1, min(args.repeat, 2))) for b in sizes]

    rtf_mj_loop = duration / mj_loop["wall_s"]
    rtf_mj_engine = duration / mj_engine_wall
    rtf_rlg = duration / rlg["wall_s"]
    rtf_imu = duration / imu["wall_s"]
    h = params.physics_dt
    print()
    print("real-time factor (simulated s / wall s), 5 s landing:")
    print(f"  MuJoCo, landing loop from Python (mj_step + PI + IK per 1 ms): "
          f"{mj_loop['wall_s']:.3f} s -> {rtf_mj_loop:6.1f}x  "
          f"({mj_loop['steps'] / mj_loop['wall_s']:.3g} steps/s)")
    print(f"  MuJoCo, engine alone (same controls via mujoco.rollout)      : "
          f"{mj_engine_wall:.3f} s -> {rtf_mj_engine:6.1f}x  "
          f"({mj_loop['steps'] / mj_engine_wall:.3g} steps/s; replay matches the loop to "
          f"{replay_diff:.1e})")
    rtf_1ms = duration / rlg_1ms["wall_s"]
    print(f"  rlg, true roll, default {1000 * h:g} ms physics step (`rlg sim`), 1 kHz control : "
          f"{rlg['wall_s']:.3f} s -> {rtf_rlg:6.1f}x")
    print(f"  rlg, true roll, {1000 * same_step.physics_dt:g} ms physics step (MuJoCo's step)"
          f"                    : {rlg_1ms['wall_s']:.3f} s -> {rtf_1ms:6.1f}x")
    slower = rlg_ax["wall_s"] / rlg["wall_s"] - 1.0
    print(f"  rlg, true roll, {1000 * h:g} ms, the AX-18A servo model (servo.model ax18a)"
          f"       : {rlg_ax['wall_s']:.3f} s -> {duration / rlg_ax['wall_s']:6.1f}x  "
          f"({100 * slower:+.0f} % against the PID; issue 14: within +20 %: "
          f"{verdict(slower <= 0.2)})")
    print("  (rlg's loop includes its controllers, touchdown detector and metrics; MuJoCo's "
          "engine figure has none of them, its loop figure runs them in Python)")
    for name, value in (
            (f"rlg {1000 * h:g} ms / MuJoCo engine alone", rtf_rlg / rtf_mj_engine),
            (f"rlg {1000 * h:g} ms / MuJoCo landing loop", rtf_rlg / rtf_mj_loop),
            ("rlg 1 ms / MuJoCo engine alone (same step)", rtf_1ms / rtf_mj_engine),
            ("rlg 1 ms / MuJoCo landing loop (same step)", rtf_1ms / rtf_mj_loop)):
        print(f"  ratio {name:43s}: {value:5.2f}  (target >= {TARGET_RATIO:g}: "
              f"{verdict(value >= TARGET_RATIO)})")
    print(f"  rlg, emulated MPU-6050 + Kalman filter in the loop (`rlg sim` default): "
          f"{imu['wall_s']:.3f} s -> {rtf_imu:6.1f}x  (target >= {TARGET_IMU_RTF:g}x: "
          f"{verdict(rtf_imu >= TARGET_IMU_RTF)})")

    parts = imu_parts
    per = 1e6 / parts["samples"]
    compiled = rlg["wall_s"]  # the same periods on the true roll, entered once
    print(f"  where the IMU landing goes ({parts['samples']} samples, {parts['total']:.3f} s "
          "timed in place, per sample):")
    for name, value in (
            ("emulated MPU-6050 (motion, filtering, registers)", parts["emulator"]),
            ("the driver's block read and decoding", parts["driver"]),
            ("tilt filter (filterpy predict + update)", parts["filter"]),
            ("the plant's motion at the IMU", parts["motion"]),
            ("compiled periods (as on the true roll)", compiled),
            ("entering the compiled loop (numba's argument checks)", parts["loop"] - compiled)):
        print(f"    {name:54s} {value * per:6.1f} us")
    other = parts["total"] - sum(parts[k] for k in ("emulator", "driver", "filter", "motion",
                                                    "loop"))
    print(f"    {'the sensor wrapper and the rest':54s} {other * per:6.1f} us")

    print()
    wall = proc["wall_s"]
    pr = proc["probe"]
    print(f"`rlg sim --json`, whole process, warm: {wall:.3f} s wall, its own loop "
          f"{proc['summary']['wall_s']:.3f} s (target <= {TARGET_PROCESS_S:g} s: "
          f"{verdict(wall <= TARGET_PROCESS_S)})")
    print(f"  where it goes (a probe process doing the same steps with a clock, "
          f"{proc['probe_wall_s']:.3f} s in all):")
    parts = [("interpreter start (`python -c pass`)", proc["interpreter_s"]),
             ("import numpy", pr["numpy_s"]),
             ("import filterpy.kalman (pulls in scipy)", pr["filterpy_s"]),
             ("import numba", pr["numba_s"]),
             ("import rlg (cli, rlg_sim, the IMU chain)", pr["rlg_s"]),
             ("parameter file", pr["params_s"]),
             ("emulated IMU set-up with gyro calibration", pr["imu_setup_s"]),
             ("numba kernels from the cache (1 ms landing)", pr["kernels_s"]),
             (f"the landing (its loop {pr['landing_loop_s']:.3f} s)", pr["landing_s"]),
             ("summary to JSON", pr["summary_s"])]
    for name, value in parts:
        print(f"    {name:46s} {value:6.3f} s")
    rest = proc["probe_wall_s"] - sum(v for _, v in parts)
    print(f"    {'exit and the rest':46s} {rest:6.3f} s")
    print()
    mj_steps_s = mj_loop["steps"] / mj_engine_wall
    for size, batch in zip(sizes, batches, strict=True):
        print(f"batch of {size} landings, one core, true roll: {batch['wall_s']:.2f} s -> "
              f"{batch['rate']:.3g} landing-steps/s at {1000 * h:g} ms (target >= "
              f"{TARGET_BATCH:.2g}: {verdict(batch['rate'] >= TARGET_BATCH)}); per simulated "
              f"second {batch['rate'] * h / MUJOCO_DT / mj_steps_s:.1f}x MuJoCo's engine "
              "alone on one landing")
    print()
    s = rlg["summary"]
    print("same gear? (sanity check: rlg true roll vs the MJCF landing loop)")
    rows = [("touchdown_s", s["touchdown_s"], mj_loop["touchdown_s"], "{:.3f}"),
            ("first_contact", s["first_contact"], mj_loop["first_contact"], "{}"),
            ("final_roll_deg", s["final_roll_deg"], mj_loop["final_roll_deg"], "{:.2f}"),
            ("max_abs_roll_deg", s["max_abs_roll_deg"], mj_loop["max_abs_roll_deg"], "{:.2f}"),
            ("peak_joint_torque_nm", s["peak_joint_torque_nm"],
             mj_loop["peak_joint_torque_nm"], "{:.2f}")]
    print(f"  {'':22s} {'rlg':>8s} {'MuJoCo':>8s}")
    for name, a, b, fmt in rows:
        print(f"  {name:22s} {fmt.format(a):>8s} {fmt.format(b):>8s}")
    agree = (abs(s["touchdown_s"] - mj_loop["touchdown_s"]) <= 0.02
             and s["first_contact"] == mj_loop["first_contact"]
             and abs(s["final_roll_deg"] - mj_loop["final_roll_deg"]) <= 1.0)
    print("  (max roll and peak torque differ by the contact models: see the docstring)")
    print("  touchdown within 20 ms, same first foot, final roll within 1 degree: " + (
        "yes, roughly the same gear" if agree else "NO: the models differ more than expected"))


if __name__ == "__main__":
    main()
