"""The AX-18A emulator, driven by the real dynamixel_sdk over its pseudo-terminal.

Most tests talk through ``emu.served_port()``: each write returns once the emulator has
handled it and its replies are readable, so what the SDK sees depends on the servos' state
alone, not on how fast a thread gets scheduled (the SDK gives up on a reply after 34 ms of
wall time). Their emulator runs on the stepped clock: servos move only when the test advances
it. The serving thread and the realtime clock have tests of their own.
"""

import math
import os
import select
import signal
import subprocess
import sys
import time

import dynamixel_sdk as sdk
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.emulators import ax18
from rlg_nodes.emulators.ax18 import ServoBusEmulator
from rlg_nodes.emulators.dxl_protocol import (
    INST_PING,
    INST_READ,
    INST_SYNC_WRITE,
    PacketParser,
    instruction_packet,
)


@pytest.fixture
def emu():
    e = ServoBusEmulator((1, 2, 3), clock="stepped")
    yield e
    e.close()


@pytest.fixture
def port(emu):
    p = emu.served_port()
    assert p.openPort()
    yield p
    p.closePort()


ph = sdk.PacketHandler(1.0)


class WallClockJump:
    """Stands in for the emulator module's `time`: monotonic() reads `offset` seconds late."""

    def __init__(self) -> None:
        self.offset = 0.0

    def monotonic(self) -> float:
        return time.monotonic() + self.offset

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)


# -- parser -----------------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.integers(1, 50))
def test_parser_survives_random_bytes(data, chunk):
    parser = PacketParser()
    for i in range(0, len(data), chunk):
        for p in parser.feed(data[i:i + chunk]):
            assert p.size == len(p.params) + 6 and 0 <= p.servo_id <= 0xFE
    assert parser.pending <= len(data)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=60), st.integers(0, 253), st.binary(max_size=20), st.integers(1, 9))
def test_parser_finds_a_packet_after_garbage(garbage, servo_id, params, chunk):
    packet = instruction_packet(servo_id, INST_READ, params)
    parser = PacketParser()
    parser.feed(garbage)
    parser.expire()  # a pause on the wire: the servo forgets a partial packet
    found = []
    stream = packet + packet
    for i in range(0, len(stream), chunk):
        found += parser.feed(stream[i:i + chunk])
    assert [(p.servo_id, p.params, p.checksum_ok) for p in found] == [(servo_id, params, True)] * 2


def test_parser_flags_a_bad_checksum():
    bad = bytearray(instruction_packet(1, INST_READ, [36, 8]))
    bad[-1] ^= 0xFF
    (p,) = PacketParser().feed(bytes(bad))
    assert not p.checksum_ok and p.servo_id == 1


# -- protocol through the SDK -------------------------------------------------------------

def test_ping_reads_the_model_number_and_missing_ids_time_out(emu, port):
    assert ph.ping(port, 2) == (18, sdk.COMM_SUCCESS, 0)
    packets, replies = emu.stats.packets, emu.stats.replies
    assert ph.ping(port, 9)[1] == sdk.COMM_RX_TIMEOUT
    assert emu.stats.packets == packets + 1, "the emulator received the ping ..."
    assert emu.stats.replies == replies, "... and did not answer it"


def test_read_of_address_0_returns_the_factory_table(emu, port):
    data, result, error = ph.readTxRx(port, 3, 0, t.TABLE_SIZE)
    assert result == sdk.COMM_SUCCESS and error == 0
    for e in t.CONTROL_TABLE:
        value = data[e.address] if e.size == 1 else t.word(data[e.address], data[e.address + 1])
        if e.name == "id":
            assert value == 3
        elif not e.name.startswith("present") and e.name not in ("goal_position", "moving"):
            assert value == e.default, e.name


def test_write_then_read_and_range_errors(emu, port):
    assert ph.write2ByteTxRx(port, 1, 32, 300) == (sdk.COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 1, 32) == (300, sdk.COMM_SUCCESS, 0)
    range_bit = t.ERROR_MASK["range"]
    assert ph.write2ByteTxRx(port, 1, 30, 2000) == (sdk.COMM_SUCCESS, range_bit)
    assert ph.write2ByteTxRx(port, 1, 36, 5) == (sdk.COMM_SUCCESS, range_bit), "read-only"
    assert ph.write1ByteTxRx(port, 1, 20, 5) == (sdk.COMM_SUCCESS, range_bit), "a gap"
    assert emu.register(1, "goal_position") != 2000


