"""Where commands and nodes write, checked before any long work starts.

Rules (docs/development.md, "Bad input and damage"):

- a name that becomes a file name (a configuration's ``name``, a sweep key) is a file name only:
  no directory part, no ``..``, no control character; the file is resolved under its output
  folder and must stay there (a symbolic link out of it is refused);
- an existing file is replaced only when asked (``--overwrite``, the analysis node's
  ``overwrite``); a directory where a file belongs is refused;
- an output is never one of the command's inputs, whatever the path says: ``--overwrite`` replaces
  an old output, never what the command reads (the same file through a symbolic link, a hard link
  or another spelling of the path is refused too);
- the folder is created if needed and proven writable by creating (and removing) a file in it,
  which, unlike ``os.access``, also holds for root and read-only mounts;
- a file is written whole or not at all (:class:`StagedOutputs`, :func:`atomic_output`): into a
  temporary file beside it, renamed into place (``os.replace``) once every file of the command
  is complete; a write that fails (a full disk, ``ulimit -f``, a quota) removes the temporary
  files and leaves the old ones as they were.

Every refusal is an :class:`OutputError` (a SpinrigError: exit code 2) naming the option, the path
and what to do; a write that fails is a :class:`WriteFailure` (exit code 1) naming the file and the
system's reason.
"""

from __future__ import annotations

import os
import secrets
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType

from rig_sim.errors import RunFailure, SpinrigError

NAME_MAX_BYTES = 255
"""Longest file name (bytes, UTF-8) of Linux file systems (NAME_MAX)."""
OVERWRITE_HINT = "give --overwrite to replace it"
"""What a command's refusal of an existing file suggests (a node names its parameter instead)."""
TEMPORARY_STEM_BYTES = 120
"""Most bytes of the target's name in its temporary file's name (which adds ~20 bytes: NAME_MAX)."""
PARTIAL = "partial"
"""Marks a temporary file: ``.<stem>.<random>.partial<suffix>`` (the suffix kept for writers that
infer the format from it, such as matplotlib's savefig)."""


class OutputError(SpinrigError):
    """An output that cannot be written where it was asked for."""


class WriteFailure(RunFailure, OutputError):
    """Writing an output failed (no space, file too large, quota, I/O error): exit code 1."""

    def __init__(self, path: str | Path, reason: str, kept: bool) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"cannot write {path}: {reason}" + ("; the old file is kept" if kept else ""))

    @classmethod
    def from_os_error(cls, path: str | Path, exc: OSError, kept: bool) -> WriteFailure:
        return cls(path, exc.strerror or str(exc), kept)


def file_name_problem(name: str) -> str:
    """Why ``name`` cannot be a file name of its own ("" if it can)."""
    if not name:
        return "is empty"
    if name in (".", ".."):
        return f"is {name!r}, a directory"
    if "/" in name or "\\" in name:
        return "has a directory part ('/' or '\\')"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "has a control character (newline, tab, NUL, ...)"
    if len(name.encode("utf-8", "surrogatepass")) > NAME_MAX_BYTES:
        return f"is longer than {NAME_MAX_BYTES} bytes"
    return ""


def writable_folder(folder: Path, what: str) -> Path:
    """``folder``, created if needed and proven writable; OutputError otherwise."""
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{what} {folder} is a file, not a directory")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {folder}: cannot create the directory ({exc.strerror})") from None
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".spinrig-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"{what} {folder} is not writable ({exc.strerror})") from None
    return folder


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file: the same inode (symbolic and hard links included), or,
    if either cannot be read, the same resolved path."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def refuse_inputs(path: Path, inputs: Iterable[str | Path], what: str) -> None:
    """OutputError if ``path`` is one of ``inputs`` (files the command reads)."""
    for given in inputs:
        if same_file(path, given):
            alias = "" if str(given) == str(path) else f" (the same file as {given})"
            raise OutputError(f"{what} {path} is an input of this command{alias}: name another file "
                              "(--overwrite replaces an old output, never what the command reads)")


def _check_target(path: Path, overwrite: bool, what: str, hint: str) -> None:
    if path.is_dir():
        raise OutputError(f"{what} {path} is a directory; name a file")
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise OutputError(f"{what} {path} exists; {hint}")


