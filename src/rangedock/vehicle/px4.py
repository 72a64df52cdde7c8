"""PX4 behind the :class:`~rangedock.vehicle.autopilot.Autopilot` interface: OFFBOARD velocity control.

What PX4 v1.16 does, measured against its SITL (docs/px4.md):

* **Heartbeat**: ``autopilot`` = 12 (MAV_AUTOPILOT_PX4); ``custom_mode`` packs the main mode in
  bits 16-23 and the sub mode in bits 24-31 (OFFBOARD is main 6; Hold is AUTO.LOITER, main 4
  sub 3). PX4 sends it at 1 Hz and refuses a faster interval, so :meth:`Px4.commanding_allowed`
  asks for the next one each time it is called (MAV_CMD_REQUEST_MESSAGE): a pilot's mode change
  is then seen within one control period.
* **OFFBOARD** is accepted only while setpoints stream (> 2 Hz): :meth:`Px4.enter_command_mode`
  streams zero velocity for 1 vehicle second, then sends MAV_CMD_DO_SET_MODE (base 1, main 6),
  and keeps streaming until the heartbeat shows OFFBOARD; :meth:`Px4.arm` and :meth:`Px4.takeoff`
  keep the stream going.
* **Height**: under velocity-only setpoints with vz = 0 PX4 lets the altitude wander 1-2 m, so a
  command with zero vertical velocity is sent with the altitude to hold, z = z_hold (and vz = 0
  as its feedforward), holding the height of the take-off (or of the last commanded vertical
  motion) with PX4's own altitude controller. A vertical velocity ``vz = k (z_hold - z)`` (k =
  1/s, :attr:`Px4.hold_with_altitude` False) did the same while the stream lived, but when it
  died PX4 flew the last one open loop until its failsafe: 0.2 m/s for COM_OF_LOSS_T + 1 s
  descended the vehicle 0.6-0.8 m before Hold. Every velocity command of the link goes through
  :meth:`Px4.shape` for that (the link contract's ``setpoint_shaper``).
* **Setpoints stop**: after COM_OF_LOSS_T PX4 leaves OFFBOARD for the reaction of COM_OBL_RC_ACT.
  Without RC its default (0, Position) becomes a descent to the ground; 5 (Hold) hovers at
  the altitude. :meth:`Px4.prepare` reads both and refuses to fly (LinkError naming
  COM_OBL_RC_ACT) unless the reaction is Hold.
* **Truth** in SITL: PX4's SIH streams HIL_STATE_QUATERNION when asked (lat, lon, alt), which is
  put in the EKF's local frame about its origin (GPS_GLOBAL_ORIGIN), as ArduPilot's SIM_STATE.
* **Ranges into the ULog**: a DISTANCE_SENSOR sent to PX4 is logged as a ``distance_sensor``
  instance (:meth:`Px4.send_range`; never with orientation 25, downward, which EKF2 would fuse
  as height), so ``rangedock replay FLIGHT.ulg`` finds the range the loop flew with.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as check
from ..errors import LinkError
from .autopilot import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Autopilot, register_autopilot
from .contract import MessageLink, velocity_command

__all__ = [
    "Px4",
    "MAIN_MODES",
    "AUTO_SUB_MODES",
    "custom_mode",
    "decode_mode",
    "mode_name",
    "SAFE_OBL_RC_ACT",
    "OBL_RC_ACT",
    "param_value",
]

MAV_AUTOPILOT_PX4 = 12

#: PX4's main modes (bits 16-23 of custom_mode).
MAIN_MODES: dict[int, str] = {
    1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE",
}
#: Sub modes of AUTO (bits 24-31).
AUTO_SUB_MODES: dict[int, str] = {
    1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND",
}
OFFBOARD = 6
AUTO = 4
AUTO_LOITER = 3
AUTO_LAND = 6

#: COM_OBL_RC_ACT: what PX4 does when OFFBOARD setpoints stop (without RC the first three
#: fall back to a descent).
OBL_RC_ACT: dict[int, str] = {
    0: "Position (without RC: descend and land)", 1: "Altitude (without RC: descend)", 2: "Manual (without RC: "
    "descend)", 3: "Return", 4: "Land", 5: "Hold", 6: "Terminate", 7: "Disarm",
}
#: The only reaction rangedock flies with: a docking approach must end in a hover, not a descent.
SAFE_OBL_RC_ACT = 5

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_RESULT_ACCEPTED = 0
MSG_HEARTBEAT = 0
MSG_LOCAL_POSITION_NED = 32
MSG_GPS_GLOBAL_ORIGIN = 49
MSG_GLOBAL_POSITION_INT = 33
#: High-rate streams of PX4's onboard link that the loop never reads (ATTITUDE, ATTITUDE_QUATERNION,
#: HIGHRES_IMU, ODOMETRY, ALTITUDE, VFR_HUD, SERVO_OUTPUT_RAW, ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED,
#: DISTANCE_SENSOR excepted): turned off so that a SITL at 8-10x real time does not bury the loop in messages.
UNUSED_STREAMS = (30, 31, 105, 331, 141, 74, 36, 83, 85)
MSG_HIL_STATE_QUATERNION = 115
MSG_EXTENDED_SYS_STATE = 245
#: MAV_LANDED_STATE values of a vehicle off the ground: in the air, taking off, landing.
MAV_LANDED_STATES_AIRBORNE = (2, 3, 4)
MAV_PARAM_TYPE_REAL32 = 9
MAV_DISTANCE_SENSOR_UNKNOWN = 4  # MAV_DISTANCE_SENSOR: 0 laser, 1 ultrasound, 2 infrared, 3 radar, 4 unknown
#: DISTANCE_SENSOR covariance when the variance is not known (MAVLink: "UINT8_MAX if unknown")
COVARIANCE_UNKNOWN = 255
MAV_SENSOR_ROTATION_NONE = 0
MAV_SENSOR_ROTATION_PITCH_270 = 25


def custom_mode(main: int, sub: int = 0) -> int:
    """PX4's custom_mode of a main and sub mode."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def decode_mode(custom: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode."""
    return (int(custom) >> 16) & 0xFF, (int(custom) >> 24) & 0xFF


