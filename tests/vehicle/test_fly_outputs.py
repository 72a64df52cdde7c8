"""``fly --log`` (written row by row as the vehicle flies) and ``--json`` (atomic, at the end)
under the output rule of issue 22, without a vehicle: a FIFO's reader gets the rows, a device
node stays a device, a symlink's target is written and the link kept, a folder or a missing
folder is refused."""

from __future__ import annotations

import os
import stat
import threading
from pathlib import Path

import pytest

from rangedock._outputs import write_file
from rangedock.errors import OutputError
from rangedock.vehicle.fly import LOG_COLUMNS, FlightLog


def _fly_two_rows(path: Path) -> None:
    log = FlightLog(path)
    for k in range(2):
        log.write({"t_s": 0.1 * k, "range_m": 10.0 - k})
    log.close()


def test_the_flight_log_reaches_a_fifos_reader(tmp_path: Path) -> None:
    fifo = tmp_path / "flight.csv"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    _fly_two_rows(fifo)
    reader.join(timeout=30)
    lines = got[0].decode().splitlines()
    assert lines[1] == ",".join(LOG_COLUMNS) and len(lines) == 4 and lines[3].startswith("0.1,9,")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_the_flight_log_and_json_write_a_links_target_and_keep_a_device(tmp_path: Path) -> None:
    target = tmp_path / "flights" / "today.csv"
    target.parent.mkdir()
    link = tmp_path / "latest.csv"
    link.symlink_to(target)
    _fly_two_rows(link)
    assert link.is_symlink() and target.read_text().count("\n") == 4
    json_link = tmp_path / "latest.json"
    json_link.symlink_to(tmp_path / "flights" / "today.json")
    write_file(json_link, lambda tmp: tmp.write_text('{"docked": true}\n'))  # as fly --json writes it
    assert json_link.is_symlink() and (tmp_path / "flights" / "today.json").read_text() == '{"docked": true}\n'
    node = tmp_path / "null"
    try:
        os.mknod(node, 0o666 | stat.S_IFCHR, os.stat("/dev/null").st_rdev)
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    _fly_two_rows(node)
    write_file(node, lambda tmp: tmp.write_text("{}\n"))
    assert stat.S_ISCHR(os.lstat(node).st_mode)


def test_the_flight_log_refuses_a_folder_and_a_missing_one(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="--log .*: is a folder"):
        FlightLog(tmp_path)
    with pytest.raises(OutputError, match="--log .*: the folder .*/no does not exist"):
        FlightLog(tmp_path / "no" / "flight.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
