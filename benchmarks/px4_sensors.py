"""EKF2 on SIH's sensors: what SIH's barometer and GPS truly measure, and PX4's Hold height with each EKF2 setting.

    PYTHONPATH=src python benchmarks/px4_sensors.py                  # flies, writes results/px4_sensors.json
    PYTHONPATH=src python benchmarks/px4_sensors.py --update-doc     # and the block of docs/px4.md
    PYTHONPATH=src python benchmarks/px4_sensors.py --from-json --update-doc
    PYTHONPATH=src python benchmarks/px4_sensors.py --ulog FLIGHT.ulg   # only analyse one ULog

Flies the setpoint-loss flight of the PX4 tests (``benchmarks/px4_flight.py --landmark-ned
20,-15,-3 --event loss --event-after 5 --watch 20``: the uplink dies 5 s into a docking, PX4's
failsafe switches to Hold) ``--runs`` times with PX4's EKF2 defaults and as many with
:data:`rangedock.vehicle.px4_sitl.SIH_SENSOR_PARAMS`, and reads each flight's ULog:

* the simulated sensors against SIH's truth (``vehicle_global_position_groundtruth``,
  ``vehicle_local_position_groundtruth``): the barometer's altitude (``vehicle_air_data``), the
  GPS receiver's altitude and velocity (``sensor_gps``), with the accuracies the GPS reports
  (``epv``, ``s_variance_m_s``) and the EKF2 noise parameters in the log;
* EKF2's altitude and vertical velocity error over the flight (after the first 10 s);
* over the 10 s from the switch to Hold: the true altitude's span (max - min) and its largest
  departure from the altitude at the loss, and EKF2's span.

PX4 binds every interface: the script runs itself inside ``unshare -n`` (loopback only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import replace_block
from netns import inside, rerun_inside

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "px4_sensors.json"
DOC = ROOT / "docs" / "px4.md"
START, END = "<!-- px4-sensors:start -->", "<!-- px4-sensors:end -->"
INSIDE = "RANGEDOCK_PX4_SENSORS_NAMESPACE"
LOSS = {"landmark": (20.0, -15.0, -3.0), "event": "loss", "event_after": 5.0, "watch": 20.0}
HOLD = 10.0  # vehicle seconds of Hold judged (issue 13: "holding altitude within 1 m for 10 s")


def _topics(ulog: str) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, Any]]:
    from pyulog import ULog

    names = ["vehicle_air_data", "sensor_gps", "vehicle_global_position_groundtruth", "vehicle_local_position",
             "vehicle_local_position_groundtruth", "vehicle_status"]
    u = ULog(ulog, names)
    return {x.name: x.data for x in u.data_list if x.multi_id == 0}, dict(u.initial_parameters)


def _at(d: dict[str, np.ndarray], t: np.ndarray, field: str) -> np.ndarray:
    return np.interp(t, d["timestamp"] / 1e6, d[field])


def _span(x: np.ndarray) -> float:
    return float(np.max(x) - np.min(x))


def analyse(ulog: str, hold_t: float | None = None, loss_t: float | None = None) -> dict[str, Any]:
    """Sensor and EKF2 errors against SIH's truth from a ULog; the Hold window when ``hold_t`` (vehicle s) is given."""
    d, params = _topics(ulog)
    truth_g, truth_l = d["vehicle_global_position_groundtruth"], d["vehicle_local_position_groundtruth"]
    air, gps, lp = d["vehicle_air_data"], d["sensor_gps"], d["vehicle_local_position"]
    t_air, t_gps, t_lp = air["timestamp"] / 1e6, gps["timestamp"] / 1e6, lp["timestamp"] / 1e6
    baro_err = air["baro_alt_meter"] - _at(truth_g, t_air, "alt")
    gps_alt_err = gps["altitude_msl_m"] - _at(truth_g, t_gps, "alt")
    gps_vel_err = np.stack([gps["vel_n_m_s"] - _at(truth_l, t_gps, "vx"), gps["vel_e_m_s"] - _at(truth_l, t_gps, "vy"),
                            gps["vel_d_m_s"] - _at(truth_l, t_gps, "vz")])
    flying = t_lp > t_lp[0] + 10.0
    ekf_alt_err = (lp["ref_alt"] - lp["z"]) - _at(truth_g, t_lp, "alt")
    ekf_vz_err = lp["vz"] - _at(truth_l, t_lp, "vz")
    out: dict[str, Any] = {
        "ulog": ulog,
        "params": {k: float(params[k]) for k in ("EKF2_HGT_REF", "EKF2_BARO_NOISE", "EKF2_GPS_P_NOISE",
                                                  "EKF2_GPS_V_NOISE") if k in params},
        "baro_alt_error_m": {"mean": float(baro_err.mean()), "std": float(baro_err.std()),
                             "span": _span(baro_err), "samples": int(baro_err.size)},
        "gps_alt_error_m": {"mean": float(gps_alt_err.mean()), "std": float(gps_alt_err.std()),
                            "reported_epv_median": float(np.median(gps["epv"])), "samples": int(gps_alt_err.size)},
        "gps_velocity_error_mps": {"std_per_axis": [float(x) for x in gps_vel_err.std(axis=1)],
                                   "reported_s_variance_median": float(np.median(gps["s_variance_m_s"]))},
        "ekf_alt_error_m": {"span": _span(ekf_alt_err[flying]), "std": float(ekf_alt_err[flying].std())},
        "ekf_vz_error_mps": {"std": float(ekf_vz_err[flying].std()),
                             "max_abs": float(np.abs(ekf_vz_err[flying]).max())},
    }
    if hold_t is not None:
        t = np.arange(hold_t, hold_t + HOLD, 0.05)
        true_z = _at(truth_l, t, "z")
        ekf_z = _at(lp, t, "z")
        hold = {"t0": hold_t, "true_z_span_m": _span(true_z), "ekf_z_span_m": _span(ekf_z),
                "true_z_min_height_m": float(-true_z.max())}
        if loss_t is not None:
            z_loss = float(np.interp(loss_t, truth_l["timestamp"] / 1e6, truth_l["z"]))
            hold["true_z_max_departure_from_loss_m"] = float(np.abs(true_z - z_loss).max())
        out["hold"] = hold
    return out


