"""Nooploop LinkTrack: the NLink binary protocol (NLink V1.3), frames that carry ranges.

Every LinkTrack frame starts with the header byte 0x55 and a function mark. Little-endian
throughout; a 24-bit field is signed (two's complement); distances and positions are in
1/1000 m, velocities 1/10000 m/s, voltage 1/1000 V, RSSI as an unsigned byte x meaning -x/2 dBm.

========================  =====  ==========================================================
frame                     mark   layout
========================  =====  ==========================================================
AnchorFrame0              0x00   896 bytes, no length field; last byte 0xEE (no checksum).
                                 30 tag slots of 27 bytes from offset 2: id (0xFF: empty
                                 slot), role, position int24 x3, distances to anchors A0-A7
                                 uint16 x8 [1/100 m]; then at 879 local time uint32 [ms],
                                 887 voltage uint16, 889 system time uint32 [ms], 893 id,
                                 894 role
TagFrame0                 0x01   128 bytes, no length field, last byte the checksum: 2 id,
                                 3 role, 4 position int24 x3, 13 velocity int24 x3, 22
                                 distances to A0-A7 int24 x8, ..., 108 local time uint32,
                                 112 system time uint32, 120 voltage uint16
NodeFrame2                0x04   length uint16 at 2; 4 role, 5 id, 6 system time uint32,
                                 13 position int24 x3, 102 local time uint32, 116 voltage
                                 uint16, 118 node count N; from 119 N nodes of 13 bytes
                                 (role, id, distance int24, fp_rssi, rx_rssi, 6 reserved);
                                 checksum last: length = 120 + 13 N
NodeFrame3                0x05   length uint16 at 2; 4 role, 5 id, 6 local time uint32, 10
                                 system time uint32, 18 voltage uint16, 20 node count N;
                                 from 21 N nodes of 7 bytes (role, id, distance int24,
                                 fp_rssi, rx_rssi); checksum last: length = 22 + 7 N
========================  =====  ==========================================================

The checksum is the low byte of the sum of every byte before it. Other frames that carry a
length field at 2 (NodeFrame0/1/4/5/6, AOA) are skipped whole when their checksum holds and
counted in ``counts.unknown`` by mark.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from .base import ROLES, StreamDecoder, UwbFrame, UwbRange

__all__ = ["NlinkDecoder", "encode_node_frame2", "encode_node_frame3", "encode_tag_frame0",
           "encode_anchor_frame0", "FRAME_NAMES", "MAX_FRAME_LENGTH"]

HEADER = 0x55
#: Frame names by function mark (the ones decoded).
FRAME_NAMES: dict[int, str] = {0x00: "anchor_frame0", 0x01: "tag_frame0", 0x04: "node_frame2", 0x05: "node_frame3"}
#: A length field above this is a lie (NodeFrame2 with 255 nodes is 3435 bytes).
MAX_FRAME_LENGTH = 4096
_MIN_FRAME_LENGTH = 5  # header, mark, two length bytes, checksum
ANCHOR_FRAME0_SIZE = 896
TAG_FRAME0_SIZE = 128
_NF2_FIXED, _NF2_NODE = 119, 13
_NF3_FIXED, _NF3_NODE = 21, 7

_u32 = struct.Struct("<I").unpack_from
_u16 = struct.Struct("<H").unpack_from
_i24x3 = struct.Struct("<HbHbHb").unpack_from
_i24x8 = struct.Struct("<" + "Hb" * 8).unpack_from
_u16x8 = struct.Struct("<8H").unpack_from
_nf3_head = struct.Struct("<BBIIxxxxHB").unpack_from  # from offset 4
_nf3_node = struct.Struct("<BBHbBB")
_nf2_node = struct.Struct("<BBHbBB6x")
_role = ROLES.get


def _ends(self_role: int, self_id: int, node_role: int, node_id: int) -> tuple[int, int]:
    """(anchor_id, tag_id) of a range between this module and a node it ranges with."""
    if node_role == 1 or self_role != 1:
        return node_id, self_id
    return self_id, node_id


def _node_ranges(nodes, self_role: int, self_id: int) -> tuple[UwbRange, ...]:  # type: ignore[no-untyped-def]
    out = []
    for role, nid, lo, hi, fp, rx in nodes:
        a, t = (nid, self_id) if (role == 1 or self_role != 1) else (self_id, nid)
        out.append(UwbRange(nid, (lo + (hi << 16)) / 1000.0, a, t, fp / -2.0, rx / -2.0))
    return tuple(out)


def _pos(buf: bytearray, at: int) -> tuple[float, float, float]:
    x0, x1, y0, y1, z0, z1 = _i24x3(buf, at)
    return ((x0 + (x1 << 16)) / 1000.0, (y0 + (y1 << 16)) / 1000.0, (z0 + (z1 << 16)) / 1000.0)


class NlinkDecoder(StreamDecoder):
    """Incremental decoder of a LinkTrack byte stream (see the module docstring for the frames).

    Examples
    --------
    >>> dec = NlinkDecoder()
    >>> frames = dec.feed(chunk)          # doctest: +SKIP
    >>> dec.counts.to_dict()              # doctest: +SKIP
    """

    protocol = "nlink"

    def _scan(self, buf: bytearray, out: list[UwbFrame], final: bool = False) -> int:
        counts = self.counts
        n = len(buf)
        i = 0
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                counts.skipped_bytes += n - i
                return n
            counts.skipped_bytes += j - i
            i = j
            avail = n - i
            if avail < 4:
                if not final or avail == 0:
                    self._need = 4
                    return i
                counts.skipped_bytes += 1
                i += 1
                continue
            mark = buf[i + 1]
            if mark == 0x01 or mark == 0x00:
                size = TAG_FRAME0_SIZE if mark == 0x01 else ANCHOR_FRAME0_SIZE
            else:
                size = buf[i + 2] | buf[i + 3] << 8
                if size < _MIN_FRAME_LENGTH or size > MAX_FRAME_LENGTH or not self._consistent(buf, i, mark, size):
                    counts.bad_length += 1
                    counts.skipped_bytes += 1
                    i += 1
                    continue
            if avail < size:
                if not final:
                    # NodeFrame2/3: the node count (byte 118 / 20) may still contradict the length
                    check_at = _NF2_FIXED if mark == 0x04 else _NF3_FIXED if mark == 0x05 else 0
                    self._need = size if avail >= check_at else check_at
                    return i
                counts.skipped_bytes += 1  # truncated by the end of the stream
                i += 1
                continue
            last = i + size - 1
            if mark == 0x00:
                good = buf[last] == 0xEE and buf[last - 1] <= 6
            else:
                good = sum(memoryview(buf)[i:last]) & 0xFF == buf[last]
            if not good:
                counts.bad_checksum += 1
                counts.skipped_bytes += 1
                i += 1
                continue
            if mark == 0x05:
                out.append(self._node_frame3(buf, i))
            elif mark == 0x04:
                out.append(self._node_frame2(buf, i))
            elif mark == 0x01:
                out.append(self._tag_frame0(buf, i))
            elif mark == 0x00:
                out.append(self._anchor_frame0(buf, i))
            else:
                counts.unknown[f"0x{HEADER:02x}{mark:02x}"] += 1
                i += size
                continue
            self._count(out[-1].frame)
            i += size

    @staticmethod
    def _consistent(buf: bytearray, i: int, mark: int, size: int) -> bool:
        """The length field agrees with the node count, as far as the bytes received tell."""
        avail = len(buf) - i
        if mark == 0x05:
            return size >= _NF3_FIXED + 1 and (avail <= 20 or size == _NF3_FIXED + 1 + _NF3_NODE * buf[i + 20])
        if mark == 0x04:
            return size >= _NF2_FIXED + 1 and (avail <= 118 or size == _NF2_FIXED + 1 + _NF2_NODE * buf[i + 118])
        return True

    @staticmethod
    def _node_frame3(buf: bytearray, i: int) -> UwbFrame:
        role, nid, local, system, volt, count = _nf3_head(buf, i + 4)
        start = i + _NF3_FIXED
        nodes = _nf3_node.iter_unpack(memoryview(buf)[start:start + _NF3_NODE * count])
        return UwbFrame("node_frame3", _node_ranges(nodes, role, nid), _role(role, str(role)), nid, local, system,
                        volt / 1000.0)

    @staticmethod
    def _node_frame2(buf: bytearray, i: int) -> UwbFrame:
        role, nid = buf[i + 4], buf[i + 5]
        count = buf[i + 118]
        start = i + _NF2_FIXED
        nodes = _nf2_node.iter_unpack(memoryview(buf)[start:start + _NF2_NODE * count])
        return UwbFrame("node_frame2", _node_ranges(nodes, role, nid), _role(role, str(role)), nid,
                        _u32(buf, i + 102)[0], _u32(buf, i + 6)[0], _u16(buf, i + 116)[0] / 1000.0, _pos(buf, i + 13))

    @staticmethod
    def _tag_frame0(buf: bytearray, i: int) -> UwbFrame:
        tag, role = buf[i + 2], buf[i + 3]
        d = _i24x8(buf, i + 22)
        ranges = tuple(UwbRange(a, (d[2 * a] + (d[2 * a + 1] << 16)) / 1000.0, a, tag) for a in range(8))
        return UwbFrame("tag_frame0", ranges, _role(role, str(role)), tag, _u32(buf, i + 108)[0],
                        _u32(buf, i + 112)[0], _u16(buf, i + 120)[0] / 1000.0, _pos(buf, i + 4))

    @staticmethod
    def _anchor_frame0(buf: bytearray, i: int) -> UwbFrame:
        ranges: list[UwbRange] = []
        for k in range(30):
            at = i + 2 + 27 * k
            tag = buf[at]
            if tag == 0xFF:
                continue
            d = _u16x8(buf, at + 11)
            ranges.extend(UwbRange(a, d[a] / 100.0, a, tag) for a in range(8))
        role = buf[i + 894]
        return UwbFrame("anchor_frame0", tuple(ranges), _role(role, str(role)), buf[i + 893], _u32(buf, i + 879)[0],
                        _u32(buf, i + 889)[0], _u16(buf, i + 887)[0] / 1000.0)


# --- encoders: what a module sends, for emulators, tests and benchmarks --------------------------

def _int24(value_m: float, scale: float = 1000.0) -> bytes:
    v = int(round(value_m * scale))
    v = max(-(1 << 23), min((1 << 23) - 1, v))
    return (v & 0xFFFFFF).to_bytes(3, "little")


def _rssi(dbm: float) -> int:
    return max(0, min(255, int(round(-2.0 * dbm))))


def _with_checksum(body: bytearray) -> bytes:
    body.append(sum(body) & 0xFF)
    return bytes(body)


Node = tuple[int, int, float, float, float]  # (role, id, range [m], fp_rssi [dBm], rx_rssi [dBm])


def encode_node_frame3(nodes: Sequence[Node], *, role: int = 2, node_id: int = 0, local_time_ms: int = 0,
                       system_time_ms: int = 0, voltage_v: float = 5.0) -> bytes:
    """A NodeFrame3 as a module sends it (ranges rounded to the protocol's 1 mm, RSSI to 0.5 dB)."""
    body = bytearray([HEADER, 0x05, 0, 0, role & 0xFF, node_id & 0xFF])
    body += struct.pack("<II4xHB", local_time_ms & 0xFFFFFFFF, system_time_ms & 0xFFFFFFFF,
                        int(round(voltage_v * 1000)) & 0xFFFF, len(nodes))
    for r, nid, dist, fp, rx in nodes:
        body += bytes([r & 0xFF, nid & 0xFF]) + _int24(dist) + bytes([_rssi(fp), _rssi(rx)])
    body[2:4] = (len(body) + 1).to_bytes(2, "little")
    return _with_checksum(body)


def encode_node_frame2(nodes: Sequence[Node], *, role: int = 2, node_id: int = 0, local_time_ms: int = 0,
                       system_time_ms: int = 0, voltage_v: float = 5.0,
                       position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> bytes:
    """A NodeFrame2 (IMU, velocity and the reserved bytes zero)."""
    body = bytearray(_NF2_FIXED)
    body[0:2] = bytes([HEADER, 0x04])
    body[4], body[5] = role & 0xFF, node_id & 0xFF
    body[6:10] = struct.pack("<I", system_time_ms & 0xFFFFFFFF)
    body[13:22] = b"".join(_int24(v) for v in position_m)
    body[102:106] = struct.pack("<I", local_time_ms & 0xFFFFFFFF)
    body[116:118] = struct.pack("<H", int(round(voltage_v * 1000)) & 0xFFFF)
    body[118] = len(nodes)
    for r, nid, dist, fp, rx in nodes:
        body += bytes([r & 0xFF, nid & 0xFF]) + _int24(dist) + bytes([_rssi(fp), _rssi(rx)]) + bytes(6)
    body[2:4] = (len(body) + 1).to_bytes(2, "little")
    return _with_checksum(body)


def encode_tag_frame0(distances_m: Sequence[float], *, node_id: int = 0, local_time_ms: int = 0,
                      system_time_ms: int = 0, voltage_v: float = 5.0,
                      position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> bytes:
    """A TagFrame0 with the distances to anchors A0-A7 (missing ones 0)."""
    d = list(distances_m)[:8] + [0.0] * (8 - min(8, len(distances_m)))
    body = bytearray(TAG_FRAME0_SIZE - 1)
    body[0:4] = bytes([HEADER, 0x01, node_id & 0xFF, 2])
    body[4:13] = b"".join(_int24(v) for v in position_m)
    body[22:46] = b"".join(_int24(v) for v in d)
    body[108:116] = struct.pack("<II", local_time_ms & 0xFFFFFFFF, system_time_ms & 0xFFFFFFFF)
    body[120:122] = struct.pack("<H", int(round(voltage_v * 1000)) & 0xFFFF)
    return _with_checksum(body)


def encode_anchor_frame0(tags: Sequence[tuple[int, Sequence[float]]], *, node_id: int = 0, local_time_ms: int = 0,
                         system_time_ms: int = 0, voltage_v: float = 5.0) -> bytes:
    """An AnchorFrame0: ``tags`` as (tag id, distances to A0-A7 [m], 1 cm steps); empty slots 0xFF."""
    body = bytearray(ANCHOR_FRAME0_SIZE)
    body[0:2] = bytes([HEADER, 0x00])
    for k in range(30):
        at = 2 + 27 * k
        if k < len(tags):
            tag, dist = tags[k]
            d = list(dist)[:8] + [0.0] * (8 - min(8, len(dist)))
            body[at], body[at + 1] = tag & 0xFF, 2
            body[at + 11:at + 27] = struct.pack("<8H", *(max(0, min(0xFFFF, int(round(v * 100)))) for v in d))
        else:
            body[at] = 0xFF
    body[879:883] = struct.pack("<I", local_time_ms & 0xFFFFFFFF)
    body[887:889] = struct.pack("<H", int(round(voltage_v * 1000)) & 0xFFFF)
    body[889:893] = struct.pack("<I", system_time_ms & 0xFFFFFFFF)
    body[893], body[894], body[895] = node_id & 0xFF, 1, 0xEE
    return bytes(body)
