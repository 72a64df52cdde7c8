"""The pure parts of the vehicle link: pacing, displacements, frames, sources, the log, arguments."""

from __future__ import annotations

import math
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli._run import assert_one_line_error, run_cli

import rangedock as rd
from rangedock.errors import LinkError, ParameterError
from rangedock.io.logs import read_log
from rangedock.sim.sensors import SensorChain, chain_from_list
from rangedock.vehicle.contract import NO_ANSWER, LinkStats, Sample, VehicleLink
from rangedock.vehicle.fly import LOG_COLUMNS, FlightLog, fly
from rangedock.vehicle.frames import ned_from_global
from rangedock.vehicle.link import ControlClock, MavlinkLink, Odometer
from rangedock.vehicle.sitl import ArduCopterSitl
from rangedock.vehicle.sources import INTAKE_REASONS, MavlinkRange, SimRange


# -- pacing -------------------------------------------------------------------------------------
def test_clock_ticks_on_the_nominal_grid_whatever_the_sample_jitter() -> None:
    clock = ControlClock(0.1, 10.0)
    rng = np.random.default_rng(0)
    ticks = []
    for _ in range(200):
        t = clock.next_time + rng.uniform(0.0, 0.03)  # samples up to 30 ms late
        assert clock.due(t)
        assert clock.advance(t) == 0
        ticks.append(t)
    assert clock.k == 200
    assert clock.next_time == pytest.approx(10.0 + 200 * 0.1)  # no drift: late samples do not push the grid


def test_clock_counts_skipped_ticks_and_refuses_early_samples() -> None:
    clock = ControlClock(0.1, 0.0)
    assert clock.advance(0.0) == 0
    assert not clock.due(0.05)
    with pytest.raises(ParameterError, match="no tick is due"):
        clock.advance(0.05)
    assert clock.advance(0.35) == 2  # ticks at 0.1 and 0.2 missed, 0.3 served
    assert clock.next_time == pytest.approx(0.4)
    assert clock.due(0.4 - 0.0005)  # within the millisecond tolerance


def test_clock_pacing_is_the_same_at_any_speedup() -> None:
    # the same vehicle-time samples reach us at 1x and at 50x: the ticks depend on vehicle time only
    samples = np.arange(0.0, 20.0, 0.02)
    runs = []
    for _speedup in (1.0, 50.0):
        clock = ControlClock(0.1, 0.0)
        served = [t for t in samples if clock.due(t) and clock.advance(t) >= 0]
        runs.append(served)
    assert runs[0] == runs[1]
    assert len(runs[0]) == pytest.approx(200, abs=1)


@pytest.mark.parametrize("period", [0.0, -0.1, math.nan])
def test_clock_refuses_a_bad_period(period: float) -> None:
    with pytest.raises(ParameterError, match="period"):
        ControlClock(period, 0.0)


# -- odometry -----------------------------------------------------------------------------------
def test_odometer_differences_positions() -> None:
    odo = Odometer()
    np.testing.assert_array_equal(odo.update([1.0, 2.0, -5.0]), np.zeros(3))
    np.testing.assert_allclose(odo.update([1.5, 1.0, -5.0]), [0.5, -1.0, 0.0])
    d = odo.update([math.nan, 0.0, 0.0])
    assert np.all(np.isnan(d))
    np.testing.assert_allclose(odo.update([2.0, 1.0, -5.5]), [0.5, 0.0, -0.5])  # against the last finite one
    with pytest.raises(ParameterError, match="shape"):
        odo.update([1.0, 2.0])


def test_ned_from_global_matches_ardupilot_scaling() -> None:
    origin = (-353632610.0, 1491652300.0, 584.0)
    ned = ned_from_global(origin[0] + 1000.0, origin[1], 590.0, origin)
    assert ned[0] == pytest.approx(11.131884502145034)
    assert ned[1] == 0.0 and ned[2] == pytest.approx(-6.0)
    east = ned_from_global(origin[0], origin[1] + 1000.0, 584.0, origin)[1]
    assert east == pytest.approx(11.131884502145034 * math.cos(math.radians(-35.363261)))


# -- range sources ------------------------------------------------------------------------------
def _sample(t: float, p: list[float], truth: list[float] | None) -> Sample:
    return Sample(t, np.array(p), np.zeros(3), None if truth is None else np.array(truth), np.zeros(3))


def test_sim_range_is_the_true_distance_through_the_sensor_model() -> None:
    src = SimRange((30.0, -20.0, -5.0))
    r = src.read(_sample(1.0, [0.1, 0.0, -4.9], [0.0, 0.0, -5.0]), 0)
    assert r.range == pytest.approx(math.hypot(30.0, 20.0))  # from the truth, not the EKF
    assert r.relative_height == pytest.approx(0.1)  # the vehicle's own height estimate less the landmark's
    np.testing.assert_array_equal(r.landmark, [30.0, -20.0, -5.0])
    noisy = chain_from_list([{"kind": "gaussian", "std": 0.05}], odometry=False)
    runs = []
    for _ in range(2):
        one = SimRange((3, 4, 0), noisy, seed=7)
        runs.append([one.read(_sample(k * 0.1, [0, 0, 0], [0, 0, 0]), k).range for k in range(200)])
    a, b = runs
    assert a == b  # seeded
    assert np.std(np.array(a) - 5.0) == pytest.approx(0.05, rel=0.35)


