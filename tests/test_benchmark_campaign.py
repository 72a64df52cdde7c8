"""benchmarks/campaign.py: its docs block says what each executor's run measured (the flights
themselves are flown by running the script)."""

from campaign import doc_block


def _run(executor: str, docked: int, failures: list) -> dict:  # type: ignore[type-arg]
    return {"executor": executor, "flights": 4, "docked": docked, "wilson_95": [0.5, 1.0],
            "flights_per_wall_minute": 7.25, "time_ratio": {"p50": 1.05, "p95": 1.2, "max": 1.3},
            "load_before": [2.0, 1.0, 1.0], "failures": failures,
            "by_wind": [{"bin": "0-2 m/s", "flights": 2, "docked": 2, "median_ratio": 1.01}]}


def test_the_block_has_a_row_per_executor_the_wind_bins_and_the_failures() -> None:
    data = {"flights": 4, "workers": 2, "cores": 2,
            "runs": [_run("processes", 4, []),
                     _run("local", 3, [{"flight": 2, "stop_reason": "crashed", "error": "killed by signal 9"}])]}
    text = doc_block(data)
    assert "4 flights of `section6_wind`, seed 0, 2 workers, 2 cores" in text
    assert "| processes | 7.2 | 4/4 | 50-100 % | 1.05 | 1.20 | 1.30 | 2.0 |" in text
    assert "| local | 7.2 | 3/4 |" in text and "| 0-2 m/s | 2/2 | 1.01 |" in text
    assert "Failures: 1: local flight 2 crashed (killed by signal 9)" in text
