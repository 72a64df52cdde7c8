"""ROS bags in and out: ROS 1 ``.bag``, ROS 2 sqlite3 and ROS 2 mcap (docs/log-format.md, "ROS bags").

Read and written with the pure-Python ``rosbags`` library (the ``ros`` extra: no ROS install).

Reading (:func:`read_bag`, or :func:`rangedock.io.read_range_log` for any log) turns the messages of a few
topics into a :class:`~rangedock.io.logs.RangeLog`, its ``report`` the :class:`BagReport`:

* **ranges**: ``sensor_msgs/msg/Range`` (the anchor is ``header.frame_id``: ``"anchor_2"`` or
  ``"2"`` is anchor 2) or ``std_msgs/msg/Float32`` / ``Float64`` (no header: one anchor, the bag
  time is the stamp). One row of the log per range message kept.
* **odometry**: the position of ``nav_msgs/msg/Odometry``, ``geometry_msgs/msg/PoseStamped``,
  ``PoseWithCovarianceStamped`` or ``PointStamped``, in that message's frame (one frame per topic).
  The position at each range's time is the **linear interpolation** between the two poses
  around it (exact when a pose has the range's stamp); a range before the first pose or after
  the last is dropped and counted (``outside_span``): no extrapolation.
* **truth** (optional): the true vehicle position, the same types, interpolated the same way
  (a range outside the truth's span is dropped too, so every row is scored; a tick of the input
  topic is kept, scored against the truth held at its first / last value).
* **landmark** (optional): the true landmark, either a fixed point (``landmark=``) or a topic of
  the same types (``landmark_topic=``, or ``landmark_topic + "/" + frame`` per anchor), held at
  its first / last value outside its span.
* **input topic** of the ``rangedock ros2`` node (``std_msgs/msg/Float64MultiArray``, data
  ``[t_s, distance_m, dx_m, dy_m(, dz_m)]``, distance NaN for a tick without a range): one row
  per tick with that displacement, exactly what the node's navigator was fed.

Stamps come from ``header.stamp`` (``stamp="header"``, the default) or from the time the bag
recorded the message (``stamp="bag"``). Messages are sorted by stamp; the report
(:class:`BagReport`) counts, per topic, those out of order, duplicated (same stamp and frame
as an earlier one: the first is kept), with a zero stamp (dropped: an unset stamp), with a bad
value (a NaN or negative range is kept, the navigator rejects it; a non-finite position is
dropped), to another anchor, and outside the time span of the odometry or truth. None of these is an error; an unknown
topic, a topic of a type that is not read, an empty result or several anchors with none chosen
are (:class:`~rangedock.errors.LogError`, naming what the bag holds).

A ``Range`` carries a float32: a float32 is read as the shortest decimal that names it (1.31f
is 1.31, not 1.3099999428), so a range recorded to the millimetre comes back exactly.

Writing (:func:`write_bag`) is the inverse, chosen by the path: ``.bag`` a ROS 1 bag, ``.mcap``
a single ROS 2 mcap file, ``.db3`` a single ROS 2 sqlite3 file, any other path (no suffix) a
ROS 2 bag folder (``metadata.yaml`` beside ``<name>.db3``, or ``<name>.mcap`` with
``storage="mcap"``), the layout ``ros2 bag record`` makes. Reading what was written gives the
same log back.

Time base. A bag's times are integer nanoseconds since the Unix epoch, and ROS reads a stamp of
0 as "unset" (ROS 1 refuses times below ``ros::TIME_MIN``). :func:`write_bag` stamps the log's
``t = 0`` at :data:`BAG_EPOCH_NS` (2018-10-01T00:00:00Z) unless told otherwise
(``time_origin_ns``; a log read from a bag keeps its own origin, a log whose times are already
Unix times is written as it is), so no stamp is 0. :func:`read_bag` gives ``t`` in seconds
since midnight (UTC) of the day of the first range, ``meta["time_origin_ns"]`` that midnight:
the subtraction is done on the integer nanoseconds, so an epoch-scale stamp loses no precision
(``ns / 1e9`` of a 2026 stamp rounds to 2.4e-7 s), and a bag written by rangedock reads back
with the log's own ``t``.
"""

from __future__ import annotations

import contextlib
import math
import re
import shutil
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._outputs import write_file
from ..errors import LogError
from .logs import RangeLog

#: The bag time of ``t = 0`` for a log whose times start from 0 (a simulation): 2018-10-01T00:00:00Z
#: (the week of IROS 2018), in nanoseconds since the Unix epoch. A whole UTC day, so that
#: :func:`read_bag` gives the written ``t`` back exactly.
BAG_EPOCH_NS = 1_538_352_000 * 1_000_000_000
_DAY_NS = 86_400 * 1_000_000_000

__all__ = [
    "BagReport",
    "read_bag",
    "write_bag",
    "bag_format",
    "is_bag",
    "RANGE_TYPES",
    "POSITION_TYPES",
    "INPUT_TYPE",
    "INPUT_LABELS",
]

#: Message types read as ranges.
RANGE_TYPES: tuple[str, ...] = ("sensor_msgs/msg/Range", "std_msgs/msg/Float32", "std_msgs/msg/Float64")
#: Message types read as positions (odometry, truth, landmark).
POSITION_TYPES: tuple[str, ...] = (
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/PointStamped",
)
#: The type of the ``rangedock ros2`` node's input topic.
INPUT_TYPE = "std_msgs/msg/Float64MultiArray"
#: ``layout.dim[0].label`` of the input topic, planar and 3D.
INPUT_LABELS: tuple[str, ...] = ("t_s,distance_m,dx_m,dy_m", "t_s,distance_m,dx_m,dy_m,dz_m")

