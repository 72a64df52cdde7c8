"""The autopilot-specific part of the vehicle link, kept small behind one interface.

Two flight stacks let an outside computer command velocity over MAVLink, and they differ in
only a few places, which are the members of :class:`Autopilot`:

==========================  ===============================  ==================================
                            ArduPilot Copter                 PX4 (issue 13)
==========================  ===============================  ==================================
recognised by               HEARTBEAT.autopilot = 3          HEARTBEAT.autopilot = 12
                            (MAV_AUTOPILOT_ARDUPILOTMEGA)    (MAV_AUTOPILOT_PX4)
mode encoding               custom_mode = mode number        custom_mode = main << 16 | sub << 24
the commanding mode         GUIDED (4)                       OFFBOARD (main 6)
before entering it          nothing                          setpoints streamed (> 2 Hz) first:
                                                             :attr:`stream_before_mode`
no position (GPS-denied)    SET_GPS_GLOBAL_ORIGIN first      its EKF2 local frame as it is
commands stop               keeps the last velocity for      leaves OFFBOARD after
                            GUID_TIMEOUT, then brakes        COM_OF_LOSS_T (failsafe mode)
hold (docked, failsafe)     zero velocity in GUIDED          AUTO.LOITER (hold mode)
==========================  ===============================  ==================================

An autopilot talks to the vehicle through the link contract
(:class:`~rangedock.vehicle.contract.MessageLink`), never a concrete link. The flight loop
(:func:`rangedock.vehicle.fly.fly`) calls, in order: :meth:`request_streams`, the take-off sequence
:meth:`launch` (:meth:`prepare`, :meth:`enter_command_mode`, :meth:`arm`, :meth:`takeoff`; ``rangedock
fly`` launches a target vehicle the same way), then every period :meth:`commanding_allowed` before
each velocity command, and at the end :meth:`hold` (and :meth:`land` when asked). Between
:meth:`enter_command_mode` and the end of the flight the loop itself keeps a setpoint stream going
(it commands every control period), which is what PX4's OFFBOARD needs; :meth:`enter_command_mode`
of a stack whose :attr:`stream_before_mode` is True must stream zero-velocity setpoints itself
until the mode is accepted. The waits on the vehicle (a mode shown, the motors armed, a height
reached) are :meth:`Autopilot.wait_for`, on the vehicle's clock.

A new stack is a subclass decorated with :func:`register_autopilot` (under its ``name``; a name
registered already raises ``ParameterError``); :func:`detect` picks the class whose
:meth:`Autopilot.matches` accepts the vehicle's heartbeat.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar

from .._registry import Registry
from ..errors import LinkError
from .contract import MessageLink

__all__ = ["Autopilot", "register_autopilot", "detect", "autopilots", "STACK_MODULES", "MAV_MODE_FLAG_SAFETY_ARMED"]

MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_STATE_ACTIVE = 4
MSG_GPS_GLOBAL_ORIGIN = 49

#: Modules of this package that hold stacks (each registers its class on import, so they are
#: imported by name on the first look-up: they import this module, not the other way round); a
#: module missing from the installation is skipped.
STACK_MODULES: tuple[str, ...] = ("ardupilot", "px4")

_AUTOPILOTS: Registry[type[Autopilot]] = Registry(
    "autopilot", unknown=LinkError, modules=tuple(f"{__package__}.{m}" for m in STACK_MODULES)
)


class Autopilot(ABC):
    """One flight stack's way of being commanded by an outside computer over MAVLink.

    Parameters
    ----------
    link : MessageLink
        The open link to the vehicle (its heartbeat already seen).

    Class attributes
    ----------------
    name : str
        Short name ("ardupilot", "px4"), as ``rangedock fly --autopilot`` takes it.
    stream_before_mode : bool
        True when the commanding mode is refused unless setpoints are already streaming (PX4
        OFFBOARD); :meth:`enter_command_mode` then streams them itself.
    """

    name: ClassVar[str] = "autopilot"
    stream_before_mode: ClassVar[bool] = False

    def __init__(self, link: MessageLink) -> None:
        if not isinstance(link, MessageLink):
            raise TypeError(f"an Autopilot needs a MessageLink (a MavlinkLink), got {type(link).__name__}")
        self.link = link
        #: what the take-off sequence took (commands sent and answered, re-arms), for the flight report
        self.launch_report: dict[str, int] = {}

    # -- recognising the stack ------------------------------------------------------------
    @classmethod
    @abstractmethod
    def matches(cls, heartbeat: Any) -> bool:
        """Whether a HEARTBEAT message comes from this stack."""

    # -- modes ----------------------------------------------------------------------------
    @abstractmethod
    def mode_name(self, heartbeat: Any | None = None) -> str:
        """The flight mode's name in the (latest, or given) heartbeat, as the stack calls it."""

    @abstractmethod
    def commanding_allowed(self, heartbeat: Any | None = None) -> bool:
        """Whether the (latest, or given) heartbeat says we may still command velocity: the
        vehicle is in the commanding mode (GUIDED, OFFBOARD) and armed. False means the pilot
        (or a failsafe) has taken over: the loop stops commanding at once and never switches
        the mode back."""

    def armed(self, heartbeat: Any | None = None) -> bool:
        """Whether the (latest, or given) heartbeat says the motors are armed."""
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return hb is not None and bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    def flying(self, heartbeat: Any | None = None) -> bool:
        """Whether the (latest, or given) heartbeat says the vehicle is armed and in the air
        (system_status MAV_STATE_ACTIVE: ArduCopter reports it once it has left the ground)."""
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return self.armed(hb) and int(getattr(hb, "system_status", 0)) == MAV_STATE_ACTIVE

    def refuse_if_flying(self) -> None:
        """:class:`LinkError` when the vehicle is already flying: a take-off sequence (origin,
        mode, arm, take-off) is for a vehicle on the ground (ArduCopter refuses the take-off, after
        an EKF origin has been sent again to an estimator in flight; PX4 would climb another
        take-off height)."""
        if self.flying():
            raise LinkError(
                f"the vehicle is already flying (armed, {self.mode_name()}): a take-off is for a vehicle on the "
                "ground; to dock from where it is, fly again with --airborne (fly(..., takeoff=None)), in the mode "
                "that takes velocity commands (ArduPilot GUIDED, PX4 OFFBOARD)"
            )

    def locate_origin(self, seconds: float = 3.0) -> bool:
        """Ask for the EKF origin (GPS_GLOBAL_ORIGIN) without sending one, for a flight that starts
        in the air (no take-off sequence, which asks for it, and an estimator in flight must not
        be given another); waits up to ``seconds`` of vehicle time (ten times that of wall time
        if the clock stalls). Returns whether the origin is known; the simulator's truth (range
        source ``sim``, the scoring) needs it."""
        link = self.link
        if not isinstance(link, MessageLink):  # nothing to ask (a scripted link)
            return getattr(link, "origin", None) is not None
        t0 = link.vehicle_time
        wall_deadline = time.monotonic() + 10.0 * seconds
        asked = -math.inf
        while link.origin is None:
            now = link.vehicle_time
            if (math.isfinite(now) and math.isfinite(t0) and now - t0 >= seconds) or time.monotonic() > wall_deadline:
                return False
            if not math.isfinite(t0):
                t0 = now
            if not now - asked < 1.0:
                asked = now
                link.ask_message(MSG_GPS_GLOBAL_ORIGIN)
            link.pump(0.05)
        return True

    # -- waiting on the vehicle -----------------------------------------------------------
    def wait_for(self, done: Callable[[], bool], vehicle_seconds: float, what: str, *,
                 every: Callable[[], object] | None = None, every_s: float = 1.0, poll: float = 0.05,
                 state: Callable[[], str] | None = None) -> None:
        """Handle messages until ``done()``, calling ``every()`` once per ``every_s`` vehicle
        seconds (and while the vehicle's clock is unknown, at every pass), the heartbeat watched;
        :class:`LinkError` after ``vehicle_seconds`` of vehicle time (or ten times that in wall
        seconds, plus 30, when the vehicle's clock stalls), saying ``state()`` (how far it got)
        when given and what the vehicle said last."""
        link = self.link
        link.pump(0.05)
        t0 = link.vehicle_time
        wall_deadline = time.monotonic() + 10.0 * vehicle_seconds + 30.0
        last = -math.inf
        while not done():
            link.check_heartbeat()
            now = link.vehicle_time
            if not math.isfinite(t0):
                t0 = now
            elapsed = now - t0 if math.isfinite(now - t0) else 0.0
            if elapsed > vehicle_seconds or time.monotonic() > wall_deadline:
                got = "" if state is None else f" ({state()})"
                raise LinkError(f"{what}: not done after {elapsed:.1f} s of vehicle time{got}{self.last_texts()}"
                                f"{self._link_note()}")
            if every is not None and not now - last < every_s:
                last = now if math.isfinite(now) else last
                every()
            link.pump(poll)

    def _link_note(self) -> str:
        """"; the link loses N % ..." when the link measures a loss worth naming (5 % or more), else ""."""
        try:
            q = self.link.link_quality()
        except Exception:  # noqa: BLE001 - only words for an error message already being raised
            q = None
        loss = q.get("loss") if q else None
        if loss is None or not loss >= 0.05:
            return ""
        return f"; the link loses {100 * loss:.0f} % of the vehicle's messages (sequence numbers)"

    def last_texts(self, n: int = 3) -> str:
        """The vehicle's last ``n`` STATUSTEXTs, as the tail of an error message ("" when none came)."""
        texts = [t for _, _, t in list(self.link.statustexts)[-n:]]
        return f" (vehicle said: {'; '.join(texts)})" if texts else ""

    # -- the flight sequence --------------------------------------------------------------
    @abstractmethod
    def request_streams(self, rate_hz: float) -> None:
        """Ask for the messages the loop needs (the local position at ``rate_hz`` of vehicle
        time, the heartbeat, SIM_STATE where a simulator sends it, the EKF origin)."""

    @abstractmethod
    def prepare(self, *, origin: tuple[float, float, float] | None = None, timeout: float = 120.0) -> None:
        """Make the vehicle ready to arm: send the EKF origin (lat [deg], lon [deg], alt [m])
        where the stack needs one without GPS; wait for its estimator. ``timeout`` in vehicle
        seconds."""

    @abstractmethod
    def enter_command_mode(self, *, timeout: float = 10.0) -> None:
        """Switch to the mode in which velocity setpoints are obeyed (GUIDED, OFFBOARD);
        :class:`LinkError` if the stack refuses."""

    @abstractmethod
    def arm(self, *, timeout: float = 90.0) -> None:
        """Arm, retrying while the stack's start-up checks refuse (reading COMMAND_ACK and
        STATUSTEXT); :class:`LinkError` naming the last refusal after ``timeout`` vehicle s."""

    def launch(self, height: float, *, origin: tuple[float, float, float] | None = None) -> None:
        """The take-off sequence, from the ground to a hover at ``height`` [m] in the commanding
        mode: :meth:`prepare` (with the EKF origin to send, if any), :meth:`enter_command_mode`,
        :meth:`arm`, :meth:`takeoff`. What ``fly`` does before docking, and ``rangedock fly
        --landmark-takeoff`` with the target vehicle (after :meth:`request_streams`)."""
        self.prepare(origin=origin)
        self.enter_command_mode()
        self.arm()
        self.takeoff(height)

    @abstractmethod
    def takeoff(self, height: float, *, timeout: float = 60.0) -> None:
        """Climb to ``height`` [m] above the take-off point and settle there, leaving the
        vehicle hovering **in the commanding mode** (a stack that takes off in another mode,
        such as PX4's AUTO.TAKEOFF, switches back before returning), so that the loop's first
        velocity command is obeyed."""

    #: The default hold's zero-velocity commands: ``HOLD_COMMANDS`` of them, ``HOLD_INTERVAL``
    #: s of vehicle time apart (a period of the 10 Hz loop). A setpoint is a stream, not a message: one
    #: lost - on a radio; ArduPilot SITL, which now and then ignored the last command of the
    #: tests' geofence flight - leaves the last velocity in force until the stack's own timeout
    #: (ArduPilot GUIDED: 3 s, over 2 m at 0.75 m/s).
    HOLD_COMMANDS: ClassVar[int] = 3
    HOLD_INTERVAL: ClassVar[float] = 0.1

    def hold(self) -> int | None:
        """Hover where the vehicle is, called once when the loop ends with the vehicle still
        ours (docked, FAULT, geofence, time limit, Ctrl-C; never after a pilot's mode change or
        a lost heartbeat). Default: zero velocity, ``HOLD_COMMANDS`` times, ``HOLD_INTERVAL`` s
        of vehicle time apart (the link read meanwhile), which is enough where the stack keeps
        hovering in its commanding mode when commands stop (ArduPilot GUIDED); the repeats stop
        early if the heartbeat shows the pilot has taken over, if the link fails, and after one
        wall second on a link gone quiet. A stack that leaves that mode when setpoints stop (PX4
        OFFBOARD) switches to its hold mode here instead. Returns the velocity commands sent
        (None: a mode switch)."""
        link = self.link
        link.send_velocity((0.0, 0.0, 0.0))
        sent, last = 1, link.vehicle_time
        deadline = time.monotonic() + 1.0
        try:
            while sent < self.HOLD_COMMANDS and time.monotonic() < deadline:
                link.pump(0.01)
                if not self.commanding_allowed():
                    break  # theirs now: nothing more in their mode
                # an interval after the last one sent, not a grid from the first: a vehicle clock that
                # jumped (a lagging link) must not release the rest in a burst on one sample
                if not link.vehicle_time - last < self.HOLD_INTERVAL:  # (a nan clock: at once)
                    link.send_velocity((0.0, 0.0, 0.0))
                    sent, last = sent + 1, link.vehicle_time
        except LinkError:
            pass  # the first one went; the loop's own handling of a dead link follows
        return sent

    @abstractmethod
    def land(self, *, timeout: float = 120.0) -> None:
        """Land where the vehicle is."""

    def record_range(self, range_m: float | None, source: str) -> None:  # noqa: B027 - optional
        """The range the loop flew with this period (``source``: the range source's name); a
        stack that logs it (PX4: DISTANCE_SENSOR into its ULog) sends it on. Default: nothing."""


def register_autopilot(cls: type[Autopilot]) -> type[Autopilot]:
    """Class decorator: make a stack known to :func:`detect` under its ``name`` (and by its
    heartbeat, as ``rangedock fly --autopilot auto`` finds it); a name registered already raises
    :class:`~rangedock.errors.ParameterError`."""
    return _AUTOPILOTS.register(cls.name, cls)


def autopilots() -> dict[str, type[Autopilot]]:
    """The registered stacks by name (importing the shipped ones first)."""
    return dict(_AUTOPILOTS)


def detect(link: MessageLink, name: str | None = None) -> Autopilot:
    """The :class:`Autopilot` for the vehicle behind ``link``: the one named, or the one whose
    ``matches`` accepts the vehicle's heartbeat; :class:`LinkError` when none does."""
    if name is not None:
        return _AUTOPILOTS.lookup(name)(link)
    known = autopilots()
    for cls in known.values():
        if cls.matches(link.heartbeat):
            return cls(link)
    kind = getattr(link.heartbeat, "autopilot", None)
    raise LinkError(
        f"the vehicle on {link.connection!r} runs an autopilot rangedock cannot command "
        f"(HEARTBEAT.autopilot = {kind}); known: {', '.join(sorted(known))}"
    )
