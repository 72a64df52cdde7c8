"""Driver of the SITL flight tests, run inside a private network namespace.

``python sitl_driver.py CASE OUT.json [SITL_DIR]`` starts ArduCopter SITL (no GPS: optical flow,
as in the paper; 20x real time), puts a TCP proxy between it and rangedock (on 127.0.0.1: the
proxy watches both directions, can cut the link or inject corrupted bytes), flies one case and
writes what it measured as JSON. The test (tests/vehicle/test_sitl_flights.py) runs it with
``unshare -n sh -c 'ip link set lo up && exec python sitl_driver.py ...'`` because SITL binds
every interface, and asserts on the JSON.

A second MAVLink client on SITL's second port (5762) is the observer (true position and speed
from SIM_STATE, the mode from the heartbeat) and, in the mode-change case, the pilot.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from rangedock.vehicle.link import MavlinkLink  # noqa: E402
from rangedock.vehicle.sitl import DEFAULT_HOME, ArduCopterSitl  # noqa: E402
from rangedock.vehicle.sources import RangeReading, RangeSource, SimRange  # noqa: E402

SPEEDUP = 20
ORIGIN = ",".join(f"{x}" for x in DEFAULT_HOME[:3])
PROXY_PORT = 6760
T = 0.1


class Sitl(ArduCopterSitl):
    """ArduCopterSitl that is stopped with SIGKILL at the end of a case. An armed ArduCopter SITL
    takes SIGTERM (a handler of its own) but does not exit (measured: still running 8 s later), so
    ``stop`` waited out its 5 s before killing it: that was most of each case's time. Nothing of
    the process is kept after a case (-w wipes its parameters, its folder is removed)."""

    def __exit__(self, *exc: object) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
        self.stop()


class Proxy:
    """TCP proxy 127.0.0.1:PROXY_PORT <-> SITL, parsing both directions."""

    def __init__(self, upstream: int) -> None:
        self.upstream = upstream
        self.cut = False
        self.inject_every: float | None = None  # wall seconds between garbage bursts
        self.injected = 0
        self.vehicle_time = math.nan
        self.mode_changes: list[tuple[float, int]] = []  # (vehicle time, custom_mode) as heartbeats pass
        # (vehicle time at arrival, vx, vy, vz, rangedock's own stamp time_boot_ms / 1000): forwarded,
        # sent before the cut but read by us after it (inflight), and sent after the cut (dropped)
        self.commands: list[tuple[float, float, float, float, float]] = []
        self.dropped: list[tuple[float, float, float, float, float]] = []
        self.inflight: list[tuple[float, float, float, float, float]] = []  # sent before the cut, read after
        self.cut_t = math.nan
        self._inflight = 0
        self._lock = threading.Lock()
        self._rng = random.Random(1)
        self._last_inject = time.monotonic()
        self._client: socket.socket | None = None
        self._mode: int | None = None
        self._down = mavlink2.MAVLink(None)
        self._down.robust_parsing = True
        self._up = mavlink2.MAVLink(None)
        self._up.robust_parsing = True
        self.bridge: tuple[float, float, float] | None = None  # landmark NED of the emulated UWB bridge
        self.bridge_id = 7
        self.bridged = 0
        self._bridge_t = -math.inf
        # a UWB bridge on the companion computer: the vehicle's system, MAV_COMP_ID_ONBOARD_COMPUTER, a
        # custom orientation (rangedock fly's defaults, which no autopilot reads as a height or obstacle)
        self._enc = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
        self.bridge_orientation = 100
        self.rangefinder = 0  # DISTANCE_SENSOR of the autopilot's own rangefinder forwarded to rangedock
        self._vehicle: socket.socket | None = None
        self._gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)  # a ground station on the link
        self._truth: Any = None
        self.module: Any = None  # a ModuleEmulator (uwb_emulator.py) fed the true range at 10 Hz of vehicle time
        self.module_landmark: tuple[float, float, float] | None = None
        self.module_anchor = 3
        self.module_frames: list[tuple[float, float]] = []  # (vehicle time, true range) as written
        self._module_t = -math.inf
        self.routed: list[tuple[float, int, int, int, int]] = []  # bridge DISTANCE_SENSOR: t, cm, quality, sys, comp
        self._route_q: list[bytes] = []
        self._srv = socket.socket()
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind(("127.0.0.1", PROXY_PORT))
        self._srv.listen(1)
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        client, _ = self._srv.accept()
        self._client = client
        vehicle = socket.create_connection(("127.0.0.1", self.upstream))
        self._vehicle = vehicle
        for sock in (client, vehicle):  # no Nagle: a 40 ms wall delay is 0.8 s of vehicle time at 20x
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        threading.Thread(target=self._pipe, args=(vehicle, client, True), daemon=True).start()
        threading.Thread(target=self._pipe, args=(client, vehicle, False), daemon=True).start()

    def cut_link(self) -> None:
        """Cut both directions at once. The cut is atomic with the forwarding (one lock): every
        vehicle byte is either forwarded before it or never, and ``cut_t`` is the vehicle time
        of the last message forwarded. The bytes already waiting in our socket from rangedock at
        that instant (FIONREAD) were sent before the cut; only what follows them was sent after
        (``dropped``), whatever the delay before our thread reads them on a loaded machine."""
        with self._lock:
            self.cut = True
            self.cut_t = self.vehicle_time
            self._inflight = int.from_bytes(
                fcntl.ioctl(self._client.fileno(), termios.FIONREAD, b"\0\0\0\0"), "little")

    def _pipe(self, src: socket.socket, dst: socket.socket, down: bool) -> None:
        while True:
            try:  # wait outside the lock; read, classify and forward inside it (see cut_link)
                if not select.select([src], [], [], 1.0)[0]:
                    continue
            except (OSError, ValueError):
                return
            with self._lock:
                try:
                    data = src.recv(65536)
                except OSError:
                    return
                if not data:
                    return
                if down:
                    if self.cut:
                        continue
                    data = self._down_chunk(data)
                elif self.cut:  # the bytes left from before the cut were in flight, the rest is dropped
                    n = min(self._inflight, len(data))
                    self._inflight -= n
                    self._commands(data[:n], self.inflight)
                    self._commands(data[n:], self.dropped)
                    continue
                else:
                    self._commands(data, self.commands)
                try:
                    dst.sendall(data)
                except OSError:
                    if not down:
                        return
                    # rangedock has gone: go on reading the vehicle's side (and dropping it), or
                    # SITL, its link unread, slows to a third of its speed while the vehicle is watched
                    dst = _Discard()

    def _commands(self, data: bytes, into: list[tuple[float, float, float, float, float]]) -> None:
        for msg in self._up.parse_buffer(data) or []:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                into.append((self.vehicle_time, msg.vx, msg.vy, msg.vz, msg.time_boot_ms / 1000.0))

    def _down_chunk(self, data: bytes) -> bytes:
        for msg in self._down.parse_buffer(data) or []:
            kind = msg.get_type()
            if hasattr(msg, "time_boot_ms") and kind != "DISTANCE_SENSOR":
                self.vehicle_time = msg.time_boot_ms / 1000.0
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.custom_mode != self._mode:
                self._mode = msg.custom_mode
                self.mode_changes.append((self.vehicle_time, int(msg.custom_mode)))
            if kind == "SIM_STATE":
                self._truth = msg
                if self.module is not None and self.vehicle_time - self._module_t >= 0.1:
                    self._module_t = self.vehicle_time
                    self._module_frame()
            if kind == "DISTANCE_SENSOR" and msg.get_srcComponent() == 1:
                self.rangefinder += 1
        if self._route_q and self._down.buf_len() == 0:  # the bridge's messages, between whole frames
            data = data + b"".join(self._route_q)
            self._route_q.clear()
        if self.bridge is not None and self._truth is not None and self._down.buf_len() == 0 \
                and self.vehicle_time - self._bridge_t >= 0.1:  # 10 Hz, between whole frames
            self._bridge_t = self.vehicle_time
            data = data + self._bridge_frame()
        if self.inject_every is not None and time.monotonic() - self._last_inject > self.inject_every:
            self._last_inject = time.monotonic()
            junk = bytes(self._rng.randrange(256) for _ in range(64))
            # a MAVLink 2 start byte followed by garbage, and bare garbage
            data = data + b"\xfd" + junk
            self.injected += len(junk) + 1
        return data

    def _module_frame(self) -> None:
        from rangedock.vehicle.frames import ned_from_global

        lat, lon, alt = DEFAULT_HOME[:3]
        m = self._truth
        p = ned_from_global(m.lat_int, m.lon_int, m.alt, (lat * 1e7, lon * 1e7, alt))
        r = float(np.linalg.norm(p - np.array(self.module_landmark)))
        self.module_frames.append((self.vehicle_time, r))
        self.module.send({self.module_anchor: r, self.module_anchor + 1: r + 3.0}, rssi=-82.0)

    def route(self, port: int) -> None:
        """Listen on ``port`` for a MAVLink client (the UWB bridge) and merge what it sends into the
        stream to rangedock, between whole frames: the MAVLink router of a companion computer."""
        srv = socket.socket()
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind(("127.0.0.1", port))
        srv.listen(1)

        def run() -> None:
            conn, _ = srv.accept()
            parser = mavlink2.MAVLink(None)
            parser.robust_parsing = True
            while True:
                try:
                    data = conn.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() == "BAD_DATA":
                        continue
                    with self._lock:
                        if msg.get_type() == "DISTANCE_SENSOR":
                            self.routed.append((self.vehicle_time, msg.current_distance, msg.signal_quality,
                                                msg.get_srcSystem(), msg.get_srcComponent()))
                        if self.cut:
                            continue
                        packed = bytes(msg.get_msgbuf())
                        if self._client is not None and self._down.buf_len() == 0:
                            try:
                                self._client.sendall(packed)
                            except OSError:  # rangedock has gone: the router keeps the bridge's link
                                continue
                        else:
                            self._route_q.append(packed)

        threading.Thread(target=run, daemon=True).start()

    def _bridge_frame(self) -> bytes:
        from rangedock.vehicle.frames import ned_from_global

        lat, lon, alt = DEFAULT_HOME[:3]
        m = self._truth
        p = ned_from_global(m.lat_int, m.lon_int, m.alt, (lat * 1e7, lon * 1e7, alt))
        r = float(np.linalg.norm(p - np.array(self.bridge)))
        self.bridged += 1
        msg = self._enc.distance_sensor_encode(int(self.vehicle_time * 1000), 10, 20000, int(round(r * 100)), 0,
                                               self.bridge_id, self.bridge_orientation, 255)
        return bytes(msg.pack(self._enc))

    def ask_like_a_ground_station(self, message_id: int, rate_hz: float) -> None:
        """SET_MESSAGE_INTERVAL sent to the vehicle on rangedock's link, as a ground station sharing it
        (through a router) asks for a stream: ArduPilot's intervals are per link, so rangedock gets it too."""
        frame = self._gcs.command_long_encode(1, 1, 511, 0, message_id, 1e6 / rate_hz, 0, 0, 0, 0, 0)
        with self._lock:
            self._vehicle.sendall(bytes(frame.pack(self._gcs)))  # type: ignore[union-attr]