def test_sim_range_needs_the_simulators_truth() -> None:
    with pytest.raises(LinkError, match="SIM_STATE"):
        SimRange((1, 2, 3)).read(_sample(0.0, [0, 0, 0], None), 0)
    with pytest.raises(ParameterError):
        SimRange((1, 2))


class _Bus:
    """Stands in for a link's listeners (what MavlinkLink calls with every message): real pymavlink
    DISTANCE_SENSOR messages, decoded from their bytes, arriving at ``vehicle_time``."""

    def __init__(self) -> None:
        import os

        os.environ["MAVLINK20"] = "1"
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        self._mav2 = mav2
        self._listeners: list[Any] = []
        self.target_system = 1
        self.vehicle_time = math.nan

    def add_listener(self, cb: Any) -> None:
        self._listeners.append(cb)

    def distance(self, t: float, cm: int, *, sysid: int = 1, compid: int = 191, sensor_id: int = 3,
                 orientation: int = 100, quality: int = 0, max_cm: int = 20000) -> None:
        enc = self._mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        frame = bytes(enc.distance_sensor_encode(12345, 10, max_cm, cm, 0, sensor_id, orientation, 255,
                                                 signal_quality=quality).pack(enc))
        (msg,) = self._mav2.MAVLink(None).parse_buffer(frame)
        self.vehicle_time = t
        for cb in self._listeners:
            cb(msg)


def test_mavlink_range_takes_each_distance_sensor_reading_once() -> None:
    link = _Bus()
    src = MavlinkRange(link, 3, landmark_height=5.0)  # type: ignore[arg-type]
    s = _sample(1.0, [0, 0, -5.0], None)
    assert src.read(s, 0).range is None  # nothing yet
    link.distance(0.95, 1234)
    r = src.read(s, 0)
    assert r.range == 12.34 and r.relative_height == pytest.approx(0.0)
    assert src.read(_sample(1.1, [0, 0, -5.0], None), 1).range is None  # the same reading is not new
    link.distance(1.0, 1200)
    assert src.read(_sample(2.0, [0, 0, -5.0], None), 2).range is None  # 1 s old: stale
    link.distance(2.0, 100, sensor_id=4)  # another sensor id is not taken
    assert src.read(_sample(2.0, [0, 0, -5.0], None), 3).range is None
    assert src.rejections == {"wrong sensor id": 1} and src.accepted == 2


def test_mavlink_range_takes_only_the_named_sender_orientation_and_a_valid_signal() -> None:
    link = _Bus()
    src = MavlinkRange(link, 0, landmark_height=5.0)  # type: ignore[arg-type]
    t = 10.0
    # ArduCopter's own downward rangefinder: system 1, component 1, id 0, orientation 25
    for _ in range(5):
        link.distance(t, 123, compid=1, sensor_id=0, orientation=25, max_cm=700)
    link.distance(t, 500, sysid=2, sensor_id=0)  # another vehicle's bridge
    link.distance(t, 500, sensor_id=0, orientation=25)  # our bridge's component, but facing down
    link.distance(t, 500, sensor_id=0, quality=1)  # "1 = invalid signal"
    assert src.read(_sample(t, [0, 0, -5.0], None), 0).range is None  # nothing usable
    assert src.rejections == {"wrong sender": 6, "wrong orientation": 1, "invalid signal": 1}
    assert set(src.intake_rejections) <= set(INTAKE_REASONS)
    link.distance(t + 0.1, 2050, sensor_id=0, quality=0)  # 0 is "unknown": taken
    assert src.read(_sample(t + 0.1, [0, 0, -5.0], None), 1).range == pytest.approx(20.5)
    link.distance(t + 0.2, 1900, sensor_id=0, quality=100)
    link.distance(t + 0.2, 123, compid=1, sensor_id=0, orientation=25, max_cm=700)  # arrives last
    assert src.read(_sample(t + 0.2, [0, 0, -5.0], None), 2).range == pytest.approx(19.0)  # never 1.23
    assert src.accepted == 2 and src.rejections["wrong sender"] == 7
    # a bridge configured otherwise is named on the command line (--sensor-system/-component/-orientation)
    other = MavlinkRange(link, 7, system=1, component=158, orientation=0)  # type: ignore[arg-type]
    link.distance(t + 0.3, 800, compid=158, sensor_id=7, orientation=0)
    assert other.read(_sample(t + 0.3, [0, 0, 0.0], None), 0).range == pytest.approx(8.0)
    with pytest.raises(ParameterError, match="255"):
        MavlinkRange(link, 0, component=300)  # type: ignore[arg-type]


