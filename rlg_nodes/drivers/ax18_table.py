"""The Dynamixel AX-18A control table and status error bits as data, and its unit conversions.

Everything here is plain Python (no ROS, no SDK): the bus layer, the servo emulator and the
tests share one description of the servo.

Frames and units
- Servo frame: ticks 0..1023 span 300 degrees, tick 512 is the servo's 0 rad, and positive
  angles are counter-clockwise (CCW, increasing ticks) seen from the horn, as in the manual.
- Joint frame: joint = direction * (servo - zero_offset), radians, per joint
  (:class:`JointCalibration`); efforts and velocities get the same sign.
- Speeds in rad/s, torques in N m, temperatures in deg C, voltages in V.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

# The servo's physical facts and register encodings are the model's (one definition): the
# position grid, the speed and load units, the direction bit, the motor figures. Its plain
# Python part, without the compiler, so that parameter checks and `rlg --help` stay quick.
from rlg_sim.model.ax18a_registers import (  # noqa: F401 - re-exported: the table's units
    DIRECTION_BIT,
    LOAD_MAGNITUDE_MAX,
    NO_LOAD_SPEED_RAD_S,
    RAD_PER_TICK,
    RAD_S_PER_SPEED_UNIT,
    RATED_VOLTAGE_V,
    STALL_TORQUE_NM,
    TICK_CENTRE,
    TICKS_MAX,
    position_ticks,
    register_value,
    signed_register,
    torque_from_registers,
)
from rlg_sim.model.ax18a_registers import reportable_effort_bound_nm as _effort_bound

#: Model number an AX-18A reports at address 0.
AX18_MODEL_NUMBER = 18

#: Speed unit of moving/present speed: about 0.111 rpm a unit; 10 bits of magnitude.
RPM_PER_SPEED_UNIT = 0.111
SPEED_MAGNITUDE_MAX = 1023
#: Baud rates the SDK's PortHandler accepts (its getCFlagBaud list); others make
#: setBaudRate return False, so AX rates like 200k/250k/400k cannot be used through it.
SDK_BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                  1000000, 1152000, 2000000, 2500000, 3000000, 3500000, 4000000)

#: Return delay time register unit [s] (2 us).
RETURN_DELAY_UNIT_S = 2e-6

BROADCAST_ID = 0xFE
MAX_SERVO_ID = 0xFD  # 253 is the highest id a status packet may carry


# ---------------------------------------------------------------------------------------------
# Status error bits


@dataclass(frozen=True)
class ErrorBit:
    bit: int
    name: str
    meaning: str

    @property
    def mask(self) -> int:
        return 1 << self.bit


ERROR_BITS: tuple[ErrorBit, ...] = (
    ErrorBit(0, "input_voltage", "supply voltage outside the min/max voltage limits"),
    ErrorBit(1, "angle_limit", "goal position written outside the CW/CCW angle limits"),
    ErrorBit(2, "overheating", "internal temperature above the temperature limit"),
    ErrorBit(3, "range", "instruction value out of the allowed range"),
    ErrorBit(4, "checksum", "instruction packet checksum incorrect"),
    ErrorBit(5, "overload", "load cannot be held with the set torque limit"),
    ErrorBit(6, "instruction", "undefined instruction, or ACTION without REG_WRITE"),
)
ERROR_MASK: dict[str, int] = {b.name: b.mask for b in ERROR_BITS}


def decode_error_bits(error: int) -> tuple[str, ...]:
    """Names of every bit set in a status error byte, lowest bit first.

    Unlike the SDK's getRxPacketError (which names only the lowest set bit), several bits at
    once are all reported. Bit 7 is not defined for Protocol 1.0 and is named "bit7".
    """
    if not 0 <= error <= 0xFF:
        raise ValueError(f"error byte {error!r}: expected 0..255")
    names = [b.name for b in ERROR_BITS if error & b.mask]
    if error & 0x80:
        names.append("bit7")
    return tuple(names)


def encode_error_bits(names: Iterable[str]) -> int:
    """The error byte with the named bits set (inverse of decode_error_bits)."""
    value = 0
    for name in names:
        if name not in ERROR_MASK:
            raise ValueError(f"unknown error bit {name!r}: expected one of {', '.join(ERROR_MASK)}")
        value |= ERROR_MASK[name]
    return value


# ---------------------------------------------------------------------------------------------
# Conversions (servo frame)


def ticks_to_rad(ticks: int | float) -> float:
    """Servo angle [rad] of a position register value (512 = 0 rad, CCW positive)."""
    return (ticks - TICK_CENTRE) * RAD_PER_TICK


def rad_to_ticks(rad: float) -> int:
    """Position register value (0..1023, rounded and clamped) for a servo angle [rad]."""
    if not math.isfinite(rad):
        raise ValueError(f"servo angle {rad!r} rad: expected a finite number")
    return int(position_ticks(float(rad)))


def servo_range_rad() -> tuple[float, float]:
    """The servo angles [rad] of ticks 0 and 1023."""
    return ticks_to_rad(0), ticks_to_rad(TICKS_MAX)


#: The largest |zero offset| of a joint's calibration [rad] (servo_bridge's zero_offsets_rad).
MAX_ZERO_OFFSET_RAD = 2.7


def reportable_joint_bound_rad() -> float:
    """The largest |joint angle| [rad] a calibrated servo can report: half its 300 degree
    span plus the largest zero offset (joint = direction (servo - offset))."""
    return max(abs(a) for a in servo_range_rad()) + MAX_ZERO_OFFSET_RAD


def reportable_effort_bound_nm(stall_torque_nm: float = STALL_TORQUE_NM,
                               no_load_speed_rad_s: float = NO_LOAD_SPEED_RAD_S) -> float:
    """The largest |effort| [N m] servo_bridge can publish: the load register's full duty at
    the highest supply the voltage register shows, against the fastest speed the speed
    register holds (Feedback.effort_nm corrects the load for the back-EMF)."""
    return _effort_bound(stall_torque_nm, no_load_speed_rad_s)


def _signed(raw: int, what: str) -> int:
    if not 0 <= raw <= 2047:
        raise ValueError(f"{what} register {raw!r}: expected 0..2047 (10 bits + direction bit)")
    return int(register_value(raw))


def _to_signed_register(units: float) -> int:
    return int(signed_register(float(units)))


def speed_to_rad_s(raw: int) -> float:
    """Present speed register -> servo angular velocity [rad/s] (bit 10 set = CW = negative)."""
    return _signed(raw, "present speed") * RAD_S_PER_SPEED_UNIT


def rad_s_to_present_speed(rad_s: float) -> int:
    """Servo angular velocity [rad/s] -> present speed register (magnitude + direction bit)."""
    return _to_signed_register(rad_s / RAD_S_PER_SPEED_UNIT)


def rad_s_to_speed(rad_s: float | None) -> int:
    """A speed limit [rad/s] -> moving speed register (1..1023; 0 = no limit).

    None, inf or NaN mean no limit (0); the magnitude is used; a limit so small it would round
    to 0 becomes 1 (the slowest speed), because 0 would mean full speed.
    """
    if rad_s is None or not math.isfinite(rad_s):
        return 0
    units = round(abs(rad_s) / RAD_S_PER_SPEED_UNIT)
    return int(min(SPEED_MAGNITUDE_MAX, max(1, units)))


def moving_speed_to_rad_s(raw: int) -> float:
    """Moving speed register -> speed limit [rad/s]; 0 (no limit) gives inf."""
    if not 0 <= raw <= SPEED_MAGNITUDE_MAX:
        raise ValueError(f"moving speed {raw!r}: expected 0..1023")
    return math.inf if raw == 0 else raw * RAD_S_PER_SPEED_UNIT


def load_to_nm(raw: int, stall_torque_nm: float = STALL_TORQUE_NM) -> float:
    """Present load register -> motor torque [N m] in the servo frame.

    Load is a fraction of the maximum torque (1023 = 100 %); bit 10 set = the motor pushes CW
    (negative). ROBOTIS infers it from the drive current: good for changes, not a true torque.
    """
    return _signed(raw, "present load") / LOAD_MAGNITUDE_MAX * stall_torque_nm


def nm_to_load(nm: float, stall_torque_nm: float = STALL_TORQUE_NM) -> int:
    """Motor torque [N m] in the servo frame -> present load register (saturates at 100 %)."""
    return _to_signed_register(nm / stall_torque_nm * LOAD_MAGNITUDE_MAX)


def torque_limit_to_fraction(raw: int) -> float:
    """Torque limit / max torque register -> fraction of the stall torque (0..1)."""
    return raw / LOAD_MAGNITUDE_MAX


def fraction_to_torque_limit(fraction: float) -> int:
    """Fraction of the stall torque (0..1) -> torque limit register."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"torque limit fraction {fraction!r}: expected 0..1")
    return int(round(fraction * LOAD_MAGNITUDE_MAX))


