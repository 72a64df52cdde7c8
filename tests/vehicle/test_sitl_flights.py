"""rangedock fly against the real ArduCopter SITL, GPS-denied (optical flow), at 20x real time.

Each case runs ``sitl_driver.py`` inside a private network namespace (SITL binds every
interface; only 127.0.0.1 is up in there) and asserts on the JSON it writes. The firmware comes
from ``../shared/tools/ardupilot-sitl`` next to the repository (never copied into it); the tests
skip, saying why, only where it is absent or ``unshare -n`` is not permitted.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from namespaces import run_sitl_driver

import rangedock
from rangedock.vehicle.ardupilot import ArduPilot

pytestmark = pytest.mark.slow

DRIVER = Path(__file__).with_name("sitl_driver.py")
T = 0.1          # the period of section6_experiment [s]
GUID_TIMEOUT = 3.0  # set by the driver [s]


@cache
def drive(case: str, tmp: str) -> dict[str, Any]:
    return run_sitl_driver(DRIVER, case, tmp, timeout=300)


@pytest.fixture(scope="module")
def workdir(ardupilot_sitl: Path, tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(tmp_path_factory.mktemp("sitl"))


def _track(result: dict[str, Any]) -> np.ndarray:
    # t, true north, true east, true speed, mode, EKF north, EKF east
    return np.array(result["track"], dtype=float)


def test_docking_flight_with_corrupted_bytes(workdir: str) -> None:
    r = drive("dock", workdir)
    assert r["returncode"] == 0, r["stderr"]
    f = r["flight"]
    assert f["docked"] is True and f["status"] == "DOCKED" and f["stop_reason"] == "docked"
    for key in ("docking_time_s", "initial_distance_m", "final_distance_m", "final_planar_distance_m",
                "path_length_m", "rejections", "vehicle_time_s", "wall_time_s", "commands_sent"):
        assert key in f
    assert 14.0 < f["initial_distance_m"] < 16.0  # |(12, -9, 0)| from the take-off point, landmark 5 m up
    assert f["final_planar_distance_m"] <= 2.0
    assert 0 < f["docking_time_s"] <= f["vehicle_time_s"] + 1e-9
    assert f["path_length_m"] >= f["initial_distance_m"] - 2.0
    assert f["max_command_mps"] <= f["max_speed_mps"] * (1 + 1e-9)
    # corrupted bytes injected by the proxy were counted, not fatal
    assert r["injected"] > 1000
    assert f["bad_bytes"] >= r["injected"]
    # one command per period on the vehicle's clock; a tick whose sample the corruption destroyed,
    # or that passed while this process waited for a CPU, is counted as missed (the freshest sample
    # serves the next tick). How many are missed measures the machine, not rangedock (a tick at 20x
    # lasts 5 ms of wall time: a loaded 2-core machine misses some), so it is not bounded here; the
    # ticks stay on the vehicle's grid, and no command is ever sent on a stale sample
    assert f["commands_sent"] >= f["periods"]
    assert f["periods"] + f["missed_periods"] == pytest.approx(f["vehicle_time_s"] / T, abs=3)
    # the last ones are the hold at DOCKED, the first of them sent on the last tick's data
    hold = ArduPilot.HOLD_COMMANDS
    _assert_fresh(r["commands"][:-hold])
    assert [c[1:4] for c in r["commands"][-hold:]] == [[0.0, 0.0, 0.0]] * hold
    # speed tracking, on by default: the setpoint is the command scaled (1 for the start and the
    # first half cycle) and steered, never beyond 2 U, the mean measured speed not above U
    assert f["speed_tracking"] is True and f["mean_measured_speed_mps"] <= f["max_speed_mps"]
    assert f["max_setpoint_mps"] <= 2 * f["max_speed_mps"] * (1 + 1e-9)
    _assert_steered(f, "section6_experiment")


def _columns(path: str, *names: str) -> list[list[str]]:
    """The given columns of each row of a flight log (as text: empty for none)."""
    lines = [ln for ln in Path(path).read_text().splitlines() if ln and not ln.startswith("#")]
    return [[r[n] for n in names] for r in csv.DictReader(lines)]


def _commands_and_setpoints(path: str) -> tuple[np.ndarray, np.ndarray]:
    """The navigator's command and the setpoint sent (north, east) of each row of a flight log."""
    rows = np.array([[float(x or "nan") for x in r]
                     for r in _columns(path, "cmd_north_mps", "cmd_east_mps", "sp_north_mps", "sp_east_mps")])
    return rows[:, :2], rows[:, 2:]