def test_angle_limit_error_clamps_the_goal(emu, port):
    assert ph.write2ByteTxRx(port, 2, 8, 800)[0] == sdk.COMM_SUCCESS  # CCW limit
    assert ph.write2ByteTxRx(port, 2, 30, 900) == (sdk.COMM_SUCCESS, t.ERROR_MASK["angle_limit"])
    assert emu.register(2, "goal_position") == 800


def test_broadcast_gets_no_reply(emu, port):
    packets, replies = emu.stats.packets, emu.stats.replies
    assert ph.write1ByteTxRx(port, t.BROADCAST_ID, 25, 1)[0] == sdk.COMM_SUCCESS
    # handled (the served port returns after that, with any reply readable) ...
    assert emu.stats.packets == packets + 1
    assert all(emu.register(i, "led") == 1 for i in (1, 2, 3))
    # ... and not answered
    assert emu.stats.replies == replies
    assert port.getBytesAvailable() == 0


def test_reg_write_waits_for_action(emu, port):
    assert ph.regWriteTxRx(port, 1, 25, 1, [1]) == (sdk.COMM_SUCCESS, 0)
    assert emu.register(1, "led") == 0 and emu.register(1, "registered") == 1
    assert ph.action(port, 1) == sdk.COMM_SUCCESS
    assert emu.register(1, "led") == 1 and emu.register(1, "registered") == 0
    # ACTION without a registered write: instruction error
    _, result, error = ph.txRxPacket(port, [0, 0, 1, 2, 5, 0])
    assert result == sdk.COMM_SUCCESS and error == t.ERROR_MASK["instruction"]


def test_unknown_instruction_and_bad_checksum_set_their_bits(port):
    _, result, error = ph.txRxPacket(port, [0, 0, 2, 2, 0x42, 0])
    assert result == sdk.COMM_SUCCESS and error == t.ERROR_MASK["instruction"]
    bad = bytearray(instruction_packet(2, INST_READ, [36, 2]))
    bad[-1] ^= 0x55
    port.is_using = True
    port.setPacketTimeout(6)
    assert port.writePort(bytes(bad)) == len(bad)
    rx, result = ph.rxPacket(port)
    assert result == sdk.COMM_SUCCESS and rx[4] == t.ERROR_MASK["checksum"]


def test_sync_write_moves_several_servos_in_one_packet(emu, port):
    group = sdk.GroupSyncWrite(port, ph, 30, 4)
    for i, (goal, speed) in {1: (600, 100), 3: (400, 0)}.items():
        assert group.addParam(i, [goal & 0xFF, goal >> 8, speed & 0xFF, speed >> 8])
    assert group.txPacket() == sdk.COMM_SUCCESS
    assert emu.register(3, "goal_position") == 400
    assert emu.register(1, "goal_position") == 600 and emu.register(1, "moving_speed") == 100
    assert emu.register(2, "goal_position") == 512, "not in the packet: unchanged"
    (packet,) = emu.sync_writes()
    assert packet.params == bytes([30, 4, 1, 88, 2, 100, 0, 3, 144, 1, 0, 0])


def test_status_return_level_and_eeprom_survives_power_cycle(emu, port):
    assert ph.write1ByteTxRx(port, 1, 5, 0) == (sdk.COMM_SUCCESS, 0)  # return delay, EEPROM
    assert ph.write1ByteTxRx(port, 1, 25, 1) == (sdk.COMM_SUCCESS, 0)  # LED, RAM
    emu.servo(1).power_cycle()
    assert emu.register(1, "return_delay_time") == 0 and emu.register(1, "led") == 0
    ph.write1ByteTxRx(port, 1, 16, 1)  # status return level 1 from now on: READ only
    assert emu.register(1, "status_return_level") == 1
    assert ph.write1ByteTxRx(port, 1, 25, 1)[0] == sdk.COMM_RX_TIMEOUT, "level 1: no reply"
    assert ph.read1ByteTxRx(port, 1, 25) == (1, sdk.COMM_SUCCESS, 0)


