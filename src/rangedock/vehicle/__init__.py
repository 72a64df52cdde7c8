"""Fly a real flight stack over MAVLink (docs/flight.md).

Layer 8, beside ``replay``: it builds on the on-board loop (``onboard``, ``navigator``) and on
the simulated sensors (``sim.sensors``) and log writer (``io``), and nothing below imports it.

Modules
-------
``link``
    :class:`~rangedock.vehicle.link.VehicleLink`, the small interface the on-board loop talks to
    (vehicle clock, odometry, truth, velocity command, heartbeat watch), its MAVLink
    implementation :class:`~rangedock.vehicle.link.MavlinkLink` over pymavlink, and the pure
    pieces that make a flight the same at any simulator speed-up (:class:`ControlClock`,
    :class:`Odometer`).
``autopilot``
    :class:`~rangedock.vehicle.autopilot.Autopilot`: what differs between flight stacks (mode
    names, arming, take-off, the mode in which an outside computer may command velocity, the
    hold mode), chosen from the heartbeat by :func:`~rangedock.vehicle.autopilot.detect`.
``ardupilot``
    :class:`~rangedock.vehicle.ardupilot.ArduPilot` (Copter, GUIDED).
``sources``
    Range sources: ``sim`` (SITL's true position through rangedock's UWB model), ``mavlink``
    (DISTANCE_SENSOR of one id) and a target vehicle.
``fly``
    :func:`~rangedock.vehicle.fly.fly`, the flight loop with its failsafes and flight log.
``sitl``
    :class:`~rangedock.vehicle.sitl.ArduCopterSitl`, a launcher for ArduCopter SITL.

pymavlink is optional (extra ``rangedock[mavlink]``): it is imported when a link is opened.
"""

from __future__ import annotations

__all__: list[str] = []
