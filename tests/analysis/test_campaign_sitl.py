"""Flight campaigns on the real ArduCopter SITL, as a user runs them: the command's rows, summary,
report and figures; a flight process killed mid-flight is that flight's failed row and the others
fly on; Ctrl-C ends the campaign leaving no SITL behind, and the same command again flies only the
missing flights, with the conditions each flight draws from (seed, i)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rangedock.analysis.campaign import conditions, load_campaign, read_rows

pytestmark = pytest.mark.slow


def _campaign(out: Path, sitl: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "rangedock", "campaign", "section6_wind", "--seed", "3", "--out", str(out),
            "--sitl", str(sitl), *extra]


def _ours(out: Path) -> set[int]:
    """The processes of this campaign's flights (their command names its folder) and their children."""
    pids = set()
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ")
            except OSError:
                continue
            if b"campaign_flight" in cmd and str(out).encode() in cmd:
                pids.add(int(proc.name))
    children = set()
    for pid in pids:
        try:
            for task in Path(f"/proc/{pid}/task").iterdir():
                children |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            continue
    return pids | children


def _alive(pids: set[int]) -> set[int]:
    out = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(pid)
    return out


def _wait(what, timeout: float = 120.0):  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = what()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _conditions_match(rows: dict, seed: int = 3) -> None:  # type: ignore[type-arg]
    c = load_campaign("section6_wind")
    for i, row in rows.items():
        drawn = conditions(c, seed, i)
        assert (row["landmark_north_m"], row["landmark_east_m"]) == drawn.landmark_ned[:2]
        assert row["wind_speed_mps"] == pytest.approx(drawn.wind_speed_mps) and row["uwb_seed"] == drawn.uwb_seed


def test_a_flight_killed_mid_flight_is_its_failed_row_the_other_flies_on_and_the_report_says_so(
        ardupilot_sitl, tmp_path) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "kill"
    proc = subprocess.Popen(_campaign(out, ardupilot_sitl, "--flights", "2", "--workers", "2"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # flight 0's process, once its SITL runs (a child of it)
        def flight0() -> int | None:
            for pid in _ours(out):
                try:
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                except OSError:
                    continue
                if b"campaign_flight" in cmd and b"flights/0/task.json" in cmd and \
                        Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
                    return pid
            return None

        victim = _wait(flight0)
        time.sleep(1.0)  # in the air, or taking off
        seen = _ours(out)
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    rows = read_rows(out / "flights.csv")
    assert sorted(rows) == [0, 1], stderr
    assert rows[0]["docked"] is False and rows[0]["stop_reason"] == "crashed"
    assert "killed by signal 9" in rows[0]["error"]
    assert rows[1]["stop_reason"] != "crashed"  # the other flight was not touched
    assert proc.returncode == 1
    assert _alive(seen) == set()  # the killed flight's SITL died with it
    _conditions_match(rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flights"] == 2 and summary["docked"] == sum(r["docked"] for r in rows.values())
    assert summary["stop_reasons"]["crashed"] == 1 and sum(summary["stop_reasons"].values()) == 2
    assert summary["failures"][0]["flight"] == 0 and "killed by signal 9" in summary["failures"][0]["error"]
    if rows[1]["docked"]:  # a time ratio against the single integrator from its true start
        assert 0.5 < rows[1]["time_ratio"] < 3.0 and rows[1]["final_planar_distance_m"] <= 2.0
    report = (out / "report.md").read_text()
    assert f"**Docked: {summary['docked']}/2" in report and "`rangedock replay flights/0/flight.csv`" in report
    assert "![failed_tracks.png](failed_tracks.png)" in report
    for png in ("ratio_vs_wind.png", "failed_tracks.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert "campaign section6_wind: " in stdout


def test_ctrl_c_leaves_no_sitl_and_the_rerun_flies_only_the_missing_flights(ardupilot_sitl, tmp_path) -> None:
    out = tmp_path / "resume"
    argv = _campaign(out, ardupilot_sitl, "--flights", "2", "--no-plots")
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    seen: set[int] = set()
    try:
        def one_row_and_the_next_flying() -> bool:
            seen.update(_ours(out))
            return len(read_rows(out / "flights.csv")) == 1 and (out / "flights" / "1" / "task.json").exists()

        _wait(one_row_and_the_next_flying, timeout=300)
        time.sleep(1.5)
        seen.update(_ours(out))
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the terminal: the whole foreground group
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "rangedock campaign: interrupted", stderr
    first = read_rows(out / "flights.csv")
    assert sorted(first) == [0]  # the flight in the air is lost, not recorded
    time.sleep(0.5)
    assert _alive(seen) == set(), _alive(seen)  # no SITL, no flight process (and so no namespace) left
    rerun = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert rerun.returncode in (0, 1), rerun.stderr
    assert "1 of 2 flights already flown; flying the other 1" in rerun.stderr
    rows = read_rows(out / "flights.csv")
    assert sorted(rows) == [0, 1] and rows[0] == first[0]
    with (out / "flights.csv").open() as f:
        assert [int(r["flight"]) for r in csv.DictReader(f)] == [0, 1]  # each flight once
    _conditions_match(rows)


def test_a_px4_campaign_flies_its_drawn_airframe(px4_sitl, tmp_path) -> None:
    out = tmp_path / "px4"
    run = subprocess.run([sys.executable, "-m", "rangedock", "campaign", "section6_px4", "--flights", "1",
                          "--out", str(out), "--sitl", str(px4_sitl), "--no-plots"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode in (0, 1), run.stderr
    (row,) = read_rows(out / "flights.csv").values()
    drawn = conditions(load_campaign("section6_px4"), 0, 0)
    assert json.loads(row["airframe"]) == pytest.approx(drawn.airframe)
    assert row["stop_reason"] != "crashed", row["error"]
    flight = json.loads((out / "flights" / "0" / "flight.json").read_text())
    assert flight["estimator"] == "recommended" and flight["mode"].startswith("AUTO")  # PX4 holds after it
    if row["docked"]:
        assert 0.5 < row["time_ratio"] < 3.0
