"""Protocol 2.0: CRC against the e-Manual vectors and the SDK, stuffing, packets, wire timing."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from artimo.hw_bridge import protocol as p2


def sdk_crc(data: bytes) -> int:
    from dynamixel_sdk import PacketHandler

    return PacketHandler(2.0).updateCRC(0, list(data), len(data))


@pytest.mark.parametrize(
    "hex_packet, crc",
    [
        ("FF FF FD 00 01 03 00 01", (0x19, 0x4E)),  # ping ID 1
        # sync write ID1 = 150, ID2 = 170 at Goal Position (116, 4 bytes)
        ("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00", (0x82, 0x87)),
        # sync read IDs 1, 2 at Present Position (132, 4 bytes)
        ("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02", (0xCE, 0xFA)),
    ],
)
def test_crc_matches_the_emanual_test_vectors(hex_packet, crc):
    data = bytes.fromhex(hex_packet)
    value = p2.crc16(data)
    assert (value & 0xFF, value >> 8) == crc
    assert sdk_crc(data) == value


@given(st.binary(max_size=300))
def test_crc_agrees_with_the_sdk_on_random_data(data):
    assert p2.crc16(data) == sdk_crc(data)


def test_crc_continues_from_a_running_value():
    a, b = b"\xff\xff\xfd\x00\x01", b"\x03\x00\x01"
    assert p2.crc16(b, p2.crc16(a)) == p2.crc16(a + b)


def test_instruction_packet_builds_the_emanual_ping():
    assert p2.instruction_packet(1, p2.Inst.PING) == bytes.fromhex("FF FF FD 00 01 03 00 01 19 4E")


def test_stuffing_inserts_fd_after_every_header_pattern():
    assert p2.stuff(b"\x01\xff\xff\xfd\x02") == b"\x01\xff\xff\xfd\xfd\x02"
    assert p2.stuff(b"\xff\xff\xff\xfd") == b"\xff\xff\xff\xfd\xfd"
    assert p2.stuff(b"\xff\xfd\xff\xff") == b"\xff\xfd\xff\xff"
    assert p2.unstuff(b"\x01\xff\xff\xfd\xfd\x02") == b"\x01\xff\xff\xfd\x02"


@settings(max_examples=300)
@given(st.lists(st.sampled_from([0x00, 0x01, 0xFD, 0xFF]), max_size=40))
def test_stuffing_round_trips_and_matches_the_sdk(body_list):
    from dynamixel_sdk import PacketHandler

    body = bytes([p2.Inst.WRITE, *body_list])
    stuffed = p2.stuff(body)
    assert p2.unstuff(stuffed) == body
    # the SDK stuffs INST..params of a full packet (header, ID, LEN, body, 2 CRC placeholders)
    length = len(body) + 2
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 0x01, length & 0xFF, length >> 8, *body, 0, 0]
    out = PacketHandler(2.0).addStuffing(pkt)
    assert bytes(out[7:-2]) == stuffed


@given(st.integers(0, 252), st.binary(max_size=60))
def test_parser_round_trips_status_packets_across_split_feeds(sid, params):
    pkt = p2.status_packet(sid, 0x80 | 4, params)
    parser = p2.PacketParser()
    got = parser.feed(b"\x00\xff" + pkt[:5]) + parser.feed(pkt[5:])
    assert len(got) == 1
    g = got[0]
    assert (g.servo_id, g.inst, g.error, g.params, g.crc_ok) == (sid, p2.Inst.STATUS, 0x84, params, True)


def test_parser_flags_a_bad_crc():
    pkt = bytearray(p2.instruction_packet(3, p2.Inst.PING))
    pkt[-1] ^= 0xFF
    (got,) = p2.PacketParser().feed(bytes(pkt))
    assert not got.crc_ok and got.servo_id == 3


def test_fast_sync_read_reply_has_running_block_crcs():
    blocks = [(0, 1, b"\x10\x20"), (0x80, 2, b"\x30\x40")]
    pkt = p2.fast_sync_read_status(blocks)
    assert len(pkt) == p2.fast_sync_read_reply_bytes(2, 2)
    first_end = 8 + 2 + 2  # header(7) + 0x55, then ERR ID DATA
    assert pkt[first_end] | pkt[first_end + 1] << 8 == p2.crc16(pkt[:first_end])
    assert pkt[-2] | pkt[-1] << 8 == p2.crc16(pkt[:-2])


@pytest.mark.parametrize("baud, expected_ms", [(1_000_000, 5.68), (2_000_000, 2.84), (4_000_000, 1.42)])
def test_wire_time_model_reproduces_the_reference_cycle(baud, expected_ms):
    """Sync write of 20 goals (114 B) + sync read of current, velocity and position (34 + 420 B)."""
    assert p2.sync_write_bytes(20, 4) == 114
    assert p2.sync_read_instruction_bytes(20) == 34
    assert p2.sync_read_reply_bytes(20, 10) == 420
    assert p2.fast_sync_read_reply_bytes(20, 10) == 288
    assert p2.wire_time_s(p2.cycle_wire_bytes(20, 4, 10), baud) * 1e3 == pytest.approx(expected_ms)


def test_packet_sizes_equal_what_the_builders_produce():
    params = bytes([0x74, 0, 4, 0]) + b"".join(bytes([i, 0, 8, 0, 0]) for i in range(1, 21))
    assert len(p2.instruction_packet(0xFE, p2.Inst.SYNC_WRITE, params)) == p2.sync_write_bytes(20, 4)
    read = bytes([0x7E, 0, 10, 0]) + bytes(range(1, 21))
    assert len(p2.instruction_packet(0xFE, p2.Inst.SYNC_READ, read)) == p2.sync_read_instruction_bytes(20)
    assert len(p2.status_packet(1, 0, bytes(10))) * 20 == p2.sync_read_reply_bytes(20, 10)
