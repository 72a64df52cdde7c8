"""Start and stop PX4 SITL (its built-in SIH quadrotor physics) for tests, benchmarks and demos.

PX4 v1.16's ``px4_sitl_default`` build runs the real flight stack with the SIH physics in
lockstep (no Gazebo). :class:`Px4Sitl` starts one instance in a fresh working directory and
waits for its heartbeat::

    with Px4Sitl(sitl_dir, speed_factor=8, params={"COM_OBL_RC_ACT": 5}) as px4:
        link = mavutil.mavlink_connection(px4.connection_string)   # udpin:127.0.0.1:14540+N
        ...
        px4.stop()                       # PX4 exits; its ULog is complete
        shutil.copy(px4.ulog_path, ...)  # the working dir is removed when the block ends

What it takes care of (see docs/px4.md for the measured behaviour):

* the instance number ``-i N`` (0-9): PX4 serves MAVLink on UDP 14580+N and sends to
  14540+N, and keeps ``/tmp/px4_lock-N`` and ``/tmp/px4-sock-N``, so two instances on one
  machine need distinct numbers even in distinct network namespaces. With ``instance=None``
  the first free number is claimed (a lock held for the life of the launcher, so parallel
  test processes never pick the same one); both files are removed after PX4 exits.
* ``PX4_SIM_SPEED_FACTOR``: lockstep at N times real time (PX4's start-up script then scales
  COM_OF_LOSS_T, COM_RC_LOSS_T, COM_DL_LOSS_T and COM_OBC_LOSS_T by N, so they keep their
  wall-clock length and grow N-fold in vehicle time).
* parameters at boot through PX4's ``PX4_PARAM_<NAME>`` environment variables, and EKF2
  told what SIH's barometer is (:data:`SIH_SENSOR_PARAMS`, on by default): PX4's defaults
  describe a real barometer, and with them EKF2 flies SIH on its GPS height and IMU, whose
  vertical velocity error climbs or sinks the vehicle by a metre and more in Hold.
* the module commands (``px4-param``, ...) the start-up script calls: when the PX4 tree's
  ``bin/px4-*`` are not usable symlinks (a copy that flattened them), links to ``bin/px4``
  are made in the working directory and put first on PATH.

PX4 binds every interface: run the process that uses this launcher inside a private network
namespace (``unshare -n sh -c 'ip link set lo up && exec python ...'``), as the tests do.
This module needs nothing beyond the standard library; talking MAVLink to the vehicle is the
vehicle link's job (``[mavlink]`` extra).
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO

from ..errors import LinkError, ParameterError

__all__ = ["Px4Sitl", "ENV_VAR", "find_px4_sitl", "default_px4_sitl", "MAX_INSTANCE", "SIH_SENSOR_PARAMS"]

#: Environment variable naming the PX4 SITL tree (the folder holding ``bin/px4`` and ``etc``).
ENV_VAR = "RANGEDOCK_PX4_SITL"

#: Highest instance number: above 9 PX4 sends every instance's offboard link to one port (14549).
MAX_INSTANCE = 9

#: PX4 SITL's airframe for the SIH quadrotor and its model name.
SIH_QUADX_AUTOSTART = 10040
SIH_QUADX_MODEL = "sihsim_quadx"

#: EKF2 settings for the sensors SIH simulates, applied by :class:`Px4Sitl` unless
#: ``sih_sensor_params=False`` (``params`` given to it override them). ``benchmarks/px4_sensors.py``
#: measures SIH's sensors against its truth (docs/px4.md, "EKF2 on SIH's sensors"): its barometer
#: reads the true altitude to centimetres (std; an offset of decimetres that drifts slowly), its
#: GPS altitude to about half a metre (white) while reporting a larger epv, and its GPS velocity
#: several times better than the accuracy it reports. PX4's default EKF2_BARO_NOISE (3.5 m, for a
#: real baro's temperature and airflow errors) makes EKF2 weigh that baro at a thousandth of its
#: worth, so its height comes from the noisy GPS height through an IMU-driven vertical velocity
#: that is off the truth by decimetres per second. Telling EKF2 the baro's noise (0.1 m: the
#: measured std rounded up for the drift) and taking the baro as the height reference holds the
#: true height in Hold to about half a metre. (The GPS velocity's over-stated accuracy cannot be
#: corrected by a parameter: EKF2 takes the larger of the reported one and EKF2_GPS_V_NOISE.)
SIH_SENSOR_PARAMS: dict[str, float | int] = {"EKF2_HGT_REF": 0, "EKF2_BARO_NOISE": 0.1}

_CLAIM = "/tmp/rangedock-px4-claim-{}"
_PX4_LOCK = "/tmp/px4_lock-{}"
_PX4_SOCK = "/tmp/px4-sock-{}"


def default_px4_sitl() -> Path:
    """``$RANGEDOCK_PX4_SITL``, else ``<repository>/../shared/tools/px4-sitl`` (not checked)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "tools" / "px4-sitl"


