"""Output files are written whole or not at all."""

import json
import os
import tempfile
from pathlib import Path

from thor_drake.errors import ThorInputError


def check_writable(path) -> Path:
    """Fails early (before any work) if ``path`` cannot be written.

    Raises:
        ThorInputError: the parent directory is missing or not writable, or
            the path is a directory.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise ThorInputError(f"output path {path} is a directory")
    if not parent.is_dir():
        raise ThorInputError(
            f"cannot write {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ThorInputError(
            f"cannot write {path}: directory {parent} is not writable")
    return path


def write_atomic(path, data) -> None:
    """Writes ``data`` (str or bytes) to ``path`` via a temp file + rename.

    Readers never see a partial file: either the old content (or no file) or
    the complete new content.
    """
    path = check_writable(path)
    mode = "wb" if isinstance(data, (bytes, bytearray)) else "w"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            f.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
