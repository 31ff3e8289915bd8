"""servo_bridge: the four AX-18A leg servos on ROS 2.

Topics (relative names)
- publishes ``joint_states`` (sensor_msgs/JointState, reliable, depth 10): left_hip, left_knee,
  right_hip, right_knee; position [rad], velocity [rad/s], effort [N m], in the joint frame of
  the leg model; only joints that answered this cycle are listed. The effort estimates the
  joint torque: the present load register is the motor's PWM duty, not a torque, so it is
  taken through the motor's torque-speed line at the present voltage, less the back-EMF of
  the present speed (ax18_table.Feedback.effort_nm; servo.stall_torque_nm and
  servo.no_load_speed_rad_s). Gear friction is not in it: an estimate, not a measurement.
- publishes ``diagnostics`` (diagnostic_msgs/DiagnosticArray): one status per servo (voltage,
  temperature, error bits, comm error rate) and one for the bridge (achieved cycle rate, fault,
  watchdog, refused and clamped commands).
- subscribes ``joint_commands`` while active (sensor_msgs/JointState, best effort so it
  accepts any publisher): names + positions [rad]; optional velocities = speed limits
  [rad/s]. The stamp is the time of the data the command is built on (the IMU sample it
  answers): a command older than ``command_timeout_s`` is stale, and one more than
  ``max_stamp_lead_s`` ahead of the node's clock is from no clock of this system; both are
  refused and move nothing.

Services: ``enable_torque`` (std_srvs/SetBool), ``clear_fault`` (std_srvs/Trigger), while
active; and the lifecycle services (``change_state``, ``get_state``, ...).

A lifecycle node (rlg_nodes.ros.managed_node): configure opens the port and checks the servos
(ping, model number, firmware; the compliance and EEPROM registers the file asks for written
and read back) and logs the port, baud rate, ids and settings it uses; a failure leaves the
port closed. Activate reads the present positions, writes them as goals, then enables torque
(``torque_on_start``): nothing jumps; then the cycle runs and joint_states are published.
Deactivate stops the cycle and refuses commands, and relaxes or holds (``deactivate_action``).
Cleanup closes the port; shutdown and destruction leave the gear as ``fault_action`` says
(relax: torque off; hold: holding). ``autostart`` (default true) configures and activates
at start-up.

The cycle runs on a timer at rate_hz in the node's single-threaded executor; the bus, the
services and the command callback never run at the same time. A cycle costs about one
transaction per servo plus a broadcast; missing servos are probed at most once a cycle
(see rlg_nodes.drivers.dynamixel_bus), so one cycle stays bounded.

Clocks: the cycle timer, the joint_states stamps and the safety timers (command watchdog,
tracking timeout) run on the node's clock, which is the simulation's with use_sim_time (the
servos of sim_plant move in sim time, however fast the machine runs it) and otherwise the
monotonic wall clock. The bus's own timers (comm fault, reopen, the SDK's reply timeout)
are about the wire and always run on the monotonic wall clock.
"""

from __future__ import annotations

import collections
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.drivers.dynamixel_bus import (
    BusConfig,
    BusError,
    DynamixelBus,
    StartupCheckError,
    result_name,
)
from rlg_nodes.drivers.servo_supervisor import SafetyConfig, Supervisor
from rlg_nodes.ros.input_checks import StampGate, stamp_seconds
from rlg_nodes.ros.managed_node import SUCCESS, ManagedNode, transition_callback
from rlg_nodes.ros.node_params import node_params
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node

JOINT_NAMES = ("left_hip", "left_knee", "right_hip", "right_knee")
_N = len(JOINT_NAMES)


#: The node's name (its logger's too, also for a start-up failure before it exists).
NODE_NAME = "servo_bridge"
PARAMS = node_params(NODE_NAME)


