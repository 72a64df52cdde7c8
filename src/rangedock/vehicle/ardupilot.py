"""ArduPilot Copter behind the :class:`~rangedock.vehicle.autopilot.Autopilot` interface.

Velocity commands are obeyed in GUIDED. Without GPS (optical flow and a rangefinder, as in
the paper) EKF3 has no origin until one is sent (SET_GPS_GLOBAL_ORIGIN), and SITL refuses to
arm for its first 20-30 s ("Accels/Gyros inconsistent"): :meth:`ArduPilot.arm` retries once a
vehicle second and reads the refusals. When commands stop, GUIDED keeps the last velocity for
``GUID_TIMEOUT`` (3 s), then brakes and hovers; hovering at DOCKED is a zero-velocity command
in GUIDED.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, ClassVar

from .. import _validate as check
from ..errors import LinkError
from .autopilot import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Autopilot, register_autopilot
from .contract import MessageLink

__all__ = ["ArduPilot", "COPTER_MODES"]

#: ArduCopter's flight modes by number (custom_mode of its heartbeat).
COPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 7: "CIRCLE",
    9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW",
    19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
    25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}
GUIDED = 4
LAND = 9

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_NAV_TAKEOFF = 22
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_IN_PROGRESS = 5
#: Vehicle seconds during which a refused take-off is asked for again (see :meth:`ArduPilot.takeoff`).
TAKEOFF_RETRY_S = 5.0

# MAVLink message ids the loop asks for
MSG_HEARTBEAT = 0
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_GPS_GLOBAL_ORIGIN = 49
MSG_SIM_STATE = 108


@register_autopilot
class ArduPilot(Autopilot):
    """ArduPilot Copter (GUIDED mode); see the module docstring."""

    name: ClassVar[str] = "ardupilot"
    stream_before_mode: ClassVar[bool] = False

    def __init__(self, link: MessageLink) -> None:
        super().__init__(link)
        self._send_origin: Callable[[], None] = lambda: None

    @classmethod
    def matches(cls, heartbeat: Any) -> bool:
        return heartbeat is not None and int(heartbeat.autopilot) == 3  # MAV_AUTOPILOT_ARDUPILOTMEGA

    def mode_name(self, heartbeat: Any | None = None) -> str:
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        if hb is None:
            return "unknown"
        return COPTER_MODES.get(int(hb.custom_mode), f"mode {int(hb.custom_mode)}")

    def commanding_allowed(self, heartbeat: Any | None = None) -> bool:
        hb = self.link.heartbeat if heartbeat is None else heartbeat
        return hb is not None and int(hb.custom_mode) == GUIDED and self.armed(hb)

    def set_mode(self, mode: int, *, timeout: float = 10.0) -> None:
        """Switch to an ArduCopter mode by number: DO_SET_MODE once a vehicle second (confirmation
        counting up) until the heartbeat shows the mode; :class:`LinkError` when the vehicle refuses
        it or after ``timeout`` vehicle seconds."""
        name = COPTER_MODES.get(mode, str(mode))
        link = self.link
        repeat = _Repeat(link, MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

        def ask() -> None:
            result = repeat.answer()
            if result is not None and result not in (MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED):
                raise LinkError(f"the vehicle refused mode {name} (MAV_RESULT {result}){self.last_texts()}")
            repeat.send()

        self.wait_for(lambda: link.heartbeat is not None and int(link.heartbeat.custom_mode) == mode,
                      timeout, f"switching to {name}", every=ask, state=repeat.state)

    # -- the flight sequence --------------------------------------------------------------
    def request_streams(self, rate_hz: float) -> None:
        rate = check.real(rate_hz, "stream rate [Hz]", minimum=0.0, strict=True)
        link = self.link
        link.request_interval(MSG_LOCAL_POSITION_NED, rate)
        odometry = getattr(link, "odometry_message_id", MSG_LOCAL_POSITION_NED)
        if odometry != MSG_LOCAL_POSITION_NED:  # ODOMETRY (ArduCopter 4.6 refuses it)
            link.request_interval(odometry, rate)
        link.request_interval(MSG_SIM_STATE, rate)  # refused (harmlessly) outside SITL
        link.request_interval(MSG_GLOBAL_POSITION_INT, 10.0)
        link.request_interval(MSG_HEARTBEAT, 10.0)  # a mode change is seen within 0.1 s

    def prepare(self, *, origin: tuple[float, float, float] | None = None, timeout: float = 120.0) -> None:
        self.refuse_if_flying()  # before an origin is sent to an EKF in flight
        link = self.link
        send_origin: Callable[[], None] = lambda: None  # noqa: E731
        if origin is not None:
            lat, lon, alt = (float(x) for x in origin)
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
                raise LinkError(f"origin must be latitude [deg], longitude [deg], altitude [m], got {origin!r}")

            def send_origin() -> None:  # EKF3 takes it only once it has started: resend until seen
                link.send(lambda mav: mav.set_gps_global_origin_send(
                    link.target_system, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
                    int(time.time() * 1e6)))

        self._send_origin = send_origin

        def ask() -> None:
            send_origin()
            link.ask_message(MSG_GPS_GLOBAL_ORIGIN)  # asked again each second: no wait for its answer

        # with GPS the origin is set at the first fix; without, when EKF3 takes ours
        self.wait_for(lambda: link.origin is not None, timeout, "waiting for the EKF origin (GPS_GLOBAL_ORIGIN)",
                      every=ask, every_s=1.0)

    def enter_command_mode(self, *, timeout: float = 10.0) -> None:
        self.set_mode(GUIDED, timeout=timeout)

    def arm(self, *, timeout: float = 90.0) -> None:
        """ARM_DISARM once a vehicle second (refusals are SITL's first 20-30 s of pre-arm checks)
        until the heartbeat's armed flag is set."""
        link = self.link
        repeat = _Repeat(link, MAV_CMD_COMPONENT_ARM_DISARM, 1)

        def attempt() -> None:
            texts = [t for _, _, t in list(link.statustexts)[-3:]]
            if any("waiting for home" in t for t in texts):
                self._send_origin()  # EKF3 took the origin before it could use it: send it again
            repeat.answer()
            repeat.send()

        try:
            self.wait_for(self.armed, timeout, "arming", every=attempt, state=repeat.state)
        finally:
            self.launch_report["arm_sent"] = self.launch_report.get("arm_sent", 0) + repeat.sends

    def takeoff(self, height: float, *, timeout: float = 60.0) -> None:
        """NAV_TAKEOFF, confirmed by the climb (LOCAL_POSITION_NED), not by its acknowledgement
        alone: sent once a vehicle second (confirmation counting up) until it is accepted or the
        vehicle climbs; a vehicle that disarms on the ground meanwhile (ArduCopter's auto-disarm,
        DISARM_DELAY after arming without a take-off: what a lost take-off command leads to) is
        armed again and the take-off sent again, for as long as ``timeout`` vehicle seconds allow.
        Right after arming ArduCopter may refuse a take-off for a moment (its EKF still settling:
        seen in SITL on a loaded machine after "Arm: Gyros inconsistent" pre-arm failures): refusals
        are asked again for up to :data:`TAKEOFF_RETRY_S` while the vehicle stays armed."""
        h = check.real(height, "take-off height [m]", minimum=0.0, strict=True)
        link = self.link
        z = [math.nan]
        started = max(0.3, 0.1 * h)  # the climb has begun: no more take-off commands (one now is refused)
        state = {"accepted": False, "refused": math.nan, "rearms": 0}
        repeat = _Repeat(link, MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, h)

        def listen(msg: Any) -> None:
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == link.target_system:
                z[0] = -msg.z

        def climbing() -> bool:
            return z[0] >= started

        def ask() -> None:
            result = repeat.answer()
            now = link.vehicle_time
            if result == MAV_RESULT_ACCEPTED:
                state["accepted"] = True
            elif result is not None and result != MAV_RESULT_IN_PROGRESS and not climbing():
                state["refused"] = now if math.isnan(state["refused"]) else state["refused"]
                if not self.armed() or not now - state["refused"] < TAKEOFF_RETRY_S:
                    hint = ("; it is already flying: to dock from where it is, fly again with --airborne "
                            "(fly(..., takeoff=None))" if self.flying() else "")
                    raise LinkError(f"the vehicle refused the take-off to {h:g} m (MAV_RESULT {result})"
                                    f"{self.last_texts()}{hint}")
            if not self.armed():
                if climbing():
                    raise LinkError(f"the vehicle disarmed during its take-off, at {z[0]:.1f} m{self.last_texts()}")
                # on the ground, disarmed after arming: the take-off never reached it; again from the arming
                state["rearms"] += 1
                state["accepted"], state["refused"] = False, math.nan
                self.arm(timeout=max(timeout - (now - t0), 1.0) if math.isfinite(now - t0) else timeout)
                now = link.vehicle_time
            if not state["accepted"] and not climbing():
                repeat.send()

        def progress() -> str:
            return f"at {z[0] + 0.0:.2f} m; {repeat.state()}; re-armed {state['rearms']} times"

        t0 = link.vehicle_time
        link.add_listener(listen)
        try:
            self.wait_for(lambda: z[0] >= 0.95 * h, timeout, f"taking off to {h:g} m", every=ask, state=progress)
        finally:
            link.remove_listener(listen)
            self.launch_report.update(takeoff_sent=repeat.sends, takeoff_answered=repeat.answers,
                                      rearms=state["rearms"])
        self.hold()
        link.wait_vehicle_time(2.0)  # settle

    def land(self, *, timeout: float = 120.0) -> None:
        self.set_mode(LAND)
        self.wait_for(lambda: not self.armed(), timeout, "landing")


class _Repeat:
    """One COMMAND_LONG sent again and again by a step that confirms it from the vehicle's state:
    ``confirmation`` counts the sends since the last answer (the command protocol's
    retransmissions), and starts again at 0 after one (a new request)."""

    def __init__(self, link: MessageLink, command: int, *params: float) -> None:
        self.link, self.command, self.params = link, command, params
        self.sends = 0
        self.unanswered = 0
        self.answers = 0
        self.last: int | None = None
        link.acks.pop(command, None)

    def answer(self) -> int | None:
        """The acknowledgement that came since the last call, or None."""
        result = self.link.acks.pop(self.command, None)
        if result is not None:
            self.unanswered = 0
            self.answers += 1
            self.last = result
        return result

    def send(self) -> None:
        self.link.check_signing(self.unanswered)
        self.link.send_command(self.command, *self.params, confirmation=self.unanswered)
        self.sends += 1
        self.unanswered += 1

    def state(self) -> str:
        last = "" if self.last is None else f", the last MAV_RESULT {self.last}"
        return f"{self.sends} sent, {self.answers} answered{last}"
