"""Every way a flight ends is a hover where rangedock may still command (issue: trust no reading).

On a scripted vehicle (hovering in GUIDED, ArduPilot's own hold logic): SIGTERM and SIGHUP end
the loop as Ctrl-C does, a send that fails twice and any other error inside the loop end in
the hold with the reason in the result; the CLI refuses unsafe scenarios before connecting.
The same endings on the real ArduCopter SITL are in test_sitl_flights.py.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from vehicle.test_link import _ScriptedLink

import rangedock as rd
from rangedock.cli import main
from rangedock.errors import LinkError
from rangedock.io.logs import read_log
from rangedock.vehicle.ardupilot import ArduPilot
from rangedock.vehicle.fly import fly
from rangedock.vehicle.sources import RangeReading, SimRange

PARAMS = rd.load_scenario("section6_experiment").params
ZERO = [0.0, 0.0, 0.0]


def _ardupilot(link: _ScriptedLink) -> ArduPilot:
    ap = object.__new__(ArduPilot)  # ArduPilot's own logic on the scripted link
    ap.link = link  # type: ignore[assignment]
    return ap


def _fly(link: _ScriptedLink, source: Any = None, **kw: Any) -> Any:
    return fly(link, _ardupilot(link), PARAMS, source or SimRange((20.0, 5.0, -5.0)), takeoff=None, **kw)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_end_the_loop_in_the_hold(sig: signal.Signals, code: int) -> None:
    link = _ScriptedLink(switch_at=10**9)
    before = signal.getsignal(sig)

    def send_signal(k: int, s: Any) -> bool:
        if k == 5:
            os.kill(os.getpid(), sig)
        return False

    result = _fly(link, stop=send_signal)
    assert result.stop_reason == "interrupted" and result.signal == sig.name and result.exit_code == code
    assert link.sent[-ArduPilot.HOLD_COMMANDS:] == [(4, ZERO)] * ArduPilot.HOLD_COMMANDS
    assert sig.name in result.message
    assert signal.getsignal(sig) is before  # the flight's handler is gone again


class _FailingLink(_ScriptedLink):
    """Sends fail from send ``fail_from`` on, ``times`` times in a row (then work again)."""

    def __init__(self, fail_from: int, times: int) -> None:
        super().__init__(switch_at=10**9)
        self.fail_from, self.times, self.sends, self.failed = fail_from, times, 0, 0

    def send_velocity(self, velocity_ned: object) -> None:
        self.sends += 1
        if self.sends >= self.fail_from and self.failed < self.times:
            self.failed += 1
            raise LinkError("send failed: [Errno 32] Broken pipe")
        super().send_velocity(velocity_ned)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_while_a_command_is_sent_waits_until_its_period_is_logged(
        sig: signal.Signals, code: int, tmp_path: Path) -> None:
    """Sent, counted and logged whole: a signal that lands inside the send of period 5 (after the
    command left) ends the flight once that period's row is written, as the SITL flight's log is
    checked ("a row a period, flushed to the last"); it once had a period counted and no row."""

    class SignalledLink(_ScriptedLink):
        def send_velocity(self, velocity_ned: object) -> None:
            super().send_velocity(velocity_ned)
            if len(self.sent) == 6:  # the sixth period's command has left
                os.kill(os.getpid(), sig)

    link = SignalledLink(switch_at=10**9)
    log = tmp_path / "flight.csv"
    result = _fly(link, log=log)
    assert result.stop_reason == "interrupted" and result.exit_code == code
    assert result.periods == 6 and result.commands_sent == 6 + ArduPilot.HOLD_COMMANDS
    logged = read_log(log)
    assert logged.t.shape[0] == result.periods  # the period whose send the signal hit is in the log
    assert link.sent[-ArduPilot.HOLD_COMMANDS:] == [(4, ZERO)] * ArduPilot.HOLD_COMMANDS


def test_a_send_that_fails_once_is_retried_and_the_flight_goes_on() -> None:
    link = _FailingLink(fail_from=5, times=1)
    result = _fly(link, stop=lambda k, s: k >= 20)
    assert link.failed == 1 and result.stop_reason == "interrupted" and result.periods >= 20


def test_a_send_that_fails_twice_ends_in_the_hold_with_the_reason() -> None:
    link = _FailingLink(fail_from=5, times=2)
    result = _fly(link)
    assert result.stop_reason == "link error" and result.exit_code == 1
    assert "Broken pipe" in result.message and "hovering" in result.message
    assert link.sent[-1] == (4, ZERO) and result.periods == 4


class _BrokenSource(SimRange):
    """A range source with a bug: it raises on its ``at``-th reading."""

    def __init__(self, at: int) -> None:
        super().__init__((20.0, 5.0, -5.0))
        self.at = at

    def read(self, sample: Any, k: int) -> RangeReading:
        if k == self.at:
            raise ZeroDivisionError("float division by zero")
        return super().read(sample, k)


def test_an_error_inside_the_loop_ends_in_the_hold_and_says_what_it_was(tmp_path: Path) -> None:
    link = _ScriptedLink(switch_at=10**9)
    log = tmp_path / "flight.csv"
    result = _fly(link, _BrokenSource(7), log=log)
    assert result.stop_reason == "error" and result.exit_code == 3
    assert result.message.startswith("ZeroDivisionError: float division by zero") and "hovering" in result.message
    assert link.sent[-ArduPilot.HOLD_COMMANDS:] == [(4, ZERO)] * ArduPilot.HOLD_COMMANDS
    rows = read_log(log)
    assert rows.t.shape[0] == 7  # flushed up to the last period flown


def test_the_result_and_the_log_name_the_estimator_and_the_gate(tmp_path: Path) -> None:
    link = _ScriptedLink(switch_at=10**9)
    log = tmp_path / "flight.csv"
    result = _fly(link, estimator="recommended", log=log, stop=lambda k, s: k >= 10)
    assert result.estimator == "recommended" and result.gate["range_noise"] == 0.1
    d = result.to_dict()
    assert d["estimator"] == "recommended" and "rejection_counts" in d and d["signal"] is None
    head = log.read_text().splitlines()[:2]
    assert head[1].startswith("# estimator recommended; physics gate range_noise 0.1")
    result = _fly(_ScriptedLink(switch_at=10**9), gate=None, stop=lambda k, s: k >= 3)
    assert result.gate is None and result.estimator == "paper"


def test_every_period_is_one_pass_of_the_loop_the_first_included(tmp_path: Path) -> None:
    """The first period (the navigator's start) is the loop's first pass: it is asked ``stop(0, .)``,
    reported to ``progress``, logged, and commanded, as every later one."""
    link = _ScriptedLink(switch_at=10**9)
    asked: list[int] = []
    shown: list[tuple[float, str]] = []
    log = tmp_path / "flight.csv"

    def stop(k: int, s: Any) -> bool:
        asked.append(k)
        return k >= 6

    result = _fly(link, stop=stop, progress=lambda t, d, status: shown.append((t, status)), log=log)
    assert asked == [0, 1, 2, 3, 4, 5, 6]
    assert result.periods == 6 and len(shown) == 6 and shown[0][0] == 0.0
    np.testing.assert_allclose([t for t, _ in shown], np.arange(6) * PARAMS.period, atol=1e-9)
    assert read_log(log).t.shape[0] == 6
    assert len(link.sent) == 6 + ArduPilot.HOLD_COMMANDS  # one command a period, then the hold
    # the navigator started on the first period's range (RUNNING from then on), stepped on the rest
    assert shown[0][1] == "RUNNING" and result.missed_periods == 0


def _no_connection_attempt(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``rangedock fly`` against a listening socket; assert exit 2 and that nothing connected."""
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        port = server.getsockname()[1]
        code = main(["fly", "--connect", f"tcp:127.0.0.1:{port}", *args])
        # no wait: a connect on loopback is in the accept queue before connect() returns, and
        # main has returned
        readable, _, _ = select.select([server], [], [], 0)
    err = capsys.readouterr().err
    assert code == 2 and not readable, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_fly_refuses_a_terminal_distance_below_the_safety_minimum_before_connecting(
        capsys: pytest.CaptureFixture[str]) -> None:
    line = _no_connection_attempt(["--scenario", "fig2d", "--landmark-ned=10,5,-5"], capsys)
    assert "terminal distance 0 m is not above the safety minimum" in line
    line = _no_connection_attempt(["--landmark-ned=10,5,-5", "--vehicle-radius", "2", "--no-speed-tracking"], capsys)
    assert "terminal distance 1.5 m is not above the safety minimum 2.34 m" in line
    # speed tracking (the default) may send up to 2 U: the braking is judged from there
    line = _no_connection_attempt(["--landmark-ned=10,5,-5", "--vehicle-radius", "2"], capsys)
    assert "terminal distance 1.5 m is not above the safety minimum 2.75 m" in line


def test_fly_refuses_unproven_gains_unless_allowed(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    line = _no_connection_attempt(["--scenario", "fig2a", "--landmark-ned=10,5,-5"], capsys)
    assert "(9)-(10)" in line and "--allow-unproven" in line
    # allowed, the terminal distance is still judged (fig2a has d_eps = 0)
    line = _no_connection_attempt(["--scenario", "fig2a", "--allow-unproven", "--landmark-ned=10,5,-5"], capsys)
    assert "(9)-(10)" not in line and "terminal distance 0 m" in line


def test_fly_offers_every_online_estimator(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly", "--connect", "tcp:127.0.0.1:1", "--estimator", "nope"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for name in rd.estimators.available():
        assert name in err


def test_the_json_of_an_error_says_error_and_the_message(tmp_path: Path) -> None:
    link = _ScriptedLink(switch_at=10**9)
    result = _fly(link, _BrokenSource(3))
    d = json.loads(json.dumps(rd._jsonutil.jsonable(result.to_dict())))
    assert d["stop_reason"] == "error" and "ZeroDivisionError" in d["message"]
    assert np.isfinite(d["vehicle_time_s"])


class _SignalDuringHold(_ScriptedLink):
    """Ctrl-C again, and a supervisor's SIGTERM, while the hold's zeros go out."""

    def send_velocity(self, velocity_ned: object) -> None:
        super().send_velocity(velocity_ned)
        if not any(np.asarray(velocity_ned, dtype=float)):
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)


def test_signals_during_the_hold_do_not_cut_it_short() -> None:
    link = _SignalDuringHold(switch_at=10**9)
    result = _fly(link, stop=lambda k, s: k >= 5)
    assert result.stop_reason == "interrupted" and result.exit_code == 130
    assert link.sent[-ArduPilot.HOLD_COMMANDS:] == [(4, ZERO)] * ArduPilot.HOLD_COMMANDS


def test_sigterm_while_connecting_exits_143(capsys: pytest.CaptureFixture[str]) -> None:
    import threading

    with socket.socket() as server:  # accepts, never says a word: fly waits for the heartbeat
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM)).start()
        code = main(["fly", "--connect", f"tcp:127.0.0.1:{server.getsockname()[1]}", "--landmark-ned=10,5,-5",
                     "--connect-timeout", "20"])
    err = capsys.readouterr().err
    assert code == 143, err
    assert ("SIGTERM" in err or "terminated" in err) and "Ctrl-C" not in err
