"""Plots of a flight campaign: the docking-time ratio against the wind, and the failed flights' tracks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._mpl import pyplot

__all__ = ["ratio_against_wind", "failed_tracks", "FIGURES"]

#: The figures ``rangedock campaign`` writes beside report.md.
FIGURES = ("ratio_vs_wind.png", "failed_tracks.png")


def ratio_against_wind(rows: list[dict[str, Any]], *, ax: Any = None) -> Any:
    """Each docked flight's docking time over the single integrator's, against its wind speed (the
    landmark's distance where the campaign has no wind); failed flights marked on the axis."""
    ax = pyplot().subplots(figsize=(5.5, 3.6))[1] if ax is None else ax
    windy = any(r.get("wind_speed_mps") is not None for r in rows)
    key, label = ("wind_speed_mps", "wind speed [m/s]") if windy else ("distance_m", "landmark distance [m]")
    docked = [r for r in rows if r.get("docked") and r.get("time_ratio") is not None]
    failed = [r for r in rows if not r.get("docked")]
    for gps, marker in ((False, "o"), (True, "s")):
        pts = [r for r in docked if bool(r.get("gps")) == gps]
        if pts:
            ax.scatter([r[key] for r in pts], [r["time_ratio"] for r in pts], s=18, marker=marker,
                       label="GPS" if gps else "GPS-less")
    if failed:
        ax.scatter([r[key] or 0.0 for r in failed], [0.0] * len(failed), marker="x", color="C3", s=30,
                   label=f"not docked ({len(failed)})", clip_on=False)
    ax.axhline(1.0, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel(label)
    ax.set_ylabel("docking time / single integrator's")
    ax.set_ylim(bottom=0.0)
    ax.set_title(f"{len(docked)} of {len(rows)} flights docked")
    if docked or failed:
        ax.legend(fontsize=8)
    ax.figure.tight_layout()
    return ax.figure


def _track(path: Path) -> np.ndarray | None:
    """The true planar track relative to the landmark (x, y) from a flight log, or None."""
    try:
        lines = [ln for ln in path.read_text(encoding="utf-8", errors="replace").splitlines()
                 if ln and not ln.startswith("#")]  # the log's comment lines come before its header
        data = np.genfromtxt(lines, delimiter=",", names=True) if len(lines) > 1 else np.empty(0)
    except (OSError, ValueError):
        return None
    if data.size == 0 or data.dtype.names is None or not {"true_x_m", "landmark_x_m"} <= set(data.dtype.names):
        return None
    # the vehicle's true position and the landmark's, both north-east: the track relative to it
    xy = np.stack([np.atleast_1d(data["true_x_m"] - data["landmark_x_m"]),
                   np.atleast_1d(data["true_y_m"] - data["landmark_y_m"])], axis=1)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    return xy if len(xy) else None


def failed_tracks(out: str | Path, rows: list[dict[str, Any]], *, ax: Any = None) -> Any:
    """The true tracks (relative to the landmark, at the origin) of the flights that did not dock,
    from their logs in ``out/flights/<i>/flight.csv``; an empty panel that says so when all docked."""
    ax = pyplot().subplots(figsize=(5, 5))[1] if ax is None else ax
    failed = [r for r in rows if not r.get("docked")]
    drawn = 0
    for r in failed:
        xy = _track(Path(out) / "flights" / str(r["flight"]) / "flight.csv")
        if xy is None:
            continue
        ax.plot(xy[:, 1], xy[:, 0], lw=1.0, label=f"flight {r['flight']}: {r.get('stop_reason')}")
        ax.plot(xy[0, 1], xy[0, 0], "o", color=ax.lines[-1].get_color(), ms=4)
        drawn += 1
    ax.plot(0.0, 0.0, "*", color="k", ms=10, label="landmark")
    if not failed:
        ax.set_title("every flight docked")
    else:
        ax.set_title(f"{len(failed)} flights not docked ({drawn} with a log)")
    ax.set_xlabel("east of the landmark [m]")
    ax.set_ylabel("north of the landmark [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.figure.tight_layout()
    return ax.figure
