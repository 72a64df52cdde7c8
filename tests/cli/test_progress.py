"""The progress bar, drawn into a fake stream (issue 8, item 7)."""

from __future__ import annotations

import io

from rangedock.cli.progress import Progress


def _frames(stream: io.StringIO) -> list[str]:
    return [f for f in stream.getvalue().replace("\n", "\r").split("\r") if f]


def test_the_first_frame_has_no_nan_eta() -> None:
    s = io.StringIO()
    with Progress(10, "runs", enabled=True, stream=s):
        pass
    assert "nan" not in s.getvalue()
    assert _frames(s)[0].startswith("[" + "-" * 30 + "] 0/10 runs")


def test_the_final_state_is_drawn_once_and_complete() -> None:
    s = io.StringIO()
    with Progress(12, "runs", enabled=True, stream=s) as bar:
        bar.update(12)
    frames = _frames(s)
    assert sum("12/12" in f for f in frames) == 1, frames
    assert frames[-1].startswith("[" + "#" * 30 + "] 12/12 runs")
    assert "nan" not in s.getvalue() and s.getvalue().endswith("\n")


def test_a_single_chunk_still_ends_complete_and_a_failure_shows_where_it_stopped() -> None:
    s = io.StringIO()
    with Progress(100, "runs", enabled=True, stream=s) as bar:
        bar.update(100)
    assert _frames(s)[-1].startswith("[" + "#" * 30 + "] 100/100")
    s = io.StringIO()
    try:
        with Progress(100, "runs", enabled=True, stream=s) as bar:
            bar.update(40)
            raise RuntimeError
    except RuntimeError:
        pass
    assert "40/100" in _frames(s)[-1] and "100/100" not in s.getvalue()


def test_disabled_draws_nothing_and_zero_total_is_complete() -> None:
    s = io.StringIO()
    with Progress(5, enabled=False, stream=s) as bar:
        bar.update(5)
    assert s.getvalue() == ""
    s = io.StringIO()
    with Progress(0, "runs", enabled=True, stream=s):
        pass
    assert "nan" not in s.getvalue() and "0/0" in s.getvalue()
