"""The Dynamixel AX-18A's registers and motor figures as the model and the driver share them.

Plain Python (no numba), so that the driver's control table (rlg_nodes.drivers.ax18_table),
the parameter checks and the command line can use the register encodings without loading
the compiler: the position grid (ticks 0..1023 over 300 degrees, 512 = 0 rad, CCW positive),
the speed and load units with their direction bit, the motor at the rated 12 V, and the
torque a load and a speed register stand for.

rlg_sim.model.ax18a compiles position_ticks, signed_register and register_value from this
very code for the physics step (one definition); torque_from_registers is compiled there too
on the compiled encodings (its two lines are the same as here; test_startup_imports checks
that every register value gives the same in both).
"""

from __future__ import annotations

import math

#: Position register: 1023 ticks over 300 degrees, tick 512 is the servo's 0 rad.
TICKS_MAX = 1023
TICK_CENTRE = 512
RAD_PER_TICK = math.radians(300.0) / TICKS_MAX
#: Present and moving speed unit: 0.111 rpm; 10 bits of magnitude.
RAD_S_PER_SPEED_UNIT = 0.111 * 2.0 * math.pi / 60.0
#: Present load and the torque registers: 1023 = 100 % duty (full scale).
LOAD_MAGNITUDE_MAX = 1023
#: Bit 10 of present speed / present load: set = clockwise (negative in the servo frame).
DIRECTION_BIT = 1 << 10
#: Motor figures at the rated 12 V: stall torque [N m] (18 kgf cm, the paper's Table 1; the
#: datasheet's "1.8 N m" is the same figure rounded) and no-load speed (97 rpm).
RATED_VOLTAGE_V = 12.0
STALL_TORQUE_NM = 1.76
NO_LOAD_SPEED_RAD_S = 97.0 * 2.0 * math.pi / 60.0
#: The speed register's largest magnitude [rad/s] (1023 units of 0.111 rpm).
SPEED_REGISTER_MAX_RAD_S = 1023 * RAD_S_PER_SPEED_UNIT
#: The overload bit of the status error byte and of the alarm_shutdown register (bit 5).
OVERLOAD_BIT = 1 << 5


def effective_slope(register: int) -> int:
    """The compliance slope [ticks] a slope register value acts as: its highest power of
    two, 2 for 0-3 (the manuals' 7 steps 2, 4, 8, 16, 32, 64, 128; 254 acts as 128)."""
    if not 0 <= register <= 254:
        raise ValueError(f"compliance slope {register!r}: expected 0..254")
    return max(2, 1 << (int(register).bit_length() - 1)) if register >= 2 else 2


# -- the register encodings (rlg_sim.model.ax18a compiles the first three from this code) ----
def position_ticks(servo_rad: float) -> int:
    """The present position register of a servo angle [rad] (rounded, 0..1023)."""
    ticks = round(servo_rad / RAD_PER_TICK + TICK_CENTRE)
    return int(min(TICKS_MAX, max(0, ticks)))


def signed_register(units: float) -> int:
    """A signed magnitude as the speed and load registers hold it: 10 bits of |units|
    (rounded, at most 1023) and DIRECTION_BIT when negative."""
    magnitude = int(min(1023.0, round(abs(units))))
    return magnitude | DIRECTION_BIT if units < 0 and magnitude else magnitude


def register_value(raw: int) -> int:
    """The signed units of a speed or load register (bit 10 set: negative)."""
    magnitude = raw & 0x3FF
    return -magnitude if raw & DIRECTION_BIT else magnitude


def torque_from_registers(load_raw: int, speed_raw: int, stall_nm: float,
                          emf_nm_s: float) -> float:
    """The motor torque [N m] (servo frame) that a load and a speed register stand for: the
    duty through the torque-speed line, stall (duty) - emf (omega), friction left out (the
    bridge does not know it). stall_nm at the present supply voltage."""
    duty = register_value(load_raw) / LOAD_MAGNITUDE_MAX
    omega = register_value(speed_raw) * RAD_S_PER_SPEED_UNIT
    return stall_nm * duty - emf_nm_s * omega


def reportable_effort_bound_nm(stall_torque_nm: float = STALL_TORQUE_NM,
                               no_load_speed_rad_s: float = NO_LOAD_SPEED_RAD_S,
                               max_voltage_v: float = 25.0) -> float:
    """The largest |torque| [N m] torque_from_registers gives for any register values: full
    duty at the highest supply the voltage register can show (25.0 V) against the fastest
    speed the speed register holds."""
    return (stall_torque_nm * max_voltage_v / RATED_VOLTAGE_V
            + stall_torque_nm / no_load_speed_rad_s * SPEED_REGISTER_MAX_RAD_S)