def mode_name(custom: int) -> str:
    """The PX4 mode of a custom_mode as QGroundControl names it ("OFFBOARD", "AUTO.LOITER")."""
    main, sub = decode_mode(custom)
    name = MAIN_MODES.get(main, f"main {main}")
    if main == AUTO:
        return f"AUTO.{AUTO_SUB_MODES.get(sub, f'sub {sub}')}"
    return name


def param_value(value: float, param_type: int) -> float:
    """A PARAM_VALUE's value: PX4 sends integer parameters byte-wise in the float field
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)."""
    if int(param_type) == MAV_PARAM_TYPE_REAL32:
        return float(value)
    return float(struct.unpack("<i", struct.pack("<f", float(value)))[0])


@register_autopilot
class Px4(Autopilot):
    """PX4 (OFFBOARD mode); see the module docstring.

    Attributes
    ----------
    hold_gain : float
        k of the height hold, vz = k (z_hold - z) [1/s].
    max_climb : float
        Largest vertical speed the height hold and the take-off command [m/s].
    parameters : dict
        The PX4 parameters read by :meth:`prepare` (COM_OF_LOSS_T, COM_OBL_RC_ACT).
    feedforward : bool
        Send the command's horizontal acceleration (its change over the last command interval,
        at most :attr:`max_feedforward` m/s^2) with the velocity (default True).
    hold_with_altitude : bool
        Send a zero vertical velocity as the altitude z_hold (PX4 holds it, also from a stale
        setpoint after the stream died; default True), not as vz = k (z_hold - z).
    """

    name: ClassVar[str] = "px4"
    stream_before_mode: ClassVar[bool] = True

    #: Range sources whose ranges already reach PX4 on their own (a UWB bridge publishing
    #: DISTANCE_SENSOR): :meth:`record_range` does not send those again.
    ranges_on_the_bus: ClassVar[tuple[str, ...]] = ("mavlink",)
    #: DISTANCE_SENSOR id :meth:`record_range` sends the loop's range with.
    range_sensor_id: int = 7
    #: Announce that instance (ranges flagged invalid) while streaming before the loop starts.
    announce_range: bool = True

    #: Setpoint stream rate while rangedock is not commanding itself (mode switch, arm, take-off) [Hz].
    stream_rate: ClassVar[float] = 20.0

    def __init__(self, link: MessageLink) -> None:
        super().__init__(link)
        self.hold_gain = 1.0
        self.max_climb = 1.0
        self.parameters: dict[str, float] = {}
        self.z_hold: float = math.nan
        self.feedforward = True
        self.max_feedforward = 3.0
        self.hold_with_altitude = True
        #: what :meth:`prepare` moved the simulator's truth by to put it at the EKF's height on
        #: the ground [m] (:meth:`MavlinkLink.anchor_truth_height`); None without truth
        self.truth_height_shift: float | None = None
        self._last_command: tuple[float, np.ndarray] | None = None
        self._z = math.nan
        self._last_request = -math.inf
        #: whether the loop has sent its first range (from then on nothing is announced: see
        #: :meth:`_stream_until`)
        self.loop_ranges_sent = False
        link.setpoint_shaper = self.shape  # every velocity command of the link, the loop's too
        link.add_listener(self._listen)

    # -- recognising the stack ------------------------------------------------------------
    @classmethod
    def matches(cls, heartbeat: Any) -> bool:
        return heartbeat is not None and int(heartbeat.autopilot) == MAV_AUTOPILOT_PX4

    def mode_name(self, heartbeat: Any | None = None) -> str:
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return "unknown" if hb is None else mode_name(hb.custom_mode)

    def _main(self, heartbeat: Any | None = None) -> tuple[int, int]:
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return (-1, -1) if hb is None else decode_mode(hb.custom_mode)

    def commanding_allowed(self, heartbeat: Any | None = None) -> bool:
        if heartbeat is None:
            self._request_heartbeat()
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return hb is not None and self._main(hb)[0] == OFFBOARD and self.armed(hb)

    def _request_heartbeat(self) -> None:
        """Ask for the next heartbeat (PX4 sends it at 1 Hz and refuses a faster interval)."""
        now = self.link.vehicle_time
        if math.isfinite(now) and now - self._last_request < 0.05:
            return
        self._last_request = now if math.isfinite(now) else self._last_request
        self.link.ask_message(MSG_HEARTBEAT)

    # -- messages -------------------------------------------------------------------------
    def _listen(self, msg: Any) -> None:
        if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == self.link.target_system:
            self._z = float(msg.z)

    def read_parameter(self, name: str, *, timeout: float = 5.0, retries: int = 3) -> float:
        """A PX4 parameter's value (PARAM_REQUEST_READ); LinkError when it does not answer."""
        link = self.link
        got: list[float] = []

        def listen(msg: Any) -> None:
            if msg.get_type() == "PARAM_VALUE" and msg.param_id == name and not got:
                got.append(param_value(msg.param_value, msg.param_type))

        link.add_listener(listen)
        try:
            for _ in range(retries):
                link.send(lambda mav: mav.param_request_read_send(link.target_system, link.target_component,
                                                                  name.encode(), -1))
                deadline = time.monotonic() + timeout
                while not got and time.monotonic() < deadline:
                    link.pump(0.05)
                if got:
                    self.parameters[name] = got[0]
                    return got[0]
        finally:
            link.remove_listener(listen)
        raise LinkError(f"PX4 did not answer the read of parameter {name} on {link.connection!r}")

    def set_parameter(self, name: str, value: float, *, timeout: float = 5.0, retries: int = 3) -> float:
        """Set a PX4 parameter (PARAM_SET, REAL32 or INT32 as PX4 declares it) and return the value
        PX4 echoes; LinkError when it does not answer."""
        link = self.link
        got: list[tuple[float, int]] = []

        def listen(msg: Any) -> None:
            if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                got.append((param_value(msg.param_value, msg.param_type), int(msg.param_type)))

        link.add_listener(listen)
        try:
            self.read_parameter(name, timeout=timeout, retries=retries)  # its type, for the encoding
            kind = got[-1][1] if got else MAV_PARAM_TYPE_REAL32
            if kind == MAV_PARAM_TYPE_REAL32:
                wire = float(value)
            else:
                wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
            for _ in range(retries):
                got.clear()
                link.send(lambda mav: mav.param_set_send(link.target_system, link.target_component, name.encode(),
                                                         wire, kind))
                deadline = time.monotonic() + timeout
                while not got and time.monotonic() < deadline:
                    link.pump(0.05)
                if got:
                    self.parameters[name] = got[-1][0]
                    return got[-1][0]
        finally:
            link.remove_listener(listen)
        raise LinkError(f"PX4 did not confirm setting parameter {name} on {link.connection!r}")

    # -- commands -------------------------------------------------------------------------
    def shape(self, v: NDArray[np.float64]) -> tuple[NDArray[np.float64], float | None, NDArray[np.float64] | None]:
        """A velocity command (NED, m/s) as PX4 gets it: a zero vertical velocity holds the height
        :attr:`z_hold` (as the altitude itself, or as vz = k (z_hold - z)), and the horizontal
        acceleration goes with it as feed-forward (:attr:`feedforward`). Returns the velocity, the
        altitude to hold or None, the acceleration or None (the link's ``setpoint_shaper``)."""
        altitude: float | None = None
        if math.isfinite(self._z):
            if v[2] != 0.0 or not math.isfinite(self.z_hold):
                self.z_hold = self._z  # commanded vertical motion: hold wherever it ends
            if v[2] == 0.0:
                if self.hold_with_altitude:
                    # the altitude itself: a setpoint that outlives the stream still holds it
                    altitude = self.z_hold
                else:
                    v = v.copy()
                    v[2] = float(np.clip(self.hold_gain * (self.z_hold - self._z), -self.max_climb, self.max_climb))
        return v, altitude, self._acceleration(v) if self.feedforward else None

    def _acceleration(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """The horizontal acceleration of the command as feed-forward: the change of the commanded
        velocity over the last command interval (capped at :attr:`max_feedforward`)."""
        now = self.link.vehicle_time
        acc = np.zeros(2)
        prev = self._last_command
        if prev is not None and math.isfinite(now) and 0.0 < now - prev[0] <= 0.5:
            acc = (v[:2] - prev[1][:2]) / (now - prev[0])
            norm = float(np.hypot(*acc))
            if norm > self.max_feedforward:
                acc *= self.max_feedforward / norm
        self._last_command = (now, v.copy())
        return acc

    def send_velocity(self, velocity_ned: ArrayLike) -> None:
        """Send a velocity (NED, m/s) as PX4 gets it (:meth:`shape`), for the streams of the start
        and the hold (the loop's own commands take the same path through the link)."""
        v, altitude, acceleration = self.shape(velocity_command(velocity_ned))
        self.link.send_setpoint(v, altitude=altitude, acceleration=acceleration)

    def send_range(self, range_m: float, *, sensor_id: int = 0, max_m: float = 100.0,
                   orientation: int = MAV_SENSOR_ROTATION_NONE, valid: bool = True) -> None:
        """Send a range to PX4 as DISTANCE_SENSOR, so that its ULog records it (``distance_sensor``).

        Centimetres, as the message carries them; a missing range (None, NaN) is not sent.
        ``valid=False`` sends signal_quality 1 (MAVLink's "invalid signal"), which PX4 logs as
        signal_quality 0 and :func:`rangedock.io.ulog.read_ulog` leaves out."""
        quality = 100 if valid else 1
        if valid and (range_m is None or not math.isfinite(float(range_m))):
            return
        if not valid:
            range_m = 0.0
        if orientation == MAV_SENSOR_ROTATION_PITCH_270:
            raise LinkError("orientation 25 (downward) would make PX4's EKF2 fuse the range as height; use another")
        link = self.link
        t_ms = int(link.vehicle_time * 1000.0) if math.isfinite(link.vehicle_time) else 0
        cm = int(round(min(max(float(range_m), 0.0), max_m) * 100.0))
        # covariance 255: unknown (0 would claim a perfect sensor)
        link.send(lambda mav: mav.distance_sensor_send(t_ms, 1, int(max_m * 100), cm, MAV_DISTANCE_SENSOR_UNKNOWN,
                                                       int(sensor_id), int(orientation), COVARIANCE_UNKNOWN,
                                                       signal_quality=quality))

    def record_range(self, range_m: float | None, source: str) -> None:
        """Send the loop's range to PX4 (its ULog's ``distance_sensor``), unless it came from the bus."""
        if source not in self.ranges_on_the_bus:
            self.loop_ranges_sent = True
            self.send_range(math.nan if range_m is None else range_m, sensor_id=self.range_sensor_id)

    def _stream_until(self, done: Callable[[], bool], vehicle_seconds: float, what: str,
                      velocity: Callable[[], ArrayLike] | None = None,
                      every: Callable[[], None] | None = None, every_s: float = 1.0,
                      state: Callable[[], str] | None = None) -> None:
        """:meth:`wait_for` ``done()`` while streaming setpoints at :attr:`stream_rate` (vehicle
        time; zero velocity, or ``velocity()``) and calling ``every()`` once per ``every_s``."""
        next_sp = last = -math.inf

        def tick() -> None:
            nonlocal next_sp, last
            now = self.link.vehicle_time if math.isfinite(self.link.vehicle_time) else 0.0
            if now >= next_sp:
                next_sp = now + 1.0 / self.stream_rate
                self.send_velocity((0.0, 0.0, 0.0) if velocity is None else velocity())
                if self.announce_range and not self.loop_ranges_sent:
                    # PX4's logger subscribes to a new distance_sensor instance only some 0.5 s after
                    # its first message: announce the UWB instance (flagged invalid) before the
                    # loop starts, so that the ULog holds every range the loop flies with. Never
                    # once the loop has sent ranges: the hold at DOCKED streams too, and an invalid
                    # sample right after the last range replaced it in the ULog (PX4's logger keeps
                    # the latest sample of a topic when two arrive between its polls), so the
                    # ULog's replay ended one period before the CSV log's
                    self.send_range(0.0, sensor_id=self.range_sensor_id, valid=False)
            if every is not None and now - last >= every_s:
                last = now
                every()

        self.wait_for(done, vehicle_seconds, what, every=tick, every_s=0.0, poll=0.01, state=state)

    def set_mode(self, main: int, sub: int = 0, *, timeout: float = 10.0, stream: bool = True) -> None:
        """Switch to a PX4 mode and wait for the heartbeat to show it (streaming setpoints meanwhile
        when ``stream``, as OFFBOARD needs)."""
        link = self.link
        name = mode_name(custom_mode(main, sub))

        def ask() -> None:
            link.send(lambda mav: mav.command_long_send(link.target_system, link.target_component,
                                                        MAV_CMD_DO_SET_MODE, 0, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                                        main, sub, 0, 0, 0, 0))
            self._request_heartbeat()

        def shown() -> bool:
            m, s = self._main()
            return m == main and (main != AUTO or s == sub)

        if stream:
            self._stream_until(shown, timeout, f"switching to {name}", every=ask, every_s=0.5)
        else:
            self.wait_for(shown, timeout, f"switching to {name}", every=ask, every_s=0.5, poll=0.02)

    # -- the flight sequence --------------------------------------------------------------
    def request_streams(self, rate_hz: float) -> None:
        rate = check.real(rate_hz, "stream rate [Hz]", minimum=0.0, strict=True)
        link = self.link
        for message_id in UNUSED_STREAMS:
            link.request_interval(message_id, 0.0)
        link.request_interval(MSG_LOCAL_POSITION_NED, rate)
        odometry = getattr(link, "odometry_message_id", MSG_LOCAL_POSITION_NED)
        if odometry != MSG_LOCAL_POSITION_NED:  # ODOMETRY, off among the unused above
            link.request_interval(odometry, rate)
        # SIH's truth (refused, harmlessly, on a real vehicle): 20 Hz is plenty for scoring
        link.request_interval(MSG_HIL_STATE_QUATERNION, min(rate, 20.0))
        link.request_interval(MSG_GLOBAL_POSITION_INT, 10.0)
        link.request_message(MSG_GPS_GLOBAL_ORIGIN)

    def check_failsafe(self) -> None:
        """Read COM_OF_LOSS_T and COM_OBL_RC_ACT; LinkError unless losing the setpoint stream ends
        in a hover (COM_OBL_RC_ACT = 5, Hold)."""
        loss_t = self.read_parameter("COM_OF_LOSS_T")
        act = int(self.read_parameter("COM_OBL_RC_ACT"))
        if act != SAFE_OBL_RC_ACT:
            raise LinkError(
                f"PX4's COM_OBL_RC_ACT is {act} ({OBL_RC_ACT.get(act, 'unknown')}): if rangedock's setpoints stop, "
                f"PX4 would do that after COM_OF_LOSS_T = {loss_t:g} s, which is unsafe during a docking approach; "
                f"set COM_OBL_RC_ACT = {SAFE_OBL_RC_ACT} (Hold: hover at the altitude) and fly again (docs/px4.md)"
            )
        if not (math.isfinite(loss_t) and loss_t > 0.0):
            raise LinkError(f"PX4's COM_OF_LOSS_T is {loss_t:g}: it must be a positive number of seconds")

    def flying(self, heartbeat: Any | None = None) -> bool:
        """Armed and in the air by EXTENDED_SYS_STATE's ``landed_state`` (in the air, taking off or
        landing; asked for once if none has come): PX4's heartbeat says MAV_STATE_ACTIVE whenever
        it is armed, on the ground too. Unknown counts as not flying."""
        link = self.link
        if getattr(link, "landed_state", None) is None and isinstance(link, MessageLink):
            link.request_message(MSG_EXTENDED_SYS_STATE)
            link.pump(0.1)
        return self.armed(heartbeat) and getattr(link, "landed_state", None) in MAV_LANDED_STATES_AIRBORNE

    def prepare(self, *, origin: tuple[float, float, float] | None = None, timeout: float = 120.0) -> None:
        """Refuse a vehicle already flying (:meth:`refuse_if_flying`: the take-off would climb
        another ``height`` from where it is), check the setpoint-loss failsafe
        (:meth:`check_failsafe`), then wait for the EKF's local position and origin (``origin``
        is not needed: PX4's EKF2 sets its own)."""
        self.refuse_if_flying()
        self.check_failsafe()
        link = self.link

        def ready() -> bool:
            return link.origin is not None and math.isfinite(self._z)

        self.wait_for(ready, timeout, "waiting for PX4's local position and EKF origin (GPS_GLOBAL_ORIGIN)",
                      every=lambda: link.request_message(MSG_GPS_GLOBAL_ORIGIN), every_s=1.0)
        # SITL: the truth at the EKF's height on the ground (EKF2's origin altitude is one GPS sample)
        self.truth_height_shift = link.anchor_truth_height(1.0)

    def enter_command_mode(self, *, timeout: float = 10.0) -> None:
        link = self.link
        link.pump(0.05)
        t0 = link.vehicle_time
        # PX4 takes OFFBOARD only from a live stream: 1 vehicle second of setpoints first
        self._stream_until(lambda: link.vehicle_time - t0 >= 1.0, 5.0, "streaming setpoints before OFFBOARD")
        self.set_mode(OFFBOARD, timeout=timeout)

    def arm(self, *, timeout: float = 90.0) -> None:
        link = self.link

        def attempt() -> None:
            link.send(lambda mav: mav.command_long_send(link.target_system, link.target_component,
                                                        MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
            self._request_heartbeat()

        self._stream_until(self.armed, timeout, "arming", every=attempt, every_s=0.5)

    def takeoff(self, height: float, *, timeout: float = 60.0) -> None:
        """Climb ``height`` m above the take-off point in OFFBOARD (vertical velocity up to
        :attr:`max_climb`), then hold there for 2 vehicle seconds."""
        h = check.real(height, "take-off height [m]", minimum=0.0, strict=True)
        z0 = self._z
        z_target = z0 - h
        link = self.link
        climb = max(self.max_climb, 1.0)

        def velocity() -> tuple[float, float, float]:
            return (0.0, 0.0, float(np.clip(1.5 * (z_target - self._z), -climb, climb)))

        def state() -> str:
            return (f"climbed {z0 - self._z:.2f} m of {h:g}, in {self.mode_name()}, "
                    f"{'armed' if self.armed() else 'disarmed'}")

        self._stream_until(lambda: self._z <= z_target + 0.05 * h, timeout, f"taking off to {h:g} m", velocity,
                           state=state)
        self.z_hold = z_target
        t0 = link.vehicle_time
        self._stream_until(lambda: link.vehicle_time - t0 >= 2.0, 10.0, "settling after the take-off")

    def hold(self) -> None:
        """PX4 Hold (AUTO.LOITER): hovers where it is without further setpoints."""
        self.set_mode(AUTO, AUTO_LOITER, stream=True)

    def land(self, *, timeout: float = 120.0) -> None:
        self.set_mode(AUTO, AUTO_LAND, stream=False)
        self.wait_for(lambda: not self.armed(), timeout, "landing", every=self._request_heartbeat, every_s=0.0,
                      state=lambda: "still armed")
