"""The landing gear's physics: two Lagrange legs on a Newton-Euler base, with ground contact.

Frames and signs
- World: x horizontal to the right, y up (planar vectors as complex numbers x + i y).
- Base: a rigid link of length D with the CoM at its centre (paper Section II-B); hips at
  base-frame x = -D/2 (left leg, index 0) and +D/2 (right leg, index 1). `roll` is the
  paper's inclination, positive clockwise in the figure, i.e. right side down. Seen from
  behind the helicopter this is REP 103 roll about the forward axis. A base-frame vector b
  is r = b exp(-i roll) in the world.
- Legs: each in its own hip frame with eq. 7-8's convention (rlg_sim.model.leg). The right leg is
  the mirror image of the left (its hip-frame x points to world -x, so both knees point
  outward): base-frame vector = (s x, y) with s = +1 (left), -1 (right).

Coupling (where the legs' mass is and is not coupled to the base)
- Base translation uses the whole system mass m (legs included, as the paper's m = 3 kg
  does) under thrust, gravity and the foot forces; base rotation uses I = 0.08 kg m^2.
  The legs' own accelerations relative to the base do not act back on the base (the
  paper's "mass of the legs is negligible" point-mass model).
- Each leg's joint dynamics M qdd + C qd + G = tau + J^T F are integrated in its hip frame
  with the foot force F and the apparent gravity g - a_base of the accelerating base,
  expressed in the hip frame (so a tilted or decelerating base loads the joints). The
  base's angular rate and acceleration terms on the legs (below 0.03 m/s^2 here) are left out.
- Foot forces act on the legs (through J^T F) and, equal and undiminished, on the base at
  the foot position (the legs transmit them as massless links would).
- That is base.dynamics point_mass, the paper's model and the default. With multibody the
  base (x, y, roll) and the four joints are one Lagrange system instead
  (rlg_sim.model.multibody): the legs' point masses are where the masses are, the base body
  keeps the rest of m and I, and the legs' reactions act on the base. The contact, the
  servos' law, the wind and the integration below are the same.

Numerics
- Semi-implicit (symplectic) Euler with a fixed step h.
- The joint servos (paper's joint PID, Table 2) are modelled as the AX-18A's internal
  position loop: their P and D terms act within every physics step and are integrated
  implicitly (backward Euler on q and qd in tau = Kp (q_ref - q) + Kd (qd_ref - qd) + tau_i),
  which
  is unconditionally stable for the knee's tiny inertia (explicit Kd at 1 ms has its pole at
  Kd / M22 = 2.7e3 rad/s and diverges). The reference q_ref and the integral torque tau_i
  come from the controller at its own rate. Torques saturate at the motor limit: each leg's
  two joints are solved exactly for tau = clip(u - D qdd) (servo_solve: an active set over
  the two joints, so that a joint held at the limit never drags the other one along).
- Contact and friction forces are explicit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.model.ax18a import AxServos, joint_drive, settings_from_registers
from rlg_sim.model.conditions import Conditions
from rlg_sim.model.contact import contact_point
from rlg_sim.model.leg import foot_point, inverse_kinematics
from rlg_sim.model.multibody import coupled_step, model_terms
from rlg_sim.model.plant_arrays import (
    MIRROR,
    ContactState,
    GroundModel,
    ModelConstants,
    PlantState,
    TerrainArrays,
    WindArrays,
)
from rlg_sim.model.terrain import Terrain, ground_point, terrain_from_params
from rlg_sim.params.params import Params, mass_split


class Plant:
    """Batched landing-gear physics; `step()` advances every batch entry by h seconds.

    conditions: per-entry descent rate, friction and wind (default: the parameter file's,
    for every entry). `time` [s] counts the simulated time; the deck and the wind use it.
    `model` holds the constants of the dynamics (ModelConstants: links, masses, mass matrix,
    servo gains and torque limit).
    """

    def __init__(self, params: Params, terrain: Terrain | None = None, batch: int = 1,
                 conditions: Conditions | None = None,
                 servo_calibration: tuple[NDArray, NDArray] | None = None) -> None:
        """servo_calibration: (zero offsets [rad], directions) per joint (4,) each, joint =
        direction (servo - offset), for the AX-18A model's tick grid (servo_bridge's
        calibration); default: params.servo_calibration, or without one each servo centred
        on the descent posture, the right leg's servos mirrored (as config/prototype.yaml
        mounts them)."""
        self.params = params
        if servo_calibration is None:
            servo_calibration = params.servo_calibration
        if terrain is None:
            terrain = terrain_from_params(params.terrain, batch)
        self.terrain = terrain
        if self.terrain.batch != batch:
            raise ValueError(f"terrain has batch {self.terrain.batch}, plant batch {batch}")
        if conditions is None:
            conditions = Conditions.from_params(params, batch)
        conditions.validate()
        if conditions.batch != batch:
            raise ValueError(f"conditions have batch {conditions.batch}, plant batch {batch}")
        self.conditions = conditions
        self.time = 0.0
        c = conditions
        self._has_wind = bool(np.any(c.wind_force != 0) or np.any(c.wind_moment != 0)
                              or np.any(c.gust_force != 0) or np.any(c.gust_moment != 0))
        self._wind = WindArrays(self._has_wind, c.wind_force, c.wind_moment, c.gust_force,
                                c.gust_moment, c.gust_start, c.gust_duration)
        g = params.ground
        self._ground = GroundModel(c.ground_k.reshape(-1, 1).copy(),
                                   c.ground_b.reshape(-1, 1).copy(), c.mu_s.reshape(-1, 1).copy(),
                                   c.mu_d.reshape(-1, 1).copy(), g.k_t, g.b_t)
        t = terrain
        self._terrain = TerrainArrays(
            t.z0, t.step_x, t.step_height, t.to_ground, t.to_world, t.has_rough, t.has_deck,
            t.rough_amp, t.rough_k, t.rough_phase, t.deck_roll_amp, t.deck_roll_omega,
            t.deck_heave_amp, t.deck_heave_omega, t.deck_depth)
        leg, base = params.leg, params.base
        m1, m2, L1, L2 = leg.m1, leg.m2, leg.L1, leg.L2
        self._hip = np.array([-base.length / 2, base.length / 2], dtype=complex)
        pid = params.joint_pid
        multibody = base.dynamics == "multibody"
        body_mass, body_inertia = base.mass, base.inertia
        if multibody:
            body_mass, body_inertia, _ = mass_split(params)
        self.model = ModelConstants(
            L1, L2, m1, m2, leg.g, base.mass, base.inertia,
            Ma=(m1 + m2) * L1 * L1 + m2 * L2 * L2 + leg.armature, Mc=m2 * L1 * L2,
            Md=m2 * L2 * L2, Me=m2 * L2 * L2 + leg.armature,
            kp=pid.kp, kd=pid.kd, tmax=pid.max_torque, hip=self._hip, multibody=multibody,
            body_mass=body_mass, body_inertia=body_inertia)
        self.state = self.initial_state(batch)
        if servo_calibration is None:
            direction = np.array([1.0, 1.0, -1.0, -1.0])
            offset = -direction * np.tile(self.posture_angles(), 2)
        else:
            offset, direction = (np.asarray(a, dtype=float).reshape(4)
                                 for a in servo_calibration)
        sv = params.servo
        #: the AX-18A servos (rlg_sim.model.ax18a), idle unless servo.model is ax18a
        self.servos = AxServos(settings_from_registers(
            cw_margin=sv.cw_compliance_margin, ccw_margin=sv.ccw_compliance_margin,
            cw_slope=sv.cw_compliance_slope, ccw_slope=sv.ccw_compliance_slope,
            punch=sv.punch, max_torque=sv.max_torque, supply_v=sv.supply_v,
            stall_torque_nm=sv.stall_torque_nm, no_load_speed_rad_s=sv.no_load_speed_rad_s,
            friction_nm=sv.friction_nm, viscous_nm_s=sv.viscous_nm_s,
            overload_s=sv.overload_s, alarm_shutdown=sv.alarm_shutdown, offset=offset,
            direction=direction), self.state.q, on=sv.model == "ax18a",
            slope=np.stack([self.conditions.slope_cw, self.conditions.slope_ccw], axis=1))

    # -- set-up -------------------------------------------------------------------------
    def posture_angles(self) -> NDArray:
        """Joint angles (2,) [rad] of the descent posture (config `posture`)."""
        t1, t2 = inverse_kinematics(self.params.foot_x, self.params.foot_y, self.params.leg)
        return np.array([float(t1), float(t2)])

    def initial_state(self, batch: int) -> PlantState:
        """The gear in its descent posture, level, start_height above the ground at x = 0."""
        sc = self.params.scenario
        q0 = np.broadcast_to(self.posture_angles(), (batch, 2, 2)).copy()
        ground0 = self.terrain.height(np.zeros((batch, 2))).mean(axis=1)
        self.time = 0.0
        state = PlantState(
            q=q0,
            qd=np.zeros((batch, 2, 2)),
            pos=1j * (ground0 + sc.start_height),
            vel=-1j * self.conditions.descent_rate,
            acc=np.zeros(batch, dtype=complex),
            roll=np.zeros(batch),
            roll_rate=np.zeros(batch),
            tau=np.zeros((batch, 2, 2)),
            normal=np.zeros((batch, 2)),
            friction=np.zeros((batch, 2)),
            foot=np.zeros((batch, 2), dtype=complex),
            contact=ContactState.zeros(batch),
        )
        self.state = state
        state.foot[...] = self.kinematics(state)[0]
        return state

    # -- kinematics ---------------------------------------------------------------------
    def kinematics(self, s: PlantState) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """Foot positions and velocities in the world, plus terms the dynamics reuse.

        Returns (foot_pos, foot_vel, r, f, k2): world foot position and velocity (B, 2)
        complex; r the CoM-to-foot vector (world); f the hip-to-foot vector and k2 the
        knee-to-foot vector in each hip frame (eq. 7-8 as f = L1 e^{-i t1} + L2 e^{-i t12}).
        """
        return foot_kinematics(s.q, s.qd, s.pos, s.vel, s.roll, s.roll_rate, self._hip,
                               self.params.leg.L1, self.params.leg.L2)

    # -- dynamics -----------------------------------------------------------------------
    def step(
        self, h: float, q_ref: NDArray, qd_ref: NDArray, tau_i: NDArray, thrust: NDArray
    ) -> None:
        """Advance the state by h [s].

        q_ref, qd_ref: joint references [rad] and their rates [rad/s], (B, 2, 2); tau_i:
        integral torque of the joint controllers [N m], (B, 2, 2); thrust: vertical rotor
        force on the base [N], (B,).
        """
        physics_step(h, q_ref, qd_ref, tau_i, thrust, self.state, *self.structures(),
                     self.time, self.servos.loop_state())
        self.time += h

    # -- derived quantities -------------------------------------------------------------
    def structures(self) -> tuple[ModelConstants, GroundModel, TerrainArrays, WindArrays]:
        """What physics_step reads besides the state: the model's constants, the ground, the
        terrain and the wind, as the compiled structures (model, ground, terrain, wind)."""
        return self.model, self._ground, self._terrain, self._wind

    def imu_motion(self) -> tuple[NDArray, NDArray]:
        """What an IMU at the base's CoM senses, in REP 103 body axes (x forward, y left, z up).

        Returns (specific force [m/s^2], angular rate [rad/s]), each (B, 3): the specific
        force is a - g_vec (+g along z at rest), the angular rate is the roll rate about x.
        The planar model has no forward motion, pitch or yaw: those components are zero.
        """
        s = self.state
        force = np.zeros((s.batch, 3))
        rate = np.zeros((s.batch, 3))
        _imu_motion(s.acc, s.roll, s.roll_rate, self.params.leg.g, force, rate)
        return force, rate


# -- compiled kernels (numba): scalar code per entry and foot, no temporary arrays -----------
@njit(cache=True)
def _imu_motion(acc, roll, roll_rate, g, force, rate):  # pragma: no cover - compiled
    """Plant.imu_motion into force and rate (B, 3): compiled, as the IMU asks every sample."""
    for i in range(acc.shape[0]):
        f = acc[i] + 1j * g  # specific force in the world, complex
        c, sn = math.cos(roll[i]), math.sin(roll[i])
        force[i, 1] = -f.real * c + f.imag * sn  # body y (left) = (-cos roll, sin roll)
        force[i, 2] = f.real * sn + f.imag * c  # body z (up) = (sin roll, cos roll)
        rate[i, 0] = roll_rate[i]


@njit(cache=True)
def foot_kinematics(q, qd, pos, vel, roll, roll_rate, hip, L1, L2):  # pragma: no cover
    """See Plant.kinematics (foot_point for every entry and leg)."""
    shape = (q.shape[0], 2)
    foot_pos = np.empty(shape, dtype=np.complex128)
    foot_vel = np.empty(shape, dtype=np.complex128)
    r = np.empty(shape, dtype=np.complex128)
    f = np.empty(shape, dtype=np.complex128)
    k2 = np.empty(shape, dtype=np.complex128)
    for i in range(q.shape[0]):
        rot = complex(math.cos(roll[i]), -math.sin(roll[i]))
        for leg in range(2):
            foot_pos[i, leg], foot_vel[i, leg], r[i, leg], f[i, leg], k2[i, leg], _ = foot_point(
                q[i, leg, 0], q[i, leg, 1], qd[i, leg, 0], qd[i, leg, 1], pos[i], vel[i], rot,
                roll_rate[i], hip[leg], MIRROR[leg], L1, L2)
    return foot_pos, foot_vel, r, f, k2


@njit(cache=True, inline="always")
def joint_inputs(h, q_ref, qd_ref, tau_i, s, mo, ax, i, leg):  # pragma: no cover - compiled
    """The servos of one leg for a physics step: (u1, u2, D1, D2, tmax), the torque law
    tau_j = clip(u_j - D_j qdd_j, -tmax, tmax) that the step solves implicitly (servo_solve).

    The paper's PID (ax None): u = Kp (q_ref - q - h qd) + Kd (qd_ref - qd) + tau_i,
    D = Kd h + Kp h^2, the motor limit. The AX-18A (rlg_sim.model.ax18a.joint_drive): the
    compliance law's duty through the motor on the quantised position, its back-EMF
    implicit, no clip (the duty is limited already); it stores the duties in ax.duty.
    """
    q1, q2 = s.q[i, leg, 0], s.q[i, leg, 1]
    w1, w2 = s.qd[i, leg, 0], s.qd[i, leg, 1]
    if ax is not None:
        st = ax.settings
        cw, ccw = ax.slope[i, 0], ax.slope[i, 1]
        u1, D1, ax.duty[i, leg, 0] = joint_drive(q1, w1, ax.goal[i, leg, 0],
                                                 not ax.shutdown[i, leg, 0], 2 * leg, st, h,
                                                 cw, ccw)
        u2, D2, ax.duty[i, leg, 1] = joint_drive(q2, w2, ax.goal[i, leg, 1],
                                                 not ax.shutdown[i, leg, 1], 2 * leg + 1, st,
                                                 h, cw, ccw)
        return u1, u2, D1, D2, math.inf
    D = mo.kd * h + mo.kp * h * h
    u1 = mo.kp * (q_ref[i, leg, 0] - q1 - h * w1) + mo.kd * (qd_ref[i, leg, 0] - w1) + tau_i[
        i, leg, 0]
    u2 = mo.kp * (q_ref[i, leg, 1] - q2 - h * w2) + mo.kd * (qd_ref[i, leg, 1] - w2) + tau_i[
        i, leg, 1]
    return u1, u2, D, D, mo.tmax


@njit(cache=True)
def wind_load(wind, t, i):  # pragma: no cover - compiled
    """The wind on entry i at time t [s]: (force [N] along +x at the base's centre, moment
    [N m] clockwise), the steady part plus a (1 - cos) gust; zero when wind.on is False."""
    if not wind.on:
        return 0.0, 0.0
    since = t - wind.gust_start[i]
    dur = wind.gust_duration[i]
    shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * since / dur)) if (
        0.0 <= since <= dur) else 0.0
    return (wind.force[i] + wind.gust_force[i] * shape,
            wind.moment[i] + wind.gust_moment[i] * shape)


@njit(cache=True, inline="always")
def physics_step(h, q_ref, qd_ref, tau_i, thrust, s, mo, gr, tr, wind,
                 t, ax, n=1):  # pragma: no cover - compiled
    """n physics steps of h [s] (Plant.step: one); updates the arrays of the state in place.

    s: PlantState; mo: ModelConstants; gr: GroundModel; tr: TerrainArrays; wind:
    WindArrays; t: time [s] at the first step's start (the deck and the gust use it); ax:
    rlg_sim.model.ax18a.AxLoop, or None for the PID (see joint_inputs).
    Entry by entry, foot by foot, in scalars: the same equations as the module docstring's.
    Each step takes both feet's contact (foot_contact), then either each leg on its own
    (leg_step) and the point-mass base (base_step), or, with model.multibody, base and legs
    as one system (coupled_base_step) on the same contact, servos, wind and integration.
    """
    # n steps in one call: the compiled loop's substeps of a control period. (Inlined
    # there, each call binds the structures' ~46 arrays anew, an atomic reference
    # increment and decrement each: once per period is half the count of once per step.)
    for _ in range(n):
        step_cols = tr.step_x.shape[1]
        for i in range(s.q.shape[0]):
            rot = complex(math.cos(s.roll[i]), -math.sin(s.roll[i]))  # e^{-i roll}
            unrot = rot.conjugate()
            # Apparent gravity in the base frame (the base's acceleration of the last step).
            gb = (-1j * mo.g - s.acc[i]) * unrot
            total = 0j
            moment_ccw = 0.0
            # Leg by leg: each foot's force acts on its own leg's joints and, summed, on the
            # base; the base moves after both (no leg sees the other's update).
            for leg in range(2):
                force, r, fl, kl, e2 = foot_contact(s, mo, gr, tr, t, i, leg, rot, step_cols)
                total += force
                moment_ccw += (r.conjugate() * force).imag  # r_x F_y - r_y F_x
                if mo.multibody:  # both feet first, then the coupled system at once (below)
                    if leg == 0:
                        f0, fl0, kl0, e20 = force, fl, kl, e2
                    else:
                        f1, fl1, kl1, e21 = force, fl, kl, e2
                    continue
                leg_step(h, q_ref, qd_ref, tau_i, s, mo, ax, i, leg, force, unrot, gb, fl, kl,
                         e2)
            if mo.multibody:
                coupled_base_step(h, q_ref, qd_ref, tau_i, thrust, s, mo, wind, t, ax, i, rot,
                                  f0, fl0, kl0, e20, f1, fl1, kl1, e21)
            else:
                base_step(h, thrust, s, mo, wind, t, i, total, moment_ccw)
        t += h


@njit(cache=True, inline="always")
def foot_contact(s, mo, gr, tr, t, i, leg, rot, step_cols):  # pragma: no cover - compiled
    """One foot's ground contact (eq. 15-24) in entry i's step at t [s], rot = e^{-i roll}:
    the foot from the joints, the ground under it, the spring-damper normal force and the
    stick-slip friction in ground coordinates (written to s.normal, s.friction, s.foot and
    the contact state), back to the world. Returns (world force [N] complex, CoM-to-foot r
    (world), hip-to-foot fl and knee-to-foot kl (hip frame), e^{-i q2}): foot_point's."""
    c = s.contact
    foot, fvel, r, fl, kl, e2 = foot_point(
        s.q[i, leg, 0], s.q[i, leg, 1], s.qd[i, leg, 0], s.qd[i, leg, 1], s.pos[i],
        s.vel[i], rot, s.roll_rate[i], mo.hip[leg], MIRROR[leg], mo.L1, mo.L2)
    col = leg if step_cols > 1 else 0
    line = tr.z0[i, leg] + tr.step_height[i, col] * (foot.real > tr.step_x[i, col])
    w, vw, to_world = ground_point(
        foot, fvel, t, line, tr.to_ground[i, leg], tr.to_world[i, leg], tr.has_rough,
        tr.rough_amp, tr.rough_k, tr.rough_phase, i, tr.has_deck,
        tr.deck_roll_amp[i, 0], tr.deck_roll_omega[i, 0], tr.deck_heave_amp[i, 0],
        tr.deck_heave_omega[i, 0], tr.deck_depth[i, 0])
    (fn, ff, _, c.anchor[i, leg], c.anchored[i, leg], c.ever[i, leg],
     c.first_anchor[i, leg], c.slip_path[i, leg]) = contact_point(
        w.real, w.imag, vw.real, vw.imag, c.anchor[i, leg], c.anchored[i, leg],
        c.ever[i, leg], c.first_anchor[i, leg], c.slip_path[i, leg], gr.k[i, 0],
        gr.b[i, 0], gr.mu_s[i, 0], gr.mu_d[i, 0], gr.k_t, gr.b_t)
    force = complex(ff, fn) * to_world
    s.normal[i, leg] = fn
    s.friction[i, leg] = ff
    s.foot[i, leg] = foot
    return force, r, fl, kl, e2


