"""Range-error statistics of the real UWB recordings, the source of the sensor-model defaults.

Prints JSON: per dataset the meta.json statistics (inlier bias and std of range - truth) and
numbers computed from the range files (quantisation, gross-outlier rate and sign, largest
error, dropouts, gaps, per-anchor rate, a straight-line scale fit), then the pooled values
the defaults in ``rangedock.sim.sensors.UWB_DEFAULTS`` are read from.

    PYTHONPATH=src python benchmarks/uwb_sensor_stats.py

Reads ``../shared/data/uwb`` (relative to the repository root) or ``$RANGEDOCK_SHARED/data/uwb``;
prints ``{"skipped": ...}`` when it is absent. Nothing is copied into the repository.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from shared_data import shared_dir


def data_root() -> Path:
    return shared_dir() / "data" / "uwb"


def dataset_stats(ranges: Path, meta: Path) -> dict[str, object]:
    import pandas as pd

    info = json.loads(meta.read_text())
    d = pd.read_csv(ranges)
    r = d["range_m"].to_numpy()
    err = r - d["gt_dist_m"].to_numpy()
    inlier = d["gt_outlier"].to_numpy() == 0
    gross = (r <= 0) | (np.abs(err) > 10.0)
    slope, _ = np.polyfit(d["gt_dist_m"].to_numpy()[inlier], r[inlier], 1)
    long_gaps, frac_missed, medians, durations = [], [], [], []
    for _, g in d.groupby("anchor_id"):
        dt = np.diff(g["t"].to_numpy())
        med = float(np.median(dt))
        medians.append(med)
        frac_missed.append(float(np.mean(dt > 2 * med)))
        long_gaps.append(int(np.sum(dt > 1.0)))
        durations.append(float(g["t"].max() - g["t"].min()))
    on_cm = np.abs(r * 100 - np.round(r * 100)) < 1e-6
    return {
        "n_ranges": int(r.size),
        "meta_inlier_bias_m": info["range_minus_gt_inliers"]["mean"],
        "meta_inlier_std_m": info["range_minus_gt_inliers"]["std"],
        "fraction_whole_cm": float(np.mean(on_cm)),
        "gross_fraction": float(np.mean(gross)),
        "gross_count": int(np.sum(gross)),
        "gross_short_count": int(np.sum(gross & (err < 0))),
        "max_abs_error_m": float(np.max(np.abs(err))),
        "nlos_like_fraction_1_to_10m_long": float(np.mean((err > 1.0) & (err <= 10.0))),
        "fraction_intervals_over_2x_median": float(np.mean(frac_missed)),
        "gaps_over_1s_per_anchor_per_s": float(np.sum(long_gaps) / np.sum(durations)),
        "longest_gap_s": float(d.groupby("anchor_id")["t"].apply(lambda s: np.diff(s.to_numpy()).max()).max()),
        "median_interval_s": float(np.median(medians)),
        "inlier_scale_fit_minus_1": float(slope - 1.0),
    }


def main() -> int:
    root = data_root()
    if not root.is_dir():
        print(json.dumps({"skipped": f"no data at {root}"}))
        return 0
    cases = [
        (f"rcv_{i}", root / "rcv" / f"rcv_{i}_ranges.csv", root / "rcv" / f"rcv_{i}_meta.json") for i in range(1, 7)
    ]
    cases += [
        ("lias_fast_tag0", root / "lias" / "lias_fast_tag0_ranges.csv", root / "lias" / "lias_fast_meta.json"),
        ("librsf", root / "librsf" / "librsf_ranges.csv", root / "librsf" / "librsf_meta.json"),
    ]
    out: dict[str, object] = {}
    for name, ranges, meta in cases:
        if ranges.is_file() and meta.is_file():
            out[name] = dataset_stats(ranges, meta)
    stats = [v for v in out.values() if isinstance(v, dict)]
    rcv = [out[k] for k in out if k.startswith("rcv")]
    pooled: dict[str, float] = {
        "median_inlier_bias_m": float(np.median([s["meta_inlier_bias_m"] for s in stats])),
        "median_inlier_std_m": float(np.median([s["meta_inlier_std_m"] for s in stats])),
    }
    if rcv:
        n = sum(s["n_ranges"] for s in rcv)  # type: ignore[misc]
        g = sum(s["gross_count"] for s in rcv)  # type: ignore[misc]
        pooled.update(
            rcv_gross_fraction=g / n,
            rcv_gross_short_share=sum(s["gross_short_count"] for s in rcv) / g,  # type: ignore[misc]
            rcv_max_abs_error_m=max(s["max_abs_error_m"] for s in rcv),  # type: ignore[type-var]
            rcv_median_fraction_intervals_over_2x_median=float(
                np.median([s["fraction_intervals_over_2x_median"] for s in rcv])
            ),
            rcv_median_gaps_over_1s_per_anchor_per_s=float(
                np.median([s["gaps_over_1s_per_anchor_per_s"] for s in rcv])
            ),
            rcv_median_interval_s=float(np.median([s["median_interval_s"] for s in rcv])),
        )
    out["pooled"] = pooled
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
