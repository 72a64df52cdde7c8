"""The output rule of issue 22 for every command that writes, on real files: an output that is an
input or another output is refused before any work (exit 2, one line naming both, the input's
bytes unchanged); a FIFO and a device node are written through, never replaced; a symlink's
target is written and the link stays; a read-only or missing folder is refused before the work;
a default output location never overwrites an earlier run."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from ._run import assert_one_line_error, run_cli

pytestmark = pytest.mark.usefixtures("reproduce_once")  # the outputs are tested here, not the numbers

SRC = Path(__file__).resolve().parents[2] / "src"
SHIPPED = SRC / "rangedock" / "scenarios"
LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
PNG = b"\x89PNG\r\n\x1a\n"

SIM = ["simulate", "fig3", "--duration", "2"]
MC = ["montecarlo", "fig2d", "--runs", "2", "--engine", "loop", "--no-plots"]
SWEEP = ["sweep", "fig2d", "--grid", "estimator_gain=10", "--runs-per-cell", "1", "--kernel", "numpy", "--no-plots"]
REPRO = ["reproduce", "--no-figures"]
FLY = ["fly", "--connect", "tcp:127.0.0.1:9", "--landmark-ned", "5,5,-3"]  # never reached: refused first


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    """A scenario file and a range log of the user's, copied into tmp_path."""
    scen, log = tmp_path / "my.toml", tmp_path / "log.csv"
    shutil.copy(SHIPPED / "section6_experiment.toml", scen)
    shutil.copy(LIAS, log)
    return {"scen": scen, "log": log}


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


# -- an output that is an input, or another output ----------------------------------------------
INPUT_CASES = {
    "simulate --csv SCENARIO": (lambda f: ["simulate", str(f["scen"]), "--csv", str(f["scen"])], "scen", "--csv"),
    "replay --csv LOG": (lambda f: ["replay", str(f["log"]), "--anchor", "1", "--csv", str(f["log"])], "log", "--csv"),
    "replay --json LOG": (lambda f: ["replay", str(f["log"]), "--anchor", "1", "--json", str(f["log"])], "log",
                          "--json"),
    "replay --json --scenario": (lambda f: ["replay", str(f["log"]), "--anchor", "1", "--scenario", str(f["scen"]),
                                            "--json", str(f["scen"])], "scen", "--json"),
    "montecarlo --out SCENARIO": (lambda f: ["montecarlo", str(f["scen"]), "--runs", "2", "--no-plots", "--out",
                                             str(f["scen"])], "scen", "--out"),
    "sweep --out SCENARIO": (lambda f: ["sweep", str(f["scen"]), "--grid", "estimator_gain=10", "--no-plots",
                                        "--out", str(f["scen"])], "scen", "--out"),
    "fly --log SCENARIO": (lambda f: [*FLY, "--scenario", str(f["scen"]), "--log", str(f["scen"])], "scen", "--log"),
    "fly --json SCENARIO": (lambda f: [*FLY, "--scenario", str(f["scen"]), "--json", str(f["scen"])], "scen",
                            "--json"),
}


@pytest.mark.parametrize("case", INPUT_CASES)
def test_an_output_that_is_an_input_is_refused_before_any_work(case, files, tmp_path, capsys) -> None:
    argv, which, flag = INPUT_CASES[case]
    before = {k: p.read_bytes() for k, p in files.items()}
    code, out, err = run_cli(argv(files), capsys)
    assert_one_line_error(code, err)
    assert f"{flag} {files[which]} is the input" in err and str(files[which]) in err.split("is the input")[1]
    assert out == ""  # nothing ran: no metrics, no summary
    assert {k: p.read_bytes() for k, p in files.items()} == before
    assert _names(tmp_path) == ["log.csv", "my.toml"]


def test_the_input_through_a_link_or_a_hard_link_is_still_the_input(files, tmp_path, capsys) -> None:
    link, hard = tmp_path / "link.csv", tmp_path / "hard.csv"
    link.symlink_to(files["log"])
    os.link(files["log"], hard)
    before = files["log"].read_bytes()
    for alias in (link, hard):
        code, _, err = run_cli(["replay", str(files["log"]), "--anchor", "1", "--csv", str(alias)], capsys)
        assert_one_line_error(code, err)
        assert "is the input LOG" in err
    assert files["log"].read_bytes() == before and link.is_symlink()


OUTPUT_CASES = {
    "replay --csv X --json X": (["replay", "{log}", "--anchor", "1", "--csv", "{o}", "--json", "{o}"],
                                "--csv {o} and --json {o} are the same file"),
    "fly --log X --json X": ([*FLY, "--log", "{o}", "--json", "{o}"], "--json {o} and --log {o} are the same file"),
    "simulate --out and --csv": ([*SIM, "--out", "{d}", "--csv", "{o}"], "--out {d} and --csv"),
    "simulate --csv a bag name": ([*SIM, "--csv", "{d}/x.mcap"], "write a ROS bag with --bag"),
    "simulate --bag not a bag": ([*SIM, "--bag", "{o}"], "a bag is FILE.bag"),
}


