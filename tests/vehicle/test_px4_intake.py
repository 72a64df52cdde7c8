"""What PX4 v1.16 SITL (SIH) really sends, as rangedock takes it in: ODOMETRY in the frames it
accepts, and a clean link's counters (no bad bytes; PX4's own-dialect messages counted as unknown)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
from px4_flights import run_json

pytestmark = pytest.mark.slow

ODOMETRY_INTAKE = textwrap.dedent(
    """
    import json
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.px4_sitl import Px4Sitl
    out = {"frames": {}, "samples": [], "local": {}}
    with Px4Sitl(speed_factor=8, params={"COM_OBL_RC_ACT": 5}) as px4:
        link = MavlinkLink(px4.connection_string, odometry="odometry")
        def listen(m):
            if m.get_type() == "ODOMETRY":
                key = f"{m.frame_id},{m.child_frame_id}"
                out["frames"][key] = out["frames"].get(key, 0) + 1
            elif m.get_type() == "LOCAL_POSITION_NED":
                out["local"][m.time_boot_ms] = [m.x, m.y, m.z]
        link.add_listener(listen)
        try:
            detect(link).request_streams(20.0)
            link.wait_vehicle_time(2.0)
            t = link.vehicle_time
            for _ in range(20):
                s = link.next_sample(t)
                out["samples"].append([s.t, *map(float, s.position), *map(float, s.velocity)])
                t = s.t + 0.05
            out["rejections"] = link.odometry_rejections
            out["stats"] = link.stats._asdict()
        finally:
            link.close()
    print(json.dumps(out))
    """
)


def test_px4_odometry_is_taken_in_its_local_ned_frame_and_the_link_is_clean(px4_sitl: Path) -> None:
    r = run_json(["-c", ODOMETRY_INTAKE])
    # measured: PX4 v1.16 sends frame_id MAV_FRAME_LOCAL_NED (1), child_frame_id MAV_FRAME_LOCAL_NED (1)
    assert r["frames"] and set(r["frames"]) <= {"1,1", "1,12", "1,8"}, r["frames"]
    assert r["rejections"] == {}
    assert len(r["samples"]) == 20
    times = [s[0] for s in r["samples"]]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    # the same EKF2 estimate as its LOCAL_POSITION_NED, the nearest within 0.1 s (the two are not
    # stamped alike; on the ground it moves by millimetres)
    local = sorted((int(k) / 1000.0, v) for k, v in r["local"].items())
    near = [(s, min(local, key=lambda tp: abs(tp[0] - s[0]))) for s in r["samples"]]
    near = [(s, p) for s, (t, p) in near if abs(t - s[0]) <= 0.1]
    assert len(near) >= 10
    for s, p in near:
        assert s[1:4] == pytest.approx(p, abs=0.05)
    stats = r["stats"]
    assert stats["bad_bytes"] == 0 and stats["bad_messages"] == 0
    assert stats["unknown_messages"] > 0  # PX4's own dialect's messages: not corruption


SECOND_TAKEOFF = textwrap.dedent(
    """
    import json
    from rangedock.errors import LinkError
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.link import MavlinkLink
    from rangedock.vehicle.px4_sitl import Px4Sitl
    out = {}
    with Px4Sitl(speed_factor=8, params={"COM_OBL_RC_ACT": 5}) as px4:
        link = MavlinkLink(px4.connection_string)
        try:
            ap = detect(link)
            ap.request_streams(20.0)
            out["on_the_ground"] = ap.flying()
            ap.prepare()
            ap.enter_command_mode()
            ap.arm()
            out["armed_on_the_ground"] = [ap.armed(), ap.flying()]
            ap.takeoff(3.0)
            ap.hold()
            link.wait_vehicle_time(2.0)
            z0 = link.next_sample(link.vehicle_time).position[2]
            again = detect(link)  # a second flight on the same, hovering, vehicle
            try:
                again.prepare()
                again.enter_command_mode()
                again.arm()
                again.takeoff(3.0)
                out["error"] = None
            except LinkError as exc:
                out["error"] = str(exc)
            link.wait_vehicle_time(2.0)
            out["climbed_m"] = float(z0 - link.next_sample(link.vehicle_time).position[2])
            out["mode"] = again.mode_name()
        finally:
            link.close()
    print(json.dumps(out))
    """
)


def test_px4_in_the_air_refuses_a_take_off_sequence_and_names_airborne(px4_sitl: Path) -> None:
    r = run_json(["-c", SECOND_TAKEOFF])
    # PX4's heartbeat says "active" whenever armed: the ground is told by EXTENDED_SYS_STATE
    assert r["on_the_ground"] is False and r["armed_on_the_ground"] == [True, False]
    assert r["error"] is not None and "already flying" in r["error"] and "--airborne" in r["error"], r["error"]
    assert abs(r["climbed_m"]) < 0.5  # no second climb: it went on holding where it was
    assert r["mode"] == "AUTO.LOITER"


ODOMETRY_FLIGHT = textwrap.dedent(
    """
    import json, subprocess, sys, tempfile, pathlib
    from rangedock.vehicle.px4_sitl import Px4Sitl
    js = pathlib.Path(tempfile.mkdtemp()) / "flight.json"
    with Px4Sitl(speed_factor=8, params={"COM_OBL_RC_ACT": 5}) as px4:
        p = subprocess.run([sys.executable, "-m", "rangedock", "fly", "--connect", px4.connection_string,
                            "--landmark-ned", "8,-6,-3", "--takeoff", "3", "--odometry", "odometry",
                            "--max-time", "90", "--json", str(js)], capture_output=True, text=True, timeout=240)
    print(json.dumps({"returncode": p.returncode, "stderr": p.stderr[-2000:],
                      "flight": json.loads(js.read_text()) if js.exists() else None}))
    """
)


def test_rangedock_fly_docks_on_px4s_odometry(px4_sitl: Path) -> None:
    r = run_json(["-c", ODOMETRY_FLIGHT], timeout=300)
    f = r["flight"]
    assert r["returncode"] == 0 and f is not None, r["stderr"]
    assert f["docked"] and f["final_planar_distance_m"] <= 2.0  # measured 1.46 m, 17 s
    assert f["odometry_rejections"] == {} and f["bad_bytes"] == 0
