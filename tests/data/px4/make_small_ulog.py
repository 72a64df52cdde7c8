"""Make ``docking_sih.ulg`` from the ULog of a PX4 SITL docking flight (kept here for provenance).

    python benchmarks/px4_flight.py --landmark-ned 8,-6,-3 --ulog flight.ulg    # in a private namespace
    python tests/data/px4/make_small_ulog.py flight.ulg 8,-6,-3

Keeps the three topics ``rangedock.io.ulog`` reads (``distance_sensor``, ``vehicle_local_position``,
``vehicle_global_position_groundtruth``), from one vehicle second before the first UWB range to
the last one, with ``vehicle_local_position`` thinned to every 4th sample (about 31 Hz) and the
ground truth to every 2nd (25 Hz), so the file stays well under 1 MB. Written with pyulog.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pyulog import ULog

TOPICS = ["distance_sensor", "vehicle_local_position", "vehicle_global_position_groundtruth"]
THIN = {"vehicle_local_position": 4, "vehicle_global_position_groundtruth": 2}


def main(src: str, out: str = str(Path(__file__).with_name("docking_sih.ulg"))) -> None:
    ulog = ULog(src, TOPICS)
    uwb = [d for d in ulog.data_list if d.name == "distance_sensor" and int(np.median(d.data["orientation"])) != 25]
    t = uwb[0].data["timestamp"]
    t0, t1 = int(t[0]) - 1_000_000, int(t[-1]) + 100_000
    for d in ulog.data_list:
        ts = d.data["timestamp"]
        keep = np.flatnonzero((ts >= t0) & (ts <= t1))[:: THIN.get(d.name, 1)]
        d.data = {k: v[keep] for k, v in d.data.items()}
    ulog._logged_messages = []  # the console messages are not needed
    ulog.write_ulog(out)
    print(out, Path(out).stat().st_size, "bytes")


if __name__ == "__main__":
    main(*sys.argv[1:2])