class ServoBridge(ManagedNode):
    """The ROS shell around DynamixelBus + Supervisor, as a lifecycle node."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.warn = ThrottledLog(self.get_logger())
        p = declare_parameters(self, PARAMS, self._on_change)
        self.p = p
        try:
            self.joints = t.JointMap.from_parameters(JOINT_NAMES, p)
            self.bus_config = BusConfig.from_parameters(p)
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.sup = Supervisor(self.joints, SafetyConfig(
            p["command_timeout_s"], p["tracking_tolerance_rad"], p["tracking_timeout_s"],
            p["fault_action"]))
        # a command's stamp is on the ROS clock (sim or system time), not the monotonic one
        self.stamps = StampGate(p["max_stamp_lead_s"], max_age_s=p["command_timeout_s"],
                                order=None)
        self.stamp_refused = 0
        #: The servo bus: None while unconfigured (the port is opened by configure only).
        self.bus: DynamixelBus | None = None
        self._last_readings: list = []
        self._needs_reinit = False
        self._torque_on_bus = False
        self._cycle_starts: collections.deque[float] = collections.deque(maxlen=512)
        self._cycle_durations: collections.deque[float] = collections.deque(maxlen=512)
        self._last_diag = -math.inf
        # made by configure, destroyed by cleanup
        self.pub_js: Any = None
        self.pub_diag: Any = None
        self.sub_cmd: Any = None
        self.srv_torque: Any = None
        self.srv_clear: Any = None
        self.timer: Any = None

    # -- lifecycle -----------------------------------------------------------------------------

    @transition_callback("configure")
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the port, check and set up the servos; on failure the port is left closed."""
        why = self._bring_up()
        if why:
            return self.failed("configure", why, self._close_bus)
        self.pub_js = self.create_lifecycle_publisher(JointState, "joint_states", 10)
        self.pub_diag = self.create_lifecycle_publisher(DiagnosticArray, "diagnostics", 10)
        self.srv_torque = self.create_service(SetBool, "enable_torque", self._on_enable_torque)
        self.srv_clear = self.create_service(Trigger, "clear_fault", self._on_clear_fault)
        # the cycle runs only while active
        self.timer = self.create_timer(1.0 / self.p["rate_hz"], self._cycle)
        self.timer.cancel()
        return SUCCESS

    @transition_callback("activate")
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read the servos (the device may have gone since configure), then torque on at the
        present positions and start the cycle. A failure stays inactive, torque off."""
        bus = self.bus
        if not bus.is_open or self._needs_reinit:
            why = self._reinit()
            if why:
                return self._activate_failed(why)
        readings, _ = self._read_and_update(self._now())
        missing = [r.servo_id for r in readings if not r.ok]
        if missing:
            return self._activate_failed(
                "no reply from servo id " + ", ".join(map(str, missing)) + f" on {bus.config.port}"
                " (power, cable, adapter?); torque stays off")
        bus.mark_start()
        if self.p["torque_on_start"]:
            why = self._enable(True)
            if why:
                return self._activate_failed(f"cannot enable torque: {why}")
            self.get_logger().info("torque on, holding the present positions")
        self._cycle_starts.clear()
        self.timer.reset()
        # joint_commands is subscribed only now, with torque on: a controller that sees the
        # subscription may command (as before the lifecycle, when it came after the checks)
        cmd_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.sub_cmd = self.create_subscription(JointState, "joint_commands", self._on_command,
                                                cmd_qos)
        return super().on_activate(state)

    def _activate_failed(self, why: str) -> TransitionCallbackReturn:
        return self.failed("activate", why, self._torque_off_after_failure)

    def _torque_off_after_failure(self) -> None:
        if self.bus is not None and self.bus.is_open:
            self.bus.torque_off_all(attempts=1)
        self.sup.set_torque(False, self._now())
        self._torque_on_bus = False

    @transition_callback("deactivate")
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the cycle and the commands; relax or hold as deactivate_action says."""
        self.timer.cancel()
        if self.sub_cmd is not None:
            self.destroy_subscription(self.sub_cmd)
            self.sub_cmd = None
        super().on_deactivate(state)
        log = self.get_logger()
        if self.p["deactivate_action"] == "relax" or not self.sup.torque_enabled:
            self.sup.set_torque(False, self._now())
            failed = [i for i, ok in self.bus.torque_off_all().items() if not ok]
            self._torque_on_bus = bool(failed)
            if failed:  # not a reason to stay active: the servos are left to their alarms
                log.error(f"deactivate: could not turn torque off on servo id {failed}")
            else:
                log.info("deactivate: torque off")
        else:
            # hold: goals := present positions, torque stays on; the servos hold by themselves
            self._read_and_update(self._now())
            self.sup.hold_present(self._now())
            goals = self.sup.goals()
            self.bus.write_goals({i: g[0] for i, g in goals.items()},
                                 {i: g[1] for i, g in goals.items()})
            log.info("deactivate: holding the present positions")
        return SUCCESS

    @transition_callback("cleanup")
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure made and close the port (the servos stay as deactivate
        left them)."""
        self._destroy_interfaces()
        self._close_bus()
        return SUCCESS

    @transition_callback("shutdown")
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: the gear made safe (fault_action), the port closed."""
        if self.timer is not None:
            self.timer.cancel()
        self._make_safe()
        self._destroy_interfaces()
        self._close_bus()
        return SUCCESS

    @transition_callback("error")
    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: safe, closed, back to unconfigured (configure may retry)."""
        if self.timer is not None:
            self.timer.cancel()
        self._make_safe()
        self._destroy_interfaces()
        self._close_bus()
        super().on_error(state)
        return SUCCESS

    def _destroy_interfaces(self) -> None:
        if self.timer is not None:
            self.destroy_timer(self.timer)
        for pub in (self.pub_js, self.pub_diag):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        if self.sub_cmd is not None:
            self.destroy_subscription(self.sub_cmd)
        for srv in (self.srv_torque, self.srv_clear):
            if srv is not None:
                self.destroy_service(srv)
        self.pub_js = self.pub_diag = self.sub_cmd = self.srv_torque = self.srv_clear = None
        self.timer = None

    def _make_safe(self) -> None:
        """Leave the gear as configured for a fault: torque off on relax, else still holding
        (while configured: after cleanup the port is closed and the servos are as deactivate
        left them). A lost port is reopened for it (DynamixelBus.torque_off_all)."""
        if self.bus is None:
            return
        if self.sup.config.fault_action == "relax":
            self.sup.set_torque(False, self._now())
            failed = [i for i, ok in self.bus.torque_off_all().items() if not ok]
            if failed:
                self.get_logger().error(f"could not turn torque off on servo id {failed}")

    def _close_bus(self) -> None:
        if self.bus is not None:
            self.bus.close()
        self.bus = None
        self._torque_on_bus = False

    # -- start-up ------------------------------------------------------------------------------

    def _bring_up(self) -> str | None:
        """Open the port and check and configure the servos; why it failed (with the fix),
        or None. Nothing is enabled here."""
        log = self.get_logger()
        cfg = self.bus_config
        log.info(f"servo bus: port {cfg.port} at {cfg.baud_rate} bit/s, ids "
                 f"{list(cfg.servo_ids)} (joints {', '.join(self.joints.names)}), return delay "
                 f"{cfg.return_delay_us:g} us, torque limit {cfg.torque_limit_fraction:.0%}, "
                 "registers " + ", ".join(f"{k} {v}" for k, v in (cfg.compliance or {}).items())
                 + f"; deactivate {self.p['deactivate_action']}, fault {self.p['fault_action']}")
        self.bus = DynamixelBus(cfg, clock=time.monotonic)  # the wire's time, never sim time
        try:
            self.bus.open()
        except BusError as exc:
            return (f"{exc} (is the adapter plugged in, is `port` its path, and may this user "
                    "open it: the dialout group?)")
        latency = self.bus.latency_timer_ms()
        if latency is not None and latency > 1:
            log.warning(f"{cfg.port}: FTDI latency timer is {latency} ms: each "
                        "transaction may wait that long. Set 1 ms (echo 1 > /sys/bus/usb-serial/"
                        "devices/<tty>/latency_timer or a udev rule)")
        try:
            models = self.bus.check_servos()
            firmware = {i: self.bus.read_register(i, "firmware_version")[0]
                        for i in cfg.servo_ids}
            report = self.bus.configure()
        except StartupCheckError as exc:
            return (f"{exc} (check power, cabling, ids and baud_rate: {cfg.baud_rate} bit/s "
                    f"on {cfg.port})")
        except BusError as exc:
            return f"servo configuration failed: {exc}"
        log.info(f"found AX-18A servos {sorted(models)} (model {t.AX18_MODEL_NUMBER}, firmware "
                 + ", ".join(f"id {i}: {v}" for i, v in firmware.items())
                 + f") on {cfg.port} at {cfg.baud_rate} bit/s; set and read back:")
        for line in report.lines():
            log.info("  " + line)
        self.bus.mark_start()
        self._read_and_update(self._now())
        return None

    def _now(self) -> float:
        """Time [s] of the safety logic: sim time when the node is on it, else monotonic."""
        clock = self.get_clock()
        if clock.ros_time_is_active:
            return clock.now().nanoseconds * 1e-9
        return time.monotonic()

    def _on_change(self, update: dict[str, Any]) -> str | None:
        cfg = self.sup.config
        for name, value in update.items():
            if name in ("command_timeout_s", "tracking_tolerance_rad", "tracking_timeout_s",
                        "fault_action"):
                setattr(cfg, name, value)
                if name == "command_timeout_s":
                    self.stamps.max_age_s = value
            elif name == "max_stamp_lead_s":
                self.stamps.max_lead_s = value
            elif name == "rate_hz" and self.timer is not None:
                running = not self.timer.is_canceled()
                self.destroy_timer(self.timer)
                self.timer = self.create_timer(1.0 / value, self._cycle)
                if not running:  # configured, not active: the cycle waits for activate
                    self.timer.cancel()
            self.p[name] = value
        return None

    # -- torque and faults ---------------------------------------------------------------------

    def _enable(self, on: bool) -> str | None:
        """Torque on (holding present positions) or off; returns why it failed, or None."""
        now = self._now()
        why = self.sup.set_torque(on, now)
        if why:
            return why
        if on:
            # re-arm after an alarm shutdown, and write the present positions as goals
            # before enabling, so the servos do not jump to a stale goal
            self.bus.rearm()
            goals = self.sup.goals()
            self.bus.write_goals({i: g[0] for i, g in goals.items()},
                                 {i: g[1] for i, g in goals.items()})
        ok = self.bus.set_torque(on)
        failed = [i for i, good in ok.items() if not good]
        self._torque_on_bus = on and not failed
        if failed:
            if on:
                self.sup.set_torque(False, now)
                self.bus.set_torque(False)
            return "no reply from servo id " + ", ".join(map(str, failed))
        return None

    def _inactive(self) -> str | None:
        """Why a command or a service is refused in this state, or None when active."""
        if self.state_label == "active":
            return None
        return f"servo_bridge is {self.state_label}: activate it first (lifecycle change_state)"

    def _on_enable_torque(self, request: SetBool.Request, response: SetBool.Response
                          ) -> SetBool.Response:
        why = self._inactive() or self._enable(bool(request.data))
        response.success = why is None
        response.message = why or ("torque on, holding the present positions" if request.data
                                   else "torque off")
        if why:
            self.get_logger().warning(f"enable_torque({request.data}) refused: {why}")
        return response

    def _on_clear_fault(self, request: Trigger.Request, response: Trigger.Response
                        ) -> Trigger.Response:
        inactive = self._inactive()
        if inactive:
            response.success, response.message = False, inactive
            return response
        fault = self.sup.fault
        if fault is None:
            response.success, response.message = True, "no fault"
            return response
        if self._needs_reinit or fault.kind == "comm":
            why = self._reinit()
            if why:
                response.success, response.message = False, why
                return response
        if not self.sup.torque_enabled or fault.kind == "overload":
            self.bus.rearm()  # clears the servo's latched overload / alarm shutdown
        now = self._now()
        self._read_and_update(now)
        errors = [r.errors for r in self._last_readings]
        comm = [self.joints.names[self.bus.config.servo_ids.index(i)]
                for i in self.bus.comm_fault()]
        why = self.sup.clear_fault(errors, comm, now)
        response.success = why is None
        response.message = why or (f"cleared {fault.kind} fault; torque is "
                                   + ("on" if self.sup.torque_enabled else "off"))
        self.get_logger().info(f"clear_fault: {response.message}")
        return response

    def _reinit(self) -> str | None:
        """After a reconnect: check the servos again (they may have been power-cycled)."""
        if not self.bus.is_open and not self.bus.reopen():
            return f"port {self.bus.config.port} still unavailable: {self.bus.last_open_error}"
        try:
            self.bus.check_servos()
            self.bus.configure()
        except BusError as exc:
            return str(exc)
        self.bus.mark_start()
        self._needs_reinit = False
        return None

    # -- commands ------------------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        inactive = self._inactive()
        if inactive:  # configured, not active: nothing may move
            self.warn.warning("refused", f"joint_commands refused: {inactive}",
                              reason="inactive")
            return
        late = self.stamps.check(stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec),
                                 self.get_clock().now().nanoseconds * 1e-9)
        if late is not None:
            self.stamp_refused += 1
            self.warn.warning("refused", f"joint_commands refused: {late.message}",
                              reason=late.reason)
            return
        outcome = self.sup.command(list(msg.name), list(msg.position), list(msg.velocity),
                                   self._now())
        if not outcome.accepted:
            self.warn.warning("refused", f"joint_commands refused: {outcome.reason}",
                              reason=outcome.kind)  # each kind throttled and counted alone
        elif outcome.clamped:
            what = ", ".join(f"{n} {want:+.3f} -> {got:+.3f} rad"
                             for n, want, got in outcome.clamped)
            self.warn.warning("clamped", f"joint_commands clamped to the joint limits: {what}")

    # -- cycle ---------------------------------------------------------------------------------

    def _read_and_update(self, now: float):
        """Read the servos and feed the supervisor (now: its clock, see _now)."""
        readings = self.bus.read_feedback()
        self._last_readings = readings
        positions = []
        for cal, r in zip(self.joints.joints, readings, strict=True):
            positions.append(cal.joint_from_servo(r.feedback.position_rad) if r.ok else None)
        comm = [self.joints.names[self.bus.config.servo_ids.index(i)]
                for i in self.bus.comm_fault()]
        fault = self.sup.update(positions, [r.errors for r in readings], now, comm)
        return readings, fault

    def _cycle(self) -> None:
        start = self._now()  # cycle rate and diagnostics period: on the timer's clock
        if self._cycle_starts and start <= self._cycle_starts[-1]:
            # sim time has not moved since the last cycle (a timer catching up on a clock
            # that jumped): nothing moved either, and a second joint_states with the same
            # stamp would be refused downstream
            return
        wall_start = time.monotonic()
        self._cycle_starts.append(start)
        log = self.get_logger()
        if self.bus.service():
            log.warning(f"servo port {self.bus.config.port} reopened")
            self._needs_reinit = True
        readings, fault = self._read_and_update(start)
        if fault is not None:
            log.error(f"servo fault ({fault.kind}): {fault.message}; "
                      + ("torque off" if self.sup.config.fault_action == "relax"
                         else "holding the present positions")
                      + " until clear_fault")
        if self._torque_on_bus and not self.sup.torque_enabled:
            ok = self.bus.torque_off_all(attempts=2)
            self._torque_on_bus = not all(ok.values())
        goals = self.sup.goals()
        if goals and self.bus.is_open:
            self.bus.write_goals({i: g[0] for i, g in goals.items()},
                                 {i: g[1] for i, g in goals.items()})
        self._publish_states(readings)
        self._cycle_durations.append(time.monotonic() - wall_start)
        if start - self._last_diag >= 1.0 / self.p["diagnostics_rate_hz"]:
            self._last_diag = start
            self._publish_diagnostics(readings)

    def _publish_states(self, readings) -> None:
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        for cal, r in zip(self.joints.joints, readings, strict=True):
            if not r.ok:
                continue
            fb = r.feedback
            msg.name.append(cal.name)
            msg.position.append(cal.joint_from_servo(fb.position_rad))
            msg.velocity.append(cal.direction * fb.velocity_rad_s)
            msg.effort.append(cal.direction * fb.effort_nm)
        self.pub_js.publish(msg)

    def achieved_rate_hz(self) -> float:
        """Cycles per second over the last second of cycles."""
        starts = [s for s in self._cycle_starts if s >= self._cycle_starts[-1] - 1.0]
        if len(starts) < 2:
            return 0.0
        return (len(starts) - 1) / (starts[-1] - starts[0])

    def _publish_diagnostics(self, readings) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        rate = self.achieved_rate_hz()
        fault = self.sup.fault
        for cal, r in zip(self.joints.joints, readings, strict=True):
            comm = self.bus.comm[cal.servo_id]
            st = DiagnosticStatus(name=f"servo_bridge: {cal.name}",
                                  hardware_id=f"AX-18A id {cal.servo_id}")
            values = {
                "servo_id": cal.servo_id,
                "comm_error_rate": f"{comm.error_rate:.4f}",
                "transactions": comm.transactions,
                "failures": comm.failures,
                "last_result": result_name(r.result),
                "achieved_rate_hz": f"{rate:.1f}",
                "torque_enabled": self.sup.torque_enabled,
            }
            if r.ok:
                fb = r.feedback
                values.update(voltage_v=f"{fb.voltage_v:.1f}",
                              temperature_c=fb.temperature_c,
                              position_rad=f"{cal.joint_from_servo(fb.position_rad):+.4f}",
                              error_bits=",".join(r.errors) or "none",
                              error_byte=r.error)
            if fault is not None and fault.joint == cal.name:
                st.level, st.message = DiagnosticStatus.ERROR, f"{fault.kind} fault"
            elif not r.ok:
                st.level, st.message = DiagnosticStatus.STALE, "no reply"
            elif r.errors:
                st.level, st.message = DiagnosticStatus.WARN, "error bits: " + ", ".join(r.errors)
            else:
                st.level, st.message = DiagnosticStatus.OK, "ok"
            st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            arr.status.append(st)
        durations = list(self._cycle_durations) or [0.0]
        bridge = DiagnosticStatus(name="servo_bridge: bus", hardware_id=self.bus.config.port)
        bridge.level = DiagnosticStatus.ERROR if fault else (
            DiagnosticStatus.WARN if rate < 0.9 * self.p["rate_hz"] else DiagnosticStatus.OK)
        bridge.message = (f"{fault.kind} fault: {fault.message}" if fault else
                          f"{rate:.1f} Hz of {self.p['rate_hz']:g} Hz")
        bridge.values = [KeyValue(key=k, value=str(v)) for k, v in {
            "achieved_rate_hz": f"{rate:.1f}",
            "requested_rate_hz": self.p["rate_hz"],
            "cycle_time_mean_ms": f"{1e3 * sum(durations) / len(durations):.2f}",
            "cycle_time_max_ms": f"{1e3 * max(durations):.2f}",
            "fault": f"{fault.kind}: {fault.message}" if fault else "none",
            "torque_enabled": self.sup.torque_enabled,
            "watchdog_holding": self.sup.watchdog_tripped,
            "commands_refused": self.sup.refused + self.stamp_refused,
            "commands_refused_stamp": self.stamp_refused,
            "commands_clamped": self.sup.clamped,
            "port_reopened": self.bus.reopen_count,
            "port_lost": self.bus.port_lost,
            "port_rejected": self.bus.rejected_count,
            "port_error": self.bus.last_open_error or "none",
        }.items()]
        arr.status.append(bridge)
        self.pub_diag.publish(arr)

    def destroy_node(self) -> None:
        # from any state (Ctrl-C while active, too): leave the gear as fault_action says
        self._make_safe()
        self._close_bus()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ServoBridge, args, name=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
