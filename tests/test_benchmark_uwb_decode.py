"""benchmarks/uwb_decode.py: every frame type decodes completely and the report says, per type,
whether issue 24's 10 us per frame is met (the figure itself is measured by the benchmark)."""

from uwb_decode import IN_FLIGHT, TARGET_US, main


def test_the_benchmark_decodes_every_frame_and_reports_the_target(capsys) -> None:  # type: ignore[no-untyped-def]
    report = main(["--frames", "300", "--repeats", "1"])
    assert set(report["frame_types"]) == {*IN_FLIGHT, "anchor_frame0"}
    assert report["target_us_per_frame"] == TARGET_US
    for row in report["frame_types"].values():
        assert row["us_per_frame"] > 0 and row["meets_target"] == (row["us_per_frame"] <= TARGET_US)
    assert report["meets_target"] == (report["worst_us_per_frame"] <= TARGET_US)
    assert '"worst_us_per_frame"' in capsys.readouterr().out