class OutputFolder:
    """The files one command writes into one folder: each checked by :meth:`file` before the work."""

    def __init__(self, folder: str | Path, overwrite: bool = False, what: str = "--out-dir",
                 hint: str = OVERWRITE_HINT, inputs: Iterable[str | Path] = ()) -> None:
        self.folder = writable_folder(Path(folder), what)
        self.overwrite = overwrite
        self.what = what
        self.hint = hint
        self.inputs = tuple(inputs)
        """Files the command reads: never an output (:func:`refuse_inputs`)."""

    def file(self, name: str, source: str = "") -> Path:
        """``folder/name``; ``source`` says where the name came from (e.g. ``config name``)."""
        problem = file_name_problem(name)
        label = source or "output file name"
        if problem:
            raise OutputError(f"{label} {name!r} {problem}: it must be a file name in {self.what} {self.folder}")
        path = self.folder / name
        if path.is_symlink() and path.resolve().parent != self.folder.resolve():
            raise OutputError(f"{self.what} {path} is a link to {path.resolve()}, outside {self.folder}")
        refuse_inputs(path, self.inputs, self.what)
        _check_target(path, self.overwrite, self.what, self.hint)
        return path


def output_file(given: str | Path, overwrite: bool, what: str, hint: str = OVERWRITE_HINT,
                inputs: Iterable[str | Path] = ()) -> Path:
    """A file path given by the user (``--rrd``, ``calibrate --out``, a node's ``*_path``): its
    folder writable, the path not a directory nor one of ``inputs`` (the files the command reads),
    an existing file replaced only with ``overwrite``."""
    text = str(given)
    path = Path(given)
    problem = "ends in a directory separator" if text.endswith(os.sep) else file_name_problem(path.name)
    if problem:
        raise OutputError(f"{what} {text!r} must name a file: its last part {problem}")
    writable_folder(path.parent, f"{what} {path}: its directory")
    refuse_inputs(path, inputs, what)
    _check_target(path, overwrite, what, hint)
    return path


def _temporary_file(target: Path) -> Path:
    """A new empty file beside ``target`` (same folder, so the rename is atomic), its mode as a new
    file's (the umask applies)."""
    stem = target.stem.encode("utf-8", "surrogateescape")[:TEMPORARY_STEM_BYTES].decode("utf-8", "ignore")
    while True:
        candidate = target.with_name(f".{stem}.{secrets.token_hex(4)}.{PARTIAL}{target.suffix}")
        try:
            os.close(os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return candidate
        except FileExistsError:
            continue


def _sync(path: Path) -> None:
    """Hand the file's bytes to the disk: a late ENOSPC (delayed allocation, NFS) shows here."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class StagedOutputs:
    """Files written in full, then renamed into place together when the ``with`` block ends
    without an exception (any exception: every temporary file removed, the old files kept).

    ::

        with StagedOutputs() as out:
            with out.write(csv_path) as tmp:
                write_csv(result, tmp)
            with out.write(png_path) as tmp:
                fig.savefig(tmp)

    An OSError inside :meth:`write` becomes a :class:`WriteFailure` naming that file. A target
    that is a symbolic link is written through it (the link stays).
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []
        """(target, its temporary file) of every file written so far."""

    def __enter__(self) -> StagedOutputs:
        return self

    @contextmanager
    def write(self, path: str | Path) -> Iterator[Path]:
        """A temporary path to write ``path``'s content to (the suffix is ``path``'s)."""
        target = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
        try:
            temporary = _temporary_file(target)
        except OSError as exc:
            raise WriteFailure.from_os_error(path, exc, target.exists()) from None
        self._staged.append((target, temporary))
        try:
            yield temporary
            _sync(temporary)
        except OSError as exc:
            raise WriteFailure.from_os_error(path, exc, target.exists()) from None

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if kind is None:
                for target, temporary in self._staged:
                    try:
                        os.replace(temporary, target)
                    except OSError as error:
                        raise WriteFailure.from_os_error(target, error, target.exists()) from None
        finally:
            for _, temporary in self._staged:
                temporary.unlink(missing_ok=True)


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """One file written whole or not at all (:class:`StagedOutputs` of one)."""
    with StagedOutputs() as out, out.write(path) as temporary:
        yield temporary


def write_text(path: str | Path, text: str) -> None:
    """``path`` holds ``text`` (UTF-8), written whole or not at all."""
    with atomic_output(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
