"""Marvelmind stream: CRC, packet codec, resyncing parser, packets -> LpsFix and Imu."""

from __future__ import annotations

import collections
import dataclasses
import math
import struct
from collections.abc import Callable

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from services.hw_gateway.marvelmind import (
    EXCHANGE,
    LAYOUTS,
    FusedImu,
    Hedgehog,
    Packet,
    Parser,
    ParserState,
    Position,
    RawImu,
    crc16_modbus,
    encode_frame,
    encode_packet,
    quaternion_to_rpy,
)
from shared.config import RobotConfig
from shared.geometry import rot_rpy
from shared.messages import Imu, LpsFix

CFG = RobotConfig()
I16, I32 = st.integers(-(2**15), 2**15 - 1), st.integers(-(2**31), 2**31 - 1)
U8, U16, U32 = st.integers(0, 255), st.integers(0, 2**16 - 1), st.integers(0, 2**32 - 1)
I64 = st.integers(-(2**63), 2**63 - 1)


def packet_st(code: int) -> st.SearchStrategy[Packet]:
    ts = U32 if code < 0x80 else I64
    cls = LAYOUTS[code][0]
    if cls is Position:
        return st.builds(Position, st.just(code), ts, I32, I32, I32, U8, U8, U16)
    if cls is RawImu:
        return st.builds(RawImu, st.just(code), *[I16] * 9, ts)
    return st.builds(FusedImu, st.just(code), I32, I32, I32, *[I16] * 10, ts)


packets_st = st.sampled_from(sorted(LAYOUTS)).flatmap(packet_st)


def counter() -> tuple[collections.Counter[str], Callable[[str], None]]:
    c: collections.Counter[str] = collections.Counter()

    def count(name: str) -> None:
        c[name] += 1

    return c, count


# A false header (0xFF 0x47 in garbage or a corrupt frame) can hold back the frames after it
# until its claimed length has passed (at most 7 + 255 bytes); a live stream goes on, so the
# tests append that much filler before they expect every frame.
FILLER = bytes(7 + 255)


def parse(data: bytes, chunk: int = 4096) -> tuple[list[Packet], collections.Counter[str]]:
    c, count = counter()
    parser = Parser(count)
    out = []
    for i in range(0, len(data), chunk):
        out += parser.feed(data[i : i + chunk])
    return out, c


def test_crc_check_value_and_zero_residue() -> None:
    assert crc16_modbus(b"123456789") == 0x4B37
    frame = encode_frame(0x0011, bytes(22))
    assert crc16_modbus(frame) == 0


def test_frame_layout_matches_the_vendor_offsets() -> None:
    p = Position(0x0011, 123456, -1000, 2000, 300, 0x02, 7, 900)
    frame = encode_packet(p)
    assert frame[:5] == bytes([0xFF, 0x47, 0x11, 0x00, 22]) and len(frame) == 7 + 22
    assert struct.unpack_from("<I3iBBH", frame, 5) == (123456, -1000, 2000, 300, 2, 7, 900)
    f = encode_packet(FusedImu(0x0085, 1, 2, 3, 10000, 0, 0, 0, 4, 5, 6, 7, 8, 9, 2**40))
    assert len(f) == 7 + 46 and struct.unpack_from("<q", f, 39)[0] == 2**40
    r = encode_packet(RawImu(0x0003, *range(1, 10), 99))
    assert struct.unpack_from("<9h", r, 5) == tuple(range(1, 10))
    assert struct.unpack_from("<I", r, 29)[0] == 99


@given(
    st.lists(st.tuples(st.binary(max_size=40), packets_st), max_size=10),
    st.binary(max_size=40),
    st.integers(1, 80),
)
def test_packets_survive_garbage_and_chunking(
    items: list[tuple[bytes, Packet]], tail: bytes, chunk: int
) -> None:
    stream = b"".join(garbage + encode_packet(p) for garbage, p in items) + tail + FILLER
    got, _ = parse(stream, chunk)
    assert got == [p for _, p in items]


@given(packets_st, packets_st, st.data())
def test_corrupt_frame_is_dropped_and_the_next_one_found(
    first: Packet, second: Packet, data: st.DataObject
) -> None:
    bad = bytearray(encode_packet(first))
    # Any byte after the header but N (a changed N moves the CRC: a 2^-16 chance to pass).
    i = data.draw(st.sampled_from([2, 3, *range(5, len(bad))]))
    bad[i] ^= data.draw(st.integers(1, 255))
    got, c = parse(bytes(bad) + encode_packet(second) + FILLER)
    assert got == [second]
    assert c["lps_crc_errors"] + c["lps_bad_lengths"] >= 1


def test_real_frame_inside_a_false_one_is_found() -> None:
    """A false header whose length swallows a real frame: resync re-reads those bytes."""
    real = Position(0x0011, 5, 1, 2, 3, 0, 1, 0)
    false_start = bytes([0xFF, 0x47, 0x11, 0x00, 22])  # claims 22 bytes follow
    got, c = parse(false_start + encode_packet(real))
    assert got == [real] and c["lps_crc_errors"] == 1