@pytest.mark.parametrize("case", OUTPUT_CASES)
def test_two_outputs_on_one_file_or_conflicting_flags_are_refused(case, files, tmp_path, capsys) -> None:
    argv, message = OUTPUT_CASES[case]
    o = tmp_path / "o.json"
    fill = {"log": str(files["log"]), "o": str(o), "d": str(tmp_path / "d")}
    code, out, err = run_cli([a.format(**fill) for a in argv], capsys)
    assert_one_line_error(code, err)
    assert message.format(**fill) in err and out == ""
    assert _names(tmp_path) == ["log.csv", "my.toml"]


# -- FIFOs, device nodes, symlinks ------------------------------------------------------------------
class _Reader:
    """Reads a FIFO to its end in a thread, as `cat FIFO` would."""

    def __init__(self, fifo: Path) -> None:
        self.data = b""
        self._t = threading.Thread(target=self._read, args=(fifo,), daemon=True)
        self._t.start()

    def _read(self, fifo: Path) -> None:
        with open(fifo, "rb") as fh:
            self.data = fh.read()

    def join(self) -> bytes:
        self._t.join(timeout=60)
        assert not self._t.is_alive(), "the FIFO's reader was left blocked"
        return self.data


FIFO_CASES = {
    "simulate --csv": (lambda f, p: [*SIM, "--csv", str(p)], "fifo.csv", b"t_s,"),
    "simulate --bag": (lambda f, p: [*SIM, "--bag", str(p)], "fifo.mcap", b"\x89MCAP0\r\n"),
    "replay --json": (lambda f, p: ["replay", str(f["log"]), "--anchor", "1", "--json", str(p)], "fifo.json", b"{"),
    "replay --csv": (lambda f, p: ["replay", str(f["log"]), "--anchor", "1", "--csv", str(p)], "fifo.csv", b"t_s,"),
}


@pytest.mark.parametrize("case", FIFO_CASES)
def test_a_fifo_output_is_written_through_to_its_reader(case, files, tmp_path, capsys) -> None:
    argv, name, head = FIFO_CASES[case]
    if "bag" in case:
        pytest.importorskip("rosbags")
    fifo = tmp_path / name
    os.mkfifo(fifo)
    reader = _Reader(fifo)
    code, _, err = run_cli(argv(files, fifo), capsys)
    assert code == 0, err
    assert reader.join().startswith(head)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert _names(tmp_path) == sorted(["log.csv", "my.toml", name])


def test_a_fifo_inside_an_output_folder_is_written_through(tmp_path, capsys) -> None:
    out = tmp_path / "mc"
    out.mkdir()
    os.mkfifo(out / "runs.csv")
    reader = _Reader(out / "runs.csv")
    code, _, err = run_cli([*MC, "--out", str(out)], capsys)
    assert code == 0, err
    assert reader.join().startswith(b"index,") and stat.S_ISFIFO(os.lstat(out / "runs.csv").st_mode)
    assert _names(out) == ["runs.csv", "summary.json"]


@pytest.fixture
def device(tmp_path: Path):
    """Make a character device with /dev/null's major/minor numbers in tmp_path (never the machine's own)."""

    def make(name: str) -> Path:
        node = tmp_path / name
        try:
            os.mknod(node, 0o666 | stat.S_IFCHR, os.stat("/dev/null").st_rdev)
        except (PermissionError, OSError) as exc:
            pytest.skip(f"cannot make a device node here: {exc}")
        return node

    return make


DEVICE_CASES = {
    "simulate --csv": (lambda f, p: ["simulate", "fig2d", "--csv", str(p)], "null"),
    "simulate --plot": (lambda f, p: [*SIM, "--plot", str(p)], "null"),
    "simulate --bag": (lambda f, p: [*SIM, "--bag", str(p)], "null.mcap"),
    "replay --json": (lambda f, p: ["replay", str(f["log"]), "--anchor", "1", "--json", str(p)], "null"),
}


@pytest.mark.parametrize("case", DEVICE_CASES)
def test_a_device_output_stays_a_device(case, files, device, tmp_path, capsys) -> None:
    argv, name = DEVICE_CASES[case]
    if "plot" in case:
        pytest.importorskip("matplotlib")
    if "bag" in case:
        pytest.importorskip("rosbags")
    node = device(name)
    code, out, err = run_cli(argv(files, node), capsys)
    assert code == 0, err
    st = os.lstat(node)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.stat("/dev/null").st_rdev
    assert str(node) in out
    assert _names(tmp_path) == sorted(["log.csv", "my.toml", name])  # no staging file left anywhere


