"""PX4 behind the Autopilot interface: the pure pieces, and docking flights with failsafes against
PX4 v1.16 SITL (SIH), each flown by benchmarks/px4_flight.py inside a private network namespace."""

from __future__ import annotations

import struct

import pytest
from px4_flights import flight

from rangedock.sim.scenario import load_scenario
from rangedock.vehicle.px4 import (
    AUTO,
    AUTO_LOITER,
    MAV_CMD_DO_SET_MODE,
    OFFBOARD,
    Px4,
    custom_mode,
    decode_mode,
    mode_name,
    param_value,
)

PARAMS = load_scenario("section6_experiment").params
T = PARAMS.period
FAR = "20,-15,-3"  # a landmark 25 m away: the failure comes well before docking


def test_mode_encoding_round_trips():
    assert custom_mode(OFFBOARD) == 6 << 16
    assert decode_mode(custom_mode(AUTO, AUTO_LOITER)) == (4, 3)
    assert mode_name(custom_mode(OFFBOARD)) == "OFFBOARD"
    assert mode_name(custom_mode(AUTO, AUTO_LOITER)) == "AUTO.LOITER"
    assert mode_name(50593792) == "AUTO.LOITER"  # PX4 SITL's heartbeat on the ground (measured)
    assert mode_name(custom_mode(9)) == "main 9"


def test_integer_parameters_are_decoded_bytewise():
    as_float = struct.unpack("<f", struct.pack("<i", 5))[0]  # how PX4 sends COM_OBL_RC_ACT = 5
    assert param_value(as_float, 6) == 5.0  # MAV_PARAM_TYPE_INT32
    assert param_value(8.0, 9) == 8.0  # MAV_PARAM_TYPE_REAL32, as it is


def test_matches_only_a_px4_heartbeat():
    class Hb:
        def __init__(self, autopilot):
            self.autopilot = autopilot

    assert Px4.matches(Hb(12)) and not Px4.matches(Hb(3)) and not Px4.matches(None)


def test_a_flight_refused_at_its_start_is_flown_again_and_says_so(monkeypatch):
    import px4_flights

    answers = [{"refused": "taking off to 3 m: not done after 60.0 s of vehicle time (climbed 0.00 m of 3, "
                           "in OFFBOARD, armed)", "docked": False},
               {"periods": 10, "docked": True}]
    monkeypatch.setattr(px4_flights, "run_json", lambda args: answers.pop(0))
    with pytest.warns(UserWarning, match="refused the start of a flight.*climbed 0.00 m"):
        f = px4_flights._flight.__wrapped__((("event", "never-seen"),))
    assert f["docked"] is True and f["first_refusal"].startswith("taking off to 3 m")
    # a refusal that is the test's point (an unsafe parameter) is not flown again
    answers[:] = [{"refused": "PX4's COM_OBL_RC_ACT is 0 (...)", "docked": False}]
    assert px4_flights._flight.__wrapped__((("event", "other"),))["refused"].startswith("PX4's COM_OBL_RC_ACT")


def _hold_time(f):
    """Vehicle time at which the heartbeat first showed Hold after the event."""
    return next(t for t, name in f["transitions"] if t >= f["event_t"] and name == "AUTO.LOITER")


@pytest.mark.slow
def test_docks_in_offboard_and_holds(px4_sitl):
    f = flight(landmark_ned="8,-6,-3", speed_factor=2)
    assert f["autopilot"] == "px4"  # detected from the heartbeat
    why = f.get("refused") or f.get("message")  # the flight's LinkError (arming, take-off) or its end
    assert f["docked"] is True and f["status"] == "DOCKED" and f["stop_reason"] == "docked", why
    assert f["final_planar_distance_m"] < 2.0
    assert f["max_command_mps"] <= PARAMS.max_speed + 1e-9
    assert f["mode"] == "AUTO.LOITER"  # PX4 Hold at DOCKED
    assert [name for _, name in f["transitions"]][-2:] == ["OFFBOARD", "AUTO.LOITER"]
    assert f["px4_returncode"] == 0 and f["lock_left"] is False


