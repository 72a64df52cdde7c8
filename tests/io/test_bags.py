"""ROS bags: real bags written and read with rosbags (ROS 1 .bag, ROS 2 sqlite3 and mcap), the
message types read, bad messages counted, the node's input topic, and real UWB recordings
replayed from a bag to the same numbers as from their CSV."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from shared_data import rcv_log_path

pytest.importorskip("rosbags", reason="the ros extra (rosbags) is not installed")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from rangedock import load_scenario, simulate  # noqa: E402
from rangedock.errors import LogError  # noqa: E402
from rangedock.io.bags import INPUT_LABELS, bag_format, is_bag, read_bag, write_bag  # noqa: E402
from rangedock.io.logs import RangeLog, log_from_trajectory, read_log  # noqa: E402
from rangedock.replay import make_estimator, replay  # noqa: E402

LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
TOPICS = {"range_topic": "/uwb/range", "odom_topic": "/odom"}
SCORED = {**TOPICS, "truth_topic": "/mocap/pose", "landmark_topic": "/landmark/truth"}
FORMATS = ["run.bag", "run.db3", "run.mcap", "run"]  # ROS 1, ROS 2 sqlite3 / mcap files, ROS 2 folder

ROS2 = get_typestore(Stores.ROS2_HUMBLE)
ROS1 = get_typestore(Stores.ROS1_NOETIC)
S = 1_000_000_000  # ns per s


def _log(n: int = 30, m: int = 3, seed: int = 3, anchors: bool = True) -> RangeLog:
    """A log whose values survive a float32 (ranges to the millimetre), with ids and ground truth."""
    rng = np.random.default_rng(seed)
    t = np.round(np.cumsum(rng.uniform(0.05, 0.2, n)), 6)
    ids = rng.integers(1, 3, n)
    pos = np.cumsum(rng.normal(0.0, 0.1, (n, m)), axis=0)
    lm = np.where(ids[:, None] == 1, [[3.0, -1.0, 0.5][:m]], [[-2.0, 2.0, 1.0][:m]])
    r = np.round(np.linalg.norm(pos - lm, axis=1), 3)
    r[5], r[9] = math.nan, -1.0  # a dropout and a bad reading: kept, the navigator rejects them
    return RangeLog(t=t, range=r, odometry=pos, odometry_kind="position", anchor=ids if anchors else None,
                    true_position=pos + 0.01, landmark_position=lm)


# -- round trips ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FORMATS)
def test_round_trip_gives_the_same_log(tmp_path: Path, name: str) -> None:
    log = _log()
    path = write_bag(log, tmp_path / name)
    assert is_bag(path) and bag_format(path) == {"run.bag": "ros1", "run.mcap": "ros2-mcap"}.get(name, "ros2-sqlite3")
    for a in (1, 2):
        back = read_bag(path, **SCORED, anchor=a)
        report = back.report
        sel = log.select(anchor=a)
        np.testing.assert_array_equal(back.t, sel.t)
        np.testing.assert_array_equal(back.range, sel.range)  # the float32 comes back as the decimal written
        np.testing.assert_allclose(back.odometry, sel.odometry, rtol=0, atol=1e-15)
        np.testing.assert_allclose(back.true_position, sel.true_position, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(back.landmark_position, sel.landmark_position)
        np.testing.assert_array_equal(back.anchor, sel.anchor)
        assert back.odometry_kind == "position" and back.layout == "bag"
        c = report.counts["/uwb/range"]
        assert c["messages"] == log.n_rows and c["used"] == sel.n_rows and c["other_anchor"] == log.n_rows - sel.n_rows
        assert c["bad_value"] == int(np.count_nonzero(~(sel.range >= 0)))
        assert report.anchor == f"anchor_{a}" and report.frames == {"/odom": "odom", "/mocap/pose": "map",
                                                                    "/landmark/truth/anchor_" + str(a): "map"}


def test_a_folder_bag_can_hold_mcap_and_its_storage_file_reads_alone(tmp_path: Path) -> None:
    log = _log(anchors=False)
    folder = write_bag(log, tmp_path / "flight", storage="mcap")
    assert (folder / "metadata.yaml").is_file() and bag_format(folder) == "ros2-mcap"
    a = read_bag(folder, **TOPICS)
    b = read_bag(folder / "flight.mcap", **TOPICS)
    np.testing.assert_array_equal(a.range, b.range)
    np.testing.assert_array_equal(a.odometry, b.odometry)
    assert a.anchor is None  # the frame "landmark" names no anchor number


@pytest.mark.parametrize("odom_type", ["Odometry", "PoseStamped", "PoseWithCovarianceStamped"])
@pytest.mark.parametrize("name", ["run.bag", "run.mcap"])
def test_each_odometry_type(tmp_path: Path, odom_type: str, name: str) -> None:
    log = _log(anchors=False)
    path = write_bag(log, tmp_path / name, odom_type=odom_type)  # type: ignore[arg-type]
    back = read_bag(path, **TOPICS)
    report = back.report
    np.testing.assert_allclose(back.odometry, log.odometry, rtol=0, atol=1e-15)
    assert report.counts["/odom"]["used"] == log.n_rows


def test_float64_ranges_are_exact_and_a_float32_range_reads_as_its_decimal(tmp_path: Path) -> None:
    log = _log(anchors=False)
    exact = RangeLog(t=log.t, range=log.range + 1e-9, odometry=log.odometry, odometry_kind="position")
    back = read_bag(write_bag(exact, tmp_path / "f64.mcap", range_type="Float64"), **TOPICS)
    np.testing.assert_array_equal(back.range, exact.range)
    path = _bag(tmp_path / "f32.mcap", [
        ("/r", "std_msgs/msg/Float32", 10, _float32(1.31)),
        ("/r", "std_msgs/msg/Float32", 20, _float32(2.0004)),
        ("/p", "geometry_msgs/msg/PointStamped", 5, _point(5, 0.0)),
        ("/p", "geometry_msgs/msg/PointStamped", 25, _point(25, 2.0)),
    ])
    back = read_bag(path, range_topic="/r", odom_topic="/p")
    report = back.report
    assert back.range.tolist() == [1.31, 2.0004]  # not 1.3099999428
    np.testing.assert_allclose(back.odometry[:, 0], [0.5, 1.5], rtol=0, atol=1e-15)  # interpolated at 10 and 20 ns
    assert back.dimension == 2  # every z is 0: a planar log
    assert report.counts["/r"]["used"] == 2


# -- messages written by hand: every case counted -----------------------------------------------
Maker = Any  # a function of the typestore returning the message


def _hdr(ts: Any, ns: int, frame: str) -> Any:
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=ns // S, nanosec=ns % S)
    if "seq" in ts.types["std_msgs/msg/Header"].__dataclass_fields__:
        return ts.types["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
    return ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def _range(ns: int, r: float, frame: str = "anchor_1") -> Maker:
    return lambda ts: ts.types["sensor_msgs/msg/Range"](
        header=_hdr(ts, ns, frame), radiation_type=0, field_of_view=0.0, min_range=0.0, max_range=math.inf, range=r)


def _point(ns: int, x: float, frame: str = "odom") -> Maker:
    return lambda ts: ts.types["geometry_msgs/msg/PointStamped"](
        header=_hdr(ts, ns, frame), point=ts.types["geometry_msgs/msg/Point"](x=x, y=0.5 * x, z=0.0))


def _float32(x: float) -> Maker:
    return lambda ts: ts.types["std_msgs/msg/Float32"](data=x)


def _bag(path: Path, messages: list[tuple[str, str, int, Maker]], bag_times: list[int] | None = None) -> Path:
    """A bag of (topic, type, stamp ns, fields) messages, in the order given (bag time = stamp unless given)."""
    ros1 = path.suffix == ".bag"
    ts = ROS1 if ros1 else ROS2
    times = bag_times or [max(ns, 1) for _, _, ns, _ in messages]
    if ros1:
        ctx: Any = Writer1(path)
    else:
        folder = path.with_suffix("")
        ctx = Writer2(folder, version=9, storage_plugin=StoragePlugin.MCAP)
    with ctx as w:
        conns: dict[str, Any] = {}
        for (topic, msgtype, _ns, make), t in zip(messages, times, strict=True):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            msg = make(ts)
            w.write(conns[topic], t, ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype))
    if not ros1:
        (folder / f"{folder.name}.mcap").rename(path)
    return path


@pytest.mark.parametrize("suffix", [".bag", ".mcap"])
def test_out_of_order_duplicate_zero_stamp_and_bad_messages_are_counted(tmp_path: Path, suffix: str) -> None:
    msgs = [
        ("/odom", "geometry_msgs/msg/PointStamped", 1 * S, _point(1 * S, 0.0)),
        ("/uwb/range", "sensor_msgs/msg/Range", S // 2, _range(S // 2, 9.0)),      # before the first pose
        ("/uwb/range", "sensor_msgs/msg/Range", 2 * S, _range(2 * S, 5.0)),
        ("/uwb/range", "sensor_msgs/msg/Range", 2 * S, _range(2 * S, 5.5)),        # duplicate: dropped
        ("/uwb/range", "sensor_msgs/msg/Range", 2 * S, _range(2 * S, 7.0, "anchor_2")),  # same stamp, other anchor
        ("/uwb/range", "sensor_msgs/msg/Range", 4 * S, _range(4 * S, math.nan)),   # a dropout: kept
        ("/uwb/range", "sensor_msgs/msg/Range", 3 * S, _range(3 * S, 4.0)),        # out of order: sorted
        ("/uwb/range", "sensor_msgs/msg/Range", 0, _range(0, 4.2)),                # zero stamp: dropped
        ("/uwb/range", "sensor_msgs/msg/Range", 5 * S, _range(5 * S, -1.0)),       # negative: kept
        ("/odom", "geometry_msgs/msg/PointStamped", 3 * S, _point(3 * S, math.nan)),  # bad pose: dropped
        ("/odom", "geometry_msgs/msg/PointStamped", 1 * S, _point(1 * S, 7.0)),   # duplicate pose: the first kept
        ("/odom", "geometry_msgs/msg/PointStamped", 5 * S, _point(5 * S, 4.0)),
        ("/uwb/range", "sensor_msgs/msg/Range", 6 * S, _range(6 * S, 3.0)),        # after the last pose
    ]
    times = [i * S + 7 for i in range(1, len(msgs) + 1)]  # the recorder's clock: every message later than the last
    path = _bag(tmp_path / f"bad{suffix}", msgs, times)
    log = read_bag(path, **TOPICS, anchor=1)
    report = log.report
    assert log.t.tolist() == [2.0, 3.0, 4.0, 5.0]
    np.testing.assert_array_equal(log.range, [5.0, 4.0, math.nan, -1.0])
    np.testing.assert_allclose(log.odometry, [[1.0, 0.5], [2.0, 1.0], [3.0, 1.5], [4.0, 2.0]], rtol=0, atol=1e-15)
    r, o = report.counts["/uwb/range"], report.counts["/odom"]
    assert r == {"messages": 9, "used": 4, "out_of_order": 1, "duplicate": 1, "zero_stamp": 1, "bad_value": 2,
                 "other_anchor": 1, "outside_span": 2, "malformed": 0}
    assert o["messages"] == 4 and o["used"] == 2 and o["duplicate"] == 1 and o["bad_value"] == 1
    assert any("1 zero stamp" in line for line in report.lines())
    # the recorder's clock instead: every message in the order the bag holds it, the zero stamp too
    log = read_bag(path, **TOPICS, anchor=1, stamp="bag")
    report = log.report
    r = report.counts["/uwb/range"]
    assert r["zero_stamp"] == r["out_of_order"] == r["duplicate"] == 0 and r["used"] == 7 and r["outside_span"] == 1
    assert log.range.tolist()[:3] == [9.0, 5.0, 5.5] and log.t[0] == 2.000000007
    assert log.odometry[0, 0] == pytest.approx(0.7, abs=1e-12)  # between x = 0 at 1 s and x = 7 at 11 s (NaN dropped)


def test_unset_stamps_everywhere_say_to_use_the_bag_time(tmp_path: Path) -> None:
    path = _bag(tmp_path / "z.mcap", [
        ("/odom", "geometry_msgs/msg/PointStamped", 0, _point(0, 0.0)),
        ("/odom", "geometry_msgs/msg/PointStamped", 0, _point(0, 1.0)),
        ("/uwb/range", "sensor_msgs/msg/Range", 0, _range(0, 5.0)),
    ], bag_times=[S, 3 * S, 2 * S])
    with pytest.raises(LogError, match=r"no usable range on /uwb/range \(1 messages: 1 zero stamp; .*stamp='bag'"):
        read_bag(path, **TOPICS)
    log = read_bag(path, **TOPICS, stamp="bag")
    assert log.t.tolist() == [2.0] and log.odometry[0, 0] == pytest.approx(0.5, abs=1e-15)


def test_errors_name_what_the_bag_holds(tmp_path: Path) -> None:
    log = _log()
    path = write_bag(log, tmp_path / "e.mcap")
    with pytest.raises(LogError, match=r"no topic /range; the bag holds .*/odom \(nav_msgs/msg/Odometry\).*"
                       r"/uwb/range \(sensor_msgs/msg/Range\)"):
        read_bag(path, range_topic="/range", odom_topic="/odom")
    with pytest.raises(LogError, match=r"topic /odom is nav_msgs/msg/Odometry; rangedock reads it as one of sensor"):
        read_bag(path, range_topic="/odom", odom_topic="/mocap/pose")
    with pytest.raises(LogError, match=r"/odom is given as the range topic and as a position topic"):
        read_bag(path, range_topic="/odom", odom_topic="/odom")
    with pytest.raises(LogError, match=r"several anchors \(frame_id 'anchor_1', 'anchor_2'\); choose"):
        read_bag(path, **TOPICS)
    with pytest.raises(LogError, match=r"no anchor '3' on /uwb/range; the ranges there are to frame_id 'anchor_1'"):
        read_bag(path, **TOPICS, anchor=3)
    assert read_bag(path, **TOPICS, anchor="anchor_2").report.anchor == "anchor_2"
    with pytest.raises(LogError, match="exists already"):
        write_bag(log, path)
    with pytest.raises(LogError, match="holds tags 0, 1"):
        write_bag(RangeLog(t=log.t, range=log.range, odometry=log.odometry, tag=np.arange(log.n_rows) % 2),
                  tmp_path / "tags.bag")
    with pytest.raises(LogError, match="names no anchor; the log holds several"):
        write_bag(log, tmp_path / "x.mcap", range_type="Float64")
    with pytest.raises(LogError, match="not a bag"):
        read_bag(LIAS, **TOPICS)
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 40)
    with pytest.raises(LogError, match="cannot read the bag"):
        read_bag(broken, **TOPICS)
    with pytest.raises(FileNotFoundError):
        read_bag(tmp_path / "absent.bag", **TOPICS)
    with pytest.raises(LogError, match="needs range_topic and odom_topic"):
        read_bag(path, range_topic="/uwb/range")
    two_frames = _bag(tmp_path / "frames.mcap", [
        ("/odom", "geometry_msgs/msg/PointStamped", S, _point(S, 0.0, "odom")),
        ("/odom", "geometry_msgs/msg/PointStamped", 2 * S, _point(2 * S, 0.0, "map")),
        ("/uwb/range", "sensor_msgs/msg/Range", S, _range(S, 5.0)),
    ])
    with pytest.raises(LogError, match=r"several frames \(map, odom\)"):
        read_bag(two_frames, **TOPICS)


# -- the node's input topic ----------------------------------------------------------------------
def _input(data: list[float], label: str) -> Maker:
    def make(ts: Any) -> Any:
        dim = ts.types["std_msgs/msg/MultiArrayDimension"](label=label, size=len(data), stride=len(data))
        layout = ts.types["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        return ts.types["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(data, dtype=float))

    return make


def test_input_topic_is_what_the_navigator_was_fed(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    n = 12
    t = 100.0 + 0.1 * np.arange(n) + 1e-4 / 3  # not a whole number of ns: t_s is kept as sent
    d = rng.uniform(4.0, 6.0, n)
    d[[3, 4, 8]] = math.nan  # ticks without a range
    phi = rng.normal(0.0, 0.05, (n, 3))
    msgs = [("/rd/input", "std_msgs/msg/Float64MultiArray", 0, _input([t[k], d[k], *phi[k]], INPUT_LABELS[1]))
            for k in range(n)]
    msgs.insert(5, ("/rd/input", "std_msgs/msg/Float64MultiArray", 0, _input([1.0, 2.0, 3.0], "t_s,distance_m")))
    path = _bag(tmp_path / "in.mcap", msgs)
    log = read_bag(path, input_topic="/rd/input")
    report = log.report
    assert log.odometry_kind == "displacement" and log.dimension == 3
    np.testing.assert_array_equal(log.t, t)
    np.testing.assert_array_equal(log.range, d)
    np.testing.assert_array_equal(log.odometry, phi)
    assert log.meta["no_range"].tolist() == np.isnan(d).tolist()
    c = report.counts["/rd/input"]
    assert c["messages"] == n + 1 and c["used"] == n and c["malformed"] == 1
    # a replay of it feeds the navigator the same distances and displacements as a log built from them
    direct = RangeLog(t=t, range=d, odometry=phi)
    np.testing.assert_array_equal(replay(log).estimate, replay(direct).estimate)
    with pytest.raises(LogError, match="either input_topic"):
        read_bag(path, input_topic="/rd/input", **TOPICS)
    # a truth shorter than the flight: every tick kept, the ones outside scored against its ends
    truth = [("/truth", "geometry_msgs/msg/PointStamped", ns, _point(ns, x, "map"))
             for ns, x in ((100_300_000_000, 1.0), (100_800_000_000, 2.0))]
    scored = read_bag(_bag(tmp_path / "in2.mcap", msgs + truth), input_topic="/rd/input",
                              truth_topic="/truth")
    report = scored.report
    np.testing.assert_array_equal(scored.range, d)
    inside = (t >= 100.3) & (t <= 100.8)
    assert report.counts["/rd/input"]["outside_span"] == int(np.count_nonzero(~inside))
    expected = np.clip(1.0 + (t - 100.3) / 0.5, 1.0, 2.0)
    np.testing.assert_allclose(scored.true_position[:, 0], expected, rtol=0, atol=1e-9)


# -- real recordings and simulated runs: the bag replays as the CSV ------------------------------
def _same_replay(csv_log: RangeLog, bag_log: RangeLog, anchor: int | None, estimator: str, tol: float) -> None:
    a = replay(csv_log, anchor=anchor, estimator=estimator)
    b = replay(bag_log, estimator=estimator)
    assert b.t.shape == a.t.shape
    np.testing.assert_allclose(b.landmark_estimate, a.landmark_estimate, rtol=0, atol=tol)
    np.testing.assert_allclose(b.error, a.error, rtol=0, atol=tol)
    sa, sb = a.summary(), b.summary()
    for key in ("median_error_second_half_m", "rms_error_second_half_m", "final_error_m"):
        assert abs(getattr(sa, key) - getattr(sb, key)) <= tol, key
    assert (sa.rejections, sa.n_ranges, sa.diverged) == (sb.rejections, sb.n_ranges, sb.diverged)


@pytest.mark.parametrize(("name", "anchor", "estimator"), [
    ("lias.bag", 1, "recommended"), ("lias", 5, "recommended"), ("lias.mcap", 1, "paper"),
])
def test_real_lias_slice_replays_from_a_bag_as_from_its_csv(tmp_path: Path, name: str, anchor: int,
                                                            estimator: str) -> None:
    log = read_log(LIAS)
    path = write_bag(log, tmp_path / name)  # "lias": a ROS 2 sqlite3 bag folder
    back = read_bag(path, **SCORED, anchor=anchor)
    _same_replay(log, back, anchor, estimator, 1e-6)


@pytest.mark.skipif(rcv_log_path(2) is None, reason="../shared/data/uwb (RCV) is not available")
@pytest.mark.parametrize("name", ["rcv2.bag", "rcv2"])
def test_real_rcv_sequence_replays_from_a_bag_as_from_its_csv(tmp_path: Path, name: str) -> None:
    path_csv = rcv_log_path(2)
    assert path_csv is not None
    log = read_log(path_csv)
    path = write_bag(log, tmp_path / name)  # a ROS 1 bag and a ROS 2 sqlite3 folder, in tmp only
    anchor = log.anchors[0]
    back = read_bag(path, **SCORED, anchor=anchor)
    report = back.report
    assert report.counts["/uwb/range"]["bad_value"] == int(np.count_nonzero(~(log.select(anchor=anchor).range >= 0)))
    _same_replay(log, back, anchor, "recommended", 1e-6)


@pytest.mark.parametrize(("scenario", "name"), [("fig2d", "sim.mcap"), ("journal_relative", "sim.bag")])
def test_simulated_run_replays_from_a_bag_as_from_its_csv(tmp_path: Path, scenario: str, name: str) -> None:
    traj = simulate(load_scenario(scenario).replace(duration=60.0))
    log = log_from_trajectory(traj)
    path = write_bag(log, tmp_path / name, range_type="Float64")
    back = read_bag(path, **SCORED)
    assert back.dimension == log.dimension
    _same_replay(log, back, None, "paper", 1e-9)  # the bag holds the run exactly
    _same_replay(read_log(traj.to_csv(tmp_path / "sim.csv")), back, None, "paper", 1e-6)  # the CSV to 10 digits


def test_reading_advances_a_progress_bar_over_the_messages(tmp_path: Path) -> None:
    import io

    from rangedock.cli.progress import Progress

    log = read_log(LIAS)
    path = write_bag(log, tmp_path / "p.mcap")
    stream = io.StringIO()
    bars: list[Progress] = []

    def factory(total: int, label: str) -> Progress:
        bars.append(Progress(total, label, enabled=True, stream=stream))
        return bars[-1]

    read_bag(path, **TOPICS, anchor=1, progress=factory)
    n = log.n_rows + len(np.unique(log.t))  # the ranges, and one odometry message per distinct time
    assert len(bars) == 1 and bars[0].total == n and bars[0].done == n
    assert stream.getvalue().rstrip().endswith("done") and f"{n}/{n} messages" in stream.getvalue()


def test_a_navigator_fed_tick_by_tick_is_reproduced_by_the_replay_of_its_input_topic(tmp_path: Path) -> None:
    # what the node does: one navigator tick per period, None when no range arrived, and the
    # input topic records exactly what each tick was fed
    from rangedock.navigator import DockingNavigator

    params = dataclasses.replace(load_scenario("fig2d").params, terminal_distance=0.0)
    nav = DockingNavigator(params, estimator=make_estimator("recommended", params), max_rejections=10_000)
    rng = np.random.default_rng(7)
    q = np.array([30.0, -10.0])
    rows, estimates = [], []
    d0 = float(np.linalg.norm(q))
    u = nav.start(d0)
    rows.append([0.0, d0, 0.0, 0.0])
    estimates.append(nav.estimate.copy())
    for k in range(1, 600):
        phi = params.period * u + rng.normal(0.0, 0.002, 2)
        q = q + phi
        d = None if k % 5 == 2 else float(np.linalg.norm(q) + rng.normal(0.0, 0.05))
        u = nav.step(d, phi)
        rows.append([k * params.period, math.nan if d is None else d, *phi])
        estimates.append(nav.estimate.copy())
    msgs = [("/in", "std_msgs/msg/Float64MultiArray", 0, _input(r, INPUT_LABELS[0])) for r in rows]
    log = read_bag(_bag(tmp_path / "node.mcap", msgs), input_topic="/in")
    result = replay(log, estimator="recommended", params=params)
    np.testing.assert_allclose(result.estimate, np.array(estimates), rtol=0, atol=1e-9)
    assert np.linalg.norm(result.estimate[-1] - q) < np.linalg.norm(result.estimate[0] - q)  # it localised
