"""AX-18A servos on a pseudo-terminal, speaking Dynamixel Protocol 1.0 to the real SDK.

The emulator opens a pty (``os.openpty``); the SDK opens the slave path like a U2D2 and cannot
tell the difference. This module is the bus: the pty, the serving thread, the clock, and
which servos hear and answer each packet. Each servo (rlg_nodes.emulators.ax18_servo.Ax18Servo)
holds a control table (EEPROM/RAM split, defaults, ranges from
:mod:`rlg_nodes.drivers.ax18_table`), a position servo with speed and torque limits, and a
load register that reflects an external torque set by the caller; the packets are
rlg_nodes.emulators.dxl_protocol's.

Motion
- ``ax18a``: the AX-18A model of the simulation (rlg_sim.model.ax18a: the compliance law on the
  registers the bus wrote, PWM duty, the motor's torque-speed line, friction) drives an output
  of ``load_inertia_kg_m2`` against the external torque set by the caller; the load register
  reports the duty, and a duty at its limit for ``overload_delay_s`` is an overload.
- ``first_order`` (default): the present position follows the goal with time constant
  ``tau_s``, at most at the moving speed (0 = the no-load speed, reduced linearly with load);
  an external torque above the torque limit back-drives the servo and, after
  ``overload_delay_s``, raises the overload error (and the alarm shutdown, if enabled).
- ``external``: a simulated plant owns the motion; it reads :meth:`ServoBusEmulator.command`
  (goal, speed limit, torque enable, torque limit) and writes
  :meth:`ServoBusEmulator.set_present_state` (position, velocity, motor torque).

Time: ``clock="realtime"`` advances the servos by wall time in the serving thread;
``clock="stepped"`` moves them only in :meth:`ServoBusEmulator.advance` (a plant's step).
With ``realistic_timing`` a reply is written when its last byte would have arrived on a wire
at the baud rate: instruction bytes, the servo's return delay, then the status bytes.

Serving: :meth:`ServoBusEmulator.start` answers in a background thread, like hardware, at
whatever pace the machine allows; the SDK gives up on a reply after its packet timeout
(2 x LATENCY_TIMER + 2 ms of wall time), so on a loaded machine a late thread looks like a
missing servo. :meth:`ServoBusEmulator.served_port` is a PortHandler whose every write
returns only once the emulator has taken in the bytes and its replies are readable: with it
the SDK's outcome depends on the servos' state alone (a missing reply is a real one).

Wire faults
- Baud rate: a servo hears a packet only when the line speed the port was set to (the pty's
  termios speed, which pyserial sets for the SDK) is within the UART tolerance of the rate its
  baud register stands for (:func:`hears`); a servo at another rate says nothing, as a real
  one that sees framing errors. The pty starts at the emulator's ``baud``.
- Duplicate ids: :meth:`ServoBusEmulator.add_servo` puts a second servo on an id that is
  taken. Both execute what is sent to that id and both answer; their status packets collide
  on the half-duplex wire (:func:`collide`): identical replies (a ping) pass intact, replies
  that differ (a read of positions that differ) come out garbled.

All angles are in the servo frame (rad, 0 at tick 512, CCW positive), torques in N m.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import random
import select
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.emulators.ax18_servo import MAX_STEP_S, Ax18Servo, ServoCommand, ServoModel
from rlg_nodes.emulators.dxl_protocol import (
    INST_ACTION,
    INST_FACTORY_RESET,
    INST_PING,
    INST_READ,
    INST_REG_WRITE,
    INST_SYNC_WRITE,
    INST_WRITE,
    TERMIOS_SPEEDS,
    Packet,
    PacketParser,
    baud_register_for,
    collide,
    hears,
    status_packet,
    termios_code,
)

# The errors the bus answers itself, before any servo executes the packet.
_CHECKSUM = t.ERROR_MASK["checksum"]
_INSTRUCTION = t.ERROR_MASK["instruction"]


@dataclass
class BusStats:
    packets: int = 0
    replies: int = 0
    rx_bytes: int = 0  # bytes read from the pty (instruction side)
    tx_bytes: int = 0  # status bytes written to the pty
    corrupted: int = 0
    checksum_errors: int = 0
    dropped: int = 0  # packets addressed to an offline servo
    collisions: int = 0  # replies of two or more servos on one id, sent at once
    log: deque = field(default_factory=lambda: deque(maxlen=2000))


class ServoBusEmulator:
    """A bus of AX-18A servos behind a pseudo-terminal.

    ids: servo ids on the bus; baud: the bus's wire speed [bit/s]: every servo's baud
    register is set to it, the pty starts at it, and realistic timing runs at it;
    return_delay_us: written to each servo's EEPROM return delay (None keeps the 500 us default);
    realistic_timing: delay replies by the wire-time model; link_path: a symlink kept pointing
    at the current pty, removed by hang_up and made again by reconnect (as udev does with a
    /dev/serial/by-id link); clock "realtime" or "stepped"; seed: for packet corruption.
    """

    def __init__(
        self,
        ids: Sequence[int] = (1, 2, 3, 4),
        *,
        baud: int = 1_000_000,
        return_delay_us: float | None = None,
        realistic_timing: bool = False,
        link_path: str | os.PathLike | None = None,
        clock: str = "realtime",
        model: ServoModel | None = None,
        seed: int = 0,
    ) -> None:
        if clock not in ("realtime", "stepped"):
            raise ValueError(f"clock {clock!r}: expected 'realtime' or 'stepped'")
        if baud <= 0:
            raise ValueError(f"baud {baud!r}: expected a positive bit rate")
        baud_register = baud_register_for(baud)
        #: Every servo on the bus, duplicates of an id included (add_servo).
        self.all_servos: list[Ax18Servo] = []
        #: The first servo of each id (the caller API addresses servos by id).
        self.servos: dict[int, Ax18Servo] = {}
        self._model = model
        for i in ids:
            if not 0 <= i <= t.MAX_SERVO_ID:
                raise ValueError(f"servo id {i}: expected 0..{t.MAX_SERVO_ID}")
            if i in self.servos:
                raise ValueError(f"servo id {i} given twice: add a duplicate with add_servo")
            servo = Ax18Servo(i, model)
            servo._set("baud_rate", baud_register)
            if return_delay_us is not None:
                servo._set("return_delay_time", t.us_to_return_delay(return_delay_us))
            self.all_servos.append(servo)
            self.servos[i] = servo
        self.baud = baud
        self.realistic_timing = realistic_timing
        self.clock = clock
        self.link_path = os.fspath(link_path) if link_path is not None else None
        self.stats = BusStats()
        self.corrupt_fraction = 0.0
        self._rng = random.Random(seed)
        self._parser = PacketParser()
        self._lock = threading.RLock()
        self._master: int | None = None
        self._pty_count = 0  # ptys opened so far: tells a serve_once that its pty was replaced
        self._slave: int | None = None
        self._slave_name = ""
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_physics = time.monotonic()
        self._last_rx = 0.0
        self._bus_free_at = 0.0
        self._open_pty()

    # -- pty -----------------------------------------------------------------------------------

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass unchanged
        code = termios_code(self.baud)
        if code is not None:  # the line starts at the bus's speed (the SDK sets its own)
            attrs = termios.tcgetattr(slave)
            attrs[4] = attrs[5] = code
            termios.tcsetattr(slave, termios.TCSANOW, attrs)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._pty_count += 1
        self._slave_name = os.ttyname(slave)
        self._parser.expire()
        if self.link_path:
            tmp = f"{self.link_path}.tmp{os.getpid()}"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self._slave_name, tmp)
            os.replace(tmp, self.link_path)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        self._unlink()

    def _unlink(self) -> None:
        if self.link_path:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.link_path)

    @property
    def port(self) -> str:
        """The device path to give the SDK (the link if there is one)."""
        return self.link_path or self._slave_name

    @property
    def device(self) -> str:
        """The current pty slave path."""
        return self._slave_name

    @property
    def connected(self) -> bool:
        return self._master is not None

    def hang_up(self) -> None:
        """Vanish like an unplugged USB adapter: the pty closes, the SDK's next call raises,
        and the link goes (its /dev/pts number may be handed to another pty meanwhile)."""
        with self._lock:
            self._close_pty()

    def reconnect(self) -> None:
        """Plug back in: a new pty (a new /dev/pts/N; link_path follows it)."""
        with self._lock:
            if self._master is None:
                self._open_pty()

    # -- running -------------------------------------------------------------------------------

    def start(self) -> ServoBusEmulator:
        """Serve in a background thread until :meth:`stop`."""
        if self._thread is None:
            self._stop.clear()
            self._last_physics = time.monotonic()
            self._thread = threading.Thread(target=self._run, name="ax18-emulator", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            # no timeout: the loop ends within one serve_once (ms); returning while it still
            # ran would let a later start() run a second serving thread beside it
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        self.stop()
        with self._lock:
            self._close_pty()

    def __enter__(self) -> ServoBusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.serve_once(0.002)

    def serve_once(self, timeout_s: float = 0.0) -> int:
        """Handle the bytes that arrive within timeout_s; returns the packets handled.

        The wait for bytes is outside the lock: a plant calling set_present_state / command
        every step must not wait for the serving thread's select (it did: 8 calls took 4.5 ms
        while the bus was idle, more than a 1 ms control period).
        """
        with self._lock:
            fd, pty = self._master, self._pty_count
        if fd is None:
            time.sleep(timeout_s)  # hung up: nothing to serve
            return 0
        with contextlib.suppress(OSError, ValueError):  # closed meanwhile: seen below
            select.select([fd], [], [], timeout_s)
        with self._lock:
            if self._pty_count != pty or self._master is None:
                return 0  # the pty went (or was replaced) while we waited
            return self._serve_locked(self._master)

    def _serve_locked(self, fd: int) -> int:
        try:
            data = os.read(fd, 4096)  # non-blocking: EAGAIN when another caller took them
        except OSError:
            # EAGAIN, or EIO: no process holds the slave (cannot happen while we keep it)
            data = b""
        now = time.monotonic()
        if self.clock == "realtime":
            self._advance_locked(now - self._last_physics)
            self._last_physics = now
        if not data:
            if self._parser.pending and now - self._last_rx > 0.01:
                self._parser.expire()
            return 0
        self._last_rx = now
        self.stats.rx_bytes += len(data)
        packets = self._parser.feed(data)
        for packet in packets:
            self._handle(packet, now)
        return len(packets)

    def serve_until(self, rx_bytes: int, timeout_s: float = 60.0) -> int:
        """Serve until rx_bytes bytes have come in since the start (or the pty is gone), also
        while the serving thread runs; returns stats.tx_bytes, the status bytes written by then.

        Raises TimeoutError after timeout_s [s] of wall time (bytes written to the pty that
        never reach it: cannot happen while the slave is open).
        """
        deadline = time.monotonic() + timeout_s
        while True:
            with self._lock:
                if self.stats.rx_bytes >= rx_bytes or self._master is None:
                    return self.stats.tx_bytes
            if time.monotonic() > deadline:
                raise TimeoutError(f"emulator received {self.stats.rx_bytes} of {rx_bytes} "
                                   f"bytes within {timeout_s:g} s")
            self.serve_once(0.01)

    def served_port(self, path: str | os.PathLike | None = None):
        """A dynamixel_sdk PortHandler on this bus (path: the link or device, default
        :attr:`port`) whose writePort returns once the emulator has handled the bytes and
        its status packets are readable on the port. Works with or without the serving
        thread; passes as DynamixelBus(port_factory=emulator.served_port)."""
        return _served_port_class()(os.fspath(path) if path is not None else self.port, self)

    def advance(self, dt: float) -> None:
        """Advance every servo's motion by dt [s] (stepped clock; also usable in realtime)."""
        with self._lock:
            self._advance_locked(dt)

    def _advance_locked(self, dt: float) -> None:
        # long gaps (a stalled test) are split so the first-order model stays accurate, into
        # equal steps: subtracting 5 ms at a time left a remainder of ~1e-17 s whose step
        # moved nothing and so reported a moving servo's speed as 0
        if dt <= 0:
            return
        n = max(1, math.ceil(dt / MAX_STEP_S - 1e-9))
        for _ in range(n):
            for servo in self.all_servos:
                servo.step(dt / n)

    # -- protocol ------------------------------------------------------------------------------

    def _handle(self, packet: Packet, now: float) -> None:
        self.stats.packets += 1
        self.stats.log.append((now, packet))
        byte_s = 10.0 / self.baud
        wire_start = max(now, self._bus_free_at)
        self._bus_free_at = wire_start + packet.size * byte_s
        if packet.is_broadcast:
            if packet.checksum_ok:
                self._broadcast(packet)
            else:
                self.stats.checksum_errors += 1
            return
        addressed = [s for s in self.all_servos if s.servo_id == packet.servo_id]
        if not addressed:
            return
        if not any(s.online for s in addressed):
            self.stats.dropped += 1
            return
        replies: list[bytes] = []
        replying: list[Ax18Servo] = []
        checksum_counted = False
        for servo in addressed:
            if not servo.online or not self._hears(servo):
                continue
            params: bytes = b""
            servo._check_alarm_shutdown()  # also without physics steps (stepped clock)
            if not packet.checksum_ok:
                if not checksum_counted:
                    self.stats.checksum_errors += 1
                    checksum_counted = True
                error = _CHECKSUM | servo.status_error()
            else:
                error, params = self._execute(servo, packet)
            if self._replies(servo, packet.instruction):
                replies.append(status_packet(servo.servo_id, error, params))
                replying.append(servo)
        if not replies:
            return
        if len(replies) > 1:
            self.stats.collisions += 1
        servo = replying[0]
        reply = bytearray(collide(replies))
        if self.corrupt_fraction and self._rng.random() < self.corrupt_fraction:
            # damage a parameter or the checksum byte: the SDK sees a bad checksum at once
            i = self._rng.randrange(5, len(reply))
            reply[i] ^= 1 << self._rng.randrange(8)
            self.stats.corrupted += 1
        if self.realistic_timing:
            delay = t.return_delay_to_s(servo.get("return_delay_time"))
            done = self._bus_free_at + delay + len(reply) * byte_s
            self._bus_free_at = done
            _sleep_until(done)
        self.stats.replies += 1
        if self._master is not None:
            with contextlib.suppress(OSError):
                self.stats.tx_bytes += os.write(self._master, bytes(reply))

    @staticmethod
    def _replies(servo: Ax18Servo, instruction: int) -> bool:
        level = servo.get("status_return_level")
        if instruction == INST_PING:
            return True
        if instruction == INST_READ:
            return level >= 1
        return level >= 2

    def line_speed_bit_s(self) -> int | None:
        """The speed [bit/s] the pty's line is set to (by pyserial for the SDK), None when
        the pty is closed or the speed is not one of the termios rates."""
        with self._lock:
            if self._slave is None:
                return None
            try:
                return TERMIOS_SPEEDS.get(termios.tcgetattr(self._slave)[4])
            except termios.error:
                return None

    def _hears(self, servo: Ax18Servo) -> bool:
        line = self.line_speed_bit_s()
        return line is None or hears(servo.get("baud_rate"), line)

    def _execute(self, servo: Ax18Servo, packet: Packet) -> tuple[int, bytes]:
        p = packet.params
        inst = packet.instruction
        if inst == INST_PING and not p:
            return servo.status_error(), b""
        if inst == INST_READ and len(p) == 2:
            data, error = servo.read(p[0], p[1])
            return error, data
        if inst == INST_WRITE and len(p) >= 2:
            return servo.write(p[0], p[1:]), b""
        if inst == INST_REG_WRITE and len(p) >= 2:
            return servo.reg_write(p[0], p[1:]), b""
        if inst == INST_ACTION and not p:
            return servo.action(), b""
        if inst == INST_FACTORY_RESET and not p:
            servo.factory_reset()
            self._reindex()
            return servo.status_error(), b""
        return _INSTRUCTION | servo.status_error(), b""

    def _broadcast(self, packet: Packet) -> None:
        p = packet.params
        inst = packet.instruction
        if inst == INST_SYNC_WRITE and len(p) >= 2:
            address, length = p[0], p[1]
            block = p[2:]
            if length == 0 or len(block) % (length + 1):
                return  # malformed: a real servo ignores it
            listening = [s for s in self.all_servos if s.online and self._hears(s)]
            for k in range(0, len(block), length + 1):
                for servo in listening:
                    if servo.servo_id == block[k]:
                        servo.write(address, block[k + 1: k + 1 + length])
        elif inst == INST_ACTION:
            for servo in self.all_servos:
                if servo.online and self._hears(servo) and servo._pending is not None:
                    servo.action()
        elif inst == INST_WRITE and len(p) >= 2:
            for servo in self.all_servos:
                if servo.online and self._hears(servo):
                    servo.write(p[0], p[1:])
        elif inst == INST_REG_WRITE and len(p) >= 2:
            for servo in self.all_servos:
                if servo.online and self._hears(servo):
                    servo.reg_write(p[0], p[1:])
        self._reindex()

    def _reindex(self) -> None:
        # an ID write moves a servo to its new address (the first servo of an id is the one
        # the caller API addresses)
        by_id: dict[int, Ax18Servo] = {}
        for s in self.all_servos:
            by_id.setdefault(s.servo_id, s)
        self.servos = by_id

    # -- caller API (tests, simulated plant) ---------------------------------------------------

    def servo(self, servo_id: int) -> Ax18Servo:
        try:
            return self.servos[servo_id]
        except KeyError:
            raise KeyError(f"no servo {servo_id} on the emulated bus "
                           f"(ids: {sorted(self.servos)})") from None

    def register(self, servo_id: int, name: str) -> int:
        """A control-table value by name (raw units)."""
        with self._lock:
            return self.servo(servo_id).get(name)

    def set_external_torque(self, servo_id: int, nm: float) -> None:
        """Torque [N m] the environment applies to the servo's output (servo frame)."""
        if not math.isfinite(nm):
            raise ValueError(f"external torque {nm!r} N m: expected a finite number")
        with self._lock:
            self.servo(servo_id).external_torque_nm = nm

    def set_position(self, servo_id: int, position_rad: float) -> None:
        """Move the output by hand (first-order model continues from there)."""
        with self._lock:
            s = self.servo(servo_id)
            s.position_rad = position_rad
            s._refresh_present()

    def use_external_motion(self, enabled: bool = True, ids: Iterable[int] | None = None) -> None:
        """Let a plant own the motion of these servos (all when ids is None)."""
        with self._lock:
            for i in self.servos if ids is None else ids:
                self.servo(i).external_motion = enabled

    def set_present_state(self, servo_id: int, position_rad: float, velocity_rad_s: float = 0.0,
                          torque_nm: float = 0.0, duty: float | None = None,
                          overload: bool = False) -> None:
        """Plant-driven servos: present position [rad], velocity [rad/s], motor torque [N m],
        and from an AX-18A plant its duty and overload (Ax18Servo.set_present_state)."""
        with self._lock:
            self.servo(servo_id).set_present_state(position_rad, velocity_rad_s, torque_nm,
                                                   duty, overload)

    def command(self, servo_id: int) -> ServoCommand:
        """Goal, speed limit, torque enable and torque limit the bus has set on a servo."""
        with self._lock:
            return self.servo(servo_id).command()

    def add_servo(self, servo_id: int, position_rad: float = 0.0) -> Ax18Servo:
        """Fault injection: one more servo on the bus answering as servo_id, also when that
        id is taken (two servos set to one id: their replies collide). Its baud register is
        the bus's; position_rad [rad] is where its output stands (servo frame). Returns it
        (the id-addressed calls reach the first servo of an id)."""
        if not 0 <= servo_id <= t.MAX_SERVO_ID:
            raise ValueError(f"servo id {servo_id}: expected 0..{t.MAX_SERVO_ID}")
        with self._lock:
            servo = Ax18Servo(servo_id, self._model)
            servo._set("baud_rate", baud_register_for(self.baud))
            servo.position_rad = position_rad
            servo._set("goal_position", t.rad_to_ticks(position_rad))
            servo._refresh_present()
            self.all_servos.append(servo)
            self._reindex()
            return servo

    def set_register(self, servo_id: int, name: str, value: int) -> None:
        """Set a control-table entry by name (raw units) as a tool on another bus would have
        left it, e.g. the baud rate or the angle limits (EEPROM); no range check beyond the
        entry's size. Changing "id" moves the servo to the new id."""
        e = t.BY_NAME[name]
        if not 0 <= value < 1 << (8 * e.size):
            raise ValueError(f"{name} = {value!r}: expected 0..{(1 << (8 * e.size)) - 1}")
        with self._lock:
            self.servo(servo_id)._set(name, value)
            self._reindex()

    def drop_servo(self, servo_id: int, dropped: bool = True) -> None:
        """Fault injection: the servo stops answering (power or cable lost)."""
        with self._lock:
            self.servo(servo_id).online = not dropped

    def set_error_bits(self, servo_id: int, bits: int) -> None:
        """Fault injection: these error bits appear in every status of the servo."""
        if not 0 <= bits <= 0x7F:
            raise ValueError(f"error bits {bits!r}: expected 0..127 (bit 7 is never set)")
        with self._lock:
            self.servo(servo_id).forced_error = bits

    def set_corrupt_fraction(self, fraction: float) -> None:
        """Fault injection: damage this fraction of status packets (seeded)."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"corrupt fraction {fraction!r}: expected 0..1")
        self.corrupt_fraction = fraction

    def set_temperature(self, servo_id: int, celsius: float) -> None:
        with self._lock:
            self.servo(servo_id).temperature_c = celsius

    def set_voltage(self, servo_id: int, volts: float) -> None:
        with self._lock:
            self.servo(servo_id).voltage_v = volts

    def sync_writes(self) -> list[Packet]:
        """SYNC_WRITE packets received, oldest first (from the last 2000 packets)."""
        return [p for _, p in list(self.stats.log) if p.instruction == INST_SYNC_WRITE]


@functools.cache
def _served_port_class() -> type:
    """The PortHandler subclass behind ServoBusEmulator.served_port (the SDK is imported
    only when it is used: the emulator itself does not need it)."""
    from dynamixel_sdk import PortHandler

    class ServedPort(PortHandler):
        """PortHandler whose writes are served by the emulator before writePort returns."""

        def __init__(self, port_name: str, emulator: ServoBusEmulator,
                     timeout_s: float = 60.0) -> None:
            super().__init__(port_name)
            self.emulator = emulator
            self.timeout_s = timeout_s

        def writePort(self, packet):  # noqa: N802 - the SDK's name
            emu = self.emulator
            with emu._lock:
                rx0, tx0 = emu.stats.rx_bytes, emu.stats.tx_bytes
            waiting = self.ser.in_waiting
            written = super().writePort(packet)
            if not written:
                return written
            replied = emu.serve_until(rx0 + written, self.timeout_s) - tx0
            # the pty hands bytes over asynchronously: wait until every reply is readable
            deadline = time.monotonic() + self.timeout_s
            while self.ser.in_waiting < waiting + replied and emu.connected:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{replied} status bytes not readable on "
                                       f"{self.port_name} within {self.timeout_s:g} s")
                select.select([self.ser.fileno()], [], [], 0.01)
            return written

    return ServedPort


def _sleep_until(deadline: float) -> None:
    """Sleep to within ~0.2 ms of deadline (monotonic), then spin: sub-ms precision."""
    remaining = deadline - time.monotonic()
    if remaining > 0.0005:
        time.sleep(remaining - 0.0003)
    while time.monotonic() < deadline:
        pass