# -- the log ------------------------------------------------------------------------------------
def test_flight_log_is_flushed_each_row_and_reads_as_a_native_log(tmp_path: Path) -> None:
    path = tmp_path / "flight.csv"
    log = FlightLog(path)
    for k in range(5):
        log.write({"t_s": 0.1 * k, "range_m": 10.0 - k, "dx_m": 0.1, "dy_m": 0.0, "true_x_m": 0.1 * k,
                   "true_y_m": 0.0, "true_z_m": -5.0, "landmark_x_m": 10.0, "landmark_y_m": 0.0,
                   "landmark_z_m": -5.0, "status": 1})
    # not closed: a killed flight leaves every row written so far
    got = read_log(path)
    assert len(got.t) == 5 and got.odometry.shape == (5, 2)
    np.testing.assert_allclose(got.range, [10, 9, 8, 7, 6])
    assert got.true_position.shape == (5, 3)
    log.close()
    assert path.read_text().splitlines()[1] == ",".join(LOG_COLUMNS)


# -- the launcher and the loop's own checks -----------------------------------------------------
def test_sitl_launcher_says_where_it_looked(tmp_path: Path) -> None:
    with pytest.raises(LinkError, match="ArduCopter SITL not found.*RANGEDOCK_ARDUPILOT_SITL"):
        ArduCopterSitl(tmp_path)


def test_fly_refuses_a_band_in_2d_and_a_slow_stream() -> None:
    link = object.__new__(MavlinkLink)  # never opened: the checks come first
    p3 = rd.DockingParams.from_dict(rd.load_scenario("journal_3d_ideal").params.to_dict())
    with pytest.raises(ParameterError, match="floor must be below its ceiling"):
        fly(link, None, p3, SimRange((1, 2, 3)), altitude_band=(5.0, 2.0))
    p2 = rd.load_scenario("section6_experiment").params
    with pytest.raises(ParameterError, match="two samples per period"):
        fly(link, None, p2, SimRange((1, 2, 3)), stream_rate=5.0)
    with pytest.raises(ParameterError, match="geofence"):
        fly(link, None, p2, SimRange((1, 2, 3)), geofence=-1.0)
    with pytest.raises(ParameterError, match="altitude_band is for 3D"):
        fly(link, None, p2, SimRange((1, 2, 3)), altitude_band=(2.0, 25.0))
    with pytest.raises(ParameterError, match="dims = 3 but the params are 2D"):
        fly(link, None, p2, SimRange((1, 2, 3)), dims=3)


def test_mavlink_link_refuses_bad_arguments_before_connecting() -> None:
    with pytest.raises(ParameterError, match="connection string"):
        MavlinkLink("")
    with pytest.raises(ParameterError, match="odometry"):
        MavlinkLink("tcp:127.0.0.1:1", odometry="gps")


def test_no_heartbeat_is_one_clear_error() -> None:
    # a real TCP peer on 127.0.0.1 that accepts and stays silent
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    try:
        with pytest.raises(LinkError, match="no autopilot heartbeat"):
            MavlinkLink(f"tcp:127.0.0.1:{port}", connect_timeout=0.5)
    finally:
        srv.close()


