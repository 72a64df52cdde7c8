"""Qorvo (Decawave) DWM1001: the UART TLV API's ``dwm_loc_get`` response and the shell's ``lec`` lines.

**TLV** (DWM1001 Firmware API Guide, 5.3.10 ``dwm_loc_get``; request ``0x0C 0x00``). Every
response opens with the return value TLV ``0x40 0x01 err`` (0: OK). For ``dwm_loc_get`` it is
followed by the node's position ``0x41 0x0D`` x, y, z int32 [mm] and a quality factor uint8
(0-100), then the distances:

* a tag: ``0x49 L`` count N, then N x 20 bytes: anchor UWB address uint16, distance uint32
  [mm], distance quality uint8, the anchor's position (x, y, z int32 [mm], quality uint8);
  L = 1 + 20 N;
* an anchor: ``0x48 L`` count N, then N x 13 bytes: tag UWB address uint64, distance uint32
  [mm], quality uint8; L = 1 + 13 N.

Little-endian. TLV has no checksum: a response whose distance list contradicts its count is
counted in ``bad_length`` and searched again from its next byte. A response to another
command, or an error return value, is counted in ``counts.unknown``.

**Shell** (the ``lec`` command, after two carriage returns enter the shell at 115200 baud):
one line per location update, ``DIST,N,AN0,<address hex>,<x>,<y>,<z>,<distance>,...,POS,<x>,
<y>,<z>,<quality>`` in metres (the POS group absent while the tag has no position). Other
shell text (the prompt, echoes) is skipped as noise; a DIST line that does not parse is
counted in ``malformed``.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from .base import StreamDecoder, UwbFrame, UwbRange

__all__ = ["Dwm1001Decoder", "LOC_GET_REQUEST", "encode_loc_get_response", "encode_lec_line", "MAX_LINE"]

#: The ``dwm_loc_get`` request a host writes to poll the module.
LOC_GET_REQUEST = b"\x0c\x00"
#: A ``lec`` line longer than this without its end is malformed (15 anchors are ~ 600 bytes).
MAX_LINE = 1024
_RET = b"\x40\x01"
_LEC = b"DIST,"
_pos = struct.Struct("<iiiB").unpack_from
_tag_entry = struct.Struct("<HIBiiiB")
_anchor_entry = struct.Struct("<QIB")


class Dwm1001Decoder(StreamDecoder):
    """Incremental decoder of a DWM1001 UART stream: TLV responses and shell ``lec`` lines, mixed or not."""

    protocol = "dwm1001"

    def _scan(self, buf: bytearray, out: list[UwbFrame], final: bool = False) -> int:
        counts = self.counts
        n = len(buf)
        i = 0
        while True:
            a = buf.find(_RET, i)
            b = buf.find(_LEC, i)
            if a < 0 and b < 0:
                keep = 0 if final else min(n - i, 4)  # a candidate's first bytes may be at the end
                counts.skipped_bytes += n - i - keep
                return n - keep
            j = a if b < 0 or (0 <= a < b) else b
            counts.skipped_bytes += j - i
            i = j
            if j == b:
                end = buf.find(b"\n", i)
                if end < 0:
                    if n - i <= MAX_LINE and not final:
                        return i
                    counts.malformed += 1
                    counts.skipped_bytes += 1
                    i += 1
                    continue
                frame = _lec(bytes(buf[i:end]))
                if frame is None:
                    counts.malformed += 1
                    counts.skipped_bytes += 1
                    i += 1
                    continue
                out.append(frame)
                self._count(frame.frame)
                i = end + 1
                continue
            got = self._tlv(buf, i, out)
            if got == 0:  # incomplete
                if not final:
                    return i
                counts.skipped_bytes += 1
                i += 1
            elif got < 0:
                counts.skipped_bytes += 1
                i += 1
            else:
                i += got

    def _tlv(self, buf: bytearray, i: int, out: list[UwbFrame]) -> int:
        """Bytes of the response at ``i`` (0: not all here yet; -1: not a response)."""
        n = len(buf) - i
        if n < 5:
            return 0
        err, typ, length = buf[i + 2], buf[i + 3], buf[i + 4]
        if err != 0:
            self.counts.unknown[f"error {err}"] += 1
            return 3
        if typ != 0x41:
            if typ == 0x40:  # a bare OK (the answer to a command without data)
                self.counts.unknown["ok"] += 1
                return 3
            if n < 5 + length:
                return 0
            self.counts.unknown[f"tlv 0x{typ:02x}"] += 1
            return 5 + length
        if length != 13:
            self.counts.bad_length += 1
            return -1
        if n < 20:
            return 0
        kind, size = buf[i + 18], buf[i + 19]
        if kind not in (0x48, 0x49):
            self.counts.unknown[f"tlv 0x{kind:02x}"] += 1
            return 18
        if n < 21:
            return 0
        count = buf[i + 20]
        entry = 20 if kind == 0x49 else 13
        if size != 1 + entry * count:
            self.counts.bad_length += 1
            return -1
        total = 20 + size
        if n < total:
            return 0
        x, y, z, _ = _pos(buf, i + 5)
        body = memoryview(buf)[i + 21:i + total]
        if kind == 0x49:
            ranges = tuple(UwbRange(addr, d / 1000.0, addr, None, quality=q)
                           for addr, d, q, _x, _y, _z, _q in _tag_entry.iter_unpack(body))
        else:
            ranges = tuple(UwbRange(addr, d / 1000.0, None, addr, quality=q)
                           for addr, d, q in _anchor_entry.iter_unpack(body))
        out.append(UwbFrame("dwm_loc_get", ranges, "tag" if kind == 0x49 else "anchor",
                            position_m=(x / 1000.0, y / 1000.0, z / 1000.0)))
        self._count("dwm_loc_get")
        return total


def _lec(line: bytes) -> UwbFrame | None:
    """A ``lec`` line (without its newline) as a frame, or None if it does not parse."""
    try:
        fields = line.decode("ascii").strip().split(",")
        count = int(fields[1])
        if not 0 <= count <= 64:
            return None
        rest = fields[2 + 6 * count:]
        if rest not in ([], [""]) and not (len(rest) == 5 and rest[0] == "POS"):
            return None
        ranges = []
        for k in range(count):
            f = fields[2 + 6 * k:8 + 6 * k]
            if len(f) != 6 or not f[0].startswith("AN"):
                return None
            addr = int(f[1], 16)
            d = float(f[5])
            if not math.isfinite(d) or not 0 <= addr <= 0xFFFF:
                return None
            ranges.append(UwbRange(addr, d, addr, None))
        position = None
        if len(rest) == 5:
            p = tuple(float(v) for v in rest[1:4])
            if all(math.isfinite(v) for v in p):
                position = p
    except (ValueError, IndexError, UnicodeDecodeError):
        return None
    return UwbFrame("lec", tuple(ranges), "tag", position_m=position)  # type: ignore[arg-type]


Anchor = tuple[int, float, int, tuple[float, float, float]]  # (address, distance [m], quality, position [m])


def encode_loc_get_response(anchors: Sequence[Anchor], *, position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
                            quality: int = 100) -> bytes:
    """A tag's ``dwm_loc_get`` response (distances rounded to the protocol's 1 mm)."""
    mm = [int(round(v * 1000)) for v in position_m]
    out = bytearray(b"\x40\x01\x00\x41\x0d") + struct.pack("<iiiB", *mm, quality)
    out += bytes([0x49, 1 + 20 * len(anchors), len(anchors)])
    for addr, dist, q, pos in anchors:
        out += _tag_entry.pack(addr, max(0, int(round(dist * 1000))), q, *(int(round(v * 1000)) for v in pos), 100)
    return bytes(out)


def encode_lec_line(anchors: Sequence[Anchor], *, position_m: tuple[float, float, float] | None = None,
                    quality: int = 50) -> bytes:
    """A ``lec`` line as the shell prints it (2 decimals, metres, CR LF)."""
    parts = [f"DIST,{len(anchors)}"]
    for k, (addr, dist, _q, pos) in enumerate(anchors):
        parts.append(f"AN{k},{addr:04X},{pos[0]:.2f},{pos[1]:.2f},{pos[2]:.2f},{dist:.2f}")
    if position_m is not None:
        parts.append(f"POS,{position_m[0]:.2f},{position_m[1]:.2f},{position_m[2]:.2f},{quality}")
    return (",".join(parts) + "\r\n").encode("ascii")