_ROS_EXTRA = "reading or writing ROS bags needs the rosbags library: pip install 'rangedock[ros]'"
_BAG_SUFFIXES = (".bag", ".mcap", ".db3")
_COUNTS = ("messages", "used", "out_of_order", "duplicate", "zero_stamp", "bad_value", "other_anchor",
           "outside_span", "malformed")

Stamp = Literal["header", "bag"]


def _rosbags() -> Any:
    try:
        import rosbags.highlevel  # noqa: F401
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise ImportError(_ROS_EXTRA) from None
    return rosbags


# -- what a path is ---------------------------------------------------------------------------
def bag_format(path: str | Path) -> str:
    """``"ros1"``, ``"ros2-sqlite3"`` or ``"ros2-mcap"`` for a path that names a bag, else ``""``.

    A ``.bag`` file is ROS 1; a ``.db3`` or ``.mcap`` file is a ROS 2 storage file; a folder
    with a ``metadata.yaml`` is a ROS 2 bag (its storage from the files in it).
    """
    p = Path(path)
    if p.is_dir():
        if not (p / "metadata.yaml").is_file():
            return ""
        return "ros2-mcap" if any(p.glob("*.mcap")) else "ros2-sqlite3"
    return {".bag": "ros1", ".db3": "ros2-sqlite3", ".mcap": "ros2-mcap"}.get(p.suffix.lower(), "")


def is_bag(path: str | Path) -> bool:
    """True when :func:`read_bag` is the reader for ``path`` (see :func:`bag_format`)."""
    return bag_format(path) != ""


# -- the report -------------------------------------------------------------------------------
@dataclass
class BagReport:
    """What :func:`read_bag` did with the messages of each topic it read.

    Attributes
    ----------
    source : str
    format : str
        ``"ros1"``, ``"ros2-sqlite3"`` or ``"ros2-mcap"``.
    stamp : {"header", "bag"}
    anchor : str or None
        The ``frame_id`` of the ranges kept (None for header-less ranges and the input topic).
    frames : dict of str to str
        The frame of each position topic.
    counts : dict of str to dict of str to int
        Per topic: ``messages`` (in the bag), ``used``, and the reasons others were not used or
        are flagged: ``out_of_order`` (stamp earlier than one before it; sorted, still used),
        ``duplicate`` (same stamp and frame as an earlier message; dropped), ``zero_stamp``
        (header stamp 0; dropped), ``bad_value`` (NaN or negative range: kept, the navigator
        rejects it; non-finite position: dropped), ``other_anchor`` (dropped),
        ``outside_span`` (a range outside the time span of the odometry or the truth: dropped;
        an input-topic tick outside the truth's span: kept, scored against the truth's end),
        ``malformed`` (an input-topic message of the wrong length or label; dropped).
    """

    source: str
    format: str
    stamp: str
    anchor: str | None = None
    frames: dict[str, str] = field(default_factory=dict)
    counts: dict[str, dict[str, int]] = field(default_factory=dict)

    #: The key of the report in a JSON summary (:class:`~rangedock.io.logs.ReadReport`).
    name = "bag"

    def topic(self, name: str) -> dict[str, int]:
        return self.counts.setdefault(name, dict.fromkeys(_COUNTS, 0))

    def lines(self) -> list[str]:
        """One line per topic: the messages, how many were used and every non-zero count."""
        out = []
        for name, c in self.counts.items():
            extra = [f"{c[k]} {k.replace('_', ' ')}" for k in _COUNTS[2:] if c.get(k)]
            tail = f" ({', '.join(extra)})" if extra else ""
            out.append(f"{name}: {c['messages']} messages, {c['used']} used{tail}")
        return out

    def describe(self) -> list[str]:
        """The bag, its format, stamps and anchor, then :meth:`lines` indented (what ``rangedock
        replay`` prints)."""
        head = f"bag {self.source} ({self.format}, {self.stamp} stamps" + (
            f", anchor {self.anchor}" if self.anchor else "") + "):"
        return [head, *(f"  {line}" for line in self.lines())]

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "format": self.format, "stamp": self.stamp, "anchor": self.anchor,
                "frames": dict(self.frames), "counts": {k: dict(v) for k, v in self.counts.items()}}


# -- reading ----------------------------------------------------------------------------------
@dataclass
class _Series:
    """One topic's messages, kept in bag order: stamps [ns], values, frames."""

    topic: str
    msgtype: str
    stamps: list[int] = field(default_factory=list)
    values: list[Any] = field(default_factory=list)
    frames: list[str] = field(default_factory=list)
    zero: int = 0


def _f32(value: float) -> float:
    """A float32 as the shortest decimal naming it (1.31f -> 1.31); float64 values unchanged."""
    v = float(value)
    if not math.isfinite(v):
        return v
    return float(str(np.float32(v)))


def _position(msg: Any, msgtype: str) -> tuple[float, float, float]:
    if msgtype == "nav_msgs/msg/Odometry" or msgtype == "geometry_msgs/msg/PoseWithCovarianceStamped":
        p = msg.pose.pose.position
    elif msgtype == "geometry_msgs/msg/PoseStamped":
        p = msg.pose.position
    else:  # PointStamped
        p = msg.point
    return (float(p.x), float(p.y), float(p.z))


