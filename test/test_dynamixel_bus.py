"""DynamixelBus through the real dynamixel_sdk against the emulated servos.

The emulator serves each write before the SDK reads (``served_port``) on its stepped clock,
and the bus runs on a clock the test sets: what the bus decides depends on the servos and on
that clock, not on how the machine schedules threads. The SDK's own reply timeout (wall time)
is only reached where a servo does not answer at all. Speeds are in bench/bench_dynamixel_bus.py.
"""

import os
import tty

import dynamixel_sdk as sdk
import dynamixel_sdk.port_handler as sdk_port
import pytest

from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.drivers.dynamixel_bus import (
    COMM_PORT_LOST,
    BusConfig,
    BusError,
    DynamixelBus,
    StartupCheckError,
)
from rlg_nodes.emulators.ax18 import ServoBusEmulator
from rlg_nodes.emulators.dxl_protocol import INST_WRITE

IDS = (1, 2, 3, 4)


@pytest.fixture
def emu(tmp_path):
    e = ServoBusEmulator(IDS, link_path=tmp_path / "ttyDXL", clock="stepped")
    yield e
    e.close()


class Clock:
    """The bus's clock, set by the test [s]."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def make_bus(emu, clock=None, port_factory=None, **kw):
    bus = DynamixelBus(BusConfig(port=emu.port, servo_ids=IDS, **kw), clock=clock or Clock(),
                       port_factory=port_factory or emu.served_port)
    bus.open()
    return bus


@pytest.fixture
def bus(emu):
    b = make_bus(emu)
    yield b
    b.close()


def test_config_refuses_bad_values_by_name():
    with pytest.raises(ValueError, match="baud_rate 250000"):
        BusConfig(port="x", baud_rate=250_000)
    with pytest.raises(ValueError, match="unique"):
        BusConfig(port="x", servo_ids=(1, 1))
    with pytest.raises(ValueError, match="return delay"):
        BusConfig(port="x", return_delay_us=600)


def test_open_reports_a_missing_device(tmp_path):
    bus = DynamixelBus(BusConfig(port=str(tmp_path / "nothing")))
    with pytest.raises(BusError, match="cannot open servo port"):
        bus.open()


def test_startup_check_and_configure(emu, bus):
    assert bus.check_servos() == {i: 18 for i in IDS}
    assert emu.register(1, "return_delay_time") == 250
    report = bus.configure()
    for i in IDS:
        s = report.settings[i]
        assert s["return_delay_us"] == 0 and s["status_return_level"] == 2
        assert s["torque_limit_fraction"] == 1.0 and emu.register(i, "torque_limit") == 1023
        assert emu.register(i, "return_delay_time") == 0
    assert "return delay 0 us" in report.lines()[0]
    assert all(emu.register(i, "torque_enable") == 0 for i in IDS), "configure enables nothing"
    # the EEPROM is written only when its value differs
    emu.stats.log.clear()
    bus.configure()
    writes = [p for _, p in emu.stats.log if p.instruction == INST_WRITE]
    assert writes and all(p.params[0] >= 24 for p in writes), "only the RAM torque limit"


def test_configure_writes_the_compliance_settings_and_reads_them_back(emu):
    """The registers the simulation's AX-18A model runs (the file's servo.* keys) reach
    every servo; the EEPROM ones only when they differ; the report shows what was read."""
    wanted = {"cw_compliance_margin": 0, "ccw_compliance_margin": 2, "cw_compliance_slope": 16,
              "ccw_compliance_slope": 16, "punch": 64, "max_torque": 983,
              "alarm_shutdown": 36}
    bus = make_bus(emu, compliance=wanted)
    try:
        bus.check_servos()
        emu.stats.log.clear()
        report = bus.configure()
        for i in IDS:
            assert {n: emu.register(i, n) for n in wanted} == wanted
            assert {n: report.settings[i][n] for n in wanted} == wanted
        written = {p.params[0] for _, p in emu.stats.log if p.instruction == INST_WRITE}
        addresses = {t.BY_NAME[n].address for n in wanted}
        # max_torque (14) and alarm_shutdown (18) already hold the factory values: not written
        assert addresses - written == {t.BY_NAME["max_torque"].address,
                                       t.BY_NAME["alarm_shutdown"].address}
        emu.servo(2)._set("max_torque", 1023)  # a servo whose EEPROM was changed
        bus.configure()
        assert emu.register(2, "max_torque") == 983
    finally:
        bus.close()
    with pytest.raises(ValueError, match="compliance register 'goal_position'"):
        BusConfig(port="x", compliance={"goal_position": 5})
    with pytest.raises(ValueError, match="punch = 2000: expected 0..1023"):
        BusConfig(port="x", compliance={"punch": 2000})


def test_feedback_effort_takes_the_back_emf_out_of_the_load():
    """The load register is the duty: at speed, the torque it stands for is less by the
    back-EMF of that speed (and it scales with the supply voltage)."""
    def block(load, speed, volts):
        return [0, 2, speed & 0xFF, speed >> 8, load & 0xFF, load >> 8, volts, 30]
    still = t.decode_feedback(block(512, 0, 120))
    assert still.effort_nm == pytest.approx(still.torque_nm) == pytest.approx(0.5 * 1.76, 1e-3)
    moving = t.decode_feedback(block(512, 400, 120))  # 400 units CCW: 4.65 rad/s
    emf = 1.76 / t.NO_LOAD_SPEED_RAD_S * moving.velocity_rad_s
    assert moving.effort_nm == pytest.approx(1.76 * 512 / 1023 - emf, abs=1e-3)
    assert moving.torque_nm == pytest.approx(still.torque_nm)  # the register alone: unchanged
    low = t.decode_feedback(block(512, 0, 111))
    assert low.effort_nm == pytest.approx(still.effort_nm * 11.1 / 12.0)


def test_startup_check_names_missing_and_wrong_servos(emu, bus):
    emu.drop_servo(2)
    emu.servo(4)._set("model_number", 12)  # an AX-12A on the bus
    with pytest.raises(StartupCheckError) as info:
        bus.check_servos()
    assert info.value.missing == [2] and info.value.wrong == {4: 12}
    assert "id 2" in str(info.value) and "id 4 (model 12" in str(info.value)


def test_wheel_mode_servo_is_refused(emu, bus):
    emu.servo(3)._set("ccw_angle_limit", 0)
    with pytest.raises(BusError, match="servo 3 is in wheel mode"):
        bus.configure()


def test_feedback_converted_to_si(emu, bus):
    emu.set_position(1, 0.5)
    emu.set_position(2, -1.0)
    bus.set_torque(True, [3])
    emu.set_external_torque(3, 0.44)  # pushed CCW: the motor holds CW (negative)
    emu.servo(4).voltage_v = 11.1
    emu.advance(0.005)  # one step of the model: the motor takes up the torque
    r = bus.read_feedback()
    assert [x.servo_id for x in r] == list(IDS) and all(x.ok and x.errors == () for x in r)
    assert r[0].feedback.position_rad == pytest.approx(0.5, abs=t.RAD_PER_TICK)
    assert r[1].feedback.position_rad == pytest.approx(-1.0, abs=t.RAD_PER_TICK)
    assert r[2].feedback.torque_nm == pytest.approx(-0.44, abs=0.003)
    assert r[3].feedback.voltage_v == pytest.approx(11.1)


def test_sync_write_content(emu, bus):
    bus.set_torque(True)
    assert bus.write_goals({1: 600, 2: 400, 3: 512, 4: 1023}) == sdk.COMM_SUCCESS
    assert bus.write_goals({1: 100, 4: 0}, {1: 50, 4: 0}) == sdk.COMM_SUCCESS
    first, second = emu.sync_writes()
    assert first.params == bytes([30, 2, 1, 88, 2, 2, 144, 1, 3, 0, 2, 4, 255, 3])
    assert second.params == bytes([30, 4, 1, 100, 0, 50, 0, 4, 0, 0, 0, 0])
    assert [emu.register(i, "goal_position") for i in IDS] == [100, 400, 512, 0]
    assert emu.register(1, "moving_speed") == 50
    with pytest.raises(ValueError, match="goal 1024 ticks"):
        bus.write_goals({1: 1024})


def test_every_error_bit_decoded_from_status(emu, bus):
    for bit in t.ERROR_BITS:
        emu.set_error_bits(2, bit.mask)
        reading = bus.read_feedback()[1]
        assert reading.ok and reading.errors == (bit.name,) and reading.error == bit.mask
    emu.set_error_bits(2, 0x7F)
    assert bus.read_feedback()[1].errors == tuple(b.name for b in t.ERROR_BITS)
    assert bus.comm[2].last_error == 0x7F


def test_missing_servo_counted_then_only_probed_then_fault(emu):
    # times in binary fractions of a second: the clock's sums and differences are exact
    clock = Clock()
    bus = make_bus(emu, clock, fault_after_s=0.25, probe_interval_s=0.125, retries=1,
                   offline_after=2)
    bus.mark_start()
    emu.drop_servo(3)
    r = bus.read_feedback()
    assert [x.ok for x in r] == [True, True, False, True] and not r[2].skipped
    assert bus.comm[3].failures == 2, "one retry"
    assert emu.stats.dropped == 2, "both attempts reached the bus"
    assert not bus.read_feedback()[2].skipped and bus.comm[3].missed == 2
    r = bus.read_feedback()[2]
    assert r.skipped and bus.comm[3].transactions == 4, "offline: not read every cycle"
    clock.now = 0.125 - 2 ** -10
    assert bus.read_feedback()[2].skipped, "not yet probe_interval_s since the last try"
    clock.now = 0.125
    assert not bus.read_feedback()[2].skipped, "probed after probe_interval_s"
    assert bus.comm[3].transactions == 5, "a probe has no retry"
    assert bus.read_feedback()[2].skipped, "the next probe is probe_interval_s later"
    assert bus.comm_fault() == [], "fault_after_s since the start has not passed"
    clock.now = 0.25
    assert bus.comm_fault() == [], "a fault after more than fault_after_s"
    clock.now = 0.25 + 2 ** -10
    assert bus.comm_fault() == [3]
    assert bus.comm[3].results["timeout"] == 5 and bus.comm[1].failures == 0
    emu.drop_servo(3, False)
    clock.now = 0.5
    bus.read_feedback()
    assert bus.comm_fault() == [] and bus.comm[3].consecutive_failures == 0
    assert bus.comm[3].last_ok_s == 0.5
    bus.close()


def test_corrupt_packets_counted_and_retried(emu):
    bus = make_bus(emu, retries=2)
    emu.set_corrupt_fraction(0.3)
    ok = sum(r.ok for _ in range(25) for r in bus.read_feedback())
    failures = sum(c.failures for c in bus.comm.values())
    corrupt = sum(c.results["corrupt"] for c in bus.comm.values())
    assert corrupt == failures > 0 and emu.stats.corrupted >= corrupt
    assert ok >= 90, "retries recover most reads"
    bus.close()


def test_hang_up_is_survived_and_the_port_reopened(emu):
    clock = Clock()
    bus = make_bus(emu, clock, reopen_interval_s=0.5, fault_after_s=0.25)
    bus.mark_start()
    emu.hang_up()
    r = bus.read_feedback()  # raises inside the SDK: caught
    assert bus.port_lost and all(not x.ok for x in r)
    assert r[0].result == COMM_PORT_LOST and bus.write_goals({1: 512}) == COMM_PORT_LOST
    clock.now = 0.25
    assert not bus.service() and bus.last_open_error == "", "reopen_interval_s not yet over"
    clock.now = 0.5
    assert not bus.service(), "the device is still gone"
    assert "No such file" in bus.last_open_error or "could not open" in bus.last_open_error
    assert bus.comm_fault() == list(IDS)
    emu.reconnect()
    clock.now = 0.75
    assert not bus.service(), "reopen_interval_s after the last try: not yet"
    clock.now = 1.0
    assert bus.service() and bus.reopen_count == 1
    assert all(x.ok for x in bus.read_feedback())
    assert bus.comm_fault() == []
    bus.close()


def test_a_reused_device_path_is_not_taken_for_the_servo_bus(emu):
    """The adapter goes; another device gets its path (a pty name is reused by the next one
    opened): the bus does not resume on a device whose servos do not answer, says so, and
    resumes once the servo bus itself is back."""
    clock = Clock()

    def port_at(path: str):
        """The emulator's served port while the path leads to it, else the SDK's own."""
        if os.path.realpath(path) == emu.device:
            return emu.served_port(path)
        return sdk.PortHandler(path)

    bus = make_bus(emu, clock, port_factory=port_at, reopen_interval_s=0.5)
    assert bus.check_servos()
    emu.hang_up()
    assert not any(x.ok for x in bus.read_feedback()) and bus.port_lost
    master, slave = os.openpty()  # the stranger: a pty nobody answers Dynamixel on
    try:
        tty.setraw(slave)
        os.symlink(os.ttyname(slave), emu.link_path)
        clock.now = 1.0
        assert not bus.service(), "resumed on a device that is not the servo bus"
        assert bus.port_lost and bus.rejected_count == 1 and bus.port is None
        assert "does not answer as the servo bus" in bus.last_open_error
        assert "[1, 2, 3, 4]" in bus.last_open_error
        assert bus.reopen_count == 0
        os.unlink(emu.link_path)
    finally:
        os.close(master)
        os.close(slave)
    emu.reconnect()  # the servo bus is back at its path
    clock.now = 2.0
    assert bus.service() and bus.reopen_count == 1 and bus.rejected_count == 1
    assert all(x.ok for x in bus.read_feedback())
    bus.close()


def test_port_busy_state_is_cleared_by_reopening(emu):
    bus = make_bus(emu, reopen_interval_s=0.0)
    bus.port.is_using = True  # what the SDK leaves behind after an exception
    assert bus.read_feedback()[0].result == COMM_PORT_LOST
    assert bus.comm[1].results["port_lost"] == 1
    assert bus.service() and all(x.ok for x in bus.read_feedback())
    bus.close()


def test_latency_timer_sets_the_sdk_timeout(emu):
    timeouts = []  # the reply timeout [ms] the SDK set for each transaction

    def recording_port(path):
        port = emu.served_port(path)
        set_timeout = port.setPacketTimeout

        def record(packet_length):
            set_timeout(packet_length)
            timeouts.append(port.packet_timeout)
        port.setPacketTimeout = record
        return port

    saved = sdk_port.LATENCY_TIMER
    try:
        bus = make_bus(emu, port_factory=recording_port, latency_timer_ms=4)
        assert sdk_port.LATENCY_TIMER == 4
        emu.drop_servo(1)
        bus.read_register(1, "present_position")
        assert bus.comm[1].results["timeout"] == 2
        bus.close()
    finally:
        sdk_port.LATENCY_TIMER = saved
    # a 2-byte READ waits for 8 status bytes (0.01 ms each at 1 Mbps) + 2 L + 2 ms:
    # 10.08 ms at L = 4, where the factory L = 16 gives 34.08 ms
    assert timeouts == pytest.approx([8 * 0.01 + 2 * 4 + 2] * 2)


def test_sdk_bulk_read_is_broken_on_protocol_1(emu, bus):
    # why the bus reads servo by servo: GroupBulkRead passes 4 arguments to the Protocol 1
    # bulkReadTx, which takes 3 (dynamixel-sdk 4.1.0)
    group = sdk.GroupBulkRead(bus.port, bus.ph)
    assert group.addParam(1, 36, 8)
    with pytest.raises(TypeError):
        group.txRxPacket()
    assert sdk.GroupSyncRead(bus.port, bus.ph, 36, 8).addParam(1) is False


def test_torque_and_rearm(emu, bus):
    assert bus.set_torque(True) == {i: True for i in IDS}
    assert all(emu.command(i).torque_enabled for i in IDS)
    emu.servo(2)._set("torque_limit", 0)  # after an alarm shutdown
    assert bus.rearm([2]) == {2: True} and emu.register(2, "torque_limit") == 1023
    emu.drop_servo(4)
    assert bus.set_torque(False)[4] is False
