"""The UWB serial side over a real pseudo-terminal: the port (baud, partial reads, hang-up), the
range source of ``fly --range-source uwb``, ``uwb record`` and ``uwb bridge`` (to a MAVLink
listener on 127.0.0.1), with the module played by tests/vehicle/uwb_emulator.py."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("serial")
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402
from vehicle.uwb_emulator import ModuleEmulator, circle_ranges  # noqa: E402

import rangedock  # noqa: E402
from rangedock.io.uwb import decode_bytes  # noqa: E402
from rangedock.vehicle.contract import Sample  # noqa: E402
from rangedock.vehicle.uwb import UwbPort, UwbPortLost, UwbRangeSource, signal_quality  # noqa: E402

SRC = str(Path(rangedock.__file__).resolve().parents[1])


def _sample(t: float) -> Sample:
    return Sample(t, np.array([0.0, 0.0, -4.0]), np.zeros(3), None, None)


def test_port_sets_the_baud_rate_on_the_tty() -> None:
    emu = ModuleEmulator()
    try:
        for baud, flag in ((921600, termios.B921600), (115200, termios.B115200)):
            with UwbPort(emu.path, "nlink", baud):
                fd = os.open(emu.path, os.O_RDWR | os.O_NOCTTY)
                try:
                    attrs = termios.tcgetattr(fd)
                finally:
                    os.close(fd)
                assert attrs[4] == flag and attrs[5] == flag  # ispeed, ospeed
                assert not attrs[3] & termios.ICANON  # raw: no line discipline between module and decoder
        with UwbPort(emu.path, "dwm1001") as p:
            assert p.baud == 115200
    finally:
        emu.close()


def test_source_reads_every_range_of_the_anchor_through_split_writes() -> None:
    emu = ModuleEmulator(frame="node_frame3")
    truth = circle_ranges(150)
    port = UwbPort(emu.path, "nlink")
    src = UwbRangeSource(port, anchor=3, landmark_height=1.5)
    got = []
    try:
        for _ in range(5):  # buffered before the docking began (the take-off): stale, dropped
            emu.send({3: 50.0})
        time.sleep(0.05)
        assert src.read(_sample(0.0), 0).range is None
        for k, d in enumerate(truth):
            emu.send({3: float(d), 4: float(d) + 2.0})  # anchor 4 is not ours
            if k % 10 == 9:
                emu.write(b"\x00\x55\x05\xff")  # noise with a false header between frames
            deadline = time.monotonic() + 1.0
            reading = src.read(_sample(0.1 * k), k)
            while reading.range is None and time.monotonic() < deadline:
                time.sleep(0.001)
                reading = src.read(_sample(0.1 * k), k)
            got.append(reading.range)
            assert reading.relative_height == pytest.approx(-4.0 + 1.5)
        assert got == pytest.approx(list(truth), abs=0.0005)  # 1 mm protocol steps
        assert port.decoder.counts.frames["node_frame3"] >= 149
        # a module reading 0 (no distance) is a failed reading: nan, not a gap
        emu.send({3: 0.0})
        time.sleep(0.05)
        assert math.isnan(src.read(_sample(99.0), 999).range)
        # unplugged: no more ranges, and the source says why
        emu.unplug()
        time.sleep(0.05)
        assert src.read(_sample(100.0), 1000).range is None
        assert src.lost is not None and emu.path in src.lost
    finally:
        emu.close()
        src.close()


def test_a_hang_up_raises_port_lost_on_the_next_read() -> None:
    emu = ModuleEmulator()
    port = UwbPort(emu.path, "nlink")
    try:
        emu.send({0: 3.0})
        time.sleep(0.05)
        assert len(port.read_frames(0.2)) == 1
        emu.unplug()
        with pytest.raises(UwbPortLost, match="lost"):
            for _ in range(20):
                port.read_frames(0.05)
    finally:
        port.close()


def test_dwm1001_tlv_is_polled_and_decoded() -> None:
    emu = ModuleEmulator("dwm1001")
    port = UwbPort(emu.path, "dwm1001", poll_hz=50.0)
    try:
        requests = b""
        answered = 0
        deadline = time.monotonic() + 2.0
        frames = []
        while answered < 5 and time.monotonic() < deadline:
            frames += port.read_frames(0.02)
            try:
                os.set_blocking(emu.master, False)
                requests += os.read(emu.master, 100)
            except BlockingIOError:
                pass
            while requests.startswith(b"\x0c\x00"):  # answer each dwm_loc_get
                requests = requests[2:]
                emu.send({0x1A2B: 2.5 + 0.1 * answered})
                answered += 1
        while len(frames) < 5 and time.monotonic() < deadline + 1.0:
            frames += port.read_frames(0.05)
        assert answered == 5
        assert [f.ranges[0].range_m for f in frames] == pytest.approx([2.5, 2.6, 2.7, 2.8, 2.9], abs=1e-9)
        assert frames[0].ranges[0].id == 0x1A2B
    finally:
        port.close()
        emu.close()


def _run(*args: str, **kw) -> subprocess.Popen:  # type: ignore[no-untyped-def]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([sys.executable, "-m", "rangedock", "uwb", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def test_record_then_decode_gives_back_every_frame(tmp_path: Path) -> None:
    emu = ModuleEmulator()
    out = tmp_path / "capture.bin"
    proc = _run("record", "--port", emu.path, "--protocol", "nlink", "--out", str(out))
    try:
        deadline = time.monotonic() + 10
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(0.3)
        sent = [emu.send({0: 1.0 + 0.01 * k}) for k in range(50)]
        time.sleep(0.3)
        emu.unplug()
        _, err = proc.communicate(timeout=10)
    finally:
        emu.close()
    assert proc.returncode == 1
    assert len(err.strip().splitlines()) == 1 and "lost" in err
    assert out.read_bytes() == b"".join(sent)  # every byte, in order
    frames, counts = decode_bytes(out.read_bytes(), "nlink")
    assert [round(f.ranges[0].range_m, 3) for f in frames] == [round(1.0 + 0.01 * k, 3) for k in range(50)]

    js, csv = tmp_path / "frames.jsonl", tmp_path / "ranges.csv"
    from rangedock.cli import main

    assert main(["uwb", "decode", str(out), "--protocol", "nlink", "--json", str(js), "--csv", str(csv)]) == 0
    lines = js.read_text().splitlines()
    assert len(lines) == 51 and '"counts"' in lines[-1]
    rows = csv.read_text().splitlines()
    assert rows[1].startswith("t_s,range_m,anchor_id,tag_id,fp_rssi_dbm,rx_rssi_dbm")
    assert len(rows) == 2 + 50 and rows[2].split(",")[:4] == ["0", "1", "0", "5"]
    assert main(["uwb", "decode", str(out), "--protocol", "nlink", "--json", str(out)]) == 2  # never the input


class _Listener:
    """A MAVLink endpoint on 127.0.0.1 (what the autopilot or a router is to the bridge)."""

    def __init__(self) -> None:
        self.srv = socket.socket()
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(1)
        self.port = self.srv.getsockname()[1]
        self.msgs: list[tuple[float, object]] = []
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        conn, _ = self.srv.accept()
        with conn:
            while True:
                data = conn.recv(4096)
                if not data:
                    return
                for m in self.parser.parse_buffer(data) or []:
                    self.msgs.append((time.monotonic(), m))

    def close(self) -> None:
        self.srv.close()

    def of(self, kind: str) -> list:  # type: ignore[type-arg]
        return [m for _, m in self.msgs if m.get_type() == kind]


def test_bridge_sends_distance_sensor_and_exits_with_one_line_when_unplugged(tmp_path: Path) -> None:
    emu = ModuleEmulator()
    lis = _Listener()
    js = tmp_path / "bridge.json"
    proc = _run("bridge", "--port", emu.path, "--protocol", "nlink", "--anchor", "2", "--sensor-id", "7",
                "--connect", f"tcp:127.0.0.1:{lis.port}", "--json", str(js))
    try:
        deadline = time.monotonic() + 15
        while not lis.of("HEARTBEAT") and time.monotonic() < deadline:
            time.sleep(0.02)
        truth = circle_ranges(40, seed=2)
        for k, d in enumerate(truth):
            emu.send({2: float(d), 9: 1.0}, rssi=-75.0 - 0.5 * k)
            time.sleep(0.01)
        emu.send({2: 0.0})  # the module has no distance
        time.sleep(0.3)
        t_unplug = time.monotonic()
        emu.unplug()
        _, err = proc.communicate(timeout=10)
        t_exit = time.monotonic()
    finally:
        emu.close()
        time.sleep(0.1)
        lis.close()
    assert proc.returncode == 1
    assert err.count("\n") == 1 and "lost" in err and emu.path in err
    assert t_exit - t_unplug < 2.0
    ds = lis.of("DISTANCE_SENSOR")
    assert len(ds) == 41  # every range of anchor 2, none of anchor 9
    assert [m.current_distance for m in ds[:40]] == [int(round(d * 100)) for d in truth]
    assert {(m.get_srcSystem(), m.get_srcComponent(), m.id, m.orientation, m.type, m.covariance) for m in ds} == {
        (1, 191, 7, 100, 4, 255)}
    assert [m.signal_quality for m in ds[:3]] == [100, 98, 97]  # rx RSSI -75, -75.5, -76 dBm
    assert ds[39].signal_quality == int(round(2 + 98 * (-94.5 + 105) / 30))
    assert (ds[40].signal_quality, ds[40].current_distance) == (1, 0)  # invalid, below min_distance
    stamps = [m.time_boot_ms for m in ds]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] < 5000  # the bridge's own clock
    stats = __import__("json").loads(js.read_text())
    assert stats["sent"] == 41 and stats["invalid"] == 1 and stats["frames"] == 41
    assert stats["counts"]["frames"] == {"node_frame2": 41} and stats["counts"]["bad_checksum"] == 0


def test_signal_quality_scale() -> None:
    from rangedock.io.uwb import UwbRange

    assert signal_quality(UwbRange(0, 3.0, 0, 1, -90.0, -105.0)) == 2
    assert signal_quality(UwbRange(0, 3.0, 0, 1, -90.0, -60.0)) == 100
    assert signal_quality(UwbRange(0, 3.0, 0, 1)) == 0
    assert signal_quality(UwbRange(0, 3.0, 0, None, quality=55)) == 55
    assert signal_quality(UwbRange(0, -0.2, 0, 1, -90.0, -80.0)) == 1
    assert signal_quality(UwbRange(0, 400.0, 0, 1, -90.0, -80.0), 0.1, 300.0) == 1


def test_a_second_reader_of_the_port_is_refused() -> None:
    from rangedock.errors import LinkError

    emu = ModuleEmulator()
    try:
        with UwbPort(emu.path, "nlink"):
            with pytest.raises(LinkError, match="cannot open UWB port"):
                UwbPort(emu.path, "nlink")
    finally:
        emu.close()


def test_dwm1001_lec_mode_enters_the_shell_then_starts_lec() -> None:
    emu = ModuleEmulator("dwm1001")
    os.set_blocking(emu.master, False)
    port = UwbPort(emu.path, "dwm1001", dwm1001_mode="lec")
    try:
        time.sleep(0.05)
        assert os.read(emu.master, 100) == b"\r\r"
        t0 = time.monotonic()
        got = b""
        while b"lec\r" not in got and time.monotonic() - t0 < 3.0:
            port.read_raw(0.05)
            try:
                got += os.read(emu.master, 100)
            except BlockingIOError:
                pass
        assert got == b"lec\r" and time.monotonic() - t0 >= 0.9  # after the shell's moment
        os.write(emu.master, b"dwm> lec\r\nDIST,1,AN0,0C2A,0.00,0.00,2.00,2.89,POS,1.00,1.00,0.50,60\r\n")
        time.sleep(0.05)
        frames = port.read_frames(0.1)
        assert [(f.frame, f.ranges[0].id, f.ranges[0].range_m) for f in frames] == [("lec", 0x0C2A, 2.89)]
    finally:
        port.close()
        emu.close()


def test_the_bridge_signs_every_message_with_the_key_file(tmp_path: Path) -> None:
    from rangedock.vehicle.signing import SigningKey

    key_file = tmp_path / "signing.key"
    key_file.write_text("bridge words\n")
    key_file.chmod(0o600)
    key = SigningKey.from_file(key_file)
    emu = ModuleEmulator()
    lis = _Listener()
    lis.parser.signing.secret_key = key.secret  # the autopilot's side checks every signature
    proc = _run("bridge", "--port", emu.path, "--protocol", "nlink", "--anchor", "2", "--connect",
                f"tcp:127.0.0.1:{lis.port}", "--signing-key", str(key_file))
    try:
        deadline = time.monotonic() + 15
        while not lis.of("HEARTBEAT") and time.monotonic() < deadline:
            time.sleep(0.02)
        for d in (3.0, 3.5, 4.0):
            emu.send({2: d})
            time.sleep(0.05)
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    finally:
        emu.close()
        time.sleep(0.1)
        lis.close()
    assert proc.returncode == 0, err
    got = [m for _, m in lis.msgs if m.get_type() in ("HEARTBEAT", "DISTANCE_SENSOR")]
    assert [m.current_distance for m in got if m.get_type() == "DISTANCE_SENSOR"] == [300, 350, 400]
    assert got and all(m.get_signed() for m in got)  # each verified with the key
    assert not [m for _, m in lis.msgs if m.get_type() == "BAD_DATA"]
    assert key.secret.hex() not in err and "bridge words" not in err
