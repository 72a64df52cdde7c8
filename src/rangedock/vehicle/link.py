"""The vehicle link: what the on-board loop needs of a vehicle, and its MAVLink implementation.

The on-board loop (:func:`rangedock.vehicle.fly.fly`) talks to a vehicle only through
:class:`VehicleLink`:

* a **clock**: the vehicle's own time (:attr:`VehicleLink.vehicle_time`, from MAVLink's
  ``time_boot_ms``). The loop is paced by it, never by the wall clock, so a simulator running
  at 20x or 50x real time flies the same flight as at 1x (:class:`ControlClock`);
* **samples**: :meth:`VehicleLink.next_sample` waits for an odometry sample at or after a
  vehicle time and returns the freshest one received (never an older one with a newer one in
  hand: a loop that fell behind skips ticks rather than commanding on stale positions), a
  :class:`Sample` (the vehicle's own local NED position estimate,
  and the simulator's truth where there is one); the loop differences consecutive samples into
  the displacement over each control period (:class:`Odometer`);
* a **command**: :meth:`VehicleLink.send_velocity`, a velocity in the local NED frame [m/s];
* a **heartbeat watch**: :meth:`VehicleLink.next_sample` raises :class:`HeartbeatLost` when
  the vehicle's heartbeat has been missing for ``heartbeat_timeout`` seconds of wall time (with
  the link down there is no vehicle clock to count in);
* **counters**: :attr:`VehicleLink.stats` (:class:`LinkStats`): :attr:`~LinkStats.bad_bytes`
  counts corrupted bytes only (frames whose checksum, length or flags fail, and bytes between
  frames that are not text); the autopilot's console text between frames (ArduPilot prints its
  boot banner and "Init Gyro**" on SERIAL0, which is SITL's first TCP port and a flight
  controller's USB port) is :attr:`~LinkStats.console_bytes`, and well-framed messages of ids
  the ardupilotmega dialect does not define are :attr:`~LinkStats.unknown_messages`. A clean
  link reports 0 bad bytes.

A ROS or Crazyflie link would implement the same few members. :class:`MavlinkLink` implements
them over pymavlink (MAVLink 2; any pymavlink connection string: ``tcp:HOST:PORT``,
``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``, ``/dev/ttyACM0,921600``) and adds what the
autopilot-specific part (:class:`rangedock.vehicle.autopilot.Autopilot`) needs: COMMAND_LONG
with its COMMAND_ACK, STATUSTEXT, message intervals, the heartbeat's mode. The connection string
is checked before anything is opened (:func:`parse_connection`): a typo is one clear error, not
pymavlink's guess at what it meant.

pymavlink is optional (``pip install rangedock[mavlink]``); it is imported when a
:class:`MavlinkLink` is opened. Importing it sets ``MAVLINK20=1`` in the process environment
(pymavlink's switch for MAVLink 2), which is what ArduPilot and PX4 speak, and sends what
pymavlink's connection code prints ("Connection refused sleeping", "EOF on TCP socket") to the
``rangedock.vehicle.link`` logger at DEBUG level instead of stdout, which may carry JSON.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import LinkError, ParameterError

__all__ = [
    "VehicleLink",
    "MavlinkLink",
    "Sample",
    "ControlClock",
    "Odometer",
    "HeartbeatLost",
    "LinkStats",
    "Connection",
    "parse_connection",
    "import_mavutil",
    "ned_from_global",
    "VELOCITY_TYPE_MASK",
    "DEFAULT_HEARTBEAT_TIMEOUT",
]

#: SET_POSITION_TARGET_LOCAL_NED type_mask that keeps only the velocity (bits 0-2 position,
#: 6-8 acceleration, 10 yaw, 11 yaw rate set: ignored).
VELOCITY_TYPE_MASK = 0x0DC7

#: Wall seconds without a heartbeat after which the link counts as lost.
DEFAULT_HEARTBEAT_TIMEOUT = 3.0

#: Metres per 1e-7 degree of latitude, as ArduPilot's Location class (and its EKF) uses.
_LOCATION_SCALE = 0.011131884502145034

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_FRD = 12
MSG_LOCAL_POSITION_NED = 32
MSG_ODOMETRY = 331
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512


class HeartbeatLost(LinkError):
    """The vehicle's heartbeat has been missing for longer than the link's heartbeat timeout."""


class Sample(NamedTuple):
    """One odometry sample of the vehicle.

    Attributes
    ----------
    t : float
        Vehicle time of the sample [s] (``time_boot_ms`` / 1000).
    position : ndarray, shape (3,)
        The vehicle's own estimate of its position in the local NED frame [m] (ArduPilot's and
        PX4's EKF: LOCAL_POSITION_NED or ODOMETRY). Without GPS this is dead reckoning, drift
        included.
    velocity : ndarray, shape (3,)
        Its velocity estimate, local NED [m/s].
    true_position : ndarray, shape (3,), or None
        The simulator's true position in the same NED frame (SIM_STATE, converted about the
        EKF origin), None on a real vehicle. For scoring only: the loop never steers by it.
    true_velocity : ndarray, shape (3,), or None
        The simulator's true velocity, NED [m/s].
    """

    t: float
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    true_position: NDArray[np.float64] | None = None
    true_velocity: NDArray[np.float64] | None = None


class LinkStats(NamedTuple):
    """Counters of a link, for the flight report.

    Attributes
    ----------
    messages : int
        Messages decoded (checksum good, id known).
    bad_bytes : int
        Corrupted bytes dropped: frames that fail their checksum, length or flags, and bytes
        between frames that are not text. A clean link (SITL on loopback) reports 0.
    bad_messages : int
        Pieces of corruption dropped (one per bad frame or run of garbage).
    commands_sent : int
        Velocity commands sent.
    console_bytes : int
        Printable text between frames: the autopilot's console on a port it shares with
        MAVLink (ArduPilot's boot banner and "Init Gyro**" on SERIAL0, some 160 bytes at SITL's
        start). Not corruption.
    unknown_messages : int
        Well-framed messages of ids the ardupilotmega dialect does not define (another
        dialect's, or newer, messages: PX4 sends some). Their checksum cannot be checked without
        their definition, so a piece of corruption that happens to look like such a frame is
        counted here too.
    """

    messages: int
    bad_bytes: int
    bad_messages: int
    commands_sent: int
    console_bytes: int = 0
    unknown_messages: int = 0


# -- pure pieces ------------------------------------------------------------------------------
class ControlClock:
    """The control periods on the vehicle's clock: tick k is due at ``start + k * period``.

    Pacing by the vehicle's time rather than the wall clock makes the flight independent of the
    simulator's speed-up; ticks are placed on the nominal grid (``start + k T``), so a late
    sample does not push every later period back.

    Parameters
    ----------
    period : float
        T [s].
    start : float
        Vehicle time of tick 0 [s].
    tolerance : float
        A sample this much before a tick's time still counts for it [s] (default 1 ms: the
        vehicle's clock has millisecond steps).
    """

    def __init__(self, period: float, start: float, *, tolerance: float = 1e-3) -> None:
        self.period = check.real(period, "period [s]", minimum=0.0, strict=True)
        self.start = check.real(start, "start [s]")
        self.tolerance = check.real(tolerance, "tolerance [s]", minimum=0.0)
        self.k = 0

    @property
    def next_time(self) -> float:
        """Vehicle time at which the next tick (number :attr:`k`) is due [s]."""
        return self.start + self.k * self.period

    def due(self, t: float) -> bool:
        """Whether a sample at vehicle time ``t`` [s] is at or after the next tick."""
        return t >= self.next_time - self.tolerance

    def advance(self, t: float) -> int:
        """Take the tick a sample at ``t`` serves; returns how many ticks were skipped (a sample
        more than one period late serves the latest tick it is past, and the ones before it
        are counted as missed)."""
        if not self.due(t):
            raise ParameterError(f"no tick is due at t = {t:.6g} s (next at {self.next_time:.6g} s)")
        late = int(math.floor((t - self.next_time + self.tolerance) / self.period))
        self.k += late + 1
        return late


class Odometer:
    """Displacements over the control periods from positions, the odometry the navigator gets.

    ``update(position)`` returns the move since the previous call, shape (3,) [m] (zeros on
    the first call); a non-finite position gives a nan displacement (the navigator then dead
    reckons with its command) and the next finite one is differenced against the last finite.
    """

    def __init__(self) -> None:
        self._last: NDArray[np.float64] | None = None

    def reset(self) -> None:
        self._last = None

    def update(self, position: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(position, dtype=float).reshape(-1)
        if p.shape != (3,):
            raise ParameterError(f"position must have shape (3,) [m], got {p.shape}")
        if not np.all(np.isfinite(p)):
            return np.full(3, math.nan)
        if self._last is None:
            self._last = p.copy()
            return np.zeros(3)
        d = p - self._last
        self._last = p.copy()
        return d


def ned_from_global(
    lat_e7: float, lon_e7: float, alt_m: float, origin: tuple[float, float, float]
) -> NDArray[np.float64]:
    """North, east, down [m] of a point (latitude, longitude in 1e-7 degree, altitude [m]) about
    ``origin`` (same units), by ArduPilot's flat-earth scaling (exact to millimetres over the
    hundreds of metres of a docking flight)."""
    lat0, lon0, alt0 = origin
    north = (lat_e7 - lat0) * _LOCATION_SCALE
    scale = max(math.cos(math.radians(lat0 * 1e-7)), 0.01)
    east = (lon_e7 - lon0) * _LOCATION_SCALE * scale
    return np.array([north, east, -(alt_m - alt0)])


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


_log = logging.getLogger(__name__)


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


def _is_console_text(data: bytes) -> bool:
    """Whether bytes between frames are console text (printable ASCII, tabs, line ends)."""
    return bool(data) and all(32 <= b < 127 or b in (9, 10, 13) for b in data)


def _body_to_ned(q: Sequence[float], v: ArrayLike) -> NDArray[np.float64]:
    """``v`` (body FRD axes) in NED axes, by the attitude quaternion ``q`` = (w, x, y, z) that
    rotates NED into the body (ODOMETRY's ``q``)."""
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0:
        return np.full(3, math.nan)
    w, x, y, z = w / n, x / n, y / n, z / n
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return r @ np.asarray(v, dtype=float)


# -- the interface ----------------------------------------------------------------------------
class VehicleLink(ABC):
    """What the on-board loop needs of a vehicle (see the module docstring)."""

    #: Wall seconds without a heartbeat after which :meth:`next_sample` raises HeartbeatLost.
    heartbeat_timeout: float = DEFAULT_HEARTBEAT_TIMEOUT

    @property
    @abstractmethod
    def vehicle_time(self) -> float:
        """The latest vehicle time seen [s] (nan before the first timed message)."""

    @abstractmethod
    def next_sample(self, not_before: float, *, timeout: float = 10.0) -> Sample:
        """Wait for an odometry sample with vehicle time >= ``not_before`` [s] and return the
        freshest one received (every message already waiting is handled first).

        Raises :class:`HeartbeatLost` if the heartbeat stops meanwhile, :class:`LinkError` if
        no such sample comes within ``timeout`` wall seconds.
        """

    @abstractmethod
    def send_velocity(self, velocity_ned: ArrayLike) -> None:
        """Command a velocity, local NED frame [m/s], shape (3,)."""

    @abstractmethod
    def heartbeat_age(self) -> float:
        """Wall seconds since the last heartbeat of the vehicle."""

    @property
    @abstractmethod
    def stats(self) -> LinkStats:
        """Message, corruption and command counters."""

    @property
    def bad_bytes(self) -> int:
        """Corrupted bytes the parser dropped so far."""
        return self.stats.bad_bytes

    def close(self) -> None:  # noqa: B027 - optional
        """Release the connection."""

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- MAVLink ----------------------------------------------------------------------------------
class MavlinkLink(VehicleLink):
    """A :class:`VehicleLink` over pymavlink, MAVLink 2.

    Opening it connects, waits for the autopilot's heartbeat (the first HEARTBEAT whose
    component is an autopilot, ``autopilot`` != MAV_AUTOPILOT_INVALID) and records its system
    and component ids, which every command targets.

    Parameters
    ----------
    connection : str
        A pymavlink connection string (``tcp:127.0.0.1:5760``, ``udpin:0.0.0.0:14550``, a
        serial device ``/dev/ttyUSB0,57600``).
    heartbeat_timeout : float
        Wall seconds without a heartbeat after which the link is lost (default 3 s).
    connect_timeout : float
        Wall seconds to wait for the connection and the first heartbeat (default 30 s).
    source_system, source_component : int
        Our ids (default 255, 191: MAV_COMP_ID_ONBOARD_COMPUTER).
    odometry : {"local_position", "odometry"}
        Where samples come from: LOCAL_POSITION_NED (default; ArduPilot and PX4 both send it)
        or ODOMETRY (PX4 streams it; ArduCopter 4.6 refuses to). An ODOMETRY sample is used only
        with ``frame_id`` MAV_FRAME_LOCAL_NED (1), the frame the velocity commands are sent in
        (a LOCAL_FRD or FLU position is rotated against them), and with ``child_frame_id``
        MAV_FRAME_LOCAL_NED (1: PX4 v1.16 sends 1, 1), MAV_FRAME_BODY_NED (8), or
        MAV_FRAME_BODY_FRD (12: the velocity is rotated into NED by the message's quaternion, as
        a VIO system may send it); any other is rejected and counted by reason in
        :attr:`odometry_rejections`.

    Attributes
    ----------
    target_system, target_component : int
        The autopilot's ids (from its heartbeat).
    heartbeat : message
        The latest autopilot HEARTBEAT (``custom_mode``, ``base_mode``, ``autopilot``...).
    statustexts : deque of (vehicle time, severity, text)
        The last 200 STATUSTEXT messages.
    acks : dict
        Latest COMMAND_ACK result by command id.
    distance_sensors : dict
        Latest DISTANCE_SENSOR by sensor id, **from any sender and orientation** (the autopilot's
        own rangefinder included; :class:`~rangedock.vehicle.sources.MavlinkRange` is what
        selects the UWB range): (the vehicle's time when it arrived [s], distance [m]; nan when
        the sensor says it is out of its range). The arrival is timed on the
        autopilot's clock, not by the message's own ``time_boot_ms``: a UWB bridge stamps its
        messages with its own boot time.
    origin : (lat_e7, lon_e7, alt_m) or None
        The EKF origin (GPS_GLOBAL_ORIGIN), needed to put SIM_STATE in the local frame.
    odometry_rejections : dict of str to int
        ODOMETRY messages not used, by reason ("wrong frame", "wrong child frame").
    landed_state : int or None
        The latest EXTENDED_SYS_STATE ``landed_state`` (MAV_LANDED_STATE: 1 on the ground, 2 in
        the air, 3 taking off, 4 landing), None before one arrived.
    """

    def __init__(
        self,
        connection: str,
        *,
        heartbeat_timeout: float = DEFAULT_HEARTBEAT_TIMEOUT,
        connect_timeout: float = 30.0,
        source_system: int = 255,
        source_component: int = 191,
        odometry: str = "local_position",
    ) -> None:
        parse_connection(connection)
        if odometry not in ("local_position", "odometry"):
            raise ParameterError(f"odometry must be 'local_position' or 'odometry', got {odometry!r}")
        self.heartbeat_timeout = check.real(heartbeat_timeout, "heartbeat_timeout [s]", minimum=0.0, strict=True)
        connect_timeout = check.real(connect_timeout, "connect_timeout [s]", minimum=0.0, strict=True)
        self.connection = connection
        self._odometry_kind = odometry
        mavutil = import_mavutil()
        self._mavutil = mavutil
        self.mavlink = mavutil.mavlink
        self._conn = self._open(mavutil, connection, connect_timeout, source_system, source_component)
        self._conn.mav.robust_parsing = True
        self.target_system = 1
        self.target_component = 1
        self.heartbeat: Any = None
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.acks: dict[int, int] = {}
        self.distance_sensors: dict[int, tuple[float, float]] = {}
        self.origin: tuple[float, float, float] | None = None
        #: The altitude [m] the simulator's truth is put in the local frame about, when it is not
        #: the EKF origin's (None: the origin's). See :meth:`anchor_truth_height`.
        self.truth_origin_altitude: float | None = None
        self.global_altitude: float = math.nan
        self._time = math.nan
        self._last_heartbeat_wall = -math.inf
        self._last_own_heartbeat = -math.inf
        self._pos: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self._fresh = False
        self._truth: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._truth_global: tuple[float, float, float, NDArray[np.float64]] | None = None
        self._messages = 0
        self._bad_bytes = 0
        self._bad_messages = 0
        self._console_bytes = 0
        self._unknown_messages = 0
        self._text_run = False  # the last bytes between frames were text: a lone "*" or newline continues it
        self.odometry_rejections: dict[str, int] = {}
        self.landed_state: int | None = None
        self._commands = 0
        self._listeners: list[Callable[[Any], None]] = []
        try:
            self._wait_first_heartbeat(connect_timeout)
        except BaseException:  # a Ctrl-C or SIGTERM while waiting too: the socket is not left open
            self.close()
            raise

    @property
    def odometry(self) -> str:
        """Where samples come from: "local_position" or "odometry"."""
        return self._odometry_kind

    @property
    def odometry_message_id(self) -> int:
        """The MAVLink message id of the odometry (32 LOCAL_POSITION_NED, 331 ODOMETRY), for the
        autopilot to ask for."""
        return MSG_ODOMETRY if self._odometry_kind == "odometry" else MSG_LOCAL_POSITION_NED

    # -- connection ---------------------------------------------------------------------
    @staticmethod
    def _open(mavutil: Any, connection: str, timeout: float, sysid: int, compid: int) -> Any:
        deadline = time.monotonic() + timeout
        serial = parse_connection(connection).kind == "serial"
        while True:
            try:
                # retries=0: one attempt per call (pymavlink's own retries sleep a second and
                # print); this loop retries until the timeout
                return mavutil.mavlink_connection(
                    connection, source_system=sysid, source_component=compid, dialect="ardupilotmega",
                    autoreconnect=False, retries=0,
                )
            except ImportError as exc:
                raise ImportError(f"a serial connection needs pyserial: pip install 'rangedock[mavlink]' ({exc})") \
                    from None
            except (OSError, ConnectionError) as exc:
                if serial or time.monotonic() > deadline:  # a device that will not open does not improve
                    raise LinkError(f"cannot connect to {connection!r}: {exc}") from None
                time.sleep(0.1)

    def _wait_first_heartbeat(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        invalid = self.mavlink.MAV_AUTOPILOT_INVALID
        while time.monotonic() < deadline:
            msg = self._recv(0.2)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT" and msg.autopilot != invalid:
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
                self._handle(msg)
                return
        self.close()
        raise LinkError(f"no autopilot heartbeat on {self.connection!r} within {timeout:g} s")

    def close(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            try:
                conn.close()
            except OSError:  # pragma: no cover - already gone
                pass
            self._conn = None

    # -- receiving ----------------------------------------------------------------------
    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every message received (a range source reading
        DISTANCE_SENSOR, a test watching)."""
        self._listeners.append(callback)

    def _recv(self, timeout: float) -> Any:
        if self._conn is None:
            raise LinkError(f"the link to {self.connection!r} is closed")
        try:
            msg = self._conn.recv_match(blocking=timeout > 0, timeout=timeout if timeout > 0 else None)
        except (OSError, ConnectionError) as exc:
            raise LinkError(f"the link to {self.connection!r} failed: {exc}") from None
        except Exception:  # noqa: BLE001 - corrupted bytes must never crash the flight
            self._bad_messages += 1
            return None
        if msg is None:
            return None
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._count_bad(msg)
            return None
        if kind.startswith("UNKNOWN"):
            self._unknown_messages += 1
            return None
        self._messages += 1
        return msg

    def _count_bad(self, msg: Any) -> None:
        """Sort what the parser dropped: console text between frames (printable ASCII; ArduPilot
        prints its boot banner on the port it shares with MAVLink, a few bytes at a time between
        the first frames), or corruption. pymavlink hands bytes between frames over in pieces
        ("Bad prefix", up to 8 bytes each): a piece is text when it is printable and either
        four bytes or more, or the rest of a line of text not yet ended (the progress stars of
        "Init Gyro**" come one at a time between frames), or any printable piece before the first
        message with a vehicle time (the banner's "0 " between the very first frames); random bytes
        seldom are either."""
        data = bytes(getattr(msg, "data", b""))
        if str(getattr(msg, "reason", "")) == "Bad prefix" and _is_console_text(data) \
                and (len(data) >= 4 or self._text_run or not math.isfinite(self._time)):
            self._console_bytes += len(data)
            self._text_run = not data.endswith(b"\n")
            return
        self._text_run = False
        self._bad_bytes += len(data) or 1
        self._bad_messages += 1

    def pump(self, timeout: float = 0.0, until: Callable[[], bool] | None = None, *, budget: float = 0.25) -> int:
        """Handle every message waiting (and wait up to ``timeout`` wall seconds for the first),
        or only until ``until()`` is true; returns how many were handled. Draining stops after
        ``budget`` wall seconds even if messages keep coming (a stream faster than we parse must
        not keep the caller from its heartbeat and deadline checks). Also sends our own heartbeat
        once a wall second."""
        n = 0
        stop_at = time.monotonic() + timeout + budget
        msg = self._recv(timeout)
        while msg is not None:
            self._handle(msg)
            n += 1
            if (until is not None and until()) or time.monotonic() > stop_at:
                break
            msg = self._recv(0.0)
        now = time.monotonic()
        if now - self._last_own_heartbeat >= 1.0:
            self._last_own_heartbeat = now
            self._send(lambda mav: mav.heartbeat_send(self.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                                      self.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        return n

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if src != self.target_system and kind != "DISTANCE_SENSOR":
            for cb in self._listeners:
                cb(msg)
            return
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is not None and kind != "DISTANCE_SENSOR":
            self._time = t_ms / 1000.0
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == self.target_component:
                self.heartbeat = msg
                self._last_heartbeat_wall = time.monotonic()
        elif kind == "LOCAL_POSITION_NED" and self._odometry_kind == "local_position":
            self._pos = (msg.time_boot_ms / 1000.0, np.array([msg.x, msg.y, msg.z]), np.array([msg.vx, msg.vy, msg.vz]))
            self._fresh = True
        elif kind == "ODOMETRY" and self._odometry_kind == "odometry":
            self._time = msg.time_usec / 1e6
            velocity = self._odometry_velocity(msg)
            if velocity is not None:
                self._pos = (msg.time_usec / 1e6, np.array([msg.x, msg.y, msg.z]), velocity)
                self._fresh = True
        elif kind == "SIM_STATE":
            lat = getattr(msg, "lat_int", 0) or msg.lat * 1e7
            lon = getattr(msg, "lon_int", 0) or msg.lon * 1e7
            self._truth_global = (float(lat), float(lon), float(msg.alt), np.array([msg.vn, msg.ve, msg.vd]))
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin = (float(msg.latitude), float(msg.longitude), msg.altitude / 1000.0)
        elif kind == "GLOBAL_POSITION_INT":
            self.global_altitude = msg.alt / 1000.0
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif kind == "STATUSTEXT":
            self.statustexts.append((self._time, int(msg.severity), str(msg.text)))
        elif kind == "COMMAND_ACK":
            self.acks[int(msg.command)] = int(msg.result)
        elif kind == "DISTANCE_SENSOR":
            cm = msg.current_distance
            ok = msg.min_distance <= cm <= msg.max_distance or msg.max_distance <= msg.min_distance
            self.distance_sensors[int(msg.id)] = (self._time, cm / 100.0 if ok else math.nan)
        for cb in self._listeners:
            cb(msg)

    def _odometry_velocity(self, msg: Any) -> NDArray[np.float64] | None:
        """ODOMETRY's velocity in NED, or None (counted) when its frames are not usable."""
        if int(msg.frame_id) != MAV_FRAME_LOCAL_NED:
            self._reject_odometry("wrong frame")
            return None
        child = int(msg.child_frame_id)
        v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        if child == MAV_FRAME_BODY_FRD:
            return _body_to_ned(msg.q, v)
        if child in (MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED):
            return v
        self._reject_odometry("wrong child frame")
        return None

    def _reject_odometry(self, reason: str) -> None:
        self.odometry_rejections[reason] = self.odometry_rejections.get(reason, 0) + 1

    def _no_sample_hint(self) -> str:
        if self._odometry_kind == "local_position":
            return "are LOCAL_POSITION_NED messages requested?"
        if self.odometry_rejections:
            got = ", ".join(f"{n} {why}" for why, n in sorted(self.odometry_rejections.items()))
            return (f"no usable ODOMETRY: rejected {got}; rangedock needs frame_id MAV_FRAME_LOCAL_NED (1) and "
                    "child_frame_id MAV_FRAME_BODY_FRD (12), MAV_FRAME_LOCAL_NED (1) or MAV_FRAME_BODY_NED (8)")
        return ("no ODOMETRY message arrived: does this vehicle stream ODOMETRY (ArduCopter does not: use "
                "local_position)?")

    # -- VehicleLink --------------------------------------------------------------------
    @property
    def vehicle_time(self) -> float:
        return self._time

    def heartbeat_age(self) -> float:
        return time.monotonic() - self._last_heartbeat_wall

    def check_heartbeat(self) -> None:
        """Raise :class:`HeartbeatLost` if the heartbeat is older than the timeout."""
        age = self.heartbeat_age()
        if age > self.heartbeat_timeout:
            raise HeartbeatLost(
                f"no heartbeat from the vehicle on {self.connection!r} for {age:.1f} s "
                f"(heartbeat timeout {self.heartbeat_timeout:g} s)"
            )

    def true_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The simulator's latest true position and velocity, local NED [m, m/s], or None
        (no SIM_STATE, or no origin known yet)."""
        if self._truth_global is None or self.origin is None:
            return None
        lat, lon, alt, vel = self._truth_global
        origin = self.origin if self.truth_origin_altitude is None else (*self.origin[:2], self.truth_origin_altitude)
        return ned_from_global(lat, lon, alt, origin), vel

    def anchor_truth_height(self, seconds: float = 1.0, *, timeout: float = 10.0) -> float | None:
        """Put the simulator's truth at the EKF's height: over ``seconds`` of vehicle time (on the
        ground, before take-off), the truth's local z is made to equal the EKF's on average by
        moving the altitude it is taken about (:attr:`truth_origin_altitude`); returns the shift
        [m] from the EKF origin's altitude, or None without truth (a real vehicle: after
        ``seconds`` of vehicle time). ``timeout`` [s of wall time] bounds the wait if the
        vehicle's clock stalls; a lost heartbeat raises :class:`LinkError`.

        Why: the EKF's local z is zero where its height reference reads zero (PX4 with the baro as
        reference: the take-off point), but the altitude of its origin (GPS_GLOBAL_ORIGIN) comes
        from one GPS sample, whose noise (half a metre in SIH) would otherwise offset the truth's
        heights (the simulated range's geometry and the scoring) from the vehicle's own for the
        whole flight. A landmark given in the local frame is then where the vehicle's own height
        estimate puts it relative to the take-off point, as it would be on a real vehicle.
        """
        if self.origin is None:
            return None
        self.truth_origin_altitude = None
        sums: list[float] = []
        self.pump(0.0)
        t0 = self.vehicle_time
        deadline = time.monotonic() + timeout
        last = math.nan
        # ``seconds`` of vehicle time (a real vehicle, with no truth, is done after it, with
        # None); ``timeout`` of wall time bounds the wait should the vehicle clock stall
        while time.monotonic() < deadline:
            self.check_heartbeat()
            self.pump(0.02)
            now = self.vehicle_time
            if not math.isfinite(t0):
                t0 = now
            elif math.isfinite(now) and now - t0 >= seconds:
                break
            truth = self.true_state()
            if truth is None or self._pos is None or self._pos[0] == last:
                continue
            last = self._pos[0]
            sums.append(float(self._pos[1][2] - truth[0][2]))
        if not sums:
            return None
        # truth z = -(alt - origin alt): raising the origin altitude by dz raises truth z by dz
        shift = float(np.mean(sums))
        self.truth_origin_altitude = self.origin[2] + shift
        return shift

    def true_global(self) -> tuple[float, float, float] | None:
        """The simulator's latest true (lat_e7, lon_e7, alt_m), or None."""
        return None if self._truth_global is None else self._truth_global[:3]

    def next_sample(self, not_before: float, *, timeout: float = 10.0) -> Sample:
        """Wait for a sample at or after ``not_before`` and return the **freshest** one: every
        message already waiting is handled first, so a loop that fell behind the vehicle (a
        loaded computer, a burst of delayed packets) commands on the newest position it has,
        never on an older one with a newer one already received (the ticks in between are missed,
        and :class:`ControlClock` counts them). With the link down nothing is waiting, nothing is
        fresh, and no sample (hence no command) comes until the heartbeat timeout."""
        deadline = time.monotonic() + timeout

        def ready() -> bool:
            return self._fresh and self._pos is not None and self._pos[0] >= not_before

        self.pump(0.0)
        while not ready():
            self._fresh = False
            self.check_heartbeat()
            if time.monotonic() > deadline:
                raise LinkError(
                    f"no position sample at or after vehicle time {not_before:.3f} s within {timeout:g} s "
                    f"(latest vehicle time {self._time:.3f} s); {self._no_sample_hint()}"
                )
            self.pump(0.05)  # the first message, then all that is waiting behind it
        self._fresh = False
        t, p, v = self._pos  # type: ignore[misc]
        truth = self.true_state()
        return Sample(t, p.copy(), v.copy(), None if truth is None else truth[0],
                      None if truth is None else truth[1])

    def send_velocity(self, velocity_ned: ArrayLike) -> None:
        v = np.asarray(velocity_ned, dtype=float).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ParameterError(f"velocity must be 3 finite numbers (NED) [m/s], got {velocity_ned!r}")
        t_ms = 0 if not math.isfinite(self._time) else int(self._time * 1000.0)
        self._send(lambda mav: mav.set_position_target_local_ned_send(
            t_ms, self.target_system, self.target_component, MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK,
            0.0, 0.0, 0.0, float(v[0]), float(v[1]), float(v[2]), 0.0, 0.0, 0.0, 0.0, 0.0,
        ))
        self._commands += 1

    @property
    def stats(self) -> LinkStats:
        return LinkStats(self._messages, self._bad_bytes, self._bad_messages, self._commands, self._console_bytes,
                         self._unknown_messages)

    # -- for the autopilot part ---------------------------------------------------------
    def _send(self, write: Callable[[Any], None]) -> None:
        if self._conn is None:
            raise LinkError(f"the link to {self.connection!r} is closed")
        try:
            write(self._conn.mav)
        except (OSError, ConnectionError) as exc:
            raise LinkError(f"cannot send on {self.connection!r}: {exc}") from None

    def send(self, write: Callable[[Any], None]) -> None:
        """Send a message: ``link.send(lambda mav: mav.X_send(...))`` (``mav`` is pymavlink's
        MAVLink object, already carrying our ids)."""
        self._send(write)

    def command_long(self, command: int, *params: float, timeout: float = 2.0, retries: int = 3,
                     wall_timeout: float = 5.0) -> int:
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the MAV_RESULT, or -1 when no
        acknowledgement came after ``retries`` sends.

        Each send waits ``timeout`` seconds of **vehicle** time (an autopilot answers within
        milliseconds of its own time; a wait in wall seconds would be 20 times longer for a
        simulator at 20x, long enough for everything the caller paces by vehicle time to run
        out), or ``wall_timeout`` wall seconds while the vehicle's clock is unknown or stalls.
        """
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(retries):
            self.acks.pop(command, None)
            self._send(lambda mav, a=attempt: mav.command_long_send(self.target_system, self.target_component,
                                                                    command, a, *p))
            t0 = self._time
            deadline = time.monotonic() + wall_timeout
            while time.monotonic() < deadline:
                self.pump(0.05)
                if command in self.acks:
                    return self.acks.pop(command)
                if not math.isfinite(t0):
                    t0 = self._time
                elif self._time - t0 >= timeout:
                    break
        return -1

    def request_interval(self, message_id: int, rate_hz: float) -> int:
        """Ask the vehicle to send a message at ``rate_hz`` of its own time (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us)

    def request_message(self, message_id: int) -> int:
        """Ask the vehicle to send one message now (MAV_CMD_REQUEST_MESSAGE)."""
        return self.command_long(MAV_CMD_REQUEST_MESSAGE, message_id)

    def wait_vehicle_time(self, seconds: float, *, timeout: float = 60.0) -> None:
        """Handle messages until ``seconds`` of vehicle time have passed (heartbeat watched)."""
        self.pump(0.05)
        t0 = self._time
        deadline = time.monotonic() + timeout
        while not (self._time >= t0 + seconds):
            self.check_heartbeat()
            if time.monotonic() > deadline:
                raise LinkError(f"vehicle time did not advance by {seconds:g} s within {timeout:g} s")
            self.pump(0.05)
            if not math.isfinite(t0):
                t0 = self._time
