"""The emulated MPU-6050: register file, sleep/reset, DLPF, rates, noise, seeding, faults."""

import errno
import math

import numpy as np
import pytest

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050 import Mpu6050, decode_data_block
from rlg_nodes.drivers.mpu6050_registers import Reg
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator

G = regs.STANDARD_GRAVITY_M_S2
A = 0x68


def test_reset_values_are_zero_except_pwr_mgmt_1_and_who_am_i():
    emu = Mpu6050Emulator()
    values = {r: emu.read_byte_data(A, r) for r in range(0x80)}
    assert values.pop(Reg.PWR_MGMT_1) == 0x40
    assert values.pop(Reg.WHO_AM_I) == 0x68
    assert set(values.values()) == {0}


def test_sleep_is_honoured_and_device_reset_restores_defaults():
    emu = Mpu6050Emulator(seed=1)
    for _ in range(5):
        assert emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14) == [0] * 14  # asleep
    emu.write_byte_data(A, Reg.PWR_MGMT_1, 0x01)
    az = decode_data_block(emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14))[2]
    assert az == pytest.approx(16384, abs=300)  # +1 g at +-2 g
    emu.write_byte_data(A, Reg.ACCEL_CONFIG, 0x18)
    emu.write_byte_data(A, Reg.PWR_MGMT_1, 0x80)  # DEVICE_RESET
    assert emu.read_byte_data(A, Reg.PWR_MGMT_1) == 0x40
    assert emu.read_byte_data(A, Reg.ACCEL_CONFIG) == 0
    before = emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14)
    assert emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14) == before  # asleep again


def test_read_only_registers_ignore_writes_and_bus_limits_are_enforced():
    emu = Mpu6050Emulator()
    emu.write_byte_data(A, Reg.WHO_AM_I, 0x11)
    emu.write_byte_data(A, Reg.ACCEL_XOUT_H, 0x11)
    assert emu.read_byte_data(A, Reg.WHO_AM_I) == 0x68
    assert emu.read_byte_data(A, Reg.ACCEL_XOUT_H) == 0
    with pytest.raises(ValueError, match="32"):
        emu.read_i2c_block_data(A, 0, 33)
    with pytest.raises(ValueError, match="byte"):
        emu.write_byte_data(A, Reg.CONFIG, 256)
    with pytest.raises(OSError) as info:
        emu.read_byte_data(0x69, Reg.WHO_AM_I)
    assert info.value.errno == errno.EREMOTEIO


