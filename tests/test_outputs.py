"""rangedock._outputs: the one rule every writer follows (issue 22), on real files, links, FIFOs,
device nodes and sockets."""

from __future__ import annotations

import os
import socket
import stat
import threading
from pathlib import Path

import pytest

from rangedock import _outputs
from rangedock._outputs import Outputs, numbered, open_stream, write_file
from rangedock.errors import OutputError


def _write(text: str):
    return lambda tmp: Path(tmp).write_text(text)


def test_a_regular_file_is_replaced_whole_and_keeps_its_permissions(tmp_path: Path) -> None:
    path = tmp_path / "a.csv"
    path.write_text("old")
    os.chmod(path, 0o640)
    inode = path.stat().st_ino
    write_file(path, _write("new"))
    assert path.read_text() == "new"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert path.stat().st_ino != inode  # renamed into place: a reader of the old file kept the old one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_a_failing_writer_leaves_the_old_file_and_no_staging(tmp_path: Path) -> None:
    path = tmp_path / "a.csv"
    path.write_bytes(b"precious")

    def half(tmp: Path) -> None:
        tmp.write_text("half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError) as info:
        write_file(path, half)
    assert info.value.filename == str(path)  # the user's path, not the staging one
    assert path.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_a_message_that_names_the_staging_file_names_the_users_path(tmp_path: Path) -> None:
    path = tmp_path / "out.json"

    def fails(tmp: Path) -> None:
        raise ValueError(f"cannot write {tmp}: bad value")

    with pytest.raises(ValueError) as info:
        write_file(path, fails)
    assert str(info.value) == f"cannot write {path}: bad value"
    assert ".tmp" not in str(info.value)


def test_the_writer_sees_the_files_own_name(tmp_path: Path) -> None:
    seen: list[str] = []
    write_file(tmp_path / "run.mcap", lambda tmp: (seen.append(tmp.name), tmp.write_text("x")))
    assert seen == ["run.mcap"]


def test_a_symlinks_target_is_written_and_the_link_stays(tmp_path: Path) -> None:
    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    write_file(link, _write("new"))
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"


def test_a_dangling_symlink_creates_its_target(tmp_path: Path) -> None:
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "later.csv")
    write_file(link, _write("x"))
    assert link.is_symlink() and (tmp_path / "later.csv").read_text() == "x"


def test_a_fifo_is_written_through_to_its_reader(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    write_file(fifo, _write("through the pipe\n"))
    reader.join(timeout=30)
    assert not reader.is_alive() and got == [b"through the pipe\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


@pytest.fixture
def null_device(tmp_path: Path) -> Path:
    """A character device with /dev/null's numbers, made by the test (never the machine's own)."""
    node = tmp_path / "null"
    rdev = os.stat("/dev/null").st_rdev
    try:
        os.mknod(node, 0o666 | stat.S_IFCHR, rdev)
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    return node


def test_a_device_is_written_through_and_stays_a_device(null_device: Path, tmp_path: Path) -> None:
    write_file(null_device, _write("dropped"))
    st = os.lstat(null_device)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.stat("/dev/null").st_rdev
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]


def test_a_socket_and_a_folder_are_refused(tmp_path: Path) -> None:
    sock_path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock_path))
        with pytest.raises(OutputError, match="socket"):
            write_file(sock_path, _write("x"))
    (tmp_path / "d").mkdir()
    with pytest.raises(OutputError, match=r"is a folder, not a file"):
        write_file(tmp_path / "d", _write("x"))


def test_a_missing_folder_is_refused_not_created(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=r"the folder .*nope/deeper does not exist"):
        write_file(tmp_path / "nope" / "deeper" / "x.csv", _write("x"))
    assert not (tmp_path / "nope").exists()


def test_an_output_that_is_an_input_or_another_output_is_refused_before_writing(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_bytes(b"t,range_m\n")
    hard = tmp_path / "hard.csv"
    os.link(log, hard)
    for path in (log, hard, tmp_path / "." / "log.csv"):
        with pytest.raises(OutputError, match=r"--csv .* is the input LOG .*log\.csv"), Outputs() as out:
            out.input("LOG", log)
            out.file(path, "--csv")
    bag = tmp_path / "bagdir"
    bag.mkdir()
    with pytest.raises(OutputError, match="is the input"), Outputs() as out:
        out.input("LOG", bag)
        out.file(bag / "x.json", "--json")
    with pytest.raises(OutputError, match=r"--json .*o\.json and --csv .*o\.json are the same file"), \
            Outputs() as out:
        out.file(tmp_path / "o.json", "--csv")
        out.file(tmp_path / "o.json", "--json")
    assert log.read_bytes() == b"t,range_m\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bagdir", "hard.csv", "log.csv"]


def test_outputs_appear_together_or_not_at_all(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), Outputs() as out:
        out.folder(tmp_path / "new")
        out.write(tmp_path / "new" / "a.json", _write("{}"))
        raise RuntimeError("the second output failed")
    assert not (tmp_path / "new").exists()  # the folder made for them went too
    with Outputs() as out:
        out.folder(tmp_path / "new")
        out.write(tmp_path / "new" / "a.json", _write("{}"))
        out.write(tmp_path / "new" / "b.csv", _write("x"))
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == ["a.json", "b.csv"]


def test_a_commit_check_that_raises_keeps_everything_out(tmp_path: Path) -> None:
    def interrupted() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), Outputs(commit_check=interrupted) as out:
        out.write(tmp_path / "a.csv", _write("x"))
    assert list(tmp_path.iterdir()) == []


def test_a_folder_output_replaces_an_earlier_one_whole(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "old.db3").write_text("old")

    def folder(tmp: Path) -> None:
        tmp.mkdir()
        (tmp / "bag.db3").write_text("new")

    write_file(bag, folder, folder_ok=True)
    assert sorted(p.name for p in bag.iterdir()) == ["bag.db3"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_a_stream_follows_links_writes_fifos_and_refuses_folders(tmp_path: Path) -> None:
    target = tmp_path / "flight.csv"
    link = tmp_path / "latest.csv"
    link.symlink_to(target)
    with open_stream(link) as fh:
        fh.write("row\n")
    assert link.is_symlink() and target.read_text() == "row\n"
    with pytest.raises(OutputError, match="is a folder"):
        open_stream(tmp_path)
    with pytest.raises(OutputError, match="does not exist"):
        open_stream(tmp_path / "no" / "log.csv", "--log")


def test_numbered_finds_the_first_free_name(tmp_path: Path) -> None:
    assert numbered(tmp_path / "sweep-out") == tmp_path / "sweep-out"
    (tmp_path / "sweep-out").mkdir()
    (tmp_path / "sweep-out-2").mkdir()
    assert numbered(tmp_path / "sweep-out") == tmp_path / "sweep-out-3"
    (tmp_path / "demo.png").write_text("x")
    assert numbered(tmp_path / "demo.png") == tmp_path / "demo-2.png"


def test_the_module_has_no_state() -> None:
    assert not [n for n, v in vars(_outputs).items() if isinstance(v, (list, dict, set)) and not n.startswith("__")]