def voltage_to_v(raw: int) -> float:
    """Present voltage register (0.1 V units) -> volts."""
    return raw / 10.0


def baud_register_to_bit_s(raw: int) -> float:
    """Baud rate register -> bit/s (2 Mbit/s / (raw + 1); 1 = 1 Mbit/s, 34 = 57.6 kbit/s)."""
    if not 0 <= raw <= 254:
        raise ValueError(f"baud register {raw!r}: expected 0..254")
    return 2_000_000 / (raw + 1)


def return_delay_to_s(raw: int) -> float:
    """Return delay time register -> seconds (2 us units)."""
    return raw * RETURN_DELAY_UNIT_S


def us_to_return_delay(us: float) -> int:
    """Return delay [us] -> register value (2 us units, 0..254)."""
    if not 0 <= us <= 508:
        raise ValueError(f"return delay {us!r} us: expected 0..508 us")
    return int(round(us / 2.0))


def word(lo: int, hi: int) -> int:
    return lo | (hi << 8)


# ---------------------------------------------------------------------------------------------
# The control table


def _ratio(scale: float) -> Callable[[int], float]:
    return lambda raw: raw * scale


def _identity(raw: int) -> float:
    return float(raw)


@dataclass(frozen=True)
class Entry:
    """One control-table item.

    address/size in bytes (size 1 or 2, little-endian); access "R" or "RW"; area "EEPROM"
    (kept over power cycles) or "RAM" (reset at power-up); default is the factory value in
    raw units; lo/hi the values a WRITE may carry (outside: the range error); to_si converts
    the raw value to SI units (unit names them), None for plain numbers and flags.
    """

    name: str
    address: int
    size: int
    access: str
    area: str
    default: int
    lo: int = 0
    hi: int = 0
    unit: str = ""
    to_si: Callable[[int], float] | None = None

    @property
    def writable(self) -> bool:
        return self.access == "RW"