@pytest.mark.slow
def test_refuses_to_fly_when_setpoint_loss_would_descend(px4_sitl):
    f = flight(landmark_ned="8,-6,-3", param="COM_OBL_RC_ACT=0")
    assert f["docked"] is False
    assert "COM_OBL_RC_ACT is 0" in f["refused"] and "set COM_OBL_RC_ACT = 5" in f["refused"]
    assert "periods" not in f  # it never took off


def _ulog_topics(f, topics):
    """The first instance of each topic in the flight's ULog: {name: {field: array}}."""
    from pyulog import ULog

    return {x.name: x.data for x in ULog(f["ulog"], topics).data_list if x.multi_id == 0}


def _loss_hold(f):
    """The 10 vehicle seconds from the switch to Hold after the setpoint loss, from the flight's
    ULog: time, PX4's altitude setpoint, EKF2's z and vz, SIH's true z and vz (NED, m, m/s)."""
    import numpy as np

    d = _ulog_topics(f, ["vehicle_local_position", "vehicle_local_position_setpoint",
                         "vehicle_local_position_groundtruth"])
    hold_t = _hold_time(f)
    t = np.arange(hold_t, hold_t + 10.0, 0.05)

    def at(topic, field):
        return np.interp(t, d[topic]["timestamp"] / 1e6, d[topic][field])

    return {"t": t, "setpoint_z": at("vehicle_local_position_setpoint", "z"),
            "ekf_z": at("vehicle_local_position", "z"), "ekf_vz": at("vehicle_local_position", "vz"),
            "true_z": at("vehicle_local_position_groundtruth", "z"),
            "true_vz": at("vehicle_local_position_groundtruth", "vz"),
            "ekf_z_at_loss": f["event_ekf_z"]}


LOSS = {"landmark_ned": FAR, "event": "loss", "event_after": 5, "watch": 20}


@pytest.mark.slow
def test_setpoint_loss_ends_in_a_hover_at_altitude(px4_sitl):
    f = flight(**LOSS)
    assert f["COM_OF_LOSS_T"] == 3.0
    hold_t = _hold_time(f)  # PX4's failsafe with COM_OBL_RC_ACT = 5: Hold
    assert hold_t - f["event_t"] < 3.0 + 2.0  # COM_OF_LOSS_T + margin
    assert f["stop_reason"] == "mode change"  # the loop saw it and stopped
    w = f["watch"]
    assert w["modes"][-1][1] == "AUTO.LOITER" and w["armed_end"] is True
    h = _loss_hold(f)
    # Hold holds one altitude (its setpoint), where the stream died: the last setpoint rangedock
    # sent (an altitude, not a vertical velocity) did not climb or sink it before Hold
    assert h["setpoint_z"].max() - h["setpoint_z"].min() <= 0.2
    assert abs(float(h["setpoint_z"].mean()) - h["ekf_z_at_loss"]) <= 0.5
    # PX4's altitude (what it holds) within 1 m for the 10 s from the switch, the switch included
    assert h["ekf_z"].max() - h["ekf_z"].min() <= 1.0
    # and the vehicle's true altitude (SIH's) too: with EKF2 told SIH's barometer
    # (SIH_SENSOR_PARAMS, Px4Sitl's default) EKF2's height is the baro's, not an IMU-driven drift
    assert f["sih_sensor_params"] is True
    # the truth's height was anchored to EKF2's on the ground (its origin's altitude is one sample
    # off): at the loss the two heights agree to decimetres
    assert f["truth_height_shift_m"] is not None and abs(f["truth_height_shift_m"]) < 2.0
    assert abs(f["event_true_z"] - f["event_ekf_z"]) <= 0.6
    assert h["true_z"].max() - h["true_z"].min() <= 1.0
    assert h["true_z"].max() < -1.0  # truly above the ground (flown at 3 m): a hover, not a descent


NAVIGATION_STATE_AUTO_LOITER = 4  # PX4's vehicle_status.nav_state for Hold


