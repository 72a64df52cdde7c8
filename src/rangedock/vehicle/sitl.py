"""Start and stop ArduCopter SITL (the real firmware built for Linux) for tests and benchmarks.

rangedock does not ship the firmware (GPLv3); point :class:`ArduCopterSitl` at a folder holding
``arducopter`` and ``copter.parm`` (the tests and benchmarks use ``../shared/tools/ardupilot-sitl``
next to the repository; ``$RANGEDOCK_ARDUPILOT_SITL`` names another). SITL binds its TCP ports
on every interface: run it inside a private network namespace
(``unshare -n sh -c 'ip link set lo up && exec ...'``), see docs/flight.md.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

from .. import _validate as check
from ..errors import LinkError, ParameterError
from .px4_sitl import _die_with_parent

__all__ = ["ArduCopterSitl", "sitl_dir", "ENV_VAR", "DEFAULT_HOME", "GPS_DENIED_PARM"]

#: Environment variable naming the folder that holds the ``arducopter`` binary.
ENV_VAR = "RANGEDOCK_ARDUPILOT_SITL"

#: ArduPilot's default SITL home (Canberra model flying club): lat, lon, alt [m], heading [deg].
DEFAULT_HOME = (-35.363261, 149.165230, 584.0, 353.0)

#: The parameter file that makes EKF3 fly from optical flow and a rangefinder (no GPS).
GPS_DENIED_PARM = "gps-denied-flow.parm"


def sitl_dir(folder: str | Path | None = None) -> Path:
    """The SITL folder: ``folder``, else ``$RANGEDOCK_ARDUPILOT_SITL``, else
    ``<repository>/../shared/tools/ardupilot-sitl``. Not checked for existence."""
    if folder is not None:
        return Path(folder)
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3].parent / "shared" / "tools" / "ardupilot-sitl"


class ArduCopterSitl:
    """One ArduCopter SITL process, in its own temporary working directory.

    ``with ArduCopterSitl(speedup=20, gps=False) as sitl: link = MavlinkLink(sitl.connection)``.

    Parameters
    ----------
    folder : path, optional
        Where ``arducopter`` and its parameter files are (see :func:`sitl_dir`).
    instance : int
        ``-I N``: every port shifts by 10 N (several vehicles side by side).
    speedup : float
        Simulated seconds per wall second (SITL tops out near 100x on 2 cores; 50x is reliable).
    gps : bool
        False adds ``gps-denied-flow.parm`` (EKF3 from optical flow and the rangefinder; send an
        origin before arming).
    home : (lat, lon, alt, heading)
        Start position; default :data:`DEFAULT_HOME`.
    parm_files : sequence of paths
        More parameter files, after the defaults.
    params : dict
        Single parameters, written to one more parameter file (e.g. ``{"GUID_TIMEOUT": 3}``).
    serial1 : bool
        Keep SITL's second TCP port (5762 + 10 N) open for a second MAVLink client (a "pilot" or
        an observer); default True.
    model : str
        SITL frame model (default "+", a quad).
    serial0 : str or None
        SITL's first MAVLink port instead of TCP 5760 + 10 N, e.g. ``udpclient:127.0.0.1:14560``
        (the vehicle sends its MAVLink there and starts at once, without waiting for a client).
    """

    def __init__(
        self,
        folder: str | Path | None = None,
        *,
        instance: int = 0,
        speedup: float = 20.0,
        gps: bool = True,
        home: Sequence[float] = DEFAULT_HOME,
        parm_files: Sequence[str | Path] = (),
        params: dict[str, float] | None = None,
        serial1: bool = True,
        model: str = "+",
        serial0: str | None = None,
    ) -> None:
        self.folder = sitl_dir(folder)
        self.binary = self.folder / "arducopter"
        if not self.binary.is_file():
            raise LinkError(
                f"ArduCopter SITL not found: no {self.binary} (set ${ENV_VAR} to the folder holding the "
                "arducopter binary and copter.parm; see docs/flight.md)"
            )
        self.instance = check.count(instance, "instance", minimum=0)
        self.speedup = check.real(speedup, "speedup", minimum=0.0, strict=True)
        self.gps = check.flag(gps, "gps")
        home = [float(x) for x in home]
        if len(home) != 4:
            raise ParameterError(f"home must be lat, lon, alt, heading, got {home!r}")
        self.home = tuple(home)
        defaults = [self.folder / "copter.parm"]
        if not self.gps:
            defaults.append(self.folder / GPS_DENIED_PARM)
        defaults += [Path(p) for p in parm_files]
        for p in defaults:
            if not p.is_file():
                raise LinkError(f"SITL parameter file not found: {p}")
        self.defaults = defaults
        self.params = dict(params or {})
        self.serial1 = check.flag(serial1, "serial1")
        self.model = model
        self.serial0 = serial0
        self.process: subprocess.Popen[bytes] | None = None
        self.workdir: Path | None = None

    # -- ports ------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The first MAVLink TCP port (5760 + 10 N); SITL starts the vehicle when it is connected."""
        return 5760 + 10 * self.instance

    @property
    def connection(self) -> str:
        """pymavlink connection string of the first port."""
        return f"tcp:127.0.0.1:{self.port}"

    @property
    def second_connection(self) -> str:
        """The second client's port (SERIAL1, 5762 + 10 N), open when ``serial1`` is set."""
        if not self.serial1:
            raise ParameterError("this SITL was started with serial1=False: no second port")
        return f"tcp:127.0.0.1:{self.port + 2}"

    # -- life -------------------------------------------------------------------------------
    def start(self) -> ArduCopterSitl:
        if self.process is not None:
            return self
        self.workdir = Path(tempfile.mkdtemp(prefix=f"rangedock-sitl{self.instance}-"))
        defaults = list(self.defaults)
        if self.params:
            extra = self.workdir / "rangedock.parm"
            extra.write_text("".join(f"{k} {v}\n" for k, v in self.params.items()))
            defaults.append(extra)
        lat, lon, alt, hdg = self.home
        cmd = [
            str(self.binary), "--model", self.model, "--speedup", f"{self.speedup:g}",
            "--defaults", ",".join(str(p) for p in defaults), f"-I{self.instance}",
            "--home", f"{lat:.7f},{lon:.7f},{alt:g},{hdg:g}", "-w",
            "--serial2", "none",
        ]
        if not self.serial1:
            cmd += ["--serial1", "none"]
        if self.serial0 is not None:
            cmd += ["--serial0", self.serial0]
        self._log: IO[bytes] | None = open(self.workdir / "sitl.out", "wb")  # noqa: SIM115 - closed in stop()
        try:
            # it dies with the process that started it: no orphan SITL holding its ports (a
            # campaign's flight process killed mid-flight)
            self.process = subprocess.Popen(cmd, cwd=self.workdir, stdout=self._log, stderr=subprocess.STDOUT,
                                            stdin=subprocess.DEVNULL, preexec_fn=_die_with_parent)
        except OSError as exc:  # not executable, wrong architecture...: no log file or folder left behind
            self.stop()
            raise LinkError(f"cannot start ArduCopter SITL {self.binary}: {exc}") from None
        time.sleep(0.05)
        if self.process.poll() is not None:
            out = (self.workdir / "sitl.out").read_text(errors="replace")[-500:]
            self.stop()
            raise LinkError(f"ArduCopter SITL exited at start: {out.strip()}")
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the process (SIGTERM, then SIGKILL after ``timeout``) and remove its folder."""
        proc, self.process = self.process, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log = getattr(self, "_log", None)
        if log is not None:
            log.close()
            self._log = None
        if self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.workdir = None

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def __enter__(self) -> ArduCopterSitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