def _gain_at(freq_hz, dlpf_cfg):
    """Amplitude ratio of the emulated gyro to a true sinusoidal rate."""
    emu = Mpu6050Emulator(noise=False, gyro_bias_rad_s=(0, 0, 0), time_mode="manual")
    drv = Mpu6050(emu, gyro_range_dps=2000, dlpf_cfg=dlpf_cfg)
    dt = 1.0 / drv.sample_rate_hz
    amp = math.radians(500.0)
    out = []
    n = int(round(4.0 / (freq_hz * dt)))  # four periods
    for k in range(n):
        emu.set_motion((0.0, 0.0, 0.0), (amp * math.sin(2 * math.pi * freq_hz * k * dt), 0, 0))
        emu.advance(dt)
        out.append(drv.read().gyro[0])
    return (max(out[n // 2:]) - min(out[n // 2:])) / (2 * amp)


@pytest.mark.parametrize("cfg", [2, 4, 6])
def test_dlpf_bandwidth_follows_the_setting(cfg):
    bw = regs.DLPF_SETTINGS[cfg].gyro_bandwidth_hz
    assert _gain_at(bw / 10, cfg) > 0.97
    assert _gain_at(bw, cfg) == pytest.approx(1 / math.sqrt(2), abs=0.07)


def test_output_rate_follows_divider_and_dlpf():
    emu = Mpu6050Emulator(time_mode="manual")
    Mpu6050(emu, dlpf_cfg=3, sample_rate_div=9)  # 1 kHz / 10
    latched = emu.samples_latched
    for _ in range(100):
        emu.advance(0.001)
    assert emu.samples_latched - latched == 10
    emu.write_byte_data(A, Reg.CONFIG, 0)  # DLPF 0: 8 kHz gyro output rate
    assert emu.sample_rate_hz == pytest.approx(800.0)


def test_noise_matches_the_datasheet_densities():
    emu = Mpu6050Emulator(seed=11, gyro_bias_rad_s=(0, 0, 0))
    drv = Mpu6050(emu, accel_range_g=2, gyro_range_dps=250, dlpf_cfg=2)
    s = np.array([drv.read().accel + drv.read().gyro for _ in range(4000)])
    accel_std = regs.ACCEL_NOISE_DENSITY_MPS2_PER_SQRT_HZ * math.sqrt(94.0)
    gyro_std = regs.GYRO_NOISE_DENSITY_RAD_S_PER_SQRT_HZ * math.sqrt(98.0)
    assert s[:, 0:3].std(axis=0) == pytest.approx([accel_std] * 3, rel=0.1)
    assert s[:, 3:6].std(axis=0) == pytest.approx([gyro_std] * 3, rel=0.1)
    assert s[:, 2].mean() == pytest.approx(G, abs=0.01)


def test_gyro_bias_is_seeded_within_the_zero_rate_tolerance_and_noise_is_reproducible():
    a, b, c = (Mpu6050Emulator(seed=s) for s in (5, 5, 6))
    assert a.gyro_bias_rad_s == b.gyro_bias_rad_s != c.gyro_bias_rad_s
    assert max(map(abs, a.gyro_bias_rad_s)) <= math.radians(20.0)
    reads = []
    for emu in (a, b, c):
        drv = Mpu6050(emu)
        reads.append([drv.read().raw for _ in range(20)])
    assert reads[0] == reads[1] != reads[2]


def test_bias_shows_in_the_readings():
    emu = Mpu6050Emulator(seed=1, gyro_bias_rad_s=(0.1, -0.2, 0.0), noise=False)
    s = Mpu6050(emu, gyro_range_dps=250).read()
    assert s.gyro[0] == pytest.approx(0.1, abs=1e-4)
    assert s.gyro[1] == pytest.approx(-0.2, abs=1e-4)


def test_clock_mode_repeats_a_sample_until_the_next_output_period():
    now = [0.0]
    emu = Mpu6050Emulator(seed=2, time_mode="clock", clock=lambda: now[0])
    drv = Mpu6050(emu, sample_rate_div=9)  # 100 Hz
    now[0] += 0.01
    first = emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14)
    now[0] += 0.004
    assert emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14) == first
    now[0] += 0.007
    assert emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14) != first
    assert drv.read().accel[2] == pytest.approx(G, abs=0.1)


def test_data_ready_flag_set_on_a_new_sample_and_cleared_by_reading():
    emu = Mpu6050Emulator(time_mode="manual")
    Mpu6050(emu)
    emu.advance(0.001)
    assert emu.read_byte_data(A, Reg.INT_STATUS) & 1
    assert emu.read_byte_data(A, Reg.INT_STATUS) == 0


def test_fault_injection():
    emu = Mpu6050Emulator(seed=3, error_rate=0.25)
    fails = 0
    for _ in range(2000):
        try:
            emu.read_byte_data(A, Reg.WHO_AM_I)
        except OSError as exc:
            assert exc.errno == errno.EIO
            fails += 1
    assert 400 < fails < 600
    emu.error_rate = 0.0
    emu.fail_next(2, errno.EREMOTEIO)
    for _ in range(2):
        with pytest.raises(OSError):
            emu.read_byte_data(A, Reg.WHO_AM_I)
    assert emu.read_byte_data(A, Reg.WHO_AM_I) == 0x68
    emu.vanish()
    with pytest.raises(OSError):
        emu.write_byte_data(A, Reg.PWR_MGMT_1, 1)
    emu.reappear()
    assert emu.asleep
    emu.set_who_am_i(0x98)
    assert emu.read_byte_data(A, Reg.WHO_AM_I) == 0x98
    emu.write_byte_data(A, Reg.PWR_MGMT_1, 1)
    emu.freeze()
    frozen = emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14)
    assert all(emu.read_i2c_block_data(A, Reg.ACCEL_XOUT_H, 14) == frozen for _ in range(10))
    emu.close()
    with pytest.raises(OSError):
        emu.read_byte_data(A, Reg.WHO_AM_I)


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match="time_mode"):
        Mpu6050Emulator(time_mode="fast")
    with pytest.raises(ValueError, match="clock"):
        Mpu6050Emulator(time_mode="clock")
    with pytest.raises(ValueError, match="error_rate"):
        Mpu6050Emulator(error_rate=1.5)
    with pytest.raises(ValueError, match="dt_s"):
        Mpu6050Emulator().advance(-0.1)