def _px4_switch(f):
    """From the flight's ULog, after the event: when PX4 received the ground station's
    MAV_CMD_DO_SET_MODE, and when its commander switched to Hold (vehicle time, s)."""
    d = _ulog_topics(f, ["vehicle_status", "vehicle_command"])
    status_t, command_t = d["vehicle_status"]["timestamp"] / 1e6, d["vehicle_command"]["timestamp"] / 1e6
    hold = (status_t >= f["event_t"]) & (d["vehicle_status"]["nav_state"] == NAVIGATION_STATE_AUTO_LOITER)
    asked = (command_t >= f["event_t"] - T) & (d["vehicle_command"]["command"] == MAV_CMD_DO_SET_MODE)
    return float(command_t[asked][0]), float(status_t[hold][0])


@pytest.mark.slow
def test_pilot_switching_to_hold_stops_the_commands_within_one_period(px4_sitl):
    # at speed factor 2: the host's own delays (the ground station's command reaching PX4, the
    # heartbeat's round trip) pass 2x faster in vehicle time, not 8x (a real vehicle flies at 1x)
    f = flight(landmark_ned=FAR, event="pilot", event_after=5, watch=3, speed_factor=2)
    assert f.get("stop_reason") == "mode change", f.get("refused") or f.get("message")
    seen = f["mode_change_seen_t"]
    received, switched = _px4_switch(f)  # PX4's own record of what it did, and when
    ticks = [t for t in f["ticks_near_event"] if t > switched]  # periods that commanded after it
    why = (f"event {f['event_t']:.3f}, PX4 received the command {received:.3f} and switched {switched:.3f}, "
           f"rangedock saw it {seen:.3f}; its periods {f['ticks_near_event']}, heartbeats asked for "
           f"{f['polls_near_event']}, read {f['heartbeats_near_event']}")
    assert f["event_t"] <= received <= switched, why
    # rangedock asks for the next heartbeat every period (PX4 sends it at 1 Hz of its own): the
    # first period after the switch asks, the answer shows Hold, and the next period stops; one
    # more period where the answer took longer than a sample to come back
    assert len(ticks) <= 2, why
    # asked every period: at its sample, or within the 50 ms before (Px4 asks at most that often)
    polls = f["polls_near_event"]
    unasked = [t for t in f["ticks_near_event"] if t >= f["event_t"] - 0.9
               and not any(t - 0.05 - 1e-3 <= p_ <= t + T / 2 for p_ in polls)]
    assert not unasked, why
    # in vehicle time: the next period (T, opened by the first sample at or after it, up to T/2
    # later), the heartbeat's round trip, and the period that stops
    assert seen - switched <= 3 * T, why
    assert f["last_command_t"] <= seen + T + 1e-6, why
    assert f["mode_end"] == "AUTO.LOITER"  # rangedock never switched back


@pytest.mark.slow
def test_range_loss_faults_and_hovers(px4_sitl):
    f = flight(landmark_ned=FAR, event="range", event_after=5, watch=10)
    assert f["stop_reason"] == "fault" and f["fault_reason"].startswith("range timeout")
    # the navigator's range timeout, 5 s = 50 periods without a range, counted on the vehicle's clock
    assert f["periods_after_event"] in (50, 51)
    assert f["mode"] == "AUTO.LOITER"  # then PX4 Hold: OFFBOARD would need the stream to go on
    w = f["watch"]
    ekf_z = [s[3] for s in w["samples"]]
    true_z = [s[1] for s in w["samples"]]
    # hovering: Hold keeps the position
    assert w["moved_last_3s_m"] < 1.5  # Hold wanders by decimetres with SIH's GPS noise
    assert max(s[2] for s in w["samples"][-20:]) < 0.75  # slower than the approach
    assert max(ekf_z) - min(ekf_z) <= 1.0  # at the height it holds
    assert max(true_z) - min(true_z) <= 1.5  # truth: the EKF's altitude error comes on top


