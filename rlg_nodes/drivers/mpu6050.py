"""MPU-6050 accelerometer/gyroscope driver over an I2C bus object (ROS-free).

The bus is the seam: any object with smbus2's ``read_byte_data``, ``write_byte_data`` and
``read_i2c_block_data`` (a real ``smbus2.SMBus`` or the emulator in
:mod:`rlg_nodes.emulators.mpu6050`). The driver never opens a bus itself.

Readings are in the sensor's own axes and SI units: specific force in m/s^2 (+g on the up
axis at rest, i.e. what the accelerometer measures, not the acceleration), angular rate in
rad/s, temperature in C. :class:`Mounting` maps them to the base's REP 103 axes.

Faults: a failed transfer (OSError, e.g. EIO / EREMOTEIO, or a vanished device) is counted and
retried; a read that still fails raises :class:`Mpu6050IOError`; after a few failed reads in a
row the chip is re-initialised (it may have been power-cycled, which puts it back to sleep).
A sensor whose 14 data bytes stop changing for ``frozen_after_reads`` reads is reported frozen
(:class:`SensorFrozenError`). None of these leaves the driver unusable: the next read retries.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050_registers import Reg

Vec3 = tuple[float, float, float]


class I2cBus(Protocol):
    """The subset of smbus2.SMBus the driver uses."""

    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...


# --------------------------------------------------------------------------- errors


class Mpu6050Error(RuntimeError):
    """Base class of the driver's errors; the message names bus, address and what failed."""


class WhoAmIError(Mpu6050Error):
    """The device at the address is not an (accepted) MPU-6050."""

    def __init__(self, message: str, value: int) -> None:
        super().__init__(message)
        self.value = value


class Mpu6050IOError(Mpu6050Error):
    """Transfers failed after all retries. ``errno`` is that of the last OSError (or None)."""

    def __init__(self, message: str, errno: int | None) -> None:
        super().__init__(message)
        self.errno = errno


class SensorFrozenError(Mpu6050Error):
    """The data registers have not changed for ``frozen_after_reads`` reads."""


class CalibrationError(Mpu6050Error):
    """Gyro calibration was rejected on every attempt (the sensor kept moving)."""


# --------------------------------------------------------------------------- pure conversions

_DATA = struct.Struct(regs.DATA_STRUCT_FORMAT)


def be_int16(high: int, low: int) -> int:
    """Two register bytes (big-endian, two's complement) -> signed integer in [-32768, 32767]."""
    value = ((high & 0xFF) << 8) | (low & 0xFF)
    return value - 0x10000 if value & 0x8000 else value


def decode_data_block(block: Sequence[int]) -> tuple[int, ...]:
    """The 14 bytes from ACCEL_XOUT_H -> 7 signed counts (ax, ay, az, temp, gx, gy, gz)."""
    if len(block) != regs.DATA_LENGTH:
        raise ValueError(f"data block has {len(block)} bytes, expected {regs.DATA_LENGTH}")
    return _DATA.unpack(bytes(block))


def raw_to_mps2(raw: int, lsb_per_g: float) -> float:
    """Accelerometer counts -> specific force in m/s^2 (lsb_per_g from ACCEL_RANGES)."""
    return raw * (regs.STANDARD_GRAVITY_M_S2 / lsb_per_g)


def raw_to_rad_s(raw: int, lsb_per_dps: float) -> float:
    """Gyroscope counts -> angular rate in rad/s (lsb_per_dps from GYRO_RANGES)."""
    return raw * (math.pi / 180.0 / lsb_per_dps)


def raw_to_celsius(raw: int) -> float:
    """Temperature counts -> degrees Celsius (datasheet: raw / 340 + 36.53)."""
    return raw / regs.TEMP_LSB_PER_C + regs.TEMP_OFFSET_C


def sample_rate_hz(dlpf_cfg: int, sample_rate_div: int) -> float:
    """Output data rate in Hz: gyro output rate (8 kHz for DLPF 0, else 1 kHz) / (1 + div)."""
    return regs.DLPF_SETTINGS[dlpf_cfg].gyro_output_rate_hz / (1 + sample_rate_div)


