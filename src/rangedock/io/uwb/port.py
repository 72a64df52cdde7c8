"""A UWB module on a serial port (pyserial, the ``[uwb]`` extra): bytes read as they arrive and decoded.

The one place a UWB serial port is opened, for every consumer above (``rangedock.vehicle.uwb``:
``fly --range-source uwb``, ``uwb bridge``, ``uwb record``; ``rangedock.ros.uwb_node``: the
ROS 2 ``sensor_msgs/Range`` publisher). It lives in ``io`` because those two sit side by side
on one layer; the decoders beside it never touch a port. A port that disappears (the module
unplugged, a hang-up) raises :class:`UwbPortLost` at the next read, never returns silence.
"""

from __future__ import annotations

import math
import time
from typing import Any

from ... import _validate as check
from ...errors import LinkError, ParameterError
from . import PROTOCOLS, StreamDecoder, UwbFrame, decoder
from .dwm1001 import LOC_GET_REQUEST

__all__ = ["UwbPort", "UwbPortLost", "DEFAULT_BAUD", "DWM1001_MODES", "import_serial"]

#: The modules' factory baud rates: LinkTrack 921600, DWM1001 115200 (8N1 both).
DEFAULT_BAUD: dict[str, int] = {"nlink": 921600, "dwm1001": 115200}
#: DWM1001 start-up: "tlv" polls ``dwm_loc_get`` (the UART API, the module's default mode),
#: "lec" enters the shell (two carriage returns) and starts ``lec``, "none" only listens.
DWM1001_MODES = ("tlv", "lec", "none")


class UwbPortLost(LinkError):
    """The UWB module's serial port went away (unplugged, hung up, read failed)."""


def import_serial() -> Any:
    """pyserial, or an ImportError naming the extra."""
    try:
        import serial
    except ImportError as exc:
        raise ImportError(f"the UWB serial port needs pyserial: pip install 'rangedock[uwb]' ({exc})") from None
    return serial


class UwbPort:
    """A UWB module on a serial port, decoded as it reads.

    Parameters
    ----------
    port : str
        The device (``/dev/ttyUSB0``, ``/dev/ttyACM0``, a pseudo-terminal).
    protocol : {"nlink", "dwm1001"}
    baud : int, optional
        Default: the module's factory rate (:data:`DEFAULT_BAUD`).
    dwm1001_mode : {"tlv", "lec", "none"}
        DWM1001 only: see :data:`DWM1001_MODES`.
    poll_hz : float
        DWM1001 TLV only: ``dwm_loc_get`` requests per wall second (the module's own update
        rate is 10 Hz by default).
    """

    def __init__(self, port: str, protocol: str, baud: int | None = None, *, dwm1001_mode: str = "tlv",
                 poll_hz: float = 10.0) -> None:
        if protocol not in PROTOCOLS:
            raise ParameterError(f"unknown UWB protocol {protocol!r}; known: {', '.join(PROTOCOLS)}")
        if dwm1001_mode not in DWM1001_MODES:
            raise ParameterError(f"dwm1001_mode must be one of {', '.join(DWM1001_MODES)}, got {dwm1001_mode!r}")
        self.port = str(port)
        self.protocol = protocol
        self.baud = DEFAULT_BAUD[protocol] if baud is None else check.count(baud, "baud", minimum=1)
        self.poll_period = 1.0 / check.real(poll_hz, "poll_hz [Hz]", minimum=0.0, strict=True)
        self.decoder: StreamDecoder = decoder(protocol)
        self.bytes_read = 0
        self._mode = dwm1001_mode if protocol == "dwm1001" else "none"
        self._last_poll = -math.inf
        self._lec_at: float | None = None
        serial = import_serial()
        self._serial_error = serial.SerialException
        try:
            self._ser = serial.Serial(self.port, self.baud, timeout=0, write_timeout=0.5, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"cannot open UWB port {self.port!r} at {self.baud} baud: {exc}") from None
        if self._mode == "lec":
            self._write(b"\r\r")
            self._lec_at = time.monotonic() + 1.0  # the shell needs a moment after the double Enter

    def _write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
        except (self._serial_error, OSError) as exc:
            raise UwbPortLost(f"UWB port {self.port} lost: {exc}") from None

    def _service(self) -> None:
        now = time.monotonic()
        if self._mode == "tlv" and now - self._last_poll >= self.poll_period:
            self._last_poll = now
            self._write(LOC_GET_REQUEST)
        elif self._lec_at is not None and now >= self._lec_at:
            self._lec_at = None
            self._write(b"lec\r")

    def read_raw(self, timeout: float = 0.0) -> bytes:
        """The bytes that have arrived (waiting up to ``timeout`` wall seconds for the first)."""
        self._service()
        try:
            self._ser.timeout = timeout
            data = self._ser.read(1) if timeout > 0 else b""
            waiting = self._ser.in_waiting
            if waiting or timeout == 0:
                self._ser.timeout = 0
                data += self._ser.read(max(waiting, 4096))
        except (self._serial_error, OSError) as exc:
            raise UwbPortLost(f"UWB port {self.port} lost: {exc}") from None
        self.bytes_read += len(data)
        return bytes(data)

    def discard_input(self) -> None:
        """Drop what the port has buffered and what the decoder holds (a backlog of old readings)."""
        try:
            self._ser.reset_input_buffer()
        except (self._serial_error, OSError) as exc:
            raise UwbPortLost(f"UWB port {self.port} lost: {exc}") from None
        self.decoder.reset()

    def read_frames(self, timeout: float = 0.0) -> list[UwbFrame]:
        """The frames completed by the bytes that have arrived."""
        return self.decoder.feed(self.read_raw(timeout))

    def close(self) -> None:
        try:
            self._ser.close()
        except (self._serial_error, OSError):  # already gone
            pass

    def __enter__(self) -> UwbPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