def _e(name: str, address: int, size: int, access: str, area: str, default: int,
       lo: int = 0, hi: int | None = None, unit: str = "",
       to_si: Callable[[int], float] | None = None) -> Entry:
    if hi is None:
        hi = 0xFF if size == 1 else 0xFFFF
    return Entry(name, address, size, access, area, default, lo, hi, unit, to_si)


_TICK = ticks_to_rad
_DELAY = return_delay_to_s
_VOLT = voltage_to_v
_TORQUE = torque_limit_to_fraction

#: The AX-18A control table (ROBOTIS e-Manual, AX-18A); SI units after conversion.
CONTROL_TABLE: tuple[Entry, ...] = (
    _e("model_number", 0, 2, "R", "EEPROM", AX18_MODEL_NUMBER),
    _e("firmware_version", 2, 1, "R", "EEPROM", 0),
    _e("id", 3, 1, "RW", "EEPROM", 1, 0, MAX_SERVO_ID),
    _e("baud_rate", 4, 1, "RW", "EEPROM", 1, 0, 254, "bit/s", baud_register_to_bit_s),
    _e("return_delay_time", 5, 1, "RW", "EEPROM", 250, 0, 254, "s", _DELAY),
    _e("cw_angle_limit", 6, 2, "RW", "EEPROM", 0, 0, 1023, "rad", _TICK),
    _e("ccw_angle_limit", 8, 2, "RW", "EEPROM", 1023, 0, 1023, "rad", _TICK),
    _e("temperature_limit", 11, 1, "RW", "EEPROM", 75, 0, 99, "deg C", _identity),
    _e("min_voltage_limit", 12, 1, "RW", "EEPROM", 60, 50, 250, "V", _VOLT),
    _e("max_voltage_limit", 13, 1, "RW", "EEPROM", 140, 50, 250, "V", _VOLT),
    _e("max_torque", 14, 2, "RW", "EEPROM", 983, 0, 1023, "fraction of stall", _TORQUE),
    _e("status_return_level", 16, 1, "RW", "EEPROM", 2, 0, 2),
    _e("alarm_led", 17, 1, "RW", "EEPROM", 36, 0, 127, "error bits"),
    _e("alarm_shutdown", 18, 1, "RW", "EEPROM", 36, 0, 127, "error bits"),
    _e("torque_enable", 24, 1, "RW", "RAM", 0, 0, 1),
    _e("led", 25, 1, "RW", "RAM", 0, 0, 1),
    _e("cw_compliance_margin", 26, 1, "RW", "RAM", 1, 0, 255, "rad", _ratio(RAD_PER_TICK)),
    _e("ccw_compliance_margin", 27, 1, "RW", "RAM", 1, 0, 255, "rad", _ratio(RAD_PER_TICK)),
    _e("cw_compliance_slope", 28, 1, "RW", "RAM", 32, 0, 254),
    _e("ccw_compliance_slope", 29, 1, "RW", "RAM", 32, 0, 254),
    _e("goal_position", 30, 2, "RW", "RAM", 0, 0, 1023, "rad", _TICK),
    _e("moving_speed", 32, 2, "RW", "RAM", 0, 0, 1023, "rad/s (0 = no limit)",
       moving_speed_to_rad_s),
    # at power-up the torque limit is copied from max_torque (14)
    _e("torque_limit", 34, 2, "RW", "RAM", 983, 0, 1023, "fraction of stall", _TORQUE),
    _e("present_position", 36, 2, "R", "RAM", 0, unit="rad", to_si=_TICK),
    _e("present_speed", 38, 2, "R", "RAM", 0, unit="rad/s", to_si=speed_to_rad_s),
    _e("present_load", 40, 2, "R", "RAM", 0, unit="N m", to_si=load_to_nm),
    _e("present_voltage", 42, 1, "R", "RAM", 120, unit="V", to_si=_VOLT),
    _e("present_temperature", 43, 1, "R", "RAM", 30, unit="deg C", to_si=_identity),
    _e("registered", 44, 1, "R", "RAM", 0),
    _e("moving", 46, 1, "R", "RAM", 0),
    _e("lock", 47, 1, "RW", "RAM", 0, 0, 1),
    _e("punch", 48, 2, "RW", "RAM", 32, 0, 1023),
)

