"""The ROS 2 docking node (docs/ros.md).

:mod:`rangedock.ros.core` holds everything the node does that needs no ROS: its parameters and
their rules, the checks of incoming messages, and one control tick (the navigator fed with the
newest usable range and the odometry since the previous tick). :mod:`rangedock.ros.node` is the
thin rclpy node around it; rclpy is imported only there, when the node is built, so this
package imports without a ROS installation. :mod:`rangedock.ros.wheels` makes a virtual
environment with the unofficial ``ros-*`` PyPI wheels (for tests and benchmarks; a sourced ROS 2
install does not need it).
"""

from __future__ import annotations

__all__ = ["core", "node", "wheels"]
