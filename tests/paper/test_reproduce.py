"""The reproduction: claims computed from the runs, true for the paper's static cases."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import rangedock as rd
from rangedock.paper.reproduce import (
    REPRODUCE_COMMAND,
    evaluate_claims,
    path_shape,
    relative_docking_bound,
    reproduce,
    write_reproduction,
)


@pytest.fixture(scope="module")
def rep():
    return reproduce()


def test_every_shipped_scenario_is_run(rep):
    assert list(rep.runs) == rd.list_scenarios()


def test_four_static_cases_dock(rep):
    for name in ("fig2a", "fig2b", "fig2c", "fig2d"):
        m = rep.runs[name].metrics
        assert m.docked, name
        assert m.final_distance < 1.0
        assert m.docking_time < 150.0
    assert rep.claim("static_cases_dock").holds


def test_orderings_of_section_v(rep):
    m = {n: rep.runs[n].metrics for n in ("fig2a", "fig2b", "fig2c", "fig2d")}
    shape = {n: rep.runs[n].shape for n in m}
    # larger alpha localizes faster (a vs b)
    assert m["fig2b"].localization_time < m["fig2a"].localization_time
    # larger beta docks faster, localizes slower, oscillates more (b vs c)
    assert m["fig2c"].docking_time < m["fig2b"].docking_time
    assert m["fig2c"].localization_time > m["fig2b"].localization_time
    assert shape["fig2c"].overshoot > 10 * shape["fig2b"].overshoot
    # C = 4 restores fast localization with a smooth path (c vs d)
    assert m["fig2d"].localization_time < m["fig2c"].localization_time
    assert shape["fig2d"].overshoot < shape["fig2c"].overshoot
    for key in (
        "alpha_localizes_faster", "beta_docks_faster", "beta_localizes_slower", "beta_oscillates_more",
        "c4_restores_localization", "c4_smooth_path", "c4_docks_fast", "fig2d_best",
    ):
        assert rep.claim(key).holds, key


def test_journal_claims_and_drifting_landmark(rep):
    for key in ("fig3_tracks", "journal_3d_converges", "journal_noisy_within_3m",
                "journal_relative_bound", "journal_relative_c10_bound"):
        assert rep.claim(key).holds, key
    rel = rep.runs["journal_relative"].extra
    assert rel["alpha_bar_m"] == pytest.approx(0.8)
    assert rel["max_offset_error_last_50s_m"] <= rel["alpha_bar_m"]
    assert math.isfinite(rep.runs["journal_3d_noisy"].extra["time_below_3m_s"])


def test_outside_the_proven_region_is_recorded(rep):
    outside = {n for n, r in rep.runs.items() if not r.in_proven_region}
    assert outside == {"fig2a", "fig2b", "journal_relative_c10"}
    assert any("(10)" in msg for msg in rep.runs["fig2a"].condition_messages)
    assert "boundary of (10)" in rep.claim("static_cases_dock").note
    assert "outside the proven region" in rep.claim("journal_relative_c10_bound").note
    assert rep.claim("c4_restores_localization").note == ""  # 2c and 2d are proven


def test_verdicts_are_computed_not_typed(rep):
    runs = dict(rep.runs)
    runs["fig2a"], runs["fig2b"] = (
        dataclasses.replace(rep.runs["fig2a"], metrics=rep.runs["fig2b"].metrics),
        dataclasses.replace(rep.runs["fig2b"], metrics=rep.runs["fig2a"].metrics),
    )
    swapped = {c.key: c for c in evaluate_claims(runs)}
    assert not swapped["alpha_localizes_faster"].holds
    assert swapped["alpha_localizes_faster"].evidence["2a localization time [s]"] == pytest.approx(
        rep.runs["fig2b"].metrics.localization_time
    )


def test_claims_need_their_scenarios():
    part = reproduce(["fig2c", "fig2d"])
    keys = {c.key for c in part.claims}
    assert keys == {"c4_restores_localization", "c4_smooth_path"}


def _line_trajectory(x: np.ndarray) -> rd.Trajectory:
    n = x.size
    q = np.column_stack([x, np.full(n, -3.0)])
    zeros = np.zeros((n, 2))
    return rd.Trajectory(
        t=np.arange(n) * 0.1, uav_position=q, landmark_position=zeros, relative_position=q, estimate=q,
        error=zeros, command=zeros, distance=np.linalg.norm(q, axis=1), measured_distance=np.linalg.norm(q, axis=1),
        measured_displacement=zeros, lyapunov=np.zeros(n), status=np.ones(n, dtype=np.int64),
        accepted=np.ones(n, dtype=bool), docking_radius=0.5,
    )


def test_path_shape_of_a_known_path():
    # x goes from -2 to +1.5 and back to +1: it passes the landmark by 1.5 m along x, y never
    straight = np.concatenate([np.linspace(-2.0, 1.5, 36), np.linspace(1.5, 1.0, 6)[1:]])
    shape = path_shape(_line_trajectory(straight))
    assert shape.overshoot == pytest.approx(1.5)
    assert shape.zero_crossings == 1
    assert shape.turning_angle == pytest.approx(math.pi)  # one reversal


def test_relative_docking_bound():
    assert relative_docking_bound(0.1, 5.0, 4.0) == pytest.approx(4.0 / 5.0)  # T beta <= 1: C / beta
    T, b, C = 0.1, 15.0, 3.0
    assert relative_docking_bound(T, b, C) == pytest.approx((C / b) * (1 + abs(1 - T * b)) / (2 - T * b))
    assert relative_docking_bound(T, b, C) > C / b


def test_write_reproduction_files(tmp_path):
    pytest.importorskip("matplotlib")
    part = reproduce(["fig2c", "fig2d", "journal_relative"])
    files = write_reproduction(part, tmp_path / "out")
    text = files.report.read_text()
    assert REPRODUCE_COMMAND in text.splitlines()[2]
    assert "| claim | source | our numbers | shown by our run |" in text
    assert "\\|\\|q - q_star\\|\\|" in text  # pipes escaped inside the table

    def no_nan(token):
        raise AssertionError(f"summary.json holds {token}")

    summary = json.loads(files.summary.read_text(), parse_constant=no_nan)
    assert set(summary["scenarios"]) == {"fig2c", "fig2d", "journal_relative"}
    assert [c["key"] for c in summary["claims"]] == [c.key for c in part.claims]
    assert summary["all_claims_hold"] is part.all_claims_hold
    assert summary["scenarios"]["fig2d"]["metrics"]["docking_time"] == pytest.approx(
        part.runs["fig2d"].metrics.docking_time
    )
    assert files.metrics_table.read_text().startswith("| scenario |")
    names = {p.name for p in files.figures}
    assert {"fig2_states.png", "fig2d_overview.png", "journal_relative_offset.png"} <= names
    for p in files.figures:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{p.name}" in text


def test_report_includes_the_sitl_flight_table_when_the_benchmark_wrote_it(tmp_path):
    from rangedock.paper.reproduce import FLIGHT_TABLE, flight_section

    assert flight_section(tmp_path) == []  # no flights flown: no section
    part = reproduce(["fig2d"])
    out = tmp_path / "out"
    out.mkdir()
    (out / FLIGHT_TABLE).write_text("| flight | docked |\n|---|---|\n| 1 | yes |\n")
    text = write_reproduction(part, out, figures=False).report.read_text()
    head = "## Section VI on a real autopilot: ArduCopter SITL"
    assert head in text
    assert text.index(head) > text.index("## fig2d")  # after the simulated scenarios
    assert "| 1 | yes |" in text
