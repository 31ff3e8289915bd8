"""The simulated landing gear as the hardware nodes' topics see it: ROS-free.

:class:`SimulatedGear` is the gear's half of the one closed loop (rlg_sim.loop.stepper: joint
servos, thrust, the plant's substeps, the metrics) behind what the prototype's drivers offer:
the servos take joint commands under servo_bridge's safety rules (the Supervisor: refusal,
clamping to the joint limits, hold position when commands stop), or come from a pty servo
link that the real servo_bridge drives; the IMU is the emulated MPU-6050 read by the real
driver into the same Kalman filter; joint states are what the servos report (the 0.29 degree
position grid, efforts through the load register). Each :meth:`SimulatedGear.step` is one
control period, and says what is due to be published at its end.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.drivers.mpu6050 import ImuSample
from rlg_nodes.drivers.servo_supervisor import CommandOutcome, SafetyConfig, Supervisor
from rlg_nodes.ros.input_checks import StampGate
from rlg_nodes.simulated_gear.imu import SimulatedImu
from rlg_nodes.simulated_gear.servo_link import PtyServoLink
from rlg_sim.loop.stepper import LandingStepper
from rlg_sim.model.ax18a import with_registers
from rlg_sim.model.plant import Plant
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.params.params import Params

_NO_ERRORS: list[list[str]] = [[] for _ in JOINT_NAMES]


class ImuReading(NamedTuple):
    """One IMU sample as imu_node publishes it: body-axes sample, filter roll, pitch [rad]."""

    sample: ImuSample
    roll: float
    pitch: float


class Due(NamedTuple):
    """What is due to be published after a control period."""

    imu: ImuReading | None  # an IMU sample was taken (None: none due, or its read failed)
    joint_states: bool
    truth: bool


class Truth(NamedTuple):
    """What only a simulator knows, at the present state.

    roll [rad]; y_left, z_up: the base's position [m] in ``world`` (REP 103: the planar
    model's x to the right is -y); friction, normal: each foot's contact force [N] along and
    normal to the ground, (left, right); net_slip, slip_path: each foot's net slip and the
    distance it has slid in all [m].
    """

    roll: float
    y_left: float
    z_up: float
    friction: tuple[float, float]
    normal: tuple[float, float]
    net_slip: tuple[float, float]
    slip_path: tuple[float, float]


def joint_limits(calibration: ax.JointMap) -> ax.JointMap:
    """The joints of `calibration` where servo_bridge clamps them, for the topics mode: the
    same limits [rad, joint frame], no mirroring, zero offset in the middle of the range."""
    return ax.JointMap([
        ax.JointCalibration(c.name, i + 1, zero_offset_rad=-0.5 * (c.lower_rad + c.upper_rad),
                            lower_rad=c.lower_rad, upper_rad=c.upper_rad)
        for i, c in enumerate(calibration.joints)])


class SimulatedGear:
    """The plant of `params` behind the drivers' view, one control period per step().

    imu_options: SimulatedImu settings (imu_node's section, imu_options_from_config, without
    rate_hz) and imu_rate_hz, imu_seed: its sample rate [Hz] and noise seed. joint_map: the
    joints' limits as servo_bridge clamps them (topics mode). command_timeout_s: sim seconds
    without commands before the servos hold position. joint_states_rate_hz, truth_rate_hz:
    publish rates [Hz, sim time]. servo_link: the pty servo link (opened by the caller); with
    it the servos' goals come from the link and joint_states are servo_bridge's to publish.

    `t` [s] is the sim time since construction: it never goes back, so a reset scenario
    starts at `t0` = the `t` of the reset.
    """

    def __init__(self, params: Params, *, imu_options: dict[str, Any], imu_rate_hz: float,
                 imu_seed: int, joint_map: ax.JointMap, command_timeout_s: float,
                 joint_states_rate_hz: float, truth_rate_hz: float,
                 servo_link: PtyServoLink | None = None,
                 servo_calibration: ax.JointMap | None = None) -> None:
        """servo_calibration: how the joints sit on their servos (servo_bridge's section),
        the AX-18A model's position grid (default: the plant's, each servo centred on the
        descent posture)."""
        self.params = params
        self.servo_calibration = servo_calibration
        self.imu_options = imu_options
        self.imu_rate_hz = imu_rate_hz
        self.imu_seed = imu_seed
        self.joint_map = joint_map
        self.command_timeout_s = command_timeout_s
        self.joint_states_rate_hz = joint_states_rate_hz
        self.truth_rate_hz = truth_rate_hz
        self.servo_link = servo_link
        # A command answers a sample this gear published: never from after the sim time
        # (one control period of rounding allowed), never older than the command timeout.
        self.stamps = StampGate(params.control_dt, max_age_s=command_timeout_s, order=None)
        self.stamp_refused = 0
        self.t = 0.0
        self.steps = 0
        self.reset()

    # -- the scenario ---------------------------------------------------------------------
    def reset(self) -> None:
        """The gear at its start height in the descent posture, descending; `t` unchanged."""
        cal = self.servo_calibration
        plant = Plant(self.params, servo_calibration=None if cal is None else (
            [c.zero_offset_rad for c in cal.joints], [c.direction for c in cal.joints]))
        q = plant.state.q.reshape(4)
        if self.servo_link is not None:
            self.servo_link.on_grid(q)
        # The loop of `rlg sim`, its controller half (detector, level law) in other nodes.
        self.stepper = LandingStepper(self.params, plant=plant)
        self.q_posture = self.stepper.q_posture
        self.t0 = self.t
        self.imu = SimulatedImu(seed=self.imu_seed, **self.imu_options)
        self._next_imu = self._next_js = self._next_truth = self.t
        self.sup = Supervisor(self.joint_map, SafetyConfig(
            command_timeout_s=self.command_timeout_s, tracking_timeout_s=1e9))
        self.sup.update(list(q), _NO_ERRORS, self.t)
        self.sup.set_torque(True, self.t)
        if self.servo_link is not None:
            self.servo_link.targets = list(self.q_posture.reshape(4))
            self.sync_servo_link()

    def warm_up(self) -> None:
        """One control period and one IMU sample, unpublished, then the scenario afresh.

        The first call of each compiled kernel loads it (about 0.1 s): paid at start-up rather
        than in the first period of the landing.
        """
        self.step(publish=False)
        force, rate = self.plant.imu_motion()
        self.imu.step(1e-3, force[0], rate[0])
        self.t = 0.0
        self.steps = 0
        self.reset()

    @property
    def plant(self) -> Plant:
        """The simulated gear (the stepper's plant)."""
        return self.stepper.plant

    # -- the servos -----------------------------------------------------------------------
    def command(self, names: Sequence[str], positions: Sequence[float],
                velocities: Sequence[float], stamp: float) -> CommandOutcome:
        """A joint command [rad, rad/s] stamped `stamp` [s, sim time], under servo_bridge's
        rules (topics mode): refused when stale or from the future (see `stamps`)."""
        late = self.stamps.check(stamp, self.t)
        if late is not None:
            self.stamp_refused += 1
            return CommandOutcome(False, late.message, kind=late.reason)
        return self.sup.command(list(names), list(positions), list(velocities), self.t)

    def set_command_timeout(self, seconds: float) -> None:
        """Sim seconds without commands before the servos hold position, from now on."""
        self.command_timeout_s = seconds
        self.sup.config.command_timeout_s = seconds
        self.stamps.max_age_s = seconds

    def sync_servo_link(self) -> None:
        """The plant's joints -> the emulated servos; their goals -> the servo targets. With
        the AX-18A model the servos' load registers report its duties and overloads, and the
        registers servo_bridge wrote (compliance, torque limit, torque enable, speed) drive
        the model's law."""
        s, servos = self.plant.state, self.plant.servos
        overloads = None
        if servos.on:
            duties = [float(d) for d in servos.duty.reshape(4)]
            overloads = list(servos.at_limit_s.reshape(4) >= servos.settings.overload_s)
        else:
            # The PID's torque, as the duty whose registers servo_bridge reads back as that
            # torque (its effort adds the back-EMF of the speed to the load register's duty).
            ax = servos.settings
            duties = [(float(tq) + ax.emf_nm_s * float(w)) / d / ax.stall_nm for tq, w, d in
                      zip(s.tau.reshape(4), s.qd.reshape(4), ax.direction, strict=True)]
        commands = self.servo_link.sync(list(s.q.reshape(4)),
                                        [float(v) for v in s.qd.reshape(4)],
                                        [float(v) for v in s.tau.reshape(4)], duties, overloads)
        if servos.on:
            first = commands[0]
            servos.settings = with_registers(servos.settings, first.registers,
                                             first.speed_limit_rad_s)
            powered = [c.torque_enabled and c.torque_limit_nm > 0 for c in commands]
            servos.shutdown[...] = ~np.array(powered).reshape(servos.shutdown.shape)

    def _servo_targets(self) -> np.ndarray:
        if self.servo_link is not None:
            return np.array(self.servo_link.targets).reshape(1, 2, 2)
        # the watchdog holds the present position when commands stop
        return np.array([tg.position_rad if tg is not None else q0 for tg, q0 in
                         zip(self.sup.targets, self.q_posture.reshape(4), strict=True)]
                        ).reshape(1, 2, 2)

    # -- the loop -------------------------------------------------------------------------
    def step(self, publish: bool = True) -> Due:
        """One control period; what is due at its end (nothing when `publish` is False)."""
        self.stepper.advance(self._servo_targets())
        self.t += self.params.control_dt
        self.steps += 1
        self.sup.update(list(self.plant.state.q.reshape(4)), _NO_ERRORS, self.t)
        if self.servo_link is not None:
            self.sync_servo_link()
        if not publish:
            return Due(None, False, False)
        eps = 1e-9
        imu = None
        if self.t + eps >= self._next_imu:
            self._next_imu += 1.0 / self.imu_rate_hz
            force, rate = self.plant.imu_motion()
            sample, roll, pitch = self.imu.step(self.t - self.t0 + 1e-3, force[0], rate[0])
            if sample is not None:
                imu = ImuReading(sample, roll, pitch)
        js = self.t + eps >= self._next_js
        if js:
            self._next_js += 1.0 / self.joint_states_rate_hz
        truth = self.t + eps >= self._next_truth
        if truth:
            self._next_truth += 1.0 / self.truth_rate_hz
        return Due(imu, js and self.servo_link is None, truth)

    # -- what is read out -----------------------------------------------------------------
    def reported_joints(self) -> tuple[list[float], list[float], list[float]]:
        """What the servos report: positions [rad] on the tick grid, rates [rad/s], efforts
        [N m] through the load register; each in JOINT_NAMES order."""
        s = self.plant.state
        positions = [round(float(q) / ax.RAD_PER_TICK) * ax.RAD_PER_TICK for q in s.q.reshape(4)]
        if self.plant.servos.on:  # the registers' torque, as servo_bridge would publish it
            return (positions, [float(v) for v in s.qd.reshape(4)],
                    [float(e) for e in self.stepper.effort.reshape(4)])
        return (positions, [float(v) for v in s.qd.reshape(4)],
                [ax.load_to_nm(ax.nm_to_load(float(tq))) for tq in s.tau.reshape(4)])

    def truth(self) -> Truth:
        """The true state (see Truth)."""
        s = self.plant.state
        net = s.contact.net_slip()[0]
        return Truth(float(s.roll[0]), -float(s.pos[0].real), float(s.pos[0].imag),
                     (float(s.friction[0, 0]), float(s.friction[0, 1])),
                     (float(s.normal[0, 0]), float(s.normal[0, 1])),
                     (float(net[0]), float(net[1])),
                     (float(s.contact.slip_path[0, 0]), float(s.contact.slip_path[0, 1])))
