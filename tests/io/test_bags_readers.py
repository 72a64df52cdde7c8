"""Bags that other ROS tools accept (issue 22), checked with readers that did not write them:
Foxglove's ``mcap`` with ``mcap-ros2-support`` for the mcap files, Python's sqlite3 for the .db3
and a plain parse of the ROS 1 bag format (``#ROSBAG V2.0``, written out below). Every bag time
and header stamp is above 0, on the documented epoch; the rosbag2 metadata names the user's file;
stamps at the scale of the epoch are read back to the nanosecond."""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path

import numpy as np
import pytest

from rangedock.cli import main

pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from rangedock.io.bags import BAG_EPOCH_NS, read_bag, write_bag  # noqa: E402
from rangedock.io.logs import RangeLog  # noqa: E402

TOPICS = {"range_topic": "/uwb/range", "odom_topic": "/odom"}
STAMPED = ("/odom", "/mocap/pose", "/landmark/truth")  # the topics whose messages carry a header
N = 21  # fig3 for 2 s at T = 0.1 s: steps 0..20


def _simulate(argv: list[str], capsys) -> str:
    code = main(["simulate", "fig3", "--duration", "2", *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def _mcap(path: Path) -> tuple[list[tuple[str, int, int | None]], dict[str, str]]:
    """(topic, log time, header stamp ns or None) of every message, and the metadata records, read
    by Foxglove's reader and ROS 2 decoder."""
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    rows = []
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            h = getattr(decoded, "header", None)
            stamp = None if h is None else h.stamp.sec * 1_000_000_000 + h.stamp.nanosec
            rows.append((channel.topic, message.log_time, stamp))
    return rows, {k: v.get("serialized_metadata", "") for k, v in meta.items()}


def _check_times(rows: list[tuple[str, int, int | None]]) -> None:
    assert len(rows) == 4 * N
    assert all(log_time > 0 for _, log_time, _ in rows)
    stamped = [r for r in rows if r[0] in STAMPED]
    assert len(stamped) == 3 * N and all(stamp is not None and stamp > 0 for _, _, stamp in stamped)
    assert all(stamp == log_time for _, log_time, stamp in stamped)  # header stamp = bag time
    assert min(r[1] for r in rows) == BAG_EPOCH_NS  # t = 0 on the documented epoch
    assert max(r[1] for r in rows) == BAG_EPOCH_NS + 2_000_000_000


@pytest.mark.parametrize("how", ["--bag", "--out"])
def test_a_simulated_mcap_read_by_foxglove_has_real_stamps_and_the_users_name(how, tmp_path, capsys) -> None:
    if how == "--bag":
        path = tmp_path / "run3d.mcap"
        _simulate(["--bag", str(path)], capsys)
    else:
        _simulate(["--out", str(tmp_path / "results")], capsys)
        path = tmp_path / "results" / "trajectory.mcap"
    rows, meta = _mcap(path)
    _check_times(rows)
    info = meta["rosbag2"]
    assert f"relative_file_paths:\n- {path.name}\n" in info and f"path: {path.name}\n" in info
    assert ".tmp" not in info
    assert sorted(p.name for p in path.parent.iterdir()) == sorted([path.name] + (["trajectory.csv"] if how ==
                                                                                 "--out" else []))


def test_a_simulated_db3_read_with_sqlite_has_real_stamps_and_the_users_name(tmp_path, capsys) -> None:
    path = tmp_path / "run.db3"
    _simulate(["--bag", str(path)], capsys)
    with sqlite3.connect(path) as db:
        stamps = [t for (t,) in db.execute("SELECT timestamp FROM messages")]
        (info,) = db.execute("SELECT metadata FROM metadata").fetchone()[-1:]
    assert len(stamps) == 4 * N and min(stamps) == BAG_EPOCH_NS and all(t > 0 for t in stamps)
    assert "relative_file_paths:\n- run.db3\n" in info and ".tmp" not in info


# -- ROS 1: the format of http://wiki.ros.org/Bags/Format/2.0, parsed here ---------------------------
def _fields(header: bytes) -> dict[str, bytes]:
    out, i = {}, 0
    while i < len(header):
        (n,) = struct.unpack_from("<I", header, i)
        name, _, value = header[i + 4:i + 4 + n].partition(b"=")
        out[name.decode()] = value
        i += 4 + n
    return out


def _records(data: bytes, i: int = 0):
    while i < len(data):
        (hlen,) = struct.unpack_from("<I", data, i)
        header = _fields(data[i + 4:i + 4 + hlen])
        i += 4 + hlen
        (dlen,) = struct.unpack_from("<I", data, i)
        yield header, data[i + 4:i + 4 + dlen]
        i += 4 + dlen


def _ros1(path: Path) -> list[tuple[str, int, int | None]]:
    """(topic, record time ns, header stamp ns or None) of every message of an uncompressed bag."""
    data = path.read_bytes()
    assert data.startswith(b"#ROSBAG V2.0\n")
    topics: dict[int, str] = {}
    messages = []
    for header, body in _records(data, len(b"#ROSBAG V2.0\n")):
        if header["op"] != b"\x05":  # chunks hold the connections and the messages
            continue
        assert header["compression"] == b"none"
        for h, payload in _records(body):
            if h["op"] == b"\x07":
                topics[struct.unpack("<I", h["conn"])[0]] = h["topic"].decode()
            elif h["op"] == b"\x02":
                sec, nsec = struct.unpack("<II", h["time"])
                messages.append((struct.unpack("<I", h["conn"])[0], sec * 1_000_000_000 + nsec, payload))
    rows = []
    for conn, t, payload in messages:
        topic = topics[conn]
        stamp = None
        if topic in STAMPED:  # std_msgs/Header first: uint32 seq, time stamp (uint32 sec, uint32 nsec)
            _, sec, nsec = struct.unpack_from("<III", payload)
            stamp = sec * 1_000_000_000 + nsec
        rows.append((topic, t, stamp))
    return rows


def test_a_simulated_ros1_bag_parsed_by_hand_has_real_stamps(tmp_path, capsys) -> None:
    path = tmp_path / "run.bag"
    _simulate(["--bag", str(path)], capsys)
    _check_times(_ros1(path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.bag"]


# -- the time base, both ways ---------------------------------------------------------------------------
def _log(t: np.ndarray) -> RangeLog:
    k = np.arange(t.size, dtype=float)
    return RangeLog(t=t, range=10.0 + 0.01 * k, odometry=np.column_stack([0.01 * k, -0.02 * k]),
                    odometry_kind="position")


def test_a_relative_log_is_stamped_from_the_epoch_and_read_back_exactly(tmp_path) -> None:
    log = _log(np.arange(50) * 100_000_000 / 1e9)  # times that are whole nanoseconds, as a bag holds them
    for suffix in (".bag", ".mcap", ".db3"):
        back = read_bag(write_bag(log, tmp_path / f"a{suffix}"), **TOPICS)
        np.testing.assert_array_equal(back.t, log.t)  # the origin is the epoch's midnight: t unchanged
        assert back.meta["time_origin_ns"] == BAG_EPOCH_NS


def test_epoch_scale_stamps_keep_their_nanoseconds(tmp_path) -> None:
    origin = 1_766_534_400 * 1_000_000_000  # 2025-12-24T00:00:00Z
    ns = origin + 36_000_123_456_789 + np.arange(40) * 100_000_001  # 10 h in, steps of 0.100000001 s
    log = _log((ns - origin) / 1e9)  # t relative to the day, the day as the origin
    back = read_bag(write_bag(log, tmp_path / "b.mcap", time_origin_ns=origin), **TOPICS)
    assert back.meta["time_origin_ns"] == origin
    steps = np.round(np.diff(back.t) * 1e9).astype(np.int64)
    assert np.all(steps == 100_000_001)  # each nanosecond kept
    naive = np.diff(ns / 1e9)  # what ns / 1e9 gave: steps off by up to 2.4e-7 s
    assert np.max(np.abs(naive - 0.100000001)) > 1e-8
    assert np.max(np.abs(np.diff(back.t) - 0.100000001)) < 1e-11
    # and written again, the log keeps its own origin: the same stamps
    again = read_bag(write_bag(back, tmp_path / "c.mcap"), **TOPICS)
    np.testing.assert_array_equal(again.t, back.t)


def test_a_zero_stamp_is_refused_and_unix_times_are_kept(tmp_path) -> None:
    from rangedock.errors import LogError

    with pytest.raises(LogError, match="a bag time must be above 0"):
        write_bag(_log(np.arange(5) * 0.1), tmp_path / "z.mcap", time_origin_ns=0)
    assert not (tmp_path / "z.mcap").exists()
    unix = _log(1_766_534_400.0 + np.arange(5) * 0.5)  # already Unix times: written as they are
    back = read_bag(write_bag(unix, tmp_path / "u.bag"), **TOPICS)
    assert back.meta["time_origin_ns"] == 1_766_534_400 * 1_000_000_000
    np.testing.assert_allclose(back.t, np.arange(5) * 0.5, rtol=0, atol=1e-12)


def test_write_bag_writes_a_links_target_and_through_a_fifo(tmp_path) -> None:
    import os
    import stat
    import threading

    log = _log(np.arange(20) * 100_000_000 / 1e9)
    target = tmp_path / "bags" / "flight.mcap"
    target.parent.mkdir()
    link = tmp_path / "latest.mcap"
    link.symlink_to(target)
    write_bag(log, link)
    assert link.is_symlink()
    _, meta = _mcap(target)
    assert "relative_file_paths:\n- flight.mcap\n" in meta["rosbag2"]  # the file's own name
    fifo = tmp_path / "pipe.bag"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_bag(log, fifo, overwrite=True)
    reader.join(timeout=30)
    assert got[0].startswith(b"#ROSBAG V2.0\n") and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    plain = tmp_path / "copy.bag"
    plain.write_bytes(got[0])
    back = read_bag(plain, **TOPICS)
    np.testing.assert_array_equal(back.t, log.t)
