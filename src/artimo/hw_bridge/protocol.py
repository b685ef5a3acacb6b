"""Dynamixel Protocol 2.0 packets: CRC-16, byte stuffing, building and parsing, and wire timing.

Written from the e-Manual independently of dynamixel-sdk, so that the emulator does not reuse the code
it tests. Instruction packet: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS | CRC_L CRC_H`` with
LEN = params + 3 after stuffing; status packet: ``... | 0x55 | ERR | PARAMS | CRC`` with LEN = params + 4.
CRC-16/BUYPASS (polynomial 0x8005, init 0, not reflected) over header..last param after stuffing.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "ALERT_BIT",
    "BITS_PER_BYTE",
    "BROADCAST_ID",
    "HEADER",
    "ErrNum",
    "Inst",
    "Packet",
    "PacketParser",
    "crc16",
    "cycle_wire_bytes",
    "fast_sync_read_reply_bytes",
    "fast_sync_read_status",
    "instruction_packet",
    "status_packet",
    "stuff",
    "sync_read_instruction_bytes",
    "sync_read_reply_bytes",
    "sync_write_bytes",
    "unstuff",
    "wire_time_s",
]

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
ALERT_BIT = 0x80  #: status ERR bit 7: a hardware error is set (read register 70)
BITS_PER_BYTE = 10  #: start bit + 8 data bits + stop bit


class Inst:
    """Instruction codes."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class ErrNum:
    """Status packet error numbers (low 7 bits of ERR)."""

    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    DATA_RANGE = 4
    DATA_LENGTH = 5
    DATA_LIMIT = 6
    ACCESS = 7


def _make_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _make_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16/BUYPASS of ``data`` continuing from ``crc`` (0 to start)."""
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes | bytearray) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` in ``body`` (INST..last param)."""
    out = bytearray()
    run = 0  # how much of FF FF FD has just been seen
    for b in body:
        out.append(b)
        if run == 2 and b == 0xFD:
            out.append(0xFD)
            run = 0
        elif b == 0xFF:
            run = 2 if run >= 1 else 1
        else:
            run = 0
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Remove the ``FD`` inserted after every ``FF FF FD`` (inverse of :func:`stuff`)."""
    out = bytearray()
    i = 0
    n = len(body)
    while i < n:
        b = body[i]
        out.append(b)
        if (
            b == 0xFD
            and len(out) >= 3
            and out[-3] == 0xFF
            and out[-2] == 0xFF
            and i + 1 < n
            and body[i + 1] == 0xFD
        ):
            i += 2
            continue
        i += 1
    return bytes(out)


def _frame(servo_id: int, body: bytes, *, stuffed: bool = True) -> bytes:
    body = stuff(body) if stuffed else body
    length = len(body) + 2
    head = HEADER + bytes((servo_id, length & 0xFF, length >> 8))
    pkt = head + body
    crc = crc16(pkt)
    return pkt + bytes((crc & 0xFF, crc >> 8))


def instruction_packet(servo_id: int, inst: int, params: bytes = b"") -> bytes:
    """A complete instruction packet (stuffed, with CRC)."""
    return _frame(servo_id, bytes((inst,)) + bytes(params))


def status_packet(servo_id: int, error: int, params: bytes = b"") -> bytes:
    """A complete status packet (stuffed, with CRC) carrying ``error`` and ``params``."""
    return _frame(servo_id, bytes((Inst.STATUS, error)) + bytes(params))


def fast_sync_read_status(blocks: list[tuple[int, int, bytes]]) -> bytes:
    """The single reply to FAST_SYNC_READ: ``blocks`` = [(error, id, data), ...] in request order.

    Layout: ``FF FF FD 00 FE LEN 55 [ERR ID DATA CRC]...``: each block ends with the running CRC of the
    packet so far, the last one being the packet CRC. Not stuffed.
    """
    length = 1 + sum(len(d) + 4 for _, _, d in blocks)
    out = bytearray(HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, Inst.STATUS)))
    for err, sid, data in blocks:
        out += bytes((err, sid)) + data
        crc = crc16(out)
        out += bytes((crc & 0xFF, crc >> 8))
    return bytes(out)


@dataclass(frozen=True)
class Packet:
    """A parsed packet: ``servo_id``, ``inst`` (0x55 for status), ``params`` (unstuffed), ``crc_ok``.

    For status packets ``error`` holds the ERR byte and ``params`` what follows it.
    """

    servo_id: int
    inst: int
    params: bytes
    crc_ok: bool
    error: int = 0
    raw_length: int = 0


class PacketParser:
    """Incremental parser of a byte stream into :class:`Packet` objects (resynchronises on garbage)."""

    MAX_LENGTH = 1024

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return every complete packet now available (CRC failures included)."""
        self._buf += data
        out: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER[:3])
            if start < 0:
                del buf[: max(0, len(buf) - 2)]
                break
            if start:
                del buf[:start]
            if len(buf) < 7:
                break
            if buf[3] != 0x00:  # FF FF FD FD is a stuffed sequence, not a header
                del buf[:1]
                continue
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self.MAX_LENGTH:
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                break
            pkt = bytes(buf[:total])
            del buf[:total]
            crc_ok = crc16(pkt[:-2]) == (pkt[-2] | (pkt[-1] << 8))
            body = unstuff(pkt[7:-2])
            inst = body[0]
            if inst == Inst.STATUS and len(body) >= 2:
                out.append(Packet(pkt[4], inst, body[2:], crc_ok, body[1], total))
            else:
                out.append(Packet(pkt[4], inst, body[1:], crc_ok, 0, total))
        return out

    def pending(self) -> int:
        """Bytes buffered but not yet part of a complete packet."""
        return len(self._buf)


# --- wire timing ---------------------------------------------------------------------------------


def sync_write_bytes(n_servos: int, data_length: int) -> int:
    """Bytes of a SYNC_WRITE of ``data_length`` bytes to ``n_servos`` (without stuffing)."""
    return 14 + n_servos * (1 + data_length)


def sync_read_instruction_bytes(n_servos: int) -> int:
    """Bytes of a SYNC_READ (or FAST_SYNC_READ) instruction for ``n_servos``."""
    return 14 + n_servos


def sync_read_reply_bytes(n_servos: int, data_length: int) -> int:
    """Bytes of the ``n_servos`` status packets answering a SYNC_READ of ``data_length`` bytes."""
    return n_servos * (11 + data_length)


def fast_sync_read_reply_bytes(n_servos: int, data_length: int) -> int:
    """Bytes of the single status packet answering a FAST_SYNC_READ."""
    return 8 + n_servos * (4 + data_length)


def cycle_wire_bytes(n_servos: int, write_length: int = 4, read_length: int = 10, fast: bool = False) -> int:
    """Bytes on the wire for one cycle: sync write of goals + sync read (instruction and replies)."""
    reply = fast_sync_read_reply_bytes if fast else sync_read_reply_bytes
    return (
        sync_write_bytes(n_servos, write_length)
        + sync_read_instruction_bytes(n_servos)
        + reply(n_servos, read_length)
    )


def wire_time_s(n_bytes: int, baud: int) -> float:
    """Seconds that ``n_bytes`` take on a UART at ``baud`` (10 bits per byte)."""
    return n_bytes * BITS_PER_BYTE / float(baud)