# --------------------------------------------------------------------------- mounting

_AXIS_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


def _parse_axis(name: str, what: str) -> tuple[int, int]:
    if name not in _AXIS_NAMES:
        raise ValueError(f"{what} = {name!r}: expected one of {', '.join(_AXIS_NAMES)}")
    return "xyz".index(name[1]), (1 if name[0] == "+" else -1)


class Mounting:
    """How the sensor sits on the base: which sensor axis points along each base axis.

    Base axes are REP 103 body axes: x forward (the roll axis), y left, z up. ``forward`` names
    the sensor axis (with sign) along base x, ``up`` the one along base z; base y follows
    (right-handed). Example: a board mounted with its y axis forward and z up:
    ``Mounting(forward="+y", up="+z")`` (then base y = sensor -x).
    """

    def __init__(self, forward: str = "+x", up: str = "+z") -> None:
        fi, fs = _parse_axis(forward, "forward")
        ui, us = _parse_axis(up, "up")
        if fi == ui:
            raise ValueError(
                f"mounting forward = {forward!r} and up = {up!r} use the same sensor axis; "
                "expected two different axes"
            )
        f = [0, 0, 0]
        u = [0, 0, 0]
        f[fi] = fs
        u[ui] = us
        # base y (left) = up x forward, in sensor coordinates
        left = [u[1] * f[2] - u[2] * f[1], u[2] * f[0] - u[0] * f[2], u[0] * f[1] - u[1] * f[0]]
        li = next(i for i in range(3) if left[i] != 0)
        self.forward, self.up = forward, up
        #: body[k] = sign[k] * sensor[index[k]]
        self.index = (fi, li, ui)
        self.sign = (float(fs), float(left[li]), float(us))
        #: 3x3 rotation (nested tuples) with body = matrix @ sensor.
        self.matrix = tuple(
            tuple(self.sign[k] if j == self.index[k] else 0.0 for j in range(3)) for k in range(3)
        )

    def to_body(self, v: Sequence[float]) -> Vec3:
        """A vector in sensor axes -> base (REP 103 body) axes."""
        i, s = self.index, self.sign
        return (s[0] * v[i[0]], s[1] * v[i[1]], s[2] * v[i[2]])

    def to_sensor(self, v: Sequence[float]) -> Vec3:
        """A vector in base (REP 103 body) axes -> sensor axes."""
        out = [0.0, 0.0, 0.0]
        for k in range(3):
            out[self.index[k]] = self.sign[k] * v[k]
        return (out[0], out[1], out[2])

    def __repr__(self) -> str:
        return f"Mounting(forward={self.forward!r}, up={self.up!r})"


