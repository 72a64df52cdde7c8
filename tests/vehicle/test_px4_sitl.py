"""The PX4 SITL launcher against the real PX4 (SIH), inside a private network namespace."""

from __future__ import annotations

import json
import re
import textwrap

import pytest
from px4_flights import run_json

from rangedock.errors import ParameterError
from rangedock.vehicle.px4_sitl import SIH_SENSOR_PARAMS, Px4Sitl, find_px4_sitl

TWO_INSTANCES = textwrap.dedent(
    """
    import json, os, time
    from rangedock.errors import LinkError
    from rangedock.vehicle.px4_sitl import Px4Sitl
    out = {}
    t0 = time.monotonic()
    with (Px4Sitl(speed_factor=8, sih_sensor_params=False) as a,
          Px4Sitl(speed_factor=8, params={"COM_OBL_RC_ACT": 5}) as b):
        out["start_s"] = time.monotonic() - t0
        out["instances"] = [a.instance, b.instance]
        out["ports"] = [a.mavlink_port, b.mavlink_port]
        out["running"] = [a.running, b.running]
        out["files_while_running"] = [a.lock_file.exists(), a.socket_file.exists(), b.lock_file.exists()]
        try:
            Px4Sitl(instance=a.instance)
            out["same_number"] = "started"
        except LinkError as exc:
            out["same_number"] = str(exc)
        time.sleep(1.0)
        out["returncode"] = a.stop()
        out["files_after_stop"] = [a.lock_file.exists(), a.socket_file.exists()]
        out["ulog_bytes"] = a.ulog_path.stat().st_size if a.ulog_path else 0
        out["b_running_after_a_stopped"] = b.running
        out["b_param_set"] = "COM_OBL_RC_ACT: curr: 0 -> new: 5" in b.output()
        out["a_param_set"] = "COM_OBL_RC_ACT: curr" in a.output()
        out["b_baro_noise_set"] = "EKF2_BARO_NOISE: curr: 3.5000 -> new: 0.1000" in b.output()
        out["a_baro_noise_set"] = "EKF2_BARO_NOISE: curr" in a.output()
        workdir = a.workdir
    out["workdir_removed"] = not workdir.exists()
    out["files_after_close"] = [os.path.exists(f"/tmp/px4_lock-{n}") or os.path.exists(f"/tmp/px4-sock-{n}")
                                for n in out["instances"]]
    print(json.dumps(out))
    """
)


TAKEOFF_TIMEOUT = textwrap.dedent(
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
            ap.prepare()
            ap.enter_command_mode()
            ap.arm()
            try:
                ap.takeoff(3.0, timeout=0.5)  # half a second cannot climb 3 m
                out["error"] = None
            except LinkError as exc:
                out["error"] = str(exc)
        finally:
            link.close()
    print(json.dumps(out))
    """
)


def _fake_tree(root):
    (root / "bin").mkdir()
    (root / "bin" / "px4").write_text("#!/bin/sh\n")
    (root / "bin" / "px4").chmod(0o755)
    (root / "bin" / "px4-param").symlink_to("px4")  # usable module links: no shim needed
    (root / "etc" / "init.d-posix").mkdir(parents=True)
    (root / "etc" / "init.d-posix" / "rcS").write_text("")
    return root


def test_sih_sensor_params_are_set_unless_asked_not_to_and_params_override_them(tmp_path):
    root = _fake_tree(tmp_path)
    assert Px4Sitl(root, start=False).params == SIH_SENSOR_PARAMS
    assert SIH_SENSOR_PARAMS == {"EKF2_HGT_REF": 0, "EKF2_BARO_NOISE": 0.1}  # baro as height, its SIH noise
    assert Px4Sitl(root, start=False, sih_sensor_params=False, params={"COM_OBL_RC_ACT": 5}).params == {
        "COM_OBL_RC_ACT": 5}
    mixed = Px4Sitl(root, start=False, params={"EKF2_BARO_NOISE": 3.5}).params
    assert mixed == {"EKF2_HGT_REF": 0, "EKF2_BARO_NOISE": 3.5}
    env = Px4Sitl(root, start=False)._environment()
    assert env["PX4_PARAM_EKF2_BARO_NOISE"] == "0.1" and env["PX4_PARAM_EKF2_HGT_REF"] == "0"


def test_missing_binary_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="bin/px4"):
        find_px4_sitl(tmp_path)
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "px4").write_text("#!/bin/sh\n")
    (tmp_path / "bin" / "px4").chmod(0o755)
    with pytest.raises(FileNotFoundError, match="rcS"):
        find_px4_sitl(tmp_path)


@pytest.mark.parametrize(
    ("option", "match"),
    [
        ({"instance": 10}, "instance must be"),
        ({"speed_factor": 0}, "speed_factor"),
        ({"params": {"bad-name": 1}}, "names"),
    ],
)
def test_bad_options_are_refused_before_starting(option, match):
    with pytest.raises(ParameterError, match=match):  # a ValueError: bad input, not a bug
        Px4Sitl("/nonexistent", start=False, **option)


@pytest.mark.slow
def test_two_instances_start_apart_and_clean_up(px4_sitl):
    out = run_json(["-c", TWO_INSTANCES])
    a, b = out["instances"]
    assert a != b and 0 <= a <= 9 and 0 <= b <= 9
    assert out["ports"] == [14540 + a, 14540 + b]
    assert out["running"] == [True, True]
    assert out["start_s"] < 20.0  # both heartbeats (about 1.5 s each on 2 cores)
    assert out["files_while_running"] == [True, True, True]
    assert "in use" in out["same_number"]
    assert out["returncode"] == 0
    assert out["files_after_stop"] == [False, False]
    assert out["ulog_bytes"] > 100_000  # the logger writes from boot
    assert out["b_running_after_a_stopped"] is True
    assert out["b_param_set"] is True and out["a_param_set"] is False  # PX4_PARAM_COM_OBL_RC_ACT reached PX4
    assert out["b_baro_noise_set"] is True and out["a_baro_noise_set"] is False  # SIH_SENSOR_PARAMS unless asked not to
    assert out["workdir_removed"] is True
    assert out["files_after_close"] == [False, False]
    json.dumps(out)


@pytest.mark.slow
def test_a_take_off_that_times_out_says_how_far_it_got(px4_sitl):
    out = run_json(["-c", TAKEOFF_TIMEOUT])
    error = out["error"]
    said = re.fullmatch(r"taking off to 3 m: not done after (\d+\.\d) s of vehicle time "
                        r"\(climbed (-?\d+\.\d\d) m of 3, in OFFBOARD, armed\)"
                        # the link's loss, named when it reaches 5 % (Autopilot._link_note): PX4 at 8x
                        # on a loaded host can miss some of its own sequence numbers
                        r"(; the link loses \d+ % of the vehicle's messages \(sequence numbers\))?", error or "")
    assert said, error
    # the timeout is checked between messages: some vehicle time after the 0.5 s (8x, a busy host)
    assert float(said[1]) >= 0.5
    assert -0.5 < float(said[2]) < 2.85  # short of the 95 % that counts as done (on the ground: EKF noise, cm)