@pytest.mark.slow
def test_heartbeat_loss_stops_the_loop_and_px4_holds(px4_sitl):
    f = flight(landmark_ned=FAR, event="heartbeat", event_after=5, watch=15)
    assert f["stop_reason"] == "heartbeat lost" and "no heartbeat" in f["message"]
    assert 2.5 <= f["lost_after_wall_s"] <= 4.5  # the link's 3 s heartbeat timeout
    # PX4 froze at the event, but the messages it had already sent are still read after it: the
    # loop commands on those, every period up to the last position sample of a period (the last
    # message, of another stream, can be half a period of the 2/T position stream later), then
    # sends nothing while it waits out the heartbeat timeout
    assert f["last_command_t"] <= f["frozen_t"] + 1e-6
    assert f["frozen_t"] - f["last_command_t"] <= 1.5 * T + 1e-6
    assert f["silent_before_end_wall_s"] >= 2.5
    w = f["watch"]
    assert w["modes"][-1][1] == "AUTO.LOITER"  # resumed, PX4 met a dead stream and held
    assert w["armed_end"] is True
    # no descent to the ground: for COM_OF_LOSS_T PX4 flies without an altitude reference, then holds
    assert max(s[1] for s in w["samples"]) < -1.0
    assert abs(w["samples"][-1][3] + 3.0) < 1.5  # its altitude estimate near the 3 m of the flight
    assert w["moved_last_3s_m"] < 1.5  # Hold wanders by decimetres with SIH's GPS noise


def test_fly_takes_px4_by_name_and_refuses_an_unknown_stack(capsys):
    from rangedock.cli import build_parser, main

    args = build_parser().parse_args(["fly", "--connect", "udpin:127.0.0.1:14540", "--autopilot", "px4",
                                      "--landmark-ned", "1,2,-3"])
    assert args.autopilot == "px4"
    assert build_parser().parse_args(["fly", "--connect", "x", "--landmark-ned", "1,2,-3"]).autopilot == "auto"
    with pytest.raises(SystemExit) as exc:
        main(["fly", "--connect", "udpin:127.0.0.1:14540", "--autopilot", "inav"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'inav'" in err and "px4" in err


def test_a_zero_vertical_command_is_sent_as_the_altitude_to_hold():
    """A setpoint that outlives a dead stream must hold the altitude, not fly a stale vz: the
    height hold goes out as z = z_hold (PX4 keeps the last setpoint until COM_OF_LOSS_T), from
    Px4's own streams and from the loop's commands through the link alike."""
    from pymavlink.dialects.v20 import common as mavlink

    from rangedock.vehicle.link import MavlinkLink

    class Capture:
        def __init__(self):
            self.buf = bytearray()

        def write(self, data):
            self.buf += data

    class Link(MavlinkLink):  # what PX4 would receive, encoded and decoded by pymavlink
        target_system, target_component, vehicle_time = 1, 1, 10.0
        _commands = 0

        def __init__(self):  # no connection: nothing to open
            self.out = Capture()
            self.mav = mavlink.MAVLink(self.out, srcSystem=255)

        def add_listener(self, fn):
            pass

        def send(self, write):
            write(self.mav)

    def sent(link):
        parser = mavlink.MAVLink(Capture())
        msgs = parser.parse_buffer(bytes(link.out.buf)) or []
        link.out.buf.clear()
        return msgs[-1]

    link = Link()
    px4 = Px4(link)
    px4._z, px4.z_hold = -3.4, -3.0  # 0.4 m above the height to hold
    px4.send_velocity((0.5, -0.25, 0.0))
    m = sent(link)
    assert m.type_mask & 0x4 == 0 and m.type_mask & 0x3 == 0x3  # z kept, x and y ignored
    assert m.z == pytest.approx(-3.0) and m.vz == 0.0  # the altitude itself, vz its zero feedforward
    assert (m.vx, m.vy) == (pytest.approx(0.5), pytest.approx(-0.25))
    px4.send_velocity((0.0, 0.0, -0.5))  # commanded vertical motion: velocity only, and a new z_hold
    m = sent(link)
    assert m.type_mask & 0x7 == 0x7 and m.vz == pytest.approx(-0.5) and px4.z_hold == pytest.approx(-3.4)
    link.send_velocity((0.25, 0.5, 0.0))  # the loop's path: the link's command, shaped by Px4 (its height hold)
    m = sent(link)
    assert m.type_mask & 0x4 == 0 and m.z == pytest.approx(-3.4) and (m.vx, m.vy) == (0.25, 0.5)
    assert link._commands == 3
    px4.hold_with_altitude = False  # the former hold: vz = k (z_hold - z)
    px4._z = -3.0
    px4.send_velocity((0.0, 0.0, 0.0))
    m = sent(link)
    assert m.type_mask & 0x7 == 0x7 and m.vz == pytest.approx(-0.4)