# --------------------------------------------------------------------------- samples, stats


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One coherent sample in sensor axes.

    accel: specific force, m/s^2 (+g on the up axis at rest), offset-corrected.
    gyro: angular rate, rad/s, gyro bias subtracted. temperature_c: die temperature, C.
    raw: the 7 signed counts (ax, ay, az, temp, gx, gy, gz) as read.
    """

    accel: Vec3
    gyro: Vec3
    temperature_c: float
    raw: tuple[int, ...] = ()


@dataclass
class DriverStats:
    """Counters for diagnostics. A transfer error is one failed OSError; a retry is a repeat of
    a failed transfer; a failed read gave up after all retries."""

    reads: int = 0
    transfer_errors: int = 0
    retries: int = 0
    failed_reads: int = 0
    reinits: int = 0
    frozen_events: int = 0
    frozen: bool = False
    last_error: str = ""


# --------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class CalibrationResult:
    """One stationary-window verdict. mean_gyro_rad_s is the residual rate to add to the bias;
    mean_accel_mps2 is the window's mean specific force (a good start for a tilt filter);
    samples is the window length."""

    accepted: bool
    mean_gyro_rad_s: Vec3
    gyro_std_rad_s: Vec3
    mean_accel_mps2: Vec3
    accel_std_mps2: Vec3
    samples: int
    reason: str = ""


class GyroCalibrator:
    """Averages the gyro over a window of samples taken while the sensor should be still.

    A window is rejected (and the caller tries again) when it shows motion: a gyro standard
    deviation above max_gyro_std_rad_s on any axis, an accelerometer standard deviation above
    max_accel_std_mps2, a mean rate beyond the chip's zero-rate tolerance, or a specific force
    whose magnitude is not g within 10 %. The accelerometer is never zeroed (that would erase
    the real slope of the ground); it is only used to tell that nothing moved.
    """

    def __init__(
        self,
        samples: int = 200,
        max_gyro_std_rad_s: float = 0.01,
        max_accel_std_mps2: float = 0.2,
        gravity_mps2: float = regs.STANDARD_GRAVITY_M_S2,
    ) -> None:
        if samples < 2:
            raise ValueError(f"calibration samples = {samples}: expected at least 2")
        if not (max_gyro_std_rad_s > 0 and max_accel_std_mps2 > 0):
            raise ValueError("calibration thresholds must be positive")
        self.samples = samples
        self.max_gyro_std_rad_s = max_gyro_std_rad_s
        self.max_accel_std_mps2 = max_accel_std_mps2
        self.gravity_mps2 = gravity_mps2
        self._max_mean = math.radians(regs.GYRO_ZERO_RATE_TOLERANCE_DPS)
        self.reset()

    def reset(self) -> None:
        """Start a new window."""
        self._n = 0
        self._sum = [0.0] * 6
        self._sum_sq = [0.0] * 6

    def add(self, sample: ImuSample) -> CalibrationResult | None:
        """Add one sample; when the window is full return its verdict and start a new one."""
        values = sample.gyro + sample.accel
        for k in range(6):
            self._sum[k] += values[k]
            self._sum_sq[k] += values[k] * values[k]
        self._n += 1
        if self._n < self.samples:
            return None
        n = self._n
        mean = [s / n for s in self._sum]
        std = [math.sqrt(max(0.0, q / n - m * m)) for q, m in zip(self._sum_sq, mean, strict=True)]
        self.reset()
        gyro_mean = (mean[0], mean[1], mean[2])
        gyro_std = (std[0], std[1], std[2])
        accel_std = (std[3], std[4], std[5])
        reason = ""
        if max(gyro_std) > self.max_gyro_std_rad_s:
            reason = (f"gyro std {max(gyro_std):.4g} rad/s > {self.max_gyro_std_rad_s:g} rad/s: "
                      "the sensor moved")
        elif max(accel_std) > self.max_accel_std_mps2:
            reason = (f"accel std {max(accel_std):.4g} m/s^2 > {self.max_accel_std_mps2:g} "
                      "m/s^2: the sensor moved")
        elif max(abs(m) for m in gyro_mean) > self._max_mean:
            reason = (f"mean rate {max(abs(m) for m in gyro_mean):.4g} rad/s beyond the zero-rate "
                      "tolerance: the sensor is turning")
        else:
            g = math.sqrt(mean[3] ** 2 + mean[4] ** 2 + mean[5] ** 2)
            if abs(g - self.gravity_mps2) > 0.1 * self.gravity_mps2:
                reason = f"specific force {g:.3g} m/s^2 is not g: the sensor is accelerating"
        accel_mean = (mean[3], mean[4], mean[5])
        return CalibrationResult(not reason, gyro_mean, gyro_std, accel_mean, accel_std, n, reason)


# --------------------------------------------------------------------------- the driver


def _check_choice(name: str, value: int, allowed: Sequence[int]) -> None:
    if isinstance(value, bool) or value not in allowed:
        raise ValueError(f"{name} = {value!r}: expected one of {', '.join(map(str, allowed))}")


def _vec3(name: str, value: Sequence[float]) -> Vec3:
    if len(value) != 3 or not all(math.isfinite(float(v)) for v in value):
        raise ValueError(f"{name} = {value!r}: expected 3 finite floats")
    return (float(value[0]), float(value[1]), float(value[2]))


class Mpu6050:
    """An MPU-6050 on ``bus`` at ``address``; configured (and its identity checked) on creation.

    accel_range_g in {2, 4, 8, 16}; gyro_range_dps in {250, 500, 1000, 2000}; dlpf_cfg 0..6
    (bandwidth table in mpu6050_registers.DLPF_SETTINGS); sample_rate_div 0..255
    (output rate = 1 kHz / (1 + div), 8 kHz for DLPF 0). accept_who_am_i: extra WHO_AM_I
    values to accept besides 0x68 (e.g. KNOWN_CLONE_WHO_AM_I). gyro_bias_rad_s is subtracted
    from every gyro reading (set by calibration); accel_offset_mps2 is a fixed offset measured
    once on a level bench, subtracted from the accelerometer (never estimated at start-up).
    """

    def __init__(
        self,
        bus: I2cBus,
        address: int = 0x68,
        *,
        accel_range_g: int = 2,
        gyro_range_dps: int = 250,
        dlpf_cfg: int = 2,
        sample_rate_div: int = 0,
        accept_who_am_i: Sequence[int] = (),
        bus_name: str | None = None,
        read_retries: int = 2,
        frozen_after_reads: int = 50,
        reinit_after_failures: int = 3,
        gyro_bias_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
        accel_offset_mps2: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        if isinstance(address, bool) or not isinstance(address, int) or not 0 <= address <= 0x7F:
            raise ValueError(f"address = {address!r}: expected a 7-bit I2C address (0x68 or 0x69)")
        if read_retries < 0 or frozen_after_reads < 2 or reinit_after_failures < 1:
            raise ValueError(
                "read_retries >= 0, frozen_after_reads >= 2 and reinit_after_failures >= 1 "
                f"expected, got {read_retries}, {frozen_after_reads}, {reinit_after_failures}"
            )
        self.bus = bus
        self.address = address
        self.bus_name = bus_name if bus_name is not None else str(getattr(bus, "name", repr(bus)))
        self.accept_who_am_i = (regs.WHO_AM_I_MPU6050, *tuple(int(v) for v in accept_who_am_i))
        self.read_retries = read_retries
        self.frozen_after_reads = frozen_after_reads
        self.reinit_after_failures = reinit_after_failures
        self.gyro_bias_rad_s = _vec3("gyro_bias_rad_s", gyro_bias_rad_s)
        self.accel_offset_mps2 = _vec3("accel_offset_mps2", accel_offset_mps2)
        self.stats = DriverStats()
        self.who_am_i: int | None = None
        #: The last sample read (None before the first).
        self.last_sample: ImuSample | None = None
        self._last_block: list[int] | None = None
        self._identical = 0
        self._failures_in_row = 0
        self._needs_init = True
        self._set_settings(accel_range_g, gyro_range_dps, dlpf_cfg, sample_rate_div)
        self.initialize()

    # -- configuration ------------------------------------------------------------------

    def _set_settings(self, accel_range_g: int, gyro_range_dps: int, dlpf_cfg: int,
                      sample_rate_div: int) -> None:
        _check_choice("accel_range_g", accel_range_g, tuple(regs.ACCEL_RANGES))
        _check_choice("gyro_range_dps", gyro_range_dps, tuple(regs.GYRO_RANGES))
        _check_choice("dlpf_cfg", dlpf_cfg, tuple(regs.DLPF_SETTINGS))
        _check_choice("sample_rate_div", sample_rate_div, range(regs.SMPLRT_DIV_MAX + 1))
        self.accel_range_g = accel_range_g
        self.gyro_range_dps = gyro_range_dps
        self.dlpf_cfg = dlpf_cfg
        self.sample_rate_div = sample_rate_div
        self._lsb_per_g = regs.ACCEL_RANGES[accel_range_g].lsb_per_unit
        self._lsb_per_dps = regs.GYRO_RANGES[gyro_range_dps].lsb_per_unit

    def configure(self, *, accel_range_g: int | None = None, gyro_range_dps: int | None = None,
                  dlpf_cfg: int | None = None, sample_rate_div: int | None = None) -> None:
        """Change ranges / DLPF / divider (validated first) and write them to the chip."""
        self._set_settings(
            self.accel_range_g if accel_range_g is None else accel_range_g,
            self.gyro_range_dps if gyro_range_dps is None else gyro_range_dps,
            self.dlpf_cfg if dlpf_cfg is None else dlpf_cfg,
            self.sample_rate_div if sample_rate_div is None else sample_rate_div,
        )
        self.initialize()

    @property
    def sample_rate_hz(self) -> float:
        """The chip's output data rate for the current DLPF and divider, Hz."""
        return sample_rate_hz(self.dlpf_cfg, self.sample_rate_div)

    @property
    def dlpf(self) -> regs.DlpfSetting:
        return regs.DLPF_SETTINGS[self.dlpf_cfg]

    def _where(self) -> str:
        return f"bus {self.bus_name} address 0x{self.address:02x}"

    def _transfer(self, what: str, fn: Callable[..., object], *args: int) -> object:
        """One bus transfer with retries; raises Mpu6050IOError when every attempt failed."""
        last: OSError | None = None
        for attempt in range(self.read_retries + 1):
            if attempt:
                self.stats.retries += 1
            try:
                return fn(self.address, *args)
            except OSError as exc:
                last = exc
                self.stats.transfer_errors += 1
                self.stats.last_error = f"{what}: {exc}"
        raise Mpu6050IOError(
            f"MPU-6050 on {self._where()}: {what} failed {self.read_retries + 1} times: {last}",
            getattr(last, "errno", None),
        ) from last

    def initialize(self) -> None:
        """Check WHO_AM_I, wake the chip on the PLL clock, write divider, DLPF and ranges.

        Raises WhoAmIError for a wrong device and Mpu6050IOError when it does not answer.
        """
        bus = self.bus
        value = int(self._transfer("reading WHO_AM_I", bus.read_byte_data, Reg.WHO_AM_I))
        self.who_am_i = value
        if value not in self.accept_who_am_i:
            accepted = ", ".join(f"0x{v:02x}" for v in self.accept_who_am_i)
            hint = "" if len(self.accept_who_am_i) > 1 else (
                " (a clone? accept its id explicitly, e.g. accept_who_am_i="
                f"{tuple(f'0x{v:02x}' for v in regs.KNOWN_CLONE_WHO_AM_I)})")
            raise WhoAmIError(
                f"no MPU-6050 on {self._where()}: WHO_AM_I (0x75) read 0x{value:02x}, "
                f"expected {accepted}{hint}",
                value,
            )
        writes = (
            # waking and selecting the clock in one write also clears SLEEP and CYCLE
            (Reg.PWR_MGMT_1, regs.CLKSEL_PLL_X_GYRO),
            (Reg.PWR_MGMT_2, 0x00),
            (Reg.SMPLRT_DIV, self.sample_rate_div),
            (Reg.CONFIG, self.dlpf_cfg & regs.DLPF_CFG_MASK),
            (Reg.GYRO_CONFIG, regs.GYRO_RANGES[self.gyro_range_dps].code << regs.FS_SEL_SHIFT),
            (Reg.ACCEL_CONFIG, regs.ACCEL_RANGES[self.accel_range_g].code << regs.FS_SEL_SHIFT),
        )
        for reg, val in writes:
            self._transfer(f"writing {reg.name}", bus.write_byte_data, reg, val)
        # Read the configuration back: a write that did not stick would scale every reading wrong.
        for reg, val in writes[2:]:
            got = int(self._transfer(f"reading {reg.name}", bus.read_byte_data, reg))
            if got != val:
                raise Mpu6050IOError(
                    f"MPU-6050 on {self._where()}: {reg.name} reads 0x{got:02x} after writing "
                    f"0x{val:02x}", None)
        self._needs_init = False
        self._failures_in_row = 0

    # -- reading ------------------------------------------------------------------------

    def read_raw(self) -> list[int]:
        """One 14-byte block read from ACCEL_XOUT_H (re-initialising first when needed)."""
        try:
            if self._needs_init:
                self.initialize()
                self.stats.reinits += 1
            block = self._transfer("reading the data block", self.bus.read_i2c_block_data,
                                   regs.DATA_START, regs.DATA_LENGTH)
            if not isinstance(block, list | tuple | bytes | bytearray) or len(block) != 14:
                raise Mpu6050IOError(
                    f"MPU-6050 on {self._where()}: data block read returned {block!r}, "
                    "expected 14 bytes", None)
        except Mpu6050IOError:
            self.stats.failed_reads += 1
            self._failures_in_row += 1
            if self._failures_in_row >= self.reinit_after_failures:
                # a device that came back after vanishing was power-cycled: asleep, unconfigured
                self._needs_init = True
            raise
        self._failures_in_row = 0
        return list(block)

    def read(self) -> ImuSample:
        """Read one coherent sample (one block transfer) and convert it to SI, sensor axes.

        Raises Mpu6050IOError (bus failed after retries), WhoAmIError (a re-initialisation
        found another device) or SensorFrozenError (data unchanged for frozen_after_reads).
        """
        block = self.read_raw()
        self.stats.reads += 1
        if block == self._last_block:
            self._identical += 1
            if self._identical + 1 >= self.frozen_after_reads:
                if not self.stats.frozen:
                    self.stats.frozen = True
                    self.stats.frozen_events += 1
                    # a power-cycled chip sleeps with frozen registers: try waking it once
                    self._needs_init = True
                raise SensorFrozenError(
                    f"MPU-6050 on {self._where()}: data registers unchanged for "
                    f"{self._identical + 1} reads (sensor frozen)")
        else:
            self._identical = 0
            self.stats.frozen = False
            self._last_block = block
        sample = self.decode(block)
        self.last_sample = sample
        return sample

    @property
    def responding(self) -> bool:
        """False after a read that failed on the bus, until one succeeds."""
        return self._failures_in_row == 0

    def decode(self, block: Sequence[int]) -> ImuSample:
        """A 14-byte data block -> ImuSample with the current ranges, bias and offset."""
        ax, ay, az, t, gx, gy, gz = decode_data_block(block)
        la, lg = self._lsb_per_g, self._lsb_per_dps
        ao, gb = self.accel_offset_mps2, self.gyro_bias_rad_s
        return ImuSample(
            (raw_to_mps2(ax, la) - ao[0], raw_to_mps2(ay, la) - ao[1], raw_to_mps2(az, la) - ao[2]),
            (raw_to_rad_s(gx, lg) - gb[0], raw_to_rad_s(gy, lg) - gb[1],
             raw_to_rad_s(gz, lg) - gb[2]),
            raw_to_celsius(t),
            (ax, ay, az, t, gx, gy, gz),
        )

    # -- calibration --------------------------------------------------------------------

    def apply_gyro_calibration(self, result: CalibrationResult) -> None:
        """Fold an accepted window's mean rate into the gyro bias."""
        if not result.accepted:
            raise ValueError(f"calibration window was rejected: {result.reason}")
        b, m = self.gyro_bias_rad_s, result.mean_gyro_rad_s
        self.gyro_bias_rad_s = (b[0] + m[0], b[1] + m[1], b[2] + m[2])

    def calibrate_gyro(
        self,
        samples: int = 200,
        *,
        attempts: int = 5,
        max_gyro_std_rad_s: float = 0.01,
        max_accel_std_mps2: float = 0.2,
        between_reads: Callable[[], None] | None = None,
    ) -> CalibrationResult:
        """Blocking stationary gyro calibration: read windows of ``samples`` until one is
        accepted (at most ``attempts``), then set the gyro bias. ``between_reads`` waits one
        sample period on real hardware (e.g. ``lambda: time.sleep(0.001)``).

        Raises CalibrationError naming the last reason when every window was rejected.
        """
        cal = GyroCalibrator(samples, max_gyro_std_rad_s, max_accel_std_mps2)
        result: CalibrationResult | None = None
        for _ in range(attempts):
            result = None
            while result is None:
                if between_reads is not None:
                    between_reads()
                result = cal.add(self.read())
            if result.accepted:
                self.apply_gyro_calibration(result)
                return result
        raise CalibrationError(
            f"gyro calibration on {self._where()} rejected {attempts} times: "
            f"{result.reason if result else 'no samples'}")

