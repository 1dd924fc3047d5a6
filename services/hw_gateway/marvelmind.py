"""Marvelmind hedgehog stream: packet codec, resyncing byte parser, bus messages (pure).

Frame: `FF 47 <code u16> <N u8> <N payload bytes> <crc u16>`, little-endian, CRC-16/MODBUS
over the whole frame (so the CRC over frame + CRC is 0). Type 0x4A instead of 0x47 is the
read/write exchange; its frames are parsed (to stay in sync) and ignored.

Packets used (payload offsets; the vendor documents frame offsets, 5 more):

- 0x0011 / 0x0081 position: timestamp (u32 / i64 ms since the epoch), x y z i32 mm, flags u8
  (bit 0 = no valid fix), address u8, orientation u16, 2 reserved; 0x0081 may carry more.
- 0x0003 / 0x0083 raw IMU: accel, gyro, compass 3 x i16 counts each, 6 reserved, timestamp
  (u32 / i64), 4 reserved. The scales are config (`hardware.imu_*_per_count`).
- 0x0005 / 0x0085 fused IMU: x y z i32 mm, quaternion w x y z i16 / 10000, velocity i16 mm/s,
  acceleration i16 mm/s^2, 2 reserved, timestamp (u32 / i64), 4 reserved.

Assumptions that only hardware can confirm: the hedgehog's IMU axes are the body axes and it
sits at the body origin; its quaternion turns body into world (ENU).
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Callable
from dataclasses import astuple, dataclass

import numpy as np

from shared.config import RobotConfig
from shared.messages import Imu, LpsFix

STREAM, EXCHANGE = 0x47, 0x4A
_HEADER = 0xFF
_FRAME_OVERHEAD = 7  # header, type, code u16, N, crc u16


def crc16_modbus(data: bytes) -> int:
    """CRC-16/MODBUS (reflected poly 0xA001, init 0xFFFF); check("123456789") = 0x4B37."""
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


@dataclass(frozen=True)
class Position:
    code: int
    timestamp: int
    x_mm: int
    y_mm: int
    z_mm: int
    flags: int
    address: int
    orientation: int


@dataclass(frozen=True)
class RawImu:
    code: int
    ax: int
    ay: int
    az: int
    gx: int
    gy: int
    gz: int
    mx: int
    my: int
    mz: int
    timestamp: int


@dataclass(frozen=True)
class FusedImu:
    code: int
    x_mm: int
    y_mm: int
    z_mm: int
    qw: int
    qx: int
    qy: int
    qz: int
    vx: int
    vy: int
    vz: int
    ax: int
    ay: int
    az: int
    timestamp: int


Packet = Position | RawImu | FusedImu

# code -> (packet class, payload layout of every field after `code`)
LAYOUTS: dict[int, tuple[type, struct.Struct]] = {
    0x0011: (Position, struct.Struct("<IiiiBBH2x")),
    0x0081: (Position, struct.Struct("<qiiiBBH2x")),
    0x0003: (RawImu, struct.Struct("<9h6xI4x")),
    0x0083: (RawImu, struct.Struct("<9h6xq4x")),
    0x0005: (FusedImu, struct.Struct("<3i4h3h3h2xI4x")),
    0x0085: (FusedImu, struct.Struct("<3i4h3h3h2xq4x")),
}


def encode_frame(code: int, payload: bytes, kind: int = STREAM) -> bytes:
    head = struct.pack("<BBHB", _HEADER, kind, code, len(payload)) + payload
    return head + struct.pack("<H", crc16_modbus(head))


def encode_packet(packet: Packet) -> bytes:
    """A packet as the hedgehog sends it."""
    code, *values = astuple(packet)
    return encode_frame(code, LAYOUTS[code][1].pack(*values))


def decode_payload(code: int, payload: bytes) -> Packet:
    """A known packet from its payload (longer payloads: the extra tail is ignored)."""
    cls, layout = LAYOUTS[code]
    return cls(code, *layout.unpack_from(payload))


class ParserState(enum.Enum):
    """Where the parser is within a frame."""

    HEADER = "header"  # hunting for 0xFF; anything else is skipped
    KIND = "kind"  # 0x47 stream or 0x4A exchange, else resync
    CODE = "code"  # the two bytes of the packet code
    LENGTH = "length"  # N; shorter than the known packet's layout -> resync
    BODY = "body"  # N payload bytes and the CRC; a bad CRC -> resync


class Parser:
    """Byte state machine. On any bad kind, length or CRC it resyncs on the byte after the
    frame's 0xFF, re-reading the bytes it had taken, so a real frame that starts inside a
    false one is still found: a false header delays the frames after it (by at most its claimed
    7 + 255 bytes) but does not lose them."""

    def __init__(self, count: Callable[[str], None]) -> None:
        self._count = count
        self.state = ParserState.HEADER
        self._frame = bytearray()
        self._end = 0

    def feed(self, data: bytes) -> list[Packet]:
        packets: list[Packet] = []
        stream, i = bytes(data), 0
        while i < len(stream):
            ok = self._step(stream[i])
            i += 1
            if ok is None:
                continue
            frame = bytes(self._frame)
            self._reset()
            if ok:
                packets += self._packet(frame)
            else:  # resync: re-read what followed the false frame's 0xFF
                stream, i = frame[1:] + stream[i:], 0
        return packets

    def _reset(self) -> None:
        self._frame.clear()
        self.state = ParserState.HEADER

    def _step(self, b: int) -> bool | None:
        """Take one byte: None = frame not complete, True = a good frame, False = bad."""
        f = self._frame
        if self.state is ParserState.HEADER:
            if b == _HEADER:
                f.append(b)
                self.state = ParserState.KIND
            else:
                self._count("lps_skipped_bytes")
            return None
        f.append(b)
        if self.state is ParserState.KIND:
            self.state = ParserState.CODE
            return None if b in (STREAM, EXCHANGE) else self._bad("lps_bad_headers")
        if self.state is ParserState.CODE:
            if len(f) == 4:
                self.state = ParserState.LENGTH
            return None
        if self.state is ParserState.LENGTH:
            code = f[2] | f[3] << 8
            if f[1] == STREAM and code in LAYOUTS and b < LAYOUTS[code][1].size:
                return self._bad("lps_bad_lengths")
            self._end = _FRAME_OVERHEAD + b
            self.state = ParserState.BODY
            return None
        if len(f) < self._end:
            return None
        return crc16_modbus(f) == 0 or self._bad("lps_crc_errors")

    def _bad(self, what: str) -> bool:
        self._count(what)
        return False

    def _packet(self, frame: bytes) -> list[Packet]:
        code = frame[2] | frame[3] << 8
        if frame[1] != STREAM or code not in LAYOUTS:
            self._count("lps_ignored_frames")
            return []
        self._count("lps_frames")
        return [decode_payload(code, frame[5:-2])]


def quaternion_to_rpy(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a unit quaternion, R = Rz(yaw) Ry(pitch) Rx(roll) (at pitch
    +-90 deg, far from any walking pose, roll and yaw are not unique)."""
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class Hedgehog:
    """Packets -> bus messages, stamped with the caller's bus time.

    - Position -> LpsFix (m) when its timestamp is fresh: a zero or unchanged one is no new fix
      (the hedgehog repeats and zero-fills before its first fix). Flags bit 0 -> valid false.
    - RawImu -> kept: gyro (rad/s) and accel (m/s^2) in the body frame, config scales.
    - FusedImu -> Imu: attitude from the quaternion with the latest raw gyro and accel, only
      while that raw packet is within timing.max_age_imu_s (no made-up rates); a degenerate
      quaternion is dropped.
    """

    def __init__(self, cfg: RobotConfig, count: Callable[[str], None]) -> None:
        hw = cfg.hardware
        self._accel_scale = hw.imu_accel_mps2_per_count
        self._gyro_scale = math.radians(hw.imu_gyro_dps_per_count)
        self._max_age_s = cfg.timing.max_age_imu_s
        self._count = count
        self._fix_timestamp: int | None = None
        self._raw: tuple[float, np.ndarray, np.ndarray] | None = None

    def message(self, stamp: float, packet: Packet) -> LpsFix | Imu | None:
        if isinstance(packet, Position):
            return self._position(stamp, packet)
        if isinstance(packet, RawImu):
            gyro = np.array([packet.gx, packet.gy, packet.gz], dtype=float) * self._gyro_scale
            accel = np.array([packet.ax, packet.ay, packet.az], dtype=float) * self._accel_scale
            self._raw = (stamp, gyro, accel)
            return None
        return self._fused(stamp, packet)

    def _position(self, stamp: float, p: Position) -> LpsFix | None:
        if p.timestamp == 0 or p.timestamp == self._fix_timestamp:
            self._count("lps_no_fresh_fix")
            return None
        self._fix_timestamp = p.timestamp
        position = np.array([p.x_mm, p.y_mm, p.z_mm], dtype=float) / 1000.0
        return LpsFix(stamp=stamp, position=position, valid=not (p.flags & 1))

    def _fused(self, stamp: float, p: FusedImu) -> Imu | None:
        if self._raw is None or stamp - self._raw[0] > self._max_age_s:
            self._count("imu_no_raw")
            return None
        q = np.array([p.qw, p.qx, p.qy, p.qz], dtype=float) / 10000.0
        norm = float(np.linalg.norm(q))
        if norm < 0.5:
            self._count("imu_bad_quaternion")
            return None
        roll, pitch, yaw = quaternion_to_rpy(*(q / norm))
        _, gyro, accel = self._raw
        return Imu(stamp=stamp, roll=roll, pitch=pitch, yaw=yaw, gyro=gyro, accel=accel)
