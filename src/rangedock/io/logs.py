"""Range + odometry logs: a documented CSV format, its reader and writer (docs/log-format.md).

Three layouts are read, told apart by their header:

``rangedock`` (the native layout, written by :func:`write_log`)
    ``t_s, range_m`` and the odometry, either as the displacement since the previous row
    ``dx_m, dy_m[, dz_m]`` or as a position ``x_m, y_m[, z_m]``; optionally ``anchor_id``,
    the true vehicle position ``true_x_m, true_y_m[, true_z_m]`` and the true landmark
    position ``landmark_x_m, landmark_y_m[, landmark_z_m]``.
``simulate`` (what :meth:`rangedock.sim.Trajectory.to_csv` writes)
    ``t_s, measured_distance_m, measured_dx_m, ...`` with ``uav_x_m, ...`` and
    ``landmark_x_m, ...`` as ground truth: a simulated run can be replayed as it is.
``uwb`` (the converted real datasets in ``../shared/data/uwb``)
    ``t, range_m, anchor_id, tag_id, x, y, z, ax, ay, az, gt_dist_m, gt_outlier``. The
    odometry is the trajectory ``x, y, z`` (replay differences it and adds modelled noise);
    ``x, y, z`` and ``ax, ay, az`` are also the ground truth used for scoring, and
    ``gt_dist_m`` / ``gt_outlier`` are read but never given to an estimator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from .._outputs import write_file
from .._tables import dataframe
from ..errors import LogError

__all__ = ["RangeLog", "ReadReport", "read_log", "write_log", "log_from_trajectory", "detect_layout", "LAYOUTS",
           "read_ranges", "join_odometry", "FORMAT_LINE"]

#: The layouts :func:`read_log` understands.
LAYOUTS: tuple[str, ...] = ("rangedock", "simulate", "uwb")

#: First line :func:`write_log` writes (a comment; readers skip lines starting with '#').
FORMAT_LINE = "# rangedock range log v1 (docs/log-format.md)"

_AXES = "xyz"
OdometryKind = Literal["displacement", "position"]


class ReadReport(Protocol):
    """What a reader did beside the rows it returns (a bag's :class:`~rangedock.io.bags.BagReport`:
    each topic's messages, how many were used and why others were not)."""

    #: The key the report goes under in a JSON summary ("bag").
    name: str

    def describe(self) -> list[str]:
        """Lines for a person: what was read and how, then one indented line per stream."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The same, for JSON."""
        ...


@dataclass(frozen=True, eq=False)
class RangeLog:
    """A recorded (or simulated) sequence of ranges with the vehicle's odometry.

    Rows are in time order (``t`` non-decreasing). One row is one range reading.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time of each range [s].
    range : ndarray, shape (n,)
        The range as recorded [m]; may hold NaN (a dropout), negative or absurd values: the
        log keeps them, the navigator rejects them.
    odometry : ndarray, shape (n, m)
        Either the displacement since the previous row (``odometry_kind == "displacement"``,
        row 0 ignored) or the position in the odometry frame (``"position"``) [m].
    odometry_kind : {"displacement", "position"}
    anchor : ndarray of int, shape (n,), or None
        Which anchor (landmark) each range is to.
    tag : ndarray of int, shape (n,), or None
        Which tag on the vehicle measured it.
    true_position : ndarray, shape (n, w), or None
        Ground-truth vehicle position, for scoring only [m].
    landmark_position : ndarray, shape (n, w), or None
        Ground-truth landmark position, for scoring only [m].
    layout : str
        The layout the log was read from (one of :data:`LAYOUTS`, or "memory").
    source : str
        The file it came from ("" when built in memory).
    meta : dict
        What the reader knows beside the rows (a bag's time origin, a ULog's sensor, a join's
        dropped ranges), JSON-able.
    report : ReadReport or None
        What the reader did with the input (a bag's :class:`~rangedock.io.bags.BagReport`), None
        where there is nothing to report (a CSV log, a ULog).
    """

    t: NDArray[np.float64]
    range: NDArray[np.float64]
    odometry: NDArray[np.float64]
    odometry_kind: OdometryKind = "displacement"
    anchor: NDArray[np.int64] | None = None
    tag: NDArray[np.int64] | None = None
    true_position: NDArray[np.float64] | None = None
    landmark_position: NDArray[np.float64] | None = None
    layout: str = "memory"
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    report: ReadReport | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        where = self.source or "log"
        t = np.asarray(self.t, dtype=float).reshape(-1)
        n = t.shape[0]
        if n == 0:
            raise LogError(f"{where}: the log holds no rows; it needs at least one range")
        if not np.all(np.isfinite(t)):
            row = int(np.flatnonzero(~np.isfinite(t))[0])
            raise LogError(f"{where}: row {row + 1}: time t = {t[row]} is not a finite number of seconds")
        back = np.flatnonzero(t[1:] < t[:-1])  # not np.diff: it overflows for |t| near 1e308
        if back.size:
            row = int(back[0]) + 1
            raise LogError(
                f"{where}: time runs backwards at row {row + 1}: t = {t[row]:.6g} s after "
                f"{t[row - 1]:.6g} s in row {row}; rows must be sorted by time (non-decreasing t)"
            )
        object.__setattr__(self, "t", t)
        r = np.asarray(self.range, dtype=float).reshape(-1)
        if r.shape != (n,):
            raise LogError(f"{where}: range has {r.shape[0]} values, t has {n}")
        object.__setattr__(self, "range", r)
        odo = np.asarray(self.odometry, dtype=float)
        if odo.ndim != 2 or odo.shape[0] != n or odo.shape[1] not in (2, 3):
            raise LogError(f"{where}: odometry must have shape ({n}, 2) or ({n}, 3), got {odo.shape}")
        object.__setattr__(self, "odometry", odo)
        if self.odometry_kind not in ("displacement", "position"):
            raise LogError(f"odometry_kind must be 'displacement' or 'position', got {self.odometry_kind!r}")
        for name in ("anchor", "tag"):
            v = getattr(self, name)
            if v is not None:
                arr = np.asarray(v)
                if arr.shape != (n,):
                    raise LogError(f"{where}: {name} has shape {arr.shape}, expected ({n},)")
                object.__setattr__(self, name, arr.astype(np.int64))
        for name in ("true_position", "landmark_position"):
            v = getattr(self, name)
            if v is not None:
                arr = np.asarray(v, dtype=float)
                if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] < odo.shape[1]:
                    raise LogError(
                        f"{where}: {name} must have shape ({n}, w) with w >= {odo.shape[1]}, got {arr.shape}"
                    )
                object.__setattr__(self, name, arr)

    # -- shape ----------------------------------------------------------------------------
    @property
    def n_rows(self) -> int:
        return int(self.t.shape[0])

    @property
    def dimension(self) -> int:
        """m, the dimension of the odometry (and of the estimate a replay produces)."""
        return int(self.odometry.shape[1])

    @property
    def anchors(self) -> tuple[int, ...]:
        """The anchor ids present, sorted (empty when the log has no anchor column)."""
        return () if self.anchor is None else tuple(int(a) for a in np.unique(self.anchor))

    @property
    def tags(self) -> tuple[int, ...]:
        return () if self.tag is None else tuple(int(a) for a in np.unique(self.tag))

    @property
    def has_ground_truth(self) -> bool:
        """True when both the vehicle's and the landmark's true positions are known."""
        return self.true_position is not None and self.landmark_position is not None

    # -- odometry in both forms -----------------------------------------------------------
    def positions(self) -> NDArray[np.float64]:
        """Odometry positions relative to the first row, shape (n, m) [m] (row 0 is zero)."""
        if self.odometry_kind == "position":
            return self.odometry - self.odometry[0]
        steps = self.odometry.copy()
        steps[0] = 0.0  # no previous row: row 0's displacement has nothing to be relative to
        return np.cumsum(steps, axis=0)

    def displacements(self) -> NDArray[np.float64]:
        """Displacement since the previous row, shape (n, m) [m] (row 0 is zero)."""
        if self.odometry_kind == "displacement":
            out = self.odometry.copy()
            out[0] = 0.0
            return out
        return np.vstack([np.zeros((1, self.dimension)), np.diff(self.odometry, axis=0)])

    # -- selection ------------------------------------------------------------------------
    def select(self, anchor: int | None = None, tag: int | None = None) -> RangeLog:
        """The rows of one anchor (and/or tag), with odometry re-expressed between those rows.

        A displacement log keeps its meaning: the displacement of a kept row is the sum of the
        displacements since the previous kept row.

        Raises
        ------
        LogError
            If the log has no anchor (tag) column, or not that anchor (tag); the message
            lists the ones it has.
        """
        keep = np.ones(self.n_rows, dtype=bool)
        for name, value, ids in (("anchor", anchor, self.anchor), ("tag", tag, self.tag)):
            if value is None:
                continue
            if ids is None:
                raise LogError(
                    f"{self.source or 'log'}: {name} {value} requested but the log has no {name}_id column "
                    f"(it is a single-{name} log: drop the {name} option)"
                )
            known = tuple(int(a) for a in np.unique(ids))
            if int(value) not in known:
                raise LogError(
                    f"{self.source or 'log'}: unknown {name} {value}; the log holds {name}s "
                    f"{', '.join(str(a) for a in known)}"
                )
            keep &= ids == int(value)
        if keep.all():
            return self
        pos = self.positions()[keep]
        if self.odometry_kind == "displacement":
            odo = np.vstack([np.zeros((1, self.dimension)), np.diff(pos, axis=0)])
        else:
            odo = self.odometry[keep]
        return RangeLog(
            t=self.t[keep],
            range=self.range[keep],
            odometry=odo,
            odometry_kind=self.odometry_kind,
            anchor=None if self.anchor is None else self.anchor[keep],
            tag=None if self.tag is None else self.tag[keep],
            true_position=None if self.true_position is None else self.true_position[keep],
            landmark_position=None if self.landmark_position is None else self.landmark_position[keep],
            layout=self.layout,
            source=self.source,
            meta=dict(self.meta),
            report=self.report,
        )

    def columns(self) -> dict[str, NDArray[Any]]:
        """The native layout's columns, units in the names (``t_s``, ``range_m``, ``dx_m`` or
        ``x_m`` ..., ``anchor_id``, ``tag_id``, ``true_x_m`` ..., ``landmark_x_m`` ...); ids and
        ground truth only when the log has them."""
        prefix = "d{}_m" if self.odometry_kind == "displacement" else "{}_m"
        cols: dict[str, NDArray[Any]] = {"t_s": self.t, "range_m": self.range}
        for i in range(self.dimension):
            cols[prefix.format(_AXES[i])] = self.odometry[:, i]
        if self.anchor is not None:
            cols["anchor_id"] = self.anchor
        if self.tag is not None:
            cols["tag_id"] = self.tag
        for pattern, value in (("true_{}_m", self.true_position), ("landmark_{}_m", self.landmark_position)):
            if value is not None:
                for i in range(value.shape[1]):
                    cols[pattern.format(_AXES[i])] = value[:, i]
        return cols

    def to_dataframe(self) -> Any:
        """:meth:`columns` as a pandas DataFrame (needs the ``data`` extra)."""
        return dataframe(self.columns(), "RangeLog")

    def to_csv(self, path: str | Path) -> Path:
        """Write in the native layout (see :func:`write_log`)."""
        return write_log(self, path)