def test_first_order_motion_honours_the_speed_limit(emu, port):
    slow = t.rad_s_to_speed(1.0)
    limit = t.speed_to_rad_s(slow)  # 86 units = 0.9997 rad/s
    ph.write2ByteTxRx(port, 1, 32, slow)
    ph.write1ByteTxRx(port, 1, 24, 1)
    goal = t.rad_to_ticks(0.5)
    ph.write2ByteTxRx(port, 1, 30, goal)
    emu.advance(0.2)
    pos, _, _ = ph.read2ByteTxRx(port, 1, 36)
    # 0.2 s at the limit (the first-order step would be faster this far from the goal),
    # read on the tick grid
    assert t.ticks_to_rad(pos) == pytest.approx(0.2 * limit, abs=t.RAD_PER_TICK)
    speed, _, _ = ph.read2ByteTxRx(port, 1, 38)
    assert t.speed_to_rad_s(speed) == pytest.approx(limit, abs=t.RAD_S_PER_SPEED_UNIT)
    assert ph.read1ByteTxRx(port, 1, 46)[0] == 1, "moving flag"
    emu.advance(0.5)  # 0.3 rad to go at the limit, then the first-order tail (tau 30 ms)
    assert ph.read2ByteTxRx(port, 1, 36)[0] == goal
    assert ph.read1ByteTxRx(port, 1, 46)[0] == 0, "arrived: not moving"


def test_torque_off_servo_does_not_move(emu, port):
    ph.write2ByteTxRx(port, 2, 30, 700)
    emu.advance(0.5)
    assert ph.read2ByteTxRx(port, 2, 36)[0] == 512
    # the same half second with torque on covers the 188 ticks (1 rad at up to 10 rad/s)
    ph.write1ByteTxRx(port, 2, 24, 1)
    ph.write2ByteTxRx(port, 2, 30, 700)
    emu.advance(0.5)
    assert ph.read2ByteTxRx(port, 2, 36)[0] == 700


def test_load_reflects_external_torque(emu, port):
    ph.write1ByteTxRx(port, 1, 24, 1)
    ph.write2ByteTxRx(port, 1, 30, 512)
    emu.set_external_torque(1, -0.6)  # pushes CW: the motor holds CCW (positive)
    emu.advance(0.005)  # one step of the model: the motor answers the torque at once
    load, _, _ = ph.read2ByteTxRx(port, 1, 40)
    assert t.load_to_nm(load) == pytest.approx(0.6, abs=0.01)
    emu.set_external_torque(1, 0.9)
    emu.advance(0.005)
    assert t.load_to_nm(ph.read2ByteTxRx(port, 1, 40)[0]) == pytest.approx(-0.9, abs=0.01)
    assert ph.read2ByteTxRx(port, 1, 36)[0] == 512, "held in place below the torque limit"


def test_overload_back_drives_and_shuts_down_until_rearmed(emu, port):
    ph.write2ByteTxRx(port, 3, 34, 300)  # torque limit 29 % = 0.52 N m
    ph.write1ByteTxRx(port, 3, 24, 1)
    ph.write2ByteTxRx(port, 3, 30, 512)
    emu.set_external_torque(3, 1.0)
    overload = t.ERROR_MASK["overload"]
    delay = emu.servo(3).model.overload_delay_s
    emu.advance(delay - 0.05)
    assert not ph.read1ByteTxRx(port, 3, 24)[2] & overload, "saturated, not for long enough"
    emu.advance(0.1)
    assert ph.read1ByteTxRx(port, 3, 24)[2] & overload
    assert ph.read2ByteTxRx(port, 3, 36)[0] > 512, "pushed CCW by the excess torque"
    assert ph.read2ByteTxRx(port, 3, 34)[0] == 0, "alarm shutdown zeroes the torque limit"
    emu.set_external_torque(3, 0.0)
    assert ph.write2ByteTxRx(port, 3, 34, 1023) == (sdk.COMM_SUCCESS, 0), "re-armed"


@pytest.fixture
def ax_port():
    """One servo that moves by the simulation's AX-18A model (ServoModel(law="ax18a"))."""
    e = ServoBusEmulator((1,), clock="stepped", model=ax18.ServoModel(law="ax18a"))
    p = e.served_port()
    assert p.openPort()
    yield e, p
    p.closePort()
    e.close()


