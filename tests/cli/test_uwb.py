"""``rangedock uwb decode`` under the output rule, on real files: never the capture, never two
outputs on one file, a device stays a device, a symlink's target is written and the link kept."""

from __future__ import annotations

import json
import os
from pathlib import Path

from rangedock.cli import main
from rangedock.io.uwb.nlink import encode_node_frame3

from ._run import assert_one_line_error, run_cli


def _capture(tmp_path: Path) -> Path:
    cap = tmp_path / "capture.bin"
    cap.write_bytes(b"".join(encode_node_frame3([(1, 0, 2.0 + 0.1 * k, -80, -79)], system_time_ms=100 * k)
                             for k in range(5)))
    return cap


def test_decode_refuses_the_capture_and_two_outputs_on_one_file(tmp_path, capsys) -> None:
    cap = _capture(tmp_path)
    before = cap.read_bytes()
    same = str(tmp_path / "a")
    for argv in (["--json", str(cap)], ["--csv", str(cap)], ["--json", same, "--csv", same]):
        code, _, err = run_cli(["uwb", "decode", str(cap), "--protocol", "nlink", *argv], capsys)
        assert_one_line_error(code, err)
    assert cap.read_bytes() == before and not (tmp_path / "a").exists()


def test_decode_through_a_symlink_and_to_a_device(tmp_path, capsys) -> None:
    cap = _capture(tmp_path)
    target = tmp_path / "real.csv"
    link = tmp_path / "link.csv"
    os.symlink(target, link)
    assert main(["uwb", "decode", str(cap), "--protocol", "nlink", "--csv", str(link), "--json", os.devnull]) == 0
    assert link.is_symlink() and Path(os.devnull).is_char_device()
    rows = target.read_text().splitlines()
    assert rows[1].split(",")[:4] == ["t_s", "range_m", "anchor_id", "tag_id"] and len(rows) == 7
    assert [r.split(",")[1] for r in rows[2:]] == ["2", "2.1", "2.2", "2.3", "2.4"]


def test_decode_to_stdout_is_json_lines_then_the_counts(tmp_path, capsys) -> None:
    cap = _capture(tmp_path)
    code, out, _ = run_cli(["uwb", "decode", str(cap), "--protocol", "nlink"], capsys)
    lines = [json.loads(x) for x in out.splitlines()]
    assert code == 0 and len(lines) == 6
    assert lines[0]["frame"] == "node_frame3" and lines[0]["ranges"][0]["range_m"] == 2.0
    assert lines[-1]["counts"]["frames"] == {"node_frame3": 5} and lines[-1]["counts"]["skipped_bytes"] == 0