# -- reading ------------------------------------------------------------------------------
def detect_layout(columns: Sequence[str]) -> str:
    """Which layout a header belongs to: "simulate", "uwb" or "rangedock" (see module doc)."""
    cols = set(columns)
    if "measured_distance_m" in cols or "measured_dx_m" in cols:
        return "simulate"
    if "t" in cols or {"ax", "ay"} <= cols or ({"x", "y"} <= cols and not cols & {"x_m", "t_s"}):
        # bare x, y is the uwb trajectory, unless the native t_s says it is a native log with
        # misnamed position columns (reported as such by the native reader)
        return "uwb"
    return "rangedock"


def read_log(path: str | Path, *, anchor: int | None = None, tag: int | None = None) -> RangeLog:
    """Read a range log in any of :data:`LAYOUTS` (told apart by the header).

    Parameters
    ----------
    path : str or Path
        A CSV file: comment lines start with ``#``; the first other line is the header.
    anchor : int, optional
        Keep only the ranges to this anchor (see :meth:`RangeLog.select`).
    tag : int, optional
        Keep only the ranges measured by this tag.

    Returns
    -------
    RangeLog

    Raises
    ------
    LogError
        Empty file, no data rows, missing columns (named), a value that is not a number
        (row and column named), time running backwards (row named), an unknown anchor or tag
        (the known ones listed).
    FileNotFoundError
        If ``path`` does not exist.
    """
    path = Path(path)
    where = str(path)
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")  # a BOM (spreadsheets write one) is not part of the header
    except UnicodeDecodeError as exc:
        raise LogError(
            f"{where}: not UTF-8 text (byte {exc.start}: {exc.reason}); save the log as UTF-8 CSV"
        ) from None
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.split("\n"))]
    lines = [(i, ln) for i, ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise LogError(f"{where}: empty file; a log needs a header line and at least one row (docs/log-format.md)")
    header = [_unquote(c) for c in lines[0][1].split(",")]
    seen: set[str] = set()
    for name in header:
        if name in seen:
            raise LogError(f"{where}: column {name} appears twice in the header; each column must be named once")
        seen.add(name)
    body = lines[1:]
    if not body:
        raise LogError(f"{where}: the header ({', '.join(header)}) is followed by no data rows")
    table = _parse_rows(body, header, where)
    cols = {name: table[:, j] for j, name in enumerate(header)}
    layout = detect_layout(header)
    reader = {"rangedock": _from_native, "simulate": _from_simulate, "uwb": _from_uwb}[layout]
    log = reader(cols, header, where)
    return log.select(anchor=anchor, tag=tag)


def _parse_rows(body: list[tuple[int, str]], header: list[str], where: str) -> NDArray[np.float64]:
    ncol = len(header)
    try:  # fast path (C parser); the loop below handles quotes and says what is wrong
        fast = np.loadtxt([text for _, text in body], delimiter=",", ndmin=2, dtype=float, comments=None)
        if fast.shape == (len(body), ncol):
            return fast
    except ValueError:
        pass
    out = np.empty((len(body), ncol))
    for r, (line_no, text) in enumerate(body):
        fields = [_unquote(f) for f in text.split(",")]
        if len(fields) != ncol:
            raise LogError(
                f"{where}: row {r + 1} (line {line_no}) has {len(fields)} fields, the header has {ncol}"
            )
        try:
            out[r] = [_number(f) for f in fields]
        except ValueError:
            bad = next(j for j, f in enumerate(fields) if not _is_number(f))
            raise LogError(
                f"{where}: row {r + 1} (line {line_no}), column {header[bad]}: {fields[bad]!r} is not a number"
            ) from None
    return out


def _unquote(text: str) -> str:
    """A field without surrounding blanks and one pair of double quotes ("1.5" is 1.5)."""
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] == '"':
        text = text[1:-1].strip()
    return text


