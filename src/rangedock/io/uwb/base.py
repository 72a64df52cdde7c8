"""What every UWB decoder returns: ranges, frames, counts, and the incremental decoder's contract.

A decoder is fed bytes as they come off the serial port (any split, any noise) and returns the
frames completed so far. It never raises on any input: bytes that are not part of a good frame
are skipped and counted, so a capture of hours always decodes to the end.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import Counter
from typing import Any, NamedTuple

__all__ = ["UwbRange", "UwbFrame", "DecoderCounts", "StreamDecoder", "ROLES", "ranges_of"]

#: NLink node roles (the role byte of a LinkTrack frame), by value.
ROLES: dict[int, str] = {0: "node", 1: "anchor", 2: "tag", 3: "console", 4: "dt_master", 5: "dt_slave",
                         6: "monitor"}


class UwbRange(NamedTuple):
    """One distance a module reported.

    ``id`` is the far end as the frame names it (an NLink node id, an anchor slot, a DWM1001
    UWB address); ``anchor_id`` and ``tag_id`` place it in a range log (None where the frame
    does not say: a DWM1001 tag does not report its own address). ``range_m`` [m] is as sent
    (0 or below: the module has no distance; see :attr:`valid`). RSSI [dBm] where the frame
    carries it (NLink node frames), ``quality`` 0-100 where it carries one (DWM1001).
    """

    id: int
    range_m: float
    anchor_id: int | None
    tag_id: int | None
    fp_rssi_dbm: float | None = None
    rx_rssi_dbm: float | None = None
    quality: int | None = None

    @property
    def valid(self) -> bool:
        """A distance at all: finite and above 0 (modules send 0 for "none")."""
        return self.range_m > 0.0 and math.isfinite(self.range_m)

    def to_dict(self, *, with_tag: bool = False) -> dict[str, Any]:
        """JSON form: ``id``, ``range_m`` and the keys the frame carries (absent otherwise);
        ``with_tag``: the tag's id too (a frame that holds several tags' ranges)."""
        carried = {"tag_id": self.tag_id if with_tag else None, "fp_rssi_dbm": self.fp_rssi_dbm,
                   "rx_rssi_dbm": self.rx_rssi_dbm, "quality": self.quality}
        return {"id": self.id, "range_m": round(self.range_m, 6),
                **{key: value for key, value in carried.items() if value is not None}}


class UwbFrame(NamedTuple):
    """One decoded frame: its type, the sending module's role and id, its clocks [ms] and
    supply voltage [V] where present, the ranges, and the module's own position [m] where the
    frame carries one (NLink tag frames, DWM1001 ``dwm_loc_get``; for scoring and display only)."""

    frame: str
    ranges: tuple[UwbRange, ...]
    role: str | None = None
    node_id: int | None = None
    local_time_ms: int | None = None
    system_time_ms: int | None = None
    voltage_v: float | None = None
    position_m: tuple[float, float, float] | None = None

    def time_s(self) -> float | None:
        """The module's clock [s]: the system (network) time where there is one, else the local."""
        t = self.system_time_ms if self.system_time_ms is not None else self.local_time_ms
        return None if t is None else t / 1000.0

    def to_dict(self) -> dict[str, Any]:
        """One JSON line of ``rangedock uwb decode``: keys absent where the frame does not carry them."""
        out: dict[str, Any] = {"frame": self.frame}
        for key in ("role", "node_id", "local_time_ms", "system_time_ms", "voltage_v"):
            value = getattr(self, key)
            if value is not None:
                out["id" if key == "node_id" else key] = round(value, 6) if isinstance(value, float) else value
        if self.position_m is not None:
            out["position_m"] = [round(v, 6) for v in self.position_m]
        many = self.frame == "anchor_frame0"
        out["ranges"] = [r.to_dict(with_tag=many) for r in self.ranges]
        return out


def ranges_of(frames: list[UwbFrame], anchor: int, tag: int | None = None) -> list[UwbRange]:
    """The ranges of ``anchor`` (and of ``tag``, if given) in ``frames``, in order."""
    return [r for f in frames for r in f.ranges if r.anchor_id == anchor and (tag is None or r.tag_id == tag)]


