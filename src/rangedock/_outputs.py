"""One rule for every file rangedock writes (issue 22): the CLI's outputs and the library's writers.

* An output is never an input of the same command, nor another of its outputs: declared
  together (:meth:`Outputs.input`, :meth:`Outputs.file`), a clash is an :class:`OutputError`
  naming both, raised before any work.
* A regular file (or a new one) is written atomically: the writer fills a private staging
  folder beside it (so a bag's metadata or any message names the file the user asked for, never
  a temporary one), and the result is renamed onto the path when everything succeeded; an
  existing file keeps its permissions, a new one gets ``0666 & ~umask``.
* A symlink's target is written; the link stays.
* A path that exists and is not a regular file: a character or block device or a FIFO is
  written through (the staged bytes copied into it: ``/dev/null`` stays a device, a FIFO's
  reader gets the data); a socket is refused; a folder where a file is asked for is refused.
* Missing folders: the folder that holds an output must exist (an :class:`OutputError`
  otherwise). rangedock creates only what it was asked to write: a file, or an output folder
  itself (``--out DIR``), never the folders above it.
* On any error, or an interrupt, nothing is left: staging folders are removed, output folders
  that were created and stayed empty too.

No global state: the command line's interrupt flag reaches :class:`Outputs` through
``commit_check``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from .errors import OutputError

__all__ = ["Outputs", "OutputError", "write_file", "staged", "open_stream", "same_file", "numbered", "reword"]

PathLike = str | os.PathLike[str]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _real(path: PathLike) -> Path:
    """Where writing ``path`` lands: a symlink's (final) target, made absolute."""
    return Path(os.path.realpath(os.path.abspath(path)))


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether writing ``a`` would write ``b`` or into the folder ``b`` (same name after the
    links are followed, the same inode (a hard link), or inside ``b`` when it is a folder)."""
    ra, rb = _real(a), _real(b)
    if ra == rb or rb in ra.parents:
        return True
    with contextlib.suppress(OSError):
        return os.path.samefile(ra, rb)
    return False


def _label(label: str | None, path: PathLike) -> str:
    return f"{label} {path}" if label else str(path)


def _kind(path: PathLike, label: str | None, *, folder: bool = False) -> tuple[Path, str]:
    """(destination, kind): kind is "new", "file", "folder" or "stream" (device, FIFO).
    Raises OutputError for what rangedock never writes over."""
    real = _real(path)
    try:
        st = os.stat(real)
    except FileNotFoundError:
        parent = real.parent
        if not parent.is_dir():
            shown = Path(path).parent if not os.path.islink(path) else parent
            raise OutputError(f"{_label(label, path)}: the folder {shown} does not exist (rangedock creates the "
                              "output, not the folders above it)") from None
        return real, "new"
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        if folder:
            return real, "folder"
        raise OutputError(f"{_label(label, path)}: is a folder, not a file")
    if stat.S_ISREG(mode):
        if folder:
            raise OutputError(f"{_label(label, path)}: is a file, not a folder")
        return real, "file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) or stat.S_ISFIFO(mode):
        if folder:
            raise OutputError(f"{_label(label, path)}: is a device or FIFO; a folder output cannot go there")
        return real, "stream"
    raise OutputError(f"{_label(label, path)}: is a socket (or another special file) rangedock does not write to")


def reword(exc: BaseException, staged: Path, user: PathLike) -> BaseException:
    """``exc`` with the staging path ``staged`` (and what is under it) in its message replaced by
    the user's path ``user``; ``exc`` itself when it names neither."""
    text_staged, text_user = str(staged), str(user)
    if isinstance(exc, OSError) and exc.errno is not None:
        name = None if exc.filename is None else str(exc.filename)
        if name is None or name.startswith(str(staged.parent)):
            if name is not None and name.startswith(text_staged):
                text_user += name[len(text_staged):]  # a file inside a staged folder
            return type(exc)(exc.errno, exc.strerror or str(exc), text_user)
    new_args = tuple(a.replace(text_staged, text_user).replace(str(staged.parent) + os.sep, "")
                     if isinstance(a, str) else a for a in exc.args)
    if new_args != exc.args:
        with contextlib.suppress(Exception):
            return type(exc)(*new_args)
    return exc