def _number(text: str) -> float:
    """A field as a number: empty is nan; plain decimal notation only (no 1_000, no 0x10)."""
    if not text:
        return math.nan
    if "_" in text:
        raise ValueError(text)
    return float(text)


def _is_number(text: str) -> bool:
    try:
        _number(text)
    except ValueError:
        return False
    return True


def _require(cols: dict[str, NDArray[np.float64]], names: Sequence[str], where: str, layout: str, hint: str) -> None:
    missing = [n for n in names if n not in cols]
    if missing:
        if layout == "rangedock" and {"x", "y"} <= set(cols) and "x_m" not in cols:
            hint += "; bare x, y columns with t_s: the rangedock layout names a position x_m, y_m[, z_m]"
        raise LogError(
            f"{where}: missing column(s) {', '.join(missing)} for the {layout} layout; {hint}; "
            f"found columns: {', '.join(cols)}"
        )


def _axes_present(
    cols: dict[str, NDArray[np.float64]], pattern: str, where: str = "log", layout: str = ""
) -> list[str]:
    """Column names pattern.format(axis): [] when the x column is absent, else x, y and z if present.

    An x without a y is a malformed log (LogError naming the y column).
    """
    x, y, z = (pattern.format(a) for a in _AXES)
    if x not in cols:
        return []
    if y not in cols:
        _require(cols, [y], where, layout, f"{x} is given, so {y} is needed too (and {z} for 3D)")
    return [x, y, z] if z in cols else [x, y]


