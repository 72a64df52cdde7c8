"""Fly a real flight stack over MAVLink (docs/flight.md).

Layer 8, beside ``replay``: it builds on the on-board loop (``onboard``, ``navigator``), the
physics gate (``gate``), the simulated sensors (``sim.sensors``, for the ``sim`` range source),
the log format's first line (``io.logs``) and the UWB modules' decoders and serial port
(``io.uwb``); nothing below imports it.

Modules
-------
``contract``
    The link contract: :class:`~rangedock.vehicle.contract.VehicleLink`, what the on-board loop
    talks to (vehicle clock, odometry samples, velocity command, heartbeat watch, counters), and
    :class:`~rangedock.vehicle.contract.MessageLink`, what an autopilot and the range sources on
    the bus take (the vehicle's messages in and out, COMMAND_LONG, the EKF origin, the truth).
``link``
    :class:`~rangedock.vehicle.link.MavlinkLink`, the contract over pymavlink (each message of the
    autopilot handled by an entry of a table), and the pure pieces that make a flight the same at
    any simulator speed-up (:class:`~rangedock.vehicle.link.ControlClock`,
    :class:`~rangedock.vehicle.link.Odometer`).
``connection``, ``frames``, ``truth``
    The connection string checked and pymavlink opened quietly; local frames (NED from a global
    position, body to NED); the simulator's truth in the EKF's local frame.
``autopilot``
    :class:`~rangedock.vehicle.autopilot.Autopilot`: what differs between flight stacks (mode
    names, arming, take-off, the mode in which an outside computer may command velocity, the
    hold mode), the take-off sequence (:meth:`~rangedock.vehicle.autopilot.Autopilot.launch`),
    chosen from the heartbeat by :func:`~rangedock.vehicle.autopilot.detect`.
``ardupilot``, ``px4``
    :class:`~rangedock.vehicle.ardupilot.ArduPilot` (Copter, GUIDED) and
    :class:`~rangedock.vehicle.px4.Px4` (OFFBOARD; docs/px4.md).
``sources``, ``uwb``
    Range sources: ``sim`` (SITL's true position through rangedock's UWB model), ``mavlink``
    (DISTANCE_SENSOR of one sensor), a target vehicle, and ``uwb`` (a UWB module on this
    computer's serial port; with the DISTANCE_SENSOR bridge and raw recording: docs/uwb.md).
``fly``
    :func:`~rangedock.vehicle.fly.fly`, the flight loop with its failsafes and flight log.
``sitl``, ``px4_sitl``
    Launchers of ArduCopter SITL and PX4 SITL (SIH).

pymavlink is optional (extra ``rangedock[mavlink]``): it is imported when a link is opened.
"""

from __future__ import annotations

__all__: list[str] = []