# -- the command line ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--landmark-ned", "30,-20"], "--landmark-ned must be three"),
        (["--landmark-ned", "a,b,c"], "--landmark-ned must be three"),
        ([], "needs --landmark-ned"),
        (["--landmark-ned", "1,2,3", "--origin", "95,0,0"], "--origin latitude"),
        (["--landmark-ned", "1,2,3", "--geofence", "-4"], "--geofence must be a positive"),
        (["--landmark-ned", "1,2,3", "--takeoff", "0"], "--takeoff must be a positive"),
        (["--landmark-ned", "1,2,3", "--scenario", "journal_3d_ideal"], "terminal distance 0 m"),
        (["--landmark-ned", "1,2,3", "--dims", "2", "--scenario", "journal_3d_flight"], "use a 2D scenario"),
        (["--landmark-ned", "1,2,3", "--dims", "3", "--scenario", "section6_experiment"], "use a 3D scenario"),
        (["--landmark-ned", "1,2,3", "--dims", "3", "--floor", "9", "--ceiling", "3"], "--floor < --ceiling"),
        (["--landmark-ned", "1,2,3", "--dims", "3", "--takeoff", "30"], "outside the altitude band 2-25 m"),
        (["--landmark-ned", "1,2,3", "--floor", "3"], "are for 3D flights"),
        (["--landmark-ned", "1,2,3", "--range-noise", "-0.1"], "--range-noise must be a number >= 0"),
        (["--landmark-ned", "1,2,3", "--vehicle-radius", "nan"], "--vehicle-radius must be a number >= 0"),
        (["--landmark-ned", "1,2,3", "--scenario", "no_such_scenario"], "no_such_scenario"),
    ],
)
def test_cli_refuses_bad_arguments_in_one_line(args: list[str], words: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:1", *args], capsys)
    assert_one_line_error(code, err)
    assert words in err


def test_cli_says_when_no_vehicle_answers(capsys: pytest.CaptureFixture[str]) -> None:
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    try:
        code, out, err = run_cli(["fly", "--connect", f"tcp:127.0.0.1:{srv.getsockname()[1]}", "--landmark-ned",
                                  "1,2,3", "--connect-timeout", "0.5"], capsys)
    finally:
        srv.close()
    assert_one_line_error(code, err)
    assert "no autopilot heartbeat" in err


def test_sensor_chain_of_the_flight_scenario_is_the_papers_uwb() -> None:
    chain = rd.load_scenario("section6_experiment").range_sensor
    assert isinstance(chain, SensorChain) and len(chain) == 1


# -- the freshest sample --------------------------------------------------------------------------
def _vehicle_peer(frames: list[bytes]) -> tuple[socket.socket, list[socket.socket]]:
    """A MAVLink peer on 127.0.0.1 that sends a heartbeat on connection, then ``frames`` at once."""
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    conns: list[socket.socket] = []

    def serve() -> None:
        conn, _ = srv.accept()
        conns.append(conn)
        conn.sendall(frames[0])

    threading.Thread(target=serve, daemon=True).start()
    return srv, conns


def test_next_sample_returns_the_freshest_sample_not_a_stale_one() -> None:
    # a loop that fell behind finds several samples waiting: it must command on the newest (the
    # ticks in between are missed), never on an older one with a newer one already received
    import os
    import time

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(enc.heartbeat_encode(2, 3, 0, 4, 4).pack(enc))
    burst = b"".join(bytes(enc.local_position_ned_encode(1000 + 20 * i, 0.1 * i, 0.0, -5.0, 1.0, 0.0, 0.0)
                           .pack(enc)) for i in range(26))  # t = 1.00 ... 1.50 s
    srv, conns = _vehicle_peer([hb])
    try:
        link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=5.0)
        conns[0].sendall(burst + hb)
        time.sleep(0.2)  # all of it is waiting in our socket
        s = link.next_sample(1.0)
        assert s.t == pytest.approx(1.5) and s.position[0] == pytest.approx(2.5)
        clock = ControlClock(0.1, 1.0)
        clock.advance(1.0)
        assert clock.advance(s.t) == 4  # ticks 1.1 ... 1.4 missed, 1.5 served
        # nothing new: no sample (hence no command) until the heartbeat timeout
        with pytest.raises(LinkError, match="no position sample"):
            link.next_sample(1.6, timeout=0.3)
        link.close()
    finally:
        for c in conns:
            c.close()
        srv.close()


# -- failsafe paths of the loop, on a scripted link ------------------------------------------------
class _ScriptedLink(VehicleLink):
    """A vehicle that hovers at the origin in GUIDED, armed; on sample ``switch_at`` the pilot's
    LOITER shows in its heartbeat and Ctrl-C arrives while the loop waits for the next sample."""

    def __init__(self, switch_at: int) -> None:
        from types import SimpleNamespace

        self.heartbeat = SimpleNamespace(custom_mode=4, base_mode=128 | 1, autopilot=3)
        self.switch_at = switch_at
        self.calls = 0
        self.sent: list[tuple[int, list[float]]] = []  # (custom_mode when sent, velocity)
        self._t = 10.0

    @property
    def vehicle_time(self) -> float:
        return self._t

    def next_sample(self, not_before: float, *, timeout: float = 10.0) -> Sample:
        self.calls += 1
        if self.calls == self.switch_at:
            self.heartbeat.custom_mode = 5  # LOITER
            raise KeyboardInterrupt
        self._t = max(self._t + 0.1, not_before)
        return Sample(self._t, np.zeros(3), np.zeros(3), np.array([0.0, 0.0, -5.0]), np.zeros(3))

    def send_velocity(self, velocity_ned: object) -> None:
        self.sent.append((self.heartbeat.custom_mode, list(np.asarray(velocity_ned, dtype=float))))

    def pump(self, timeout: float = 0.0, until: object = None, *, budget: float = 0.25) -> int:
        self._t += 0.05  # (what the hold reads between its commands: half a period of the vehicle's time)
        return 0

    def heartbeat_age(self) -> float:
        return 0.0

    def request_interval(self, message_id: int, rate_hz: float) -> int:
        return 0

    @property
    def stats(self) -> LinkStats:
        return LinkStats(0, 0, 0, len(self.sent))


