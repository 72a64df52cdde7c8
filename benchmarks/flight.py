"""Section VI on a real autopilot: docking flights of ArduCopter SITL beside the single integrator.

    PYTHONPATH=src python benchmarks/flight.py                       # runs, writes benchmarks/results/flight.json
    PYTHONPATH=src python benchmarks/flight.py --update-doc           # and docs/flight.md, its figure, the
                                                                      # reproduction report's table
    PYTHONPATH=src python benchmarks/flight.py --from-json --update-doc   # docs from the JSON, no flying

Ten flights of the Fig. 2d gains (scenario ``section6_experiment``: alpha = 10, beta = 5, C = 4,
U = 0.75 m/s, T = 0.1 s, d_eps = 1.5 m, its UWB noise) from different starting points (the
landmark 20-40 m away, bearings spread round the compass), each in a fresh SITL at 20x real
time with ``rangedock.vehicle.fly.fly``: without GPS (``gps-denied-flow.parm``: EKF3 from
SITL's optical flow and rangefinder, the odometry is the EKF's local position, drift included),
then the same ten with GPS. Each flight is set beside ``rangedock.simulate`` of the same start
(the vehicle's true position when docking began) with the same scenario: the single integrator
p_{k+1} = p_k + T u_k of the paper.

Per flight: docked, docking time (vehicle seconds from the first command to DOCKED), its ratio to
the simulated docking time, the final true planar distance, the path length (true, and
simulated), the largest command against U, the largest distance from the start against the
geofence (the initial distance + 10 m), the link's own CPU time per control period (receiving,
parsing, sending: ``FlightResult.link_ms_per_period``), and the planar distance against time for
the figure. The acceptance of issue 12 is evaluated in ``acceptance``.

SITL binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import replace_block
from netns import inside, rerun_inside

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "flight.json"
DOC = ROOT / "docs" / "flight.md"
FIGURE = ROOT / "docs" / "figures" / "flight_distance.png"
REPRO_TABLE = ROOT / "docs" / "flight-table.md"
START, END = "<!-- flight-table:start -->", "<!-- flight-table:end -->"
INSIDE = "RANGEDOCK_FLIGHT_NAMESPACE"

SCENARIO = "section6_experiment"
SPEEDUP = 20.0
TAKEOFF = 4.0          # flight height [m] (optical flow: ground speed up to 1.5 x height; rangefinder to 7 m)
LANDMARK_HEIGHT = 2.5  # the landmark's height [m]: relative height 1.5 m, as in the scenario
FENCE_MARGIN = 10.0    # geofence radius = initial distance + this [m]
ACCEPT = {"docked_of_10": 9, "time_ratio": 1.5, "final_planar_m": 2.0, "link_ms": 2.0}


def starts(n: int = 10) -> list[tuple[float, float]]:
    """Landmark positions (north, east) [m] relative to the take-off point: 20 to 40 m away,
    bearings 36 degrees apart, offset so that no two flights share a direction."""
    out = []
    for i in range(n):
        d = 20.0 + 20.0 * i / (n - 1)
        bearing = math.radians(15.0 + 360.0 * i / n + (i % 2) * 5.0)
        out.append((round(d * math.cos(bearing), 2), round(d * math.sin(bearing), 2)))
    return out


def simulate_same_start(start_ned: list[float], landmark_ned: tuple[float, float, float], seed: int) -> dict[str, Any]:
    """The single-integrator run of the scenario from the flight's start."""
    import rangedock as rd
    from rangedock.sim.landmark import StaticLandmark

    sc = rd.load_scenario(SCENARIO)
    q0 = np.array([start_ned[0] - landmark_ned[0], start_ned[1] - landmark_ned[1], -start_ned[2]])
    sc = dataclasses.replace(sc, uav_start=q0, landmark=StaticLandmark(np.array([0.0, 0.0, -landmark_ned[2]])),
                             seed=seed, duration=300.0)
    tr = rd.simulate(sc, stop_when_docked=True)
    docked = int(tr.status[-1]) == 2
    path = float(np.sum(np.hypot(*np.diff(tr.uav_position[:, :2], axis=0).T)))
    return {"docked": docked, "docking_time_s": float(tr.t[-1]) if docked else None, "path_length_m": path,
            "final_planar_distance_m": float(tr.distance[-1]),
            "series": [(round(float(t), 2), round(float(d), 3))
                       for t, d in zip(tr.t[::5], tr.distance[::5], strict=True)]}


