"""Atomic file writes: a reader sees the old file or the new one, never half of one.

The data goes to a temporary file in the destination's directory (same file
system, so the final :func:`os.replace` is atomic), which replaces the
destination only once it is completely written. On any failure the temporary
file is removed and the previous destination, if any, is left untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .exceptions import MotionoptError

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "path_exists", "read_input_bytes"]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` if the block succeeds.

    The temporary name ends with the same suffix as ``path`` (``.npz``, ``.png``…), so
    writers that pick the format from the extension (``np.savez``, ``savefig``)
    behave as with ``path`` itself. If the block raises, the temporary file is
    deleted and ``path`` is not modified. The new file gets the usual permissions
    (``0o666`` minus the umask); a symlink at ``path`` is written through.

    Example::

        with atomic_path("result.npz") as tmp:
            np.savez(tmp, q=q)
    """
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return ``Path(path)``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (``encoding``, default UTF-8); return ``Path(path)``."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def path_exists(path: str | os.PathLike) -> bool:
    """``Path(path).exists()``, but False rather than an exception for a name the file
    system cannot hold (too long, a NUL byte)."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False


def read_input_bytes(path: str | os.PathLike, file_noun: str, path_noun: str) -> bytes:
    """The bytes of an input file, or :class:`~motionopt.exceptions.MotionoptError` saying
    it is missing, a directory, not a regular file, or unreadable.

    ``file_noun`` / ``path_noun`` name it in the messages, e.g. ``"URDF file"`` / ``"URDF path"``.
    """
    path = Path(path)
    if not path_exists(path):
        raise MotionoptError(f"{file_noun} not found: {path}")
    if path.is_dir():
        raise MotionoptError(f"{path_noun} is a directory, not a file: {path}")
    if not path.is_file():
        raise MotionoptError(f"{path_noun} is not a regular file (a FIFO or device?): {path}")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise MotionoptError(f"cannot read {file_noun} {path}: {exc.strerror or exc}") from None
