"""Cost per range of the estimators in Python, replayed over real recordings (JSON on stdout).

For each recording (one anchor of each dataset in ../shared/data/uwb; a simulated
``journal_3d_noisy`` run when the shared data are absent) every estimator is replayed through
the navigator (:func:`rangedock.replay.replay`, what runs on board) ``--repeats`` times, and
per range are reported:

* ``ms_per_range``: the CPU time (``time.process_time``, so other processes on a shared
  machine do not count) of the whole replay divided by its ranges, the minimum over the
  repeats (the repeated-minimum figure: load only ever adds time);
* ``median_call_ms``: the median over the ranges of the CPU time of one navigator step
  (minimum over the repeats, range by range), which the occasional exact re-solve of
  ``recommended`` does not move;
* ``relative_to_paper`` (when ``paper`` is measured too): ``ms_per_range`` over the paper
  estimator's on the same recording, a figure of the code rather than of the machine.

The repeats are taken in rounds, one replay of every recording and estimator per round, so
that each minimum is drawn from the whole run: on a virtual machine whose host is shared, the
speed of the CPU itself drifts over minutes (the paper estimator's own figure moves with it:
compare ``relative_to_paper`` between runs), and a minimum over back-to-back repeats would
only see one phase of it.

The target of issue 10 (``recommended`` at most 0.1 ms per range, median over the
recordings, in Python on this machine) is checked on ``ms_per_range`` (the amortised figure:
the stricter of the two). The 1-, 5- and 15-minute load averages are printed beside.

    PYTHONPATH=src python benchmarks/estimator_cost.py --out benchmarks/results/estimator_cost.json
    PYTHONPATH=src python benchmarks/estimator_cost.py --estimators recommended paper --repeats 7
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from shared_data import uwb_data_dir

from rangedock.cli.progress import Progress
from rangedock.io.logs import read_log
from rangedock.navigator import DockingNavigator
from rangedock.replay import make_estimator, prepare_replay, replay_params

#: One anchor of each dataset: (file under data/uwb, anchor, label).
RECORDINGS = (
    ("rcv/rcv_1_ranges.csv", 1, "rcv 1 anchor 1 (5.5 Hz)"),
    ("rcv/rcv_3_ranges.csv", 2, "rcv 3 anchor 2 (5.5 Hz)"),
    ("rcv/rcv_5_ranges.csv", 1, "rcv 5 anchor 1 (5.5 Hz, straight lines)"),
    ("lias/lias_fast_tag0_ranges.csv", 1, "lias anchor 1 (100 Hz)"),
    ("librsf/librsf_ranges.csv", 105, "librsf anchor 105 (2 Hz)"),
)

TARGET_MS = 0.1


def _inputs() -> list[tuple[str, Any]]:
    base = uwb_data_dir()
    out = []
    if base is not None:
        for rel, anchor, label in RECORDINGS:
            path = base / rel
            if path.is_file():
                out.append((label, prepare_replay(read_log(path), anchor=anchor)))
    return out


def time_replay(inputs: Any, name: str) -> tuple[float, np.ndarray]:
    """(total CPU seconds, CPU seconds of each navigator step) of one replay."""
    params = replay_params(inputs)
    est = make_estimator(name, params)
    n = inputs.t.shape[0]
    nav = DockingNavigator(params, estimator=est, max_rejections=max(n, 1), max_displacement=math.inf)
    calls = np.empty(n - 1)
    clock = time.process_time
    start = clock()
    nav.start(float(inputs.range[0]))
    for k in range(1, n):
        t0 = clock()
        nav.step(float(inputs.range[k]), inputs.displacement[k])
        calls[k - 1] = clock() - t0
    return clock() - start, calls


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--estimators", nargs="+", default=["paper", "ekf", "recommended"])
    parser.add_argument("--repeats", type=int, default=7, help="rounds of replays (default 7)")
    parser.add_argument("--out", type=Path, default=None, metavar="JSON", help="also write the report here")
    args = parser.parse_args(argv)
    cases = _inputs()
    if not cases:
        print(json.dumps({"benchmark": "estimator_cost", "skipped": "shared UWB data not found (../shared/data/uwb)"}))
        return 0
    load_before = os.getloadavg()
    totals: dict[tuple[int, str], float] = {}
    per_call: dict[tuple[int, str], np.ndarray] = {}
    with Progress(len(cases) * len(args.estimators) * args.repeats, "replays") as bar:
        for _ in range(args.repeats):  # in rounds: see the module docstring
            for i, (_label, inputs) in enumerate(cases):
                for name in args.estimators:
                    total, calls = time_replay(inputs, name)
                    key = (i, name)
                    totals[key] = min(total, totals.get(key, math.inf))
                    per_call[key] = calls if key not in per_call else np.minimum(per_call[key], calls)
                    bar.update()
    rows: list[dict[str, Any]] = []
    for i, (label, inputs) in enumerate(cases):
        n = int(inputs.t.shape[0])
        row: dict[str, Any] = {"recording": label, "ranges": n, "estimators": {}}
        for name in args.estimators:
            row["estimators"][name] = {
                "ms_per_range": round(1e3 * totals[i, name] / n, 4),
                "median_call_ms": round(1e3 * float(np.median(per_call[i, name])), 4),
            }
            if "paper" in args.estimators:
                row["estimators"][name]["relative_to_paper"] = round(totals[i, name] / totals[i, "paper"], 2)
        rows.append(row)
    summary = {}
    for name in args.estimators:
        amort = [r["estimators"][name]["ms_per_range"] for r in rows]
        med = [r["estimators"][name]["median_call_ms"] for r in rows]
        summary[name] = {
            "median_ms_per_range": round(float(np.median(amort)), 4),
            "worst_ms_per_range": round(float(np.max(amort)), 4),
            "median_of_median_call_ms": round(float(np.median(med)), 4),
        }
        if "paper" in args.estimators:
            rel = [r["estimators"][name]["relative_to_paper"] for r in rows]
            summary[name]["median_relative_to_paper"] = round(float(np.median(rel)), 2)
    report = {
        "benchmark": "estimator_cost",
        "clock": "time.process_time, minimum over repeats taken in rounds",
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
        "recordings": rows,
        "summary": summary,
        "target_ms_per_range": TARGET_MS,
    }
    if "recommended" in summary:
        report["recommended_meets_target"] = summary["recommended"]["median_ms_per_range"] <= TARGET_MS
    text = json.dumps(report, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