def one_flight(i: int, landmark_ne: tuple[float, float], gps: bool, sitl_dir: str | None) -> dict[str, Any]:
    import rangedock as rd
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl
    from rangedock.vehicle.sources import SimRange

    sc = rd.load_scenario(SCENARIO)
    landmark = (landmark_ne[0], landmark_ne[1], -LANDMARK_HEIGHT)
    d0 = math.hypot(*landmark_ne)
    fence = d0 + FENCE_MARGIN
    seed = 100 + i
    wall0 = time.perf_counter()
    with ArduCopterSitl(sitl_dir, speedup=SPEEDUP, gps=gps, serial1=False) as sitl:
        link = MavlinkLink(sitl.connection)
        try:
            result = fly(link, detect(link), sc.params, SimRange(landmark, sc.range_sensor, seed=seed),
                         takeoff=TAKEOFF, origin=None if gps else DEFAULT_HOME[:3], geofence=fence, max_time=300.0,
                         initial_estimate=sc.initial_estimate)
        finally:
            link.close()
    f = result.to_dict(series=True)
    series = f.pop("true_distance_series")
    start = f["start_true_position_m"] or [0.0, 0.0, -TAKEOFF]
    sim = simulate_same_start(start, landmark, seed)
    ratio = (f["docking_time_s"] / sim["docking_time_s"]
             if f["docking_time_s"] is not None and sim["docking_time_s"] else None)
    return {
        "flight": i, "gps": gps, "landmark_ned": list(landmark), "start_true_ned": start,
        "initial_planar_distance_m": d0,
        "docked": f["docked"], "stop_reason": f["stop_reason"], "docking_time_s": f["docking_time_s"],
        "sim_docking_time_s": sim["docking_time_s"], "time_ratio": ratio,
        "final_planar_distance_m": f["final_planar_distance_m"], "final_distance_m": f["final_distance_m"],
        "path_length_m": f["path_length_m"], "sim_path_length_m": sim["path_length_m"],
        "ekf_path_length_m": f["ekf_path_length_m"],
        "mean_true_speed_mps": (f["path_length_m"] / f["vehicle_time_s"]) if f["vehicle_time_s"] else None,
        "max_command_mps": f["max_command_mps"], "max_speed_mps": f["max_speed_mps"],
        "max_fence_distance_m": f["max_fence_distance_m"], "geofence_m": fence,
        "inside_geofence": f["stop_reason"] != "geofence" and f["max_fence_distance_m"] <= fence,
        "rejections": f["rejections"], "periods": f["periods"], "missed_periods": f["missed_periods"],
        "link_ms_per_period": f["link_ms_per_period"], "navigator_ms_per_period": f["navigator_ms_per_period"],
        "vehicle_time_s": f["vehicle_time_s"], "wall_time_s": time.perf_counter() - wall0,
        "series": series[::4], "sim_series": sim["series"],
    }


def acceptance(flights: list[dict[str, Any]]) -> dict[str, Any]:
    docked = [f for f in flights if f["docked"]]
    ratios = [f["time_ratio"] for f in flights if f["time_ratio"] is not None]
    finals = [f["final_planar_distance_m"] for f in flights if f["final_planar_distance_m"] is not None]
    return {
        "flights": len(flights),
        "docked": len(docked),
        "docked_ok": len(docked) >= ACCEPT["docked_of_10"] * len(flights) / 10,
        "max_time_ratio": max(ratios) if ratios else None,
        "time_ratio_ok": all(f["time_ratio"] is not None and f["time_ratio"] <= ACCEPT["time_ratio"] for f in docked),
        "max_final_planar_distance_m": max(finals) if finals else None,
        "final_distance_ok": all(f["final_planar_distance_m"] <= ACCEPT["final_planar_m"] for f in docked),
        "inside_geofence_ok": all(f["inside_geofence"] for f in flights),
        "max_command_ratio": max(f["max_command_mps"] / f["max_speed_mps"] for f in flights),
        "command_ok": all(f["max_command_mps"] <= f["max_speed_mps"] * (1 + 1e-9) for f in flights),
        "median_link_ms_per_period": float(np.median([f["link_ms_per_period"] for f in flights])),
        "max_link_ms_per_period": float(max(f["link_ms_per_period"] for f in flights)),
        "link_ok": max(f["link_ms_per_period"] for f in flights) <= ACCEPT["link_ms"],
    }


