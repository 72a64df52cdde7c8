"""The rclpy docking node: ``rangedock ros2 [--ros-args ...]`` (docs/ros.md).

Subscribes to ``range`` (sensor_msgs/Range) and ``odom`` (nav_msgs/Odometry), both with the
sensor-data QoS (best effort, which also matches reliable publishers), and in planar mode
without a ``relative_height`` parameter to ``relative_height`` (std_msgs/Float64). A timer at
the period T runs one :meth:`rangedock.ros.core.DockingCore.tick` and publishes

* ``cmd_vel`` (geometry_msgs/TwistStamped, in the odometry frame),
* ``~/landmark`` (geometry_msgs/PointStamped, the landmark estimate, odometry frame),
* ``~/input`` (std_msgs/Float64MultiArray, what the navigator was fed this tick:
  ``[t_s, distance_m, dx_m, dy_m(, dz_m)]``, distance nan when none; label in
  ``layout.dim[0].label``), so that a recorded flight can be replayed exactly;

and ``~/status`` (diagnostic_msgs/DiagnosticArray) once a second and whenever the navigator's
status changes. All logic is in :mod:`rangedock.ros.core`; this module converts messages.
rclpy and the message packages are imported when the node is built, never at import time.
"""

from __future__ import annotations

import collections
import math
import signal
import time
from collections.abc import Callable, Sequence
from typing import Any

from ..errors import ParameterError
from .core import INPUT_LABELS, PARAMETERS, DockingCore, NodeConfig, diagnostic_level

__all__ = ["NODE_NAME", "make_node", "main", "require_rclpy", "spin"]

#: The node's default name (``--ros-args -r __node:=other`` renames it).
NODE_NAME = "rangedock_docking"

#: Parameters every rclpy node declares itself.
_RCLPY_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})

_MISSING = (
    "rangedock ros2 needs rclpy and the message packages std_msgs, sensor_msgs, geometry_msgs, nav_msgs, "
    "diagnostic_msgs: source a ROS 2 install (Jazzy or Kilted) before running it, or install the ros2 "
    "extra (pip install 'rangedock[ros2]') in a virtual environment of its own (docs/ros.md)"
)


def require_rclpy() -> Any:
    """Import rclpy (and check the message packages), or raise ImportError saying what to install."""
    try:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401
        from geometry_msgs.msg import PointStamped, TwistStamped  # noqa: F401
        from nav_msgs.msg import Odometry  # noqa: F401
        from sensor_msgs.msg import Range  # noqa: F401
        from std_msgs.msg import Float64MultiArray  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"{_MISSING} (missing: {exc.name or exc})") from None
    return rclpy


