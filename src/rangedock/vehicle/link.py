"""The MAVLink vehicle link, and the pure pieces that make a flight the same at any simulator speed-up.

:class:`MavlinkLink` implements the link contract (:mod:`rangedock.vehicle.contract`: the
:class:`~rangedock.vehicle.contract.VehicleLink` the on-board loop talks to and the
:class:`~rangedock.vehicle.contract.MessageLink` an autopilot and the bus's range sources take)
over pymavlink (MAVLink 2; any pymavlink connection string: ``tcp:HOST:PORT``,
``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``, ``/dev/ttyACM0,921600``, checked before anything
is opened by :func:`~rangedock.vehicle.connection.parse_connection`: a typo is one clear error,
not pymavlink's guess at what it meant).

Each message of the autopilot is handled by the entry of a table (message type -> handler:
:attr:`MavlinkLink.HANDLERS`), messages of other senders go to the listeners only, and what the
parser dropped is sorted by :class:`FrameCounts`: :attr:`~rangedock.vehicle.contract.LinkStats.bad_bytes`
counts corrupted bytes only (frames whose checksum, length or flags fail, and bytes between
frames that are not text); the autopilot's console text between frames (ArduPilot prints its
boot banner and "Init Gyro**" on SERIAL0, which is SITL's first TCP port and a flight
controller's USB port) is :attr:`~rangedock.vehicle.contract.LinkStats.console_bytes`, and
well-framed messages of ids the ardupilotmega dialect does not define are
:attr:`~rangedock.vehicle.contract.LinkStats.unknown_messages`. A clean link reports 0 bad bytes.

The pure pieces: :class:`ControlClock` (the control periods on the vehicle's clock) and
:class:`Odometer` (displacements from positions).

pymavlink is optional (``pip install rangedock[mavlink]``); it is imported when a
:class:`MavlinkLink` is opened (:func:`~rangedock.vehicle.connection.import_mavutil`, which sends
pymavlink's prints to the ``rangedock.vehicle.link`` logger at DEBUG level, never to stdout).
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import LinkError, ParameterError
from .connection import import_mavutil, open_connection, parse_connection
from .contract import DEFAULT_HEARTBEAT_TIMEOUT, LinkStats, MessageLink, Sample
from .frames import body_to_ned
from .linkquality import RoundTrips, SequenceLoss, measured
from .signing import SigningKey
from .signing import enable as enable_signing
from .truth import SimTruth

__all__ = ["MavlinkLink", "ControlClock", "Odometer", "FrameCounts", "VELOCITY_TYPE_MASK",
           "SETPOINT_TYPE_MASKS"]

#: SET_POSITION_TARGET_LOCAL_NED type_mask that keeps only the velocity (bits 0-2 position,
#: 6-8 acceleration, 10 yaw, 11 yaw rate set: ignored).
VELOCITY_TYPE_MASK = 0x0DC7
#: The type_mask of a setpoint by (altitude given, acceleration given): the velocity alone; with
#: the horizontal acceleration (0x0C07); with the altitude z kept, x and y ignored (0x0DC3: PX4
#: holds z with its own altitude controller, the vertical velocity its feed-forward); with both
#: (0x0C03).
SETPOINT_TYPE_MASKS: dict[tuple[bool, bool], int] = {
    (False, False): VELOCITY_TYPE_MASK, (False, True): 0x0C07, (True, False): 0x0DC3, (True, True): 0x0C03,
}

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_FRD = 12
MSG_LOCAL_POSITION_NED = 32
MSG_ODOMETRY = 331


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


class FrameCounts:
    """What the parser handed over, sorted into messages, console text and corruption (the link's
    :class:`~rangedock.vehicle.contract.LinkStats` but the commands)."""

    def __init__(self) -> None:
        self.messages = 0
        self.bad_bytes = 0
        self.bad_messages = 0
        self.console_bytes = 0
        self.unknown_messages = 0
        #: messages refused by MAVLink 2 signing: "unsigned", "bad signature" (wrong key, or a replay)
        self.signature_rejections: dict[str, int] = {}
        self._text_run = False  # the last bytes between frames were text: a lone "*" or newline continues it

    def sort(self, msg: Any, clock_known: bool) -> Any | None:
        """``msg`` when it is a message to handle, else None (counted)."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if str(getattr(msg, "reason", "")) == "Invalid signature":
                data = bytes(getattr(msg, "data", b""))
                why = "bad signature" if len(data) > 2 and data[0] == 0xFD and data[2] & 0x01 else "unsigned"
                self.signature_rejections[why] = self.signature_rejections.get(why, 0) + 1
                return None
            self._count_bad(msg, clock_known)
            return None
        if kind.startswith("UNKNOWN"):
            self.unknown_messages += 1
            return None
        self.messages += 1
        return msg

    def _count_bad(self, msg: Any, clock_known: bool) -> None:
        """Console text between frames (printable ASCII; ArduPilot prints its boot banner on the
        port it shares with MAVLink, a few bytes at a time between the first frames), or
        corruption. pymavlink hands bytes between frames over in pieces ("Bad prefix", up to 8
        bytes each): a piece is text when it is printable and either four bytes or more, or the
        rest of a line of text not yet ended (the progress stars of "Init Gyro**" come one at a
        time between frames), or any printable piece before the first message with a vehicle
        time (the banner's "0 " between the very first frames); random bytes seldom are either."""
        data = bytes(getattr(msg, "data", b""))
        if str(getattr(msg, "reason", "")) == "Bad prefix" and _is_console_text(data) \
                and (len(data) >= 4 or self._text_run or not clock_known):
            self.console_bytes += len(data)
            self._text_run = not data.endswith(b"\n")
            return
        self._text_run = False
        self.bad_bytes += len(data) or 1
        self.bad_messages += 1