def _stack(cols: dict[str, NDArray[np.float64]], names: list[str]) -> NDArray[np.float64]:
    return np.column_stack([cols[n] for n in names])


def _ids(values: NDArray[np.float64], name: str, where: str) -> NDArray[np.int64]:
    bad = ~np.isfinite(values) | (values != np.round(values)) | (np.abs(values) > 2.0**53)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise LogError(f"{where}: row {row + 1}: {name} = {values[row]} is not an integer id")
    return values.astype(np.int64)


_NATIVE_HINT = (
    "a rangedock log needs t_s, range_m and odometry as dx_m,dy_m[,dz_m] (displacement since the "
    "previous row) or x_m,y_m[,z_m] (position), see docs/log-format.md"
)


def _layout_log(cols: dict[str, NDArray[np.float64]], where: str, layout: str, *, t: str, range_: str,
                odometry: list[str], kind: OdometryKind, truth: list[str], landmark: list[str], ids: bool = True,
                meta: dict[str, Any] | None = None) -> RangeLog:
    """The RangeLog of one layout's columns: the time, range and odometry columns named, the truth
    and landmark columns where given (empty: none), ``anchor_id`` and ``tag_id`` where present."""
    return RangeLog(
        t=cols[t], range=cols[range_], odometry=_stack(cols, odometry), odometry_kind=kind,
        anchor=_ids(cols["anchor_id"], "anchor_id", where) if ids and "anchor_id" in cols else None,
        tag=_ids(cols["tag_id"], "tag_id", where) if ids and "tag_id" in cols else None,
        true_position=_stack(cols, truth) if truth else None,
        landmark_position=_stack(cols, landmark) if landmark else None,
        layout=layout, source=where, meta=meta or {},
    )


