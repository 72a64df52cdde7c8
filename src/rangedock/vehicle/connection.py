"""A MAVLink connection: its string checked before anything is opened, pymavlink imported quietly, the
connection opened with retries until a timeout.

pymavlink is optional (``pip install rangedock[mavlink]``); it is imported by :func:`import_mavutil`
when a link opens. Importing it sets ``MAVLINK20=1`` in the process environment (pymavlink's
switch for MAVLink 2), which is what ArduPilot and PX4 speak, and sends what pymavlink's
connection code prints ("Connection refused sleeping", "EOF on TCP socket") to the
``rangedock.vehicle.link`` logger at DEBUG level instead of stdout, which may carry JSON.
"""

from __future__ import annotations

import logging
import os
import re
import time
from typing import Any, NamedTuple

from ..errors import LinkError, ParameterError

__all__ = ["Connection", "parse_connection", "import_mavutil", "open_connection"]


class Connection(NamedTuple):
    """A checked connection string: ``kind`` is "tcp", "tcpin", "udpin", "udpout", "udpbcast"
    or "serial"; ``host``/``port`` for the network kinds, ``device``/``baud`` for serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


#: Network prefixes rangedock flies over, as pymavlink spells them ("udp:" is pymavlink's "udpin:").
_NETWORK_KINDS = {"tcp": "tcp", "tcpin": "tcpin", "udp": "udpin", "udpin": "udpin", "udpout": "udpout",
                  "udpbcast": "udpbcast"}
_EXPECTED = ("tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT (or udp:), udpout:HOST:PORT, "
             "or a serial device such as /dev/ttyACM0,921600")


def parse_connection(text: str, *, check_device: bool = True) -> Connection:
    """Check a MAVLink connection string before anything is opened.

    ``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (listen), ``udpin:HOST:PORT`` or
    ``udp:HOST:PORT`` (listen), ``udpout:HOST:PORT``, ``udpbcast:HOST:PORT``, or a serial device
    ``DEVICE[,BAUD]`` (``/dev/ttyACM0,921600``, ``COM3,57600``). With ``check_device`` a serial
    device must exist.

    Raises
    ------
    ParameterError
        One line saying what is wrong and what is expected (an unknown prefix, a missing host,
        a port that is not 1-65535, a baud rate that is not a positive integer, a device that
        does not exist).
    """
    if not isinstance(text, str) or not text.strip():
        raise ParameterError(f"connection must be a MAVLink connection string ({_EXPECTED}), got {text!r}")
    text = text.strip()
    head, sep, rest = text.partition(":")
    if sep and head.lower() in _NETWORK_KINDS:
        kind = _NETWORK_KINDS[head.lower()]
        host, sep2, port_text = rest.rpartition(":")
        if not sep2 or not host:
            raise ParameterError(f"connection {text!r}: expected {head}:HOST:PORT (e.g. {head}:127.0.0.1:5760)")
        if not re.fullmatch(r"\d{1,5}", port_text) or not 1 <= int(port_text) <= 65535:
            raise ParameterError(f"connection {text!r}: the port must be a number in 1-65535, got {port_text!r}")
        if ":" in host or not re.fullmatch(r"[A-Za-z0-9._-]+", host):
            raise ParameterError(f"connection {text!r}: {host!r} is not a host name or IPv4 address")
        return Connection(kind, host=host, port=int(port_text))
    serial_like = text.startswith(("/", ".")) or re.fullmatch(r"(?i)com\d+(,.*)?", text) is not None
    if not serial_like:
        why = f"unknown kind {head!r}" if sep else "not a device path"
        raise ParameterError(f"connection {text!r} is not a MAVLink connection string ({why}); expected {_EXPECTED}")
    device, sep, baud_text = text.partition(",")
    baud = 115200
    if sep:
        if not re.fullmatch(r"\d+", baud_text.strip()) or int(baud_text) <= 0:
            raise ParameterError(f"connection {text!r}: the baud rate after the comma must be a positive integer, "
                                 f"got {baud_text!r}")
        baud = int(baud_text)
    if check_device and device.startswith(("/", ".")) and not os.path.exists(device):
        raise ParameterError(f"serial device {device} does not exist (is the vehicle plugged in? "
                             "ls /dev/ttyACM* /dev/ttyUSB* lists what is there)")
    return Connection("serial", device=device, baud=baud)


#: The logger of the vehicle link (docs/flight.md names it).
_log = logging.getLogger("rangedock.vehicle.link")


def _pymavlink_print(*args: object, **_: object) -> None:
    """What pymavlink's connection code prints ("Connection refused sleeping", "EOF on TCP
    socket"), as a debug record: never on stdout, which may carry a JSON document."""
    _log.debug("pymavlink: %s", " ".join(str(a) for a in args))


def import_mavutil() -> Any:
    """pymavlink's ``mavutil`` in MAVLink 2 mode (its prints sent to the debug log, see the
    module docstring), or an ImportError naming the extra."""
    os.environ["MAVLINK20"] = "1"
    try:
        from pymavlink import mavutil
    except ImportError as exc:  # pragma: no cover - the extra is installed in CI
        raise ImportError(
            f"the MAVLink vehicle link needs pymavlink: pip install 'rangedock[mavlink]' ({exc})"
        ) from None
    # mavutil's functions look ``print`` up in their module first: this quiets them alone
    mavutil.print = _pymavlink_print  # type: ignore[attr-defined]
    return mavutil


def open_connection(connection: str, timeout: float, source_system: int, source_component: int) -> Any:
    """A pymavlink connection (ardupilotmega dialect, MAVLink 2), retried until ``timeout`` wall
    seconds pass (a serial device that will not open is not retried); :class:`LinkError` naming it."""
    mavutil = import_mavutil()
    deadline = time.monotonic() + timeout
    serial = parse_connection(connection).kind == "serial"
    while True:
        try:
            # retries=0: one attempt per call (pymavlink's own retries sleep a second and
            # print); this loop retries until the timeout
            return mavutil.mavlink_connection(
                connection, source_system=source_system, source_component=source_component,
                dialect="ardupilotmega", autoreconnect=False, retries=0,
            )
        except ImportError as exc:
            raise ImportError(f"a serial connection needs pyserial: pip install 'rangedock[mavlink]' ({exc})") \
                from None
        except (OSError, ConnectionError) as exc:
            if serial or time.monotonic() > deadline:  # a device that will not open does not improve
                raise LinkError(f"cannot connect to {connection!r}: {exc}") from None
            time.sleep(0.1)
