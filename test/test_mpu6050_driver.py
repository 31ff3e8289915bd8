"""The MPU-6050 driver against the register-level emulator (the real driver code, no mocks)."""

import errno
import math

import numpy as np
import pytest

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050 import (
    CalibrationError,
    GyroCalibrator,
    ImuSample,
    Mounting,
    Mpu6050,
    Mpu6050IOError,
    SensorFrozenError,
    WhoAmIError,
    be_int16,
    decode_data_block,
    raw_to_celsius,
    raw_to_mps2,
    raw_to_rad_s,
)
from rlg_nodes.drivers.mpu6050_registers import Reg
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator

G = regs.STANDARD_GRAVITY_M_S2


class RecordingEmulator(Mpu6050Emulator):
    """The emulator, logging every register write in order."""

    def __init__(self, **kw):
        self.writes = []
        super().__init__(**kw)

    def write_byte_data(self, i2c_addr, register, value, force=None):
        self.writes.append((register, value))
        super().write_byte_data(i2c_addr, register, value, force)


def quiet(**kw):
    """An emulator without noise and offsets: readings are the true motion, quantised."""
    kw.setdefault("gyro_bias_rad_s", (0.0, 0.0, 0.0))
    return Mpu6050Emulator(noise=False, **kw)


def test_initialisation_writes_wake_clock_divider_dlpf_and_ranges():
    emu = RecordingEmulator(seed=1)
    assert emu.asleep
    drv = Mpu6050(emu, accel_range_g=16, gyro_range_dps=1000, dlpf_cfg=4, sample_rate_div=9)
    written = dict(emu.writes)
    assert written[Reg.PWR_MGMT_1] == regs.CLKSEL_PLL_X_GYRO  # awake, PLL clock
    assert written[Reg.SMPLRT_DIV] == 9
    assert written[Reg.CONFIG] == 4
    assert written[Reg.GYRO_CONFIG] == 2 << 3
    assert written[Reg.ACCEL_CONFIG] == 3 << 3
    # the chip is woken before it is configured
    assert emu.writes[0] == (Reg.PWR_MGMT_1, regs.CLKSEL_PLL_X_GYRO)
    assert not emu.asleep
    assert drv.who_am_i == 0x68
    assert drv.sample_rate_hz == pytest.approx(100.0)
    assert emu.sample_rate_hz == pytest.approx(100.0)


@pytest.mark.parametrize("bad", [dict(accel_range_g=3), dict(gyro_range_dps=300),
                                 dict(dlpf_cfg=7), dict(sample_rate_div=256),
                                 dict(accel_range_g=True)])
