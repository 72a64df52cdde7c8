"""A UWB module played on a pseudo-terminal: the tests' stand-in for a LinkTrack or DWM1001 on USB.

``ModuleEmulator()`` opens a pty pair (a real tty: the reader configures its baud rate, reads
what has arrived, sees a hang-up when the emulator closes its side, as when a module is
unplugged); ``write(frame)`` sends a frame in pieces, as a USB-serial adapter delivers them.
"""

from __future__ import annotations

import os
import random
import time
import tty

import numpy as np

from rangedock.io.uwb.dwm1001 import encode_loc_get_response
from rangedock.io.uwb.nlink import encode_node_frame2, encode_node_frame3


class ModuleEmulator:
    """A UWB module on the master side of a pty; :attr:`path` is the device a reader opens."""

    def __init__(self, protocol: str = "nlink", *, seed: int = 0, frame: str = "node_frame2") -> None:
        self.protocol = protocol
        self.frame = frame
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # nothing written before the reader opens is cooked by the line discipline
        self.path = os.ttyname(self._slave)
        # a UART has no back-pressure: what the reader does not take in time is lost (counted),
        # and the writer (the test's proxy thread) is never blocked by a reader that is not reading
        os.set_blocking(self.master, False)
        self.dropped = 0  # bytes of frames dropped whole
        self._pending = b""  # the rest of a frame the pty had no room for
        self.rng = random.Random(seed)
        self.sent = 0
        self.t_ms = 0
        self.closed = False

    def frame_bytes(self, ranges: dict[int, float], *, rssi: float = -80.0) -> bytes:
        """One frame with the ranges to the anchors ``{id: metres}`` (a tag, id 5)."""
        self.t_ms += 100
        if self.protocol == "dwm1001":
            return encode_loc_get_response([(a, d, 90, (0.0, 0.0, 0.0)) for a, d in ranges.items()])
        nodes = [(1, a, d, rssi - 8.0, rssi) for a, d in ranges.items()]
        enc = encode_node_frame2 if self.frame == "node_frame2" else encode_node_frame3
        return enc(nodes, node_id=5, local_time_ms=self.t_ms, system_time_ms=self.t_ms)

    def write(self, data: bytes, *, pieces: bool = True) -> None:
        """Write ``data`` to the reader, in 1-3 pieces a few hundred microseconds apart.

        Like a USB-serial adapter's FIFO, a frame goes out whole or not at all: when the pty's
        buffer is full (a reader that has not opened the port yet, or is starved of CPU), the rest
        of a frame already begun is held and goes first on the next write, and a frame that finds
        bytes still held is dropped whole (:attr:`dropped` counts its bytes). A short write never
        cuts a frame in two, so a reader that skips bytes is a reader's fault, not the test's.
        """
        if self.closed:
            return
        try:
            self._write_frame(data, pieces)
        except OSError:  # the reader's side is gone
            self._pending = b""

    def _write_frame(self, data: bytes, pieces: bool) -> None:
        if not self._flush():
            self.dropped += len(data)
            return
        cuts = sorted(self.rng.sample(range(1, len(data)), min(len(data) - 1, self.rng.randrange(0, 3)))) \
            if pieces and len(data) > 2 else []
        at = 0
        for c in [*cuts, len(data)]:
            self._pending = data[at:c]
            if not self._flush():  # the rest of the frame waits for the reader
                self._pending += data[c:]
                self.sent += 1
                return
            at = c
            if c != len(data):
                time.sleep(0.0003)
        self.sent += 1

    def _flush(self) -> bool:
        """Write what is held; True when nothing is held any more."""
        while self._pending:
            try:
                n = os.write(self.master, self._pending)
            except BlockingIOError:
                return False
            self._pending = self._pending[n:]
        return True

    def send(self, ranges: dict[int, float], **kw: float) -> bytes:
        raw = self.frame_bytes(ranges, **kw)
        self.write(raw)
        return raw

    def unplug(self) -> None:
        """Close both sides we hold: the reader's next read fails as with a module pulled out."""
        if not self.closed:
            self.closed = True
            os.close(self.master)
            os.close(self._slave)

    def close(self) -> None:
        self.unplug()


def circle_ranges(n: int, *, radius: float = 6.0, seed: int = 0) -> np.ndarray:
    """Distances [m] from a vehicle flying a circle around the beacon, with 5 cm noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    pos = np.stack([radius * np.cos(0.3 * t) + 2.0, radius * np.sin(0.3 * t), np.full(n, 1.5)], axis=1)
    return np.linalg.norm(pos, axis=1) + rng.normal(0.0, 0.05, n)
