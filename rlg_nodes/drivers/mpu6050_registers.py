"""MPU-6050 register map and setting tables, as data (InvenSense register map rev 4.2, PS rev 3.4).

The driver and the emulator share these tables: an address, a reset value or a scale factor
lives here once. Everything is plain data; conversions live in :mod:`rlg_nodes.drivers.mpu6050`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

# The g of the datasheet's LSB/g figures (standard gravity, m/s^2), defined once for the
# package; imported here because every count <-> m/s^2 conversion goes through this map.
from rlg_sim.model.units import STANDARD_GRAVITY_M_S2


@dataclass(frozen=True)
class Register:
    """One 8-bit register: name, address, reset value, access ("rw" or "r")."""

    name: str
    address: int
    reset: int = 0x00
    access: str = "rw"
    description: str = ""


#: The registers the driver and emulator use. The datasheet: every register resets to 0x00
#: except PWR_MGMT_1 (0x40, asleep) and WHO_AM_I (0x68).
REGISTERS: tuple[Register, ...] = (
    Register("SELF_TEST_X", 0x0D, description="gyro/accel X self-test trim"),
    Register("SELF_TEST_Y", 0x0E, description="gyro/accel Y self-test trim"),
    Register("SELF_TEST_Z", 0x0F, description="gyro/accel Z self-test trim"),
    Register("SELF_TEST_A", 0x10, description="accel self-test trim, low bits"),
    Register("SMPLRT_DIV", 0x19, description="sample rate = gyro output rate / (1 + div)"),
    Register("CONFIG", 0x1A, description="bits 5:3 EXT_SYNC_SET, bits 2:0 DLPF_CFG"),
    Register("GYRO_CONFIG", 0x1B, description="bits 7:5 self-test, bits 4:3 FS_SEL"),
    Register("ACCEL_CONFIG", 0x1C, description="bits 7:5 self-test, bits 4:3 AFS_SEL"),
    Register("FIFO_EN", 0x23, description="which samples go to the FIFO"),
    Register("I2C_MST_CTRL", 0x24, description="auxiliary I2C master"),
    Register("INT_PIN_CFG", 0x37, description="INT pin behaviour, I2C bypass"),
    Register("INT_ENABLE", 0x38, description="bit 0 DATA_RDY_EN"),
    Register("INT_STATUS", 0x3A, access="r", description="bit 0 DATA_RDY_INT, cleared on read"),
    Register("ACCEL_XOUT_H", 0x3B, access="r"),
    Register("ACCEL_XOUT_L", 0x3C, access="r"),
    Register("ACCEL_YOUT_H", 0x3D, access="r"),
    Register("ACCEL_YOUT_L", 0x3E, access="r"),
    Register("ACCEL_ZOUT_H", 0x3F, access="r"),
    Register("ACCEL_ZOUT_L", 0x40, access="r"),
    Register("TEMP_OUT_H", 0x41, access="r"),
    Register("TEMP_OUT_L", 0x42, access="r"),
    Register("GYRO_XOUT_H", 0x43, access="r"),
    Register("GYRO_XOUT_L", 0x44, access="r"),
    Register("GYRO_YOUT_H", 0x45, access="r"),
    Register("GYRO_YOUT_L", 0x46, access="r"),
    Register("GYRO_ZOUT_H", 0x47, access="r"),
    Register("GYRO_ZOUT_L", 0x48, access="r"),
    Register("SIGNAL_PATH_RESET", 0x68, description="resets the sensor signal paths"),
    Register("USER_CTRL", 0x6A, description="FIFO / I2C master enable and resets"),
    Register("PWR_MGMT_1", 0x6B, reset=0x40,
             description="bit 7 DEVICE_RESET, bit 6 SLEEP, bit 5 CYCLE, bit 3 TEMP_DIS, "
                         "bits 2:0 CLKSEL"),
    Register("PWR_MGMT_2", 0x6C, description="wake-up frequency, per-axis standby"),
    Register("FIFO_COUNTH", 0x72, access="r"),
    Register("FIFO_COUNTL", 0x73, access="r"),
    Register("FIFO_R_W", 0x74),
    Register("WHO_AM_I", 0x75, reset=0x68, access="r", description="bits 6:1 of the address"),
)

REGISTER_BY_NAME: dict[str, Register] = {r.name: r for r in REGISTERS}
REGISTER_BY_ADDRESS: dict[int, Register] = {r.address: r for r in REGISTERS}

#: Register addresses by name: ``Reg.PWR_MGMT_1 == 0x6B``.
Reg = IntEnum("Reg", {r.name: r.address for r in REGISTERS})

#: Size of the register file (addresses 0x00..0x7F).
REGISTER_FILE_SIZE = 0x80

# PWR_MGMT_1 fields
PWR_MGMT_1_DEVICE_RESET = 0x80
PWR_MGMT_1_SLEEP = 0x40
PWR_MGMT_1_CLKSEL_MASK = 0x07
CLKSEL_INTERNAL_8MHZ = 0
CLKSEL_PLL_X_GYRO = 1  # recommended: more stable than the internal oscillator

# CONFIG / GYRO_CONFIG / ACCEL_CONFIG fields
DLPF_CFG_MASK = 0x07
FS_SEL_SHIFT = 3
FS_SEL_MASK = 0x18
INT_STATUS_DATA_RDY = 0x01

#: WHO_AM_I of a genuine MPU-6050 (the same with AD0 high or low).
WHO_AM_I_MPU6050 = 0x68
#: WHO_AM_I values read from boards sold as MPU-6050 that behave like one on the data path.
KNOWN_CLONE_WHO_AM_I: tuple[int, ...] = (0x98,)
#: The two addresses the chip answers on (AD0 low, AD0 high).
I2C_ADDRESSES: tuple[int, ...] = (0x68, 0x69)

#: Data block: accel X, Y, Z, temperature, gyro X, Y, Z; big-endian signed 16-bit each.
DATA_START = Reg.ACCEL_XOUT_H
DATA_LENGTH = 14
DATA_STRUCT_FORMAT = ">7h"
#: smbus2 / Linux SMBus limit for one block transfer.
BLOCK_MAX = 32

#: Temperature in C = raw / TEMP_LSB_PER_C + TEMP_OFFSET_C.
TEMP_LSB_PER_C = 340.0
TEMP_OFFSET_C = 36.53


@dataclass(frozen=True)
class RangeSetting:
    """A full-scale range: its FS_SEL/AFS_SEL code and the sensitivity in LSB per unit."""

    full_scale: int
    code: int
    lsb_per_unit: float


#: Accelerometer ranges, keyed by full scale in g; sensitivity in LSB per g.
ACCEL_RANGES: dict[int, RangeSetting] = {
    2: RangeSetting(2, 0, 16384.0),
    4: RangeSetting(4, 1, 8192.0),
    8: RangeSetting(8, 2, 4096.0),
    16: RangeSetting(16, 3, 2048.0),
}

#: Gyroscope ranges, keyed by full scale in deg/s; sensitivity in LSB per deg/s.
GYRO_RANGES: dict[int, RangeSetting] = {
    250: RangeSetting(250, 0, 131.0),
    500: RangeSetting(500, 1, 65.5),
    1000: RangeSetting(1000, 2, 32.8),
    2000: RangeSetting(2000, 3, 16.4),
}


@dataclass(frozen=True)
class DlpfSetting:
    """One DLPF_CFG row: bandwidths (Hz) and delays (s) of both sensors, gyro output rate (Hz)."""

    cfg: int
    accel_bandwidth_hz: float
    accel_delay_s: float
    gyro_bandwidth_hz: float
    gyro_delay_s: float
    gyro_output_rate_hz: float


#: DLPF_CFG 0..6 (7 is reserved). The sample rate is gyro_output_rate_hz / (1 + SMPLRT_DIV).
DLPF_SETTINGS: dict[int, DlpfSetting] = {
    0: DlpfSetting(0, 260.0, 0.0, 256.0, 0.98e-3, 8000.0),
    1: DlpfSetting(1, 184.0, 2.0e-3, 188.0, 1.9e-3, 1000.0),
    2: DlpfSetting(2, 94.0, 3.0e-3, 98.0, 2.8e-3, 1000.0),
    3: DlpfSetting(3, 44.0, 4.9e-3, 42.0, 4.8e-3, 1000.0),
    4: DlpfSetting(4, 21.0, 8.5e-3, 20.0, 8.3e-3, 1000.0),
    5: DlpfSetting(5, 10.0, 13.8e-3, 10.0, 13.4e-3, 1000.0),
    6: DlpfSetting(6, 5.0, 19.0e-3, 5.0, 18.6e-3, 1000.0),
}

SMPLRT_DIV_MAX = 255

# Noise and offsets (product specification, typical values at 25 C).
#: Accelerometer noise power spectral density, g/sqrt(Hz) (400 ug/sqrt(Hz)).
ACCEL_NOISE_DENSITY_G_PER_SQRT_HZ = 400e-6
#: Gyroscope rate noise spectral density, deg/s/sqrt(Hz).
GYRO_NOISE_DENSITY_DPS_PER_SQRT_HZ = 0.005
#: Gyroscope initial zero-rate output tolerance, +-deg/s.
GYRO_ZERO_RATE_TOLERANCE_DPS = 20.0
#: Gyroscope sensitivity to linear acceleration, deg/s per g.
GYRO_G_SENSITIVITY_DPS_PER_G = 0.1

ACCEL_NOISE_DENSITY_MPS2_PER_SQRT_HZ = ACCEL_NOISE_DENSITY_G_PER_SQRT_HZ * STANDARD_GRAVITY_M_S2
GYRO_NOISE_DENSITY_RAD_S_PER_SQRT_HZ = math.radians(GYRO_NOISE_DENSITY_DPS_PER_SQRT_HZ)
