"""Fly the real docking node against a simulated vehicle over ROS 2, and record the flight.

Run by tests/ros/test_node_flight.py with the Python of the wheel environment
(rangedock.ros.wheels), inside a private network namespace (``unshare -n``, ``lo`` up): DDS
binds every interface, and the namespace keeps it, and parallel runs, to themselves.

It starts ``python -m rangedock ros2`` (the node, its own process) with the scenario's gains,
and in this process

* a test vehicle node: every 10 ms it integrates the last ``cmd_vel``, publishes ``odom``
  (nav_msgs/Odometry: the start position plus the displacements measured by the scenario's
  odometry sensor model), every 50 ms, halfway between the node's ticks, ``range``
  (sensor_msgs/Range: the 3D distance through the scenario's range sensor model), ``truth``
  (geometry_msgs/PoseStamped, the true position) and, every 100 ms, ``relative_height`` (std_msgs/Float64);
* a burst of bad messages 3 s after the node starts running: ranges that are NaN, negative,
  stale (stamped 10 s ago) or in a wrong frame, and odometry positions that are NaN;
* a recorder: every topic above and the node's outputs, written as they arrive (serialized
  CDR, as received) into an mcap bag with rosbags' Writer.

It stops when the node reports DOCKED (plus 0.5 s) or at the time limit, stops the node, and
writes a JSON summary (what was sent, the node's last status, the published landmark
estimates and inputs) for the test to check.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Topics recorded: name -> type. The node is named ``docking``.
NODE = "docking"
TOPICS: dict[str, str] = {
    "/range": "sensor_msgs/msg/Range",
    "/odom": "nav_msgs/msg/Odometry",
    "/truth": "geometry_msgs/msg/PoseStamped",
    "/relative_height": "std_msgs/msg/Float64",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    f"/{NODE}/landmark": "geometry_msgs/msg/PointStamped",
    f"/{NODE}/input": "std_msgs/msg/Float64MultiArray",
    f"/{NODE}/status": "diagnostic_msgs/msg/DiagnosticArray",
}

#: The bad messages of the burst, by the reason the node should give: how many of each.
BURST: dict[str, int] = {
    "range non-finite": 5,
    "range negative": 5,
    "range stale": 5,
    "range wrong frame": 5,
    "odometry non-finite": 5,
}

RANGE_FRAME = "uwb_tag"
STEP = 0.01  # the vehicle's step [s]
RANGE_EVERY = 5  # a range every 5 steps: 20 Hz, the node's rate (one range per tick)
#: Steps after the node's tick (its cmd_vel's arrival) at which the ranges are published: halfway
#: between two ticks. Two 20 Hz timers in two processes keep the phase they started with; one
#: that put the ranges on the ticks themselves left a fifth of the ticks without a range and gave
#: two to others on a loaded machine, as the wake-ups fell either side. A UWB tag triggered by the
#: flight computer ranges in step with its loop in the same way.
RANGE_PHASE = 2


def _stamp(msg: Any, t: float) -> None:
    msg.header.stamp.sec = int(math.floor(t))
    msg.header.stamp.nanosec = int(round((t - math.floor(t)) * 1e9)) % 1_000_000_000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", required=True, type=Path)
    ap.add_argument("--bag", required=True, type=Path)
    ap.add_argument("--summary", required=True, type=Path)
    ap.add_argument("--time-limit", type=float, default=60.0)
    args = ap.parse_args(argv)

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import Range
    from std_msgs.msg import Float64, Float64MultiArray

    from rangedock.sim.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    rng = np.random.default_rng(scenario.seed)
    landmark = scenario.landmark.position(0, 0.0)
    height = float(scenario.uav_start[2] - landmark[2])

    node_cmd = [sys.executable, "-m", "rangedock", "ros2", "--ros-args", "-r", f"__node:={NODE}",
                "-p", f"scenario:={args.scenario}", "-p", f"range_frame:={RANGE_FRAME}"]
    node_log = args.summary.with_suffix(".node.log")
    with open(node_log, "w") as log:
        node_proc = subprocess.Popen(node_cmd, stdout=log, stderr=subprocess.STDOUT)

    rclpy.init()
    vehicle = Node("test_vehicle")
    typestore = get_typestore(Stores.ROS2_KILTED)
    writer = Writer(args.bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                   for topic, msgtype in TOPICS.items()}
    counts = dict.fromkeys(TOPICS, 0)

    def recorder(topic: str) -> Any:
        conn = connections[topic]

        def write(data: bytes) -> None:
            writer.write(conn, time.time_ns(), data)
            counts[topic] += 1

        return write

    state: dict[str, Any] = {"command": np.zeros(3), "status": {}, "status_name": "", "running_since": None,
                             "docked_at": None, "landmarks": [], "inputs": []}
    reliable = QoSProfile(depth=100)
    types = {"/range": Range, "/odom": Odometry, "/truth": PoseStamped, "/relative_height": Float64,
             "/cmd_vel": TwistStamped, f"/{NODE}/landmark": PointStamped, f"/{NODE}/input": Float64MultiArray,
             f"/{NODE}/status": DiagnosticArray}
    for topic, cls in types.items():
        qos = qos_profile_sensor_data if topic in ("/range", "/odom", "/relative_height") else reliable
        vehicle.create_subscription(cls, topic, recorder(topic), qos, raw=True)

    def on_cmd(msg: Any) -> None:
        v = msg.twist.linear
        state["command"] = np.array([v.x, v.y, v.z])
        state["ticked"] = True

    def on_status(msg: Any) -> None:
        values = {kv.key: kv.value for kv in msg.status[0].values}
        state["status"] = values
        name = values.get("status", "")
        now = time.monotonic()
        if name == "RUNNING" and state["running_since"] is None:
            state["running_since"] = now
        if name == "DOCKED" and state["docked_at"] is None:
            state["docked_at"] = now

    def on_landmark(msg: Any) -> None:
        p = msg.point
        state["landmarks"].append([msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, p.x, p.y, p.z])

    def on_input(msg: Any) -> None:
        state["inputs"].append(list(msg.data))
        state["input_label"] = msg.layout.dim[0].label if msg.layout.dim else ""

    vehicle.create_subscription(TwistStamped, "/cmd_vel", on_cmd, 10)
    vehicle.create_subscription(DiagnosticArray, f"/{NODE}/status", on_status, reliable)
    vehicle.create_subscription(PointStamped, f"/{NODE}/landmark", on_landmark, reliable)
    vehicle.create_subscription(Float64MultiArray, f"/{NODE}/input", on_input, reliable)
    pub_range = vehicle.create_publisher(Range, "/range", qos_profile_sensor_data)
    pub_odom = vehicle.create_publisher(Odometry, "/odom", qos_profile_sensor_data)
    pub_truth = vehicle.create_publisher(PoseStamped, "/truth", reliable)
    pub_height = vehicle.create_publisher(Float64, "/relative_height", qos_profile_sensor_data)

    position = np.array(scenario.uav_start, dtype=float)  # the truth
    odometry = position.copy()  # what the odometry reports (frame odom, origin where the world's is)
    sim = {"k": 0, "burst": [], "sent_bad": dict.fromkeys(BURST, 0), "phase": 0, "phased": False, "ranges": 0}

    def range_msg(value: float, t: float, frame: str = RANGE_FRAME) -> Any:
        msg = Range()
        _stamp(msg, t)
        msg.header.frame_id = frame
        msg.radiation_type = Range.INFRARED + 1  # 2: not ultrasound nor infrared (UWB)
        msg.field_of_view = math.pi
        msg.min_range = 0.0
        msg.max_range = 100.0
        msg.range = float(value)
        return msg

    def odom_msg(p: Any, t: float, frame: str = "odom") -> Any:
        msg = Odometry()
        _stamp(msg, t)
        msg.header.frame_id = frame
        msg.child_frame_id = "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = (float(v) for v in p)
        msg.pose.pose.orientation.w = 1.0
        return msg

    def step() -> None:
        nonlocal position, odometry
        k = sim["k"]
        sim["k"] = k + 1
        t = time.time()
        true_move = STEP * state["command"]
        position = position + true_move
        measured = np.array(scenario.odometry_sensor.measure_odometry(true_move, k, k * STEP, rng))
        measured[2] = true_move[2]  # the height from the altimeter, as the altitude hold keeps it
        odometry = odometry + measured
        pub_odom.publish(odom_msg(odometry, t))
        truth = PoseStamped()
        _stamp(truth, t)
        truth.header.frame_id = "world"
        truth.pose.position.x, truth.pose.position.y, truth.pose.position.z = (float(v) for v in position)
        truth.pose.orientation.w = 1.0
        pub_truth.publish(truth)
        if not sim["phased"] and state.get("ticked"):  # the node's first tick: range between ticks from now on
            sim["phase"], sim["phased"] = (k + RANGE_PHASE) % RANGE_EVERY, True
        if k % RANGE_EVERY == sim["phase"]:
            true_range = float(np.linalg.norm(position - landmark))
            r = scenario.range_sensor.measure_range(true_range, sim["ranges"], k * STEP, rng)
            sim["ranges"] += 1
            if r is not None and math.isfinite(r):
                pub_range.publish(range_msg(r, t))
        if k % 10 == 0:
            pub_height.publish(Float64(data=height))
        if sim["burst"]:
            reason = sim["burst"].pop(0)
            sim["sent_bad"][reason] += 1
            if reason == "range non-finite":
                pub_range.publish(range_msg(math.nan, t))
            elif reason == "range negative":
                pub_range.publish(range_msg(-1.0, t))
            elif reason == "range stale":
                pub_range.publish(range_msg(5.0, t - 10.0))
            elif reason == "range wrong frame":
                pub_range.publish(range_msg(5.0, t, frame="other_tag"))
            else:
                pub_odom.publish(odom_msg(odometry + math.nan, t))

    vehicle.create_timer(STEP, step)
    start = time.monotonic()
    burst_sent = False
    outcome = "time limit"
    try:
        while time.monotonic() - start < args.time_limit:
            rclpy.spin_once(vehicle, timeout_sec=0.005)
            if node_proc.poll() is not None:
                outcome = f"node exited with {node_proc.returncode}"
                break
            since = state["running_since"]
            if not burst_sent and since is not None and time.monotonic() - since > 3.0:
                burst_sent = True
                sim["burst"] = [reason for reason, n in BURST.items() for _ in range(n)]
                sim["burst"] = sim["burst"][::2] + sim["burst"][1::2]  # interleave the reasons
            if state["docked_at"] is not None and time.monotonic() - state["docked_at"] > 0.5:
                outcome = "docked"
                break
        # one more status after the flight, so the counts include the whole burst
        deadline = time.monotonic() + 1.5
        seen = len(state["landmarks"])
        while time.monotonic() < deadline:
            rclpy.spin_once(vehicle, timeout_sec=0.05)
    finally:
        if node_proc.poll() is None:
            node_proc.send_signal(signal.SIGINT)
            try:
                node_proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                node_proc.kill()
                node_proc.wait()
        writer.close()
        vehicle.destroy_node()
        rclpy.try_shutdown()
    summary = {
        "outcome": outcome,
        "flight_s": (state["docked_at"] or time.monotonic()) - (state["running_since"] or start),
        "node_exit": node_proc.returncode,
        "node_log": node_log.read_text()[-4000:],
        "status": state["status"],
        "sent_bad": sim["sent_bad"],
        "landmark_truth": [float(v) for v in landmark],
        "final_position": [float(v) for v in position],
        "final_odometry": [float(v) for v in odometry],
        "start_odometry": [float(v) for v in scenario.uav_start],
        "landmarks": state["landmarks"],
        "landmarks_during_flight": seen,
        "inputs": state["inputs"],
        "input_label": state.get("input_label", ""),
        "recorded": counts,
        "topics": TOPICS,
        "range_frame": RANGE_FRAME,
        "domain": os.environ.get("ROS_DOMAIN_ID", ""),
    }
    args.summary.write_text(json.dumps(summary))
    return 0 if outcome == "docked" else 1


if __name__ == "__main__":
    sys.exit(main())
