"""Run ``rangedock ros2 uwb`` on an emulated LinkTrack and record what it publishes (JSON to stdout).

Run by tests/ros/test_uwb_node.py with the wheel environment's Python inside ``unshare -n``. The
module is tests/vehicle/uwb_emulator.py on a pty: 40 NodeFrame3 of a circling vehicle's ranges to
anchors 3 (ours) and 4, then one reading of "no distance", then the module is unplugged; a
subscriber in this process records every sensor_msgs/Range on /range.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "vehicle"))
from uwb_emulator import ModuleEmulator, circle_ranges  # noqa: E402


def main() -> None:
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Range

    emu = ModuleEmulator(frame="node_frame3", seed=5)
    node_p = subprocess.Popen(
        [sys.executable, "-m", "rangedock", "ros2", "uwb", "--ros-args", "-p", f"port:={emu.path}",
         "-p", "protocol:=nlink", "-p", "anchor:=3"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rclpy.init()
    sub_node = rclpy.create_node("uwb_listener")
    got: list[dict] = []

    def on_range(msg: Range) -> None:
        got.append({"range": msg.range if math.isfinite(msg.range) else str(msg.range), "frame": msg.header.frame_id,
                    "min": msg.min_range, "max": msg.max_range, "type": msg.radiation_type,
                    "stamp": msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, "t": time.time()})

    sub_node.create_subscription(Range, "range", on_range, qos_profile_sensor_data)
    deadline = time.monotonic() + 30
    while sub_node.count_publishers("range") == 0 and time.monotonic() < deadline:
        rclpy.spin_once(sub_node, timeout_sec=0.05)
    time.sleep(1.0)  # discovery both ways
    truth = circle_ranges(40, seed=3)
    sent = []
    for d in truth:
        emu.send({3: float(d), 4: float(d) + 1.0})
        sent.append(round(float(d), 3))
        end = time.monotonic() + 0.05
        while time.monotonic() < end:
            rclpy.spin_once(sub_node, timeout_sec=0.01)
    emu.send({3: 0.0})
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(sub_node, timeout_sec=0.02)
    emu.unplug()
    t_unplug = time.monotonic()
    try:
        _, err = node_p.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        node_p.kill()
        _, err = node_p.communicate()
    t_exit = time.monotonic()
    sub_node.destroy_node()
    rclpy.try_shutdown()
    json.dump({"sent": sent, "got": got, "returncode": node_p.returncode, "stderr": err,
               "exit_after_unplug_s": t_exit - t_unplug, "port": emu.path}, sys.stdout)
    os._exit(0)


if __name__ == "__main__":
    main()
