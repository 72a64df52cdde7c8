"""Flight campaigns without a flight: the campaign file's validation, conditions that depend only
on (seed, i), the folder rule (resume into the same campaign, never into another's), the rows'
round trip and the summary's counts (tests/analysis/test_campaign_sitl.py flies them)."""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rangedock.analysis.campaign import (
    FLIGHT_COLUMNS,
    _append,
    _prepare,
    campaign_from_dict,
    conditions,
    list_campaigns,
    load_campaign,
    read_rows,
)
from rangedock.analysis.campaign_report import report_text, summarize
from rangedock.errors import OutputError, ParameterError, ScenarioError

BASE = {"stack": "ardupilot", "scenario": "section6_uwb", "landmark": {"distance_m": [20.0, 40.0]}}


def _with(**changes):  # type: ignore[no-untyped-def]
    table = {**BASE, **changes}
    return {k: v for k, v in table.items() if v is not None}


def test_the_shipped_campaigns_load_and_say_what_they_are() -> None:
    assert list_campaigns() == ["section6_px4", "section6_wind"]
    wind = load_campaign("section6_wind")
    assert wind.stack == "ardupilot" and wind.gps == 0.0 and wind.wind_speed_mps.hi == 6.0
    assert (wind.distance_m.lo, wind.distance_m.hi) == (20.0, 40.0) and wind.estimator == "recommended"
    px4 = load_campaign("section6_px4")
    assert px4.stack == "px4" and px4.wind_speed_mps is None and set(px4.airframe) == {"SIH_MASS", "SIH_KDV"}
    for name in list_campaigns():  # every key of a shipped file is one the validator knows
        table = tomllib.loads(resources.files("rangedock.analysis").joinpath(f"campaigns/{name}.toml").read_text())
        assert campaign_from_dict(table, name=name) == load_campaign(name)


@pytest.mark.parametrize(("table", "error", "words"), [
    (_with(stack="betaflight"), ParameterError, "stack must be one of"),
    (_with(windd={"speed_mps": 3}), ScenarioError, "unknown campaign key(s) ['windd']"),
    (_with(wind={"speed": 3}), ScenarioError, "unknown key(s) ['speed'] in [wind]"),
    (_with(landmark={"distance_m": [40.0, 20.0]}), ParameterError, "the low end 40 is above the high end 20"),
    (_with(landmark={"distance_m": [20.0, "far"]}), ParameterError, "landmark.distance_m must be a number or"),
    (_with(landmark={"distance_m": [1, 2, 3]}), ParameterError, "a [low, high] pair"),
    (_with(wind={"speed_mps": [-1.0, 3.0]}), ParameterError, "wind.speed_mps"),
    (_with(gps=1.5), ParameterError, "gps (the probability of a GPS flight)"),
    (_with(scenario="no_such_scenario"), ScenarioError, "no scenario 'no_such_scenario'"),
    (_with(scenario="journal_3d_flight"), ParameterError, "campaigns fly the planar Section VI"),
    (_with(estimator="kalman9"), ParameterError, "kalman9"),
    (_with(airframe={"SIH_MASS": 1.0}), ParameterError, "takes SIM_* parameters"),
    (_with(stack="px4", wind={"speed_mps": 3.0}), ParameterError, "PX4 SIH has no wind"),
    (_with(airframe={"SIM_WIND_SPD": 3.0}), ParameterError, "the wind is drawn from [wind]"),
    (_with(landmark={"height_m": 5.0}, takeoff_m=4.0), ParameterError, "not below the flight height"),
    (_with(speedup=0.0), ParameterError, "speedup"),
    (_with(flights=0), ParameterError, "flights"),
    (_with(uwb={"kind": "gaussian"}), ScenarioError, "uwb must be an array of tables"),
    (_with(uwb=[{"kind": "teleport"}]), ScenarioError, "teleport"),
    (_with(uwb=[{"kind": "gaussian", "std": -1.0}]), ScenarioError, "range noise std must be >= 0"),
    (["not", "a", "table"], ScenarioError, "a campaign must be a table"),
])
def test_each_mistake_is_one_clear_line(table, error, words) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(error) as exc:
        campaign_from_dict(table)
    assert words in str(exc.value) and "\n" not in str(exc.value)


