"""``rangedock simulate --out run.mcap`` and ``rangedock replay`` of bags, run in-process on real bags."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ._run import assert_one_line_error, run_cli

pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from rangedock.io.bags import write_bag  # noqa: E402
from rangedock.io.logs import read_log  # noqa: E402

LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
SCORED = ["--truth-topic", "/mocap/pose", "--landmark-topic", "/landmark/truth"]
NUMBERS = ("median_error_second_half_m", "rms_error_second_half_m", "final_error_m")


def _close(a: dict, b: dict, tol: float) -> None:
    for key in NUMBERS:
        assert abs(a[key] - b[key]) <= tol, key
    np.testing.assert_allclose(a["final_landmark_estimate"], b["final_landmark_estimate"], rtol=0, atol=tol)
    assert (a["n_ranges"], a["rejections"], a["diverged"]) == (b["n_ranges"], b["rejections"], b["diverged"])


@pytest.mark.parametrize("suffix", [".mcap", ".bag", ".db3"])
def test_simulate_to_a_bag_replays_as_the_csv_of_the_same_run(tmp_path: Path, capsys, suffix: str) -> None:
    bag, csv = tmp_path / f"run{suffix}", tmp_path / "run.csv"
    code, out, err = run_cli(["simulate", "fig2d", "--duration", "60", "--bag", str(bag)], capsys)
    assert code == 0, err
    assert f"bag written to {bag}" in out and bag.is_file()
    assert run_cli(["simulate", "fig2d", "--duration", "60", "--csv", str(csv)], capsys)[0] == 0
    jb, jc = tmp_path / "b.json", tmp_path / "c.json"
    code, out, err = run_cli(["replay", str(bag), *SCORED, "--json", str(jb)], capsys)
    assert code == 0, err
    assert "/uwb/range: 601 messages, 601 used" in out and "/odom: 601 messages, 601 used" in out
    assert run_cli(["replay", str(csv), "--json", str(jc)], capsys)[0] == 0
    b, c = json.loads(jb.read_text()), json.loads(jc.read_text())
    _close(b, c, 1e-6)
    assert b["bag"]["counts"]["/mocap/pose"]["used"] == 601 and "bag" not in c


def test_replay_of_a_real_recording_bag_prints_the_counts_and_matches_the_csv(tmp_path: Path, capsys) -> None:
    log = read_log(LIAS)
    bag = write_bag(log, tmp_path / "lias.bag")
    jb, jc, jl = tmp_path / "b.json", tmp_path / "c.json", tmp_path / "l.json"
    code, out, err = run_cli(["replay", str(bag), "--anchor", "1", *SCORED, "--estimator", "recommended",
                              "--json", str(jb)], capsys)
    assert code == 0, err
    assert "bag " + str(bag) + " (ros1, header stamps, anchor anchor_1):" in out
    assert "/uwb/range: 2328 messages, 1164 used (1164 other anchor)" in out
    assert run_cli(["replay", str(LIAS), "--anchor", "1", "--estimator", "recommended", "--json", str(jc)],
                   capsys)[0] == 0
    _close(json.loads(jb.read_text()), json.loads(jc.read_text()), 1e-6)
    # the fixed landmark of --landmark scores the same as the landmark topic (the anchor does not move)
    landmark = log.select(anchor=1).landmark_position[0]
    code, _, err = run_cli(["replay", str(bag), "--anchor", "anchor_1", "--truth-topic", "/mocap/pose",
                            "--landmark", ",".join(f"{v:.17g}" for v in landmark), "--json", str(jl)], capsys)
    assert code == 0, err
    assert run_cli(["replay", str(bag), "--anchor", "1", *SCORED, "--json", str(jb)], capsys)[0] == 0
    _close(json.loads(jl.read_text()), json.loads(jb.read_text()), 1e-12)


def test_replay_of_the_node_input_topic(tmp_path: Path, capsys) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    folder = tmp_path / "node"
    q = np.array([12.0, -5.0])  # vehicle minus landmark at the start
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/rangedock/input", "std_msgs/msg/Float64MultiArray", typestore=ts)
        for k in range(400):
            phi = 0.05 * np.array([math.cos(0.1 * k), math.sin(0.1 * k)])
            q = q + phi
            d = math.nan if k % 7 == 3 else float(np.linalg.norm(q))
            dim = T["std_msgs/msg/MultiArrayDimension"](label="t_s,distance_m,dx_m,dy_m", size=4, stride=4)
            layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
            msg = T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array([0.1 * k, d, *phi]))
            w.write(conn, 1 + k, ts.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))
    out_json = tmp_path / "n.json"
    code, out, err = run_cli(["replay", str(folder), "--input-topic", "/rangedock/input", "--json", str(out_json)],
                             capsys)
    assert code == 0, err
    assert "/rangedock/input: 400 messages, 400 used" in out
    data = json.loads(out_json.read_text())
    assert data["n_ranges"] == 400 and data["rejections"] == sum(1 for k in range(400) if k % 7 == 3)
    assert data["diverged"] is False


def test_without_rosbags_the_error_names_the_extra(tmp_path: Path, capsys, monkeypatch) -> None:
    bag = write_bag(read_log(LIAS), tmp_path / "lias.mcap")
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)  # as if rosbags were not installed
    code, _, err = run_cli(["replay", str(bag), "--anchor", "1"], capsys)
    assert_one_line_error(code, err)
    assert "pip install 'rangedock[ros]'" in err
    code, _, err = run_cli(["simulate", "fig2d", "--duration", "5", "--bag", str(tmp_path / "s.bag")], capsys)
    assert_one_line_error(code, err)
    assert "pip install 'rangedock[ros]'" in err and not (tmp_path / "s.bag").exists()


def test_bag_input_errors_are_one_line(tmp_path: Path, capsys) -> None:
    bag = write_bag(read_log(LIAS), tmp_path / "lias.mcap")
    cases = [
        (["replay", str(bag)], "several anchors (frame_id 'anchor_1', 'anchor_5'); choose"),
        (["replay", str(bag), "--anchor", "1", "--range-topic", "/nope"], "no topic /nope; the bag holds"),
        (["replay", str(bag), "--anchor", "1", "--input-topic", "/x", "--range-topic", "/uwb/range"],
         "--input-topic replaces --range-topic"),
        (["replay", str(bag), "--anchor", "1", "--tag", "0"], "a bag holds the ranges of one tag"),
        (["replay", str(LIAS), "--anchor", "1", "--odom-topic", "/odom"], "options for a ROS bag, but"),
        (["replay", str(LIAS), "--anchor", "anchor_1"], "a CSV log's anchors are integer ids"),
        (["replay", str(bag), "--anchor", "1", "--landmark", "1,2,x"], "X,Y[,Z] in metres"),
    ]
    for argv, message in cases:
        code, _, err = run_cli(argv, capsys)
        assert_one_line_error(code, err)
        assert message in err, (argv, err)
