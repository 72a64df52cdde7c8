"""``rangedock fly`` as a new user meets it: negative coordinates without '=', connection strings
checked before connecting (serial included: pyserial is installed with the mavlink extra), the
intake flags checked, nothing of pymavlink's on stdout."""

from __future__ import annotations

import os
import socket

import pytest

from cli._run import assert_one_line_error, run_cli
from rangedock.cli import build_parser


# -- negative-leading comma lists are values ----------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "dest", "value"),
    [
        (["fly", "--connect", "tcp:127.0.0.1:5760", "--landmark-ned", "-25,15,-5"], "landmark_ned", "-25,15,-5"),
        (["fly", "--connect", "tcp:127.0.0.1:5760", "--origin", "-35.363261,149.16523,584"], "origin",
         "-35.363261,149.16523,584"),
        (["fly", "--connect", "tcp:127.0.0.1:5760", "--landmark-ned", "-.5,-1e1,-5"], "landmark_ned", "-.5,-1e1,-5"),
        (["replay", "log.ulg", "--landmark-ned", "-3,4,-5"], "landmark_ned", "-3,4,-5"),
    ],
)
def test_a_negative_leading_triple_is_an_options_value(argv: list[str], dest: str, value: str) -> None:
    args = build_parser().parse_args(argv)
    assert getattr(args, dest) == value


def test_a_negative_pair_reaches_a_typed_option() -> None:
    args = build_parser().parse_args(["replay", "log.bag", "--landmark", "-1.5,2"])
    assert tuple(args.landmark)[:2] == (-1.5, 2.0)


def test_other_options_are_unchanged(capsys: pytest.CaptureFixture[str]) -> None:
    # a lone negative number was a value already; a flag followed by a list is still an error, and an
    # unknown option is still one
    args = build_parser().parse_args(["fly", "--connect", "tcp:127.0.0.1:5760", "--max-time", "-5"])
    assert args.max_time == -5.0
    code, _, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:5760", "--airborne", "-1,2,3"], capsys)
    assert code == 2 and "unrecognized arguments: -1,2,3" in err
    code, _, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:5760", "-x"], capsys)
    assert code == 2 and "unrecognized arguments: -x" in err


def test_a_negative_landmark_is_checked_not_refused(capsys: pytest.CaptureFixture[str]) -> None:
    # validation sees the triple (and says what is wrong with it), argparse does not swallow it
    code, out, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:5760", "--landmark-ned", "-25,15"], capsys)
    assert_one_line_error(code, err)
    assert "--landmark-ned must be three" in err and "expected one argument" not in err


# -- connection strings ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("bogus:xyz", "is not a MAVLink connection string (unknown kind 'bogus'); expected tcp:HOST:PORT"),
        ("tcp:127.0.0.1:notaport", "the port must be a number in 1-65535"),
        ("udpout:127.0.0.1", "expected udpout:HOST:PORT"),
        ("/dev/ttyNOSUCH9,921600", "serial device /dev/ttyNOSUCH9 does not exist"),
        ("/dev/ttyNOSUCH9,fast", "baud rate"),
    ],
)
def test_a_bad_connection_string_is_one_line_before_connecting(url: str, words: str,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(["fly", "--connect", url, "--landmark-ned", "1,2,-5"], capsys)
    assert_one_line_error(code, err)
    assert err.startswith("rangedock fly: error: --connect: ") and words in err
    assert "invalid literal" not in err and out == ""


def test_a_bad_target_connection_string_is_named_too(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:5760", "--landmark-connect", "tcp5770"], capsys)
    assert_one_line_error(code, err)
    assert "--landmark-connect: connection 'tcp5770'" in err


def test_a_serial_port_opens_with_the_documented_install(capsys: pytest.CaptureFixture[str]) -> None:
    # a pseudo-terminal is a real tty device: pyserial opens it (no "No module named 'serial'"), sets
    # the baud rate, and no autopilot answers on it
    master, slave = os.openpty()
    try:
        device = os.ttyname(slave)
        code, out, err = run_cli(["fly", "--connect", f"{device},921600", "--landmark-ned", "1,2,-5",
                                  "--connect-timeout", "0.5"], capsys)
    finally:
        os.close(master)
        os.close(slave)
    assert_one_line_error(code, err)
    assert "no autopilot heartbeat" in err and "serial" not in err.split("heartbeat")[1]
    assert out == ""


def test_a_refused_connection_leaves_stdout_alone(capfd: pytest.CaptureFixture[str]) -> None:
    # file-descriptor capture: a print of pymavlink's would show here whatever sys.stdout is
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    srv.close()
    code, out, err = run_cli(["fly", "--connect", f"tcp:127.0.0.1:{port}", "--landmark-ned", "1,2,-5",
                              "--connect-timeout", "1.2"], capfd)
    assert_one_line_error(code, err)
    assert "cannot connect" in err and "sleeping" not in err
    assert out == ""


# -- the intake flags ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("flags", "words"),
    [
        (["--sensor-component", "0"], "--sensor-component must be in 1-255"),
        (["--sensor-component", "300"], "--sensor-component must be in 1-255"),
        (["--sensor-system", "0"], "--sensor-system must be in 1-255"),
        (["--sensor-orientation", "256"], "--sensor-orientation must be in 0-255"),
        (["--sensor-id", "-1"], "--sensor-id must be in 0-255"),
    ],
)
def test_intake_flags_are_checked_before_connecting(flags: list[str], words: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["fly", "--connect", "tcp:127.0.0.1:5760", "--range-source", "mavlink", *flags], capsys)
    assert_one_line_error(code, err)
    assert words in err


def test_intake_defaults_exclude_the_autopilots_own_rangefinder() -> None:
    args = build_parser().parse_args(["fly", "--connect", "tcp:127.0.0.1:5760", "--range-source", "mavlink"])
    # ArduCopter's rangefinder: system 1, component 1, id 0, orientation 25
    assert args.sensor_component == 191 and args.sensor_component != 1
    assert args.sensor_orientation == 100 and args.sensor_orientation != 25
    assert args.sensor_system is None  # the vehicle's own, from its heartbeat
    assert args.odometry == "local_position"
