"""The FAULT state with hysteresis: enter after max_rejections bad readings, leave after
recover_after good ones in a row (DockingNavigator(recover_after=N))."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rangedock as rd
from rangedock.errors import ParameterError


def _nav(**kw):
    return rd.DockingNavigator(rd.load_scenario("fig2d").params, max_rejections=5, **kw)


def test_fault_latches_without_recover_after():
    nav = _nav()
    nav.start(20.0)
    for _ in range(5):
        nav.step(math.nan, np.zeros(2))
    assert nav.status is rd.NavigatorStatus.FAULT
    for _ in range(100):
        nav.step(20.0, np.zeros(2))
    assert nav.status is rd.NavigatorStatus.FAULT


def test_fault_clears_after_n_consecutive_good_readings():
    nav = _nav(recover_after=3)
    nav.start(20.0)
    for _ in range(5):
        nav.step(math.nan, np.zeros(2))
    assert nav.status is rd.NavigatorStatus.FAULT
    nav.step(20.0, np.zeros(2))
    nav.step(20.0, np.zeros(2))
    nav.step(math.nan, np.zeros(2))  # a bad reading restarts the count
    nav.step(20.0, np.zeros(2))
    nav.step(20.0, np.zeros(2))
    assert nav.status is rd.NavigatorStatus.FAULT
    nav.step(20.0, np.zeros(2))
    assert nav.status is rd.NavigatorStatus.RUNNING


@settings(max_examples=100, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=200))
def test_status_never_flaps(good):
    """Between leaving and re-entering FAULT there are always >= 1 bad readings, and every stay
    outside FAULT after a fault began with recover_after good readings in a row."""
    nav = _nav(recover_after=4)
    nav.start(20.0)
    run = 0
    prev = nav.status
    for g in good:
        nav.step(20.0 if g else math.nan, np.zeros(2))
        run = run + 1 if g else 0
        if prev is rd.NavigatorStatus.FAULT and nav.status is rd.NavigatorStatus.RUNNING:
            assert run >= 4
        if prev is not rd.NavigatorStatus.FAULT and nav.status is rd.NavigatorStatus.FAULT:
            assert nav.consecutive_rejections >= 5
        prev = nav.status


def test_recover_after_must_be_positive():
    with pytest.raises(ParameterError, match="recover_after"):
        _nav(recover_after=0)
