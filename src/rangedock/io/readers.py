"""One entry point for every recorded log: :func:`read_range_log` chooses the reader by what the path is.

=========  ===============================================  ============================================
kind       the path                                         read by
=========  ===============================================  ============================================
``csv``    any other file: a rangedock log, a CSV of        :func:`rangedock.io.logs.read_log`
           ``rangedock simulate``, a converted UWB dataset
``bag``    a ROS 1 ``.bag``, a ROS 2 ``.db3`` / ``.mcap``   :func:`rangedock.io.bags.read_bag` (the ``ros``
           or a ROS 2 bag folder (``metadata.yaml``)        extra)
``ulog``   a PX4 ULog ``.ulg``                              :func:`rangedock.io.ulog.read_ulog` (the ``px4``
                                                            extra)
=========  ===============================================  ============================================

Every reader returns a :class:`~rangedock.io.logs.RangeLog`; what a reader knows beside the rows is
in its ``meta`` and, for a bag, its ``report`` (:class:`~rangedock.io.bags.BagReport`). A ranges
CSV without odometry (a UWB module's capture) is joined with the odometry of another log of any
kind (``odometry_from``). Bad input is a :class:`~rangedock.errors.LogError` (a ``ValueError``)
naming the file and what is wrong, a missing file a ``FileNotFoundError``, a missing extra an
``ImportError`` naming it: the errors a caller (the command line) reports as bad input.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import LogError
from .bags import is_bag, read_bag
from .logs import RangeLog, join_odometry, read_log, read_ranges
from .ulog import read_ulog

__all__ = ["read_range_log", "log_kind", "KINDS", "READER_OPTIONS", "DEFAULT_RANGE_TOPIC", "DEFAULT_ODOM_TOPIC"]

#: The kinds of log :func:`read_range_log` tells apart, as its messages name them.
KINDS: dict[str, str] = {"csv": "a CSV log", "bag": "a ROS bag", "ulog": "a PX4 ULog"}

#: The options each kind's reader takes (``progress`` aside: every kind takes it, a bag uses it).
READER_OPTIONS: dict[str, tuple[str, ...]] = {
    "csv": ("anchor", "tag"),
    "bag": ("anchor", "range_topic", "odom_topic", "truth_topic", "landmark", "landmark_topic", "stamp",
            "input_topic", "dimension"),
    "ulog": ("range_instance", "range_device_id", "range_orientation", "landmark", "start_s", "end_s", "planar"),
}

#: A bag's topics when neither they nor ``input_topic`` are given (``rangedock replay``'s defaults).
DEFAULT_RANGE_TOPIC = "/uwb/range"
DEFAULT_ODOM_TOPIC = "/odom"

def log_kind(path: str | Path) -> str:
    """``"csv"``, ``"bag"`` or ``"ulog"``: which reader :func:`read_range_log` takes for ``path``
    (by its suffix, and for a folder by its ``metadata.yaml``).

    Raises
    ------
    LogError
        A folder that is not a ROS 2 bag.
    """
    p = Path(path)
    if p.suffix.lower() == ".ulg":
        return "ulog"
    if is_bag(p):
        return "bag"
    if p.is_dir():
        raise LogError(f"{path}: a folder, and not a ROS 2 bag (no metadata.yaml in it); a log is a CSV file, "
                       "a ROS bag (.bag, .db3, .mcap or a rosbag2 folder) or a PX4 ULog (.ulg)")
    return "csv"


def read_range_log(path: str | Path, *, odometry_from: str | Path | None = None, time_offset: float = 0.0,
                   progress: Callable[[int, str], Any] | None = None, **options: Any) -> RangeLog:
    """Read any recorded log as a :class:`~rangedock.io.logs.RangeLog` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The log: its kind from :func:`log_kind`. With ``odometry_from``: a ranges CSV without
        odometry (:func:`~rangedock.io.logs.read_ranges`).
    odometry_from : str or Path, optional
        A log of any kind whose odometry (and truth) is joined with the ranges of ``path``
        (:func:`~rangedock.io.logs.join_odometry`); the options go to its reader, ``anchor`` and
        ``tag`` choose among the ranges (and ``anchor`` also the ranges of a bag).
    time_offset : float
        With ``odometry_from``: the odometry log's time at the ranges' t = 0 [s].
    progress : callable, optional
        A progress bar factory for a long read (a bag's messages; see :func:`~rangedock.io.bags.read_bag`).
    **options
        The options of the kind's reader (:data:`READER_OPTIONS`; None counts as not given):
        ``anchor`` and ``tag`` (a CSV log: keep those rows; a bag: the ranges' ``frame_id`` or
        its number), a bag's topics (``range_topic`` and ``odom_topic`` default to
        :data:`DEFAULT_RANGE_TOPIC` and :data:`DEFAULT_ODOM_TOPIC` unless ``input_topic`` is
        given), ``truth_topic``, ``landmark`` (a fixed true landmark: x, y[, z] in a bag's truth
        frame, north, east, down in a ULog's local frame), ``landmark_topic``, ``stamp``,
        ``dimension``; a ULog's ``range_instance``, ``range_device_id``, ``range_orientation``,
        ``start_s``, ``end_s``, ``planar``.

    Raises
    ------
    LogError
        The input cannot be read as a log (the message names the file, the row, column or topic,
        and what is expected), or an option that the kind's reader does not take.
    FileNotFoundError
        No such file.
    ImportError
        The extra that reads the kind is not installed (``ros``, ``px4``).
    TypeError
        An option no reader takes.
    """
    unknown = sorted(set(options) - {name for names in READER_OPTIONS.values() for name in names})
    if unknown:
        raise TypeError(f"read_range_log() got an unexpected keyword argument {unknown[0]!r}")
    given = {k: v for k, v in options.items() if v is not None}
    if odometry_from is not None:
        return _joined(path, odometry_from, time_offset, progress, given)
    if time_offset != 0.0:
        raise LogError("time_offset goes with odometry_from (it puts the ranges on the odometry's clock)")
    kind = log_kind(path)
    wrong = [name for name in given if name not in READER_OPTIONS[kind]]
    if wrong:
        verb = "is not an option" if len(wrong) == 1 else "are not options"
        raise LogError(f"{path} is {KINDS[kind]}: {', '.join(wrong)} {verb} of its reader (it takes "
                       f"{', '.join(READER_OPTIONS[kind])})")
    if kind == "csv":
        if isinstance(given.get("anchor"), str):
            raise LogError(f"anchor {given['anchor']!r}: a CSV log's anchors are integer ids")
        return read_log(path, **given)
    if kind == "bag":
        if "input_topic" not in given:
            given.setdefault("range_topic", DEFAULT_RANGE_TOPIC)
            given.setdefault("odom_topic", DEFAULT_ODOM_TOPIC)
        return read_bag(path, progress=progress, **given)
    return read_ulog(path, **given)


def _joined(path: str | Path, odometry_from: str | Path, time_offset: float,
            progress: Callable[[int, str], Any] | None, options: dict[str, Any]) -> RangeLog:
    anchor, tag = options.pop("anchor", None), options.pop("tag", None)
    if isinstance(anchor, str):
        raise LogError(f"anchor {anchor!r}: a ranges CSV's anchors are integer ids")
    ranges = read_ranges(path)
    if anchor is not None and log_kind(odometry_from) == "bag":
        options["anchor"] = anchor  # a bag's own ranges (not used) must still be to one anchor
    odometry = read_range_log(odometry_from, progress=progress, **options)
    log = join_odometry(ranges, odometry, time_offset=time_offset, source=str(path))
    return log.select(anchor=anchor, tag=tag)