BY_NAME: dict[str, Entry] = {e.name: e for e in CONTROL_TABLE}
#: Bytes the table spans (addresses 0..49).
TABLE_SIZE = max(e.address + e.size for e in CONTROL_TABLE)

#: The registers of the servos' position control that the parameter file sets (its servo.*
#: keys, which the simulation's AX-18A model runs: rlg_sim.model.ax18a): RAM 26-29 and 48, EEPROM
#: 14 and 18.
COMPLIANCE_REGISTERS = ("cw_compliance_margin", "ccw_compliance_margin", "cw_compliance_slope",
                        "ccw_compliance_slope", "punch", "max_torque", "alarm_shutdown")

#: The block the bridge reads every cycle: position, speed, load, voltage, temperature.
FEEDBACK_ADDRESS = BY_NAME["present_position"].address
FEEDBACK_LENGTH = 8


def registers_from_block(data: Sequence[int], start: int = 0) -> dict[str, int]:
    """Raw values by name of every entry wholly inside a block read of `data` from address
    `start` (words little-endian), e.g. the whole table read from address 0."""
    end = start + len(data)
    out = {}
    for e in CONTROL_TABLE:
        if start <= e.address and e.address + e.size <= end:
            k = e.address - start
            out[e.name] = data[k] if e.size == 1 else word(data[k], data[k + 1])
    return out


def entry_covering(address: int) -> Entry | None:
    """The entry that holds byte `address` (first or second byte), or None (a gap)."""
    for e in CONTROL_TABLE:
        if e.address <= address < e.address + e.size:
            return e
    return None


@dataclass(frozen=True)
class Feedback:
    """The 8-byte block from address 36, decoded to the servo frame.

    position_rad, velocity_rad_s; torque_nm: the load register read as a torque (duty times
    the stall torque, what the register's name suggests); effort_nm: the motor torque the
    load and speed registers stand for (the duty at the present supply voltage through the
    torque-speed line, less the back-EMF of the present speed; rlg_sim.model.ax18a), which is what
    servo_bridge publishes; voltage_v, temperature_c; the raw register values are kept for
    diagnostics.
    """

    position_ticks: int
    speed_raw: int
    load_raw: int
    voltage_v: float
    temperature_c: int
    position_rad: float
    velocity_rad_s: float
    torque_nm: float
    effort_nm: float