def test_ctrl_c_after_the_pilot_took_over_sends_nothing() -> None:
    from rangedock.vehicle.ardupilot import ArduPilot

    link = _ScriptedLink(switch_at=6)
    ap = object.__new__(ArduPilot)  # ArduPilot's own logic on the scripted link
    ap.link = link  # type: ignore[assignment]
    params = rd.load_scenario("section6_experiment").params
    result = fly(link, ap, params, SimRange((20.0, 5.0, -5.0)), takeoff=None)
    assert result.stop_reason == "interrupted" and result.exit_code == 130
    assert len(link.sent) == 5 and all(mode == 4 for mode, _ in link.sent)  # one a period while in GUIDED
    assert "nothing sent" in result.message and "LOITER" in result.message
    # while still in GUIDED, Ctrl-C does hold: the last command is zero velocity
    link = _ScriptedLink(switch_at=10**9)
    ap.link = link  # type: ignore[assignment]
    result = fly(link, ap, params, SimRange((20.0, 5.0, -5.0)), takeoff=None,
                 stop=lambda k, s: k >= 5)
    assert result.stop_reason == "interrupted" and link.sent[-1] == (4, [0.0, 0.0, 0.0])
    # the hold is a stream of zeros, one a period, not one message that a lossy link could drop
    assert link.sent[-ArduPilot.HOLD_COMMANDS:] == [(4, [0.0, 0.0, 0.0])] * ArduPilot.HOLD_COMMANDS
    assert result.commands_sent == len(link.sent)


def test_sitl_that_cannot_start_is_one_error_and_leaves_nothing(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    folder = tmp_path / "sitl"
    folder.mkdir()
    (folder / "arducopter").write_bytes(b"\x00\x01 not a program")
    (folder / "arducopter").chmod(0o755)
    (folder / "copter.parm").write_text("")
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    sitl = ArduCopterSitl(folder)
    with pytest.raises(LinkError, match="cannot start ArduCopter SITL"):
        sitl.start()
    assert sitl.process is None and sitl.workdir is None
    assert list(scratch.iterdir()) == []  # its working folder (and the log open in it) are gone


def test_a_uwb_bridge_on_its_own_clock_is_timed_by_the_vehicles() -> None:
    # a bridge stamps DISTANCE_SENSOR with its own boot time (here 5 s while the autopilot is at
    # 100 s): the reading's age is judged on the autopilot's clock, at its arrival
    import os
    import time

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    ap = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    bridge = mav2.MAVLink(None, srcSystem=1, srcComponent=158)
    hb = bytes(ap.heartbeat_encode(2, 3, 0, 4, 4).pack(ap))

    def pos(t_ms: int) -> bytes:
        return bytes(ap.local_position_ned_encode(t_ms, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0).pack(ap))

    def rng(t_ms: int, cm: int) -> bytes:
        return bytes(bridge.distance_sensor_encode(t_ms, 10, 20000, cm, 0, 7, 25, 0).pack(bridge))

    srv, conns = _vehicle_peer([hb])
    try:
        link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=5.0)
        src = MavlinkRange(link, 7, landmark_height=5.0, component=158, orientation=25)
        conns[0].sendall(pos(100_000) + rng(5_000, 1234) + pos(100_020))
        time.sleep(0.2)
        s = link.next_sample(100.0)
        r = src.read(s, 0)
        assert r.range == pytest.approx(12.34)  # fresh: it came with the vehicle at 100 s
        conns[0].sendall(rng(5_100, 30000) + pos(100_120))  # beyond the bridge's 200 m: a failed reading
        time.sleep(0.2)
        r = src.read(link.next_sample(100.1), 1)
        assert r.range is not None and math.isnan(r.range)
        conns[0].sendall(pos(101_000))  # no reading for 0.9 s of vehicle time
        time.sleep(0.2)
        assert src.read(link.next_sample(100.5), 2).range is None
        link.close()
    finally:
        for c in conns:
            c.close()
        srv.close()


def test_a_target_vehicle_whose_link_went_quiet_gives_no_range() -> None:
    import os
    import time
    from types import SimpleNamespace

    from rangedock.vehicle.sources import TargetVehicleRange

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(enc.heartbeat_encode(2, 3, 0, 4, 4).pack(enc))
    lat, lon = -353632610, 1491652300
    truth = bytes(enc.sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 587.0, 0, 0, 0, 0, 0,
                                       lat + 1000, lon).pack(enc))
    srv, conns = _vehicle_peer([hb])
    try:
        target = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=0.5)
        conns[0].sendall(truth + hb)
        time.sleep(0.1)
        vehicle = SimpleNamespace(origin=(lat, lon, 584.0), global_altitude=589.0)
        src = TargetVehicleRange(target, vehicle)  # type: ignore[arg-type]
        s = _sample(1.0, [0, 0, -5.0], [0.0, 0.0, -5.0])
        r = src.read(s, 0)
        assert r.range == pytest.approx(math.hypot(11.131884502145034, 2.0), abs=1e-6)  # 3 m up, 11 m north
        time.sleep(0.8)  # the target is silent past its heartbeat timeout
        r = src.read(_sample(1.1, [0, 0, -5.0], [0.0, 0.0, -5.0]), 1)
        assert r.range is None
        target.close()
    finally:
        for c in conns:
            c.close()
        srv.close()


