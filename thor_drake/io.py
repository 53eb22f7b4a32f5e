"""Output files: written whole or not at all, special files left alone.

How an output path is written depends on what it names:

- a regular file, or nothing yet: the data go to a hidden temporary file
  (``.NAME.XXXX.tmp``) in the same directory, which is then renamed over
  the path.  Readers see the old content or the new, never a mix.  An
  existing file keeps its permission bits (and, where allowed, its owner).
- a symbolic link: the same, for the file the link resolves to; the link
  stays a link.
- ``-``: standard output.
- a character device (``/dev/null``, a terminal), a FIFO, or one of
  ``/dev/stdout``, ``/dev/stderr``, ``/dev/fd/N``: written directly, in
  append mode, since a stream cannot be replaced by a rename.
- anything else (a directory, a block device, a socket): refused with
  :class:`~thor_drake.errors.ThorInputError`.

A write that fails (disk full, permission denied, a file system that does
not allow new files, such as ``/proc``) raises ``ThorInputError("cannot
write PATH: ...")`` and leaves no temporary file.  Neither does SIGTERM
during a write: the temporary file is removed, then the signal takes its
usual course.
"""

import contextlib
import json
import os
import signal
import stat
import sys
import tempfile
import threading
from pathlib import Path

from thor_drake.errors import ThorInputError

#: The path that means standard output.
STDOUT = "-"

_STD_STREAM_PATHS = ("/dev/stdout", "/dev/stderr")
_FD_PATH_PREFIXES = ("/dev/fd/", "/proc/self/fd/")

_STDOUT, _STREAM, _FILE = "stdout", "stream", "file"


def _kind(path: str) -> str:
    """How ``path`` is written: ``_STDOUT``, ``_STREAM`` or ``_FILE``
    (a regular file, a symlink to one, or nothing yet)."""
    if path == STDOUT:
        return _STDOUT
    is_fd_alias = (path in _STD_STREAM_PATHS
                   or path.startswith(_FD_PATH_PREFIXES))
    try:
        mode = os.stat(path).st_mode          # follows symbolic links
    except FileNotFoundError:
        return _FILE
    except OSError as e:
        raise ThorInputError(f"cannot write {path}: {e.strerror}") from e
    if stat.S_ISDIR(mode):
        raise ThorInputError(f"output path {path} is a directory")
    if is_fd_alias or stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return _STREAM
    if stat.S_ISREG(mode):
        return _FILE
    what = ("a block device" if stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else "a special file")
    raise ThorInputError(f"cannot write {path}: it is {what}, not a file")


def _target(path: str) -> Path:
    """The file a rename must replace: a symlink's resolved target."""
    return Path(os.path.realpath(path)) if os.path.islink(path) \
        else Path(path)


def check_writable(path) -> Path:
    """Fails early (before any work) if ``path`` cannot be written.

    Raises:
        ThorInputError: the path is a directory or a special file other
            than a character device or FIFO; its directory is missing or
            not writable; it is an existing file that is not writable.
    """
    path = Path(path)
    name = os.fspath(path)
    kind = _kind(name)
    if kind == _STREAM:
        if not os.access(name, os.W_OK):
            raise ThorInputError(f"cannot write {path}: permission denied")
    elif kind == _FILE:
        target = _target(name)
        parent = target.parent if str(target.parent) else Path(".")
        if not parent.is_dir():
            raise ThorInputError(
                f"cannot write {path}: directory {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise ThorInputError(
                f"cannot write {path}: directory {parent} is not writable")
        if target.exists() and not os.access(target, os.W_OK):
            raise ThorInputError(
                f"cannot write {path}: the file is not writable")
    return path


def _identity(path: str):
    """What two output paths must not share (None: may be shared)."""
    kind = _kind(path)
    if kind == _STDOUT:
        return _STDOUT
    if kind == _STREAM:
        st = os.stat(path)
        # Two outputs to /dev/null (or one terminal) lose nothing.
        return None if stat.S_ISCHR(st.st_mode) else (st.st_dev, st.st_ino)
    return os.path.realpath(path)