def _from_native(cols: dict[str, NDArray[np.float64]], header: list[str], where: str) -> RangeLog:
    _require(cols, ["t_s", "range_m"], where, "rangedock", _NATIVE_HINT)
    disp = _axes_present(cols, "d{}_m", where, "rangedock")
    pos = _axes_present(cols, "{}_m", where, "rangedock")
    if disp and pos:
        raise LogError(
            f"{where}: both displacement (dx_m, ...) and position (x_m, ...) odometry columns; give one of them "
            "(a true position for scoring goes in true_x_m, ...)"
        )
    if not disp and not pos:
        _require(cols, ["dx_m", "dy_m"], where, "rangedock", _NATIVE_HINT)
    return _layout_log(cols, where, "rangedock", t="t_s", range_="range_m", odometry=disp or pos,
                       kind="displacement" if disp else "position",
                       truth=_axes_present(cols, "true_{}_m", where, "rangedock"),
                       landmark=_axes_present(cols, "landmark_{}_m", where, "rangedock"))


def _from_simulate(cols: dict[str, NDArray[np.float64]], header: list[str], where: str) -> RangeLog:
    hint = "Trajectory.to_csv writes t_s, measured_distance_m, measured_dx_m, measured_dy_m[, measured_dz_m]"
    _require(cols, ["t_s", "measured_distance_m", "measured_dx_m", "measured_dy_m"], where, "simulate", hint)
    disp = _axes_present(cols, "measured_d{}_m", where, "simulate")
    uav = _axes_present(cols, "uav_{}_m", where, "simulate")
    lm = _axes_present(cols, "landmark_{}_m", where, "simulate")
    m = len(disp)
    return _layout_log(cols, where, "simulate", t="t_s", range_="measured_distance_m", odometry=disp,
                       kind="displacement", truth=uav if len(uav) >= m else [], landmark=lm if len(lm) >= m else [],
                       ids=False)


def _from_uwb(cols: dict[str, NDArray[np.float64]], header: list[str], where: str) -> RangeLog:
    hint = "the uwb layout is t,range_m,anchor_id,tag_id,x,y,z,ax,ay,az,gt_dist_m,gt_outlier (../shared/data/uwb)"
    _require(cols, ["t", "range_m", "anchor_id", "x", "y", "z"], where, "uwb", hint)
    meta: dict[str, Any] = {}
    if "gt_outlier" in cols:
        meta["gt_outlier"] = cols["gt_outlier"].astype(bool)
    if "gt_dist_m" in cols:
        meta["gt_dist_m"] = cols["gt_dist_m"]
    xyz = ["x", "y", "z"]  # the trajectory is the odometry and the truth
    landmark = ["ax", "ay", "az"] if {"ax", "ay", "az"} <= set(cols) else []
    return _layout_log(cols, where, "uwb", t="t", range_="range_m", odometry=xyz, kind="position", truth=xyz,
                       landmark=landmark, meta=meta)


# -- writing ------------------------------------------------------------------------------
def write_log(log: RangeLog, path: str | Path) -> Path:
    """Write ``log`` in the native ``rangedock`` layout (docs/log-format.md).

    The odometry is written as it is held (displacement ``dx_m, ...`` or position ``x_m, ...``);
    ids and ground truth only when the log has them. ``read_log(write_log(log, p))`` gives the
    same arrays back (to the 12 significant digits written).
    """
    path = Path(path)
    cols = log.columns()
    names = list(cols)
    table = np.column_stack([np.asarray(a, dtype=float) for a in cols.values()])
    top = FORMAT_LINE + "\n" + ",".join(names)
    return write_file(path, lambda tmp: np.savetxt(tmp, table, delimiter=",", header=top, comments="", fmt="%.12g"))