def _is_console_text(data: bytes) -> bool:
    """Whether bytes between frames are console text (printable ASCII, tabs, line ends)."""
    return bool(data) and all(32 <= b < 127 or b in (9, 10, 13) for b in data)


class MavlinkLink(MessageLink):
    """The link contract (:class:`~rangedock.vehicle.contract.MessageLink`) over pymavlink, MAVLink 2.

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
    The contract's (:class:`~rangedock.vehicle.contract.MessageLink`: ``target_system``,
    ``heartbeat``, ``statustexts`` (the last 200), ``acks``, ``origin``, ...), and:

    distance_sensors : dict
        Latest DISTANCE_SENSOR by sensor id, **from any sender and orientation** (the autopilot's
        own rangefinder included; :class:`~rangedock.vehicle.sources.MavlinkRange` is what
        selects the UWB range): (the vehicle's time when it arrived [s], distance [m]; nan when
        the sensor says it is out of its range). The arrival is timed on the
        autopilot's clock, not by the message's own ``time_boot_ms``: a UWB bridge stamps its
        messages with its own boot time.
    odometry_rejections : dict of str to int
        ODOMETRY messages not used, by reason ("wrong frame", "wrong child frame").
    truth : SimTruth
        The simulator's truth (SIM_STATE, HIL_STATE_QUATERNION), for scoring only.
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
        signing_key: SigningKey | str | os.PathLike[str] | None = None,
    ) -> None:
        parse_connection(connection)
        if odometry not in ("local_position", "odometry"):
            raise ParameterError(f"odometry must be 'local_position' or 'odometry', got {odometry!r}")
        self.heartbeat_timeout = check.real(heartbeat_timeout, "heartbeat_timeout [s]", minimum=0.0, strict=True)
        connect_timeout = check.real(connect_timeout, "connect_timeout [s]", minimum=0.0, strict=True)
        self.connection = connection
        self._odometry_kind = odometry
        self.mavlink = import_mavutil().mavlink  # the dialect: its enums
        key = signing_key if signing_key is None or isinstance(signing_key, SigningKey) else \
            SigningKey.from_file(signing_key)
        self._conn = open_connection(connection, connect_timeout, source_system, source_component)
        self._conn.mav.robust_parsing = True
        #: whether our messages are signed (:mod:`~rangedock.vehicle.signing`)
        self.signing = False
        if key is not None:
            self.enable_signing(key)
        self.statustexts: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.acks: dict[int, int] = {}
        self.distance_sensors: dict[int, tuple[float, float]] = {}
        #: the simulator's truth, where there is one (:class:`~rangedock.vehicle.truth.SimTruth`)
        self.truth = SimTruth()
        self.odometry_rejections: dict[str, int] = {}
        self.frames = FrameCounts()
        self._time = math.nan
        self._last_heartbeat_wall = -math.inf
        self._last_own_heartbeat = -math.inf
        self._pos: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self._fresh = False
        self._commands = 0
        self._listeners: list[Callable[[Any], None]] = []
        self.sequence = SequenceLoss()
        self.round_trips = RoundTrips()
        #: whether the autopilot's latest heartbeat came signed (MAVLink 2 signing on the vehicle)
        self.vehicle_signs = False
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
    def _wait_first_heartbeat(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self._recv(0.2)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT" and msg.autopilot != self.mavlink.MAV_AUTOPILOT_INVALID:
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
                self._handle(msg)
                return
        self.close()
        got = ", ".join(f"{n} {kind}" for kind, n in sorted(self.frames.signature_rejections.items()))
        why = f"; {got} messages refused by MAVLink 2 signing: does the vehicle have this key?" if got else ""
        raise LinkError(f"no autopilot heartbeat on {self.connection!r} within {timeout:g} s{why}")

    def close(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            try:
                conn.close()
            except OSError:  # pragma: no cover - already gone
                pass
            self._conn = None

    def enable_signing(self, key: SigningKey) -> None:
        """Sign our messages with ``key`` from now on and refuse unsigned or badly signed ones
        (:func:`rangedock.vehicle.signing.enable`)."""
        if self._conn is None:
            raise LinkError(f"the link to {self.connection!r} is closed")
        enable_signing(self._conn, key)
        self.signing = True

    # -- receiving ----------------------------------------------------------------------
    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every message received (a range source reading
        DISTANCE_SENSOR, a test watching)."""
        self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[Any], None]) -> None:
        if callback in self._listeners:
            self._listeners.remove(callback)

    def _recv(self, timeout: float) -> Any:
        if self._conn is None:
            raise LinkError(f"the link to {self.connection!r} is closed")
        try:
            msg = self._conn.recv_match(blocking=timeout > 0, timeout=timeout if timeout > 0 else None)
        except (OSError, ConnectionError) as exc:
            raise LinkError(f"the link to {self.connection!r} failed: {exc}") from None
        except Exception:  # noqa: BLE001 - corrupted bytes must never crash the flight
            self.frames.bad_messages += 1
            return None
        if msg is None:
            return None
        msg = self.frames.sort(msg, math.isfinite(self._time))
        if msg is not None:
            self.sequence.update((msg.get_srcSystem(), msg.get_srcComponent()), msg.get_seq())
        return msg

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
        ts1 = self.round_trips.request(self._time)  # TIMESYNC once a vehicle second: the round trip
        if ts1 is not None:
            self._send(lambda mav: mav.timesync_send(0, ts1))
        return n

    def _handle(self, msg: Any) -> None:
        """The message's entry of :attr:`HANDLERS` when it comes from the autopilot (its
        ``time_boot_ms`` the vehicle's clock), then the listeners. DISTANCE_SENSOR is kept from
        any sender, timed at its arrival: a range source picks the sender it trusts."""
        kind = msg.get_type()
        if kind == "DISTANCE_SENSOR":
            self._on_distance_sensor(msg)
        elif msg.get_srcSystem() == self.target_system:
            t_ms = getattr(msg, "time_boot_ms", None)
            if t_ms is not None:
                self._time = t_ms / 1000.0
            handler = self.HANDLERS.get(kind)
            if handler is not None:
                handler(self, msg)
        for cb in self._listeners:
            cb(msg)

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.get_srcComponent() == self.target_component:
            self.heartbeat = msg
            self._last_heartbeat_wall = time.monotonic()
            buf = msg.get_msgbuf()  # signed whether or not we can check it: MAVLink 2's incompat flag
            self.vehicle_signs = len(buf) > 2 and buf[0] == 0xFD and bool(buf[2] & 0x01)

    def _on_timesync(self, msg: Any) -> None:
        if msg.get_srcComponent() == self.target_component:
            self.round_trips.answer(int(msg.tc1), int(msg.ts1))

    def _on_local_position(self, msg: Any) -> None:
        if self._odometry_kind == "local_position":
            self._pos = (msg.time_boot_ms / 1000.0, np.array([msg.x, msg.y, msg.z]), np.array([msg.vx, msg.vy, msg.vz]))
            self._fresh = True

    def _on_odometry(self, msg: Any) -> None:
        if self._odometry_kind != "odometry":
            return
        self._time = msg.time_usec / 1e6
        velocity = self._odometry_velocity(msg)
        if velocity is not None:
            self._pos = (msg.time_usec / 1e6, np.array([msg.x, msg.y, msg.z]), velocity)
            self._fresh = True

    def _on_sim_state(self, msg: Any) -> None:  # ArduPilot SITL's truth
        lat = getattr(msg, "lat_int", 0) or msg.lat * 1e7
        lon = getattr(msg, "lon_int", 0) or msg.lon * 1e7
        self.truth.set(lat, lon, msg.alt, np.array([msg.vn, msg.ve, msg.vd]))

    def _on_hil_state(self, msg: Any) -> None:  # PX4 SIH's truth (HIL_STATE_QUATERNION, when asked for)
        self.truth.set(msg.lat, msg.lon, msg.alt / 1000.0, np.array([msg.vx, msg.vy, msg.vz]) / 100.0)

    def _on_origin(self, msg: Any) -> None:
        self.origin = (float(msg.latitude), float(msg.longitude), msg.altitude / 1000.0)

    def _on_global_position(self, msg: Any) -> None:
        self.global_altitude = msg.alt / 1000.0

    def _on_extended_sys_state(self, msg: Any) -> None:
        self.landed_state = int(msg.landed_state)

    def _on_statustext(self, msg: Any) -> None:
        self.statustexts.append((self._time, int(msg.severity), str(msg.text)))

    def _on_command_ack(self, msg: Any) -> None:
        self.acks[int(msg.command)] = int(msg.result)

    def _on_distance_sensor(self, msg: Any) -> None:
        cm = msg.current_distance
        ok = msg.min_distance <= cm <= msg.max_distance or msg.max_distance <= msg.min_distance
        self.distance_sensors[int(msg.id)] = (self._time, cm / 100.0 if ok else math.nan)

    #: MAVLink message type -> what is done with it when it comes from the autopilot (the
    #: functions above); every message, from any sender, then goes to the listeners.
    HANDLERS: ClassVar[dict[str, Callable[[MavlinkLink, Any], None]]] = {
        "HEARTBEAT": _on_heartbeat,
        "LOCAL_POSITION_NED": _on_local_position,
        "ODOMETRY": _on_odometry,
        "SIM_STATE": _on_sim_state,
        "HIL_STATE_QUATERNION": _on_hil_state,
        "GPS_GLOBAL_ORIGIN": _on_origin,
        "GLOBAL_POSITION_INT": _on_global_position,
        "EXTENDED_SYS_STATE": _on_extended_sys_state,
        "STATUSTEXT": _on_statustext,
        "COMMAND_ACK": _on_command_ack,
        "TIMESYNC": _on_timesync,
    }

    def _odometry_velocity(self, msg: Any) -> NDArray[np.float64] | None:
        """ODOMETRY's velocity in NED, or None (counted) when its frames are not usable."""
        if int(msg.frame_id) != MAV_FRAME_LOCAL_NED:
            self._reject_odometry("wrong frame")
            return None
        child = int(msg.child_frame_id)
        v = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        if child == MAV_FRAME_BODY_FRD:
            return body_to_ned(msg.q, v)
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

    # -- the loop's part ----------------------------------------------------------------
    @property
    def vehicle_time(self) -> float:
        return self._time

    def heartbeat_age(self) -> float:
        return time.monotonic() - self._last_heartbeat_wall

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

    def link_quality(self) -> dict[str, Any]:
        """The link's loss and latency as measured (:func:`~rangedock.vehicle.linkquality.measured`)."""
        return measured(self)

    @property
    def stats(self) -> LinkStats:
        f = self.frames
        return LinkStats(f.messages, f.bad_bytes, f.bad_messages, self._commands, f.console_bytes, f.unknown_messages)

    # -- the simulator's truth (scoring only) ---------------------------------------------
    def true_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The simulator's latest true position and velocity, local NED [m, m/s], or None
        (no SIM_STATE or HIL_STATE_QUATERNION, or no origin known yet)."""
        return self.truth.state(self.origin)

    def true_global(self) -> tuple[float, float, float] | None:
        """The simulator's latest true (lat_e7, lon_e7, alt_m), or None."""
        return self.truth.position()

    @property
    def truth_origin_altitude(self) -> float | None:
        """The altitude [m] the truth is put in the local frame about (None: the EKF origin's)."""
        return self.truth.origin_altitude

    def anchor_truth_height(self, seconds: float = 1.0, *, timeout: float = 10.0) -> float | None:
        """Put the simulator's truth at the EKF's height on the ground, over ``seconds`` of vehicle
        time; returns the shift [m] (None without truth). See :meth:`SimTruth.anchor_height`."""
        def ekf_height() -> tuple[float, float] | None:
            return None if self._pos is None else (self._pos[0], float(self._pos[1][2]))

        return self.truth.anchor_height(self, ekf_height, seconds, timeout=timeout)

    # -- sending ------------------------------------------------------------------------
    def _send(self, write: Callable[[Any], None]) -> None:
        if self._conn is None:
            raise LinkError(f"the link to {self.connection!r} is closed")
        try:
            write(self._conn.mav)
        except (OSError, ConnectionError) as exc:
            raise LinkError(f"cannot send on {self.connection!r}: {exc}") from None

    def send(self, write: Callable[[Any], None]) -> None:
        self._send(write)

    def send_setpoint(self, velocity_ned: NDArray[np.float64], *, altitude: float | None = None,
                      acceleration: NDArray[np.float64] | None = None) -> None:
        v = velocity_ned
        now = self.vehicle_time
        t_ms = 0 if not math.isfinite(now) else int(now * 1000.0)
        mask = SETPOINT_TYPE_MASKS[(altitude is not None, acceleration is not None)]
        z = 0.0 if altitude is None else float(altitude)
        ax, ay = (0.0, 0.0) if acceleration is None else (float(acceleration[0]), float(acceleration[1]))
        self.send(lambda mav: mav.set_position_target_local_ned_send(
            t_ms, self.target_system, self.target_component, MAV_FRAME_LOCAL_NED, mask,
            0.0, 0.0, z, float(v[0]), float(v[1]), float(v[2]), ax, ay, 0.0, 0.0, 0.0,
        ))
        self._commands += 1

