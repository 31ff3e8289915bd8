"""A register-level emulated MPU-6050 behind smbus2's method interface (ROS-free).

:class:`Mpu6050Emulator` has ``read_byte_data``, ``write_byte_data``, ``read_i2c_block_data``
and ``close`` like ``smbus2.SMBus``, so the real driver runs against it unchanged. It keeps the
128-byte register file (reset values from mpu6050_registers: all 0 except PWR_MGMT_1 = 0x40,
asleep, and WHO_AM_I = 0x68), honours SLEEP and DEVICE_RESET, and decodes SMPLRT_DIV, CONFIG
(DLPF), GYRO_CONFIG and ACCEL_CONFIG the way the chip does.

Readings come from a true motion set with :meth:`set_motion` (specific force in m/s^2 and
angular rate in rad/s, both in the sensor's axes). Each channel goes through the DLPF, modelled
as two equal first-order poles placed so the -3 dB point is the datasheet bandwidth of the
selected DLPF_CFG; then zero-rate gyro offset, accelerometer offset and the gyro's sensitivity
to linear acceleration are added, white noise with the datasheet densities over the DLPF
bandwidth (sigma = density * sqrt(bandwidth), the datasheet's own RMS figure), rounding to
counts and clipping at the selected range. Noise comes from a seeded numpy Generator.

Time. The chip latches a new sample into its data registers once per output period
(1 kHz or 8 kHz / (1 + SMPLRT_DIV)). Time moves in one of three ways (``time_mode``):
  - ``"per_read"`` (default): every block read covering the data registers first advances
    one output period, so each read sees the next sample (tests, quick checks);
  - ``"manual"``: only :meth:`advance` moves time (the landing simulation steps it);
  - ``"clock"``: every transfer advances to ``clock()`` (e.g. time.monotonic) in real time,
    and reads faster than the output rate see the same sample again, like the real chip.
While asleep, nothing is latched (the data registers keep their last values).

Faults: ``error_rate`` makes that fraction of transfers raise OSError(EIO); :meth:`fail_next`
fails the next transfers on demand; :meth:`vanish` makes every transfer raise
OSError(EREMOTEIO) (no ACK) until :meth:`reappear`, which power-cycles the chip (registers
back to reset, asleep); :meth:`freeze` stops the data registers; :meth:`set_who_am_i` reports
another identity (a clone). A wrong I2C address gets EREMOTEIO too, as from a real adapter.
"""

from __future__ import annotations

import errno
import math
from collections.abc import Callable, Sequence

import numpy as np

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050_registers import Reg

_DATA_END = regs.DATA_START + regs.DATA_LENGTH
# -3 dB point of two equal first-order poles is at f_pole * sqrt(sqrt(2) - 1)
_TWO_POLE_FACTOR = 1.0 / math.sqrt(math.sqrt(2.0) - 1.0)
_NOISE_BATCH = 512
TIME_MODES = ("per_read", "manual", "clock")
_CONFIG_REGISTERS = (Reg.SMPLRT_DIV, Reg.CONFIG, Reg.GYRO_CONFIG, Reg.ACCEL_CONFIG)