@njit(cache=True, inline="always")
def leg_step(h, q_ref, qd_ref, tau_i, s, mo, ax, i, leg, force, unrot, gb, fl, kl,
             e2):  # pragma: no cover - compiled
    """One leg of the point-mass model over h [s]: its joint dynamics in its hip frame under
    the foot force [N] (world, complex) and the apparent gravity gb (base frame), with the
    servos implicit and saturated (joint_inputs, servo_solve), semi-implicit Euler."""
    mirror = MIRROR[leg]
    m1, m2 = mo.m1, mo.m2
    # The leg: foot force and apparent gravity, rotated then mirrored into its hip
    # frame. Generalised forces of foot force and gravity: Q_j = sum_i
    # Re(conj(dp_i/dq_j) F_i), with dp/dtheta1 = -i p (hip to point) and
    # dp/dtheta2 = -i k2 (knee to foot).
    fb = force * unrot
    force_leg = complex(mirror * fb.real, fb.imag)
    grav_leg = complex(mirror * gb.real, gb.imag)
    load = force_leg + m2 * grav_leg
    q1 = -(fl.conjugate() * load + m1 * (fl - kl).conjugate() * grav_leg).imag
    q2 = -(kl.conjugate() * load).imag
    w1, w2 = s.qd[i, leg, 0], s.qd[i, leg, 1]
    # cos and sin of the knee angle from the kinematics' e^{-i q2} (the same numbers)
    c2 = e2.real
    hcor = mo.Mc * -e2.imag
    # Joint servos, implicit in q and qd: tau = u - D qdd, saturated at tmax
    # (joint_inputs); servo_solve solves the leg exactly (see there).
    u1, u2, D1, D2, tmax = joint_inputs(h, q_ref, qd_ref, tau_i, s, mo, ax, i, leg)
    a1, a2, s.tau[i, leg, 0], s.tau[i, leg, 1] = servo_solve(
        mo.Ma + 2.0 * mo.Mc * c2, mo.Md + mo.Mc * c2, mo.Me, D1, D2, u1, u2,
        q1 + hcor * w2 * (2.0 * w1 + w2), q2 - hcor * w1 * w1, tmax)
    # Semi-implicit Euler.
    s.qd[i, leg, 0] = w1 + h * a1
    s.qd[i, leg, 1] = w2 + h * a2
    s.q[i, leg, 0] += h * s.qd[i, leg, 0]
    s.q[i, leg, 1] += h * s.qd[i, leg, 1]