def run_all(n: int, sitl_dir: str | None, gps_too: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"scenario": SCENARIO, "speedup": SPEEDUP, "takeoff_m": TAKEOFF,
                           "landmark_height_m": LANDMARK_HEIGHT, "acceptance_targets": ACCEPT}
    sets = [("gps_denied", False)] + ([("gps", True)] if gps_too else [])
    total = n * len(sets)
    done = 0
    t0 = time.perf_counter()
    for name, gps in sets:
        flights = []
        for i, lm in enumerate(starts(n)):
            f = one_flight(i, lm, gps, sitl_dir)
            flights.append(f)
            done += 1
            eta = (time.perf_counter() - t0) / done * (total - done)
            print(f"\rflight {done}/{total} ({name}): {'docked' if f['docked'] else f['stop_reason']} in "
                  f"{f['docking_time_s'] or float('nan'):.1f} s, ratio {f['time_ratio'] or float('nan'):.2f}; "
                  f"~{eta:.0f} s left   ", end="", file=sys.stderr, flush=True)
        out[name] = {"flights": flights, "acceptance": acceptance(flights)}
    print(file=sys.stderr)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def dump(data: dict[str, Any]) -> str:
    """JSON, indented, with each time series on one line (they are most of the file)."""
    series: list[str] = []

    def strip(obj: Any) -> Any:
        if isinstance(obj, dict):
            out = {}
            for k, v in obj.items():
                if k in ("series", "sim_series"):
                    series.append(json.dumps(v, separators=(",", ":")))
                    out[k] = f"@@series{len(series) - 1}@@"
                else:
                    out[k] = strip(v)
            return out
        if isinstance(obj, list):
            return [strip(v) for v in obj]
        return obj

    text = json.dumps(strip(data), indent=1)
    for i, s in enumerate(series):
        text = text.replace(f'"@@series{i}@@"', s)
    return text + "\n"