SYMLINK_CASES = {
    "simulate --csv": (lambda f, p: [*SIM, "--csv", str(p)], "x.csv", b"t_s,"),
    "replay --json": (lambda f, p: ["replay", str(f["log"]), "--anchor", "1", "--json", str(p)], "x.json", b"{"),
}


@pytest.mark.parametrize("case", SYMLINK_CASES)
def test_a_symlinks_target_is_written_and_the_link_kept(case, files, tmp_path, capsys) -> None:
    argv, name, head = SYMLINK_CASES[case]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    target = elsewhere / name
    target.write_text("old")
    link = tmp_path / f"link-{name}"
    link.symlink_to(target)
    code, _, err = run_cli(argv(files, link), capsys)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes().startswith(head)
    assert _names(elsewhere) == [name]


def test_output_folders_through_links(tmp_path, capsys) -> None:
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "sw").symlink_to(real)  # --out is a link to a folder
    code, _, err = run_cli([*SWEEP, "--out", str(tmp_path / "sw")], capsys)
    assert code == 0, err
    assert (tmp_path / "sw").is_symlink() and _names(real) == ["sweep.csv", "sweep.json"]
    kept = tmp_path / "kept.json"
    kept.write_text("old")
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "summary.json").symlink_to(kept)  # a file inside --out is a link
    code, _, err = run_cli([*REPRO, "--out", str(rep)], capsys)
    assert code == 0, err
    assert (rep / "summary.json").is_symlink() and kept.read_text().startswith("{")