def find_px4_sitl(root: str | os.PathLike[str] | None = None) -> Path:
    """The PX4 SITL tree: ``root``, else :func:`default_px4_sitl`; checked to hold ``bin/px4`` and ``etc``.

    Raises
    ------
    FileNotFoundError
        When neither is given, or the folder has no executable ``bin/px4`` or no ``etc``
        (the message says what is missing and how to point at a PX4 build).
    """
    root = default_px4_sitl() if root is None else Path(root)
    binary = root / "bin" / "px4"
    if not binary.is_file() or not os.access(binary, os.X_OK):
        raise FileNotFoundError(f"PX4 SITL binary not found: {binary} is missing or not executable "
                                "(build PX4 with 'make px4_sitl_default' and pass its build folder, "
                                f"the one holding bin/px4 and etc/, or set {ENV_VAR})")
    if not (root / "etc" / "init.d-posix" / "rcS").is_file():
        raise FileNotFoundError(f"PX4 SITL start-up scripts not found: {root / 'etc' / 'init.d-posix' / 'rcS'} "
                                "is missing (the etc/ folder of a px4_sitl_default build)")
    return root


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: PX4 gets SIGKILL when the process that launched it dies (no orphan SITL holding its port)."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _mavlink2_msgid(packet: bytes) -> int | None:
    """The message id of a MAVLink 2 packet (None for anything else)."""
    if len(packet) >= 10 and packet[0] == 0xFD:
        return packet[7] | packet[8] << 8 | packet[9] << 16
    if len(packet) >= 6 and packet[0] == 0xFE:  # MAVLink 1
        return packet[5]
    return None