class _Discard:
    """A socket that swallows what it is sent."""

    def sendall(self, data: bytes) -> None:
        pass


class Observer(threading.Thread):
    """A second MAVLink client (SITL's port 5762): truth, speed, mode and the EKF's own position
    against vehicle time."""

    def __init__(self, sitl: ArduCopterSitl, connection: str | None = None) -> None:
        super().__init__(daemon=True)
        self.link = MavlinkLink(connection or sitl.second_connection, heartbeat_timeout=30.0, source_system=250)
        self.link.request_interval(108, 20.0)  # SIM_STATE
        self.link.request_interval(30, 20.0)  # ATTITUDE: a time_boot_ms at 20 Hz
        self.link.request_interval(0, 10.0)
        self.link.request_interval(32, 20.0)  # LOCAL_POSITION_NED: the EKF's estimate, rangedock's odometry
        # t, true north, true east, true speed, mode, EKF north, EKF east (NaN before the EKF's first)
        self.track: list[tuple[float, float, float, float, int, float, float]] = []
        self._origin = None
        self.running = True
        self.lock = threading.Lock()
        self.pending: list[Any] = []

    def run(self) -> None:
        origin_lat, origin_lon, origin_alt = DEFAULT_HOME[:3]
        origin = (origin_lat * 1e7, origin_lon * 1e7, origin_alt)
        from rangedock.vehicle.frames import ned_from_global

        while self.running:
            with self.lock:
                for send in self.pending:
                    self.link.send(send)
                self.pending.clear()
            self.link.pump(0.02)
            g = self.link.true_global()
            hb = self.link.heartbeat
            if g is None or hb is None or not math.isfinite(self.link.vehicle_time):
                continue
            ned = ned_from_global(*g, origin)
            vel = self.link.truth.latest[3]  # type: ignore[index]
            t = self.link.vehicle_time
            ekf = self.link._pos[1] if self.link._pos is not None else (math.nan, math.nan)
            if not self.track or t > self.track[-1][0]:
                self.track.append((t, float(ned[0]), float(ned[1]), float(np.hypot(vel[0], vel[1])),
                                   int(hb.custom_mode), float(ekf[0]), float(ekf[1])))

    def send(self, write: Any) -> None:
        with self.lock:
            self.pending.append(write)

    def stop(self) -> None:
        self.running = False
        self.join(2.0)