def make_node(name: str = NODE_NAME, **node_options: Any) -> Any:
    """Build the docking node (rclpy must be initialised). Bad parameters raise
    :class:`~rangedock.errors.ParameterError` (or ScenarioError) naming the rule."""
    require_rclpy()
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PointStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import Range
    from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

    class DockingNode(Node):  # type: ignore[misc]
        """The node; ``core`` holds the state, ``tick_costs`` the last ticks' costs [s]."""

        def __init__(self) -> None:
            super().__init__(name, automatically_declare_parameters_from_overrides=True, **node_options)
            for pname, (default, description) in PARAMETERS.items():
                if not self.has_parameter(pname):
                    from rcl_interfaces.msg import ParameterDescriptor

                    self.declare_parameter(pname, default, ParameterDescriptor(description=description))
            values = {
                n: p.value for n, p in self.get_parameters_by_prefix("").items()
                if n not in _RCLPY_PARAMETERS and not n.startswith("qos_overrides.")
            }
            config = NodeConfig.from_parameters(values)
            problem = config.safety_problem()
            if problem:
                raise ParameterError(f"the node would command a vehicle unsafely: {problem}")
            self.core = DockingCore(config)
            self.tick_costs: collections.deque[float] = collections.deque(maxlen=10_000)
            self._frame = config.odom_frame
            self._label = INPUT_LABELS[config.dimension]
            self._status_name = ""
            self.create_subscription(Range, "range", self._on_range, qos_profile_sensor_data)
            self.create_subscription(Odometry, "odom", self._on_odom, qos_profile_sensor_data)
            if config.planar and config.relative_height is None:
                self.create_subscription(Float64, "relative_height", self._on_height, qos_profile_sensor_data)
            reliable = QoSProfile(depth=100)
            self._cmd = self.create_publisher(TwistStamped, "cmd_vel", 10)
            self._landmark = self.create_publisher(PointStamped, "~/landmark", reliable)
            self._input = self.create_publisher(Float64MultiArray, "~/input", reliable)
            self._status = self.create_publisher(DiagnosticArray, "~/status", 10)
            self._msg_types = (TwistStamped, PointStamped, Float64MultiArray, MultiArrayDimension,
                               DiagnosticArray, DiagnosticStatus, KeyValue)
            self.create_timer(config.params.period, self._on_tick)
            self.create_timer(1.0, self.publish_status)
            p = config.params
            self.get_logger().info(
                f"docking: {config.dimension}D{' planar' if config.planar else ''}, T = {p.period:g} s, "
                f"U = {p.max_speed:g} m/s, estimator {config.estimator}"
                + (f", scenario {config.scenario}" if config.scenario else "")
            )

        def _now(self) -> float:
            return float(self.get_clock().now().nanoseconds) * 1e-9

        # -- subscriptions ------------------------------------------------------------------
        def _on_range(self, msg: Any) -> None:
            now = self._now()
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            if stamp == 0.0:
                stamp = now  # an unstamped reading: taken as received now
            self.core.on_range(msg.range, stamp, now, frame_id=msg.header.frame_id, min_range=msg.min_range,
                               max_range=msg.max_range)

        def _on_odom(self, msg: Any) -> None:
            p = msg.pose.pose.position
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.core.on_odometry((p.x, p.y, p.z), stamp or self._now(), frame_id=msg.header.frame_id)

        def _on_height(self, msg: Any) -> None:
            self.core.on_relative_height(msg.data)

        # -- the tick -----------------------------------------------------------------------
        def _on_tick(self) -> None:
            start = time.perf_counter()
            stamp = self.get_clock().now()
            tick = self.core.tick(float(stamp.nanoseconds) * 1e-9)
            header_stamp = stamp.to_msg()
            twist_t, point_t, array_t, dim_t = self._msg_types[:4]
            cmd = twist_t()
            cmd.header.stamp = header_stamp
            cmd.header.frame_id = self._frame
            cmd.twist.linear.x, cmd.twist.linear.y, cmd.twist.linear.z = (float(v) for v in tick.command)
            self._cmd.publish(cmd)
            if tick.fed:
                point = point_t()
                point.header.stamp = header_stamp
                point.header.frame_id = self._frame
                point.point.x, point.point.y, point.point.z = (float(v) for v in tick.landmark)
                self._landmark.publish(point)
                row = array_t()
                row.layout.dim = [dim_t(label=self._label, size=len(self._label.split(",")), stride=1)]
                row.data = tick.input_row()
                self._input.publish(row)
            status = self.core.navigator.status.name
            if status != self._status_name:
                self._status_name = status
                self.publish_status()
            self.tick_costs.append(time.perf_counter() - start)

        def publish_status(self) -> None:
            array_t, status_t, kv_t = self._msg_types[4:]
            core = self.core
            st = status_t()
            st.level = bytes([diagnostic_level(core.navigator.status)])
            st.name = f"{self.get_name()}: docking"
            st.message = core.navigator.status.value
            st.hardware_id = self.get_fully_qualified_name()
            values = core.status_values()
            costs = sorted(self.tick_costs)
            median = costs[len(costs) // 2] * 1e3 if costs else math.nan
            values.append(("tick_cost_median_ms", f"{median:.4f}"))
            st.values = [kv_t(key=k, value=v) for k, v in values]
            msg = array_t()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.status = [st]
            self._status.publish(msg)

    return DockingNode()


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until it is interrupted (Ctrl-C, SIGTERM or SIGHUP): ``args`` are ROS arguments
    (``["--ros-args", "-p", "scenario:=fig2d"]``). Returns 0."""
    spin(make_node, args)
    return 0


def spin(factory: Callable[[], Any], args: Sequence[str] | None = None, *,
         done: Callable[[Any], bool] | None = None, period: float = 0.1) -> Any:
    """Initialise rclpy with the ROS ``args``, build the node ``factory()`` and spin it until a
    signal (Ctrl-C, SIGTERM, SIGHUP), rclpy's shutdown or ``done(node)``; then destroy it and shut
    rclpy down. Returns the node (None if building it failed with an error, which is raised)."""
    rclpy = require_rclpy()
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    # SIGINT and SIGTERM only set a flag, read between two executor passes (at most 0.1 s
    # apart): an exception raised by a handler in the middle of a callback, or rclpy's own
    # handler shutting the context down under one, would end the node with an error instead
    # (and SIGINT works also when the shell started the node with it ignored).
    stop: list[int] = []

    def request_stop(signum: int, frame: Any) -> None:
        stop.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok() and not (done is not None and done(node)):
            executor.spin_once(timeout_sec=period)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return node