def test_a_missing_or_broken_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no campaign 'nowhere'.*section6_wind"):
        load_campaign("nowhere")
    bad = tmp_path / "bad.toml"
    bad.write_text("stack = 'ardupilot\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_campaign(bad)
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_campaign(bad)


def test_a_users_scenario_file_is_kept_by_its_full_path(tmp_path: Path) -> None:
    src = resources.files("rangedock.scenarios").joinpath("section6_uwb.toml").read_text()
    (tmp_path / "mine.toml").write_text(src)
    c = campaign_from_dict(_with(scenario=str(tmp_path / "mine.toml")))
    assert Path(c.scenario).is_absolute() and Path(c.scenario).name == "mine.toml"


@given(st.integers(0, 2**32 - 1), st.integers(0, 10_000))
def test_a_flights_conditions_depend_on_seed_and_index_only(seed: int, i: int) -> None:
    c = load_campaign("section6_wind")
    a = conditions(c, seed, i)
    assert a == conditions(c, seed, i)
    assert 20.0 <= a.distance_m <= 40.0 and 0.0 <= a.wind_speed_mps <= 6.0 and 0.0 <= a.wind_turbulence_mps <= 1.5
    assert math.isclose(math.hypot(*a.landmark_ned[:2]), a.distance_m, abs_tol=0.01)
    assert a.landmark_ned[2] == -2.5 and a.gps is False


def test_other_flights_and_seeds_draw_other_conditions() -> None:
    c = load_campaign("section6_wind")
    drawn = {(conditions(c, s, i).distance_m, conditions(c, s, i).uwb_seed) for s in (0, 1) for i in range(20)}
    assert len(drawn) == 40
    # flight 7's conditions are the same however many flights the campaign has, and whichever ran before
    assert conditions(c, 3, 7) == [conditions(c, 3, i) for i in range(10)][7]
    px4 = load_campaign("section6_px4")
    draws = [conditions(px4, 0, i).airframe for i in range(50)]
    assert all(0.8 <= d["SIH_MASS"] <= 1.6 and 0.0 <= d["SIH_KDV"] <= 3.0 for d in draws)
    assert conditions(px4, 0, 0).wind_speed_mps is None and conditions(px4, 0, 0).gps is True


def test_gps_is_drawn_with_its_probability() -> None:
    c = campaign_from_dict(_with(gps=0.5))
    share = sum(conditions(c, 0, i).gps for i in range(400)) / 400
    assert 0.4 < share < 0.6


def test_a_folder_takes_only_its_own_campaign(tmp_path: Path) -> None:
    wind = load_campaign("section6_wind")
    out = tmp_path / "c"
    _prepare(out, wind, 0)
    assert (out / "campaign.json").exists() and (out / "flights").is_dir()
    _prepare(out, wind, 0)  # the same campaign and seed: resumed
    with pytest.raises(OutputError, match="holds another campaign or seed"):
        _prepare(out, wind, 1)
    with pytest.raises(OutputError, match="holds another campaign or seed"):
        _prepare(out, load_campaign("section6_px4"), 0)
    other = tmp_path / "photos"
    other.mkdir()
    (other / "cat.jpg").write_bytes(b"x")
    with pytest.raises(OutputError, match="not a campaign's and not empty"):
        _prepare(other, wind, 0)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        _prepare(tmp_path / "file", wind, 0)


def _row(i: int, docked: bool, ratio: float | None, wind: float, reason: str = "docked") -> dict:  # type: ignore[type-arg]
    return {"flight": i, "seed": 0, "gps": False, "landmark_north_m": 1.0, "landmark_east_m": 2.0,
            "landmark_down_m": -2.5, "distance_m": 20.0 + i, "bearing_deg": 10.0, "wind_speed_mps": wind,
            "wind_direction_deg": 90.0, "wind_turbulence_mps": 0.5, "uwb_seed": 7, "airframe": "",
            "docked": docked, "stop_reason": reason, "docking_time_s": 50.0 if docked else None,
            "ideal_docking_time_s": 45.0, "time_ratio": ratio, "final_planar_distance_m": 1.2 if docked else 9.0,
            "path_length_m": 30.0, "max_command_mps": 0.75, "rejections": 3, "wall_time_s": 7.0,
            "error": "" if docked else "the flight process was killed by signal 9"}


def test_rows_round_trip_through_flights_csv(tmp_path: Path) -> None:
    path = tmp_path / "flights.csv"
    rows = [_row(0, True, 1.1, 0.5), _row(3, False, None, 5.5, "crashed")]
    for r in rows:
        _append(path, r)
    assert path.read_text().splitlines()[0] == ",".join(FLIGHT_COLUMNS)
    back = read_rows(path)
    assert list(back) == [0, 3] and back[0] == rows[0] and back[3] == rows[1]


def test_the_summary_counts_the_rows_and_bins_them() -> None:
    wind = load_campaign("section6_wind")
    rows = [_row(0, True, 1.1, 0.5), _row(1, True, 1.3, 2.5), _row(2, False, None, 5.9, "crashed"),
            _row(3, True, 1.2, 3.0)]
    s = summarize(wind, 0, 5, rows)
    assert (s["flights_planned"], s["flights"], s["docked"]) == (5, 4, 3)
    assert s["stop_reasons"] == {"crashed": 1, "docked": 3}
    lo, hi = s["wilson_95"]
    assert lo < 0.75 < hi
    assert s["time_ratio"]["p50"] == pytest.approx(1.2) and s["time_ratio"]["max"] == pytest.approx(1.3)
    bins = {b["bin"]: (b["flights"], b["docked"]) for b in s["by"]["wind_speed"]}
    assert bins == {"0-2 m/s": (1, 1), "2-4 m/s": (2, 2), "4-6 m/s": (1, 0)}
    assert sum(b["flights"] for b in s["by"]["distance"]) == 4
    assert s["failures"] == [{"flight": 2, "stop_reason": "crashed",
                              "error": "the flight process was killed by signal 9",
                              "replay": "rangedock replay flights/2/flight.csv"}]
    text = report_text(wind, s, ["ratio_vs_wind.png"])
    assert "**Docked: 3/4 (75 %" in text and "`rangedock replay flights/2/flight.csv`" in text
    assert "![ratio_vs_wind.png](ratio_vs_wind.png)" in text


def test_the_figures_draw_docked_and_failed_flights(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from rangedock.plotting.campaign import failed_tracks, ratio_against_wind

    rows = [_row(0, True, 1.1, 0.5), _row(1, False, None, 4.0, "geofence")]
    log = tmp_path / "flights" / "1"
    log.mkdir(parents=True)
    (log / "flight.csv").write_text("# rangedock flight log\nt_s,true_x_m,true_y_m,landmark_x_m,landmark_y_m\n"
                                    "0,10,0,1,2\n0.1,9,1,1,2\n")
    fig = ratio_against_wind(rows)
    assert fig.axes[0].get_title() == "1 of 2 flights docked"
    fig = failed_tracks(tmp_path, rows)
    (line, *_) = fig.axes[0].lines
    assert list(line.get_xdata()) == [-2.0, -1.0] and list(line.get_ydata()) == [9.0, 8.0]  # relative to the landmark
    assert fig.axes[0].get_title() == "1 flights not docked (1 with a log)"


def test_a_uwb_chain_of_its_own_replaces_the_scenarios() -> None:
    c = campaign_from_dict(_with(uwb=[{"kind": "gaussian", "std": 0.3}], flights=12))
    assert c.flights == 12 and [type(s).__name__ for s in c.range_sensor().models] == ["GaussianRangeNoise"]
    assert load_campaign("section6_wind").range_sensor() == load_campaign("section6_wind").range_sensor()
    assert load_campaign("section6_wind").flights == 100 and not load_campaign("section6_wind").uwb