class Mpu6050Emulator:
    """Emulated MPU-6050 answering at ``address`` (0x68 or 0x69) on an smbus2-like interface.

    seed / rng: noise source (a numpy Generator; seed is used when rng is None).
    gyro_bias_rad_s: zero-rate offset per sensor axis, rad/s; None draws one from the
    generator (normal, 3 deg/s sigma, clipped to the datasheet's +-20 deg/s).
    accel_bias_mps2: accelerometer offset per axis, m/s^2 (default 0: a bench-calibrated part).
    noise: False turns off the white noise (exact scaling tests).
    """

    def __init__(
        self,
        address: int = 0x68,
        *,
        seed: int = 0,
        rng: np.random.Generator | None = None,
        time_mode: str = "per_read",
        clock: Callable[[], float] | None = None,
        gyro_bias_rad_s: Sequence[float] | None = None,
        accel_bias_mps2: Sequence[float] = (0.0, 0.0, 0.0),
        temperature_c: float = 25.0,
        noise: bool = True,
        error_rate: float = 0.0,
        name: str = "emulated",
    ) -> None:
        if time_mode not in TIME_MODES:
            raise ValueError(f"time_mode = {time_mode!r}: expected one of {', '.join(TIME_MODES)}")
        if (time_mode == "clock") != (clock is not None):
            raise ValueError("time_mode 'clock' needs a clock callable, and only it takes one")
        if not 0.0 <= error_rate <= 1.0:
            raise ValueError(f"error_rate = {error_rate!r}: expected a fraction in [0, 1]")
        self.address = address
        self.name = name
        self.time_mode = time_mode
        self._clock = clock
        seq = np.random.SeedSequence(seed)
        noise_seq, fault_seq = seq.spawn(2)
        self.rng = rng if rng is not None else np.random.default_rng(noise_seq)
        # faults draw from their own stream so injecting them leaves the noise sequence alone
        self._fault_rng = np.random.default_rng(fault_seq)
        self.error_rate = float(error_rate)
        self.noise = noise
        if gyro_bias_rad_s is None:
            tol = math.radians(regs.GYRO_ZERO_RATE_TOLERANCE_DPS)
            gyro_bias_rad_s = np.clip(self.rng.normal(0.0, math.radians(3.0), 3), -tol, tol)
        # 7 channels in data-register order: ax, ay, az, temperature, gx, gy, gz
        self._bias = np.zeros(7)
        self._bias[0:3] = accel_bias_mps2
        self._bias[4:7] = gyro_bias_rad_s
        self._truth = np.zeros(7)
        self._truth[3] = temperature_c
        self._stage1 = np.zeros(7)
        self._stage2 = np.zeros(7)
        self._settled = False  # the first latch starts the filters at the true value
        self._g_sens = math.radians(regs.GYRO_G_SENSITIVITY_DPS_PER_G) / regs.STANDARD_GRAVITY_M_S2
        self._noise_buf = np.empty((0, 7))
        self._noise_i = 0
        self._counts = np.empty(7)
        self._regs = bytearray(regs.REGISTER_FILE_SIZE)
        self._writable = bytearray(regs.REGISTER_FILE_SIZE)
        self._alpha_cache: dict[float, np.ndarray] = {}
        self._since_sample_s = 0.0
        self._last_clock = clock() if clock is not None else 0.0
        self._fail_next: list[int] = []
        self.vanished = False
        self.frozen = False
        self.closed = False
        self.transfers = 0
        self.samples_latched = 0
        self._who_am_i = regs.WHO_AM_I_MPU6050
        # at rest on a bench: no model here to give a local gravity, so the nominal one
        self.set_motion((0.0, 0.0, regs.STANDARD_GRAVITY_M_S2), (0.0, 0.0, 0.0))
        self._power_on_reset()

    # -- the smbus2 interface -----------------------------------------------------------

    def read_byte_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        """Read one register (INT_STATUS is cleared by reading it)."""
        self._begin_transfer(i2c_addr)
        value = self._regs[register & 0x7F]
        if register == Reg.INT_STATUS:
            self._regs[Reg.INT_STATUS] = 0
        return value

    def write_byte_data(self, i2c_addr: int, register: int, value: int,
                        force: bool | None = None) -> None:
        """Write one register; read-only registers ignore writes, as on the chip."""
        if not 0 <= value <= 0xFF:
            raise ValueError(f"register value {value!r}: expected a byte 0..255")
        self._begin_transfer(i2c_addr)
        register &= 0x7F
        if register == Reg.PWR_MGMT_1 and value & regs.PWR_MGMT_1_DEVICE_RESET:
            self._reset_registers()  # DEVICE_RESET self-clears; the chip wakes up asleep
            return
        if self._writable[register]:
            self._regs[register] = value
            if register in _CONFIG_REGISTERS:
                self._update_settings()

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int,
                            force: bool | None = None) -> list[int]:
        """Read ``length`` (<= 32) consecutive registers from ``register`` (auto-increment)."""
        if length > regs.BLOCK_MAX:
            raise ValueError(f"Desired block length over {regs.BLOCK_MAX} bytes")
        self._begin_transfer(i2c_addr)
        start = register & 0x7F
        end = start + length
        if self.time_mode == "per_read" and start < _DATA_END and end > regs.DATA_START:
            self.advance(self._period_s)
        if end <= regs.REGISTER_FILE_SIZE:
            return list(self._regs[start:end])
        return [self._regs[(start + k) & 0x7F] for k in range(length)]

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> Mpu6050Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- motion and time ----------------------------------------------------------------

    def set_motion(self, specific_force_mps2: Sequence[float],
                   angular_rate_rad_s: Sequence[float]) -> None:
        """The true motion from now on, in sensor axes: specific force (m/s^2, +g up at rest)
        and angular rate (rad/s). It holds until the next call."""
        t = self._truth
        t[0], t[1], t[2] = specific_force_mps2
        t[4], t[5], t[6] = angular_rate_rad_s

    def set_temperature(self, temperature_c: float) -> None:
        self._truth[3] = temperature_c

    @property
    def gyro_bias_rad_s(self) -> tuple[float, float, float]:
        """The true zero-rate offset, rad/s (what calibration should find)."""
        return (float(self._bias[4]), float(self._bias[5]), float(self._bias[6]))

    @property
    def sample_rate_hz(self) -> float:
        """Output data rate from the current DLPF_CFG and SMPLRT_DIV, Hz."""
        return 1.0 / self._period_s

    @property
    def sample_period_s(self) -> float:
        return self._period_s

    @property
    def asleep(self) -> bool:
        return bool(self._regs[Reg.PWR_MGMT_1] & regs.PWR_MGMT_1_SLEEP)

    def advance(self, dt_s: float) -> None:
        """Let dt_s seconds pass: filter the true motion and latch the newest sample if an
        output period has elapsed (a dt spanning several periods latches only the last one,
        as the registers hold only the newest sample)."""
        if not dt_s > 0.0:
            if dt_s == 0.0:
                return
            raise ValueError(f"dt_s = {dt_s!r}: expected a time step >= 0 s")
        if self.asleep:
            return
        if not self._settled:
            self._stage1[:] = self._truth
            self._stage2[:] = self._truth
            self._settled = True
        else:
            alpha = self._alpha_cache.get(dt_s)
            if alpha is None:
                alpha = self._alpha(dt_s)
            s1, s2 = self._stage1, self._stage2
            s1 += alpha * (self._truth - s1)
            s2 += alpha * (s1 - s2)
        self._since_sample_s += dt_s
        period = self._period_s
        if self._since_sample_s >= period * (1.0 - 1e-9):
            self._since_sample_s %= period
            if self._since_sample_s > period * (1.0 - 1e-9):
                self._since_sample_s = 0.0
            if not self.frozen:
                self._latch()

    # -- faults -------------------------------------------------------------------------

    def fail_next(self, count: int = 1, err: int = errno.EIO) -> None:
        """Make the next ``count`` transfers raise OSError(err)."""
        self._fail_next.extend([err] * count)

    def vanish(self) -> None:
        """The device stops answering (unplugged, brown-out): every transfer gets EREMOTEIO."""
        self.vanished = True

    def reappear(self) -> None:
        """The device answers again after a power cycle: registers at reset values, asleep."""
        self.vanished = False
        self._power_on_reset()

    def freeze(self, frozen: bool = True) -> None:
        """Stop (or resume) updating the data registers while the bus keeps answering."""
        self.frozen = frozen

    def set_who_am_i(self, value: int) -> None:
        """Report another WHO_AM_I (e.g. 0x98 for a clone)."""
        self._who_am_i = value
        self._regs[Reg.WHO_AM_I] = value

    # -- internals ----------------------------------------------------------------------

    def _begin_transfer(self, i2c_addr: int) -> None:
        if self.closed:
            raise OSError(errno.EBADF, "emulated bus is closed")
        self.transfers += 1
        if self._clock is not None:
            now = self._clock()
            if now > self._last_clock:
                self.advance(now - self._last_clock)
                self._last_clock = now
        if i2c_addr != self.address or self.vanished:
            raise OSError(errno.EREMOTEIO, "Remote I/O error")
        if self._fail_next:
            err = self._fail_next.pop(0)
            raise OSError(err, errno.errorcode.get(err, "I/O error"))
        if self.error_rate > 0.0 and self._fault_rng.random() < self.error_rate:
            raise OSError(errno.EIO, "Input/output error")

    def _power_on_reset(self) -> None:
        self._reset_registers()
        self._settled = False

    def _reset_registers(self) -> None:
        self._regs[:] = bytes(regs.REGISTER_FILE_SIZE)
        for r in regs.REGISTERS:
            self._regs[r.address] = r.reset
            self._writable[r.address] = 1 if r.access == "rw" else 0
        self._regs[Reg.WHO_AM_I] = self._who_am_i
        self._since_sample_s = 0.0
        self._update_settings()

    def _update_settings(self) -> None:
        """Decode the configuration registers into scale factors, noise and filter constants."""
        cfg = self._regs[Reg.CONFIG] & regs.DLPF_CFG_MASK
        dlpf = regs.DLPF_SETTINGS.get(cfg, regs.DLPF_SETTINGS[0])  # 7 is reserved
        a_code = (self._regs[Reg.ACCEL_CONFIG] & regs.FS_SEL_MASK) >> regs.FS_SEL_SHIFT
        g_code = (self._regs[Reg.GYRO_CONFIG] & regs.FS_SEL_MASK) >> regs.FS_SEL_SHIFT
        lsb_a = next(r.lsb_per_unit for r in regs.ACCEL_RANGES.values() if r.code == a_code)
        lsb_g = next(r.lsb_per_unit for r in regs.GYRO_RANGES.values() if r.code == g_code)
        self.dlpf = dlpf
        self._period_s = (1 + self._regs[Reg.SMPLRT_DIV]) / dlpf.gyro_output_rate_hz
        scale = np.empty(7)  # SI (and C) -> counts
        scale[0:3] = lsb_a / regs.STANDARD_GRAVITY_M_S2
        scale[3] = regs.TEMP_LSB_PER_C
        scale[4:7] = lsb_g * 180.0 / math.pi
        sigma = np.empty(7)  # noise standard deviation in counts
        sigma[0:3] = (regs.ACCEL_NOISE_DENSITY_MPS2_PER_SQRT_HZ
                      * math.sqrt(dlpf.accel_bandwidth_hz) * scale[0])
        sigma[3] = 0.02 * regs.TEMP_LSB_PER_C  # 0.02 C of temperature noise
        sigma[4:7] = (regs.GYRO_NOISE_DENSITY_RAD_S_PER_SQRT_HZ
                      * math.sqrt(dlpf.gyro_bandwidth_hz) * scale[4])
        offset = np.zeros(7)
        offset[3] = -regs.TEMP_OFFSET_C * regs.TEMP_LSB_PER_C
        self._scale, self._sigma, self._offset = scale, sigma, offset
        self._alpha_cache = {}

    def _alpha(self, dt_s: float) -> np.ndarray:
        """Per-channel smoothing factor of one pole over dt_s (exact for a held input)."""
        alpha = np.ones(7)  # the temperature channel is not filtered
        for sl, bw in ((slice(0, 3), self.dlpf.accel_bandwidth_hz),
                       (slice(4, 7), self.dlpf.gyro_bandwidth_hz)):
            tau = 1.0 / (2.0 * math.pi * bw * _TWO_POLE_FACTOR)
            alpha[sl] = 1.0 - math.exp(-dt_s / tau)
        if len(self._alpha_cache) > 64:
            self._alpha_cache.clear()
        self._alpha_cache[dt_s] = alpha
        return alpha

    def _latch(self) -> None:
        """Convert the filtered motion to counts and store them in the data registers."""
        s2 = self._stage2
        x = s2 + self._bias
        # gyro sensitivity to linear acceleration, per axis
        x[4:7] += self._g_sens * s2[0:3]
        counts = self._counts
        np.multiply(x, self._scale, out=counts)
        counts += self._offset
        if self.noise:
            if self._noise_i >= len(self._noise_buf):
                self._noise_buf = self.rng.standard_normal((_NOISE_BATCH, 7))
                self._noise_i = 0
            counts += self._noise_buf[self._noise_i] * self._sigma
            self._noise_i += 1
        np.rint(counts, out=counts)
        np.clip(counts, -32768, 32767, out=counts)
        self._regs[regs.DATA_START:_DATA_END] = counts.astype(">i2").tobytes()
        self._regs[Reg.INT_STATUS] |= regs.INT_STATUS_DATA_RDY
        self.samples_latched += 1
