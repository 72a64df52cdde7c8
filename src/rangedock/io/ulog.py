"""PX4 ULog flight logs as range logs: ``read_ulog("flight.ulg")`` (needs the ``px4`` extra: pyulog).

A PX4 flight log holds everything a replay needs, as uORB topics (docs/px4.md):

* **ranges**: ``distance_sensor``, one instance per sensor. A UWB range reaches PX4 as a MAVLink
  DISTANCE_SENSOR message from the UWB bridge (or from ``rangedock fly``); PX4 logs it as an
  instance with its own ``device_id`` and the message's ``orientation``. A downward rangefinder
  (orientation 25, which EKF2 fuses for height; PX4's SIH simulates one) is another instance.
  Choose the UWB one by instance number, device id or orientation; with none given, the only
  instance that is not downward is taken, and an ambiguous log is refused with the list of
  instances present. Samples the sensor flagged invalid (``signal_quality`` 0; PX4 logs MAVLink's
  "invalid signal", 1, as 0) are left out: ``rangedock fly`` announces its range that way before
  the docking starts, so that PX4's logger, which subscribes to a new instance some 0.5 s after
  its first message, has every range of the flight.
* **odometry**: ``vehicle_local_position`` x, y, z (the EKF's local NED frame), the latest
  sample published at or before each range's stamp (PX4 stamps a range when it arrives, so it
  was measured on a position already published; interpolating at the stamp would take a later
  one), with the truth at that sample's time: the position form of rangedock's log.
* **truth** where the log has it (PX4 SITL's SIH logs its ground truth):
  ``vehicle_global_position_groundtruth`` (lat, lon, alt) projected about the EKF's origin
  (``ref_lat, ref_lon, ref_alt`` of ``vehicle_local_position``, PX4's azimuthal equidistant
  projection), so that the true position is in the same local NED frame as a landmark given as
  a point of that frame (``rangedock fly --landmark-ned``). Falls back to
  ``vehicle_local_position_groundtruth``, shifted from its own origin to the EKF's.
* **landmark**: not in the log; give it (``landmark=(north, east, down)`` in the EKF's local
  frame) to score the replay.

Times are PX4's boot time (``timestamp``, microseconds), in seconds: vehicle time, which in SITL
with a speed factor runs faster than the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LogError
from .logs import RangeLog

__all__ = ["read_ulog", "distance_sensors", "RangeSensor", "DOWNWARD", "EARTH_RADIUS_M", "project"]

#: MAV_SENSOR_ROTATION_PITCH_270: a downward rangefinder, fused by EKF2 for height (not a UWB range).
DOWNWARD = 25

#: PX4's CONSTANTS_RADIUS_OF_EARTH [m] (its map projection uses a sphere of this radius).
EARTH_RADIUS_M = 6371000.0

_TOPICS = [
    "distance_sensor",
    "vehicle_local_position",
    "vehicle_global_position_groundtruth",
    "vehicle_local_position_groundtruth",
]


@dataclass(frozen=True)
class RangeSensor:
    """One ``distance_sensor`` instance of a ULog."""

    instance: int
    device_id: int
    orientation: int
    samples: int  #: valid samples (not flagged invalid)
    median_m: float

    def describe(self) -> str:
        kind = " (downward rangefinder)" if self.orientation == DOWNWARD else ""
        return (f"instance {self.instance}: device_id {self.device_id}, orientation {self.orientation}{kind}, "
                f"{self.samples} samples, median {self.median_m:.2f} m")


def _pyulog() -> Any:
    try:
        import pyulog
    except ImportError as exc:
        raise ImportError(
            "reading a PX4 ULog needs pyulog: pip install 'rangedock[px4]'"
        ) from exc
    return pyulog


def _open(path: str | Path, topics: Sequence[str]) -> Any:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such ULog file")
    pyulog = _pyulog()
    try:
        with open(path, "rb") as handle:  # closed even when pyulog gives up half way
            return pyulog.ULog(handle, list(topics))
    except Exception as exc:  # pyulog raises bare Exception / struct.error / IndexError on bad input
        raise LogError(f"{path}: not a readable PX4 ULog ({type(exc).__name__}: {exc})") from None


def _datasets(ulog: Any, name: str) -> list[Any]:
    return sorted((d for d in ulog.data_list if d.name == name), key=lambda d: d.multi_id)


def _sensor_info(ds: Any) -> RangeSensor:
    d = ds.data
    dist = np.asarray(d["current_distance"], dtype=float)
    if "signal_quality" in d:  # the samples the sensor did not flag invalid
        dist = dist[np.asarray(d["signal_quality"]) != 0]
    return RangeSensor(
        instance=int(ds.multi_id),
        device_id=int(np.bincount(np.asarray(d["device_id"], dtype=np.int64)).argmax()) if len(d["device_id"]) else 0,
        orientation=int(np.bincount(np.asarray(d["orientation"], dtype=np.int64)).argmax())
        if len(d["orientation"]) else -1,
        samples=int(dist.shape[0]),
        median_m=float(np.median(dist)) if len(dist) else math.nan,
    )


def distance_sensors(path: str | Path) -> list[RangeSensor]:
    """The ``distance_sensor`` instances of a ULog (to choose the UWB one for :func:`read_ulog`)."""
    ulog = _open(path, ["distance_sensor"])
    return [_sensor_info(ds) for ds in _datasets(ulog, "distance_sensor")]


def _choose_sensor(
    sensors: list[tuple[RangeSensor, Any]],
    where: str,
    instance: int | None,
    device_id: int | None,
    orientation: int | None,
) -> tuple[RangeSensor, Any]:
    if not sensors:
        raise LogError(
            f"{where}: the log has no distance_sensor topic, so no range to replay (a UWB range reaches "
            "PX4 as MAVLink DISTANCE_SENSOR messages; docs/px4.md)"
        )
    listing = "; ".join(s.describe() for s, _ in sensors)
    chosen = [
        (s, ds) for s, ds in sensors
        if (instance is None or s.instance == instance)
        and (device_id is None or s.device_id == device_id)
        and (orientation is None or s.orientation == orientation)
    ]
    given = instance is not None or device_id is not None or orientation is not None
    if not given:
        chosen = [(s, ds) for s, ds in sensors if s.orientation != DOWNWARD and s.samples > 0]
        if len(chosen) != 1:
            why = "none that is not a downward rangefinder" if not chosen else f"{len(chosen)} that are not downward"
            raise LogError(
                f"{where}: which distance_sensor carries the UWB range? The log holds {why}: {listing}; "
                "choose one by instance, device id or orientation (--range-instance, --range-device-id, "
                "--range-orientation)"
            )
    elif len(chosen) != 1:
        what = ", ".join(
            f"{n} {v}" for n, v in (("instance", instance), ("device_id", device_id), ("orientation", orientation))
            if v is not None
        )
        problem = "no distance_sensor has" if not chosen else f"{len(chosen)} distance_sensor instances have"
        raise LogError(f"{where}: {problem} {what}; the log holds {listing}")
    return chosen[0]


def project(
    lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64], ref_lat_deg: Any, ref_lon_deg: Any
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """North, east [m] of (lat, lon) about (ref_lat, ref_lon): PX4's azimuthal equidistant
    projection (``MapProjection::project``, sphere of :data:`EARTH_RADIUS_M`)."""
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    rlat = np.radians(np.asarray(ref_lat_deg, dtype=float))
    rlon = np.radians(np.asarray(ref_lon_deg, dtype=float))
    cos_dlon = np.cos(lon - rlon)
    arg = np.clip(np.sin(rlat) * np.sin(lat) + np.cos(rlat) * np.cos(lat) * cos_dlon, -1.0, 1.0)
    c = np.arccos(arg)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(np.abs(c) > 1e-12, c / np.sin(np.where(np.abs(c) > 1e-12, c, 1.0)), 1.0)
    north = k * (np.cos(rlat) * np.sin(lat) - np.sin(rlat) * np.cos(lat) * cos_dlon) * EARTH_RADIUS_M
    east = k * np.cos(lat) * np.sin(lon - rlon) * EARTH_RADIUS_M
    return north, east


def _hold(t_src: NDArray[np.float64], values: NDArray[Any], t: NDArray[np.float64]) -> NDArray[Any]:
    """Zero-order hold: the last value at or before each t (the first one before it starts)."""
    idx = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 1)
    return values[idx]


def _interp(t_src: NDArray[np.float64], values: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.column_stack([np.interp(t, t_src, values[:, i]) for i in range(values.shape[1])])


def _truth(ulog: Any, t: NDArray[np.float64], ref: dict[str, NDArray[Any]] | None) -> tuple[NDArray[Any] | None, str]:
    """True position at t in the EKF's local frame, and where it came from ("" when the log has none)."""
    gpos = _datasets(ulog, "vehicle_global_position_groundtruth")
    lpos = _datasets(ulog, "vehicle_local_position_groundtruth")
    if ref is None:
        return None, ""
    if gpos and len(gpos[0].data["timestamp"]) >= 2:
        d = gpos[0].data
        ts = np.asarray(d["timestamp"], dtype=float) * 1e-6
        lat = np.interp(t, ts, np.asarray(d["lat"], dtype=float))
        lon = np.interp(t, ts, np.asarray(d["lon"], dtype=float))
        alt = np.interp(t, ts, np.asarray(d["alt"], dtype=float))
        north, east = project(lat, lon, ref["lat"], ref["lon"])
        return np.column_stack([north, east, -(alt - ref["alt"])]), "vehicle_global_position_groundtruth"
    if lpos and len(lpos[0].data["timestamp"]) >= 2:
        d = lpos[0].data
        ts = np.asarray(d["timestamp"], dtype=float) * 1e-6
        xyz = _interp(ts, np.column_stack([np.asarray(d[a], dtype=float) for a in "xyz"]), t)
        g_lat = _hold(ts, np.asarray(d["ref_lat"], dtype=float), t)
        g_lon = _hold(ts, np.asarray(d["ref_lon"], dtype=float), t)
        g_alt = _hold(ts, np.asarray(d["ref_alt"], dtype=float), t)
        dn, de = project(g_lat, g_lon, ref["lat"], ref["lon"])  # the truth frame's origin in the EKF frame
        shift = np.column_stack([dn, de, -(g_alt - ref["alt"])])
        return xyz + shift, "vehicle_local_position_groundtruth"
    return None, ""