# -- read-only and missing folders --------------------------------------------------------------------
def _without_root_overrides() -> None:
    """In the child, before exec: root's file-permission overrides (CAP_DAC_OVERRIDE,
    CAP_DAC_READ_SEARCH, CAP_FOWNER) dropped from the bounding set, so a 0555 folder is read-only
    to it as to any user."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2, 3):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


FOLDER_CASES = {
    "simulate --csv": (SIM, ["--csv", "{d}/x.csv"]),
    "simulate --bag": (SIM, ["--bag", "{d}/x.mcap"]),
    "simulate --out": (SIM, ["--out", "{d}/o"]),
    "replay --json": (["replay", str(LIAS), "--anchor", "1"], ["--json", "{d}/x.json"]),
    "montecarlo --out": (MC, ["--out", "{d}/mc"]),
    "sweep --out": (SWEEP, ["--out", "{d}/sw"]),
    "reproduce --out": (REPRO, ["--out", "{d}/rep"]),
    "demo --out": (["demo"], ["--out", "{d}/demo"]),
    "fly --log": (FLY, ["--log", "{d}/flight.csv"]),
    "fly --json": (FLY, ["--json", "{d}/flight.json"]),
}


@pytest.mark.parametrize("case", FOLDER_CASES)
def test_a_read_only_folder_is_refused_before_the_work(case, tmp_path) -> None:
    base, opts = FOLDER_CASES[case]
    if case.startswith("demo"):
        pytest.importorskip("matplotlib")
    if "--bag" in opts or case.startswith("simulate --out"):
        pytest.importorskip("rosbags")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        env = {k: v for k, v in os.environ.items() if not k.startswith("RANGEDOCK_")}
        env.update(PYTHONPATH=str(SRC), PYTHONDONTWRITEBYTECODE="1")
        argv = [*base, *(o.format(d=ro) for o in opts)]
        proc = subprocess.run([sys.executable, "-m", "rangedock", *argv], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300,
                              preexec_fn=_without_root_overrides if os.geteuid() == 0 else None)
        err = "\n".join(ln for ln in proc.stderr.splitlines() if not ln.startswith("compiling"))
        assert_one_line_error(proc.returncode, err)
        assert "Permission denied" in err and str(ro) in err
        assert proc.stdout == ""  # refused before the work
        assert _names(ro) == []
    finally:
        os.chmod(ro, 0o755)


@pytest.mark.parametrize("case", FOLDER_CASES)
def test_a_missing_folder_is_refused_and_not_created(case, tmp_path, capsys) -> None:
    base, opts = FOLDER_CASES[case]
    if case.startswith("demo"):
        pytest.importorskip("matplotlib")
    if "--bag" in opts or case.startswith("simulate --out"):
        pytest.importorskip("rosbags")
    missing = tmp_path / "no" / "such"
    code, out, err = run_cli([*base, *(o.format(d=missing) for o in opts)], capsys)
    assert_one_line_error(code, err)
    assert f"the folder {missing} does not exist" in err and out == ""
    assert not (tmp_path / "no").exists()


def test_a_file_where_a_folder_is_asked_for_says_so(tmp_path, capsys) -> None:
    pytest.importorskip("matplotlib")
    afile = tmp_path / "afile"
    afile.write_text("mine")
    for argv in (["demo", "--out", str(afile)], [*MC, "--out", str(afile)], [*REPRO, "--out", str(afile)]):
        code, _, err = run_cli(argv, capsys)
        assert_one_line_error(code, err)
        assert f"--out {afile}: is a file, not a folder" in err
    assert afile.read_text() == "mine"


# -- default locations ---------------------------------------------------------------------------------
def test_default_output_locations_never_overwrite_an_earlier_run(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert run_cli(SWEEP, capsys)[0] == 0
    first = (tmp_path / "sweep-out" / "sweep.json").read_bytes()
    code, out, _ = run_cli(SWEEP, capsys)
    assert code == 0 and "sweep-out-2/sweep.json" in out
    assert (tmp_path / "sweep-out" / "sweep.json").read_bytes() == first
    assert run_cli(REPRO, capsys)[0] == 0
    code, out, _ = run_cli(REPRO, capsys)
    assert code == 0 and "report written to reproduction-2/reproduction.md" in out
    assert _names(tmp_path) == ["reproduction", "reproduction-2", "sweep-out", "sweep-out-2"]
    assert _names(tmp_path / "reproduction-2") == ["metrics.md", "reproduction.md", "summary.json"]


def test_demo_numbers_its_png_in_the_working_folder(tmp_path, monkeypatch, capsys) -> None:
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "rangedock-demo-fig2d.png").write_bytes(b"my earlier figure")
    code, out, err = run_cli(["demo"], capsys)
    assert code == 0, err
    assert (tmp_path / "rangedock-demo-fig2d.png").read_bytes() == b"my earlier figure"
    assert (tmp_path / "rangedock-demo-fig2d-2.png").read_bytes()[:8] == PNG
    assert str(tmp_path / "rangedock-demo-fig2d-2.png") in out


# -- special files inside the output folders of montecarlo, sweep, reproduce and demo -----------------
FOLDER_COMMANDS = {
    # command: (argv before --out, the output file made special, the first bytes it gets)
    "montecarlo": (MC, "runs.csv", b"index,"),
    "sweep": (SWEEP, "sweep.csv", b"estimator_gain,"),
    "reproduce": (REPRO, "metrics.md", b""),
    "demo": (["demo"], "rangedock-demo-fig2d.png", PNG),
}


@pytest.mark.parametrize("kind", ["fifo", "device", "symlink"])
@pytest.mark.parametrize("command", FOLDER_COMMANDS)
def test_a_special_file_inside_an_output_folder_is_kept(command, kind, device, tmp_path, capsys) -> None:
    argv, name, head = FOLDER_COMMANDS[command]
    if command == "demo":
        pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    out.mkdir()
    special = out / name
    reader = None
    if kind == "fifo":
        os.mkfifo(special)
        reader = _Reader(special)
    elif kind == "device":
        (device(name)).rename(special)
    else:
        target = tmp_path / f"target-{name}"
        target.write_bytes(b"old")
        special.symlink_to(target)
    code, _, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 0, err
    mode = os.lstat(special).st_mode
    if kind == "fifo":
        assert reader is not None and reader.join().startswith(head) and stat.S_ISFIFO(mode)
    elif kind == "device":
        assert stat.S_ISCHR(mode)
    else:
        assert stat.S_ISLNK(mode) and target.read_bytes().startswith(head) and target.read_bytes() != b"old"
    assert not [p for p in out.rglob(".*")]  # no staging left


def test_two_outputs_made_one_by_a_link_inside_the_folder_are_refused(tmp_path, capsys) -> None:
    out = tmp_path / "mc"
    out.mkdir()
    (out / "summary.json").write_text("mine")
    (out / "runs.csv").symlink_to(out / "summary.json")
    code, stdout, err = run_cli([*MC, "--out", str(out)], capsys)
    assert_one_line_error(code, err)
    assert "are the same file" in err and stdout == ""
    assert (out / "summary.json").read_text() == "mine"


def test_a_full_device_fails_in_one_line_and_stays_a_device(tmp_path, capsys) -> None:
    full = tmp_path / "full"
    try:
        os.mknod(full, 0o666 | stat.S_IFCHR, os.stat("/dev/full").st_rdev)  # /dev/full's numbers, our node
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    code, out, err = run_cli([*SIM, "--csv", str(full)], capsys)
    assert_one_line_error(code, err)
    assert f"{full}: No space left on device" in err and out == ""
    assert stat.S_ISCHR(os.lstat(full).st_mode) and _names(tmp_path) == ["full"]