def _fast_vehicle(enc: Any, conns: list[socket.socket], heartbeat: Callable[[], bytes],
                  on_message: Callable[[Any, float], None], running: list[bool],
                  step: float = 0.1, pause: float = 0.0) -> Callable[[], None]:
    """The loop of a vehicle peer (``_vehicle_peer``'s connection) whose clock runs at 20x: every
    5 ms of wall time (plus ``pause``), ``step`` (100 ms) of its time pass and it sends ATTITUDE on
    that clock and a heartbeat; every message it receives goes to ``on_message(msg, its time)``.
    Runs while ``running[0]``."""
    import time

    from pymavlink.dialects.v20 import ardupilotmega as mav2

    def vehicle() -> None:
        parser = mav2.MAVLink(None)
        parser.robust_parsing = True
        while not conns:
            time.sleep(0.01)
        conn = conns[0]
        conn.settimeout(0.005)
        clock = 1.0
        while running[0]:
            clock += step
            try:
                conn.sendall(bytes(enc.attitude_encode(int(clock * 1000), 0, 0, 0, 0, 0, 0).pack(enc)) + heartbeat())
                data = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            for msg in parser.parse_buffer(data) or []:
                on_message(msg, clock)
            if pause:
                time.sleep(pause)

    return vehicle


def test_a_command_is_retried_after_vehicle_time_not_wall_time() -> None:
    # a vehicle whose clock runs at 20x (100 ms every 5 ms) and never acknowledges: the three sends
    # are 2 s of its time apart (0.1 s of wall time), not 5 wall seconds (100 s of its time)
    import os
    import threading
    import time

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(enc.heartbeat_encode(2, 3, 0, 4, 4).pack(enc))
    srv, conns = _vehicle_peer([hb])
    got: list[float] = []  # vehicle time of each COMMAND_LONG received
    running = [True]

    def on_message(msg: Any, t: float) -> None:
        if msg.get_type() == "COMMAND_LONG":
            got.append(t)

    try:
        link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=5.0)
        thread = threading.Thread(target=_fast_vehicle(enc, conns, lambda: hb, on_message, running), daemon=True)
        thread.start()
        w0 = time.monotonic()
        assert link.command_long(511, 32, 20000.0, timeout=6.0, resend=2.0) == NO_ANSWER
        wall = time.monotonic() - w0
        running[0] = False
        thread.join(2.0)
        assert len(got) == 3
        gaps = np.diff(got)
        assert np.all(gaps >= 2.0 - 0.3) and np.all(gaps <= 2.0 + 1.0)  # 2 s of vehicle time apart
        assert wall < 5.0  # the old wall-time wait took 15 s
        link.close()
    finally:
        running[0] = False
        for c in conns:
            c.close()
        srv.close()


# -- the truth's height anchored to the EKF's ---------------------------------------------------------
def _anchor_link(with_truth: bool) -> tuple[MavlinkLink, socket.socket, list[socket.socket]]:
    """A link to a peer on the ground streaming at 4x real time: EKF origin 584.0 m, EKF z -0.1 m,
    and (``with_truth``) SIM_STATE at 584.5 m, i.e. the truth 0.4 m below the EKF's height."""
    import os
    import threading
    import time

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = bytes(enc.heartbeat_encode(2, 3, 0, 4, 4).pack(enc))
    lat, lon = -353632610, 1491652300
    origin = bytes(enc.gps_global_origin_encode(lat, lon, 584000).pack(enc))
    srv, conns = _vehicle_peer([hb + origin])

    def serve() -> None:
        while not conns:
            time.sleep(0.005)
        conn = conns[0]
        try:
            for i in range(400):  # 8 s of vehicle time in 2 s
                frame = bytes(enc.local_position_ned_encode(1000 + 20 * i, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0).pack(enc))
                if with_truth:
                    frame += bytes(enc.sim_state_encode(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 584.5, 0, 0,
                                                        0, 0, 0, lat, lon).pack(enc))
                conn.sendall(frame + (hb if i % 50 == 0 else b""))
                time.sleep(0.005)
        except OSError:  # the link closed first
            pass

    threading.Thread(target=serve, daemon=True).start()
    link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=5.0)
    return link, srv, conns


@pytest.mark.parametrize("with_truth", [True, False])
def test_truth_height_is_anchored_to_the_ekfs_on_the_ground(with_truth: bool) -> None:
    import time

    link, srv, conns = _anchor_link(with_truth)
    try:
        deadline = time.monotonic() + 5.0
        while (link.origin is None or not math.isfinite(link.vehicle_time)) and time.monotonic() < deadline:
            link.pump(0.02)  # the origin and the vehicle's clock (its positions) are in
        if with_truth:
            while link.true_state() is None and time.monotonic() < deadline:
                link.pump(0.02)
            assert link.true_state()[0][2] == pytest.approx(-0.5)  # about the origin: 0.4 m off the EKF
        t0, v0 = time.monotonic(), link.vehicle_time
        shift = link.anchor_truth_height(1.0, timeout=10.0)
        assert link.vehicle_time - v0 >= 1.0  # one vehicle second
        if with_truth:
            assert shift == pytest.approx(0.4, abs=1e-6)
            assert link.truth_origin_altitude == pytest.approx(584.4)
            assert link.true_state()[0][2] == pytest.approx(-0.1)  # now at the EKF's height
        else:
            # a real vehicle (no simulator truth): None after that vehicle second, not the wall timeout
            assert shift is None and link.truth_origin_altitude is None
            assert time.monotonic() - t0 < 3.0
        link.close()
    finally:
        for c in conns:
            c.close()
        srv.close()


