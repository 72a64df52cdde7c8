"""A UWB module on a serial port: raw capture, the range source of ``fly``, the DISTANCE_SENSOR bridge.

The decoding is :mod:`rangedock.io.uwb` (bytes in, frames out) and the port
:class:`rangedock.io.uwb.port.UwbPort` (pyserial, the ``[uwb]`` extra: reads what has
arrived, polls a DWM1001 in TLV mode, starts ``lec`` in shell mode, raises
:class:`UwbPortLost` when the port disappears); this module is what is done with the frames
on the vehicle (docs/uwb.md):
* :func:`record`: the raw bytes to a file, for ``rangedock uwb decode`` later.
* :class:`UwbRange`: ``fly --range-source uwb``, the module on the companion computer
  feeding the navigator directly.
* :func:`bridge`: each range of one anchor to the autopilot as MAVLink DISTANCE_SENSOR, with
  the bridge's own system/component id, the sensor id and orientation ``fly --range-source
  mavlink`` reads, signal quality from RSSI, invalid readings marked invalid.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, BinaryIO

from numpy.typing import ArrayLike

from .. import _validate as check
from ..errors import LinkError, ParameterError
from ..io.uwb import UwbRange as Reading
from ..io.uwb import ranges_of as pick
from ..io.uwb.port import DEFAULT_BAUD, DWM1001_MODES, UwbPort, UwbPortLost, import_serial
from .connection import import_mavutil
from .contract import Sample
from .signing import SigningKey
from .signing import enable as enable_signing
from .sources import RangeReading, RangeSource, _landmark

__all__ = ["UwbPort", "UwbPortLost", "UwbRangeSource", "BridgeStats", "bridge", "record", "signal_quality",
           "DEFAULT_BAUD", "BRIDGE_SYSTEM_ID", "BRIDGE_COMPONENT_ID", "BRIDGE_ORIENTATION", "DWM1001_MODES",
           "import_serial", "pick"]

#: The bridge's MAVLink ids: a component of the vehicle's system 1, MAV_COMP_ID_ONBOARD_COMPUTER
#: (191): what ``fly --range-source mavlink`` takes by default (``--sensor-system``: the vehicle's
#: own, ``--sensor-component 191``); rangedock fly itself sends as 255/191, a ground station as 255/190.
BRIDGE_SYSTEM_ID = 1
BRIDGE_COMPONENT_ID = 191
#: MAV_SENSOR_ROTATION_CUSTOM: a UWB range points at no body direction, and an orientation of
#: 0-7 (ArduPilot's MAVLink proximity backend) or 25 (its MAVLink rangefinder, RNGFND_ORIENT's
#: default) would make the autopilot take the distance to the beacon for an obstacle or the ground.
BRIDGE_ORIENTATION = 100
MAV_DISTANCE_SENSOR_UNKNOWN = 4
#: RSSI [dBm] mapped onto DISTANCE_SENSOR signal quality 2..100 (below: weak, near the DW1000's
#: sensitivity; above: a strong line-of-sight link); rx_rssi, else fp_rssi.
RSSI_WEAK, RSSI_STRONG = -105.0, -75.0


def signal_quality(r: Reading, min_distance_m: float = 0.0, max_distance_m: float = math.inf) -> int:
    """DISTANCE_SENSOR ``signal_quality`` of a reading: 1 (invalid) for no distance or one outside
    the sensor's range, 2..100 from the RSSI (:data:`RSSI_WEAK` .. :data:`RSSI_STRONG`) or the
    DWM1001's quality factor, 0 (unknown) when the module gives neither."""
    if not r.valid or not min_distance_m <= r.range_m <= max_distance_m:
        return 1
    rssi = r.rx_rssi_dbm if r.rx_rssi_dbm is not None else r.fp_rssi_dbm
    if rssi is not None:
        return int(round(2 + 98 * min(1.0, max(0.0, (rssi - RSSI_WEAK) / (RSSI_STRONG - RSSI_WEAK)))))
    if r.quality is not None:
        return int(min(100, max(2, r.quality)))
    return 0


class UwbRangeSource(RangeSource):
    """``fly --range-source uwb``: the range to one anchor, straight from the module on this computer.

    Each period takes the newest range of the anchor that arrived since the last period (None
    when none did; nan when the module said it has no distance). The first period first drops
    what the port buffered before the docking began (the take-off): stale ranges. When the port is lost the
    periods get None from then on (the navigator's range timeout faults and the vehicle hovers)
    and :attr:`lost` says why.

    Parameters
    ----------
    port : UwbPort
    anchor : int
        The anchor's id (NLink node id or anchor slot; DWM1001 UWB address).
    tag : int, optional
        Only ranges measured by this tag (several tags on one console).
    landmark_height, landmark_ned
        As :class:`rangedock.vehicle.sources.MavlinkRange`.
    """

    name = "uwb"

    def __init__(self, port: UwbPort, anchor: int, *, tag: int | None = None, landmark_height: float = 0.0,
                 landmark_ned: ArrayLike | None = None) -> None:
        self.port = port
        self.anchor = check.count(anchor, "anchor id", minimum=0)
        self.tag = None if tag is None else check.count(tag, "tag id", minimum=0)
        self.landmark_height = check.real(landmark_height, "landmark height [m]")
        self.landmark = None if landmark_ned is None else _landmark(landmark_ned)
        self.lost: str | None = None
        self.readings = 0
        self._started = False

    def read(self, sample: Sample, k: int) -> RangeReading:
        h = float(sample.position[2] + self.landmark_height)
        if self.lost is not None:
            return RangeReading(None, h, self.landmark)
        try:
            if not self._started:
                self._started = True
                self.port.discard_input()
            got = pick(self.port.read_frames(), self.anchor, self.tag)
        except UwbPortLost as exc:
            self.lost = str(exc)
            return RangeReading(None, h, self.landmark)
        if not got:
            return RangeReading(None, h, self.landmark)
        self.readings += 1
        r = got[-1]
        return RangeReading(r.range_m if r.valid else math.nan, h, self.landmark)

    def close(self) -> None:
        self.port.close()