class _Pending:
    __slots__ = ("user", "label", "dest", "kind", "stage", "staged")

    def __init__(self, user: PathLike, label: str | None, dest: Path, kind: str, stage: Path, staged: Path) -> None:
        self.user, self.label, self.dest, self.kind, self.stage, self.staged = user, label, dest, kind, stage, staged


class Outputs:
    """Files written together, all or nothing, under the rule of this module.

    ``out.input(label, path)`` names an input; ``out.file(path, label)`` declares an output
    (checked against every input and every other output, its folder checked and a staging
    place reserved in it, so an unwritable folder fails before the work) and returns the path
    the writer writes to; ``out.write(path, writer)`` runs ``writer(staged_path)``;
    ``out.folder(path, label)`` creates an output folder (its parent must exist). When the
    ``with`` block ends without an error (and ``commit_check()``, if given, does not raise),
    every staged output is put in place; otherwise everything is removed.

    ``folder_ok=True`` in :meth:`file` lets the writer produce a folder (a ROS 2 bag folder).
    """

    def __init__(self, *, commit_check: Callable[[], None] | None = None) -> None:
        self._inputs: list[tuple[str | None, PathLike]] = []
        self._pending: list[_Pending] = []
        self._made: list[Path] = []
        self._commit_check = commit_check

    # -- declaring ---------------------------------------------------------------------------
    def input(self, label: str | None, path: PathLike | None) -> None:
        """An input of the command: no output may be it (or, for a folder, inside it)."""
        if path is None:
            return
        for p in self._pending:
            if same_file(p.user, path):
                raise OutputError(f"{_label(p.label, p.user)} is the input {_label(label, path)}: an output never "
                                  "replaces an input; choose another name")
        self._inputs.append((label, path))

    def _check_clash(self, path: PathLike, label: str | None) -> None:
        for ilabel, ipath in self._inputs:
            if same_file(path, ipath):
                raise OutputError(f"{_label(label, path)} is the input {_label(ilabel, ipath)}: an output never "
                                  "replaces an input; choose another name")
        for p in self._pending:
            if _real(p.user) == _real(path) or same_file(path, p.user) or same_file(p.user, path):
                raise OutputError(f"{_label(label, path)} and {_label(p.label, p.user)} are the same file: each "
                                  "output needs its own name")

    def folder(self, path: PathLike, label: str | None = None) -> Path:
        """Create the output folder ``path`` now if missing (its parent must exist), and check that
        it can be written to; remembered, and removed again if the outputs are discarded and it
        stayed empty."""
        path = Path(path)
        for ilabel, ipath in self._inputs:
            if _real(path) == _real(ipath):
                raise OutputError(f"{_label(label, path)} is the input {_label(ilabel, ipath)}: an output never "
                                  "replaces an input; choose another name")
        dest, kind = _kind(path, label, folder=True)
        if kind == "new":
            try:
                os.mkdir(dest)
            except OSError as exc:
                raise type(exc)(exc.errno, exc.strerror, str(path)) from None
            self._made.append(dest)
        try:  # a folder that exists but cannot be written to fails now, not after the work
            tempfile.TemporaryFile(dir=dest).close()
        except OSError as exc:
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        return path

    def file(self, path: PathLike, label: str | None = None, *, folder_ok: bool = False) -> Path:
        """Declare the output ``path`` (checked now) and return where its writer writes it. A
        path declared already returns its staging path again."""
        for p in self._pending:  # the same name declared again (a link to it is another name: a clash)
            if os.path.abspath(p.user) == os.path.abspath(path) and (label is None or p.label == label):
                return p.staged
        self._check_clash(path, label)
        dest, kind = _kind(path, label, folder=folder_ok)
        if kind == "folder" and not folder_ok:  # pragma: no cover - _kind raised
            raise OutputError(f"{_label(label, path)}: is a folder, not a file")
        where = dest.parent if kind != "stream" else Path(tempfile.gettempdir())
        try:
            stage = Path(tempfile.mkdtemp(dir=where, prefix=f".{dest.name}.", suffix=".tmp"))
        except OSError as exc:
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        name = dest.name if kind != "stream" else Path(path).name or "output"
        p = _Pending(path, label, dest, kind, stage, stage / name)
        self._pending.append(p)
        return p.staged

    # -- writing -----------------------------------------------------------------------------
    def write(self, path: PathLike, writer: Callable[[Path], Any], label: str | None = None, *,
              folder_ok: bool = False) -> Path:
        """``writer(staged)`` writes ``path``'s content; an error names ``path``, never the staging one."""
        staged = self.file(path, label, folder_ok=folder_ok)
        try:
            writer(staged)
        except Exception as exc:
            new = reword(exc, staged, path)
            if new is exc:
                raise
            raise new from None
        return Path(path)

    def place(self, src: PathLike, path: PathLike, label: str | None = None) -> Path:
        """Move an already written file ``src`` (same file system) to be put at ``path`` at the end."""
        os.replace(src, self.file(path, label))
        return Path(path)

    # -- ending ------------------------------------------------------------------------------
    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            self.discard()
            return
        try:
            if self._commit_check is not None:
                self._commit_check()
            self.commit()
        except BaseException:
            self.discard()
            raise

    def commit(self) -> None:
        new_mode = 0o666 & ~_umask()
        for p in self._pending:  # every output is there before any is put in place
            if not os.path.lexists(p.staged):
                raise OutputError(f"{_label(p.label, p.user)}: the writer produced nothing")
        for p in self._pending:
            try:
                self._put(p, new_mode)
            except OSError as exc:
                raise type(exc)(exc.errno, exc.strerror, str(p.user)) from None
            shutil.rmtree(p.stage, ignore_errors=True)
        self._pending = []
        self._made = []

    @staticmethod
    def _put(p: _Pending, new_mode: int) -> None:
        if p.kind == "stream":
            if p.staged.is_dir():
                raise OutputError(f"{_label(p.label, p.user)}: is a device or FIFO; a bag folder cannot go there")
            with open(p.staged, "rb") as src, open(p.dest, "wb") as dst:  # written through, never replaced
                shutil.copyfileobj(src, dst, 1 << 20)
            return
        if p.staged.is_dir():
            os.chmod(p.staged, 0o777 & ~_umask())
            if p.kind == "folder":  # an earlier bag folder: moved aside, then replaced
                old = p.stage / ".old"
                os.replace(p.dest, old)
            os.replace(p.staged, p.dest)
            return
        mode = new_mode
        if p.kind == "file":
            mode = stat.S_IMODE(os.stat(p.dest).st_mode)
        os.chmod(p.staged, mode)
        os.replace(p.staged, p.dest)

    def discard(self) -> None:
        for p in self._pending:
            shutil.rmtree(p.stage, ignore_errors=True)
        self._pending = []
        for d in reversed(self._made):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty
        self._made = []