def log_from_trajectory(trajectory: Any) -> RangeLog:
    """The log a simulated run would have recorded (same as ``read_log(trajectory.to_csv(p))``)."""
    cols = {k: np.asarray(v, dtype=float) for k, v in trajectory.columns().items()}
    return _from_simulate(cols, list(cols), trajectory.name)


def read_ranges(path: str | Path) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64] | None,
                                           NDArray[np.int64] | None]:
    """The ranges of a CSV without odometry, such as ``rangedock uwb decode --csv`` writes
    (columns ``t_s``, ``range_m`` and optionally ``anchor_id``, ``tag_id``; ``#`` lines are
    comments): ``(t, range, anchor, tag)``, sorted by time. For :func:`join_odometry`."""
    where = str(path)
    try:
        lines = [ln for ln in Path(path).read_text("utf-8").splitlines() if ln.strip() and not ln.startswith("#")]
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{where}: cannot read the ranges: {exc}") from None
    if not lines:
        raise LogError(f"{where}: no header and no ranges")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in ("t_s", "range_m") if c not in header]
    if missing:
        raise LogError(f"{where}: a ranges CSV needs the columns t_s and range_m (missing {', '.join(missing)}); "
                       f"its header is {','.join(header)}")
    col = {name: i for i, name in enumerate(header)}
    rows = [ln.split(",") for ln in lines[1:]]
    if not rows:
        raise LogError(f"{where}: the header but no range")

    def column(name: str, kind: type) -> NDArray[Any] | None:
        if name not in col:
            return None
        out = []
        for k, row in enumerate(rows):
            cell = row[col[name]].strip() if col[name] < len(row) else ""
            try:
                out.append(kind(cell) if cell else (math.nan if kind is float else -1))
            except ValueError:
                raise LogError(f"{where}: row {k + 2}: {name} = {cell!r} is not a number") from None
        return np.asarray(out, dtype=float if kind is float else np.int64)

    t, r = column("t_s", float), column("range_m", float)
    assert t is not None and r is not None
    order = np.argsort(t, kind="stable")
    anchor, tag = column("anchor_id", int), column("tag_id", int)
    return (t[order], r[order], None if anchor is None else anchor[order], None if tag is None else tag[order])


def join_odometry(ranges: tuple[Any, Any, Any, Any], odometry: RangeLog, *, time_offset: float = 0.0,
                  source: str = "") -> RangeLog:
    """A range log from ranges without odometry (:func:`read_ranges`: a UWB module's capture)
    and the odometry of another log (a flight log, a bag, a ULog: any :class:`RangeLog`).

    The ranges' times plus ``time_offset`` [s] are put on the odometry's clock (the module and
    the vehicle count time from different moments: the offset is the odometry log's time at the
    ranges' t = 0); the odometry position, and the truth where the odometry log has it, are
    interpolated linearly at each range. Ranges outside the odometry's time span are dropped
    (``meta["dropped_outside"]`` counts them), and so is a range with no odometry at all.
    """
    t, r, anchor, tag = ranges
    t = np.asarray(t, dtype=float) + float(time_offset)
    if not math.isfinite(float(time_offset)):
        raise LogError(f"time offset must be a finite number of seconds, got {time_offset!r}")
    ot = odometry.t
    inside = (t >= ot[0]) & (t <= ot[-1]) & np.isfinite(t)
    if not inside.any():
        raise LogError(
            f"{source or 'ranges'}: no range falls within the odometry's time span {ot[0]:.6g}-{ot[-1]:.6g} s "
            f"(the ranges span {np.nanmin(t):.6g}-{np.nanmax(t):.6g} s with the time offset {time_offset:g} s); "
            "give --time-offset: the odometry log's time at the ranges' t = 0")
    keep = np.flatnonzero(inside)
    pos = odometry.positions()

    def at(values: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.column_stack([np.interp(t[keep], ot, values[:, i]) for i in range(values.shape[1])])

    return RangeLog(
        t=t[keep], range=np.asarray(r, dtype=float)[keep], odometry=at(pos), odometry_kind="position",
        anchor=None if anchor is None else np.asarray(anchor)[keep],
        tag=None if tag is None else np.asarray(tag)[keep],
        true_position=None if odometry.true_position is None else at(odometry.true_position),
        landmark_position=None if odometry.landmark_position is None else at(odometry.landmark_position),
        layout="rangedock", source=source,
        meta={"dropped_outside": int((~inside).sum()), "time_offset_s": float(time_offset),
              "odometry_source": odometry.source},
        report=odometry.report,
    )