# -- a take-off ArduCopter refuses right after arming, or never hears ----------------------------------
class _TakeoffLink(MavlinkLink):
    """The part of MavlinkLink that ArduPilot.takeoff uses, on a clock of its own (no socket): the
    first ``lost`` take-off commands are lost on the way (no answer, no climb), the next ``refusals``
    refused (MAV_RESULT 4), then one is accepted and the climb is immediate; an armed vehicle still
    on the ground disarms ``disarm_after`` vehicle seconds after arming (ArduCopter's auto-disarm)."""

    vehicle_time = 10.0  # shadows the link's property: this clock is the test's
    target_system = 1

    def __init__(self, refusals: int, armed: bool = True, *, lost: int = 0,  # noqa: D107 - no connection
                 disarm_after: float = math.inf) -> None:
        from types import SimpleNamespace

        self.refusals, self.lost, self.disarm_after = refusals, lost, disarm_after
        self.heartbeat = SimpleNamespace(base_mode=128 if armed else 0, custom_mode=4, system_status=3)
        self.statustexts: list[tuple[float, int, str]] = []
        self._listeners: list = []
        self.acks: dict[int, int] = {}
        self.connection, self.signing, self.vehicle_signs = "script", False, False
        self.takeoffs = self.arms = 0
        self.sent: list[tuple[int, int]] = []  # (command, confirmation)
        self.armed_at = self.vehicle_time
        self.z = 0.0

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        self.sent.append((command, confirmation))
        armed = bool(self.heartbeat.base_mode & 128)
        if command == 400:
            self.arms += 1
            self.heartbeat.base_mode, self.armed_at, self.acks[400] = 128, self.vehicle_time, 0
        elif command == 22:
            self.takeoffs += 1
            if self.takeoffs <= self.lost:
                return
            if self.takeoffs - self.lost <= self.refusals or not armed:
                self.acks[22] = 4
                return
            self.acks[22] = 0
            self.z = -params[6]

    def pump(self, timeout: float = 0.0, until: Any = None, *, budget: float = 0.25) -> int:
        from types import SimpleNamespace

        self.vehicle_time += 0.05
        if self.heartbeat.base_mode & 128 and self.z == 0 and self.vehicle_time - self.armed_at >= self.disarm_after:
            self.heartbeat.base_mode = 0
            self.statustexts.append((self.vehicle_time, 6, "Disarming motors"))
        for f in list(self._listeners):
            f(SimpleNamespace(get_type=lambda: "LOCAL_POSITION_NED", z=self.z, get_srcSystem=lambda: 1))
        return 0

    def wait_vehicle_time(self, seconds: float, *, timeout: float = 60.0) -> None:
        t0 = self.vehicle_time
        while self.vehicle_time < t0 + seconds:
            self.pump()

    def add_listener(self, f) -> None:
        self._listeners.append(f)

    def remove_listener(self, f) -> None:
        self._listeners.remove(f)

    def check_heartbeat(self) -> None:
        pass

    def send_velocity(self, v) -> None:
        pass


@pytest.mark.parametrize(("refusals", "armed", "ok"), [(0, True, True), (2, True, True), (9, True, False),
                                                       (1, False, True)])
def test_a_refused_take_off_is_asked_again_while_armed(refusals: int, armed: bool, ok: bool) -> None:
    from rangedock.vehicle.ardupilot import TAKEOFF_RETRY_S, ArduPilot

    link = _TakeoffLink(refusals, armed)
    ap = ArduPilot(link)  # type: ignore[arg-type]
    if ok:
        ap.takeoff(4.0)
        assert link.takeoffs == refusals + 1
        assert link.arms == (0 if armed else 1)  # found disarmed: armed again first
    else:
        with pytest.raises(LinkError, match="refused the take-off to 4 m"):
            ap.takeoff(4.0)
        # once a vehicle second for TAKEOFF_RETRY_S after the first refusal came back
        assert link.takeoffs == int(TAKEOFF_RETRY_S) + 1