def fly_and_analyse(run: int, sih_sensor_params: bool, sitl: str | None, speed_factor: float) -> dict[str, Any]:
    from px4_flight import fly

    with tempfile.TemporaryDirectory() as tmp:
        ulog = str(Path(tmp) / "loss.ulg")
        f = fly(**LOSS, sitl=sitl, speed_factor=speed_factor, ulog=ulog,  # type: ignore[arg-type]
                sih_sensor_params=sih_sensor_params)
        if "refused" in f:
            raise SystemExit(f"run {run}: {f['refused']}")
        holds = [t for t, name in f["transitions"] if t >= f["event_t"] and name == "AUTO.LOITER"]
        if not holds:
            raise SystemExit(f"run {run}: PX4 never switched to Hold after the setpoint loss ({f['transitions']})")
        a = analyse(ulog, hold_t=holds[0], loss_t=f["event_t"])
    a.update(run=run, sih_sensor_params=sih_sensor_params, speed_factor=speed_factor, ulog=None,
             hold_after_loss_s=holds[0] - f["event_t"], armed_end=f["watch"]["armed_end"])
    return a


def doc_block(data: dict[str, Any]) -> str:
    lines = [
        "Generated by `PYTHONPATH=src python benchmarks/px4_sensors.py --update-doc` from "
        "[benchmarks/results/px4_sensors.json](../benchmarks/results/px4_sensors.json); do not edit by hand.",
        "",
        "| EKF2 setting | runs | baro altitude error: std, span [m] | GPS altitude error std (reported epv) [m] "
        "| GPS velocity error std (reported) [m/s] | EKF2 altitude error span [m] | EKF2 vz error: std, largest [m/s] "
        "| **true altitude span in 10 s of Hold** [m] | largest departure from the loss altitude [m] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]

    def rng(xs: list[float]) -> str:
        return f"{min(xs):.2f}" if max(xs) - min(xs) < 0.005 else f"{min(xs):.2f}-{max(xs):.2f}"

    for label, key in (("PX4 defaults", False), ("SIH_SENSOR_PARAMS", True)):
        runs = [r for r in data["runs"] if r["sih_sensor_params"] is key]
        if not runs:
            continue
        p = runs[0]["params"]
        setting = (f"{label} (EKF2_HGT_REF {p.get('EKF2_HGT_REF', float('nan')):g}, "
                   f"EKF2_BARO_NOISE {p.get('EKF2_BARO_NOISE', float('nan')):g} m)")
        lines.append(
            f"| {setting} | {len(runs)} "
            f"| {rng([r['baro_alt_error_m']['std'] for r in runs])}, "
            f"{rng([r['baro_alt_error_m']['span'] for r in runs])} "
            f"| {rng([r['gps_alt_error_m']['std'] for r in runs])} "
            f"({rng([r['gps_alt_error_m']['reported_epv_median'] for r in runs])}) "
            f"| {rng([max(r['gps_velocity_error_mps']['std_per_axis'][:2]) for r in runs])} "
            f"({rng([r['gps_velocity_error_mps']['reported_s_variance_median'] for r in runs])}) "
            f"| {rng([r['ekf_alt_error_m']['span'] for r in runs])} "
            f"| {rng([r['ekf_vz_error_mps']['std'] for r in runs])}, "
            f"{rng([r['ekf_vz_error_mps']['max_abs'] for r in runs])} "
            f"| **{rng([r['hold']['true_z_span_m'] for r in runs])}** "
            f"| {rng([r['hold']['true_z_max_departure_from_loss_m'] for r in runs])} |")
    lines += ["", f"Speed factor {data['runs'][0]['speed_factor']:g}; ranges are min-max over the runs; "
              "\"span\" is max - min over the flight after its first 10 s (errors) or over the 10 s of Hold."]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sitl", default=None, help="PX4 SITL folder (default ../shared/tools/px4-sitl)")
    ap.add_argument("--speed-factor", type=float, default=8.0)
    ap.add_argument("--runs", type=int, default=5, help="flights per EKF2 setting (default 5)")
    ap.add_argument("--ulog", default=None, help="only analyse this ULog (prints JSON; no flying)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true")
    ap.add_argument("--from-json", action="store_true")
    args = ap.parse_args()
    if args.runs < 1:
        raise SystemExit("--runs must be at least 1")
    if args.ulog:
        print(json.dumps(analyse(args.ulog), indent=1))
        return
    if args.from_json:
        data = json.loads(args.out.read_text())
    elif not inside(INSIDE):
        rerun_inside(INSIDE)
    else:
        t0 = time.perf_counter()
        runs = []
        plan = [(key, n) for n in range(args.runs) for key in (False, True)]
        for i, (key, n) in enumerate(plan):
            label = "SIH_SENSOR_PARAMS" if key else "PX4 defaults"
            print(f"\rPX4 sensors: {label} run {n + 1} ({i + 1}/{len(plan)})   ", end="", file=sys.stderr, flush=True)
            runs.append(fly_and_analyse(n + 1, key, args.sitl, args.speed_factor))
        print(file=sys.stderr)
        data = {"runs": runs, "wall_time_s": time.perf_counter() - t0, "load_average": list(os.getloadavg())}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(data, indent=1) + "\n")
        print(json.dumps(data, indent=1))
    if args.update_doc:
        replace_block(DOC, START, END, doc_block(data))


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT / "src"))
    main()
