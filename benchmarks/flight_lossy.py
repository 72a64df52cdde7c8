"""A bad radio: docking flights of GPS-less ArduCopter SITL over a lossy, late UDP link.

    PYTHONPATH=src python benchmarks/flight_lossy.py                 # flies; benchmarks/results/flight_lossy.json
    PYTHONPATH=src python benchmarks/flight_lossy.py --update-doc    # and docs/flight.md's block
    PYTHONPATH=src python benchmarks/flight_lossy.py --from-json --update-doc   # docs from the JSON, no flying

Rows: 10, 20 and 30 % of the datagrams lost each way, each with 100-300 ms of vehicle-time
latency each way (uniform, the order kept, as a radio keeps it): SITL's MAVLink over UDP through
the relay of the tests (tests/vehicle/udp_relay.py, seeded per flight), ``rangedock fly
--connect udpin:...`` in its own process, ten flights a row (the landmark 20-40 m away on bearings
round the compass, as benchmarks/flight.py), one fresh SITL at a time at 10x.

Each flight is set beside the single integrator from its true start (benchmarks/flight.py's
``simulate_same_start``: the scenario's sensors, the same seed); the ratio is the flight's docking
time over that. The targets: at 10 and 20 % every flight takes off and docks within 1.5x; at 30 %
every flight docks or ends with one clear line (the vehicle on the ground or hovering: the relay
reads its last heartbeat and height on the way down); in every flight the JSON's loss (from the
sequence numbers) within 3 points of the loss the relay made on the way down.

SITL binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import add_result_arguments, fmt, replace_block, results
from flight import FENCE_MARGIN, LANDMARK_HEIGHT, SCENARIO, TAKEOFF, simulate_same_start, starts

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "vehicle"))
RESULTS = ROOT / "benchmarks" / "results" / "flight_lossy.json"
DOC = ROOT / "docs" / "flight.md"
START, END = "<!-- flight-lossy:start -->", "<!-- flight-lossy:end -->"
INSIDE = "RANGEDOCK_FLIGHT_LOSSY_NAMESPACE"
SPEEDUP = 10.0  # the relay, in Python, passes SITL's stream at 10x without falling behind (2 cores)
DELAY = (0.1, 0.3)  # vehicle seconds each way
#: (loss each way, the docking-time ratio bound or None: docked, or a clear ending)
ROWS = ((0.1, 1.5), (0.2, 1.5), (0.3, None))
RATIO_BOUND = 1.5
LOSS_POINTS = 0.03
VEHICLE_PORT, GROUND_PORT = 14560, 14550


def one_flight(i: int, loss: float, landmark_ne: tuple[float, float], sitl_dir: str | None,
               work: Path) -> dict[str, Any]:
    from udp_relay import UdpRelay

    from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl

    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    fence = math.hypot(*landmark_ne) + FENCE_MARGIN
    seed = 100 + i
    js = work / f"lossy{int(loss * 100)}_{i}.json"
    js.unlink(missing_ok=True)
    relay = UdpRelay(VEHICLE_PORT, GROUND_PORT, loss=loss, delay=DELAY, seed=1000 * int(loss * 100) + i,
                     speed_hint=SPEEDUP)
    relay.start()
    wall0 = time.perf_counter()
    origin = ",".join(f"{x}" for x in DEFAULT_HOME[:3])
    with ArduCopterSitl(sitl_dir, speedup=SPEEDUP, gps=False, serial1=False,
                        serial0=f"udpclient:127.0.0.1:{VEHICLE_PORT}") as _:
        proc = subprocess.run(
            [sys.executable, "-m", "rangedock", "fly", "--connect", f"udpin:127.0.0.1:{GROUND_PORT}",
             f"--origin={origin}", "--takeoff", f"{TAKEOFF:g}", "--landmark-ned", ",".join(f"{v:g}" for v in landmark),
             "--geofence", f"{fence:g}", "--max-time", "300", "--seed", str(seed), "--json", str(js)],
            capture_output=True, text=True, timeout=900)
        time.sleep(0.5)  # the vehicle's state after the end, as the relay reads it on the way down
    link = relay.stop()
    f = json.loads(js.read_text()) if js.exists() else None
    out: dict[str, Any] = {
        "flight": i, "loss": loss, "landmark_ned": list(landmark), "returncode": proc.returncode,
        "last_line": (proc.stderr.strip().splitlines() or [""])[-1], "relay": link,
        "wall_time_s": time.perf_counter() - wall0, "docked": bool(f and f["docked"]),
        "stop_reason": f["stop_reason"] if f else None, "docking_time_s": f["docking_time_s"] if f else None,
        "final_planar_distance_m": f["final_planar_distance_m"] if f else None,
        "missed_periods": f["missed_periods"] if f else None, "periods": f["periods"] if f else None,
        "measured_loss": f["link"]["loss"] if f and f["link"] else None,
        "round_trip_s": f["link"]["round_trip_s"] if f and f["link"] else None,
        "launch": f["launch"] if f else None, "link_warnings": f["link_warnings"] if f else None,
    }
    if f and f["docked"] and f["start_true_position_m"]:
        si = simulate_same_start(f["start_true_position_m"], landmark, seed)
        out["single_integrator_s"] = si["docking_time_s"]
        out["time_ratio"] = f["docking_time_s"] / si["docking_time_s"] if si["docking_time_s"] else None
    else:
        out["single_integrator_s"] = out["time_ratio"] = None
    return out


def settled(f: dict[str, Any]) -> bool:
    """The vehicle on the ground (disarmed, or below 0.5 m) or hovering in GUIDED, as the relay saw it last."""
    v = f["relay"].get("vehicle", {})
    return not v.get("armed", False) or v.get("height_m", 0.0) < 0.5 or v.get("mode") == 4


def acceptance(flights: list[dict[str, Any]], bound: float | None) -> dict[str, Any]:
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    gaps = [abs(f["measured_loss"] - f["relay"]["down"]["loss"]) for f in flights if f["measured_loss"] is not None]
    docked = sum(f["docked"] for f in flights)
    clear = sum(not f["docked"] and f["returncode"] in (1, 2) and bool(f["last_line"]) and settled(f) for f in flights)
    if bound is not None:
        ok = docked == len(flights) and all(f["time_ratio"] is not None and f["time_ratio"] <= bound for f in flights)
    else:
        ok = docked + clear == len(flights)
    ok = ok and len(gaps) == len(flights) and max(gaps, default=0.0) <= LOSS_POINTS
    takeoff_sent = [f["launch"].get("takeoff_sent", 0) for f in flights if f["launch"]]
    return {"flights": len(flights), "docked": docked, "clear_endings": clear, "ratio_bound": bound,
            "median_ratio": float(np.median(ratios)) if ratios else None, "max_ratio": max(ratios, default=None),
            "max_loss_gap": max(gaps, default=None),
            "relay_loss_down": float(np.mean([f["relay"]["down"]["loss"] for f in flights])),
            "relay_loss_up": float(np.mean([f["relay"]["up"]["loss"] for f in flights])),
            "median_round_trip_s": float(np.median([f["round_trip_s"] for f in flights if f["round_trip_s"]]))
            if any(f["round_trip_s"] for f in flights) else None,
            "delay_down_p05_p95_s": [min(f["relay"]["down"]["delay_vehicle_s"]["p05"] for f in flights),
                                     max(f["relay"]["down"]["delay_vehicle_s"]["p95"] for f in flights)],
            "max_takeoff_sent": max(takeoff_sent, default=None),
            "rearms": sum(f["launch"].get("rearms", 0) for f in flights if f["launch"]),
            "ok": bool(ok)}


def run_all(n: int, sitl_dir: str | None) -> dict[str, Any]:
    import tempfile

    out: dict[str, Any] = {"scenario": SCENARIO, "speedup": SPEEDUP, "takeoff_m": TAKEOFF,
                           "delay_vehicle_s": list(DELAY), "rows": {}}
    t0 = time.perf_counter()
    total, done = n * len(ROWS), 0
    with tempfile.TemporaryDirectory(prefix="rangedock-lossy-") as tmp:
        for loss, bound in ROWS:
            flights = []
            for i, lm in enumerate(starts(n)):
                f = one_flight(i, loss, lm, sitl_dir, Path(tmp))
                flights.append(f)
                done += 1
                eta = (time.perf_counter() - t0) / done * (total - done)
                print(f"\rflight {done}/{total} ({loss:.0%}): {'docked' if f['docked'] else f['stop_reason']}, "
                      f"ratio {f['time_ratio'] or math.nan:.2f}, loss {f['measured_loss'] or math.nan:.3f} "
                      f"(relay {f['relay']['down']['loss']:.3f}); ~{eta:.0f} s left   ", end="", file=sys.stderr,
                      flush=True)
            out["rows"][f"{loss:.0%}"] = {"loss": loss, "flights": flights, "acceptance": acceptance(flights, bound)}
    print(file=sys.stderr)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def doc_block(data: dict[str, Any]) -> str:
    rows = ["| loss each way | docked | ratio to the single integrator, median / worst | other endings | "
            "loss measured - made, worst [points] | round trip, median [s] | take-off commands sent, most | "
            "target |", "|---|---|---|---|---|---|---|---|"]
    for name, row in data["rows"].items():
        a = row["acceptance"]
        gap = None if a["max_loss_gap"] is None else 100 * a["max_loss_gap"]
        target = (f"10 of 10 docked within {a['ratio_bound']:g}x" if a["ratio_bound"] is not None
                  else "docked or a clear ending") + f", loss within {100 * LOSS_POINTS:g} points"
        rows.append(f"| {name} | {a['docked']} of {a['flights']} | {fmt(a['median_ratio'])} / {fmt(a['max_ratio'])} | "
                    f"{a['clear_endings']} clear | {fmt(gap, 1)} | {fmt(a['median_round_trip_s'])} | "
                    f"{a['max_takeoff_sent']} ({a['rearms']} re-arms) | "
                    f"{target}: {'**met**' if a['ok'] else '**not met**'} |")
    lo, hi = data["delay_vehicle_s"]
    got = [row["acceptance"]["delay_down_p05_p95_s"] for row in data["rows"].values()]
    rows += ["", f"GPS-less ArduCopter 4.6.2 SITL at {data['speedup']:g}x over UDP through the tests' relay "
             f"({1000 * lo:.0f}-{1000 * hi:.0f} ms of vehicle time drawn each way, the order kept: on the way down, "
             f"where the datagrams come close together, each waits for the one before it and 90 % of them got "
             f"{1000 * min(g[0] for g in got):.0f}-{1000 * max(g[1] for g in got):.0f} ms), take-off to "
             f"{data['takeoff_m']:g} m, ten flights a row, one SITL at a time. Written by "
             "`PYTHONPATH=src python benchmarks/flight_lossy.py --update-doc` "
             f"({data['wall_time_s'] / 60:.0f} min on 2 cores)."]
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--sitl", default=None, help="ArduCopter SITL folder (default: ../shared/tools/ardupilot-sitl)")
    add_result_arguments(ap, RESULTS)
    args = ap.parse_args()
    data = results(args, INSIDE, lambda: run_all(args.flights, args.sitl))
    print(json.dumps({name: row["acceptance"] for name, row in data["rows"].items()}, indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    main()