# -- documents ----------------------------------------------------------------------------------
def _f(x: Any, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def table(block: dict[str, Any]) -> str:
    rows = ["| flight | landmark (N, E) [m] | d_0 [m] | docked | docking time [s] | simulated [s] | ratio | "
            "final planar distance [m] | path [m] | simulated path [m] | max command [m/s] | "
            "max from start / fence [m] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in block["flights"]:
        lm = f["landmark_ned"]
        rows.append(
            f"| {f['flight'] + 1} | {lm[0]:.1f}, {lm[1]:.1f} | {f['initial_planar_distance_m']:.1f} | "
            f"{'yes' if f['docked'] else 'no (' + f['stop_reason'] + ')'} | {_f(f['docking_time_s'], 1)} | "
            f"{_f(f['sim_docking_time_s'], 1)} | {_f(f['time_ratio'])} | {_f(f['final_planar_distance_m'])} | "
            f"{_f(f['path_length_m'], 1)} | {_f(f['sim_path_length_m'], 1)} | {_f(f['max_command_mps'], 3)} | "
            f"{_f(f['max_fence_distance_m'], 1)} / {_f(f['geofence_m'], 1)} |")
    a = block["acceptance"]
    ratios = [f["time_ratio"] for f in block["flights"] if f["time_ratio"] is not None]
    rows += ["", f"Docked: **{a['docked']} of {a['flights']}**; docking time over the simulated one: "
             f"median {_f(float(np.median(ratios)) if ratios else None)}, largest {_f(a['max_time_ratio'])}; "
             f"largest final planar distance {_f(a['max_final_planar_distance_m'])} m; largest command "
             f"{_f(a['max_command_ratio'], 3)} U; every flight inside its geofence: "
             f"{'yes' if a['inside_geofence_ok'] else 'no'}; the link's CPU time per control period: median "
             f"{_f(a['median_link_ms_per_period'], 3)} ms, largest {_f(a['max_link_ms_per_period'], 3)} ms."]
    return "\n".join(rows)


def costs(data: dict[str, Any]) -> str:
    """What the real vehicle costs against the single integrator, in numbers."""
    fl = data["gps_denied"]["flights"]
    docked = [f for f in fl if f["docked"] and f["time_ratio"] is not None]
    if not docked:
        return "No GPS-denied flight docked."
    extra_t = [f["docking_time_s"] - f["sim_docking_time_s"] for f in docked]
    extra_p = [f["path_length_m"] - f["sim_path_length_m"] for f in docked]
    scale = [f["ekf_path_length_m"] / f["path_length_m"] for f in docked if f.get("ekf_path_length_m")]
    speed = [f["mean_true_speed_mps"] for f in docked if f.get("mean_true_speed_mps")]
    lines = [f"Over the {len(docked)} docked GPS-denied flights the real vehicle took "
             f"{_f(float(np.median(extra_t)), 1)} s longer than the single integrator (median; "
             f"{_f(min(extra_t), 1)} to {_f(max(extra_t), 1)} s) and its true path was "
             f"{_f(float(np.median(extra_p)), 1)} m longer (median; negative: shorter, the excitation's turns "
             "rounded off)."]
    if scale and speed:
        lines.append(f"The EKF's optical-flow odometry read the path {_f(100 * (float(np.median(scale)) - 1), 1)} % "
                     f"longer than it truly was (median of path(EKF) / path(true)): the vehicle, tracking U in "
                     f"its own estimate, truly flew at {_f(float(np.median(speed)), 3)} m/s on average (median, "
                     f"against U = {docked[0]['max_speed_mps']:g} m/s).")
    if "gps" in data:
        g = [f for f in data["gps"]["flights"] if f["docked"] and f["time_ratio"] is not None]
        if g:
            def med(fl: list[dict[str, Any]], key: str) -> str:
                return _f(float(np.median([f[key] for f in fl])))

            gs = float(np.median([f["mean_true_speed_mps"] for f in g]))
            g_scale = float(np.median([f["ekf_path_length_m"] / f["path_length_m"] for f in g]))
            lines.append(f"With GPS (the EKF's odometry within {_f(100 * abs(1 - g_scale), 1)} % of the truth) the "
                         f"median ratio is {med(g, 'time_ratio')} against {med(docked, 'time_ratio')} without, "
                         f"and the mean true speed {_f(gs, 3)} m/s: acceleration limits and tracking lag "
                         f"alone cost that much, and the real vehicle's path is shorter than the single "
                         f"integrator's because it rounds off the excitation's turns. Without GPS the vehicle truly "
                         f"flew {_f(100 * (1 - float(np.median(speed)) / gs), 1)} % slower than with it, of which "
                         f"the odometry's scale error accounts for {_f(100 * (float(np.median(scale)) - 1), 1)} "
                         f"points. Median final planar distance: {med(g, 'final_planar_distance_m')} m with GPS, "
                         f"{med(docked, 'final_planar_distance_m')} m without.")
    return " ".join(lines)


def figure(data: dict[str, Any], path: Path) -> None:
    plot_flights(data["gps_denied"]["flights"], path,
                 "ArduCopter SITL without GPS (solid) and the single integrator (dotted), Fig. 2d gains")


def plot_flights(flights: list[dict[str, Any]], path: Path, title: str) -> None:
    """The Fig. 5-style figure: true planar distance against vehicle time, every flight (solid) beside
    its single-integrator simulation (dotted); also used by benchmarks/flight_px4.py."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, f in enumerate(flights):
        s = np.array(f["series"], dtype=float)
        color = f"C{k % 10}"
        ax.plot(s[:, 0], s[:, 1], color=color, lw=1.3, label=f"flight {f['flight'] + 1}")
        sim = np.array(f["sim_series"], dtype=float)
        ax.plot(sim[:, 0], sim[:, 1], color=color, lw=0.8, ls=":")
    ax.axhline(1.5, color="k", lw=0.8, ls="--")
    ax.text(1, 1.7, "d_eps = 1.5 m", fontsize=8)
    ax.set_xlabel("time since the first command [s] (vehicle clock)")
    ax.set_ylabel("true planar distance [m]")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def doc_block(data: dict[str, Any]) -> str:
    parts = [
        "Generated by `PYTHONPATH=src python benchmarks/flight.py --update-doc` from "
        "[benchmarks/results/flight.json](../benchmarks/results/flight.json); do not edit by hand.",
        "",
        f"![planar distance against time](figures/{FIGURE.name})",
        "",
        "### Without GPS (optical flow, as in the paper)",
        "",
        table(data["gps_denied"]),
        "",
        costs(data),
    ]
    if "gps" in data:
        parts += ["", "### With GPS", "", table(data["gps"])]
    return "\n".join(parts)


def update_docs(data: dict[str, Any]) -> None:
    figure(data, FIGURE)
    replace_block(DOC, START, END, doc_block(data))
    # the reproduction report (rangedock reproduce --out docs/) includes this file when it is there
    REPRO_TABLE.write_text(
        "Section VI flown by ArduCopter SITL without GPS (`benchmarks/flight.py`, see [flight.md](flight.md)):\n\n"
        + f"![planar distance against time](figures/{FIGURE.name})\n\n" + table(data["gps_denied"]) + "\n\n"
        + costs(data) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=10)
    ap.add_argument("--no-gps-table", action="store_true", help="fly only the GPS-denied set")
    ap.add_argument("--sitl", default=None,
                    help="folder of the arducopter binary (default ../shared/tools/ardupilot-sitl)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true", help="write docs/flight.md's table, the figure and "
                    "docs/flight-table.md (for the reproduction report)")
    ap.add_argument("--from-json", action="store_true", help="do not fly: read --out and write the docs")
    args = ap.parse_args()
    if args.from_json:
        data = json.loads(args.out.read_text())
    elif not inside(INSIDE):
        rerun_inside(INSIDE)
    else:
        data = run_all(args.flights, args.sitl, not args.no_gps_table)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(dump(data))
        summary = {k: data[k]["acceptance"] for k in ("gps_denied", "gps") if k in data}
        print(json.dumps(summary, indent=2))
    if args.update_doc:
        update_docs(data)
        print(f"docs written: {DOC}, {FIGURE}, {REPRO_TABLE}", file=sys.stderr)


if __name__ == "__main__":
    main()
