"""The navigator's two collaborators on their own: the status supervisor (WAITING, RUNNING, DOCKED,
FAULT and why) and the anchor (the last accepted range, the displacement since, the gate's chain of
refused readings). The navigator's own tests hold the whole together."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rangedock import DockingNavigator, NavigatorStatus, load_scenario
from rangedock.gate import RangeGate
from rangedock.navigator import _Anchor, _Supervisor, timeout_periods

WAITING, RUNNING, DOCKED, FAULT = (NavigatorStatus.WAITING, NavigatorStatus.RUNNING, NavigatorStatus.DOCKED,
                                   NavigatorStatus.FAULT)


def _supervisor(max_rejections: int = 3, recover_after: int | None = None, timeout: float = math.inf) -> _Supervisor:
    sup = _Supervisor(max_rejections, recover_after, terminal_distance=1.5, period=0.1)
    sup.range_timeout, sup.timeout_periods = timeout, timeout_periods(timeout, 0.1)
    return sup


def test_waiting_running_docked() -> None:
    sup = _supervisor()
    assert sup.status is WAITING
    sup.accepted(1.0, may_dock=False)  # inside d_eps, but it may not dock (a lone first reading)
    assert sup.status is RUNNING
    sup.accepted(2.0, may_dock=True)
    assert sup.status is RUNNING
    sup.accepted(1.4, may_dock=True)
    assert sup.status is DOCKED
    for _ in range(10):  # docked is final: rejections change nothing
        sup.rejected("bad")
    assert sup.status is DOCKED and sup.reason == ""


def test_fault_after_rejections_in_a_row_keeps_the_first_reason() -> None:
    sup = _supervisor(max_rejections=3)
    sup.accepted(5.0, may_dock=True)
    sup.rejected("one")
    sup.rejected("two")
    sup.accepted(5.0, may_dock=True)  # the row starts again
    sup.rejected("three")
    sup.rejected("four")
    assert sup.status is RUNNING and sup.consecutive == 2
    sup.rejected("five")
    assert sup.status is FAULT and sup.reason == "3 consecutive rejected readings (last: five)"
    sup.rejected("six")
    assert sup.reason.endswith("(last: five)") and sup.consecutive == 4


def test_recover_after_is_a_hysteresis() -> None:
    sup = _supervisor(max_rejections=2, recover_after=3)
    sup.accepted(5.0, may_dock=True)
    sup.rejected("a")
    sup.rejected("b")
    assert sup.status is FAULT
    sup.accepted(5.0, may_dock=True)
    sup.accepted(5.0, may_dock=True)
    sup.rejected("c")  # one bad reading between good ones: the count starts again
    sup.accepted(5.0, may_dock=True)
    sup.accepted(1.0, may_dock=True)  # inside d_eps while in FAULT: no docking from FAULT
    assert sup.status is FAULT and sup.good_in_fault == 2
    sup.accepted(5.0, may_dock=True)
    assert sup.status is RUNNING and sup.reason == "" and sup.good_in_fault == 0


def test_range_timeout_only_while_running() -> None:
    sup = _supervisor(max_rejections=100, timeout=0.5)
    assert sup.timeout_periods == 5
    sup.without_range = 10
    sup.check_timeout()
    assert sup.status is WAITING  # no range yet: it already commands zero
    sup.accepted(5.0, may_dock=True)
    assert sup.without_range == 0
    sup.without_range = 4
    sup.rejected("x")  # a rejection also looks at the clock
    assert sup.status is RUNNING
    sup.without_range = 5
    sup.check_timeout()
    assert sup.status is FAULT
    assert sup.reason == "range timeout: no accepted range for 0.5 s (5 periods; range_timeout = 0.5 s)"


@pytest.mark.parametrize("has_range", [True, False])
def test_recover_is_the_operators(has_range: bool) -> None:
    sup = _supervisor(max_rejections=1)
    sup.accepted(5.0, may_dock=True)
    sup.rejected("x")
    sup.without_range = 7
    assert sup.status is FAULT
    sup.recover(has_range)
    assert sup.status is (RUNNING if has_range else WAITING)
    assert (sup.consecutive, sup.good_in_fault, sup.without_range, sup.reason) == (0, 0, 0, "")
    sup.recover(has_range)  # outside FAULT: nothing to do
    assert sup.status is (RUNNING if has_range else WAITING)


def test_a_command_that_is_not_finite_faults() -> None:
    sup = _supervisor()
    sup.accepted(5.0, may_dock=True)
    sup.fault("non-finite command")
    assert sup.status is FAULT and sup.reason == "non-finite command"


ZEROS = np.zeros(2)
GATE = RangeGate()


def _anchor(d: float = 10.0, pending: bool = False) -> _Anchor:
    a = _Anchor(0.1, 2, ZEROS)
    a.accepted(d, 1.0)
    a.pending = pending
    return a


def test_the_displacement_since_the_anchor_and_an_unknown_move() -> None:
    a = _anchor()
    assert a.paired and a.accumulated is ZEROS and a.steps == 0
    a.moved(np.array([0.1, 0.0]))
    a.moved(np.array([0.0, 0.2]))
    np.testing.assert_array_equal(a.accumulated, [0.1, 0.2])
    assert a.steps == 2 and ZEROS.tolist() == [0.0, 0.0]  # never written in place
    assert a.judge(GATE, 30.0, 1.0) is not None and a.candidate is not None
    a.lost(np.array([0.05, 0.0]))  # dead-reckoned: the pair and the chain are broken
    np.testing.assert_allclose(a.accumulated, [0.15, 0.2], rtol=0, atol=1e-15)
    assert not a.paired and a.candidate is None and a.distance == 10.0


def test_a_reading_within_the_band_agrees() -> None:
    a = _anchor()
    a.moved(np.array([0.3, 0.4]))  # 0.5 m travelled in one period
    band = GATE.band(0.5, 1, 0.1, 2)
    assert a.judge(GATE, 10.0 + band * 0.999, 1.0) is None
    a.candidate = [1.0, ZEROS, 0, 0, 1.0]
    assert a.judge(GATE, 10.0 - band * 0.999, 1.0) is None and a.candidate is None  # agreeing forgets the chain
    # the noise gain of the reading (or of the anchor, the larger) widens the band
    wide = GATE.band(0.5, 1, 0.1, 2, noise_gain=3.0)
    reason = a.judge(GATE, 10.0 + band * 1.01, 1.0)
    assert isinstance(reason, str) and reason.startswith("ruled out by the physics gate: |")
    a.candidate = None
    assert a.judge(GATE, 10.0 + min(band * 1.01, wide * 0.99), 3.0) is None


def test_readings_that_agree_outvote_the_anchor() -> None:
    a = _anchor(10.0)
    step = np.array([0.1, 0.0])
    refused = []
    for k, d in enumerate((20.0, 20.05, 20.1)):
        if k:
            a.moved(step)
        refused.append(a.judge(GATE, d, 1.0))
    assert isinstance(refused[0], str) and isinstance(refused[1], str)  # confirm = 3: two are not enough
    assert a.candidate is None
    shift = refused[2]
    assert isinstance(shift, np.ndarray)
    # the second refused reading is the anchor now, paired with the third; the estimate moves by
    # the displacement between the old anchor and it (one period of 0.1 m)
    assert a.distance == 20.05 and a.steps == 1 and a.pending
    np.testing.assert_allclose(a.accumulated, step, rtol=0, atol=0)
    np.testing.assert_allclose(shift, step, rtol=0, atol=1e-15)


def test_a_pending_anchor_is_outvoted_by_two() -> None:
    a = _anchor(10.0, pending=True)
    assert isinstance(a.judge(GATE, 20.0, 2.0), str)
    a.moved(np.array([0.1, 0.0]))
    shift = a.judge(GATE, 20.02, 1.0)
    assert isinstance(shift, np.ndarray) and a.distance == 20.0 and a.gain == 2.0  # the candidate's gain
    # the refused reading came before any move: the estimate stays, the new pair spans the move
    np.testing.assert_array_equal(shift, [0.0, 0.0])
    np.testing.assert_array_equal(a.accumulated, [0.1, 0.0])
    assert a.steps == 1


def test_a_navigator_reports_its_parts() -> None:
    params = load_scenario("fig2d").params
    nav = DockingNavigator(params, max_rejections=7, recover_after=2, range_timeout=3.0)
    assert (nav.max_rejections, nav.recover_after, nav.range_timeout) == (7, 2, 3.0)
    nav.range_timeout = math.inf
    assert nav.range_timeout == math.inf
    nav.start(10.0)
    nav.step(-1.0, np.zeros(2))
    assert nav.rejections == 1 and nav.rejection_counts["floor"] == 1 and nav.consecutive_rejections == 1
    assert nav.last.reason == "invalid distance -1.0: at or below the sensor's floor (0 m)"
    assert nav.anchor_replacements == 0 and nav.status is RUNNING and nav.fault_reason == ""
    with pytest.raises(AttributeError):
        nav.max_rejections = 3  # type: ignore[misc]