def _rangedock(*args: str) -> list[str]:
    return [sys.executable, "-m", "rangedock", "fly", "--connect", f"tcp:127.0.0.1:{PROXY_PORT}",
            f"--origin={ORIGIN}", "--takeoff", "5", "--heartbeat-timeout", "2", *args]


def _wait(cond: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


def _first_command_time(proxy: Proxy) -> float:
    return proxy.commands[0][0] if proxy.commands else math.nan


def _ten_seconds_into_docking(proxy: Proxy, sitl: ArduCopterSitl, result: dict[str, Any]) -> Observer:
    """Start the observer once rangedock has started the vehicle (SITL waits for 5760), and return
    it 10 s of vehicle time after rangedock's first velocity command (``first_command_t``)."""
    _wait(lambda: proxy.vehicle_time > 0, 30)
    observer = Observer(sitl)
    observer.start()
    _wait(lambda: len(proxy.commands) > 0, 60)
    t0 = _first_command_time(proxy)
    result["first_command_t"] = t0
    _wait(lambda: proxy.vehicle_time > t0 + 10.0, 30)  # 10 s of docking
    return observer


class _After(RangeSource):
    """The simulated UWB range, which changes ``after`` vehicle seconds into the flight (``_late``)."""

    name = "sim"

    def __init__(self, inner: SimRange, after: float) -> None:
        self.inner, self.after = inner, after
        self.t0: float | None = None
        self.since: float | None = None  # the sample time it first changed at

    def read(self, sample: Any, k: int) -> RangeReading:
        self.t0 = sample.t if self.t0 is None else self.t0
        if sample.t - self.t0 < self.after:
            return self.inner.read(sample, k)
        self.since = sample.t if self.since is None else self.since
        return self._late(sample, k)

    def _late(self, sample: Any, k: int) -> RangeReading:
        raise NotImplementedError


class _SilentAfter(_After):
    """... stops answering."""

    def _late(self, sample: Any, k: int) -> RangeReading:
        got = self.inner.read(sample, k)
        return RangeReading(None, got.relative_height, got.landmark)


class _BrokenAfter(_After):
    """... raises (a range source with a bug)."""

    def _late(self, sample: Any, k: int) -> RangeReading:
        raise ZeroDivisionError("injected: float division by zero")


class _SendFailsAfter(MavlinkLink):
    """The real link, whose velocity sends fail twice in a row ``after`` vehicle seconds into the
    docking (the socket refusing a write, as a dropped USB link does); everything else works."""

    def __init__(self, *args: Any, after: float, **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.after, self.t0, self.failures, self.since = after, None, 0, None

    def send_velocity(self, velocity_ned: Any) -> None:
        t = self.vehicle_time
        self.t0 = t if self.t0 is None else self.t0
        if t - self.t0 >= self.after and self.failures < 2:
            self.failures += 1
            self.since = t
            from rangedock.errors import LinkError

            raise LinkError("injected: send failed ([Errno 32] Broken pipe)")
        super().send_velocity(velocity_ned)


def in_process(sitl: ArduCopterSitl, result: dict[str, Any], case: str) -> None:
    """In process (the API), something goes wrong 10 s into the docking: the range stops
    (``range_loss``; range timeout 2 s), an error inside the loop (``loop_error``), or a send fails
    twice (``send_failure``); the observer watches the vehicle 10 s more."""
    from rangedock.sim.scenario import load_scenario
    from rangedock.vehicle.autopilot import detect
    from rangedock.vehicle.fly import fly

    scenario = load_scenario("section6_experiment")
    sim = SimRange((30, -20, -5), scenario.range_sensor, seed=1)
    source: RangeSource = sim
    kw: dict[str, Any] = {"log": Path(result["work"]) / f"{case}.csv"}
    if case == "send_failure":
        link: MavlinkLink = _SendFailsAfter(sitl.connection, heartbeat_timeout=2.0, after=10.0)
    elif case == "loop_error":
        link = MavlinkLink(sitl.connection, heartbeat_timeout=2.0)
        source = _BrokenAfter(sim, 10.0)
    else:
        link = MavlinkLink(sitl.connection, heartbeat_timeout=1.0)
        source = _SilentAfter(sim, 10.0)
        kw = {"range_timeout": 2.0}
    observer = Observer(sitl)
    observer.start()
    flight = fly(link, detect(link), scenario.params, source, takeoff=5.0, origin=DEFAULT_HOME[:3], max_time=60.0,
                 **kw)
    result["flight"] = flight.to_dict()
    result["end_t"] = t_end = link.vehicle_time
    result["since"] = getattr(source, "since", None) or getattr(link, "since", None)
    link.close()  # done with it: unread, it would slow SITL while the observer watches
    _wait(lambda: observer.track and observer.track[-1][0] > t_end + 10.0, 30)
    observer.stop()
    result["track"] = observer.track


def target(sitl: ArduCopterSitl, out: Path, sitl_dir: str | None, result: dict[str, Any]) -> None:
    """The landmark is a second SITL (-I 1, with GPS) hovering 3 m up, 14 m north and 9 m east."""
    lat, lon, alt, hdg = DEFAULT_HOME
    north, east = 14.0, 9.0
    home = (lat + north / 111319.49, lon + east / (111319.49 * math.cos(math.radians(lat))), alt, hdg)
    log, js = out.parent / "target.csv", out.parent / "target.json"
    with Sitl(sitl_dir, instance=1, speedup=SPEEDUP, gps=True, home=home, serial1=False) as other:
        proc = subprocess.run(
            [sys.executable, "-m", "rangedock", "fly", "--connect", sitl.connection, f"--origin={ORIGIN}",
             "--takeoff", "5", "--landmark-connect", other.connection, "--landmark-takeoff", "3",
             "--log", str(log), "--json", str(js)],
            capture_output=True, text=True, timeout=180,
        )
    result.update(returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr[-2000:], log=str(log),
                  target_home_ned=[north, east])
    if js.exists():
        result["flight"] = json.loads(js.read_text())


def speedups(out: Path, sitl_dir: str | None) -> dict[str, Any]:
    """The flight at 5x real time; the test compares it with the same flight at 20x, the first of
    ``second_flight`` (paced by the vehicle's clock, it is the same)."""
    flights = {}
    for speedup in (5,):
        with Sitl(sitl_dir, speedup=speedup, gps=False, serial1=False) as sitl:
            js = out.parent / f"speedup{speedup}.json"
            proc = subprocess.run(
                [sys.executable, "-m", "rangedock", "fly", "--connect", sitl.connection, f"--origin={ORIGIN}",
                 "--takeoff", "5", "--landmark-ned", "10,-6,-5", "--json", str(js)],
                capture_output=True, text=True, timeout=120,
            )
            flights[str(speedup)] = {"returncode": proc.returncode, "stderr": proc.stderr[-2000:],
                                     "flight": json.loads(js.read_text()) if js.exists() else None}
    return {"case": "speedups", "flights": flights}


def uwb_flight(sitl: ArduCopterSitl, out: Path, case: str) -> dict[str, Any]:
    """The range from an emulated LinkTrack on a pty: through ``rangedock uwb bridge`` and the
    proxy's router port (``uwb_bridge``; ``uwb_unplug`` pulls the module out 10 s into the
    docking), or read by fly itself (``uwb_direct``, ``--range-source uwb``)."""
    from uwb_emulator import ModuleEmulator

    proxy = Proxy(sitl.port)
    emu = ModuleEmulator(seed=4)
    proxy.module = emu
    far = case == "uwb_unplug"
    proxy.module_landmark = (30.0, -20.0, -5.0) if far else (18.0, -12.0, -5.0)
    lm = ",".join(f"{v:g}" for v in proxy.module_landmark)
    js, log = out.parent / f"{case}.json", out.parent / f"{case}.csv"
    result: dict[str, Any] = {"case": case, "landmark": proxy.module_landmark}
    bridge_p = None
    if case == "uwb_direct":
        source = ["--range-source", "uwb", "--uwb-port", emu.path, "--uwb-protocol", "nlink",
                  "--anchor", str(proxy.module_anchor)]
    else:
        proxy.route(PROXY_PORT + 1)
        bridge_p = subprocess.Popen(
            [sys.executable, "-m", "rangedock", "uwb", "bridge", "--port", emu.path, "--protocol", "nlink",
             "--anchor", str(proxy.module_anchor), "--sensor-id", "4", "--connect", f"tcp:127.0.0.1:{PROXY_PORT + 1}",
             "--json", str(out.parent / f"{case}.bridge.json")],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        source = ["--range-source", "mavlink", "--sensor-id", "4"]
    fly_p = subprocess.Popen(
        _rangedock(*source, "--scenario", "section6_uwb", "--estimator", "recommended", "--landmark-height", "5",
                   "--landmark-ned", lm, "--range-timeout", "2",
                   "--log", str(log), "--json", str(js)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    observer = None
    if far:
        observer = _ten_seconds_into_docking(proxy, sitl, result)
        with proxy._lock:
            emu.unplug()
            proxy.module = None
            result["unplug_t"] = proxy.vehicle_time
    try:
        stdout, stderr = fly_p.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        fly_p.kill()
        stdout, stderr = fly_p.communicate()
    result.update(returncode=fly_p.returncode, stdout=stdout, stderr=stderr[-2000:])
    if bridge_p is not None:
        if bridge_p.poll() is None:
            bridge_p.send_signal(signal.SIGTERM)
        try:
            b_out, b_err = bridge_p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            bridge_p.kill()
            b_out, b_err = bridge_p.communicate()
        result.update(bridge_returncode=bridge_p.returncode, bridge_stderr=b_err[-2000:])
        bj = out.parent / f"{case}.bridge.json"
        result["bridge"] = json.loads(bj.read_text()) if bj.exists() else None
    if observer is not None:
        t_end = observer.track[-1][0] if observer.track else 0.0
        _wait(lambda: observer.track and observer.track[-1][0] > t_end + 10.0, 30)
        observer.stop()
        result["track"] = observer.track
    emu.close()
    result["commands"] = proxy.commands
    result["routed"] = proxy.routed
    result["module_frames"] = proxy.module_frames
    if js.exists():
        result["flight"] = json.loads(js.read_text())
    return result


def rangefinder(sitl: ArduCopterSitl, out: Path) -> dict[str, Any]:
    """ArduCopter's own downward rangefinder streams DISTANCE_SENSOR id 0 (a ground station asked for
    it) while the UWB bridge sends the range with id 0 too, from its own component: rangedock must fly
    on the bridge's range alone."""
    proxy = Proxy(sitl.port)
    proxy.bridge = (10.0, -6.0, -5.0)
    proxy.bridge_id = 0
    log, js = out.parent / "rangefinder.csv", out.parent / "rangefinder.json"
    proc = subprocess.Popen(
        _rangedock("--range-source", "mavlink", "--sensor-id", "0", "--landmark-height", "5",
                   "--landmark-ned", "10,-6,-5", "--log", str(log), "--json", str(js)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    _wait(lambda: proxy.vehicle_time > 0, 30)
    proxy.ask_like_a_ground_station(132, 10.0)  # DISTANCE_SENSOR at 10 Hz
    try:
        stdout, stderr = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
    return {"case": "rangefinder", "returncode": proc.returncode, "stdout": stdout, "stderr": stderr[-2000:],
            "bridged": proxy.bridged, "rangefinder": proxy.rangefinder, "log": str(log),
            "flight": json.loads(js.read_text()) if js.exists() else None}


def second_flight(sitl: ArduCopterSitl, out: Path) -> dict[str, Any]:
    """Fly once (no landing: the vehicle hovers in GUIDED), then again as if it were on the ground,
    then again with --airborne (a landmark given as a negative-leading list, no '=')."""
    runs = []
    for i, extra in enumerate((["--takeoff", "5", "--landmark-ned", "10,-6,-5"],
                               ["--takeoff", "5", "--landmark-ned", "10,-6,-5"],
                               ["--airborne", "--landmark-ned", "-2,8,-5"])):
        js = out.parent / f"second{i}.json"
        proc = subprocess.run(
            [sys.executable, "-m", "rangedock", "fly", "--connect", sitl.connection, f"--origin={ORIGIN}",
             "--max-time", "90", "--json", str(js), *extra],
            capture_output=True, text=True, timeout=150,
        )
        runs.append({"returncode": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr[-2000:],
                     "flight": json.loads(js.read_text()) if js.exists() else None})
    return {"case": "second_flight", "runs": runs}


LOSSY_SPEEDUP = 10  # a relay in Python passes SITL's stream at 10x without falling behind (2 cores)
RELAY_VEHICLE_PORT, RELAY_GROUND_PORT = 14560, 14550


def lossy(loss: float, out: Path, sitl_dir: str | None, *, seed: int = 1,
          landmark: str = "12,-9,-5", extra: tuple[str, ...] = (), drop_takeoffs: int = 0) -> dict[str, Any]:
    """``rangedock fly`` over UDP through the relay (udp_relay.py): ``loss`` each way, 100-300 ms
    of vehicle-time latency each way, SITL at LOSSY_SPEEDUP; the first ``drop_takeoffs`` take-off
    commands (MAV_CMD_NAV_TAKEOFF) lost on the way up besides."""
    from udp_relay import UdpRelay

    relay = UdpRelay(RELAY_VEHICLE_PORT, RELAY_GROUND_PORT, loss=loss, delay=(0.1, 0.3), seed=seed,
                     speed_hint=LOSSY_SPEEDUP)
    if drop_takeoffs:
        relay.up.drop_commands[22] = drop_takeoffs
    relay.start()
    name = f"lossy{round(100 * loss)}_{seed}"
    js, log = out.parent / f"{name}.json", out.parent / f"{name}.csv"
    js.unlink(missing_ok=True)
    with Sitl(sitl_dir, speedup=LOSSY_SPEEDUP, gps=False, serial1=False, params={"GUID_TIMEOUT": 3},
              serial0=f"udpclient:127.0.0.1:{RELAY_VEHICLE_PORT}"):
        proc = subprocess.run(
            [sys.executable, "-m", "rangedock", "fly", "--connect", f"udpin:127.0.0.1:{RELAY_GROUND_PORT}",
             f"--origin={ORIGIN}", "--takeoff", "5", "--landmark-ned", landmark, "--log", str(log), "--json", str(js),
             *extra], capture_output=True, text=True, timeout=400)
    return {"case": f"lossy{loss}", "returncode": proc.returncode, "stdout": proc.stdout, "stderr": proc.stderr[-3000:],
            "relay": relay.stop(), "log": str(log), "flight": json.loads(js.read_text()) if js.exists() else None}


def _forgeries(other_key: Any) -> dict[str, list[bytes]]:
    """What a stranger on the bus sends: LAND and a forced disarm to the vehicle, and a heartbeat
    showing LOITER (the pilot's take-over, to rangedock) from the vehicle's ids, each unsigned and
    signed with another key."""
    from rangedock.vehicle.signing import signing_timestamp

    frames: dict[str, list[bytes]] = {"up": [], "down": []}
    for signed in (False, True):
        up = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        down = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        if signed:
            for m in (up, down):
                m.signing.secret_key, m.signing.sign_outgoing = other_key.secret, True
                m.signing.timestamp, m.signing.link_id = signing_timestamp() + 1_000_000, 7
        frames["up"].append(bytes(up.command_long_encode(1, 1, 176, 0, 1, 9, 0, 0, 0, 0, 0).pack(up)))  # LAND
        frames["up"].append(bytes(up.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(up)))  # disarm
        frames["down"].append(bytes(down.heartbeat_encode(2, 3, 128 | 1, 5, 4).pack(down)))  # armed, LOITER
    return frames


def signing(sitl: ArduCopterSitl, out: Path) -> dict[str, Any]:
    """A key installed over SITL's first port (``rangedock signing setup``); fly over its second
    port (tcp:127.0.0.1:5762, where ArduPilot enforces signing) without the key, then with it
    through the proxy, which injects forged commands both ways 5 s into the docking."""
    from rangedock.vehicle.signing import SigningKey

    key_file, other_file = out.parent / "signing.key", out.parent / "other.key"
    passphrase = "a passphrase only the pilot knows"
    for f, text in ((key_file, passphrase), (other_file, "someone else's words")):
        f.write_text(text + "\n")
        f.chmod(0o600)
    result: dict[str, Any] = {"case": "signing", "passphrase": passphrase,
                              "key_hex": SigningKey.from_file(key_file).secret.hex()}
    setup = subprocess.run([sys.executable, "-m", "rangedock", "signing", "setup", "--connect", sitl.connection,
                            "--key-file", str(key_file)], capture_output=True, text=True, timeout=120)
    result["setup"] = {"returncode": setup.returncode, "stderr": setup.stderr[-2000:]}
    observer = Observer(sitl, sitl.connection)  # the first port: ArduPilot takes unsigned messages there
    observer.start()
    w0 = time.monotonic()
    unsigned = subprocess.run([sys.executable, "-m", "rangedock", "fly", "--connect", sitl.second_connection,
                               f"--origin={ORIGIN}", "--takeoff", "5", "--landmark-ned", "12,-9,-5"],
                              capture_output=True, text=True, timeout=120)
    result["unsigned"] = {"returncode": unsigned.returncode, "stderr": unsigned.stderr[-2000:],
                          "wall_s": time.monotonic() - w0}
    proxy = Proxy(sitl.port + 2)
    js, log = out.parent / "signed.json", out.parent / "signed.csv"
    proc = subprocess.Popen(_rangedock("--landmark-ned", "12,-9,-5", "--signing-key", str(key_file), "--log", str(log),
                                       "--json", str(js)), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait(lambda: len(proxy.commands) > 0, 90)
    t0 = _first_command_time(proxy)
    _wait(lambda: proxy.vehicle_time > t0 + 5.0, 30)
    forged = _forgeries(SigningKey.from_file(other_file))
    result["forged_t"] = proxy.vehicle_time
    for _ in range(3):
        with proxy._lock:
            for frame in forged["up"]:
                proxy._vehicle.sendall(frame)  # type: ignore[union-attr]
            proxy._route_q.extend(forged["down"])  # to rangedock, between whole frames
        time.sleep(0.1)
    stdout, stderr = proc.communicate(timeout=150)
    t_end = observer.track[-1][0] if observer.track else 0.0
    _wait(lambda: observer.track and observer.track[-1][0] > t_end + 5.0, 30)
    observer.stop()
    result.update(returncode=proc.returncode, stdout=stdout, stderr=stderr[-3000:], log=str(log),
                  mode_changes=proxy.mode_changes, track=observer.track,
                  json_text=js.read_text() if js.exists() else "",
                  log_text=log.read_text() if log.exists() else "",
                  flight=json.loads(js.read_text()) if js.exists() else None)
    return result


def run_case(case: str, out: Path, sitl_dir: str | None) -> dict[str, Any]:
    if case == "takeoff_lost":  # the 20 % flight: the take-off never arrives until ArduCopter disarms
        return lossy(0.2, out, sitl_dir, seed=2, drop_takeoffs=14)
    if case.startswith("lossy"):
        return lossy(int(case[5:]) / 100.0, out, sitl_dir)
    if case == "signing":
        with Sitl(sitl_dir, speedup=SPEEDUP, gps=False, params={"GUID_TIMEOUT": 3}) as sitl:
            return signing(sitl, out)
    if case == "speedups":
        return speedups(out, sitl_dir)
    if case in ("uwb_bridge", "uwb_unplug", "uwb_direct"):
        with Sitl(sitl_dir, speedup=SPEEDUP, gps=False, params={"GUID_TIMEOUT": 3}) as sitl:
            return uwb_flight(sitl, out, case)
    if case in ("rangefinder", "second_flight"):
        with Sitl(sitl_dir, speedup=SPEEDUP, gps=False, params={"GUID_TIMEOUT": 3}) as sitl:
            return rangefinder(sitl, out) if case == "rangefinder" else second_flight(sitl, out)
    params = {"GUID_TIMEOUT": 3}
    if case == "dock3d":  # the 3D flight climbs past the SITL rangefinder's default 7 m: a lidar's 40 m
        params["RNGFND1_MAX_CM"] = 4000
    with Sitl(sitl_dir, speedup=SPEEDUP, gps=False, params=params) as sitl:
        if case in ("range_loss", "loop_error", "send_failure"):
            result: dict[str, Any] = {"case": case, "work": str(out.parent)}
            in_process(sitl, result, case)
            return result
        if case == "target":
            result = {"case": case}
            target(sitl, out, sitl_dir, result)
            return result
        proxy = Proxy(sitl.port)
        observer: Observer | None = None
        result = {"case": case}
        work = out.parent
        log, js = work / f"{case}.csv", work / f"{case}.json"
        if case == "dock3d":
            proc = subprocess.run(
                _rangedock("--dims", "3", "--landmark-ned", "16,-12,-13", "--log", str(log), "--json", str(js)),
                capture_output=True, text=True, timeout=180,
            )
            result.update(returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr[-2000:], log=str(log))
        elif case == "dock":
            proxy.inject_every = 0.05
            proc = subprocess.run(
                _rangedock("--landmark-ned", "12,-9,-5", "--log", str(log), "--json", str(js)),
                capture_output=True, text=True, timeout=120,
            )
            result.update(returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr[-2000:],
                          injected=proxy.injected, log=str(log))
        else:
            # the observer needs the vehicle started: connect after rangedock has (SITL waits for 5760)
            extra = {
                "heartbeat": [],
                "mode": [],
                "geofence": ["--geofence", "4"],
                "interrupt": ["--no-speed-tracking"],  # (the navigator's command sent as it is)
                "sigterm": [],
            }[case]
            proc_p = subprocess.Popen(
                _rangedock("--landmark-ned", "30,-20,-5", "--log", str(log), "--json", str(js), *extra),
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            )
            observer = _ten_seconds_into_docking(proxy, sitl, result)
            if case == "heartbeat":
                proxy.cut_link()
                result["cut_t"] = proxy.cut_t
            elif case == "mode":
                ol = observer.link
                observer.send(lambda mav: mav.command_long_send(ol.target_system, ol.target_component, 176, 0,
                                                                1, 5, 0, 0, 0, 0, 0))  # LOITER
                result["pilot_t"] = proxy.vehicle_time
            elif case == "interrupt":
                proc_p.send_signal(signal.SIGINT)
                result["sigint_t"] = proxy.vehicle_time
            elif case == "sigterm":
                proc_p.send_signal(signal.SIGTERM)
                result["signal_t"] = proxy.vehicle_time
            try:
                stdout, stderr = proc_p.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc_p.kill()
                stdout, stderr = proc_p.communicate()
            result.update(returncode=proc_p.returncode, stdout=stdout, stderr=stderr[-2000:])
            # watch the vehicle for 15 s more of its time
            t_end = observer.track[-1][0] if observer.track else 0.0
            _wait(lambda: observer.track and observer.track[-1][0] > t_end + 15.0, 30)
            observer.stop()
            result["track"] = observer.track
        result["commands"] = proxy.commands
        result["dropped_commands"] = proxy.dropped
        result["inflight_commands"] = proxy.inflight
        result["mode_changes"] = proxy.mode_changes
        if js.exists():
            result["flight"] = json.loads(js.read_text())
        return result


def main() -> None:
    # A process started in the background by a non-interactive shell (a CI step, `cmd &`) inherits
    # SIGINT ignored, and an ignored signal stays ignored across exec: rangedock would never see the
    # Ctrl-C of the interrupt case. A handler of our own is reset to the default at exec, so the
    # rangedock we start gets Python's KeyboardInterrupt whatever our parent did.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    # SITL, rangedock, the proxy and the observer play an on-board computer, which runs its flight
    # software ahead of anything else: a busy CI machine must not starve them (a period at 20x is
    # 5 ms of wall time, at 40x 2.5 ms; rangedock's own work is about 1 ms of it). Root (as unshare
    # -n needs) may raise the priority; elsewhere the flights run at the normal one.
    try:
        os.nice(-10)
    except OSError:
        pass
    case, out = sys.argv[1], Path(sys.argv[2])
    sitl_dir = sys.argv[3] if len(sys.argv) > 3 else None
    result = run_case(case, out, sitl_dir)
    out.write_text(json.dumps(result))


if __name__ == "__main__":
    main()