def _point(value: Sequence[float] | None, name: str) -> NDArray[np.float64] | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise LogError(f"{name} must be three finite numbers north, east, down [m] in the local frame, got {value!r}")
    return arr


def read_ulog(
    path: str | Path,
    *,
    range_instance: int | None = None,
    range_device_id: int | None = None,
    range_orientation: int | None = None,
    landmark: Sequence[float] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    planar: bool = False,
) -> RangeLog:
    """A PX4 ULog as a :class:`~rangedock.io.logs.RangeLog`, one row per range (see the module doc).

    Parameters
    ----------
    path : str or Path
        The ``.ulg`` file.
    range_instance, range_device_id, range_orientation : int, optional
        Which ``distance_sensor`` carries the UWB range (any of them; together they must pick
        exactly one). None of them: the only instance that is not a downward rangefinder.
    landmark : (north, east, down), optional
        The landmark's position in the EKF's local NED frame [m], for scoring (the log cannot know it).
    start_s, end_s : float, optional
        Keep only the ranges in this window of vehicle time [s] (PX4's boot time).
    planar : bool
        Section VI's planar form: the range reduced to the planar distance
        ``sqrt(max(r^2 - q_z^2, 0))`` with the relative height ``q_z = z - landmark_down`` of the
        EKF's height (as the paper's vehicle knew the landmark's height), and the odometry's
        horizontal part x, y. Needs ``landmark``.

    Returns
    -------
    RangeLog
        ``layout="ulog"``, odometry as positions (x, y, z of ``vehicle_local_position``), ground
        truth where the log has it, ``meta`` naming the sensor and the truth's topic.

    Raises
    ------
    LogError
        Not a ULog; no ``distance_sensor`` or no ``vehicle_local_position``; the sensor options
        match none or several instances (the message lists the instances present); no range in
        the window.
    FileNotFoundError
        No such file.
    ImportError
        pyulog is not installed (the ``px4`` extra).
    """
    where = str(path)
    lm = _point(landmark, "landmark")
    if planar and lm is None:
        raise LogError("planar needs the landmark (its down coordinate gives the relative height)")
    ulog = _open(path, _TOPICS)
    sensors = [(_sensor_info(ds), ds) for ds in _datasets(ulog, "distance_sensor")]
    sensor, ds = _choose_sensor(sensors, where, range_instance, range_device_id, range_orientation)
    t = np.asarray(ds.data["timestamp"], dtype=float) * 1e-6
    rng = np.asarray(ds.data["current_distance"], dtype=float)
    if "signal_quality" in ds.data:  # 0: the sensor itself says invalid (-1 unknown, 1-100 valid)
        valid = np.asarray(ds.data["signal_quality"]) != 0
        t, rng = t[valid], rng[valid]
    order = np.argsort(t, kind="stable")
    t, rng = t[order], rng[order]

    local = _datasets(ulog, "vehicle_local_position")
    if not local or len(local[0].data["timestamp"]) < 2:
        raise LogError(f"{where}: the log has no vehicle_local_position (the EKF's position), so no odometry")
    lp = local[0].data
    t_lp = np.asarray(lp["timestamp"], dtype=float) * 1e-6
    keep = (t >= t_lp[0]) & (t <= t_lp[-1])
    if start_s is not None:
        keep &= t >= float(start_s)
    if end_s is not None:
        keep &= t <= float(end_s)
    if not keep.any():
        window = f"{start_s if start_s is not None else t_lp[0]:.1f}-{end_s if end_s is not None else t_lp[-1]:.1f} s"
        span = f"{t[0]:.1f}-{t[-1]:.1f} s" if t.size else "none"
        raise LogError(
            f"{where}: no range of distance_sensor instance {sensor.instance} in {window} with a local "
            f"position (ranges at {span}, local position at {t_lp[0]:.1f}-{t_lp[-1]:.1f} s)"
        )
    t, rng = t[keep], rng[keep]
    # the EKF position PX4 had published when it stamped the range (at or before; the stamp is the arrival:
    # the range was measured, or computed by the sender, on a position already published, never
    # on a later one); interpolating at the stamp took one up to a lockstep step later, which the
    # estimator in its transient turned into decimetres of landmark error
    idx = np.clip(np.searchsorted(t_lp, t, side="right") - 1, 0, len(t_lp) - 1)
    odometry = np.column_stack([np.asarray(lp[a], dtype=float) for a in "xyz"])[idx]
    t_odometry = t_lp[idx]
    ref = {
        "lat": _hold(t_lp, np.asarray(lp["ref_lat"], dtype=float), t),
        "lon": _hold(t_lp, np.asarray(lp["ref_lon"], dtype=float), t),
        "alt": _hold(t_lp, np.asarray(lp["ref_alt"], dtype=float), t),
    } if {"ref_lat", "ref_lon", "ref_alt"} <= set(lp) else None
    truth, truth_topic = _truth(ulog, t_odometry, ref)  # the true position at the odometry's time
    if planar:
        assert lm is not None
        rng = np.sqrt(np.maximum(rng**2 - (odometry[:, 2] - lm[2]) ** 2, 0.0))
        odometry = odometry[:, :2]
    meta: dict[str, Any] = {
        "planar": bool(planar),
        "range_instance": sensor.instance,
        "range_device_id": sensor.device_id,
        "range_orientation": sensor.orientation,
        "truth": truth_topic,
    }
    return RangeLog(
        t=t,
        range=rng,
        odometry=odometry,
        odometry_kind="position",
        true_position=truth,
        landmark_position=None if lm is None or truth is None else np.tile(lm, (t.shape[0], 1)),
        layout="ulog",
        source=where,
        meta=meta,
    )
