"""Dynamixel Protocol 1.0 on the wire, as the emulated servos speak it: instruction and
status packets and their checksum, the packet parser (a byte stream in, whole packets out),
the UART's baud tolerance (which servo hears a line speed) and what two status packets
sent at once on the half-duplex wire come out as."""

from __future__ import annotations

import termios
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from rlg_nodes.drivers import ax18_table as t

INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REG_WRITE = 0x04
INST_ACTION = 0x05
INST_FACTORY_RESET = 0x06
INST_SYNC_WRITE = 0x83


def checksum(body: Iterable[int]) -> int:
    """Protocol 1.0 checksum of ID, LEN, INST/ERR and parameters."""
    return ~sum(body) & 0xFF


def instruction_packet(servo_id: int, instruction: int, params: Sequence[int] = ()) -> bytes:
    """``FF FF ID LEN INST P.. CHK`` (used by tests and by the parser's round trip)."""
    body = [servo_id, len(params) + 2, instruction, *params]
    return bytes([0xFF, 0xFF, *body, checksum(body)])


def status_packet(servo_id: int, error: int, params: Sequence[int] = ()) -> bytes:
    """``FF FF ID LEN ERR P.. CHK``."""
    body = [servo_id, len(params) + 2, error, *params]
    return bytes([0xFF, 0xFF, *body, checksum(body)])


#: UART timing tolerance between a servo's baud rate and the line's (the AX-18A manual
#: allows about 3 %).
BAUD_TOLERANCE = 0.03


def baud_register_for(bit_s: float) -> int:
    """The baud register value (0..254) whose rate 2 Mbit/s / (value + 1) is nearest to
    bit_s [bit/s]; ValueError when none is within :data:`BAUD_TOLERANCE`."""
    raw = min(254, max(0, round(2_000_000 / bit_s - 1))) if bit_s > 0 else 0
    if not hears(raw, bit_s):
        raise ValueError(f"baud {bit_s!r} bit/s: no AX-18A baud register value is within "
                         f"{BAUD_TOLERANCE:.0%} of it")
    return raw


def hears(baud_register: int, line_bit_s: float) -> bool:
    """Whether a servo whose baud register is baud_register decodes bytes sent at
    line_bit_s [bit/s] (within :data:`BAUD_TOLERANCE` of each other)."""
    servo_bit_s = t.baud_register_to_bit_s(baud_register)
    return abs(servo_bit_s - line_bit_s) <= BAUD_TOLERANCE * line_bit_s


def collide(replies: Sequence[bytes]) -> bytes:
    """The bytes a receiver decodes when these status packets are sent at once on the
    half-duplex bus: a low bit from any driver wins (wired AND) and the servos start within
    a fraction of a bit of each other, so the bytes are AND-ed position by position; the
    longest reply sets the length. One reply passes unchanged."""
    if not replies:
        return b""
    out = bytearray(max(len(r) for r in replies))
    for k in range(len(out)):
        byte = 0xFF
        for r in replies:
            byte &= r[k] if k < len(r) else 0xFF
        out[k] = byte
    return bytes(out)


TERMIOS_SPEEDS: dict[int, int] = {
    getattr(termios, f"B{rate}"): rate
    for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
    if hasattr(termios, f"B{rate}")
}


def termios_code(bit_s: int) -> int | None:
    return next((code for code, rate in TERMIOS_SPEEDS.items() if rate == bit_s), None)


@dataclass(frozen=True)
class Packet:
    """One instruction packet as received; checksum_ok False for a damaged one."""

    servo_id: int
    instruction: int
    params: bytes
    checksum_ok: bool
    size: int  # bytes on the wire, header to checksum

    @property
    def is_broadcast(self) -> bool:
        return self.servo_id == t.BROADCAST_ID


class PacketParser:
    """Incremental Protocol 1.0 instruction parser that survives any byte stream.

    feed(bytes) returns the complete packets found; garbage before a header is skipped, an
    impossible length (< 2) resynchronises one byte later, and :meth:`expire` drops a partial
    packet that stalled (a real servo forgets it after a short pause).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.discarded = 0  # bytes skipped while looking for a header

    @property
    def pending(self) -> int:
        return len(self._buf)

    def feed(self, data: bytes) -> list[Packet]:
        self._buf.extend(data)
        out: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(b"\xff\xff")
            if start < 0:
                # keep a trailing 0xFF: it may be the first header byte
                keep = 1 if buf.endswith(b"\xff") else 0
                self.discarded += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.discarded += start
                del buf[:start]
            # FF FF FF ...: the header is the last two 0xFF (ID 0xFF is not valid)
            if len(buf) >= 3 and buf[2] == 0xFF:
                self.discarded += 1
                del buf[0]
                continue
            if len(buf) < 4:
                break
            length = buf[3]
            if length < 2:
                self.discarded += 1
                del buf[0]
                continue
            total = length + 4
            if len(buf) < total:
                break
            body = bytes(buf[2: total - 1])
            ok = checksum(body) == buf[total - 1]
            out.append(Packet(body[0], body[2], body[3:], ok, total))
            del buf[:total]
        return out

    def expire(self) -> None:
        """Drop a partial packet (call after a pause in the byte stream)."""
        self.discarded += len(self._buf)
        self._buf.clear()


# ---------------------------------------------------------------------------------------------