class DecoderCounts:
    """What a decoder has seen: good frames by type, frames of types it does not decode (by
    type), bad checksums (NLink; AnchorFrame0's end byte), impossible length fields, malformed
    text lines (DWM1001 ``lec``), bytes skipped while searching a frame (noise, and the header
    byte of each bad frame: its other bytes are searched again), and the bytes before the first
    good frame, apart (``joined_bytes``: a module streams from power-on, so a reader that opens
    the port, or drops a backlog, almost always joins the stream in the middle of a frame; those
    bytes are not corruption, and ``skipped_bytes`` does not count them)."""

    __slots__ = ("frames", "unknown", "bad_checksum", "bad_length", "malformed", "skipped_bytes", "joined_bytes")

    def __init__(self) -> None:
        self.frames: Counter[str] = Counter()
        self.unknown: Counter[str] = Counter()
        self.bad_checksum = 0
        self.bad_length = 0
        self.malformed = 0
        self.skipped_bytes = 0
        self.joined_bytes = 0

    @property
    def good(self) -> int:
        return sum(self.frames.values())

    def to_dict(self) -> dict[str, Any]:
        return {"counts": {"frames": dict(sorted(self.frames.items())),
                           "unknown_frames": dict(sorted(self.unknown.items())),
                           "bad_checksum": self.bad_checksum, "bad_length": self.bad_length,
                           "malformed": self.malformed, "skipped_bytes": self.skipped_bytes,
                           "joined_bytes": self.joined_bytes}}


class StreamDecoder(ABC):
    """Incremental decoder: :meth:`feed` any bytes, get the frames they completed.

    Bytes of an incomplete frame are kept for the next call; nothing is ever raised for the
    content of the bytes.
    """

    #: Protocol name ("nlink", "dwm1001").
    protocol: str = ""

    def __init__(self) -> None:
        self.counts = DecoderCounts()
        self._buf = bytearray()
        #: Pending bytes below which no frame can complete (set by ``_scan``; 0: always scan).
        self._need = 0
        #: False until the first good frame since the start or the last :meth:`reset`, and the
        #: skipped-bytes count when that joining began.
        self._joined = False
        self._skipped_before = 0

    @property
    def pending(self) -> int:
        """Bytes held back as the start of a frame not yet complete."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[UwbFrame]:
        """Decode ``data`` (appended to what is pending) and return the completed frames in order."""
        self._buf += data
        if len(self._buf) < self._need:  # the frame being received is not complete yet
            return []
        self._need = 0
        out: list[UwbFrame] = []
        consumed = self._scan(self._buf, out)
        if consumed:
            del self._buf[:consumed]
        return out

    def reset(self) -> None:
        """Forget the pending bytes: after the caller discarded a backlog. The stream is joined
        again, so the bytes up to the next good frame count as ``joined_bytes``."""
        self.counts.joined_bytes += len(self._buf)
        self._buf.clear()
        self._need = 0
        self._joined = False
        self._skipped_before = self.counts.skipped_bytes

    def _count(self, frame: str) -> None:
        """A good frame: counted by type; the first one closes the joining (what was skipped
        before it was the tail of a frame begun before the reader listened)."""
        self.counts.frames[frame] += 1
        if not self._joined:
            self._joined = True
            lead = self.counts.skipped_bytes - self._skipped_before
            self.counts.skipped_bytes -= lead
            self.counts.joined_bytes += lead

    def flush(self) -> list[UwbFrame]:
        """End of stream: what is pending can never complete; count it as skipped."""
        out: list[UwbFrame] = []
        consumed = self._scan(self._buf, out, final=True)
        self.counts.skipped_bytes += len(self._buf) - consumed
        self._buf.clear()
        self._need = 0
        return out

    @abstractmethod
    def _scan(self, buf: bytearray, out: list[UwbFrame], final: bool = False) -> int:
        """Append the complete frames of ``buf`` to ``out``; return the bytes consumed (good
        frames and skipped noise). ``final``: no more bytes will come."""
