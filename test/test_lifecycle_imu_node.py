"""imu_node's lifecycle on the emulated MPU-6050 (the driver through the smbus2 interface).

The node runs in the test's process, unconfigured (autostart false); a client node in the
same context asks for the transitions through the node's lifecycle services and one executor
spins both. Each step is checked on the emulated chip and on what reaches imu/data.
"""

from __future__ import annotations

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_rig import LifecycleRig
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050_registers import Reg
from rlg_nodes.imu_node import ImuNode

pytestmark = pytest.mark.ros

ADDRESS = 0x68


class Rig(LifecycleRig):
    """imu_node on the emulated chip, unconfigured, and a client reading imu/data."""

    def __init__(self, ros_env: dict) -> None:
        super().__init__(ros_env, lambda ctx: ImuNode(context=ctx, parameter_overrides=[
            Parameter("device", value="emulated"), Parameter("autostart", value=False),
            Parameter("calibration_samples", value=20), Parameter("dlpf_cfg", value=3),
            Parameter("gyro_range_dps", value=1000)]), "imu_lifecycle_test_client")
        self.imu = self.node
        self.data: list[Imu] = []
        self.client.create_subscription(Imu, "imu/data", self.data.append,
                                        qos_profile_sensor_data)

    def stamps_between(self, lo_ns: int, hi_ns: int) -> list[int]:
        return LifecycleRig.stamps_between(self.data, lo_ns, hi_ns)


@pytest.fixture
def rig(ros_env):
    r = Rig(ros_env)
    yield r
    r.close()


def test_each_transition_in_order_and_its_effect_on_the_chip(rig):
    imu = rig.imu
    assert rig.state() == "unconfigured" and imu.bus is None, "nothing opened yet"

    # configure: the chip awake and set as the parameters ask, read without publishing
    configured_ns = rig.now_ns()
    assert rig.ask(Transition.TRANSITION_CONFIGURE)
    assert rig.state() == "inactive"
    chip = imu.bus
    assert not chip.asleep
    assert chip.read_byte_data(ADDRESS, Reg.CONFIG) == 3
    assert chip.read_byte_data(ADDRESS, Reg.GYRO_CONFIG) == (
        regs.GYRO_RANGES[1000].code << regs.FS_SEL_SHIFT)
    # the gyro is calibrated while inactive (the timer reads the chip), nothing goes out
    assert rig.spin_until(lambda: imu.calibration_state == "done")
    rig.imu._tick()
    assert imu.published == 0 and not imu.publishing

    # activate: samples published
    activated_ns = rig.now_ns()
    assert rig.ask(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == "active"
    assert rig.spin_until(lambda: len(rig.stamps_between(activated_ns, 2 ** 63)) >= 5)
    assert rig.stamps_between(configured_ns, activated_ns) == [], "published while inactive"

    # deactivate: publishing stops; the chip is still read (the filter stays current)
    assert rig.ask(Transition.TRANSITION_DEACTIVATE)
    assert rig.state() == "inactive" and not imu.publishing
    deactivated_ns = rig.now_ns()
    reads = imu.driver.stats.reads
    assert rig.spin_until(lambda: imu.driver.stats.reads > reads + 5)
    reactivated_ns = rig.now_ns()
    assert rig.ask(Transition.TRANSITION_ACTIVATE)
    assert rig.spin_until(lambda: rig.stamps_between(reactivated_ns, 2 ** 63))
    assert rig.stamps_between(deactivated_ns, reactivated_ns) == []

    # cleanup: the bus closed
    assert rig.ask(Transition.TRANSITION_DEACTIVATE)
    assert rig.ask(Transition.TRANSITION_CLEANUP)
    assert rig.state() == "unconfigured"
    assert imu.bus is None and imu.driver is None and chip.closed


def test_a_transition_in_the_wrong_state_is_refused_and_the_node_runs_on(rig):
    for asked in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_CLEANUP, 42):
        assert not rig.ask(asked)
        assert rig.state() == "unconfigured"
    assert rig.ask(Transition.TRANSITION_CONFIGURE)
    assert not rig.ask(Transition.TRANSITION_CONFIGURE)
    assert not rig.imu.transition("deactivate")
    assert rig.state() == "inactive"


def test_a_sensor_that_vanishes_after_configure_fails_activate_cleanly(rig):
    assert rig.ask(Transition.TRANSITION_CONFIGURE)
    rig.imu.bus.vanish()  # unplugged, brown-out: no ACK
    assert not rig.ask(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == "inactive"
    assert "failed" in rig.imu.transition_error and not rig.imu.publishing
    rig.imu.bus.reappear()  # back, power-cycled: activate checks and sets it up again
    assert rig.ask(Transition.TRANSITION_ACTIVATE)
    assert rig.state() == "active" and not rig.imu.bus.asleep


def test_a_wrong_chip_fails_configure_and_leaves_the_bus_closed(ros_env, monkeypatch):
    from rlg_nodes.emulators import mpu6050 as emulated

    made = []

    class Clone(emulated.Mpu6050Emulator):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.set_who_am_i(0x98)
            made.append(self)

    monkeypatch.setattr(emulated, "Mpu6050Emulator", Clone)
    r = Rig(ros_env)
    try:
        assert not r.ask(Transition.TRANSITION_CONFIGURE)
        assert r.state() == "unconfigured"
        assert "WHO_AM_I" in r.imu.transition_error and "accept_clone" in r.imu.transition_error
        assert r.imu.bus is None and made and made[-1].closed
    finally:
        r.close()


def test_a_transition_that_raises_is_an_error_handled_safely(rig, monkeypatch):
    """An exception inside configure (here: the calibration set-up) is logged and handled as
    ERROR: on_error closes the bus, the node is back unconfigured and can be configured."""
    def broken() -> None:
        raise RuntimeError("calibration set-up broke")

    monkeypatch.setattr(rig.imu, "_start_calibration", broken)
    assert not rig.ask(Transition.TRANSITION_CONFIGURE)
    assert rig.state() == "unconfigured"
    assert "configure raised RuntimeError: calibration set-up broke" in rig.imu.transition_error
    assert rig.imu.bus is None and rig.imu.timer is None
    monkeypatch.undo()
    assert rig.ask(Transition.TRANSITION_CONFIGURE) and rig.state() == "inactive"