@dataclass
class BridgeStats:
    """What a bridge did: frames decoded, DISTANCE_SENSOR messages sent (of them invalid), bytes read."""

    frames: int = 0
    sent: int = 0
    invalid: int = 0
    bytes_read: int = 0
    counts: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"frames": self.frames, "sent": self.sent, "invalid": self.invalid, "bytes_read": self.bytes_read,
                "counts": self.counts}


def bridge(port: UwbPort, connection: str, anchor: int, *, tag: int | None = None, sensor_id: int = 0,
           system_id: int = BRIDGE_SYSTEM_ID, component_id: int = BRIDGE_COMPONENT_ID,
           orientation: int = BRIDGE_ORIENTATION, min_distance_m: float = 0.1, max_distance_m: float = 300.0,
           covariance: int = 255, stats: BridgeStats | None = None,
           stop: Callable[[], bool] | None = None, signing_key: SigningKey | None = None) -> BridgeStats:
    """Send each range of ``anchor`` to the autopilot at ``connection`` as DISTANCE_SENSOR, as it arrives.

    ``current_distance`` [cm] of the range, ``time_boot_ms`` the bridge's own clock (ms since
    it started), ``type`` MAV_DISTANCE_SENSOR_UNKNOWN (there is no UWB type), ``id``
    ``sensor_id``, ``orientation``, ``covariance`` [cm^2] (255: unknown), ``signal_quality``
    from :func:`signal_quality`. A reading the module marks as none, or outside
    ``min_distance_m``..``max_distance_m``, is sent with ``current_distance`` 0 (below the
    minimum) and signal quality 1 (invalid), so that the receiver counts a failed reading rather
    than a gap. A HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) goes out once a second so routers learn
    the bridge. With ``signing_key`` every message is signed (MAVLink 2 signing: a vehicle with a key
    ignores unsigned ones on its telemetry ports). Runs until ``stop()`` is true; :class:`UwbPortLost`
    when the module goes away, :class:`LinkError` when the autopilot's link does.
    """
    anchor = check.count(anchor, "anchor id", minimum=0)
    for value, name, top in ((sensor_id, "sensor id", 255), (system_id, "system id", 255),
                             (component_id, "component id", 255), (orientation, "orientation", 255),
                             (covariance, "covariance", 255)):
        check.count(value, name, minimum=0)
        if value > top:
            raise ParameterError(f"{name} must be at most {top} (a MAVLink uint8), got {value}")
    if not 0 <= min_distance_m < max_distance_m <= 655.35:
        raise ParameterError(f"need 0 <= min distance < max distance <= 655.35 m (uint16 cm), got "
                             f"{min_distance_m:g}, {max_distance_m:g}")
    mavutil = import_mavutil()
    try:
        conn = mavutil.mavlink_connection(connection, source_system=system_id, source_component=component_id,
                                          dialect="ardupilotmega", autoreconnect=False)
    except (OSError, ConnectionError) as exc:
        raise LinkError(f"cannot connect to {connection!r}: {exc}") from None
    if signing_key is not None:
        enable_signing(conn, signing_key)
    mav = conn.mav
    stats = BridgeStats() if stats is None else stats
    t0 = time.monotonic()
    last_beat = -math.inf
    lo, hi = int(round(min_distance_m * 100)), int(round(max_distance_m * 100))
    try:
        while stop is None or not stop():
            frames = port.read_frames(0.05)
            stats.frames += len(frames)
            stats.bytes_read = port.bytes_read
            now = time.monotonic()
            try:
                if now - last_beat >= 1.0:
                    last_beat = now
                    mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                                       mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                for r in pick(frames, anchor, tag):
                    q = signal_quality(r, min_distance_m, max_distance_m)
                    cm = 0 if q == 1 else int(round(r.range_m * 100))
                    stats.invalid += q == 1
                    mav.distance_sensor_send(int((now - t0) * 1000) & 0xFFFFFFFF, lo, hi, cm,
                                             MAV_DISTANCE_SENSOR_UNKNOWN, sensor_id, orientation, covariance,
                                             0.0, 0.0, [0.0, 0.0, 0.0, 0.0], q)
                    stats.sent += 1
                while conn.recv_match(blocking=False) is not None:  # the autopilot's stream: drained, unused
                    pass
            except (OSError, ConnectionError) as exc:
                raise LinkError(f"the link to {connection!r} failed: {exc}") from None
    finally:
        stats.counts = port.decoder.counts.to_dict()["counts"]
        try:
            conn.close()
        except OSError:
            pass
    return stats


def record(port: UwbPort, out: BinaryIO, *, duration: float | None = None,
           stop: Callable[[], bool] | None = None) -> int:
    """Copy the port's raw bytes to ``out`` (flushed at every read) until ``duration`` wall
    seconds have passed or ``stop()``; returns the bytes written. :class:`UwbPortLost` when the
    module goes away (what was read before is in ``out``)."""
    t_end = math.inf if duration is None else time.monotonic() + check.real(duration, "duration [s]", minimum=0.0)
    written = 0
    while time.monotonic() < t_end and (stop is None or not stop()):
        data = port.read_raw(0.1)
        if data:
            out.write(data)
            out.flush()
            written += len(data)
    return written