def _lock_is_held(path: str) -> bool:
    """True when a live process holds a POSIX lock on ``path`` (PX4 locks its /tmp/px4_lock-N)."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        fcntl.lockf(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


class Px4Sitl:
    """One PX4 SITL (SIH) instance; a context manager (``close`` on exit).

    Parameters
    ----------
    root : path, optional
        The PX4 SITL tree (``bin/px4``, ``etc``); default :func:`default_px4_sitl`.
    instance : int, optional
        PX4's ``-i N`` (0-9). None (default): the first number no other launcher or PX4 uses.
    speed_factor : float
        ``PX4_SIM_SPEED_FACTOR``: lockstep at this multiple of real time (about 10 is the
        ceiling on 2 cores). 1 is real time.
    params : mapping, optional
        Parameters set at boot (``PX4_PARAM_<NAME>=value``), e.g. ``{"COM_OBL_RC_ACT": 5}``.
        The four loss timeouts the speed factor scales are overwritten by that scaling.
        These override :data:`SIH_SENSOR_PARAMS`.
    sih_sensor_params : bool
        Set :data:`SIH_SENSOR_PARAMS` (EKF2 told the noise of SIH's barometer). Default True;
        False flies PX4's defaults.
    workdir : path, optional
        PX4's working directory (parameters, dataman, ``log/``); kept after ``close``. Default:
        a new temporary directory, removed by ``close`` unless ``keep=True``.
    keep : bool
        Keep the temporary working directory (and its ULog) after ``close``.
    start : bool
        Start at once (default). Otherwise call :meth:`start`.
    timeout : float
        Seconds to wait for the first heartbeat.
    env : mapping, optional
        More environment variables for PX4.
    """

    def __init__(
        self,
        root: str | os.PathLike[str] | None = None,
        *,
        instance: int | None = None,
        speed_factor: float = 1.0,
        params: Mapping[str, float | int] | None = None,
        sih_sensor_params: bool = True,
        workdir: str | os.PathLike[str] | None = None,
        keep: bool = False,
        start: bool = True,
        timeout: float = 30.0,
        env: Mapping[str, str] | None = None,
    ) -> None:
        if instance is not None and not (isinstance(instance, int) and 0 <= instance <= MAX_INSTANCE):
            raise ParameterError(f"instance must be an integer 0-{MAX_INSTANCE} (PX4 -i N), got {instance!r}")
        if not (isinstance(speed_factor, int | float) and 0.1 <= float(speed_factor) <= 100.0):
            raise ParameterError(f"speed_factor must be a number of times real time in [0.1, 100], "
                                 f"got {speed_factor!r}")
        self.params = {**(SIH_SENSOR_PARAMS if sih_sensor_params else {}), **(params or {})}
        for name in self.params:
            if not name or not name.replace("_", "").isalnum() or not name.isupper():
                raise ParameterError(f"PX4 parameter names are upper case letters, digits and _, got {name!r}")
        self.speed_factor = float(speed_factor)
        self.root = find_px4_sitl(root)
        self._requested_instance = instance
        self.instance: int = -1
        self._claim_fd: int | None = None
        self._own_dir = workdir is None
        self._workdir_arg = Path(workdir) if workdir is not None else None
        self.workdir: Path | None = None
        self.keep = keep
        self.timeout = float(timeout)
        self.extra_env = dict(env or {})
        self.process: subprocess.Popen[bytes] | None = None
        self.returncode: int | None = None
        self._out: IO[bytes] | None = None
        if start:
            self.start()

    # -- ports and files -----------------------------------------------------------------
    @property
    def mavlink_port(self) -> int:
        """The UDP port PX4 sends its offboard (onboard-mode) link to: 14540 + N."""
        return 14540 + self.instance

    @property
    def px4_port(self) -> int:
        """The UDP port PX4 listens on for that link: 14580 + N."""
        return 14580 + self.instance

    @property
    def connection_string(self) -> str:
        """The pymavlink connection string of the offboard link: ``udpin:127.0.0.1:<14540+N>``."""
        return f"udpin:127.0.0.1:{self.mavlink_port}"

    @property
    def lock_file(self) -> Path:
        return Path(_PX4_LOCK.format(self.instance))

    @property
    def socket_file(self) -> Path:
        return Path(_PX4_SOCK.format(self.instance))

    @property
    def output_path(self) -> Path:
        """PX4's console output (stdout and stderr), in the working directory."""
        assert self.workdir is not None
        return self.workdir / "px4.out"

    @property
    def ulog_path(self) -> Path | None:
        """The newest ULog PX4's logger wrote in the working directory (None before it opened one)."""
        if self.workdir is None:
            return None
        logs = sorted((self.workdir / "log").glob("*/*.ulg"), key=lambda p: (p.stat().st_mtime, str(p)))
        return logs[-1] if logs else None

    def output(self) -> str:
        """PX4's console output so far."""
        try:
            return self.output_path.read_text("utf-8", errors="replace")
        except (OSError, AssertionError):
            return ""

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    # -- instance numbers ----------------------------------------------------------------
    def _try_claim(self, n: int) -> bool:
        fd = os.open(_CLAIM.format(n), os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return False
        if _lock_is_held(_PX4_LOCK.format(n)):  # a PX4 started by something else
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            return False
        self._claim_fd = fd
        self.instance = n
        return True

    def _claim_instance(self) -> None:
        if self._requested_instance is not None:
            if not self._try_claim(self._requested_instance):
                raise LinkError(
                    f"PX4 SITL instance {self._requested_instance} is in use (another PX4 holds "
                    f"{_PX4_LOCK.format(self._requested_instance)} or another launcher claimed it); "
                    "pick another number or pass instance=None"
                )
            return
        for n in range(MAX_INSTANCE + 1):
            if self._try_claim(n):
                return
        raise LinkError(f"no free PX4 SITL instance number: 0-{MAX_INSTANCE} are all in use")

    def _release_instance(self) -> None:
        if self._claim_fd is not None:
            fcntl.flock(self._claim_fd, fcntl.LOCK_UN)
            os.close(self._claim_fd)
            self._claim_fd = None

    # -- start ----------------------------------------------------------------------------
    def _module_path(self) -> str | None:
        """A folder of px4-* links to bin/px4 when the tree's own are not usable (see module doc)."""
        bindir = self.root / "bin"
        probe = bindir / "px4-param"
        if probe.is_symlink() or (probe.is_file() and os.access(probe, os.X_OK) and probe.stat().st_size > 100):
            return None
        assert self.workdir is not None
        shim = self.workdir / "bin"
        shim.mkdir(exist_ok=True)
        px4 = bindir / "px4"
        for entry in bindir.iterdir():
            name = entry.name
            if not name.startswith("px4-") or (shim / name).exists():
                continue
            target = entry if name.endswith(".sh") else px4
            (shim / name).symlink_to(target.resolve())
        return str(shim)

    def _environment(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(
            PX4_SYS_AUTOSTART=str(SIH_QUADX_AUTOSTART),
            PX4_SIM_MODEL=SIH_QUADX_MODEL,
            HEADLESS="1",
            PX4_SIM_SPEED_FACTOR=f"{self.speed_factor:g}",
        )
        for name, value in self.params.items():
            env[f"PX4_PARAM_{name}"] = f"{value:g}" if isinstance(value, float) else str(value)
        env.update(self.extra_env)
        shim = self._module_path()
        if shim is not None:
            env["PATH"] = shim + os.pathsep + env.get("PATH", "")
        return env

    def start(self) -> Px4Sitl:
        """Launch PX4 and wait for its first heartbeat on :attr:`connection_string`.

        Raises
        ------
        LinkError
            The instance number is in use; PX4 exited during start-up (the message quotes its
            last output lines); no heartbeat within ``timeout`` seconds.
        """
        if self.process is not None:
            raise LinkError("this PX4 SITL was started already; make a new Px4Sitl")
        self._claim_instance()
        try:
            self._remove_files()  # stale ones of a PX4 that died
            if self._own_dir:
                self.workdir = Path(tempfile.mkdtemp(prefix=f"rangedock-px4-{self.instance}-"))
            else:
                assert self._workdir_arg is not None
                self.workdir = self._workdir_arg
                self.workdir.mkdir(parents=True, exist_ok=True)
            env = self._environment()
            # bind the client port before PX4 starts, so no early heartbeat is missed
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(("127.0.0.1", self.mavlink_port))
                self._out = open(self.output_path, "wb")  # noqa: SIM115 - closed in stop()
                self.process = subprocess.Popen(
                    [str(self.root / "bin" / "px4"), "-d", "-i", str(self.instance), "-w", str(self.workdir),
                     str(self.root / "etc")],
                    cwd=self.workdir, env=env, stdin=subprocess.DEVNULL, stdout=self._out,
                    stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=_die_with_parent,
                )
                atexit.register(self.close)
                self._wait_heartbeat(sock)
        except BaseException:
            self.close()
            raise
        return self

    def _wait_heartbeat(self, sock: socket.socket) -> None:
        deadline = time.monotonic() + self.timeout
        while True:
            if self.process is not None and self.process.poll() is not None:
                tail = " | ".join(self.output().strip().splitlines()[-4:])
                raise LinkError(f"PX4 SITL exited during start-up (code {self.process.returncode}): {tail}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkError(
                    f"no heartbeat from PX4 SITL on udp 127.0.0.1:{self.mavlink_port} within {self.timeout:g} s "
                    f"(its output is in {self.output_path})"
                )
            sock.settimeout(min(left, 0.2))
            try:
                packet = sock.recv(4096)
            except TimeoutError:
                continue
            if _mavlink2_msgid(packet) == 0:
                return

    # -- stop -----------------------------------------------------------------------------
    def stop(self, timeout: float = 10.0) -> int | None:
        """Stop PX4 (SIGINT, as Ctrl-C in its shell: its modules stop and the ULog is closed;
        SIGKILL after ``timeout`` s), remove its lock and socket files. Keeps the working dir.

        Returns PX4's exit code (None when it was never started)."""
        proc = self.process
        if proc is not None and proc.poll() is None:
            for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, sig)
                try:
                    proc.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if proc is not None:
            self.returncode = proc.poll()
        if self._out is not None:
            self._out.close()
            self._out = None
        if self.instance >= 0:
            self._remove_files()
        return self.returncode

    def _remove_files(self) -> None:
        if _lock_is_held(_PX4_LOCK.format(self.instance)):
            return  # another live PX4 owns it (never ours: we claimed a free number)
        for path in (self.lock_file, self.socket_file):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()

    def close(self) -> None:
        """:meth:`stop`, then remove the temporary working directory (unless ``keep``) and free the number."""
        atexit.unregister(self.close)
        self.stop()
        if self._own_dir and not self.keep and self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self._release_instance()

    def __enter__(self) -> Px4Sitl:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"Px4Sitl(instance={self.instance}, speed_factor={self.speed_factor:g}, {state}, workdir={self.workdir})"