@njit(cache=True, inline="always")
def base_step(h, thrust, s, mo, wind, t, i, total, moment_ccw):  # pragma: no cover - compiled
    """The point-mass base over h [s], Newton-Euler (eq. 11-13 with the moment r x F of
    every foot force): total [N] the feet's force (world, complex), moment_ccw [N m] their
    moment about the CoM, the thrust (B,) [N] up, the wind; semi-implicit Euler."""
    a_base = (total + 1j * (thrust[i] - mo.mass * mo.g)) / mo.mass
    roll_acc = -moment_ccw / mo.inertia
    if wind.on:
        # Steady part plus a (1 - cos) gust; lateral force at the CoM, moment clockwise.
        wf, wm = wind_load(wind, t, i)
        a_base = a_base + wf / mo.mass
        roll_acc = roll_acc + wm / mo.inertia
    s.vel[i] += h * a_base
    s.pos[i] += h * s.vel[i]
    s.roll_rate[i] += h * roll_acc
    s.roll[i] += h * s.roll_rate[i]
    s.acc[i] = a_base


@njit(cache=True, inline="always")
def coupled_base_step(h, q_ref, qd_ref, tau_i, thrust, s, mo, wind, t, ax, i, rot, f0, fl0,
                      kl0, e20, f1, fl1, kl1, e21):  # pragma: no cover - compiled
    """Base and legs as one Lagrange system over h [s] (base.dynamics multibody,
    rlg_sim.model.multibody.coupled_step) under both feet's forces (f0, f1, world) and
    foot_point's (fl, kl, e2) of each leg, the servos and the wind; semi-implicit Euler."""
    u1, u2, D1, D2, tmax = joint_inputs(h, q_ref, qd_ref, tau_i, s, mo, ax, i, 0)
    u3, u4, D3, D4, _ = joint_inputs(h, q_ref, qd_ref, tau_i, s, mo, ax, i, 1)
    wf, wm = wind_load(wind, t, i) if wind.on else (0.0, 0.0)
    k, hip0, hip1 = model_terms(mo)
    a, (s.tau[i, 0, 0], s.tau[i, 0, 1], s.tau[i, 1, 0], s.tau[i, 1, 1]) = coupled_step(
        k, hip0, hip1, rot, s.roll_rate[i],
        (s.qd[i, 0, 0], s.qd[i, 0, 1], s.qd[i, 1, 0], s.qd[i, 1, 1]),
        f0, fl0, kl0, e20, f1, fl1, kl1, e21, (u1, u2, u3, u4), (D1, D2, D3, D4),
        tmax, thrust[i], wf, wm)
    # Semi-implicit Euler, as base_step's; acc is the base's centre's.
    a_base = complex(a[0], a[1])
    s.vel[i] += h * a_base
    s.pos[i] += h * s.vel[i]
    s.roll_rate[i] += h * a[2]
    s.roll[i] += h * s.roll_rate[i]
    s.acc[i] = a_base
    for leg in range(2):
        for j in range(2):
            s.qd[i, leg, j] += h * a[3 + 2 * leg + j]
            s.q[i, leg, j] += h * s.qd[i, leg, j]