def decode_feedback(data: Sequence[int], stall_torque_nm: float = STALL_TORQUE_NM,
                    no_load_speed_rad_s: float = NO_LOAD_SPEED_RAD_S) -> Feedback:
    """Decode the 8 bytes read from address 36 (see :data:`FEEDBACK_LENGTH`); the motor
    figures are at 12 V (the present voltage scales the stall torque)."""
    if len(data) != FEEDBACK_LENGTH:
        raise ValueError(f"feedback block of {len(data)} bytes: expected {FEEDBACK_LENGTH}")
    pos = word(data[0], data[1])
    speed = word(data[2], data[3])
    load = word(data[4], data[5])
    voltage = voltage_to_v(data[6])
    # Out-of-range words (only from a corrupt packet that still passed the checksum) are
    # masked to the register's 11 bits rather than raising in the cycle.
    speed, load = speed & 0x7FF, load & 0x7FF
    return Feedback(
        position_ticks=pos,
        speed_raw=word(data[2], data[3]),
        load_raw=word(data[4], data[5]),
        voltage_v=voltage,
        temperature_c=data[7],
        position_rad=ticks_to_rad(min(pos, TICKS_MAX)),
        velocity_rad_s=speed_to_rad_s(speed),
        torque_nm=load_to_nm(load, stall_torque_nm),
        effort_nm=float(torque_from_registers(load, speed,
                                              stall_torque_nm * voltage / RATED_VOLTAGE_V,
                                              stall_torque_nm / no_load_speed_rad_s)),
    )


# ---------------------------------------------------------------------------------------------
# Joint calibration


@dataclass(frozen=True)
class JointCalibration:
    """How one joint sits on its servo.

    joint = direction * (servo - zero_offset_rad); direction is +1 or -1 (a mirrored mount);
    lower_rad/upper_rad are the joint limits in the joint frame and must map inside the servo's
    300 degrees.
    """

    name: str
    servo_id: int
    zero_offset_rad: float = 0.0
    direction: int = 1
    lower_rad: float = -2.6
    upper_rad: float = 2.6

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise ValueError(f"{self.name}: direction {self.direction!r}: expected 1 or -1")
        if not 0 <= self.servo_id <= MAX_SERVO_ID:
            raise ValueError(f"{self.name}: servo id {self.servo_id!r}: expected "
                             f"0..{MAX_SERVO_ID}")
        for what in ("zero_offset_rad", "lower_rad", "upper_rad"):
            if not math.isfinite(getattr(self, what)):
                raise ValueError(f"{self.name}: {what} must be finite")
        if not self.lower_rad < self.upper_rad:
            raise ValueError(f"{self.name}: lower limit {self.lower_rad:g} rad must be below "
                             f"upper limit {self.upper_rad:g} rad")
        lo, hi = servo_range_rad()
        for limit in (self.lower_rad, self.upper_rad):
            servo = self.servo_from_joint(limit)
            if not lo - 1e-9 <= servo <= hi + 1e-9:
                raise ValueError(
                    f"{self.name}: joint limit {limit:g} rad is servo angle {servo:g} rad, "
                    f"outside the servo's range [{lo:.4f}, {hi:.4f}] rad (check zero offset)"
                )

    def joint_from_servo(self, servo_rad: float) -> float:
        return self.direction * (servo_rad - self.zero_offset_rad)

    def servo_from_joint(self, joint_rad: float) -> float:
        return self.zero_offset_rad + self.direction * joint_rad

    def joint_to_ticks(self, joint_rad: float) -> int:
        return rad_to_ticks(self.servo_from_joint(joint_rad))

    def ticks_to_joint(self, ticks: int) -> float:
        return self.joint_from_servo(ticks_to_rad(ticks))

    def clamp(self, joint_rad: float) -> float:
        return min(self.upper_rad, max(self.lower_rad, joint_rad))


class JointMap:
    """The joints of the bus, in order; maps joint names to calibrations and servo ids."""

    def __init__(self, joints: Sequence[JointCalibration]) -> None:
        names = [j.name for j in joints]
        ids = [j.servo_id for j in joints]
        if len(set(names)) != len(names):
            raise ValueError(f"joint names must be unique, got {names}")
        if len(set(ids)) != len(ids):
            raise ValueError(f"servo ids must be unique, got {ids}")
        self.joints: tuple[JointCalibration, ...] = tuple(joints)
        self.index: dict[str, int] = {n: i for i, n in enumerate(names)}

    @classmethod
    def from_parameters(cls, names: Sequence[str], p: Mapping[str, Any]) -> JointMap:
        """The calibration of servo_bridge's parameters (servo_ids, zero_offsets_rad,
        directions, lower_limits_rad, upper_limits_rad: one value per joint of `names`).
        Raises ValueError naming the joint and what is wrong."""
        return cls([
            JointCalibration(name, p["servo_ids"][k], p["zero_offsets_rad"][k],
                             p["directions"][k], p["lower_limits_rad"][k],
                             p["upper_limits_rad"][k])
            for k, name in enumerate(names)])

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def servo_ids(self) -> list[int]:
        return [j.servo_id for j in self.joints]

    def __len__(self) -> int:
        return len(self.joints)

    def __getitem__(self, name: str) -> JointCalibration:
        return self.joints[self.index[name]]