def write_file(path: PathLike, writer: Callable[[Path], Any], *, folder_ok: bool = False) -> Path:
    """Write one output under this module's rule: ``writer(staged)`` fills it; returns ``Path(path)``."""
    with Outputs() as out:
        out.write(path, writer, folder_ok=folder_ok)
    return Path(path)


@contextlib.contextmanager
def staged(path: PathLike) -> Iterator[Path]:
    """``with staged(p) as tmp: write(tmp)``: ``p`` appears complete or not at all."""
    with Outputs() as out:
        tmp = out.file(path)
        try:
            yield tmp
        except Exception as exc:
            new = reword(exc, tmp, path)
            if new is exc:
                raise
            raise new from None


def check_stream_target(path: PathLike, label: str | None = None) -> Path:
    """Check an output written as it goes (a flight log): its folder exists, it is no folder or
    socket. Returns where writing lands (a symlink's target)."""
    return _kind(path, label)[0]


def open_stream(path: PathLike, label: str | None = None) -> Any:
    """Open an output that is written as it goes (a flight log, flushed row by row, so a kill
    leaves what was flown): not atomic by design, but under the same rule otherwise: a symlink's
    target is written (the link stays), a device or FIFO written through, a socket or folder
    refused, its folder must exist."""
    dest = check_stream_target(path, label)
    try:
        return open(dest, "w", encoding="utf-8")  # noqa: SIM115 - the caller closes it
    except OSError as exc:
        raise type(exc)(exc.errno, exc.strerror, str(path)) from None


def numbered(path: PathLike) -> Path:
    """``path`` if nothing is there, else the first free ``stem-2.suffix``, ``stem-3.suffix``, ...
    (a default output location never overwrites an earlier run)."""
    path = Path(path)
    if not os.path.lexists(path):
        return path
    stem, suffix = (path.stem, path.suffix) if path.suffix and not path.is_dir() else (path.name, "")
    k = 2
    while True:
        candidate = path.with_name(f"{stem}-{k}{suffix}")
        if not os.path.lexists(candidate):
            return candidate
        k += 1