# -- the joint servos' torque limit: an exact solve of one leg's two joints ------------------
#: Relative tolerance of the torque limit test (rounding of a torque exactly at the limit).
_LIMIT_TOL = 1e-12


@njit(cache=True)
def servo_solve(M11, M12, M22, D1, D2, u1, u2, r1, r2, tmax):  # pragma: no cover - compiled
    """Joint accelerations and servo torques of one leg: (a1, a2, tau1, tau2).

    Solves M a = r + tau with tau_j = clip(u_j - D_j a_j, -tmax, tmax): the servo's law,
    implicit in the step (u its explicit part, D_j = Kd h + Kp h^2 for the PID, the
    back-EMF's h c for the AX-18A), saturated at the motor limit (inf: never); r the other
    generalised forces. The solution is unique: M a - r - tau(a) is strictly monotone in a
    (M is positive definite, each -tau_j(a_j) is non-decreasing). The limit's active set
    takes one D for both joints (D1; the PID's are equal): a model with a limit and
    unequal D is not one this package has.

    Why an active set: holding every joint that the unsaturated solve puts over the limit
    also held, at the knee's saturation, a hip that needs a fraction of the limit once the
    knee is held; held, the hip lost its implicit damping and chattered between +-tmax, and
    the landing depended on the step. The order below gives the exact solution in at most
    four 2x2 solves (the common case, both within the limit, in one).
    """
    # Both joints implicit.
    A11 = M11 + D1
    A22 = M22 + D2
    det = A11 * A22 - M12 * M12
    b1 = u1 + r1
    b2 = u2 + r2
    a1 = (A22 * b1 - M12 * b2) / det
    a2 = (A11 * b2 - M12 * b1) / det
    tau1 = u1 - D1 * a1
    tau2 = u2 - D2 * a2
    lim = tmax * (1.0 + _LIMIT_TOL)
    if abs(tau1) <= lim and abs(tau2) <= lim:
        return a1, a2, tau1, tau2
    D = D1
    # Hold the most violated joint at the limit first (any violated joint would do).
    if abs(tau1) >= abs(tau2):
        return _hold_first(M11, M12, M22, D, u1, u2, r1, r2, math.copysign(tmax, tau1), tmax)
    a2, a1, tau2, tau1 = _hold_first(M22, M12, M11, D, u2, u1, r2, r1,
                                     math.copysign(tmax, tau2), tmax)
    return a1, a2, tau1, tau2


