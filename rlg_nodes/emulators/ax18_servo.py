"""One emulated AX-18A: its control table (EEPROM/RAM split, defaults and ranges from
rlg_nodes.drivers.ax18_table), the instructions it executes on it, its error and alarm bits,
and how it moves: the ``first_order`` servo or the ``ax18a`` law of the simulation
(rlg_sim.model.ax18a), or ``external`` (a simulated plant owns the motion). See
rlg_nodes.emulators.ax18 for the bus that holds the servos. Angles in the servo frame (rad, 0
at tick 512, CCW positive), torques in N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rlg_nodes.drivers import ax18_table as t
from rlg_sim.model.ax18a import joint_drive, load_register, settings_from_registers, with_registers

#: How the emulated servos move on their own (ServoModel.law).
MOTION_LAWS = ("first_order", "ax18a")
#: Longest step of the ax18a motion [s]: the law and the load's inertia need the plant's step.
_AX_STEP_S = 5e-4

#: The registers a plant running the AX-18A law reads (ServoCommand.registers).
_PLANT_REGISTERS = (*t.COMPLIANCE_REGISTERS, "torque_limit")

#: Longest step of the motion model [s]; longer advances are split into equal steps.
MAX_STEP_S = 0.005

_RANGE = t.ERROR_MASK["range"]
_ANGLE = t.ERROR_MASK["angle_limit"]
_INSTRUCTION = t.ERROR_MASK["instruction"]
_VOLTAGE = t.ERROR_MASK["input_voltage"]
_OVERHEAT = t.ERROR_MASK["overheating"]
_OVERLOAD = t.ERROR_MASK["overload"]


@dataclass(frozen=True)
class ServoCommand:
    """What the bus asks of one servo (for a simulated plant), in the servo frame.

    goal_rad; speed_limit_rad_s (inf = no limit); torque_enabled; torque_limit_nm (0 after an
    alarm shutdown); registers: the position-control registers as the bus set them
    (dynamixel_bus.COMPLIANCE_REGISTERS and torque_limit, raw), for a plant that runs the
    AX-18A's own law (rlg_sim.model.ax18a).
    """

    goal_rad: float
    speed_limit_rad_s: float
    torque_enabled: bool
    torque_limit_nm: float
    registers: dict[str, int] = field(default_factory=dict)


@dataclass
class ServoModel:
    """Tunable behaviour of the emulated servo (CHOICES, the datasheet does not give them)."""

    tau_s: float = 0.03  # first-order time constant of the position loop
    overload_delay_s: float = 0.2  # saturated this long -> overload error
    stall_torque_nm: float = t.STALL_TORQUE_NM
    no_load_speed_rad_s: float = t.NO_LOAD_SPEED_RAD_S
    law: str = "first_order"  # or "ax18a": rlg_sim.model.ax18a's model (module docstring)
    # ax18a: what the output drives, kg m^2 (CHOICE: about a leg of the gear about its hip)
    load_inertia_kg_m2: float = 0.005
    friction_nm: float = 0.03  # ax18a: gear friction at the output (config servo.friction_nm)

    def __post_init__(self) -> None:
        if self.law not in MOTION_LAWS:
            raise ValueError(f"law {self.law!r}: expected one of {', '.join(MOTION_LAWS)}")
        if not self.load_inertia_kg_m2 > 0:
            raise ValueError(f"load_inertia_kg_m2 = {self.load_inertia_kg_m2!r}: expected > 0")


class Ax18Servo:
    """One emulated AX-18A: control table, error conditions and motion."""

    def __init__(self, servo_id: int, model: ServoModel | None = None) -> None:
        self.model = model or ServoModel()
        self.table = bytearray(t.TABLE_SIZE)
        self.factory_reset()
        self._set("id", servo_id)
        self.online = True
        self.external_motion = False
        self.external_torque_nm = 0.0
        self.forced_error = 0  # fault injection: bits OR'ed into every status
        self.voltage_v = 12.0
        self.temperature_c = 30.0
        self.position_rad = 0.0
        self.velocity_rad_s = 0.0
        self.motor_torque_nm = 0.0
        self.duty: float | None = None  # set by the AX-18A law (a plant's, or the ax18a motion)
        # the ax18a motion's settings (the registers fill them in) and internal goal [rad]
        self._ax = settings_from_registers(friction_nm=self.model.friction_nm,
                                           stall_torque_nm=self.model.stall_torque_nm,
                                           no_load_speed_rad_s=self.model.no_load_speed_rad_s,
                                           overload_s=self.model.overload_delay_s)
        self._ax_goal = 0.0
        self._saturated_s = 0.0
        self._overload = False
        self._shutdown = False
        self._pending: tuple[int, bytes] | None = None
        # at power-up the goal is the present position: enabling torque does not move it
        self._set("goal_position", t.rad_to_ticks(self.position_rad))
        self._refresh_present()

    # -- table ---------------------------------------------------------------------------------

    def factory_reset(self) -> None:
        """Every entry to its factory default (ID 1 included, as the real FACTORY_RESET)."""
        for e in t.CONTROL_TABLE:
            self._set(e.name, e.default)

    def power_cycle(self) -> None:
        """RAM back to its power-up values (torque off); EEPROM kept."""
        for e in t.CONTROL_TABLE:
            if e.area == "RAM" and e.access == "RW":
                self._set(e.name, e.default)
        self._set("torque_limit", self.get("max_torque"))
        self._set("goal_position", t.rad_to_ticks(self.position_rad))
        self._overload = self._shutdown = False
        self._pending = None

    def get(self, name: str) -> int:
        e = t.BY_NAME[name]
        if e.size == 1:
            return self.table[e.address]
        return t.word(self.table[e.address], self.table[e.address + 1])

    def _set(self, name: str, value: int) -> None:
        e = t.BY_NAME[name]
        self.table[e.address] = value & 0xFF
        if e.size == 2:
            self.table[e.address + 1] = (value >> 8) & 0xFF

    @property
    def servo_id(self) -> int:
        return self.get("id")

    def read(self, address: int, length: int) -> tuple[bytes, int]:
        """(data, error bits) of a READ; past the table the data is zero and range is set."""
        self._refresh_present()
        end = address + length
        error = self.status_error()
        if length == 0 or end > t.TABLE_SIZE:
            error |= _RANGE
        data = bytes(self.table[address:min(end, t.TABLE_SIZE)])
        return data + bytes(length - len(data)), error

    def check_write(self, address: int, data: bytes) -> tuple[int, list[tuple[t.Entry, int]]]:
        """Validate a write: (error bits, [(entry, new value)]); nothing is applied."""
        if not data or address + len(data) > t.TABLE_SIZE:
            return _RANGE, []
        image = bytearray(self.table)
        image[address: address + len(data)] = data
        touched: list[tuple[t.Entry, int]] = []
        for e in t.CONTROL_TABLE:
            if e.address + e.size <= address or e.address >= address + len(data):
                continue
            value = image[e.address] if e.size == 1 else t.word(
                image[e.address], image[e.address + 1])
            if value == self.get(e.name) and not e.writable:
                continue  # read-only bytes inside a block write that leaves them alone
            if not e.writable or not e.lo <= value <= e.hi:
                return _RANGE, []
            if e.area == "EEPROM" and self.get("lock"):
                return _RANGE, []
            touched.append((e, value))
        covered = {a for e, _ in touched for a in range(e.address, e.address + e.size)}
        gaps = [a for a in range(address, address + len(data))
                if a not in covered and t.entry_covering(a) is None]
        if gaps:
            return _RANGE, []
        return 0, touched

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; returns the error bits of its status (table unchanged on error)."""
        error, touched = self.check_write(address, data)
        if error:
            return error | self.status_error()
        for e, value in touched:
            error |= self._apply(e, value)
        return error | self.status_error()

    def _apply(self, e: t.Entry, value: int) -> int:
        error = 0
        if e.name == "goal_position":
            cw, ccw = self.get("cw_angle_limit"), self.get("ccw_angle_limit")
            joint_mode = cw or ccw
            if joint_mode and not cw <= value <= ccw:
                value = min(ccw, max(cw, value))
                error |= _ANGLE
        if e.name == "torque_limit" and value > 0:
            # writing a non-zero torque limit re-arms a servo after an alarm shutdown
            self._shutdown = False
            self._overload = False
            self._saturated_s = 0.0
        self._set(e.name, value)
        return error

    def reg_write(self, address: int, data: bytes) -> int:
        error, _ = self.check_write(address, data)
        if not error:
            self._pending = (address, bytes(data))
            self._set_ro("registered", 1)
        return error | self.status_error()

    def action(self) -> int:
        if self._pending is None:
            return _INSTRUCTION | self.status_error()
        address, data = self._pending
        self._pending = None
        self._set_ro("registered", 0)
        return self.write(address, data)

    def _set_ro(self, name: str, value: int) -> None:
        self._set(name, value)

    # -- conditions ----------------------------------------------------------------------------

    def status_error(self) -> int:
        """Error bits that stand for conditions (voltage, heat, overload, injected)."""
        error = self.forced_error
        v10 = round(self.voltage_v * 10)
        if not self.get("min_voltage_limit") <= v10 <= self.get("max_voltage_limit"):
            error |= _VOLTAGE
        if self.temperature_c > self.get("temperature_limit"):
            error |= _OVERHEAT
        if self._overload:
            error |= _OVERLOAD
        return error

    def _check_alarm_shutdown(self) -> None:
        if self.status_error() & self.get("alarm_shutdown") & ~_RANGE & 0x7F:
            self._shutdown = True
            self._set("torque_limit", 0)

    def torque_limit_nm(self) -> float:
        return t.torque_limit_to_fraction(self.get("torque_limit")) * self.model.stall_torque_nm

    def torque_active(self) -> bool:
        return bool(self.get("torque_enable")) and self.get("torque_limit") > 0

    def command(self) -> ServoCommand:
        return ServoCommand(
            goal_rad=t.ticks_to_rad(self.get("goal_position")),
            speed_limit_rad_s=t.moving_speed_to_rad_s(self.get("moving_speed")),
            torque_enabled=bool(self.get("torque_enable")),
            torque_limit_nm=self.torque_limit_nm(),
            registers={name: self.get(name) for name in _PLANT_REGISTERS},
        )

    # -- motion --------------------------------------------------------------------------------

    def step(self, dt: float) -> None:
        """Advance the first-order servo by dt [s] (no-op for plant-driven motion)."""
        if dt <= 0.0:
            return
        m = self.model
        if not self.external_motion and m.law == "ax18a":
            self._step_ax18a(dt)
        elif not self.external_motion:
            ext = self.external_torque_nm
            lim = self.torque_limit_nm() if self.torque_active() else 0.0
            saturated = False
            if self.torque_active() and abs(ext) <= lim:
                goal = t.ticks_to_rad(self.get("goal_position"))
                v_max = m.no_load_speed_rad_s * max(0.0, 1.0 - abs(ext) / m.stall_torque_nm)
                v_max = min(v_max, t.moving_speed_to_rad_s(self.get("moving_speed")))
                dx = (goal - self.position_rad) * (1.0 - math.exp(-dt / m.tau_s))
                dx = max(-v_max * dt, min(v_max * dt, dx))
                self.motor_torque_nm = -ext
            else:
                # back-driven: the excess torque moves the output along the torque-speed line
                self.motor_torque_nm = -math.copysign(lim, ext) if lim else 0.0
                excess = ext + self.motor_torque_nm
                dx = excess / m.stall_torque_nm * m.no_load_speed_rad_s * dt
                saturated = self.torque_active()
            lo, hi = t.servo_range_rad()
            new = min(hi, max(lo, self.position_rad + dx))
            self.velocity_rad_s = (new - self.position_rad) / dt
            self.position_rad = new
            self._saturated_s = self._saturated_s + dt if saturated else 0.0
            if self._saturated_s >= m.overload_delay_s:
                self._overload = True
        self._check_alarm_shutdown()
        self._refresh_present()

    def _step_ax18a(self, dt: float) -> None:
        """dt [s] of the AX-18A model on this servo's registers (servo frame), in steps of at
        most 0.5 ms: the law's torque, implicit in its back-EMF, and the external torque move
        the load; goal at up to the moving speed."""
        m = self.model
        ax = with_registers(self._ax, {n: self.get(n) for n in _PLANT_REGISTERS},
                            t.moving_speed_to_rad_s(self.get("moving_speed")))
        self._ax = ax
        goal = t.ticks_to_rad(self.get("goal_position"))
        powered = self.torque_active() and not self._shutdown
        n = max(1, math.ceil(dt / _AX_STEP_S - 1e-9))
        h = dt / n
        lo, hi = t.servo_range_rad()
        if not powered:  # a profile starts from where the output is when torque comes on
            self._ax_goal = self.position_rad
        for _ in range(n):
            step = ax.moving_speed * h
            self._ax_goal += goal - self._ax_goal if math.isinf(step) else min(
                max(goal - self._ax_goal, -step), step)
            u, damping, duty = joint_drive(self.position_rad, self.velocity_rad_s,
                                           self._ax_goal, powered, 0, ax, h, ax.slope_cw,
                                           ax.slope_ccw)
            acc = (u + self.external_torque_nm) / (m.load_inertia_kg_m2 + damping)
            self.motor_torque_nm = u - damping * acc
            self.velocity_rad_s += h * acc
            self.position_rad += h * self.velocity_rad_s
            if not lo <= self.position_rad <= hi:  # the horn's mechanical stop
                self.position_rad = min(hi, max(lo, self.position_rad))
                self.velocity_rad_s = 0.0
            self.duty = duty
        at_limit = powered and ax.max_duty > 0 and abs(self.duty) >= ax.max_duty * (1 - 1e-9)
        self._saturated_s = self._saturated_s + dt if at_limit else 0.0
        if self._saturated_s >= m.overload_delay_s:
            self._overload = True

    def set_present_state(self, position_rad: float, velocity_rad_s: float,
                          torque_nm: float, duty: float | None = None,
                          overload: bool = False) -> None:
        """A plant's servo: its position [rad], speed [rad/s], motor torque [N m] and, from
        a plant that runs the AX-18A law, its PWM duty (-1..1; the load register then reports
        it, as the real servo does) and whether it has overloaded (the error bit, and the
        alarm shutdown when alarm_shutdown has it)."""
        self.position_rad = position_rad
        self.velocity_rad_s = velocity_rad_s
        self.motor_torque_nm = torque_nm
        self.duty = duty
        if overload and not self._overload:
            self._overload = True
            self._check_alarm_shutdown()
        self._refresh_present()

    def _refresh_present(self) -> None:
        self._set("present_position", t.rad_to_ticks(self.position_rad))
        self._set("present_speed", t.rad_s_to_present_speed(self.velocity_rad_s))
        self._set("present_load", t.nm_to_load(self.motor_torque_nm, self.model.stall_torque_nm)
                  if self.duty is None else int(load_register(self.duty)))
        self._set("present_voltage", int(round(self.voltage_v * 10)) & 0xFF)
        self._set("present_temperature", int(round(self.temperature_c)) & 0xFF)
        moving = abs(self.velocity_rad_s) > 1e-3 or abs(
            self.get("goal_position") - self.get("present_position")) > self.get(
            "ccw_compliance_margin")
        self._set("moving", int(moving and self.torque_active()))


# ---------------------------------------------------------------------------------------------
