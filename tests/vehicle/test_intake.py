"""What the MAVLink link takes in, against a real TCP peer on 127.0.0.1 speaking real MAVLink bytes:
console text and corruption told apart, ODOMETRY's frames checked, connection strings checked
before connecting, nothing of pymavlink's on stdout, and what rangedock sends PX4 as a range."""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from rangedock.errors import LinkError, ParameterError
from rangedock.vehicle.connection import Connection, parse_connection
from rangedock.vehicle.link import MavlinkLink

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

AUTOPILOT = mav2.MAVLink(None, srcSystem=1, srcComponent=1)

#: What ArduCopter 4.6.2 SITL prints on SERIAL0 (its first TCP port) between its first frames.
BANNER = (b"\n\nInit ArduCopter V4.6.2 (1ebd4d99)\n\nFree RAM: 524288\nBooting 0/0\nFirmware change: erasing "
          b"EEPROM...\ndone.\n0 0 0 AP_Logger_File: buffer size=204800\n")


def _frame(msg: Any, enc: Any = AUTOPILOT) -> bytes:
    return bytes(msg.pack(enc))


def _heartbeat(autopilot: int = 3) -> bytes:
    return _frame(AUTOPILOT.heartbeat_encode(2, autopilot, 0, 4, 4))


@contextmanager
def _peer(first: bytes) -> Iterator[tuple[str, list[socket.socket], list[bytes]]]:
    """A vehicle on 127.0.0.1: sends ``first`` on connection; yields (connection string, its socket
    once connected, what it received)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    conns: list[socket.socket] = []
    received: list[bytes] = []

    def serve() -> None:
        conn, _ = srv.accept()
        conn.settimeout(0.05)  # before the test can see it: it may close it once ``first`` is read
        conns.append(conn)
        try:
            conn.sendall(first)
        except OSError:
            return
        while True:
            try:
                data = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            received.append(data)

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield f"tcp:127.0.0.1:{srv.getsockname()[1]}", conns, received
    finally:
        for c in conns:
            c.close()
        srv.close()


def _settle(link: MavlinkLink, seconds: float = 0.3) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        link.pump(0.02)


# -- console text, corruption, unknown ids -----------------------------------------------------
def test_console_text_is_not_counted_as_corruption_and_garbage_is() -> None:
    pos = _frame(AUTOPILOT.local_position_ned_encode(1000, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0))
    # "Init Gyro**": the stars come one at a time between frames, as SITL prints them
    text = BANNER + b"Init Gyro*" + pos + b"*" + pos + b"\n" + pos
    with _peer(_heartbeat() + text) as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0)
        _settle(link)
        s = link.stats
        assert s.console_bytes == len(BANNER) + len(b"Init Gyro**\n")
        assert s.bad_bytes == 0 and s.bad_messages == 0
        assert s.messages >= 4
        # corruption: a frame with a flipped checksum byte, and binary garbage between frames
        bad = bytearray(pos)
        bad[-1] ^= 0xFF
        garbage = bytes([0x01, 0x80, 0x9C, 0x00, 0xC3, 0x07, 0xAA, 0x11, 0x05, 0x99])
        conns[0].sendall(bytes(bad) + pos + garbage + pos)
        _settle(link)
        s = link.stats
        assert s.bad_bytes == len(bad) + len(garbage)
        assert s.bad_messages >= 2
        assert s.console_bytes == len(BANNER) + len(b"Init Gyro**\n")  # unchanged
        # a well-formed frame of an id the dialect does not define: not corruption, not a message
        unknown = bytearray(pos)
        unknown[7:10] = (60001).to_bytes(3, "little")  # msgid of a v2 header
        conns[0].sendall(bytes(unknown) + pos)
        _settle(link)
        assert link.stats.unknown_messages == 1 and link.stats.bad_bytes == len(bad) + len(garbage)
        link.close()


# -- the message table -------------------------------------------------------------------------
def test_each_message_of_the_autopilot_is_handled_by_its_entry_and_other_senders_only_reach_listeners() -> None:
    other = mav2.MAVLink(None, srcSystem=2, srcComponent=1)  # another vehicle on the same link
    ours = [
        AUTOPILOT.gps_global_origin_encode(-353632610, 1491652300, 584000),
        AUTOPILOT.global_position_int_encode(2000, -353632610, 1491652300, 590000, 6000, 0, 0, 0, 0),
        AUTOPILOT.extended_sys_state_encode(0, 2),
        AUTOPILOT.statustext_encode(6, b"EKF3 IMU0 is using GPS"),
        AUTOPILOT.command_ack_encode(511, 0),
        # PX4 SIH's truth: 1e-7 deg, mm, cm/s, 1000 lat units (11.13 m) north of the origin, 6 m up
        AUTOPILOT.hil_state_quaternion_encode(2_000_000, [1, 0, 0, 0], 0, 0, 0, -353631610, 1491652300, 590000,
                                              50, -20, 0, 0, 0, 0, 0, 0),
        AUTOPILOT.local_position_ned_encode(2100, 1.0, 2.0, -6.0, 0.5, 0.0, 0.0),
    ]
    theirs = [other.gps_global_origin_encode(0, 0, 0), other.command_ack_encode(400, 4),
              other.local_position_ned_encode(9000, 9.0, 9.0, -9.0, 0.0, 0.0, 0.0),
              other.distance_sensor_encode(10, 10, 4000, 1234, 4, 7, 100, 255)]
    assert set(MavlinkLink.HANDLERS) >= {"HEARTBEAT", "LOCAL_POSITION_NED", "ODOMETRY", "SIM_STATE",
                                         "HIL_STATE_QUATERNION", "GPS_GLOBAL_ORIGIN", "GLOBAL_POSITION_INT",
                                         "EXTENDED_SYS_STATE", "STATUSTEXT", "COMMAND_ACK"}
    with _peer(_heartbeat(12) + b"".join(_frame(m) for m in ours) + b"".join(_frame(m, other) for m in theirs)) \
            as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0)
        heard: list[tuple[int, str]] = []
        link.add_listener(lambda msg: heard.append((msg.get_srcSystem(), msg.get_type())))
        s = link.next_sample(2.0, timeout=3.0)
        _settle(link)
        assert link.origin == (-353632610.0, 1491652300.0, 584.0)  # the other vehicle's origin is not taken
        assert link.global_altitude == pytest.approx(590.0) and link.landed_state == 2
        assert link.statustexts[-1][1:] == (6, "EKF3 IMU0 is using GPS")
        assert link.acks == {511: 0}  # not the other vehicle's refusal of command 400
        np.testing.assert_allclose(s.position, [1.0, 2.0, -6.0])
        np.testing.assert_allclose(s.true_position, [11.131884502145034, 0.0, -6.0], atol=1e-9)
        np.testing.assert_allclose(s.true_velocity, [0.5, -0.2, 0.0])
        assert link.vehicle_time == pytest.approx(2.1)  # the other vehicle's clock (9 s) is not ours
        assert link.distance_sensors[7][1] == pytest.approx(12.34)  # DISTANCE_SENSOR from any sender
        assert {(2, "GPS_GLOBAL_ORIGIN"), (2, "COMMAND_ACK"), (2, "LOCAL_POSITION_NED")} <= set(heard)
        link.close()


# -- ODOMETRY's frames ---------------------------------------------------------------------------
def _odometry(t_us: int, frame: int, child: int, q: tuple[float, float, float, float],
              v: tuple[float, float, float] = (1.0, 0.0, 0.0), x: float = 2.0) -> bytes:
    nan21 = [math.nan] * 21
    return _frame(AUTOPILOT.odometry_encode(t_us, frame, child, x, 0.0, -5.0, list(q), *v, 0.0, 0.0, 0.0,
                                            nan21, nan21, 0, 0, 100))


def test_odometry_in_another_frame_is_refused_and_said() -> None:
    yaw90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # heading east
    with _peer(_heartbeat(12)) as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0, odometry="odometry")
        assert link.odometry_message_id == 331
        # MAV_FRAME_LOCAL_FRD (20) position, and a LOCAL_NED one whose velocity is in FLU (21)
        conns[0].sendall(_odometry(1_000_000, 20, 12, yaw90) + _odometry(1_010_000, 1, 21, yaw90) + _heartbeat(12))
        with pytest.raises(LinkError, match=r"no usable ODOMETRY: rejected 1 wrong child frame, 1 wrong frame; "
                                            r"rangedock needs frame_id MAV_FRAME_LOCAL_NED \(1\)"):
            link.next_sample(1.0, timeout=0.5)
        assert link.odometry_rejections == {"wrong frame": 1, "wrong child frame": 1}
        # PX4's: position in LOCAL_NED, velocity in BODY_FRD: 1 m/s forward, heading east, is east
        conns[0].sendall(_odometry(1_020_000, 1, 12, yaw90))
        s = link.next_sample(1.0, timeout=2.0)
        assert s.position[0] == pytest.approx(2.0)
        np.testing.assert_allclose(s.velocity, [0.0, 1.0, 0.0], atol=1e-6)
        link.close()


def test_no_odometry_at_all_is_said_plainly() -> None:
    with _peer(_heartbeat()) as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0, odometry="odometry")
        with pytest.raises(LinkError, match="no ODOMETRY message arrived"):
            link.next_sample(0.0, timeout=0.3)
        link.close()


# -- connection strings ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("tcp:127.0.0.1:5760", Connection("tcp", host="127.0.0.1", port=5760)),
        ("tcpin:0.0.0.0:5760", Connection("tcpin", host="0.0.0.0", port=5760)),
        ("udpin:0.0.0.0:14550", Connection("udpin", host="0.0.0.0", port=14550)),
        ("udp:0.0.0.0:14550", Connection("udpin", host="0.0.0.0", port=14550)),
        ("udpout:192.168.1.10:14555", Connection("udpout", host="192.168.1.10", port=14555)),
        ("/dev/ttyACM0,921600", Connection("serial", device="/dev/ttyACM0", baud=921600)),
        ("COM3,57600", Connection("serial", device="COM3", baud=57600)),
    ],
)
def test_connection_strings_that_are_accepted(text: str, want: Connection) -> None:
    assert parse_connection(text, check_device=False) == want


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("bogus:xyz", "unknown kind 'bogus'"),
        ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
        ("tcp::5760", "expected tcp:HOST:PORT"),
        ("udpout:10.0.0.1:99999", "the port must be a number in 1-65535"),
        ("tcp:127.0.0.1:http", "the port must be a number in 1-65535"),
        ("/dev/ttyACM0,fast", "baud rate after the comma must be a positive integer"),
        ("/dev/ttyACM0,0", "baud rate after the comma must be a positive integer"),
        ("localhost", "not a device path"),
        ("", "connection string"),
    ],
)
def test_connection_strings_that_are_refused_say_why(text: str, words: str) -> None:
    with pytest.raises(ParameterError, match=None) as info:
        parse_connection(text, check_device=False)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_a_serial_device_that_is_not_there_is_refused_before_opening() -> None:
    with pytest.raises(ParameterError, match="serial device /dev/ttyNOSUCH7 does not exist"):
        MavlinkLink("/dev/ttyNOSUCH7,921600", connect_timeout=0.2)


def test_a_refused_tcp_connection_prints_nothing_on_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    # pymavlink prints "[Errno 111] Connection refused sleeping" on stdout as it retries: our stdout
    # may be the JSON of the flight
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    srv.close()  # nothing listens there now
    t0 = time.monotonic()
    with pytest.raises(LinkError, match="cannot connect"):
        MavlinkLink(f"tcp:127.0.0.1:{port}", connect_timeout=1.5)
    assert time.monotonic() - t0 < 4.0  # our timeout, not pymavlink's retries' seconds on top
    out, _ = capfd.readouterr()
    assert out == ""


def test_a_vehicle_that_hangs_up_is_a_link_error_and_nothing_on_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    # pymavlink prints "EOF on TCP socket" / "Connection reset or closed by peer" on stdout as it goes
    with _peer(_heartbeat()) as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=1.0)
        conns[0].close()
        with pytest.raises(LinkError, match="failed|no heartbeat|closed"):
            link.next_sample(0.0, timeout=2.0)
        link.close()
    assert capfd.readouterr().out == ""


# -- what rangedock sends PX4 as a range ------------------------------------------------------------
def test_a_range_sent_to_px4_says_its_covariance_is_unknown() -> None:
    from rangedock.vehicle.px4 import Px4

    with _peer(_heartbeat(12)) as (url, conns, received):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0)
        Px4(link).send_range(12.34, sensor_id=7)
        time.sleep(0.3)
        link.close()
    msgs = [m for m in mav2.MAVLink(None).parse_buffer(b"".join(received)) or [] if m.get_type() == "DISTANCE_SENSOR"]
    assert len(msgs) == 1
    m = msgs[0]
    assert m.covariance == 255 and m.current_distance == 1234 and m.signal_quality == 100
    assert m.orientation != 25  # never downward: EKF2 would fuse it as its height


def test_short_console_pieces_before_the_first_timed_message_are_console_text() -> None:
    # the banner's "0 " came between SITL's very first frames, before any message carried a vehicle
    # time (seen in 6 of 40 benchmark flights as 6 "bad" bytes); the same piece later is corruption
    pos = _frame(AUTOPILOT.local_position_ned_encode(1000, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0))
    with _peer(b"0 " + _heartbeat() + b"0 " + pos) as (url, conns, _):
        link = MavlinkLink(url, connect_timeout=5.0, heartbeat_timeout=5.0)
        _settle(link)
        assert link.stats.bad_bytes == 0 and link.stats.console_bytes == 4
        conns[0].sendall(b"\x00\x81" + pos)  # binary, after the time is known: corruption
        _settle(link)
        assert link.stats.bad_bytes == 2
        link.close()