@njit(cache=True)
def _hold_first(Mjj, Mjk, Mkk, D, uj, uk, rj, rk, cj, tmax):  # pragma: no cover - compiled
    """servo_solve once joint j, over the limit with both joints implicit, is held at cj.

    Returns (aj, ak, tau_j, tau_k). With tau_j fixed, each joint's PD torque
    w(t) = u - D a(t) falls with its own torque t (slope -D (M^-1)_jj), so:
    1. j held, k implicit: j still pushes past the limit (its reduced 1-D problem has the
       Schur complement for mass); done unless k is over the limit.
    2. k held too at ck: k pushes past its limit (same argument, j fixed); done if j's PD
       torque u_j - D a_j is still beyond cj (k's held torque can pull it back through the
       coupling M12).
    3. Otherwise j is released: implicit against k held, clipped if it goes past the other
       limit; k then still pushes past ck (its margin, (1 + D (M^-1)_kk) times its excess in
       step 1, exceeds the shift D^2 (M^-1)_jk^2 / (1 + D (M^-1)_jj) times that excess).
    """
    lim = tmax * (1.0 + _LIMIT_TOL)
    # 1. j held at cj, k implicit with the held torque as a known input.
    Akk = Mkk + D
    det = Mjj * Akk - Mjk * Mjk
    bj = rj + cj
    bk = rk + uk
    aj = (Akk * bj - Mjk * bk) / det
    ak = (Mjj * bk - Mjk * bj) / det
    tk = uk - D * ak
    if abs(tk) <= lim:
        return aj, ak, cj, tk
    # 2. Both held.
    ck = math.copysign(tmax, tk)
    det = Mjj * Mkk - Mjk * Mjk
    bk = rk + ck
    aj = (Mkk * bj - Mjk * bk) / det
    ak = (Mjj * bk - Mjk * bj) / det
    if (uj - D * aj) * cj >= tmax * tmax:
        return aj, ak, cj, ck
    # 3. j released, k held.
    Ajj = Mjj + D
    det = Ajj * Mkk - Mjk * Mjk
    bj = rj + uj
    aj = (Mkk * bj - Mjk * bk) / det
    ak = (Ajj * bk - Mjk * bj) / det
    tj = uj - D * aj
    if abs(tj) > lim:
        tj = math.copysign(tmax, tj)
        det = Mjj * Mkk - Mjk * Mjk
        bj = rj + tj
        aj = (Mkk * bj - Mjk * bk) / det
        ak = (Mjj * bk - Mjk * bj) / det
    return aj, ak, tj, ck
