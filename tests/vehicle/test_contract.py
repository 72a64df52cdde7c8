"""The link contract on a scripted vehicle: an autopilot and the bus's range sources take any
MessageLink (no socket, no pymavlink connection), and the commands written once on the contract
(COMMAND_LONG with its acknowledgement, message intervals, the shaped velocity command) do what
they say."""

from __future__ import annotations

import math
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from rangedock.errors import LinkError, ParameterError
from rangedock.vehicle.ardupilot import ArduPilot
from rangedock.vehicle.autopilot import Autopilot
from rangedock.vehicle.contract import (
    MAX_FLYABLE_LOSS,
    MIN_LOSS_MESSAGES,
    NO_ANSWER,
    SIGNED_SILENCE,
    LinkStats,
    MessageLink,
    Sample,
    SigningRequired,
    VehicleLink,
)
from rangedock.vehicle.sources import MavlinkRange


class ScriptedLink(MessageLink):
    """A vehicle in a script: each pump advances its clock by 0.05 s and delivers what is due;
    it acknowledges a COMMAND_LONG after ``ack_after`` sends with ``result``."""

    def __init__(self, *, ack_after: int = 1, result: int = 0) -> None:
        self.heartbeat = SimpleNamespace(custom_mode=4, base_mode=128 | 1, autopilot=3, system_status=3)
        self.acks: dict[int, int] = {}
        self.statustexts = [(0.0, 6, "ready")]
        self.connection = "script"
        self.ack_after, self.result = ack_after, result
        self.commands: list[tuple[int, int, list[float]]] = []  # (command, confirmation, params)
        self.setpoints: list[tuple[list[float], float | None, list[float] | None]] = []
        self.listeners: list[Callable[[Any], None]] = []
        self._t = 100.0

    @property
    def vehicle_time(self) -> float:
        return self._t

    def next_sample(self, not_before: float, *, timeout: float = 10.0) -> Sample:
        self._t = max(self._t, not_before)
        return Sample(self._t, np.zeros(3), np.zeros(3))

    def heartbeat_age(self) -> float:
        return 0.0

    @property
    def stats(self) -> LinkStats:
        return LinkStats(0, 0, 0, len(self.setpoints))

    def pump(self, timeout: float = 0.0, until: Callable[[], bool] | None = None, *, budget: float = 0.25) -> int:
        self._t += 0.05
        return 0

    def send(self, write: Callable[[Any], None]) -> None:
        link = self

        class Mav:
            def command_long_send(self, system: int, component: int, command: int, confirmation: int,
                                  *params: float) -> None:
                link.commands.append((command, confirmation, list(params)))
                if len([c for c in link.commands if c[0] == command]) >= link.ack_after:
                    link.acks[command] = link.result

        write(Mav())

    def send_setpoint(self, velocity_ned: Any, *, altitude: float | None = None,
                      acceleration: Any = None) -> None:
        self.setpoints.append((list(velocity_ned), altitude, None if acceleration is None else list(acceleration)))

    def add_listener(self, callback: Callable[[Any], None]) -> None:
        self.listeners.append(callback)

    def remove_listener(self, callback: Callable[[Any], None]) -> None:
        if callback in self.listeners:
            self.listeners.remove(callback)


def test_an_autopilot_takes_any_message_link_and_refuses_what_is_not_one() -> None:
    link = ScriptedLink()
    ap = ArduPilot(link)
    assert ap.mode_name() == "GUIDED" and ap.commanding_allowed()
    with pytest.raises(TypeError, match="needs a MessageLink"):
        ArduPilot(SimpleNamespace(heartbeat=link.heartbeat))  # type: ignore[arg-type]
    # a range source on the bus listens through the contract, and stops when closed
    src = MavlinkRange(link, 7)
    assert len(link.listeners) == 1
    src.close()
    assert link.listeners == []


def test_command_long_waits_for_its_acknowledgement_on_the_vehicles_clock() -> None:
    link = ScriptedLink(ack_after=2, result=4)
    assert link.command_long(400, 1.0) == 4  # acknowledged on the second send
    assert [c[1] for c in link.commands] == [0, 1]  # the confirmation counts the sends
    assert link.commands[0][2] == [1.0, 0, 0, 0, 0, 0, 0]
    silent = ScriptedLink(ack_after=99)
    t0 = silent.vehicle_time
    assert silent.command_long(400, timeout=6.0, resend=2.0) == NO_ANSWER == -1  # never an acceptance (0)
    assert [c[1] for c in silent.commands] == [0, 1, 2]
    assert silent.vehicle_time - t0 == pytest.approx(6.0, abs=0.2)  # resent each 2 s of vehicle time, for 6
    # as long as the step's timeout allows: 10 vehicle s by default, a send each second
    assert ScriptedLink(ack_after=99).command_long(400) == NO_ANSWER
    late = ScriptedLink(ack_after=9, result=0)
    assert late.command_long(400) == 0 and [c[1] for c in late.commands] == list(range(9))