def test_ax18a_law_holds_a_load_inside_the_compliance_band(ax_port):
    """The law on the registers as written: the output reaches the goal, sags under an
    external load until the duty holds it (inside margin + slope), and the load register
    reads that duty, not the torque."""
    emu, port = ax_port
    ph.write1ByteTxRx(port, 1, 24, 1)
    goal = t.rad_to_ticks(0.4)
    ph.write2ByteTxRx(port, 1, 30, goal)
    emu.advance(0.6)
    pos = ph.read2ByteTxRx(port, 1, 36)[0]
    assert abs(pos - goal) <= 1  # the margin: no output within a tick
    emu.set_external_torque(1, -0.5)  # a load pushing CW
    emu.advance(1.0)
    pos = ph.read2ByteTxRx(port, 1, 36)[0]
    assert 1 < goal - pos < 1 + 32, "sagged, but inside the slope"
    load = ph.read2ByteTxRx(port, 1, 40)[0]
    duty = t.register_value(load) / 1023
    # holding 0.5 N m at rest: duty x stall torque = load + friction's share (<= 0.03 N m)
    assert duty * t.STALL_TORQUE_NM == pytest.approx(0.5, abs=0.04)
    assert ph.read2ByteTxRx(port, 1, 38)[0] & 0x3FF <= 2, "at rest"
    # a softer slope register, written over the bus, sags further under the same load (CCW:
    # the error's side, the output being pushed CW of its goal)
    ph.write1ByteTxRx(port, 1, 29, 128)
    emu.advance(1.0)
    assert goal - ph.read2ByteTxRx(port, 1, 36)[0] > goal - pos


def test_ax18a_law_overloads_when_the_duty_stays_at_its_limit(ax_port):
    emu, port = ax_port
    ph.write1ByteTxRx(port, 1, 24, 1)
    ph.write2ByteTxRx(port, 1, 30, 512)
    emu.set_external_torque(1, 2.5)  # more than the motor can hold
    emu.advance(emu.servo(1).model.overload_delay_s + 0.1)
    assert ph.read1ByteTxRx(port, 1, 24)[2] & t.ERROR_MASK["overload"]
    assert ph.read2ByteTxRx(port, 1, 34)[0] == 0, "the factory alarm shutdown"


def test_condition_bits_voltage_and_heat(emu, port):
    emu.set_voltage(2, 5.5)
    assert ph.ping(port, 2)[2] == t.ERROR_MASK["input_voltage"]
    emu.set_voltage(2, 12.0)
    emu.set_temperature(2, 80)
    ph.write1ByteTxRx(port, 2, 24, 1)
    assert ph.ping(port, 2)[2] & t.ERROR_MASK["overheating"]
    assert emu.register(2, "torque_limit") == 0, "alarm shutdown on heat (checked per packet)"


@pytest.mark.parametrize("bit", t.ERROR_BITS, ids=lambda b: b.name)
def test_injected_error_bits_reach_the_sdk(emu, port, bit):
    emu.set_error_bits(1, bit.mask)
    _, result, error = ph.readTxRx(port, 1, 36, 8)
    assert result == sdk.COMM_SUCCESS and t.decode_error_bits(error) == (bit.name,)


def test_drop_corrupt_and_hang_up(emu, port):
    emu.drop_servo(2)
    assert ph.read2ByteTxRx(port, 2, 36)[1] == sdk.COMM_RX_TIMEOUT
    assert emu.stats.dropped == 1, "received, and not answered because dropped"
    emu.drop_servo(2, False)
    emu.set_corrupt_fraction(1.0)
    assert ph.read2ByteTxRx(port, 2, 36)[1] == sdk.COMM_RX_CORRUPT
    assert emu.stats.corrupted == 1
    emu.set_corrupt_fraction(0.0)
    assert ph.read2ByteTxRx(port, 2, 36)[1] == sdk.COMM_SUCCESS
    emu.hang_up()
    with pytest.raises(Exception):  # noqa: B017 - the SDK lets pyserial/termios errors out
        ph.read2ByteTxRx(port, 2, 36)
    assert port.is_using, "the SDK leaves the port busy after the exception"
    assert ph.read2ByteTxRx(port, 2, 36)[1] == sdk.COMM_PORT_BUSY