def _stamp_ns(msg: Any) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _open_reader(path: Path, where: str) -> Any:
    rb = _rosbags()
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise FileNotFoundError(f"{where}: no such bag")
    if not is_bag(path):
        raise LogError(
            f"{where}: not a bag: a ROS 1 bag ends in .bag, a ROS 2 bag is a folder with metadata.yaml "
            "or a .db3 / .mcap file"
        )
    try:
        reader = rb.highlevel.AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except FileNotFoundError:
        raise
    except Exception as exc:  # rosbags raises its own ReaderError / AnyReaderError, sqlite and yaml errors
        raise LogError(f"{where}: cannot read the bag: {exc}") from None
    return reader


def _collect(reader: Any, wanted: dict[str, tuple[str, ...]], stamp: Stamp, where: str,
             progress: Any = None) -> dict[str, _Series]:
    """Deserialize the wanted topics (topic -> accepted types) into series, in bag order."""
    topics = {c.topic: c.msgtype for c in reader.connections}
    listing = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
    for topic, types in wanted.items():
        if topic not in topics:
            raise LogError(f"{where}: no topic {topic}; the bag holds {listing}")
        if topics[topic] not in types:
            raise LogError(
                f"{where}: topic {topic} is {topics[topic]}; rangedock reads it as one of {', '.join(types)}"
            )
    series = {t: _Series(t, topics[t]) for t in wanted}
    conns = [c for c in reader.connections if c.topic in wanted]
    total = sum(int(getattr(c, "msgcount", 0) or 0) for c in conns)
    bar = contextlib.nullcontext(None) if progress is None else progress(total, "messages")
    with bar as b:
        _read_messages(reader, conns, series, stamp, where, None if b is None else b.update)
    return series


def _read_messages(reader: Any, conns: list[Any], series: dict[str, _Series], stamp: Stamp, where: str,
                   update: Any) -> None:
    done = 0
    try:
        for conn, bag_ns, raw in reader.messages(connections=conns):
            done += 1
            if update is not None and done % 2000 == 0:
                update(2000)
            s = series[conn.topic]
            msg = reader.deserialize(raw, conn.msgtype)
            hdr = getattr(msg, "header", None)
            if stamp == "bag" or hdr is None:
                ns = int(bag_ns)
            else:
                ns = _stamp_ns(msg)
                if ns == 0 and bag_ns != 0:  # unset; a log starting at t = 0 has its bag time 0 too
                    s.zero += 1
                    continue
            if conn.msgtype == "sensor_msgs/msg/Range":
                value: Any = _f32(msg.range)
            elif conn.msgtype == "std_msgs/msg/Float32":
                value = _f32(msg.data)
            elif conn.msgtype == "std_msgs/msg/Float64":
                value = float(msg.data)
            elif conn.msgtype == INPUT_TYPE:
                dims = list(msg.layout.dim)
                value = (np.asarray(msg.data, dtype=float).copy(), dims[0].label if dims else "")
            else:
                value = _position(msg, conn.msgtype)
            s.stamps.append(ns)
            s.values.append(value)
            s.frames.append("" if hdr is None else str(hdr.frame_id))
    except Exception as exc:  # a message that does not deserialize: the bag is damaged
        raise LogError(f"{where}: cannot read the messages of the bag: {exc}") from None


def _order(s: _Series, report: BagReport, *, key_frames: bool) -> NDArray[np.int64]:
    """Indices of s's messages sorted by stamp (stable), duplicates (same stamp, same frame when
    ``key_frames``) dropped; counts out_of_order, duplicate and zero_stamp."""
    c = report.topic(s.topic)
    c["zero_stamp"] += s.zero
    c["messages"] += s.zero + len(s.stamps)
    stamps = np.asarray(s.stamps, dtype=np.int64)
    if stamps.size == 0:
        return np.zeros(0, dtype=np.int64)
    running = np.maximum.accumulate(stamps)
    c["out_of_order"] += int(np.count_nonzero(stamps[1:] < running[:-1]))
    idx = np.argsort(stamps, kind="stable")
    seen: set[tuple[int, str]] = set()
    keep = []
    for i in idx:
        k = (int(stamps[i]), s.frames[i] if key_frames else "")
        if k in seen:
            c["duplicate"] += 1
            continue
        seen.add(k)
        keep.append(int(i))
    return np.asarray(keep, dtype=np.int64)