def test_in_progress_waits_without_resending_and_a_signing_vehicle_is_named() -> None:
    link = ScriptedLink(ack_after=1, result=5)  # MAV_RESULT_IN_PROGRESS, then (below) the final answer
    pumps = [0]
    base_pump = link.pump

    def pump(*a: Any, **k: Any) -> int:
        pumps[0] += 1
        if pumps[0] == 30:
            link.acks[400] = 0
        return base_pump(*a, **k)

    link.pump = pump  # type: ignore[method-assign]
    assert link.command_long(400) == 0
    assert len(link.commands) == 1  # 1.5 vehicle s in progress: not sent again
    signer = ScriptedLink(ack_after=99)
    signer.vehicle_signs = True  # type: ignore[attr-defined]
    with pytest.raises(SigningRequired, match="--signing-key FILE") as info:
        signer.command_long(511, 32, 20000.0)
    assert isinstance(info.value, LinkError) and len(signer.commands) == SIGNED_SILENCE
    assert signer.vehicle_time - 100.0 < 3.0  # named after two unanswered sends, not the step's 10 s
    signer.signing = True  # type: ignore[attr-defined]
    assert signer.command_long(511, 32, 20000.0, timeout=2.0) == NO_ANSWER  # signing: a plain no answer


    link = ScriptedLink()
    link.request_interval(32, 50.0)
    link.request_interval(30, 0.0)
    assert [c[2][:2] for c in link.commands] == [[32.0, 20000.0], [30.0, -1.0]]  # interval in us, -1: off


def test_a_link_too_poor_to_fly_is_one_line_and_a_fair_one_flies() -> None:
    link = ScriptedLink()
    link.check_flyable()  # a link that measures nothing: nothing to judge
    quality = {"loss": 0.62, "messages_expected": 1200, "messages_lost": 744}
    link.link_quality = lambda: quality  # type: ignore[method-assign]
    with pytest.raises(LinkError, match=r"too poor to fly: it loses 62 % of the vehicle's messages \(744 of 1200, "
                       r"from their sequence numbers; above 50 %") as info:
        link.check_flyable()
    assert "\n" not in str(info.value)
    for fair in ({"loss": 0.3, "messages_expected": 1200, "messages_lost": 360},
                 {"loss": 0.9, "messages_expected": MIN_LOSS_MESSAGES - 1, "messages_lost": 179}):  # too few to judge
        quality = fair
        link.check_flyable()
    assert MAX_FLYABLE_LOSS == 0.5


def test_the_velocity_command_goes_through_the_shaper_and_refuses_non_finite_values() -> None:
    link = ScriptedLink()
    link.send_velocity((1.0, -0.5, 0.0))
    assert link.setpoints == [([1.0, -0.5, 0.0], None, None)]
    link.setpoint_shaper = lambda v: (v * 0.5, -3.0, np.array([0.1, 0.2]))
    link.send_velocity((1.0, -0.5, 0.0))
    assert link.setpoints[-1] == ([0.5, -0.25, 0.0], -3.0, [0.1, 0.2])
    for bad in ((math.nan, 0.0, 0.0), (1.0, 2.0)):
        with pytest.raises(ParameterError, match="3 finite numbers"):
            link.send_velocity(bad)
    assert len(link.setpoints) == 2


def test_waits_run_on_the_vehicles_clock_and_name_what_the_vehicle_said() -> None:
    link = ScriptedLink()
    ap = ArduPilot(link)
    t0 = link.vehicle_time
    link.wait_vehicle_time(1.0)
    assert 1.0 <= link.vehicle_time - t0 <= 1.1 + 1e-6  # one pump before it starts counting
    calls: list[float] = []
    with pytest.raises(LinkError, match=r"arming: not done after 2\.\d s of vehicle time \(vehicle said: ready\)"):
        ap.wait_for(lambda: False, 2.0, "arming", every=lambda: calls.append(link.vehicle_time), every_s=0.5)
    assert len(calls) == pytest.approx(5, abs=1)  # once per 0.5 vehicle s over 2 s
    assert np.all(np.diff(calls) >= 0.5 - 1e-9)


class _Recording(ArduPilot):
    """ArduPilot's sequence recorded, not flown."""

    def __init__(self, link: MessageLink) -> None:
        super().__init__(link)
        self.calls: list[tuple[str, Any]] = []

    def prepare(self, *, origin: tuple[float, float, float] | None = None, timeout: float = 120.0) -> None:
        self.calls.append(("prepare", origin))

    def enter_command_mode(self, *, timeout: float = 10.0) -> None:
        self.calls.append(("enter_command_mode", None))

    def arm(self, *, timeout: float = 90.0) -> None:
        self.calls.append(("arm", None))

    def takeoff(self, height: float, *, timeout: float = 60.0) -> None:
        self.calls.append(("takeoff", height))


def test_the_take_off_sequence_is_one_method_in_its_order() -> None:
    ap = _Recording(ScriptedLink())
    ap.launch(4.0, origin=(-35.0, 149.0, 584.0))
    assert ap.calls == [("prepare", (-35.0, 149.0, 584.0)), ("enter_command_mode", None), ("arm", None),
                        ("takeoff", 4.0)]
    assert isinstance(ap, Autopilot) and issubclass(MessageLink, VehicleLink)