def test_link_follows_reconnect(tmp_path):
    link = tmp_path / "ttyDXL"
    with ServoBusEmulator((1,), link_path=link) as e:  # the serving thread answers
        assert os.readlink(link) == e.device
        e.hang_up()
        assert not os.path.lexists(link), "unplugged: the link goes, as udev removes it"
        e.reconnect()
        assert os.readlink(link) == e.device
        p = e.served_port(link)  # with the thread serving, it waits for the thread's answer
        assert p.openPort() and ph.ping(p, 1)[0] == 18
        p.closePort()
    assert not os.path.lexists(link)


def test_realtime_clock_moves_the_servos_by_wall_time(monkeypatch):
    wall = WallClockJump()
    monkeypatch.setattr(ax18, "time", wall)
    with ServoBusEmulator((1,)) as e:  # realtime clock, serving thread
        p = e.served_port()
        assert p.openPort()
        goal = t.rad_to_ticks(0.4)
        assert ph.write1ByteTxRx(p, 1, 24, 1) == (sdk.COMM_SUCCESS, 0)
        assert ph.write2ByteTxRx(p, 1, 30, goal) == (sdk.COMM_SUCCESS, 0)
        wall.offset += 10.0  # ten seconds pass on the emulator's wall clock: it gets there
        assert ph.read2ByteTxRx(p, 1, 36) == (goal, sdk.COMM_SUCCESS, 0)
        p.closePort()


def test_plant_owns_the_motion(monkeypatch):
    wall = WallClockJump()
    monkeypatch.setattr(ax18, "time", wall)
    with ServoBusEmulator((1, 2), clock="stepped") as e:  # stepped clock, serving thread
        p = e.served_port()
        p.openPort()
        ph.write1ByteTxRx(p, 1, 24, 1)
        ph.write2ByteTxRx(p, 1, 30, t.rad_to_ticks(0.4))
        cmd = e.command(1)
        assert cmd.torque_enabled and cmd.goal_rad == pytest.approx(0.4, abs=t.RAD_PER_TICK)
        assert cmd.speed_limit_rad_s == math.inf
        assert cmd.torque_limit_nm == pytest.approx(983 / 1023 * t.STALL_TORQUE_NM)
        wall.offset += 10.0  # the ten seconds that move a realtime servo (test above) ...
        assert ph.read2ByteTxRx(p, 1, 36)[0] == 512, "stepped clock: nothing moves by itself"
        e.advance(0.5)  # ... and half a second of the plant's steps does
        assert ph.read2ByteTxRx(p, 1, 36)[0] == t.rad_to_ticks(0.4)
        e.use_external_motion(True, [2])
        e.set_present_state(2, -0.3, 0.5, 0.25)
        data, _, _ = ph.readTxRx(p, 2, 36, 8)
        fb = t.decode_feedback(data)
        assert fb.position_rad == pytest.approx(-0.3, abs=t.RAD_PER_TICK)
        assert fb.velocity_rad_s == pytest.approx(0.5, abs=t.RAD_S_PER_SPEED_UNIT)
        assert fb.torque_nm == pytest.approx(0.25, abs=0.002)
        p.closePort()


def test_sync_write_to_absent_or_malformed_is_ignored(emu, port):
    port.is_using = True
    absent = instruction_packet(t.BROADCAST_ID, INST_SYNC_WRITE, [30, 2, 9, 0, 1])
    malformed = instruction_packet(t.BROADCAST_ID, INST_SYNC_WRITE, [30, 2, 9, 0, 1, 1, 44])
    port.writePort(absent + malformed)
    port.is_using = False
    assert len(emu.sync_writes()) == 2, "both received and handled"
    assert all(emu.register(i, "goal_position") == 512 for i in (1, 2, 3))


def read_line(proc: subprocess.Popen, timeout_s: float) -> str:
    """The first line the process prints, waiting at most timeout_s (readline would block)."""
    fd, line = proc.stdout.fileno(), b""
    deadline = time.monotonic() + timeout_s
    while not line.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            break
        byte = os.read(fd, 1)  # byte by byte: nothing past the line is taken from the pipe
        if not byte:
            break  # it exited
        line += byte
    return line.decode()


