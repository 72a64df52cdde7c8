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
        """Switch to an ArduCopter mode by number and wait for the heartbeat to show it."""
        name = COPTER_MODES.get(mode, str(mode))
        result = self.link.command_long(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        if result not in (MAV_RESULT_ACCEPTED, -1):
            raise LinkError(f"the vehicle refused mode {name} (MAV_RESULT {result}){self.last_texts()}")
        self.wait_for(lambda: self.link.heartbeat is not None and int(self.link.heartbeat.custom_mode) == mode,
                      timeout, f"switching to {name}")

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
            link.request_message(MSG_GPS_GLOBAL_ORIGIN)

        # with GPS the origin is set at the first fix; without, when EKF3 takes ours
        self.wait_for(lambda: link.origin is not None, timeout, "waiting for the EKF origin (GPS_GLOBAL_ORIGIN)",
                      every=ask, every_s=1.0)

    def enter_command_mode(self, *, timeout: float = 10.0) -> None:
        self.set_mode(GUIDED, timeout=timeout)

    def arm(self, *, timeout: float = 90.0) -> None:
        link = self.link

        def attempt() -> None:
            texts = [t for _, _, t in list(link.statustexts)[-3:]]
            if any("waiting for home" in t for t in texts):
                self._send_origin()  # EKF3 took the origin before it could use it: send it again
            link.send(lambda mav: mav.command_long_send(link.target_system, link.target_component,
                                                        MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))

        self.wait_for(self.armed, timeout, "arming", every=attempt, every_s=1.0)

    def takeoff(self, height: float, *, timeout: float = 60.0) -> None:
        h = check.real(height, "take-off height [m]", minimum=0.0, strict=True)
        link = self.link
        # Right after arming ArduCopter may refuse a take-off for a moment (its EKF still settling:
        # seen in SITL on a loaded machine after "Arm: Gyros inconsistent" pre-arm failures): ask
        # again, once a vehicle second, for up to TAKEOFF_RETRY_S while the vehicle stays armed.
        t0 = link.vehicle_time
        while True:
            result = link.command_long(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, h)
            if result in (MAV_RESULT_ACCEPTED, -1):
                break
            now = link.vehicle_time
            if not self.armed() or not (math.isfinite(now) and math.isfinite(t0)) or now - t0 >= TAKEOFF_RETRY_S:
                hint = ("; it is already flying: to dock from where it is, fly again with --airborne "
                        "(fly(..., takeoff=None))" if self.flying() else "")
                raise LinkError(f"the vehicle refused the take-off to {h:g} m (MAV_RESULT {result})"
                                f"{self.last_texts()}{hint}")
            link.wait_vehicle_time(1.0)
        z = [math.nan]

        def listen(msg: Any) -> None:
            if msg.get_type() == "LOCAL_POSITION_NED":
                z[0] = -msg.z

        link.add_listener(listen)
        try:
            self.wait_for(lambda: z[0] >= 0.95 * h, timeout, f"taking off to {h:g} m")
        finally:
            link.remove_listener(listen)
        self.hold()
        link.wait_vehicle_time(2.0)  # settle

    def land(self, *, timeout: float = 120.0) -> None:
        self.set_mode(LAND)
        self.wait_for(lambda: not self.armed(), timeout, "landing")