def _assert_steered(f: dict[str, Any], scenario: str) -> None:
    """Speed tracking (on by default) sends the command scaled and steered: the setpoints flown
    are the tracker's, replayed on the flight's own displacements and vehicle times (in 3D a
    horizontal and a vertical tracker, the whole within 2 U, then the altitude band); the
    horizontal scale 1 for the start and the first half cycle, then within [1/2, 2]; and the
    steering turned the horizontal setpoint off the command's direction."""
    import rangedock as rd
    from rangedock.onboard import AltitudeBand, SpeedTracker, steering_time

    p = rd.load_scenario(scenario).params
    T, U, n = p.period, p.max_speed, p.excitation.period
    dims = p.dimension
    names = ["cmd_north_mps", "cmd_east_mps", "sp_north_mps", "sp_east_mps", "dx_m", "dy_m", "vehicle_time_s",
             "ekf_down_m"] + (["cmd_down_mps", "sp_down_mps", "dz_m"] if dims == 3 else [])
    rows = np.array([[float(x or "nan") for x in r] for r in _columns(f["log"], *names)])
    cmd, sp, disp, t, down = rows[:, 0:2], rows[:, 2:4], rows[:, 4:6], rows[:, 6], rows[:, 7]
    if dims == 3:
        cmd, sp, disp = (np.c_[cmd, rows[:, 8]], np.c_[sp, rows[:, 9]], np.c_[disp, rows[:, 10]])
    horizontal = SpeedTracker(T, U, window=n, steering_time=steering_time(p.excitation, T))
    vertical = SpeedTracker(T, U, window=n)
    band = AltitudeBand(*f["altitude_band_m"]) if dims == 3 else None
    replayed = []
    for k in range(len(rows)):
        d = None if k == 0 else disp[k]  # as fly passes it (a dropout's nan too)
        dt = None if k == 0 or not float(t[k] - t[k - 1]) > 0.0 else float(t[k] - t[k - 1])
        out = cmd[k].copy()
        out[:2] = horizontal.setpoint(cmd[k, :2], None if d is None else d[:2], dt)
        if dims == 3:
            out[2:] = vertical.setpoint(cmd[k, 2:], None if d is None else d[2:], dt)
            if np.linalg.norm(out) > 2 * U:
                out *= 2 * U / np.linalg.norm(out)
            out = band.clip(out, -float(down[k]), 2 * U)  # type: ignore[union-attr]
        replayed.append(out)
    np.testing.assert_allclose(sp, np.array(replayed), atol=1e-6)
    moving = np.linalg.norm(cmd[:, :2], axis=1) > 0
    scale = np.linalg.norm(sp[moving, :2], axis=1) / np.linalg.norm(cmd[moving, :2], axis=1)
    np.testing.assert_allclose(scale[: n // 2], 1.0, atol=1e-6)
    assert np.all((scale >= 0.5 - 1e-6) & (scale <= 2.0 + 1e-6)) and np.any(np.abs(scale - 1.0) > 0.02)
    cos = np.einsum("ij,ij->i", cmd[moving, :2], sp[moving, :2]) / (
        np.linalg.norm(cmd[moving, :2], axis=1) * np.linalg.norm(sp[moving, :2], axis=1))
    assert np.min(cos) < math.cos(math.radians(1.0))  # it steered


def _assert_fresh(commands: list[list[float]]) -> None:
    """Each command carries the vehicle time rangedock had seen when it sent it (time_boot_ms).
    It commands only on the freshest sample it has, so no two commands carry the same stamp (a
    loop that fell behind and worked through stale samples sent bursts of them, all stamped with
    the newest vehicle time)."""
    stamps = [c[4] for c in commands]
    repeats = [(a, b) for a, b in zip(stamps, stamps[1:], strict=False) if b <= a]
    assert not repeats, repeats


def test_flight_log_replays_and_is_scored(workdir: str) -> None:
    r = drive("dock", workdir)
    log = Path(r["log"])
    rows = [line for line in log.read_text().splitlines() if line and not line.startswith("#")]
    assert len(rows) - 1 == r["flight"]["periods"]  # header + one row a period
    out = Path(workdir) / "replay.json"
    proc = subprocess.run([sys.executable, "-m", "rangedock", "replay", str(log), "--scenario", "section6_experiment",
                           "--json", str(out)], capture_output=True, text=True, env=_env())
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(out.read_text())
    flat = json.dumps(summary)
    assert "final_error_m" in flat
    final = _find(summary, "final_error_m")
    assert final is not None and math.isfinite(final) and final < 2.0  # scored against the simulator's truth


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(Path(rangedock.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([src, env.get("PYTHONPATH", "")])
    return env


def _find(obj: Any, key: str) -> Any:
    if isinstance(obj, dict):
        if key in obj:
            return obj[key]
        for v in obj.values():
            got = _find(v, key)
            if got is not None:
                return got
    return None


def test_heartbeat_loss_stops_commanding_and_the_vehicle_hovers(workdir: str) -> None:
    r = drive("heartbeat", workdir)
    f = r["flight"]
    assert r["returncode"] == 1 and f["stop_reason"] == "heartbeat lost"
    assert "no heartbeat" in r["stdout"]
    sent = r["commands"] + r["inflight_commands"] + r["dropped_commands"]
    _assert_fresh(sent)
    # After the cut (the proxy's cut is exact: see Proxy.cut_link) rangedock sends at most the
    # command of the tick in flight, computed before it had handled the last message forwarded
    # (vehicle time cut_t), and at most one on that last data; nothing more.
    after = r["dropped_commands"]
    assert sum(c[4] < r["cut_t"] - 1e-6 for c in after) <= 1, (r["cut_t"], after)
    assert sum(c[4] >= r["cut_t"] - 1e-6 for c in after) <= 1, (r["cut_t"], after)
    assert all(c[4] <= r["cut_t"] + 1e-6 for c in sent)
    last_cmd = max(c[0] for c in r["commands"])  # the last command the vehicle got
    tr = _track(r)
    after = tr[tr[:, 0] > last_cmd]
    still = after[after[:, 3] < 0.2]
    assert len(still), "the vehicle never slowed below 0.2 m/s"
    t_hover = still[0, 0]
    assert t_hover - last_cmd <= GUID_TIMEOUT + 2.0
    held = after[(after[:, 0] >= t_hover) & (after[:, 0] <= t_hover + 10.0)]
    assert held[-1, 0] > t_hover + 9.0
    spread = np.hypot(held[:, 1] - held[0, 1], held[:, 2] - held[0, 2])
    assert spread.max() <= 1.0
    assert np.all(held[:, 4] == 4)  # still GUIDED: it hovers, it does not land


def test_range_loss_faults_within_the_timeout_then_hovers(workdir: str) -> None:
    r = drive("range_loss", workdir)
    f = r["flight"]
    assert f["stop_reason"] == "fault" and f["status"] == "FAULT"
    assert "range timeout" in f["fault_reason"]
    silent, fault = r["since"], r["end_t"]
    # range_timeout = 2 s, counted in control periods (a tick whose sample never came is not one).
    # since is the time of the sample the source was first asked on, and the loop takes the
    # freshest sample of its tick, which may lead the tick by up to one period (a sample later
    # than that belongs to the next tick): so the fault comes 2 s - T - lead after it, lead < T
    # (seen: 1.88 s on a fresh CI run)
    assert 2.0 - 2 * T - 1e-6 <= fault - silent <= 2.0 + (2 + f["missed_periods"]) * T
    tr = _track(r)
    after = tr[tr[:, 0] > fault]
    slow = after[after[:, 3] < 0.2]
    assert len(slow) and slow[0, 0] - fault <= 2.0  # zero command: it brakes to a hover
    later = after[after[:, 0] > slow[0, 0] + 2.0]
    assert len(later) > 10 and later[:, 3].max() < 0.3


def test_pilot_mode_change_stops_commanding_within_one_period(workdir: str) -> None:
    r = drive("mode", workdir)
    f = r["flight"]
    assert r["returncode"] == 1 and f["stop_reason"] == "mode change" and f["mode"] == "LOITER"
    loiter = [t for t, mode in r["mode_changes"] if mode == 5]
    assert loiter, r["mode_changes"]
    seen = loiter[0]  # vehicle time of the first LOITER heartbeat on rangedock's link
    # each command carries the vehicle time rangedock had seen when it sent it (time_boot_ms): none
    # was sent after rangedock's clock passed one period beyond the heartbeat that showed LOITER
    late = [c for c in r["commands"] if c[4] > seen + T + 1e-6]
    assert not late, f"commands after the mode change: {late[:3]}"
    assert r["commands"][-1][4] >= seen - 1.0  # it was commanding up to the change
    tr = _track(r)
    assert np.all(tr[tr[:, 0] > seen + 1.0, 4] == 5)  # never switched back to GUIDED


def test_geofence_hovers_at_the_fence(workdir: str) -> None:
    r = drive("geofence", workdir)
    f = r["flight"]
    assert r["returncode"] == 1 and f["stop_reason"] == "geofence"
    assert 4.0 < f["max_fence_distance_m"] < 4.0 + 3 * 0.75 * T  # stopped at the first period past the fence
    assert r["commands"][-1][1:4] == [0.0, 0.0, 0.0]
    # The fence is on the vehicle's own estimate (docs/flight.md), which drifts from the truth like
    # real optical-flow odometry, and the vehicle flies on while the zero command is on its way:
    # at 20x real time a 0.1 s stall of this host is 2 s of vehicle time (two CI runs went 2 m past
    # the fence so, with rangedock's stop on time). So rangedock is judged on what it controls:
    # the stop at the first period past the fence (above), its own compute per period, and the
    # vehicle on the braking from the zero command's arrival, in its own frame and truly (a few
    # seconds, too short for drift; measured 0.5-0.65 m from 0.75 m/s).
    tr = _track(r)
    sent_t, t_stop = r["commands"][-1][4], r["commands"][-1][0]  # rangedock's stamp, arrival [vehicle s]
    assert f["navigator_ms_per_period"] + f["link_ms_per_period"] < 10.0
    log = np.genfromtxt(f["log"], delimiter=",", names=True, skip_header=2)  # after the two comment lines
    start = np.array([log["ekf_north_m"][0], log["ekf_east_m"][0]])
    after = tr[tr[:, 0] >= t_stop]
    assert len(after) > 20 and after[-1, 0] > t_stop + 5.0  # the braking and the hover were watched
    ekf = tr[np.isfinite(tr[:, 5])]
    note = (f"zero command sent at {sent_t:.2f} s, arrived {t_stop:.2f} s (vehicle time); own estimate "
            f"{np.hypot(*(after[0, 5:7] - start)):.2f} m from the start at the arrival, at most "
            f"{np.hypot(*(ekf[:, 5:7] - start).T).max():.2f} m")
    assert np.hypot(*(after[:, 5:7] - after[0, 5:7]).T).max() < 1.0, note  # braked: 0.75 m/s to rest
    assert np.hypot(*(after[:, 1:3] - after[0, 1:3]).T).max() < 1.0, note  # ... truly
    assert tr[-1, 3] < 0.2


def test_ctrl_c_sends_zero_velocity_and_exits_cleanly(workdir: str) -> None:
    r = drive("interrupt", workdir)
    f = r["flight"]
    assert r["returncode"] == 130 and f["stop_reason"] == "interrupted"
    # flown with --no-speed-tracking: every setpoint is the navigator's command as it is
    cmd, sp = _commands_and_setpoints(f["log"])
    assert f["speed_tracking"] is False and len(cmd) > 50
    np.testing.assert_array_equal(sp, cmd)
    assert "Traceback" not in r["stderr"]
    assert r["commands"][-1][1:4] == [0.0, 0.0, 0.0]
    tr = _track(r)
    assert tr[-1, 3] < 0.2 and tr[-1, 4] == 4


def test_a_3d_flight_docks_to_a_landmark_of_unknown_height_inside_the_band(workdir: str) -> None:
    """The journal's 3D scheme on GPS-less ArduCopter: the landmark 20 m away and 8 m above the
    take-off height (no relative height given), all three axes commanded; the log replays in 3D."""
    from rangedock.io.logs import read_log
    from rangedock.replay import replay

    r = drive("dock3d", workdir)
    f = r["flight"]
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["dims"] == 3 and f["final_distance_m"] <= 2.0
    assert f["altitude_band_m"] == [2.0, 25.0]
    assert 2.0 <= f["min_true_altitude_m"] and f["max_true_altitude_m"] <= 25.0
    assert f["max_true_altitude_m"] > 10.0  # it climbed towards the landmark (13 m up)
    assert f["max_command_mps"] <= f["max_speed_mps"] * (1 + 1e-9)
    # speed tracking (the default) scales the horizontal and the vertical part apart, steers the
    # horizontal one, keeps the vertical one's sign, the whole within 2 U
    assert f["speed_tracking"] is True and f["max_setpoint_mps"] <= 2 * f["max_speed_mps"] * (1 + 1e-9)
    _assert_steered(f, "journal_3d_flight")  # the horizontal part; the vertical one keeps its sign
    down = np.array([[float(r or "nan") for r in row] for row in _columns(f["log"], "cmd_down_mps", "sp_down_mps")])
    assert np.all(down[:, 0] * down[:, 1] >= 0.0)
    log = read_log(f["log"])
    assert log.dimension == 3
    res = replay(log, params=dataclasses.replace(rangedock.load_scenario("journal_3d_flight").params,
                                                 terminal_distance=0.0))
    summary = res.summary()
    # scored in 3D against the log's truth: the paper's estimator, still in its transient at a
    # docking 44 s in, within a couple of metres of the landmark's true 3D position
    assert len(summary.final_landmark_estimate) == 3 and summary.final_error_m < 3.0 and not summary.diverged
    assert summary.n_ranges >= 0.9 * f["periods"]


def _brakes_to_a_hover(r: dict[str, Any], t_end: float) -> None:
    """After the flight's end at vehicle time ``t_end``: below 0.2 m/s within 2 s, still GUIDED."""
    tr = _track(r)
    after = tr[tr[:, 0] > t_end]
    slow = after[after[:, 3] < 0.2]
    assert len(slow) and slow[0, 0] - t_end <= 2.0, after[:40, :4]
    later = after[after[:, 0] > slow[0, 0] + 2.0]
    assert len(later) > 10 and later[:, 3].max() < 0.3
    assert np.all(after[:, 4] == 4)  # GUIDED: it hovers where we may still command


def test_sigterm_sends_zero_velocity_writes_the_json_and_log_and_exits_143(workdir: str) -> None:
    r = drive("sigterm", workdir)
    f = r["flight"]
    assert r["returncode"] == 143 and f["stop_reason"] == "interrupted" and f["signal"] == "SIGTERM"
    assert "Traceback" not in r["stderr"]
    assert r["commands"][-1][1:4] == [0.0, 0.0, 0.0]
    rows = [ln for ln in Path(f["log"]).read_text().splitlines() if not ln.startswith("#")]
    assert len(rows) - 1 == f["periods"]  # the header, then a row a period, flushed to the last
    _brakes_to_a_hover(r, r["signal_t"])


@pytest.mark.parametrize(("case", "reason", "words"), [
    ("loop_error", "error", "ZeroDivisionError: injected"),   # an error inside the loop
    ("send_failure", "link error", "Broken pipe"),             # a send failing twice
])
def test_an_error_in_the_loop_and_a_send_failing_twice_end_in_the_hold(workdir: str, case: str, reason: str,
                                                                       words: str) -> None:
    r = drive(case, workdir)
    f = r["flight"]
    assert f["stop_reason"] == reason and words in f["message"] and "hovering" in f["message"], f["message"]
    assert Path(f["log"]).is_file()
    _brakes_to_a_hover(r, r["end_t"])


def test_target_vehicle_as_the_landmark(workdir: str) -> None:
    r = drive("target", workdir)
    f = r["flight"]
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    assert f["initial_distance_m"] == pytest.approx(math.hypot(*r["target_home_ned"], 2.0), abs=1.0)


def test_range_from_a_uwb_bridge_on_the_link(workdir: str) -> None:
    # the proxy plays a UWB bridge: DISTANCE_SENSOR at 10 Hz of vehicle time, the true range in cm
    # (the flight of the next test: the bridge's id 0 beside the autopilot's own rangefinder)
    r = drive("rangefinder", workdir)
    f = r["flight"]
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    assert r["bridged"] >= f["periods"] * 0.8  # one reading about every period
    assert f["rejections"] <= 0.05 * f["periods"]


def test_the_same_flight_at_5x_and_20x_real_time(workdir: str) -> None:
    # the 20x flight is the first of "second_flight": the same command (take-off to 5 m, landmark
    # 10,-6,-5, the simulated range) on the same SITL at 20x
    r = drive("speedups", workdir)
    slow, fast = r["flights"]["5"]["flight"], drive("second_flight", workdir)["runs"][0]["flight"]
    assert slow["docked"] and fast["docked"]
    # paced by the vehicle's clock: one period per T of vehicle time at either speed (the ticks
    # missed while waiting for a CPU, more at 20x on a loaded machine, counted among them)
    for f in (slow, fast):
        assert f["periods"] + f["missed_periods"] == pytest.approx(f["vehicle_time_s"] / T, abs=3)
    # The same docking, within what one speed does from run to run: SITL's sensor noise and the
    # commands' arrival, a few ms apart, make each flight another one. DOCKED comes while the
    # excitation circles the vehicle at about d_eps, on one lap (3.6 s) or the next, and even the
    # approach varies: nine runs of `sitl_driver.py speedups` and a CI run docked at 5x in
    # 25.1-30.3 s (1.21x; paths 15.9-18.2 m), at 20x in 25.8-30.1 s. So 1.3x, which a loop paced by
    # the wall clock (a period of 2 vehicle seconds at 20x) or one that lost its ticks would not meet.
    why = (f"5x: {slow['docking_time_s']} s, {slow['path_length_m']:.2f} m; 20x: {fast['docking_time_s']} s, "
           f"{fast['path_length_m']:.2f} m, {fast['missed_periods']} periods missed")
    assert fast["docking_time_s"] == pytest.approx(slow["docking_time_s"], rel=0.3), why
    assert fast["path_length_m"] == pytest.approx(slow["path_length_m"], rel=0.3), why
    assert fast["wall_time_s"] < slow["wall_time_s"]


def test_the_autopilots_own_rangefinder_is_never_read_as_the_uwb_range(workdir: str) -> None:
    # ArduCopter's downward rangefinder (sys 1, comp 1, id 0, orientation 25) streams DISTANCE_SENSOR
    # at 10 Hz, asked for by a ground station on the link, while the UWB bridge (sys 1, comp 191,
    # orientation 100: fly's defaults) sends the true range with the same id 0
    r = drive("rangefinder", workdir)
    f = r["flight"]
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    assert r["rangefinder"] >= 5 * f["vehicle_time_s"]  # it did stream, about 10 Hz of vehicle time
    rejected = f["range_intake_rejections"]
    assert set(rejected) == {"wrong sender"}, rejected
    # every rangefinder message that reached rangedock once its range source listened was refused
    assert 0.8 * r["rangefinder"] <= rejected["wrong sender"] <= r["rangefinder"]
    # and the navigator flew on the bridge's range alone: each range logged is the true distance (the
    # rangefinder's 5 m, the height, is 6 m or more off it at the start)
    lines = [line for line in Path(r["log"]).read_text().splitlines() if not line.startswith("#")]
    rows = np.genfromtxt(lines, delimiter=",", names=True)
    true = np.linalg.norm(np.stack([rows[f"true_{a}_m"] - rows[f"landmark_{a}_m"] for a in "xyz"]), axis=0)
    got = np.isfinite(rows["range_3d_m"])
    # the bridge's 10 Hz and the loop's ticks are on one clock but not in phase: some periods get two
    # readings (the freshest is used), some none (measured 201 of 253 periods with one)
    assert got.sum() >= 0.7 * f["periods"]
    assert np.max(np.abs(rows["range_3d_m"][got] - true[got])) < 0.3  # measured 0.07 m: 0.1 s of flight
    assert true[got][0] > 10.0


def test_a_clean_link_reports_no_bad_bytes(workdir: str) -> None:
    # SITL's first port is ArduPilot's SERIAL0, its console too: the boot banner and "Init Gyro**"
    # come between the first frames (some 160 bytes). That is text, not corruption
    f = drive("rangefinder", workdir)["flight"]
    assert f["bad_bytes"] == 0 and f["bad_messages"] == 0
    assert 100 <= f["console_bytes"] <= 400
    assert f["unknown_messages"] == 0


def test_a_second_flight_on_a_hovering_vehicle_says_airborne_and_then_flies(workdir: str) -> None:
    first, again, airborne = drive("second_flight", workdir)["runs"]
    assert first["returncode"] == 0 and first["flight"]["docked"], first["stderr"]
    # the vehicle hovers in GUIDED: a take-off sequence is refused before anything is sent
    assert again["returncode"] == 2 and again["flight"] is None
    lines = again["stderr"].strip().splitlines()
    assert len(lines) == 1 and "already flying" in lines[0] and "--airborne" in lines[0], again["stderr"]
    assert "SIM_STATE" not in again["stderr"]
    # --airborne flies from where it is, its truth in the local frame (the EKF origin asked for);
    # --landmark-ned -2,8,-5 (no '=') is a value
    f = airborne["flight"]
    assert airborne["returncode"] == 0, airborne["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    assert f["initial_distance_m"] is not None and f["initial_distance_m"] > 10.0


def _ideal_docking_time(start: list[float], landmark: list[float]) -> float:
    """The ideal-sensor single integrator's docking time from the flight's true start (the
    yardstick of benchmarks/flight_robust.py, on the scenario the uwb cases fly: section6_uwb,
    the Section VI gains with the real-data UWB chain, flown with --estimator recommended as
    docs/flight.md advises for real UWB)."""
    import dataclasses

    from rangedock.sim.landmark import StaticLandmark
    from rangedock.sim.sensors import SensorChain

    sc = rangedock.load_scenario("section6_uwb")
    q0 = np.array([start[0] - landmark[0], start[1] - landmark[1], start[2] - landmark[2]])
    sc = dataclasses.replace(sc, uav_start=q0, landmark=StaticLandmark(np.zeros(3)), range_sensor=SensorChain(),
                             odometry_sensor=SensorChain(), duration=400.0)
    tr = rangedock.simulate(sc, stop_when_docked=True)
    assert int(tr.status[-1]) == 2
    return float(tr.t[-1])


def _docks_within_1_5x_of_the_single_integrator(r: dict[str, Any]) -> dict[str, Any]:
    f = r["flight"]
    assert r["returncode"] == 0, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0
    ideal = _ideal_docking_time(f["start_true_position_m"], r["landmark"])
    assert f["docking_time_s"] <= 1.5 * ideal, (f["docking_time_s"], ideal)
    # every range agreed with the motion flown (the physics gate refused none: no stale or misread
    # range); what is refused is the recommended estimator's own outlier test
    assert set(f["rejection_counts"]) <= {"estimator"}, f["rejection_counts"]
    return f


def test_range_from_an_emulated_linktrack_through_uwb_bridge_docks(workdir: str) -> None:
    # a LinkTrack played on a pty (NodeFrame2 at 10 Hz of vehicle time, the true 3D range), read by
    # `rangedock uwb bridge`, whose DISTANCE_SENSOR reach fly through the proxy's router port
    r = drive("uwb_bridge", workdir)
    f = _docks_within_1_5x_of_the_single_integrator(r)
    routed = r["routed"]
    assert {(sq, s, c) for _, _, sq, s, c in routed} <= {(q, 1, 191) for q in range(2, 101)}
    b = r["bridge"]  # SIGTERM ends the bridge cleanly, with its counts
    assert r["bridge_returncode"] == 0 and b["sent"] == b["frames"] == len(routed)
    assert b["counts"]["bad_checksum"] == b["counts"]["skipped_bytes"] == 0 and b["invalid"] == 0
    # the bridge sent about one range per module frame while fly flew
    docking = [x for x in routed if r["commands"][0][0] <= x[0] <= r["commands"][-1][0]]
    assert len(docking) >= 0.8 * f["periods"]


def test_unplugging_the_uwb_module_under_the_bridge_faults_and_hovers(workdir: str) -> None:
    r = drive("uwb_unplug", workdir)
    f = r["flight"]
    assert r["bridge_returncode"] == 1
    assert r["bridge_stderr"].count("\n") == 1 and "lost" in r["bridge_stderr"], r["bridge_stderr"]
    assert f["stop_reason"] == "fault" and "range timeout" in f["fault_reason"]
    unplug = r["unplug_t"]
    last_range = max(t for t, *_ in r["routed"])
    assert last_range <= unplug + 0.5  # nothing bridged after the module went
    fault = next(c[0] for c in r["commands"] if c[0] > unplug and c[1] == c[2] == 0.0)  # the hold's first command
    assert 2.0 - 2 * T <= fault - last_range <= 2.0 + (3 + f["missed_periods"]) * T
    _brakes_to_a_hover(r, fault)


def test_fly_reads_an_emulated_linktrack_directly(workdir: str) -> None:
    _docks_within_1_5x_of_the_single_integrator(drive("uwb_direct", workdir))