def test_a_take_off_never_heard_is_sent_again_and_the_auto_disarm_armed_again() -> None:
    # the 20 % flight: "Arming motors", the take-off lost, "Disarming motors" 10 s later
    from rangedock.vehicle.ardupilot import ArduPilot

    link = _TakeoffLink(0, lost=12, disarm_after=10.0)
    ap = ArduPilot(link)  # type: ignore[arg-type]
    ap.takeoff(4.0)
    assert link.z == -4.0 and link.takeoffs == 13 and link.arms == 1
    takeoffs = [c for cmd, c in link.sent if cmd == 22]
    assert takeoffs[:10] == list(range(10))  # the command protocol's retransmissions: confirmation counts up
    # never accepted, and the vehicle never climbs: the step ends on its own timeout, saying how far it got
    link = _TakeoffLink(0, lost=10**6, disarm_after=10.0)
    with pytest.raises(LinkError, match=r"taking off to 4 m: not done after 6\d\.\d s of vehicle time \(at 0\.00 m; "
                       r"\d+ sent, \d+ answered.*re-armed [5-6] times\)"):
        ArduPilot(link).takeoff(4.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("in_the_air", [True, False])
def test_a_take_off_refused_in_the_air_suggests_airborne(in_the_air: bool) -> None:
    from rangedock.vehicle.ardupilot import ArduPilot

    link = _TakeoffLink(99)
    link.heartbeat.system_status = 4 if in_the_air else 3  # MAV_STATE_ACTIVE: ArduCopter off the ground
    ap = ArduPilot(link)  # type: ignore[arg-type]
    with pytest.raises(LinkError, match="refused the take-off to 4 m") as info:
        ap.takeoff(4.0)
    assert ("already flying" in str(info.value) and "--airborne" in str(info.value)) is in_the_air
    # and the take-off sequence refuses at its first step, before an origin goes to an EKF in flight
    if in_the_air:
        with pytest.raises(LinkError, match="already flying.*--airborne"):
            ap.prepare(origin=(-35.0, 149.0, 584.0))


def _hold_against(mode_after_first: int | None,
                  step: float = 0.1, pause: float = 0.0) -> tuple[list[tuple[float, list[float]]], int | None]:
    """ArduPilot's hold against a peer whose clock runs at 20x (``step``, 100 ms, every 5 ms of wall
    time, plus ``pause``),
    GUIDED and armed; with ``mode_after_first``, the peer's heartbeat shows that mode once the
    first zero has arrived (the pilot took over). Returns (vehicle time, velocity) of each
    SET_POSITION_TARGET_LOCAL_NED received (its time_boot_ms stamp), and what hold() returned."""
    import os
    import threading
    import time

    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    from rangedock.vehicle.ardupilot import ArduPilot

    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    mode = [4]

    def heartbeat() -> bytes:
        return bytes(enc.heartbeat_encode(2, 3, 128 | 1, mode[0], 4).pack(enc))

    srv, conns = _vehicle_peer([heartbeat()])
    got: list[tuple[float, list[float]]] = []
    running = [True]

    def on_message(msg: Any, t: float) -> None:
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            got.append((msg.time_boot_ms / 1000.0, [msg.vx, msg.vy, msg.vz]))  # the link's clock at sending
            if mode_after_first is not None:
                mode[0] = mode_after_first

    try:
        link = MavlinkLink(f"tcp:127.0.0.1:{srv.getsockname()[1]}", connect_timeout=5.0, heartbeat_timeout=5.0)
        thread = threading.Thread(target=_fast_vehicle(enc, conns, heartbeat, on_message, running, step, pause),
                                  daemon=True)
        thread.start()
        link.wait_vehicle_time(0.5)
        sent = ArduPilot(link).hold()
        link.close()
        time.sleep(0.05)
        running[0] = False
        thread.join(2.0)
        return got, sent
    finally:
        running[0] = False
        for c in conns:
            c.close()
        srv.close()


def test_the_hold_is_a_stream_of_zero_velocity_one_a_period() -> None:
    from rangedock.vehicle.ardupilot import ArduPilot

    got, sent = _hold_against(None)
    n = ArduPilot.HOLD_COMMANDS
    assert sent == n and [v for _, v in got] == [[0.0, 0.0, 0.0]] * n
    # paced by the vehicle's clock as the link saw it when it sent each one (its stamp): a period
    # apart, not a burst. (The peer's own clock at reception is no measure: under load it runs on
    # while this process waits for the CPU; a CI run saw 0.9 s between the first and the third.)
    stamps = np.array([t for t, _ in got])
    assert np.all(np.diff(stamps) >= ArduPilot.HOLD_INTERVAL - 1e-9)


def test_the_hold_is_paced_from_the_last_command_when_the_clock_jumps() -> None:
    """A vehicle clock that advances 3 periods a message, a message every 35 ms of wall time (a
    lagging link on a loaded machine): each zero waits an interval after the one before it, so no
    two go out on one sample (a grid counted from the first one released the rest in a burst, all
    with the same stamp: a CI run of the corrupted-bytes SITL flight saw it after the take-off)."""
    from rangedock.vehicle.ardupilot import ArduPilot

    got, sent = _hold_against(None, step=0.3, pause=0.03)
    assert sent == ArduPilot.HOLD_COMMANDS == len(got)
    stamps = np.array([t for t, _ in got])
    assert np.all(np.diff(stamps) >= ArduPilot.HOLD_INTERVAL - 1e-9), stamps


def test_the_hold_stops_when_the_pilot_takes_over() -> None:
    from rangedock.vehicle.ardupilot import ArduPilot

    got, sent = _hold_against(5)  # LOITER shows once the first zero has arrived
    assert sent is not None and sent < ArduPilot.HOLD_COMMANDS and len(got) == sent
    assert [v for _, v in got] == [[0.0, 0.0, 0.0]] * sent