def _positions(s: _Series, report: BagReport, where: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Sorted, de-duplicated, finite positions of a position topic: (stamps ns, xyz)."""
    idx = _order(s, report, key_frames=False)
    c = report.topic(s.topic)
    ns = np.asarray(s.stamps, dtype=np.int64)[idx] if idx.size else np.zeros(0, dtype=np.int64)
    xyz = np.asarray([s.values[i] for i in idx], dtype=float).reshape(-1, 3)
    good = np.all(np.isfinite(xyz), axis=1)
    c["bad_value"] += int(np.count_nonzero(~good))
    ns, xyz = ns[good], xyz[good]
    frames = sorted({s.frames[i] for i in idx[good]})
    if len(frames) > 1:
        raise LogError(
            f"{where}: the positions on {s.topic} are in several frames ({', '.join(frames)}); "
            "rangedock needs them in one frame"
        )
    report.frames[s.topic] = frames[0] if frames else ""
    if ns.size == 0:
        raise LogError(f"{where}: no usable message on {s.topic} ({_why_none(c)})")
    c["used"] += int(ns.size)
    return ns, xyz


def _why_none(c: dict[str, int]) -> str:
    parts = [f"{c[k]} {k.replace('_', ' ')}" for k in _COUNTS[2:] if c.get(k)]
    hint = "; the stamps are not set: read with stamp='bag' (--stamp bag)" if c.get("zero_stamp") else ""
    return f"{c['messages']} messages" + (f": {', '.join(parts)}" if parts else "") + hint


def _interpolate(ns: NDArray[np.int64], xyz: NDArray[np.float64], at: NDArray[np.int64]) -> NDArray[np.float64]:
    """Linear interpolation of xyz (at stamps ns, sorted, distinct) at the stamps ``at`` (inside
    [ns[0], ns[-1]]): exact at a stamp of ns; integer arithmetic for the bracket, float weights."""
    j = np.searchsorted(ns, at, side="right") - 1  # ns[j] <= at
    j = np.clip(j, 0, ns.size - 1)
    out = xyz[j].copy()
    inner = (at > ns[j]) & (j + 1 < ns.size)
    if inner.any():
        jj = j[inner]
        w = ((at[inner] - ns[jj]) / (ns[jj + 1] - ns[jj]).astype(float))[:, None]
        out[inner] = xyz[jj] + w * (xyz[jj + 1] - xyz[jj])
    return out


def _anchor_id(frame: str) -> int | None:
    m = re.search(r"(\d+)$", frame)
    return int(m.group(1)) if m else None


def _pick_anchor(frames: Sequence[str], anchor: int | str | None, topic: str, where: str) -> str | None:
    present = sorted(set(frames), key=lambda f: (_anchor_id(f) is None, _anchor_id(f) or 0, f))
    if not present:
        return None
    shown = ", ".join(repr(f) for f in present)
    if anchor is None:
        if len(present) > 1:
            raise LogError(
                f"{where}: the ranges on {topic} are to several anchors (frame_id {shown}); choose the one to "
                "treat as the landmark with anchor= (--anchor), by frame_id or its number"
            )
        return present[0]
    text = str(anchor).strip()
    if text in present:
        return text
    if re.fullmatch(r"\d+", text):
        hits = [f for f in present if _anchor_id(f) == int(text)]
        if len(hits) == 1:
            return hits[0]
    raise LogError(f"{where}: no anchor {text!r} on {topic}; the ranges there are to frame_id {shown}")


def read_bag(
    path: str | Path,
    *,
    range_topic: str | None = None,
    odom_topic: str | None = None,
    truth_topic: str | None = None,
    anchor: int | str | None = None,
    landmark: Sequence[float] | None = None,
    landmark_topic: str | None = None,
    stamp: Stamp = "header",
    input_topic: str | None = None,
    dimension: int | None = None,
    progress: Callable[[int, str], Any] | None = None,
) -> RangeLog:
    """Read ranges and odometry (or the node's input topic) from a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag``, a ROS 2 bag folder (``metadata.yaml``), or a ROS 2 ``.db3`` / ``.mcap``.
    range_topic, odom_topic : str
        The ranges (:data:`RANGE_TYPES`) and the odometry positions (:data:`POSITION_TYPES`).
    truth_topic : str, optional
        The true vehicle position (:data:`POSITION_TYPES`), for scoring only.
    anchor : int or str, optional
        The ``frame_id`` of the ranges to keep, or its number (2 picks ``"anchor_2"`` or ``"2"``);
        needed when the ranges are to several anchors.
    landmark : sequence of float, optional
        The true landmark position (x, y[, z]) [m] in the truth's frame, for scoring only.
    landmark_topic : str, optional
        The true landmark as a position topic instead: ``landmark_topic + "/" + frame_id`` of the
        chosen anchor when the bag has it, else ``landmark_topic``.
    stamp : {"header", "bag"}
        Time of a message: its ``header.stamp`` (header-less messages: the bag time), or the
        time the bag recorded it.
    input_topic : str, optional
        The ``rangedock ros2`` node's input topic (:data:`INPUT_TYPE`), instead of
        ``range_topic`` and ``odom_topic``: one row per navigator tick.
    dimension : {2, 3}, optional
        The odometry's dimension. Default: 2 when every odometry z is exactly 0 (a planar log,
        as rangedock writes one), else 3. The input topic's label decides it there.
    progress : callable, optional
        A progress bar factory ``progress(total, label)`` returning a context manager with
        ``update(n)`` (``rangedock.cli.progress.Progress`` is one), advanced as messages are read.

    Returns
    -------
    RangeLog
        The log (``layout="bag"``; ``odometry_kind`` "position" from positions, "displacement"
        from the input topic; ``meta["bag"]`` the report as a dict, ``meta["no_range"]`` the
        ticks without a range for the input topic), its ``report`` the :class:`BagReport` of
        what happened to each message.

    Raises
    ------
    LogError
        Not a bag, a damaged bag, a missing topic or one of an unread type (the bag's topics and
        types listed), several anchors and none chosen (listed), positions in several frames,
        nothing usable left.
    ImportError
        Without ``rosbags`` (the ``ros`` extra).
    """
    path = Path(path)
    where = str(path)
    if stamp not in ("header", "bag"):
        raise LogError(f"stamp must be 'header' or 'bag', got {stamp!r}")
    if dimension is not None and dimension not in (2, 3):
        raise LogError(f"dimension must be 2 or 3, got {dimension!r}")
    if input_topic is not None and (range_topic is not None or odom_topic is not None):
        raise LogError("give either input_topic (the node's input) or range_topic and odom_topic, not both")
    if input_topic is None and (range_topic is None or odom_topic is None):
        raise LogError("read_bag needs range_topic and odom_topic (or input_topic)")
    if range_topic is not None and range_topic in (odom_topic, truth_topic, landmark_topic):
        raise LogError(f"{range_topic} is given as the range topic and as a position topic; they are different topics")
    if landmark is not None and landmark_topic is not None:
        raise LogError("give the true landmark as landmark= or landmark_topic=, not both")
    if landmark is not None:
        lm = np.asarray(landmark, dtype=float).reshape(-1)
        if lm.size not in (2, 3) or not np.all(np.isfinite(lm)):
            raise LogError(f"landmark must be 2 or 3 finite coordinates [m], got {list(landmark)!r}")
    reader = _open_reader(path, where)
    try:
        report = BagReport(source=where, format=bag_format(path), stamp=stamp)
        available = {c.topic for c in reader.connections}
        wanted: dict[str, tuple[str, ...]] = {}
        if input_topic is not None:
            wanted[input_topic] = (INPUT_TYPE,)
        else:
            assert range_topic is not None and odom_topic is not None
            wanted[range_topic] = RANGE_TYPES
            wanted[odom_topic] = POSITION_TYPES
        if truth_topic is not None:
            wanted[truth_topic] = POSITION_TYPES
        landmark_names: list[str] = []
        if landmark_topic is not None:
            landmark_names = [t for t in available if t.startswith(landmark_topic.rstrip("/") + "/")]
            if landmark_topic in available:
                landmark_names.append(landmark_topic)
            if not landmark_names:
                wanted[landmark_topic] = POSITION_TYPES  # reports the missing topic with the listing
            for t in landmark_names:
                wanted[t] = POSITION_TYPES
        series = _collect(reader, wanted, stamp, where, progress)
    finally:
        reader.close()

    if input_topic is not None:
        t_ns, rng, odo, kind, extra = _from_input(series[input_topic], report, where)
        chosen = None
    else:
        assert range_topic is not None and odom_topic is not None
        t_ns, rng, chosen = _ranges(series[range_topic], report, anchor, where)
        ons, oxyz = _positions(series[odom_topic], report, where)
        inside = (t_ns >= ons[0]) & (t_ns <= ons[-1])
        t_ns, rng = _keep(t_ns, rng, inside, report, range_topic, f"the odometry on {odom_topic}")
        odo = _interpolate(ons, oxyz, t_ns)
        kind = "position"
        extra = {}
        if dimension is None:
            dimension = 2 if not np.any(oxyz[:, 2]) else 3
        odo = odo[:, :dimension]
    truth = None
    if truth_topic is not None:
        tns, txyz = _positions(series[truth_topic], report, where)
        inside = (t_ns >= tns[0]) & (t_ns <= tns[-1])
        if input_topic is not None:
            # every tick stays (dropping one would change what the navigator is fed): a tick
            # outside the truth's span is scored against the truth held at its first / last value
            report.topic(input_topic)["outside_span"] += int(np.count_nonzero(~inside))
            truth = _interpolate(tns, txyz, np.clip(t_ns, tns[0], tns[-1]))
        else:
            assert range_topic is not None
            t_ns, rng = _keep(t_ns, rng, inside, report, range_topic, f"the truth on {truth_topic}")
            odo = odo[inside]
            truth = _interpolate(tns, txyz, t_ns)
    landmark_arr = None
    if landmark is not None:
        landmark_arr = np.tile(np.asarray(landmark, dtype=float).reshape(1, -1), (t_ns.size, 1))
    elif landmark_topic is not None:
        name = landmark_topic
        if chosen is not None and f"{landmark_topic.rstrip('/')}/{chosen}" in series:
            name = f"{landmark_topic.rstrip('/')}/{chosen}"
        elif name not in series:
            raise LogError(
                f"{where}: no landmark topic {landmark_topic} for anchor {chosen!r}; the bag holds "
                f"{', '.join(sorted(series))}"
            )
        lns, lxyz = _positions(series[name], report, where)
        for t in landmark_names:  # the other anchors' topics were read but not used
            if t != name:
                report.counts.pop(t, None)
                report.frames.pop(t, None)
        lat = np.clip(t_ns, lns[0], lns[-1])  # the landmark is held outside its span
        landmark_arr = _interpolate(lns, lxyz, lat)
    m = odo.shape[1]
    if m == 2:  # a planar log written with z = 0 keeps planar ground truth
        truth = truth if truth is None or np.any(truth[:, 2:]) else truth[:, :2]
        landmark_arr = landmark_arr if landmark_arr is None or np.any(landmark_arr[:, 2:]) else landmark_arr[:, :2]
    for name, arr in (("truth", truth), ("landmark", landmark_arr)):
        if arr is not None and arr.shape[1] < m:
            raise LogError(f"{where}: the {name} has {arr.shape[1]} coordinates, the odometry {m}")
    report.anchor = chosen
    aid = None if chosen is None else _anchor_id(chosen)
    meta: dict[str, Any] = {"bag": report.to_dict(), **extra}
    if input_topic is None:
        # integer nanoseconds since midnight (UTC) of the first range's day, then seconds: exact
        origin = int(t_ns.min()) // _DAY_NS * _DAY_NS
        meta["time_origin_ns"] = origin
        seconds = (t_ns - np.int64(origin)) / 1e9
    else:
        seconds = extra["t_s"]  # the input's own t_s, not rounded to ns
    return RangeLog(
        t=seconds,
        range=rng,
        odometry=odo,
        odometry_kind=kind,  # type: ignore[arg-type]
        anchor=None if aid is None else np.full(t_ns.size, aid, dtype=np.int64),
        true_position=truth,
        landmark_position=landmark_arr,
        layout="bag",
        source=where,
        meta=meta,
        report=report,
    )


def _keep(t_ns: NDArray[np.int64], rng: NDArray[np.float64], inside: NDArray[np.bool_], report: BagReport,
          topic: str, what: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The ranges inside the time span of ``what`` (counted as outside_span otherwise)."""
    c = report.topic(topic)
    out = int(np.count_nonzero(~inside))
    c["outside_span"] += out
    c["used"] -= out
    if not inside.any():
        raise LogError(f"{report.source}: no range on {topic} lies within the time span of {what}")
    return t_ns[inside], rng[inside]


def _ranges(s: _Series, report: BagReport, anchor: int | str | None,
            where: str) -> tuple[NDArray[np.int64], NDArray[np.float64], str | None]:
    idx = _order(s, report, key_frames=True)
    c = report.topic(s.topic)
    chosen = _pick_anchor([s.frames[i] for i in idx] if s.msgtype == "sensor_msgs/msg/Range" else [],
                          anchor if s.msgtype == "sensor_msgs/msg/Range" else None, s.topic, where)
    if anchor is not None and s.msgtype != "sensor_msgs/msg/Range":
        raise LogError(f"{where}: anchor {anchor!r} requested but {s.topic} is {s.msgtype}, which names no anchor")
    if chosen is not None:
        mine = np.asarray([s.frames[i] == chosen for i in idx], dtype=bool)
        c["other_anchor"] += int(np.count_nonzero(~mine))
        idx = idx[mine]
    if idx.size == 0:
        raise LogError(f"{where}: no usable range on {s.topic} ({_why_none(c)})")
    t_ns = np.asarray(s.stamps, dtype=np.int64)[idx]
    rng = np.asarray([s.values[i] for i in idx], dtype=float)
    c["bad_value"] += int(np.count_nonzero(~np.isfinite(rng) | (rng < 0)))
    c["used"] += int(idx.size)
    return t_ns, rng, chosen


def _from_input(s: _Series, report: BagReport,
                where: str) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], str, dict[str, Any]]:
    """The node's input topic: rows [t_s, distance_m, dx_m, dy_m(, dz_m)], one per tick."""
    c = report.topic(s.topic)
    c["messages"] += s.zero + len(s.stamps)
    rows: list[NDArray[np.float64]] = []
    width = None
    for data, label in s.values:
        n = data.size
        if label and label not in INPUT_LABELS:
            c["malformed"] += 1
            continue
        if n not in (4, 5) or (label and len(label.split(",")) != n) or (width is not None and n != width):
            c["malformed"] += 1
            continue
        if not (math.isfinite(data[0]) and np.all(np.isfinite(data[2:]))):
            c["bad_value"] += 1
            continue
        width = n
        rows.append(data)
    if not rows:
        raise LogError(
            f"{where}: no usable message on {s.topic} ({_why_none(c)}); each must hold "
            f"[t_s, distance_m, dx_m, dy_m(, dz_m)] labelled {INPUT_LABELS[0]!r} (or with ',dz_m')"
        )
    table = np.vstack(rows)
    t = table[:, 0]
    order = np.argsort(t, kind="stable")
    c["out_of_order"] += int(np.count_nonzero(t[1:] < np.maximum.accumulate(t)[:-1]))
    table = table[order]
    _, first = np.unique(table[:, 0], return_index=True)
    c["duplicate"] += int(table.shape[0] - first.size)
    table = table[np.sort(first)]
    dist = table[:, 1]
    no_range = np.isnan(dist)
    c["bad_value"] += int(np.count_nonzero(~no_range & (~np.isfinite(dist) | (dist < 0))))
    c["used"] += int(table.shape[0])
    t_ns = np.round(table[:, 0] * 1e9).astype(np.int64)
    return t_ns, dist, table[:, 2:], "displacement", {"no_range": no_range, "t_s": table[:, 0]}


