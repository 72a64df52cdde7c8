"""The vehicle link contract: what the on-board loop, the autopilots and the range sources need of a vehicle.

Two levels, each an abstract class that a link implements:

:class:`VehicleLink`, what the on-board loop (:func:`rangedock.vehicle.fly.fly`) talks to:

* a **clock**: the vehicle's own time (:attr:`VehicleLink.vehicle_time`, from MAVLink's
  ``time_boot_ms``). The loop is paced by it, never by the wall clock, so a simulator running
  at 20x or 50x real time flies the same flight as at 1x
  (:class:`~rangedock.vehicle.link.ControlClock`);
* **samples**: :meth:`VehicleLink.next_sample` waits for an odometry sample at or after a
  vehicle time and returns the freshest one received (never an older one with a newer one in
  hand: a loop that fell behind skips ticks rather than commanding on stale positions), a
  :class:`Sample` (the vehicle's own local NED position estimate, and the simulator's truth
  where there is one); the loop differences consecutive samples into the displacement over each
  control period (:class:`~rangedock.vehicle.link.Odometer`);
* a **command**: :meth:`VehicleLink.send_velocity`, a velocity in the local NED frame [m/s];
* a **heartbeat watch**: :meth:`VehicleLink.next_sample` raises :class:`HeartbeatLost` when
  the vehicle's heartbeat has been missing for ``heartbeat_timeout`` seconds of wall time (with
  the link down there is no vehicle clock to count in);
* **counters**: :attr:`VehicleLink.stats` (:class:`LinkStats`).

A ROS or Crazyflie link would implement these few members.

:class:`MessageLink`, a :class:`VehicleLink` that also carries the vehicle's MAVLink messages,
is what an :class:`~rangedock.vehicle.autopilot.Autopilot` and the range sources that read the
bus (:class:`~rangedock.vehicle.sources.MavlinkRange`,
:class:`~rangedock.vehicle.sources.TargetVehicleRange`) take: the autopilot's heartbeat and ids,
every message to a listener, messages out, COMMAND_LONG with its acknowledgement, the EKF origin
and the simulator's truth. :class:`~rangedock.vehicle.link.MavlinkLink` implements it over
pymavlink; a test implements it over a script. The commands that are sequences of messages
(:meth:`MessageLink.command_long`, :meth:`MessageLink.request_interval`,
:meth:`MessageLink.wait_vehicle_time`) are written here once, on top of the abstract members.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LinkError, ParameterError

__all__ = [
    "VehicleLink",
    "MessageLink",
    "Sample",
    "LinkStats",
    "HeartbeatLost",
    "SigningRequired",
    "NO_ANSWER",
    "MAX_FLYABLE_LOSS",
    "MIN_LOSS_MESSAGES",
    "SetpointShaper",
    "velocity_command",
    "DEFAULT_HEARTBEAT_TIMEOUT",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "MAV_CMD_REQUEST_MESSAGE",
]

#: Wall seconds without a heartbeat after which the link counts as lost.
DEFAULT_HEARTBEAT_TIMEOUT = 3.0

MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
#: What :meth:`MessageLink.command_long` returns when no acknowledgement came: never an acceptance.
NO_ANSWER = -1
#: Vehicle seconds a command is sent again for (:meth:`MessageLink.command_long`), and between sends.
COMMAND_TIMEOUT = 10.0
COMMAND_RESEND = 1.0
#: Unanswered sends after which a vehicle that signs while we do not is taken to ignore us.
SIGNED_SILENCE = 2
#: The loss past which a link is too poor to fly (:meth:`MessageLink.check_flyable`): a command and
#: its answer then both get through less than one time in four ((1 - 0.5)^2), and the take-off's
#: confirmations take many retries each.
MAX_FLYABLE_LOSS = 0.5
#: Messages a loss is measured over before it is judged.
MIN_LOSS_MESSAGES = 200

#: ``shaper(velocity) -> (velocity, altitude or None, horizontal acceleration or None)``: what an
#: autopilot makes of each velocity command before it is sent (PX4's height hold and feed-forward,
#: :attr:`MessageLink.setpoint_shaper`).
SetpointShaper = Callable[[NDArray[np.float64]], tuple[NDArray[np.float64], float | None, NDArray[np.float64] | None]]


def velocity_command(velocity_ned: ArrayLike) -> NDArray[np.float64]:
    """A velocity command as 3 finite numbers (local NED [m/s]), or :class:`ParameterError`."""
    v = np.asarray(velocity_ned, dtype=float).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ParameterError(f"velocity must be 3 finite numbers (NED) [m/s], got {velocity_ned!r}")
    return v


class HeartbeatLost(LinkError):
    """The vehicle's heartbeat has been missing for longer than the link's heartbeat timeout."""


class SigningRequired(LinkError):
    """The vehicle signs its messages (MAVLink 2 signing) and ignores our unsigned ones."""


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
        Velocity setpoints sent.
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


class MessageLink(VehicleLink):
    """A :class:`VehicleLink` that carries the vehicle's MAVLink messages (see the module docstring).

    Attributes
    ----------
    connection : str
        What the link is connected to, for messages (a pymavlink connection string).
    target_system, target_component : int
        The autopilot's ids (from its heartbeat); every command targets them.
    heartbeat : message or None
        The latest autopilot HEARTBEAT (``custom_mode``, ``base_mode``, ``autopilot``...).
    statustexts : sequence of (vehicle time, severity, text)
        The latest STATUSTEXT messages, oldest first.
    acks : dict of int to int
        Latest COMMAND_ACK result by command id.
    origin : (lat_e7, lon_e7, alt_m) or None
        The EKF origin (GPS_GLOBAL_ORIGIN).
    global_altitude : float
        The vehicle's altitude (GLOBAL_POSITION_INT) [m], nan before one arrived.
    landed_state : int or None
        The latest EXTENDED_SYS_STATE ``landed_state`` (MAV_LANDED_STATE), None before one arrived.
    setpoint_shaper : SetpointShaper or None
        Set by an autopilot that shapes every velocity command (PX4: the height held as an
        altitude, the command's acceleration as feed-forward); :meth:`send_velocity` sends what it
        returns through :meth:`send_setpoint`. None: the velocity as it is.
    """

    connection: str = ""
    target_system: int = 1
    target_component: int = 1
    heartbeat: Any = None
    statustexts: Sequence[tuple[float, int, str]] = ()
    acks: dict[int, int]
    origin: tuple[float, float, float] | None = None
    global_altitude: float = math.nan
    landed_state: int | None = None
    setpoint_shaper: SetpointShaper | None = None

    # -- what an implementation provides -------------------------------------------------
    @abstractmethod
    def pump(self, timeout: float = 0.0, until: Callable[[], bool] | None = None, *, budget: float = 0.25) -> int:
        """Handle every message waiting (waiting up to ``timeout`` wall seconds for the first),
        or only until ``until()`` is true; returns how many were handled."""

    @abstractmethod
    def send(self, write: Callable[[Any], None]) -> None:
        """Send a message: ``link.send(lambda mav: mav.X_send(...))`` (``mav`` is pymavlink's
        MAVLink object, already carrying our ids); :class:`LinkError` when the link fails."""

    @abstractmethod
    def send_setpoint(self, velocity_ned: NDArray[np.float64], *, altitude: float | None = None,
                      acceleration: NDArray[np.float64] | None = None) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED in the local NED frame: the velocity [m/s], the
        altitude z [m] to hold when given (then the vertical velocity is its feed-forward), the
        horizontal acceleration [m/s^2] when given; counted in :attr:`LinkStats.commands_sent`."""

    @abstractmethod
    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` for every message received, from any sender."""

    @abstractmethod
    def remove_listener(self, callback: Callable[[Any], None]) -> None:
        """Stop calling ``callback`` (nothing happens when it is not listening)."""

    @property
    def odometry_message_id(self) -> int:
        """The MAVLink message id the samples come from, for the autopilot to ask for
        (32: LOCAL_POSITION_NED)."""
        return 32

    def true_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The simulator's latest true position and velocity, local NED [m, m/s], or None (no
        simulator, or no origin known yet). Default: None."""
        return None

    def true_global(self) -> tuple[float, float, float] | None:
        """The simulator's latest true (lat_e7, lon_e7, alt_m), or None. Default: None."""
        return None

    def anchor_truth_height(self, seconds: float = 1.0, *, timeout: float = 10.0) -> float | None:
        """Put the simulator's truth at the EKF's height on the ground; returns the shift [m], or
        None without truth (see :meth:`rangedock.vehicle.link.MavlinkLink.anchor_truth_height`).
        Default: None."""
        return None

    # -- written once on top of those ----------------------------------------------------
    def send_velocity(self, velocity_ned: ArrayLike) -> None:
        """Command a velocity, local NED [m/s], shape (3,), through :attr:`setpoint_shaper`."""
        v = velocity_command(velocity_ned)
        if self.setpoint_shaper is None:
            self.send_setpoint(v)
            return
        v, altitude, acceleration = self.setpoint_shaper(v)
        self.send_setpoint(v, altitude=altitude, acceleration=acceleration)

    def check_heartbeat(self) -> None:
        """Raise :class:`HeartbeatLost` if the heartbeat is older than :attr:`heartbeat_timeout`."""
        age = self.heartbeat_age()
        if age > self.heartbeat_timeout:
            raise HeartbeatLost(
                f"no heartbeat from the vehicle on {self.connection!r} for {age:.1f} s "
                f"(heartbeat timeout {self.heartbeat_timeout:g} s)"
            )

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        """One COMMAND_LONG to the autopilot, without waiting (``confirmation``: how many times it was
        sent before, 0-255)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.send(lambda mav: mav.command_long_send(self.target_system, self.target_component, command,
                                                    min(int(confirmation), 255), *p))

    def command_long(self, command: int, *params: float, timeout: float = COMMAND_TIMEOUT,
                     resend: float = COMMAND_RESEND, wall_timeout: float | None = None) -> int:
        """Send COMMAND_LONG until its COMMAND_ACK comes, as the MAVLink command protocol has it: the
        same command again every ``resend`` seconds of vehicle time with ``confirmation`` counting
        the sends (0, 1, 2, ...), for as long as ``timeout`` vehicle seconds allow; an answer
        MAV_RESULT_IN_PROGRESS waits for the final one without resending. Returns the MAV_RESULT,
        or :data:`NO_ANSWER` (-1), which no caller takes for an acceptance.

        Vehicle time, because an autopilot answers within milliseconds of its own time (a wait in
        wall seconds is 20 times longer for a simulator at 20x, long enough for everything the
        caller paces by vehicle time to run out); while the vehicle's clock is unknown, a resend
        every ``resend`` wall seconds, while it stalls every ``5 resend``, and no answer after
        ``wall_timeout`` (default ``3 timeout + 5``) wall seconds. :class:`SigningRequired` when the vehicle signs its
        messages, this link does not, and :data:`SIGNED_SILENCE` sends went unanswered.
        """
        self.acks.pop(command, None)
        wall_limit = 3.0 * timeout + 5.0 if wall_timeout is None else wall_timeout
        w0, t0 = time.monotonic(), self.vehicle_time
        sends, in_progress = 0, False
        last_t, last_w = -math.inf, -math.inf
        while True:
            now_t, now_w = self.vehicle_time, time.monotonic()
            if not math.isfinite(t0):
                t0 = now_t
            if sends and not math.isfinite(last_t):  # the clock became known since the last send: from now
                last_t = now_t
            elapsed = now_t - t0 if math.isfinite(now_t - t0) else 0.0
            if sends and (elapsed >= timeout or now_w - w0 >= wall_limit):
                return NO_ANSWER
            wall_resend = 5.0 * resend if math.isfinite(now_t) else resend  # unknown clock: as if real time
            if not in_progress and (sends == 0 or now_t - last_t >= resend or now_w - last_w >= wall_resend):
                self.check_signing(sends)
                self.send_command(command, *params, confirmation=sends)
                sends, last_t, last_w = sends + 1, now_t, now_w
            self.pump(0.05)
            if command in self.acks:
                result = self.acks.pop(command)
                if result != MAV_RESULT_IN_PROGRESS:
                    return result
                in_progress = True

    def check_signing(self, unanswered: int) -> None:
        """:class:`SigningRequired` when ``unanswered`` commands (at least :data:`SIGNED_SILENCE`) got
        no answer from a vehicle that signs its messages while this link does not sign its own:
        such a vehicle ignores them (ArduPilot on every port but its first)."""
        ignored = getattr(self, "vehicle_signs", False) and not getattr(self, "signing", False)
        if unanswered >= SIGNED_SILENCE and ignored:
            raise SigningRequired(
                f"the vehicle on {self.connection!r} signs its messages (MAVLink 2 signing) and ignores our unsigned "
                f"commands ({unanswered} unanswered): fly with --signing-key FILE, the passphrase file of its key "
                "(MavlinkLink(..., signing_key=FILE); rangedock signing setup installs one)")

    def link_quality(self) -> dict[str, Any] | None:
        """The link's measured loss and latency, or None where the link measures none: ``loss`` (of
        the autopilot's messages, from their sequence numbers), ``round_trip_s`` (the median round
        trip on the vehicle's clock, TIMESYNC), ``signature_rejections``... (see
        :meth:`rangedock.vehicle.link.MavlinkLink.link_quality`)."""
        return None

    def check_flyable(self) -> None:
        """:class:`LinkError`, one line, when the measured loss is past :data:`MAX_FLYABLE_LOSS`
        (measured over :data:`MIN_LOSS_MESSAGES` messages at least): such a link loses most
        commands and their answers, and the take-off would be a long string of retries."""
        q = self.link_quality()
        if not q or q.get("messages_expected", 0) < MIN_LOSS_MESSAGES or not q["loss"] > MAX_FLYABLE_LOSS:
            return
        raise LinkError(
            f"the link to {self.connection!r} is too poor to fly: it loses {100 * q['loss']:.0f} % of the vehicle's "
            f"messages ({q['messages_lost']} of {q['messages_expected']}, from their sequence numbers; above "
            f"{100 * MAX_FLYABLE_LOSS:.0f} % a command and its answer get through less than one time in four); "
            "move closer, or fix the radio link, before flying")

    def request_interval(self, message_id: int, rate_hz: float) -> int:
        """Ask the vehicle to send a message at ``rate_hz`` of its own time (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
        return self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us)

    def request_message(self, message_id: int) -> int:
        """Ask the vehicle to send one message now (MAV_CMD_REQUEST_MESSAGE)."""
        return self.command_long(MAV_CMD_REQUEST_MESSAGE, message_id)

    def ask_message(self, message_id: int) -> None:
        """Ask for one message now (MAV_CMD_REQUEST_MESSAGE) without waiting for the acknowledgement."""
        self.send(lambda mav: mav.command_long_send(self.target_system, self.target_component,
                                                    MAV_CMD_REQUEST_MESSAGE, 0, message_id, 0, 0, 0, 0, 0, 0))

    def wait_vehicle_time(self, seconds: float, *, timeout: float = 60.0) -> None:
        """Handle messages until ``seconds`` of vehicle time have passed (heartbeat watched)."""
        self.pump(0.05)
        t0 = self.vehicle_time
        deadline = time.monotonic() + timeout
        while not (self.vehicle_time >= t0 + seconds):
            self.check_heartbeat()
            if time.monotonic() > deadline:
                raise LinkError(f"vehicle time did not advance by {seconds:g} s within {timeout:g} s")
            self.pump(0.05)
            if not math.isfinite(t0):
                t0 = self.vehicle_time