def test_bad_header_and_short_length_resync() -> None:
    good = encode_packet(RawImu(0x0003, *range(9), 1))
    short = bytes([0xFF, 0x47, 0x11, 0x00, 5]) + bytes(7)  # position needs 22 bytes
    got, c = parse(b"\xff\x13" + short + good)
    assert len(got) == 1
    assert c["lps_bad_headers"] == 1 and c["lps_bad_lengths"] == 1


def test_exchange_and_unknown_frames_are_ignored_in_sync() -> None:
    good = Position(0x0011, 9, 1, 1, 1, 0, 1, 0)
    stream = (
        encode_frame(0x0100, b"\x01\x02\x03", kind=EXCHANGE)
        + encode_frame(0x0077, bytes(200))
        + encode_packet(good)
    )
    got, c = parse(stream)
    assert got == [good] and c["lps_ignored_frames"] == 2


def test_position_with_speed_record_tail_is_read() -> None:
    p = Position(0x0081, 1_700_000_000_000, 10, 20, 30, 0, 2, 0)
    payload = LAYOUTS[0x0081][1].pack(*dataclasses.astuple(p)[1:]) + bytes(12)
    got, _ = parse(encode_frame(0x0081, payload))
    assert got == [p]


def test_parser_state_walks_a_frame() -> None:
    parser = Parser(lambda _: None)
    frame = encode_packet(Position(0x0011, 1, 0, 0, 0, 0, 0, 0))
    states = []
    for b in frame:
        parser.feed(bytes([b]))
        states.append(parser.state)
    assert states[:5] == [
        ParserState.KIND,
        ParserState.CODE,
        ParserState.CODE,
        ParserState.LENGTH,
        ParserState.BODY,
    ]
    assert states[-1] is ParserState.HEADER


# --- packets -> bus messages ---------------------------------------------------------------


def quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """w x y z of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


unit_quats = (
    st.tuples(*[st.floats(-1, 1)] * 4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)


# Off gimbal lock (pitch +-90 deg, where roll and yaw are not unique): |sin pitch| < 0.999.
@given(unit_quats.filter(lambda q: abs(2 * (q[0] * q[2] - q[3] * q[1])) < 0.999))
def test_quaternion_to_rpy_matches_shared_geometry(q: np.ndarray) -> None:
    np.testing.assert_allclose(rot_rpy(*quaternion_to_rpy(*q)), quat_matrix(*q), atol=1e-9)


def hedgehog() -> tuple[Hedgehog, collections.Counter[str]]:
    c, count = counter()
    return Hedgehog(CFG, count), c


def test_position_to_fix_and_fresh_timestamps() -> None:
    h, c = hedgehog()
    assert h.message(1.0, Position(0x0011, 0, 5, 5, 5, 0, 1, 0)) is None  # before a first fix
    fix = h.message(1.1, Position(0x0011, 640, 1234, -5678, 90, 0, 1, 0))
    assert isinstance(fix, LpsFix) and fix.valid and fix.stamp == 1.1
    np.testing.assert_allclose(fix.position, [1.234, -5.678, 0.09])
    assert h.message(1.2, Position(0x0011, 640, 1234, -5678, 90, 0, 1, 0)) is None  # repeated
    invalid = h.message(1.3, Position(0x0011, 704, 0, 0, 0, 0x01, 1, 0))
    assert isinstance(invalid, LpsFix) and not invalid.valid
    assert c["lps_no_fresh_fix"] == 2


def test_fused_imu_with_recent_raw_to_imu() -> None:
    h, c = hedgehog()
    q = np.rint(quat(0.1, -0.2, 2.5) * 10000).astype(int)
    fused = FusedImu(0x0005, 0, 0, 0, *q, 0, 0, 0, 0, 0, 0, 1)
    assert h.message(1.0, fused) is None  # no raw packet yet: no made-up gyro
    h.message(1.0, RawImu(0x0003, 0, 0, 1000, 100, -200, 300, 0, 0, 0, 1))
    imu = h.message(1.01, fused)
    assert isinstance(imu, Imu) and imu.stamp == 1.01
    np.testing.assert_allclose([imu.roll, imu.pitch, imu.yaw], [0.1, -0.2, 2.5], atol=3e-4)
    np.testing.assert_allclose(imu.accel, [0, 0, 9.80665])
    np.testing.assert_allclose(imu.gyro, np.radians([1.75, -3.5, 5.25]))
    assert h.message(1.5, fused) is None  # the raw packet is older than max_age_imu_s
    h.message(1.5, RawImu(0x0003, *[0] * 9, 2))
    assert h.message(1.5, dataclasses.replace(fused, qw=0, qx=0, qy=0, qz=0)) is None
    assert c["imu_no_raw"] == 2 and c["imu_bad_quaternion"] == 1