# -- writing ----------------------------------------------------------------------------------
def _anchor_frame(aid: int | None) -> str:
    return "landmark" if aid is None else f"anchor_{aid}"


def write_bag(
    log: RangeLog,
    path: str | Path,
    *,
    range_topic: str = "/uwb/range",
    odom_topic: str = "/odom",
    truth_topic: str | None = "/mocap/pose",
    landmark_topic: str | None = "/landmark/truth",
    range_type: Literal["Range", "Float64"] = "Range",
    odom_type: Literal["Odometry", "PoseStamped", "PoseWithCovarianceStamped"] = "Odometry",
    odom_frame: str = "odom",
    truth_frame: str = "map",
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
    overwrite: bool = False,
    time_origin_ns: int | None = None,
) -> Path:
    """Write ``log`` as a bag that :func:`read_bag` reads back to the same log.

    The format follows the path: ``.bag`` ROS 1; ``.mcap`` one ROS 2 mcap file; ``.db3`` one ROS 2
    sqlite3 file; anything else a ROS 2 bag folder (``metadata.yaml`` and ``<name>.db3``, or
    ``<name>.mcap`` with ``storage="mcap"``). Each message's header stamp and bag time are the
    row's time, ``time_origin_ns + round(t * 1e9)`` ns: by default the log's own origin
    (``meta["time_origin_ns"]``, a log read from a bag), else 0 for a log whose first time is a
    Unix time already (at or after :data:`BAG_EPOCH_NS`), else :data:`BAG_EPOCH_NS`, so that no
    stamp is 0 ("unset" in ROS). The file is written under the one output rule of
    :mod:`rangedock._outputs` (atomic, in a staging folder beside it: the rosbag2 metadata
    names ``path``'s own file).

    * ``range_topic``: one message per row, ``sensor_msgs/msg/Range`` with ``header.frame_id``
      ``"anchor_<id>"`` (``"landmark"`` without an anchor id), ``radiation_type`` 0 (the message
      has no UWB kind), ``min_range`` 0, ``max_range`` inf; its ``range`` is a float32. With
      ``range_type="Float64"``: ``std_msgs/msg/Float64``, exact, but no anchor (one-anchor logs).
    * ``odom_topic``: the odometry position (a displacement log's cumulative sum) at each distinct
      time, in ``odom_frame`` (``child_frame_id`` ``"base_link"`` for Odometry), orientation identity.
    * ``truth_topic``: ``geometry_msgs/msg/PoseStamped`` of the true position at each distinct
      time, in ``truth_frame``, when the log has one (None: not written).
    * ``landmark_topic``: ``geometry_msgs/msg/PointStamped`` of the true landmark, in
      ``truth_frame``, when the log has one: on ``landmark_topic + "/anchor_<id>"`` per anchor,
      or on ``landmark_topic`` itself without anchor ids (None: not written).

    A 2D log is written with z = 0 (read back as 2D). A log with several tags is refused (a bag
    of one tag's ranges is written from ``log.select(tag=...)``). Rows at the same time share
    one odometry message: the first row's position.

    Raises
    ------
    LogError
        A path that exists (unless ``overwrite``), several tags, ``range_type="Float64"`` with
        several anchors, an unknown type or storage, a stamp at or below 0 or past ROS 1's
        2106 limit.
    ImportError
        Without ``rosbags`` (the ``ros`` extra).
    """
    rb = _rosbags()
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    suffix = path.suffix.lower()
    if range_type not in ("Range", "Float64"):
        raise LogError(f"range_type must be 'Range' or 'Float64', got {range_type!r}")
    if odom_type not in ("Odometry", "PoseStamped", "PoseWithCovarianceStamped"):
        raise LogError(f"odom_type must be Odometry, PoseStamped or PoseWithCovarianceStamped, got {odom_type!r}")
    if storage not in ("sqlite3", "mcap"):
        raise LogError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if len(log.tags) > 1:
        raise LogError(
            f"{log.source or 'log'}: the log holds tags {', '.join(map(str, log.tags))}; a bag holds one tag's "
            "ranges: write log.select(tag=...)"
        )
    if range_type == "Float64" and len(log.anchors) > 1:
        raise LogError("range_type='Float64' names no anchor; the log holds several: use range_type='Range'")
    if path.exists() and not overwrite:
        raise LogError(f"{path} exists already; remove it or pass overwrite=True")
    ros1 = suffix == ".bag"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr

    origin = _time_origin(log, time_origin_ns)
    ns = np.round(log.t * 1e9).astype(np.int64) + np.int64(origin)
    if ns.size and int(ns.min()) <= 0:
        raise LogError(f"{log.source or 'log'}: a bag time must be above 0 (0 is an unset stamp in ROS); t = "
                       f"{log.t.min():.6g} s with time_origin_ns = {origin} gives {int(ns.min())} ns")
    if ns.size and int(ns.max()) >= 2**32 * 1_000_000_000:
        raise LogError(f"{log.source or 'log'}: a bag time past 2106 (ROS 1's unsigned 32-bit seconds): "
                       f"t = {log.t.max():.6g} s with time_origin_ns = {origin}")
    first = np.concatenate([[True], ns[1:] != ns[:-1]])  # first row of each distinct time

    def pad(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return a if a.shape[1] >= 3 else np.hstack([a, np.zeros((a.shape[0], 3 - a.shape[1]))])

    odo = pad(log.positions() if log.odometry_kind == "displacement" else log.odometry)

    def header(t: int, frame: str, seq: int) -> Any:
        stamp = T["builtin_interfaces/msg/Time"](sec=int(t // 1_000_000_000), nanosec=int(t % 1_000_000_000))
        if ros1:
            return T["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def point(v: NDArray[np.float64]) -> Any:
        return T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def pose(v: NDArray[np.float64]) -> Any:
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        return T["geometry_msgs/msg/Pose"](position=point(v), orientation=q)

    def odom_msg(t: int, v: NDArray[np.float64], seq: int) -> Any:
        h = header(t, odom_frame, seq)
        if odom_type == "PoseStamped":
            return T["geometry_msgs/msg/PoseStamped"](header=h, pose=pose(v))
        cov = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(v), covariance=np.zeros(36))
        if odom_type == "PoseWithCovarianceStamped":
            return T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=h, pose=cov)
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        )
        return T["nav_msgs/msg/Odometry"](header=h, child_frame_id="base_link", pose=cov, twist=twist)

    # (topic, type, stamp ns, message) in time order; all topics interleaved
    out: list[tuple[int, str, str, Any]] = []
    ids = log.anchor if log.anchor is not None else np.full(log.n_rows, -1, dtype=np.int64)
    for k in range(log.n_rows):
        aid = None if ids[k] < 0 and log.anchor is None else int(ids[k])
        if range_type == "Range":
            msg = T["sensor_msgs/msg/Range"](
                header=header(int(ns[k]), _anchor_frame(aid), k), radiation_type=0, field_of_view=0.0,
                min_range=0.0, max_range=math.inf, range=float(log.range[k]),
            )
            out.append((int(ns[k]), range_topic, "sensor_msgs/msg/Range", msg))
        else:
            msg = T["std_msgs/msg/Float64"](data=float(log.range[k]))
            out.append((int(ns[k]), range_topic, "std_msgs/msg/Float64", msg))
    odom_type_name = {"Odometry": "nav_msgs/msg/Odometry", "PoseStamped": "geometry_msgs/msg/PoseStamped",
                      "PoseWithCovarianceStamped": "geometry_msgs/msg/PoseWithCovarianceStamped"}[odom_type]
    for seq, k in enumerate(np.flatnonzero(first).tolist()):
        out.append((int(ns[k]), odom_topic, odom_type_name, odom_msg(int(ns[k]), odo[k], seq)))
    if truth_topic is not None and log.true_position is not None:
        tp = pad(log.true_position)
        for seq, k in enumerate(np.flatnonzero(first).tolist()):
            msg = T["geometry_msgs/msg/PoseStamped"](header=header(int(ns[k]), truth_frame, seq), pose=pose(tp[k]))
            out.append((int(ns[k]), truth_topic, "geometry_msgs/msg/PoseStamped", msg))
    if landmark_topic is not None and log.landmark_position is not None:
        lp = pad(log.landmark_position)
        groups: Iterable[tuple[str, NDArray[np.int64]]]
        if log.anchor is None:
            groups = [(landmark_topic, np.flatnonzero(first))]
        else:
            groups = [
                (f"{landmark_topic.rstrip('/')}/{_anchor_frame(a)}", _first_per_time(ns, log.anchor == a))
                for a in log.anchors
            ]
        for topic, rows in groups:
            for seq, k in enumerate(rows):
                h = header(int(ns[k]), truth_frame, seq)
                msg = T["geometry_msgs/msg/PointStamped"](header=h, point=point(lp[k]))
                out.append((int(ns[k]), topic, "geometry_msgs/msg/PointStamped", msg))
    out.sort(key=lambda e: e[0])  # stable: ranges before odometry at one time

    plugin = rb.rosbag2.StoragePlugin.MCAP if (suffix == ".mcap" or (suffix != ".db3" and storage == "mcap")) \
        else rb.rosbag2.StoragePlugin.SQLITE3

    def write(target: Path) -> None:
        # target: the file's own name in a private staging folder, so the metadata names it
        if ros1:
            _write_ros1(rb, target, out, ts, ser)
        elif suffix in (".mcap", ".db3"):
            folder = target.parent / (Path(target.name).stem or "bag")  # a rosbag2 folder: <stem>/<stem>.mcap
            _write_ros2(rb, folder, plugin, out, ts, ser)
            produced = folder / f"{folder.name}{suffix}"
            if not produced.exists():  # pragma: no cover - rosbags names the file after its folder
                produced = next(folder.glob(f"*{suffix}"))
            produced.replace(target)
            shutil.rmtree(folder)
        else:
            _write_ros2(rb, target, plugin, out, ts, ser)

    return write_file(path, write, folder_ok=not ros1 and suffix not in (".mcap", ".db3"))


def _time_origin(log: RangeLog, given: int | None) -> int:
    """The bag time [ns] of the log's t = 0 (see the module's "Time base")."""
    if given is not None:
        if isinstance(given, bool) or not isinstance(given, (int, np.integer)):
            raise LogError(f"time_origin_ns must be an integer number of nanoseconds, got {given!r}")
        return int(given)
    kept = log.meta.get("time_origin_ns") if isinstance(log.meta, dict) else None
    if isinstance(kept, (int, np.integer)) and not isinstance(kept, bool):
        return int(kept)
    if log.n_rows and float(np.min(log.t)) >= BAG_EPOCH_NS / 1e9:
        return 0  # Unix times already
    return BAG_EPOCH_NS


def _first_per_time(ns: NDArray[np.int64], mask: NDArray[np.bool_]) -> NDArray[np.int64]:
    rows = np.flatnonzero(mask)
    if rows.size == 0:
        return rows
    keep = np.concatenate([[True], ns[rows[1:]] != ns[rows[:-1]]])
    return rows[keep]


def _write_ros1(rb: Any, path: Path, out: list[tuple[int, str, str, Any]], ts: Any, ser: Any) -> None:
    with rb.rosbag1.Writer(path) as w:
        conns: dict[str, Any] = {}
        for t, topic, msgtype, msg in out:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ser(msg, msgtype))


def _write_ros2(rb: Any, folder: Path, plugin: Any, out: list[tuple[int, str, str, Any]], ts: Any, ser: Any) -> None:
    with rb.rosbag2.Writer(folder, version=9, storage_plugin=plugin) as w:
        conns: dict[str, Any] = {}
        for t, topic, msgtype, msg in out:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ser(msg, msgtype))
