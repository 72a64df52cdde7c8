"""DockingNavigator.step(None, phi): no new range is not a rejection (for slow range sensors)."""

from __future__ import annotations

import numpy as np

import rangedock as rd


def make(**kw):
    return rd.DockingNavigator(rd.load_scenario("fig2d").params, **kw)


def test_none_accumulates_like_a_rejection_but_counts_nothing():
    phis = [np.array([0.05, -0.02]), np.array([0.03, 0.04]), np.array([-0.01, 0.06])]
    a, b = make(), make()
    a.start(40.0)
    b.start(40.0)
    for phi in phis[:-1]:
        a.step(None, phi)
        b.step(float("nan"), phi)
    np.testing.assert_allclose(a.estimate, b.estimate, rtol=0, atol=0)
    a.step(39.9, phis[-1])
    b.step(39.9, phis[-1])
    np.testing.assert_allclose(a.estimate, b.estimate, rtol=0, atol=0)
    assert (a.rejections, b.rejections) == (0, 2)
    assert a.last.accepted


def test_many_periods_without_a_range_do_not_fault():
    nav = make(max_rejections=5)
    nav.start(None)
    assert nav.status is rd.NavigatorStatus.WAITING and nav.rejections == 0
    nav.step(30.0, np.zeros(2))
    for _ in range(20):
        u = nav.step(None, np.array([0.01, 0.0]))
    assert nav.status is rd.NavigatorStatus.RUNNING and nav.consecutive_rejections == 0
    assert np.linalg.norm(u) <= 0.75 and np.all(np.isfinite(u))
    np.testing.assert_allclose(nav.estimate - nav.estimator.estimate, [0.2, 0.0], atol=1e-12)
