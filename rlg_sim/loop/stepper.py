"""The landing's closed loop, one control period at a time, without ROS.

A control period (default 1 ms) is two calls:

- `control(roll)`: the controller's half: touchdown detection from the joint efforts, the
  level law once touchdown is detected, and its foot targets turned into joint references
  (q_ref) by the inverse kinematics (every period; with a sampled roll, once per sample,
  as the level_controller node runs it: `law_dt`);
- `advance(q_ref)`: the gear's half: the joint servos' integrators and reference rate, the
  rotor thrust, `physics_substeps` plant steps, and the streaming metrics on the state at
  the end of the period (and a row of the series, when recording).

`run_landing` calls both every period. The node graph's `sim_plant` calls only `advance`,
with the references the level_controller node commanded: there the detector and the level
law run in their own nodes. `finish()` gives the metrics. Arrays have a leading batch axis B.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from rlg_sim.loop.compiled_loop import enter, new_loop_state
from rlg_sim.loop.control import control_period
from rlg_sim.loop.metrics import LandingMetrics, leg_vertical_length
from rlg_sim.model.conditions import Conditions
from rlg_sim.model.controllers import JointPid, LevelController, ThrustController
from rlg_sim.model.leg import bias_forces
from rlg_sim.model.plant import Plant
from rlg_sim.model.terrain import Terrain
from rlg_sim.model.touchdown import TouchdownDetector
from rlg_sim.params.params import Params


def holding_torque(plant: Plant) -> NDArray:
    """Joint torques [N m] that hold the legs' own weight in the current posture, (B, 2, 2).

    Used to start the joint integrators as if the gear had been hovering in that posture.
    """
    s = plant.state
    g = plant.params.leg.g
    # Gravity in each hip frame (roll 0 at the start: straight down, mirror leaves y alone).
    return bias_forces(s.q, np.zeros_like(s.qd), plant.params.leg, gravity=(0.0, -g))


#: The recorded series, per control period: name -> (shape after (n, B), dtype). roll and
#: roll_measured (the controller's input) [rad], y_inc [m] the level law's height change,
#: lc_active (law on), lc_clamped (its output pinned or a foot target pulled into the reach),
#: q, q_ref [rad] and tau [N m] in joint order, effort [N m] what the servos report (tau for
#: the PID; the AX-18A's registers' torque), duty the AX-18A's signed PWM duty (servo frame,
#: 0 for the PID), normal and friction [N] per foot, base [m] the CoM as x + 1j y, thrust [N].
SERIES = {
    "roll": ((), float), "roll_measured": ((), float), "y_inc": ((), float),
    "lc_active": ((), bool), "lc_clamped": ((), bool), "q": ((4,), float),
    "q_ref": ((4,), float), "tau": ((4,), float), "effort": ((4,), float),
    "duty": ((4,), float), "normal": ((2,), float),
    "friction": ((2,), float), "base": ((), complex), "thrust": ((), float),
}


class LandingStepper:
    """One closed-loop landing (or a batch): plant, joint servos, detector, level law, thrust.

    The gear starts at the scenario's height in its descent posture, the joint integrators
    holding the legs' weight as if hovering. `t` [s] is the time of the present state (k
    control periods in). `plant`: a Plant already built (e.g. with its posture snapped to
    the servos' position grid); default Plant(params, terrain, batch, conditions).
    record: keep the series (SERIES, one row per period; `series()`), with room for that
    many periods to begin with (it grows as needed); 0: metrics only.
    """

    def __init__(self, params: Params, *, batch: int = 1, terrain: Terrain | None = None,
                 conditions: Conditions | None = None, plant: Plant | None = None,
                 record: int = 0) -> None:
        if conditions is None:
            conditions = (plant.conditions if plant is not None
                          else Conditions.from_params(params, batch))
        self.params = params
        self.batch = batch
        self.conditions = cd = conditions
        self.plant = plant if plant is not None else Plant(params, terrain=terrain, batch=batch,
                                                           conditions=conditions)
        s = self.plant.state
        self.dt = params.control_dt
        self.k = 0
        self.pid = JointPid(params.joint_pid, batch, q_ref0=s.q)
        self.pid.reset(holding_torque(self.plant))
        self.level = LevelController(params.level, batch, kp=cd.level_kp, ki=cd.level_ki,
                                     rate_gain=cd.rate_gain, load_gain=cd.load_gain,
                                     load_filter_s=cd.load_filter_s)
        self.detector = TouchdownDetector(params.touchdown, batch)
        self.thrust_ctl = ThrustController(params.scenario, params.base.mass, params.leg.g, batch,
                                           descent_rate=cd.descent_rate)
        self.metrics = LandingMetrics(params, batch)
        #: the descent posture [rad], (B, 2, 2): the references until the level law acts
        self.q_posture = s.q.copy()
        self.q_ref = self.q_posture.copy()
        self.reach_clamped = np.zeros((batch, 2), dtype=bool)
        self.roll_measured = s.roll
        self.y_inc = self.level.y_inc
        self.thrust = np.zeros(batch)
        #: the AX-18A servos of the plant (rlg_sim.model.ax18a; idle with servo.model pid)
        self.servos = self.plant.servos
        s.tau[...] = self.pid.tau_i  # what the servos report before the first step
        if self.servos.on:
            s.tau[...] = 0.0  # the AX law starts from its dead band, the goal where it is
            self.servos.goal[...] = s.q
        #: the compiled loop's LoopState and what it was built on (_loop_state)
        self._loop: tuple[tuple, Any] | None = None
        #: the measured roll [rad] and rate [rad/s] (B,) the LoopState holds over a run()
        self._held_roll, self._held_rate = np.zeros(batch), np.zeros(batch)
        self._series = {name: np.empty((record, batch, *shape), dtype=dtype)
                        for name, (shape, dtype) in SERIES.items()} if record else None

    @property
    def effort(self) -> NDArray:
        """What the servos report [N m], (B, 2, 2): the joint torques (PID), or the torque
        the AX-18A's load and speed registers stand for (servo_bridge's effort)."""
        return self.servos.effort if self.servos.on else self.plant.state.tau

    @property
    def t(self) -> float:
        """Time [s] of the present state: the start of the next control period."""
        return self.k * self.dt

    def control(self, roll: NDArray | None = None, roll_rate: NDArray | None = None,
                law_dt: float | None = None) -> NDArray:
        """The controller's half of the period: joint references [rad], (B, 2, 2).

        roll: the measured base roll [rad], (B,) (an estimate; its error against the true
        roll is measured), None: the plant's true roll; roll_rate [rad/s], (B,): the gyro's
        rate for the pi_rate_load law, None: the true rate. Detects touchdown from the
        efforts the servos report, switches the level law on at detected touchdown and,
        once it is on, turns its height change into joint references (clamped to the reach).
        law_dt [s]: None, the law steps every period by dt; otherwise the law answers
        sensor samples, as the level_controller node does (one command per IMU sample,
        held until the next): a period that brings a new sample steps it by law_dt (the
        time since the sample before), and 0 (no new sample) leaves the law and its
        references as they are (a touchdown detected then is answered at the next sample).
        """
        p, s, t = self.params, self.plant.state, self.k * self.dt
        if roll is None:
            roll = s.roll
        else:
            roll = np.ascontiguousarray(roll, dtype=float)
            self.metrics.estimate(t, roll, s.roll)
        self.roll_measured = roll
        rate = s.roll_rate if roll_rate is None else np.ascontiguousarray(roll_rate, dtype=float)
        effort = self.effort
        self._own_outputs()
        control_period(t, self.dt, self.dt if law_dt is None else law_dt, effort, roll, rate,
                       self.detector.loop_state(effort, self.dt),
                       self.level.loop_state(p.foot_x, p.foot_y, p.leg, self.q_ref,
                                             self.reach_clamped),
                       self.metrics.lc_trigger_t)
        self.y_inc = self.level.y_inc
        return self.q_ref

    def _own_outputs(self) -> None:
        """q_ref and reach_clamped as arrays of this stepper's own, which the control period
        writes in place (advance() may have been handed another q_ref)."""
        if not isinstance(self.q_ref, np.ndarray) or self.q_ref.dtype != float:
            self.q_ref = np.array(self.q_ref, dtype=float)
        if self.reach_clamped.dtype != bool:
            self.reach_clamped = np.array(self.reach_clamped, dtype=bool)

    def advance(self, q_ref: NDArray | None = None) -> None:
        """The gear's half of the period: servos, thrust, physics substeps, metrics.

        q_ref: joint references [rad], (B, 2, 2) (default: control()'s last, or the
        posture). The servos integrate toward them, the rotor's thrust follows eq. 14 and is
        released once a foot touches, the plant steps `physics_substeps` times, and the
        metrics (and series row) take the state at the end of the period.
        """
        p, s = self.params, self.plant.state
        if q_ref is None:
            q_ref = self.q_ref
        elif q_ref is not self.q_ref:  # (the per-period cost counts: no call when it is)
            self.q_ref = q_ref = np.asarray(q_ref, dtype=float)
        dt, h, t = self.dt, p.physics_dt, self.k * self.dt
        servos = self.servos
        if servos.on:
            servos.command(q_ref, dt)
            tau_i, qd_ref = self.pid.tau_i, self.pid.qd_ref  # (not read by the AX law)
        else:
            tau_i = self.pid.update(q_ref, s.q, s.tau, dt)
            qd_ref = self.pid.qd_ref
        # The rotor unloads when the gear touches (the helicopter's side, not the detector's).
        self.thrust = self.thrust_ctl.update(t, s.vel.imag, s.contact.ever)
        for _ in range(p.physics_substeps):
            self.plant.step(h, q_ref, qd_ref, tau_i, self.thrust)
        level = self.level
        drive = None
        if servos.on:
            servos.report(s.qd, dt)
            drive = (servos.duty, servos.settings.max_duty)
        self.metrics.update(t + dt, s, dt, level.clamped, self.reach_clamped, level.active,
                            drive)
        if self._series is not None:
            self._record(self.k)
        self.k += 1

    def run(self, n: int, roll: NDArray | None = None, roll_rate: NDArray | None = None,
            law_dt: float | None = None) -> None:
        """n control periods: control(roll, roll_rate) then advance(), n times, as one
        compiled call (rlg_sim.loop.compiled_loop) with no Python per period. roll, roll_rate:
        as control()'s, held over the n periods (an IMU's estimate between its samples);
        None: the plant's true ones. law_dt [s]: None, the law steps every period;
        otherwise the n periods follow one sample: the law steps by law_dt in the first
        and holds in the others (control()'s law_dt, then 0). Not while recording the
        series (they are kept per period in Python): use control() and advance() then."""
        if self._series is not None:
            raise ValueError("run() keeps no series: record=0, or call control() and "
                             "advance() per period")
        self._own_outputs()
        loop = self._loop_state(roll is not None, roll_rate is not None)
        if roll is not None:
            self._held_roll[...] = roll
        if roll_rate is not None:
            self._held_rate[...] = roll_rate
        plant, s = self.plant, self.plant.state
        plant.time = enter(loop, self.k, n, plant.time, -1.0 if law_dt is None else float(law_dt))
        self.thrust = self._thrust_loop.thrust.copy()
        self.k += n
        if roll is not None:
            self.metrics.estimates += n
        self.roll_measured = s.roll if roll is None else roll
        self.y_inc = self.level.y_inc

    def _loop_state(self, measured: bool, has_rate: bool) -> Any:
        """The compiled loop's LoopState (rlg_sim.loop.compiled_loop), built anew only when
        one of the parts' structures may have changed: an array rebound (the references, the
        detector's state on its first update or a re-arm), constants set anew (gains,
        parameters), or the controller's input switched between measured and true."""
        det, level, pid, plant, servos = (self.detector, self.level, self.pid, self.plant,
                                          self.servos)
        key = (measured, has_rate, id(self.q_ref), id(self.reach_clamped), id(det.baseline),
               id(det.touchdown), id(det.params), det.baseline_tau_s, id(level.gains),
               id(level._kp), id(pid.gains), id(pid.tau_i), id(plant.state), id(plant.model),
               id(plant._ground), id(plant._terrain), id(plant._wind), servos.on,
               id(servos.goal), id(servos.settings), id(servos.slope))
        if self._loop is not None and self._loop[0] == key:
            return self._loop[1]
        p = self.params
        self._thrust_loop = self.thrust_ctl.loop_state()
        est = self.metrics.estimate_loop(self._held_roll if measured else None,
                                         self._held_rate if has_rate else None)
        loop = new_loop_state(
            self.dt, p.physics_dt, p.physics_substeps, plant.state, *plant.structures(),
            pid.loop_state(self.q_ref), det.loop_state(self.effort, self.dt),
            level.loop_state(p.foot_x, p.foot_y, p.leg, self.q_ref, self.reach_clamped),
            self._thrust_loop, self.metrics.loop_state(), est, servos.loop_state())
        # (detector.loop_state starts the baseline on the first call: key on it after)
        key = key[:4] + (id(det.baseline),) + key[5:]
        self._loop = (key, loop)
        return loop

    def _record(self, k: int) -> None:
        ser, s, b = self._series, self.plant.state, self.batch
        if k >= len(ser["roll"]):  # grow: double the room
            for name, arr in ser.items():
                more = np.empty((max(k, 16), *arr.shape[1:]), dtype=arr.dtype)
                ser[name] = np.concatenate((arr, more))
        ser["roll"][k] = s.roll
        ser["roll_measured"][k] = self.roll_measured
        ser["y_inc"][k] = self.y_inc
        ser["lc_active"][k] = self.level.active
        ser["lc_clamped"][k] = self.level.clamped | self.reach_clamped.any(axis=1)
        ser["q"][k] = s.q.reshape(b, 4)
        ser["q_ref"][k] = self.q_ref.reshape(b, 4)
        ser["tau"][k] = s.tau.reshape(b, 4)
        ser["effort"][k] = self.effort.reshape(b, 4)
        ser["duty"][k] = self.servos.duty.reshape(b, 4)
        ser["normal"][k] = s.normal
        ser["friction"][k] = s.friction
        ser["base"][k] = s.pos
        ser["thrust"][k] = self.thrust

    def series(self) -> dict[str, NDArray]:
        """The recorded series, one row per control period: each row is the state at the end
        of its period, at "t" [s] (n,); the SERIES arrays (n, B, ...) and "leg_length" [m]
        (n, B, 2). Empty when not recording."""
        if self._series is None:
            return {}
        n = self.k
        out = {name: arr[:n] for name, arr in self._series.items()}
        out["t"] = np.arange(n) * self.dt + self.dt
        out["leg_length"] = leg_vertical_length(out["q"].reshape(n, self.batch, 2, 2),
                                                self.params.leg)
        return out

    def finish(self) -> dict[str, NDArray]:
        """The landing's metrics so far (rlg_sim.loop.metrics.LandingMetrics.finish), per entry."""
        return self.metrics.finish(self.t, self.plant.state, self.level.y_inc,
                                   self.conditions.law)