def test_emulate_servos_command_serves_until_sigint(tmp_path):
    link = tmp_path / "ttyDXL"
    log = tmp_path / "emulate-servos.log"
    with log.open("w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "rlg_nodes.commands.emulate_servos", "--ids", "5", "6",
             "--return-delay-us", "20", "--link", str(link)],
            stdout=subprocess.PIPE, stderr=err)
    try:
        # printed once it serves; start-up on a loaded machine may take seconds
        assert read_line(proc, 60.0).strip() == str(link), log.read_text()
        p = sdk.PortHandler(str(link))
        assert p.openPort()
        # Another process answers, at the pace the machine allows: the SDK's transactions
        # would give up after 34 ms. Send the packets, then let the SDK's parser wait for
        # each status with a generous deadline. The emulator answers in order, so the first
        # status being id 6's shows that id 1 said nothing.
        p.writePort(instruction_packet(1, INST_PING) + instruction_packet(6, INST_READ, [0, 2])
                    + instruction_packet(5, INST_READ, [5, 1]))
        replies = []
        for _ in range(2):
            p.setPacketTimeoutMillis(60_000)
            rx, result = ph.rxPacket(p)
            assert result == sdk.COMM_SUCCESS, ph.getTxRxResult(result)
            replies.append((rx[2], rx[4], list(rx[5:-1])))
        assert replies[0] == (6, 0, [18, 0]), "model number 18 at id 6, and nothing from id 1"
        assert replies[1] == (5, 0, [10]), "return delay register = 20 us / 2 us"
        p.closePort()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert not os.path.lexists(link)


# -- wire faults: a servo at another baud rate, two servos on one id ---------------------------


def test_baud_register_for_the_ax18a_rates():
    assert ax18.baud_register_for(1_000_000) == 1
    assert ax18.baud_register_for(57_600) == 34
    assert ax18.baud_register_for(115_200) == 16
    assert ax18.baud_register_for(250_000) == 7
    with pytest.raises(ValueError, match="3000000 bit/s"):
        ax18.baud_register_for(3_000_000)  # above the 2 Mbit/s of register 0


def test_a_servo_at_another_baud_rate_does_not_answer(emu, port):
    emu.set_register(2, "baud_rate", 34)  # 57600 bit/s, as some servos come from the factory
    assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS
    assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT
    assert emu.line_speed_bit_s() == 1_000_000
    assert port.setBaudRate(57_600)
    assert emu.line_speed_bit_s() == 57_600
    assert ph.ping(port, 2)[:2] == (18, sdk.COMM_SUCCESS)
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
    # a broadcast reaches only the servos at the line's rate
    assert ph.write1ByteTxOnly(port, t.BROADCAST_ID, 25, 1) == sdk.COMM_SUCCESS
    assert emu.register(2, "led") == 1 and emu.register(1, "led") == 0


def test_collide_ands_the_bytes():
    a = ax18.status_packet(1, 0, [0x00, 0x02])
    b = ax18.status_packet(1, 0, [0x63, 0x02])
    assert ax18.collide([a]) == a
    assert ax18.collide([a, a]) == a
    got = ax18.collide([a, b])
    assert got == bytes(x & y for x, y in zip(a, b, strict=True)) and got not in (a, b)


def test_two_servos_on_one_id_collide(emu, port):
    second = emu.add_servo(2, position_rad=0.5)  # both answer as id 2, standing apart
    assert len(emu.all_servos) == 4 and emu.servos[2] is not second
    # identical replies pass: the ping and the model number look like one servo's
    assert ph.ping(port, 2)[:2] == (18, sdk.COMM_SUCCESS)
    collisions = emu.stats.collisions
    _, result, _ = ph.readTxRx(port, 2, t.FEEDBACK_ADDRESS, t.FEEDBACK_LENGTH)
    assert result == sdk.COMM_RX_CORRUPT, "positions 0 and 0.5 rad: the replies garble"
    assert emu.stats.collisions == collisions + 1
    assert ph.readTxRx(port, 1, t.FEEDBACK_ADDRESS, t.FEEDBACK_LENGTH)[1] == sdk.COMM_SUCCESS
    # both execute a write to the id
    assert ph.write1ByteTxRx(port, 2, 25, 1)[0] == sdk.COMM_SUCCESS
    assert emu.register(2, "led") == 1 and second.get("led") == 1


def test_set_register_refuses_a_value_wider_than_the_entry(emu):
    with pytest.raises(ValueError, match="baud_rate = 256"):
        emu.set_register(1, "baud_rate", 256)
    emu.set_register(3, "id", 7)
    assert sorted(emu.servos) == [1, 2, 7]