def test_bad_settings_are_refused_naming_the_allowed_values(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        Mpu6050(quiet(), **bad)


def test_pure_conversions_and_big_endian_negative_values():
    assert be_int16(0x7F, 0xFF) == 32767
    assert be_int16(0x80, 0x00) == -32768
    assert be_int16(0xFF, 0xFE) == -2
    assert be_int16(0x01, 0x02) == 258
    block = [0xFF, 0xFE, 0x01, 0x02, 0x80, 0x00, 0x00, 0x00, 0xC0, 0x00, 0x7F, 0xFF, 0xFF, 0x85]
    assert decode_data_block(block) == (-2, 258, -32768, 0, -16384, 32767, -123)
    with pytest.raises(ValueError, match="14"):
        decode_data_block(block[:12])
    assert raw_to_mps2(16384, 16384.0) == pytest.approx(G)
    assert raw_to_mps2(-2048, 2048.0) == pytest.approx(-G)
    assert raw_to_rad_s(131, 131.0) == pytest.approx(math.radians(1.0))
    assert raw_to_rad_s(-164, 16.4) == pytest.approx(math.radians(-10.0))
    assert raw_to_celsius(0) == pytest.approx(36.53)
    assert raw_to_celsius(-340) == pytest.approx(35.53)


@pytest.mark.parametrize("range_g", [2, 4, 8, 16])
def test_accel_scaling_for_every_range_including_negative_values_and_clipping(range_g):
    emu = quiet()
    drv = Mpu6050(emu, accel_range_g=range_g)
    lsb = regs.ACCEL_RANGES[range_g].lsb_per_unit
    truth = (-0.7 * range_g * G, 0.3 * range_g * G, -0.05 * G)
    emu.set_motion(truth, (0.0, 0.0, 0.0))
    s = drv.read()
    assert s.accel == pytest.approx(truth, abs=0.51 * G / lsb)
    assert s.raw[0] < 0 and s.raw[2] < 0
    emu.set_motion((3.0 * range_g * G, -3.0 * range_g * G, 0.0), (0.0, 0.0, 0.0))
    drv.read()  # the DLPF settles within a few samples of the step
    for _ in range(30):
        s = drv.read()
    assert s.raw[0] == 32767 and s.raw[1] == -32768
    assert s.accel[0] == pytest.approx(range_g * G, rel=1e-3)


@pytest.mark.parametrize("range_dps", [250, 500, 1000, 2000])
def test_gyro_scaling_for_every_range(range_dps):
    emu = quiet()
    drv = Mpu6050(emu, gyro_range_dps=range_dps)
    lsb = regs.GYRO_RANGES[range_dps].lsb_per_unit
    truth = tuple(math.radians(v * range_dps) for v in (0.5, -0.9, -0.01))
    emu.set_motion((0.0, 0.0, 0.0), truth)  # free fall: no g-sensitivity term
    s = drv.read()
    assert s.gyro == pytest.approx(truth, abs=math.radians(0.51 / lsb))
    assert s.raw[5] < 0
    assert s.temperature_c == pytest.approx(25.0, abs=0.01)


def test_who_am_i_mismatch_names_bus_address_and_value_and_clones_can_be_accepted():
    emu = quiet(address=0x69)
    emu.set_who_am_i(0x98)
    with pytest.raises(WhoAmIError, match=r"bus /dev/i2c-7 address 0x69.*read 0x98") as info:
        Mpu6050(emu, 0x69, bus_name="/dev/i2c-7")
    assert info.value.value == 0x98
    drv = Mpu6050(emu, 0x69, accept_who_am_i=regs.KNOWN_CLONE_WHO_AM_I)
    assert drv.who_am_i == 0x98
    assert drv.read().accel[2] == pytest.approx(G, abs=0.01)


def test_no_device_at_the_address_is_an_io_error_naming_it():
    with pytest.raises(Mpu6050IOError, match="address 0x69") as info:
        Mpu6050(quiet(address=0x68), 0x69, bus_name="/dev/i2c-1")
    assert info.value.errno == errno.EREMOTEIO


def test_transfer_errors_are_counted_and_retried():
    emu = quiet()
    drv = Mpu6050(emu, read_retries=2)
    emu.fail_next(2)
    assert drv.read().accel[2] == pytest.approx(G, abs=0.01)  # third attempt succeeds
    assert (drv.stats.transfer_errors, drv.stats.retries, drv.stats.failed_reads) == (2, 2, 0)
    emu.fail_next(3, errno.EREMOTEIO)
    with pytest.raises(Mpu6050IOError) as info:
        drv.read()
    assert info.value.errno == errno.EREMOTEIO
    assert drv.stats.failed_reads == 1 and not drv.responding
    drv.read()
    assert drv.responding


def test_random_bus_errors_do_not_stop_the_readings():
    emu = Mpu6050Emulator(seed=3, error_rate=0.2)
    drv = Mpu6050(emu, read_retries=2)
    good = failed = 0
    for _ in range(500):
        try:
            drv.read()
            good += 1
        except Mpu6050IOError:
            failed += 1
    assert drv.stats.transfer_errors > 50
    assert good > 480  # 0.2^3 of reads fail all three attempts
    assert failed == drv.stats.failed_reads


def test_vanished_device_is_reinitialised_when_it_comes_back():
    emu = quiet()
    drv = Mpu6050(emu, accel_range_g=4, reinit_after_failures=3)
    emu.vanish()
    for _ in range(4):
        with pytest.raises(Mpu6050IOError):
            drv.read()
    emu.reappear()  # power-cycled: asleep, +-2 g, unconfigured
    assert emu.asleep
    s = drv.read()
    assert not emu.asleep and drv.stats.reinits == 1
    assert emu.read_byte_data(0x68, Reg.ACCEL_CONFIG) == 1 << 3
    assert s.accel[2] == pytest.approx(G, abs=0.01)


def test_frozen_sensor_is_detected_and_cleared():
    emu = Mpu6050Emulator(seed=2)
    drv = Mpu6050(emu, frozen_after_reads=20)
    for _ in range(30):
        drv.read()
    emu.freeze()
    with pytest.raises(SensorFrozenError, match="unchanged for 20 reads"):
        for _ in range(40):
            drv.read()
    assert drv.stats.frozen and drv.stats.frozen_events == 1
    emu.freeze(False)
    drv.read()
    assert not drv.stats.frozen


def test_a_power_glitch_that_left_the_chip_asleep_is_caught_by_the_frozen_check():
    emu = Mpu6050Emulator(seed=4)
    drv = Mpu6050(emu, frozen_after_reads=10, reinit_after_failures=3)
    emu.vanish()
    with pytest.raises(Mpu6050IOError):
        drv.read()  # one failed read: not enough to re-initialise
    emu.reappear()  # asleep: registers hold zeros
    with pytest.raises(SensorFrozenError):
        for _ in range(20):
            drv.read()
    s = drv.read()  # the frozen check re-initialised the chip
    assert drv.stats.reinits == 1 and not emu.asleep
    assert s.accel[2] == pytest.approx(G, abs=0.1)


def test_gyro_calibration_finds_the_bias_and_leaves_the_slope_alone():
    bias = (0.05, -0.03, 0.02)
    emu = Mpu6050Emulator(seed=5, gyro_bias_rad_s=bias)
    roll = 0.2  # resting on a 11.5 degree slope
    emu.set_motion((0.0, G * math.sin(roll), G * math.cos(roll)), (0.0, 0.0, 0.0))
    drv = Mpu6050(emu)
    result = drv.calibrate_gyro(400)
    assert result.accepted
    g_sens = math.radians(regs.GYRO_G_SENSITIVITY_DPS_PER_G) / G
    expected = (bias[0], bias[1] + g_sens * G * math.sin(roll),
                bias[2] + g_sens * G * math.cos(roll))
    assert drv.gyro_bias_rad_s == pytest.approx(expected, abs=2e-4)
    samples = [drv.read() for _ in range(400)]
    assert np.mean([s.gyro for s in samples], axis=0) == pytest.approx((0, 0, 0), abs=2e-4)
    # no accelerometer zeroing: the slope is still measured
    ay = np.mean([s.accel[1] for s in samples])
    assert ay == pytest.approx(G * math.sin(roll), abs=0.02)


def test_gyro_calibration_rejects_a_moving_window_and_retries():
    emu = Mpu6050Emulator(seed=6, gyro_bias_rad_s=(0.01, 0.0, 0.0))
    drv = Mpu6050(emu)
    n = [0]

    def shaking_for_the_first_window():
        n[0] += 1
        w = 0.3 * math.sin(2 * math.pi * n[0] / 100) if n[0] <= 200 else 0.0
        emu.set_motion((0.0, 0.0, G), (w, 0.0, 0.0))

    result = drv.calibrate_gyro(200, between_reads=shaking_for_the_first_window)
    assert result.accepted and n[0] == 400
    assert drv.gyro_bias_rad_s[0] == pytest.approx(0.01, abs=2e-4)


def test_gyro_calibration_gives_up_when_the_sensor_never_stops():
    emu = Mpu6050Emulator(seed=7)
    drv = Mpu6050(emu)
    k = [0]

    def always_moving():
        k[0] += 1
        emu.set_motion((2.0 * math.sin(k[0] * 0.1), 0.0, G), (0.0, 0.0, 0.0))

    with pytest.raises(CalibrationError, match="accel std"):
        drv.calibrate_gyro(100, attempts=3, between_reads=always_moving)
    assert drv.gyro_bias_rad_s == (0.0, 0.0, 0.0)


def test_calibrator_rejects_a_steady_turn_and_non_gravity_specific_force():
    cal = GyroCalibrator(samples=10)
    turning = ImuSample((0.0, 0.0, G), (0.0, 0.0, math.radians(30.0)), 25.0)
    result = None
    for _ in range(10):
        result = cal.add(turning)
    assert not result.accepted and "turning" in result.reason
    falling = ImuSample((0.0, 0.0, 0.3 * G), (0.0, 0.0, 0.0), 25.0)
    for _ in range(10):
        result = cal.add(falling)
    assert not result.accepted and "not g" in result.reason


def test_mounting_maps_sensor_axes_to_base_axes():
    m = Mounting(forward="+y", up="+z")
    assert m.to_body((1.0, 2.0, 3.0)) == (2.0, -1.0, 3.0)
    assert m.to_sensor(m.to_body((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)
    upside_down = Mounting(forward="+x", up="-z")
    assert upside_down.to_body((1.0, 2.0, 3.0)) == (1.0, -2.0, -3.0)
    for fwd in ("+x", "-x", "+y", "-y", "+z", "-z"):
        for up in ("+x", "-x", "+y", "-y", "+z", "-z"):
            if fwd[1] == up[1]:
                with pytest.raises(ValueError, match="same sensor axis"):
                    Mounting(fwd, up)
                continue
            r = np.array(Mounting(fwd, up).matrix)
            assert np.allclose(r @ r.T, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="forward"):
        Mounting("x", "+z")
