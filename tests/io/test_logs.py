"""Range logs: the native format round trip, the simulate and shared-UWB layouts, malformed logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shared_data import rcv_log_path

from rangedock import load_scenario, simulate
from rangedock.errors import LogError
from rangedock.io.logs import RangeLog, detect_layout, log_from_trajectory, read_log, write_log
from rangedock.replay import replay

DATA = Path(__file__).resolve().parents[1] / "data"
LIAS = DATA / "lias" / "lias_fast_tag0_slice_ranges.csv"


def _log(kind: str = "displacement", n: int = 40, m: int = 3, seed: int = 1) -> RangeLog:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.05, 0.3, n))
    return RangeLog(
        t=t,
        range=rng.uniform(0.5, 5.0, n),
        odometry=rng.normal(0, 0.1, (n, m)),
        odometry_kind=kind,  # type: ignore[arg-type]
        anchor=rng.integers(1, 4, n),
        tag=np.zeros(n, dtype=int),
        true_position=rng.normal(0, 2, (n, m)),
        landmark_position=np.tile([1.0, -2.0, 0.5][:m], (n, 1)),
    )


def _write(tmp_path: Path, text: str, name: str = "log.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- round trip ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["displacement", "position"])
@pytest.mark.parametrize("m", [2, 3])
def test_write_read_round_trip(tmp_path: Path, kind: str, m: int) -> None:
    log = _log(kind, m=m)
    back = read_log(write_log(log, tmp_path / "log.csv"))
    assert back.layout == "rangedock"
    assert back.odometry_kind == kind
    assert back.dimension == m
    for name in ("t", "range", "odometry", "true_position", "landmark_position"):
        np.testing.assert_allclose(getattr(back, name), getattr(log, name), rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(back.anchor, log.anchor)
    np.testing.assert_array_equal(back.tag, log.tag)
    assert (tmp_path / "log.csv").read_text().startswith("# rangedock range log v1")


def test_minimal_native_log_without_ids_or_truth(tmp_path: Path) -> None:
    path = _write(tmp_path, "t_s,range_m,dx_m,dy_m\n0,5,0,0\n0.1,4.9,0.1,0\n0.2,4.8,0.1,0.0\n")
    log = read_log(path)
    assert log.anchor is None and not log.has_ground_truth
    np.testing.assert_allclose(log.positions()[-1], [0.2, 0.0])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), anchor=st.sampled_from([1, 2, 3]))
def test_select_keeps_positions_for_both_odometry_kinds(seed: int, anchor: int) -> None:
    # Selecting one anchor re-expresses the displacement between the kept rows: the kept
    # rows' positions are the full log's positions there, up to the new origin.
    disp = _log("displacement", seed=seed)
    if anchor not in disp.anchors:
        return
    mask = disp.anchor == anchor
    full = disp.positions()[mask]
    sel = disp.select(anchor=anchor)
    np.testing.assert_allclose(sel.positions(), full - full[0], atol=1e-12)
    pos = RangeLog(disp.t, disp.range, disp.positions() + 3.0, "position", anchor=disp.anchor)
    np.testing.assert_allclose(pos.select(anchor=anchor).positions(), full - full[0], atol=1e-12)


# -- simulate -> to_csv -> read_log -> replay -----------------------------------------------
@pytest.mark.parametrize("name", ["fig2d", "journal_relative"])
def test_trajectory_csv_is_a_log_and_replays_to_the_true_landmark(tmp_path: Path, name: str) -> None:
    scenario = load_scenario(name)
    traj = simulate(scenario)
    path = traj.to_csv(tmp_path / "run.csv")
    log = read_log(path)
    assert log.layout == "simulate" and detect_layout(path.read_text().splitlines()[0].split(",")) == "simulate"
    assert log.n_rows == traj.t.shape[0] and log.dimension == scenario.params.dimension
    np.testing.assert_allclose(log.range, traj.measured_distance, rtol=1e-9)
    np.testing.assert_allclose(log.positions(), traj.uav_position - traj.uav_position[0], atol=1e-7)
    np.testing.assert_allclose(log.landmark_position, traj.landmark_position)
    same = log_from_trajectory(traj)
    np.testing.assert_allclose(same.odometry, log.odometry, rtol=1e-9, atol=1e-12)

    result = replay(log)
    s = result.summary()
    assert not s.diverged and s.rejections == 0
    # Ideal sensors: the landmark is found to a centimetre by the end ...
    assert s.final_error_m < 0.01
    np.testing.assert_allclose(s.final_landmark_estimate, scenario.landmark.position(0, 0.0), atol=0.01)
    # ... and with the run's own parameters (journal_relative projects the estimate) the replay's
    # estimates are the closed-loop run's: the same estimator on the same data.
    again = replay(log, params=scenario.params)
    np.testing.assert_allclose(again.estimate, traj.estimate, atol=1e-6)


def test_planar_simulation_log_scores_the_horizontal_landmark(tmp_path: Path) -> None:
    # Section VI: 3D positions, 2D navigator. The log is 2D; ground truth keeps 3 columns.
    traj = simulate(load_scenario("section6_experiment"))
    log = read_log(traj.to_csv(tmp_path / "s6.csv"))
    assert log.dimension == 2 and log.true_position is not None and log.true_position.shape[1] == 3
    s = replay(log).summary()
    assert s.true_landmark == [0.0, 0.0]
    assert s.final_error_m < 1.0


# -- the shared UWB layout ----------------------------------------------------------------
def test_uwb_layout_reads_the_lias_slice() -> None:
    log = read_log(LIAS)
    assert log.layout == "uwb" and log.odometry_kind == "position"
    assert log.anchors == (1, 5) and log.tags == (0,) and log.dimension == 3
    one = read_log(LIAS, anchor=5)
    assert one.anchors == (5,)
    np.testing.assert_allclose(one.landmark_position, np.tile([-0.0072, -2.9652, 1.0444], (one.n_rows, 1)))
    # gt columns are kept aside for scoring, never as odometry
    assert "gt_outlier" in log.meta and log.meta["gt_outlier"].shape == (log.n_rows,)


@pytest.mark.skipif(rcv_log_path(1) is None, reason="../shared/data/uwb (RCV) is not available")
def test_uwb_layout_reads_rcv_directly() -> None:
    path = rcv_log_path(1)
    assert path is not None
    log = read_log(path, anchor=2)
    assert log.n_rows == 842
    np.testing.assert_allclose(log.landmark_position[0], [-0.7303, 0.7695, 0.554])


# -- malformed logs -----------------------------------------------------------------------
def test_empty_file(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="empty file"):
        read_log(_write(tmp_path, ""))
    with pytest.raises(LogError, match="empty file"):
        read_log(_write(tmp_path, "# only a comment\n\n"))


def test_header_without_rows(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="followed by no data rows"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n"))


def test_missing_columns_are_named(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"missing column\(s\) range_m for the rangedock layout"):
        read_log(_write(tmp_path, "t_s,dx_m,dy_m\n0,0,0\n"))
    with pytest.raises(LogError, match=r"missing column\(s\) dx_m, dy_m"):
        read_log(_write(tmp_path, "t_s,range_m\n0,1\n"))
    with pytest.raises(LogError, match=r"missing column\(s\) y_m"):
        read_log(_write(tmp_path, "t_s,range_m,x_m\n0,1,0\n"))
    with pytest.raises(LogError, match=r"missing column\(s\) anchor_id, z for the uwb layout"):
        read_log(_write(tmp_path, "t,range_m,x,y\n0,1,0,0\n"))
    with pytest.raises(LogError, match=r"missing column\(s\) measured_dy_m for the simulate layout"):
        read_log(_write(tmp_path, "t_s,measured_distance_m,measured_dx_m\n0,1,0\n"))


def test_both_odometry_forms_is_ambiguous(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="both displacement .* and position"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m,x_m,y_m\n0,1,0,0,0,0\n"))


def test_time_running_backwards_names_the_row(tmp_path: Path) -> None:
    text = "t_s,range_m,dx_m,dy_m\n0.0,5,0,0\n0.1,5,0,0\n0.05,5,0,0\n0.2,5,0,0\n"
    with pytest.raises(LogError, match=r"time runs backwards at row 3: t = 0.05 s after 0.1 s in row 2"):
        read_log(_write(tmp_path, text))


def test_not_a_number_names_row_and_column(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"row 2 \(line 3\), column range_m: 'abc' is not a number"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n0,5,0,0\n0.1,abc,0,0\n"))
    with pytest.raises(LogError, match="row 1 .* has 3 fields, the header has 4"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n0,5,0\n"))


def test_empty_range_field_is_a_dropout_not_an_error(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n0,5,0,0\n0.1,,0.1,0\n"))
    assert np.isnan(log.range[1])


def test_unknown_anchor_lists_the_known_ones(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="unknown anchor 9; the log holds anchors 1, 5"):
        read_log(LIAS, anchor=9)
    with pytest.raises(LogError, match="no anchor_id column"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n0,5,0,0\n"), anchor=1)


def test_non_integer_anchor_id(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"row 1: anchor_id = 1.5 is not an integer id"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m,anchor_id\n0,5,0,0,1.5\n"))


def test_the_documented_example_reads(tmp_path: Path) -> None:
    doc = (Path(__file__).resolve().parents[2] / "docs" / "log-format.md").read_text()
    example = doc.split("```csv\n", 1)[1].split("```", 1)[0]
    log = read_log(_write(tmp_path, example))
    assert log.layout == "rangedock" and log.anchors == (1, 2) and log.dimension == 3
    assert np.isnan(log.range[3]) and log.has_ground_truth
    one = log.select(anchor=1)
    np.testing.assert_allclose(one.displacements()[1], [0.081, 0.025, 0.001])


def test_range_log_columns_and_dataframe_match_the_file(tmp_path: Path) -> None:
    pd = pytest.importorskip("pandas")
    log = RangeLog(t=[0.0, 0.1, 0.2], range=[5.0, 4.9, 4.8], odometry=[[0, 0], [0.1, 0], [0.1, 0.05]],
                   anchor=[1, 1, 1])
    df = log.to_dataframe()
    assert list(df.columns) == ["t_s", "range_m", "dx_m", "dy_m", "anchor_id"]
    back = pd.read_csv(log.to_csv(tmp_path / "log.csv"), comment="#")
    assert list(back.columns) == list(df.columns)
    np.testing.assert_allclose(back.to_numpy(float), df.to_numpy(float))
