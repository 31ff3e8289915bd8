"""IMU speed figures: driver decode + filter per sample, SimulatedImu per sample, and imu_node's
achieved publish rate and CPU use at 200 Hz and 1 kHz on the emulated chip.

Run: .venv/bin/python bench/bench_imu.py   (prints its figures; ~30 s)
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from rlg_nodes.drivers.mpu6050 import Mpu6050  # noqa: E402
from rlg_nodes.drivers.mpu6050_registers import STANDARD_GRAVITY_M_S2 as G  # noqa: E402
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator  # noqa: E402
from rlg_nodes.simulated_gear.imu import SimulatedImu  # noqa: E402
from rlg_sim.model.tilt_filter import TiltEstimator  # noqa: E402


def per_call_us(fn, n: int) -> float:
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def bench_cores(n: int = 20000) -> None:
    emu = Mpu6050Emulator(seed=0, time_mode="manual")
    drv = Mpu6050(emu, accel_range_g=8, gyro_range_dps=500)
    emu.set_motion((0.3, 1.0, G), (0.05, 0.0, 0.0))
    emu.advance(0.001)
    block = emu.read_i2c_block_data(0x68, 0x3B, 14)
    est = TiltEstimator()
    sample = drv.decode(block)
    decode = per_call_us(lambda: drv.decode(block), n)
    filt = per_call_us(lambda: est.update(sample.accel, sample.gyro, 0.001), n)

    def decode_and_filter() -> None:
        s = drv.decode(block)
        est.update(s.accel, s.gyro, 0.001)

    both = per_call_us(decode_and_filter, n)
    emu_us = per_call_us(lambda: emu.advance(0.001), n)
    imu = SimulatedImu(seed=0)
    t = [0.0]

    def sim_step() -> None:
        t[0] += 0.001
        imu.step(t[0], (0.3, 1.0, G), (0.05, 0.0, 0.0))

    sim = per_call_us(sim_step, n)
    print(f"driver decode (14 bytes -> SI sample):        {decode:7.1f} us/sample")
    print(f"TiltEstimator.update (roll + pitch):          {filt:7.1f} us/sample")
    print(f"driver decode + filter update:                {both:7.1f} us/sample")
    print(f"emulator advance + latch (1 ms):              {emu_us:7.1f} us/sample")
    print(f"SimulatedImu.step (emulator+driver+filter):   {sim:7.1f} us/sample "
          f"({1e6 / sim / 1000:.1f}x real time at 1 kHz)")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_node(rate_hz: float, domain: int, seconds: float = 8.0) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               AMENT_PREFIX_PATH=os.environ.get("AMENT_PREFIX_PATH", sys.prefix),
               ROS_LOG_DIR=tempfile.mkdtemp(prefix="bench-imu-"), PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rlg_nodes.imu_node", "--ros-args", "-p", "device:=emulated",
         "-p", f"rate_hz:={rate_hz}", "-p", "calibration_samples:=100"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_imu", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    stamps: list[float] = []
    node.create_subscription(
        Imu, "imu/data",
        lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9),
        qos_profile_sensor_data)
    try:
        end = time.monotonic() + 20
        while not stamps and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(1.0)  # let discovery and calibration settle
        stamps.clear()
        c0, t0 = cpu_s(proc.pid), time.monotonic()
        while time.monotonic() - t0 < seconds:
            ex.spin_once(timeout_sec=0.01)
        c1, t1 = cpu_s(proc.pid), time.monotonic()
    finally:
        proc.send_signal(2)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    if len(stamps) > 1:
        # message stamps are the node's read times: its achieved rate, not the receiver's
        achieved = (len(stamps) - 1) / (max(stamps) - min(stamps))
    else:
        achieved = 0.0
    print(f"imu_node at {rate_hz:6.0f} Hz: publishes {achieved:7.1f} Hz (stamps), received "
          f"{len(stamps) / (t1 - t0):7.1f} msg/s, node CPU {100 * (c1 - c0) / (t1 - t0):5.1f} %")


if __name__ == "__main__":
    bench_cores()
    base = int(os.environ.get("RLG_TEST_DOMAIN_BASE", "60"))
    bench_node(200.0, base + 30)
    bench_node(1000.0, base + 31)
