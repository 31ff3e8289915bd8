"""The simulated servos as emulated AX-18As on a pseudo-terminal (sim_plant's pty mode).

servo_bridge then runs against the simulation unchanged: it reads the plant's joints from
the emulated servos' present-state registers and writes goals that become the plant's joint
references. The plant owns the motion (the emulator's external-motion mode, stepped clock);
the calibration is servo_bridge's own (file section ``servo_bridge``), applied in reverse.
ROS-free.
"""

from __future__ import annotations

from collections.abc import Sequence

from numpy.typing import NDArray

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.emulators.ax18 import ServoBusEmulator, ServoCommand


class PtyServoLink:
    """The emulated servo bus of `calibration`'s servos, its link at `link_path`.

    :meth:`open` and :meth:`close` are explicit steps; `targets` [rad, joint frame, in
    `calibration`'s joint order] are the goals of the servos that hold torque (a relaxed servo
    keeps its last goal: the plant has no limp model).
    """

    def __init__(self, calibration: ax.JointMap, link_path: str) -> None:
        self.calibration = calibration
        self.link_path = link_path
        self.bus: ServoBusEmulator | None = None
        self.targets: list[float] = [0.0] * len(calibration.joints)

    def open(self) -> str:
        """Create the pty and serve it; returns a description for the log."""
        self.bus = ServoBusEmulator(self.calibration.servo_ids, return_delay_us=0,
                                    link_path=self.link_path, clock="stepped")
        self.bus.use_external_motion(True)
        self.bus.start()
        return f"simulated servos on {self.bus.port} ({self.bus.device})"

    def close(self) -> None:
        if self.bus is not None:
            self.bus.close()
            self.bus = None

    def on_grid(self, q: NDArray) -> None:
        """Move joint angles `q` [rad] (4,) in place onto the servos' 0.29 degree grid.

        Real servos rest on it, and servo_bridge holds the grid position it reads at start-up:
        a plant that starts off it would see that first goal as a torque step.
        """
        for j, cal in enumerate(self.calibration.joints):
            servo = ax.ticks_to_rad(ax.rad_to_ticks(q[j] / cal.direction + cal.zero_offset_rad))
            q[j] = cal.direction * (servo - cal.zero_offset_rad)

    def sync(self, positions: Sequence[float], rates: Sequence[float],
             torques: Sequence[float], duties: Sequence[float] | None = None,
             overloads: Sequence[bool] | None = None) -> list[ServoCommand]:
        """Plant -> each servo's present state (joint rad, rad/s, N m; an AX-18A plant's duty
        in the servo frame and overload); goals -> `targets`. Returns what the bus has set on
        each servo (ServoCommand), in joint order."""
        assert self.bus is not None, "PtyServoLink.sync before open"
        commands = []
        for j, cal in enumerate(self.calibration.joints):
            d = cal.direction
            self.bus.set_present_state(
                cal.servo_id, positions[j] / d + cal.zero_offset_rad, rates[j] / d,
                torques[j] / d, None if duties is None else duties[j],
                bool(overloads is not None and overloads[j]))
            cmd = self.bus.command(cal.servo_id)
            if cmd.torque_enabled:
                self.targets[j] = cal.clamp(d * (cmd.goal_rad - cal.zero_offset_rad))
            commands.append(cmd)
        return commands