def check_outputs(outputs: dict) -> None:
    """Checks a command's output paths before any work is done.

    Args:
        outputs: {option name (e.g. ``"--metrics"``): path or None}.

    Raises:
        ThorInputError: a path is not writable (:func:`check_writable`), or
            two options name the same file (directly, through ``..`` or a
            symbolic link), which would keep only the last one written.
    """
    seen = {}
    for option, path in outputs.items():
        if path is None:
            continue
        check_writable(path)
        key = _identity(os.fspath(path))
        if key is None:
            continue
        if key in seen:
            raise ThorInputError(
                f"{seen[key]} and {option} both name {path}: give each "
                "output its own file")
        seen[key] = option


class _Terminated(BaseException):
    """SIGTERM arrived while a temporary output file existed."""


@contextlib.contextmanager
def _sigterm_raises():
    """Turns SIGTERM into :class:`_Terminated` inside the block, then
    re-sends it once the block has cleaned up.

    Only the main thread can install signal handlers; elsewhere, and when
    SIGTERM is ignored or handled outside Python, nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is None or previous == signal.SIG_IGN:
        yield
        return

    def handler(signum, frame):
        raise _Terminated()

    signal.signal(signal.SIGTERM, handler)
    terminated = False
    try:
        yield
    except _Terminated:
        terminated = True
    finally:
        signal.signal(signal.SIGTERM, previous)
    if terminated:
        signal.raise_signal(signal.SIGTERM)   # by default, this ends it
        raise InterruptedError("interrupted by SIGTERM")


def _replace(target: Path, data: bytes) -> None:
    """Writes ``target`` through a temporary file and a rename."""
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None:
        mode = stat.S_IMODE(st.st_mode)
    else:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    with _sigterm_raises():
        fd, tmp = tempfile.mkstemp(dir=target.parent,
                                   prefix=f".{target.name}.", suffix=".tmp")
        try:
            try:
                f = os.fdopen(fd, "wb")
            except BaseException:
                os.close(fd)
                raise
            with f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            if st is not None and (st.st_uid, st.st_gid) != (
                    os.geteuid(), os.getegid()):
                with contextlib.suppress(PermissionError):
                    os.chown(tmp, st.st_uid, st.st_gid)
            os.chmod(tmp, mode)
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


def _write_stdout(data) -> None:
    if isinstance(data, (bytes, bytearray)):
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
    else:
        sys.stdout.write(data)
        sys.stdout.flush()


def write_atomic(path, data) -> None:
    """Writes ``data`` (str, as UTF-8, or bytes) to ``path``.

    A regular file (or a new one) is replaced whole through a temporary
    file and a rename; streams are written directly (module docstring).

    Raises:
        ThorInputError: the path is refused by :func:`check_writable`, or
            the write itself fails.
    """
    path = check_writable(path)
    name = os.fspath(path)
    kind = _kind(name)
    if kind == _STDOUT:
        _write_stdout(data)
        return
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    try:
        if kind == _STREAM:
            with open(name, "ab") as f:
                f.write(raw)
        else:
            _replace(_target(name), raw)
    except OSError as e:
        raise ThorInputError(
            f"cannot write {path}: {e.strerror or e}") from e


def make_output_dir(path) -> Path:
    """Creates an output folder (and its parents) if missing.

    Raises:
        ThorInputError: something that is not a folder is in the way, or
            the folder cannot be created.
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError as e:
        raise ThorInputError(
            f"cannot create folder {path}: {e.filename} exists and is not "
            "a folder") from e
    except OSError as e:
        raise ThorInputError(
            f"cannot create folder {path}: {e.strerror}") from e
    return path


def write_json(path, obj) -> None:
    """Writes ``obj`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def save_figure_atomic(fig, path, **kwargs) -> None:
    """Saves a matplotlib figure atomically (format from the suffix)."""
    import io as _io

    path = check_writable(path)
    buf = _io.BytesIO()
    fmt = path.suffix.lstrip(".") or "png"
    fig.savefig(buf, format=fmt, **kwargs)
    write_atomic(path, buf.getvalue())


def save_npz_atomic(path, **arrays) -> None:
    """Saves numpy arrays to an .npz file atomically."""
    import io as _io

    import numpy as np

    buf = _io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, buf.getvalue())
