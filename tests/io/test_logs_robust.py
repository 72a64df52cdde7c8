"""Issue 8: the log reader accepts what spreadsheets write and refuses the rest with LogError."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rangedock.errors import LogError
from rangedock.io.logs import read_log


def _write(tmp_path: Path, data: str | bytes, name: str = "log.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def test_a_utf8_bom_is_accepted(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, b"\xef\xbb\xbft_s,range_m,dx_m,dy_m\n0,5,0,0\n0.1,4.9,0.1,0\n"))
    assert log.n_rows == 2 and log.range[1] == 4.9


def test_quoted_numbers_and_names_are_accepted(tmp_path: Path) -> None:
    log = read_log(_write(tmp_path, '"t_s","range_m","dx_m","dy_m"\n"0","5",0,0\n0.1,"1.5", "0.1" ,""\n'))
    assert log.range[1] == 1.5 and log.odometry[1, 0] == 0.1 and np.isnan(log.odometry[1, 1])


def test_duplicated_columns_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(LogError, match="log.csv: column range_m appears twice"):
        read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m,range_m\n0,5,0,0,6\n"))


def test_bare_x_y_with_native_time_is_a_native_log_with_a_hint(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"rangedock layout.*bare x, y.*x_m, y_m"):
        read_log(_write(tmp_path, "t_s,range_m,x,y\n0,1,0,0\n"))


def test_non_utf8_bytes_are_a_log_error_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(LogError, match=r"bad\.csv.*UTF-8"):
        read_log(_write(tmp_path, b"t_s,range_m,dx_m,dy_m\n0,\xff\xfe,0,0\n", "bad.csv"))


def test_absurd_ids_and_times_are_log_errors_without_warnings(tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(LogError, match="anchor_id = 1e\\+300 is not an integer id"):
            read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m,anchor_id\n0,5,0,0,1e300\n"))
        log = read_log(_write(tmp_path, "t_s,range_m,dx_m,dy_m\n-1e308,5,0,0\n1e308,5,0,0\n"))
        assert log.n_rows == 2


# -- fuzz ---------------------------------------------------------------------------------
def _read_quietly(path: Path) -> None:
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            read_log(path)
        except LogError:
            pass
    assert time.perf_counter() - start < 1.0


_HEADERS = ["t_s", "range_m", "dx_m", "dy_m", "dz_m", "x_m", "y_m", "z_m", "anchor_id", "tag_id", "t", "x", "y",
            "z", "ax", "ay", "az", "measured_distance_m", "measured_dx_m", "measured_dy_m", "true_x_m", "true_y_m",
            "landmark_x_m", "landmark_y_m", "uav_x_m", "uav_y_m", "gt_outlier", "gt_dist_m"]
_cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-(10**20), 10**20).map(str),
    st.sampled_from(["", "nan", "inf", "-inf", '"1.5"', '"', "1e400", " 2 ", "0x10", "1_0", "#", "\t"]),
    st.text(max_size=4),
)


@st.composite
def _csv_texts(draw: st.DrawFn) -> str:
    header = draw(st.lists(st.sampled_from(_HEADERS) | st.text(max_size=5), min_size=1, max_size=8))
    n_rows = draw(st.integers(0, 5))
    width = len(header)
    rows = [
        ",".join(draw(st.lists(_cells, min_size=max(width - 1, 0), max_size=width + 1))) for _ in range(n_rows)
    ]
    prefix = draw(st.sampled_from(["", "\ufeff", "# comment\n"]))
    return prefix + "\n".join([",".join(header), *rows]) + draw(st.sampled_from(["", "\n", "\r\n"]))


_QUIET = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]


@settings(deadline=1000, max_examples=200, suppress_health_check=_QUIET)
@given(data=st.binary(max_size=400))
def test_fuzz_read_log_on_random_bytes_raises_only_log_error(tmp_path: Path, data: bytes) -> None:
    _read_quietly(_write(tmp_path, data))


@settings(deadline=1000, max_examples=300, suppress_health_check=_QUIET)
@given(text=_csv_texts())
def test_fuzz_read_log_on_csv_like_text_raises_only_log_error(tmp_path: Path, text: str) -> None:
    _read_quietly(_write(tmp_path, text.encode("utf-8", "surrogatepass")))
