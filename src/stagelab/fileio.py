"""Atomic file writes: a run that is killed part-way never leaves a half-written
file under the name asked for.

Every result file stagelab writes (JSON, netCDF chunks, CSV, controller
exports, figures, reports) goes through these functions: the data are written
to a temporary file in the target folder, which is then renamed over the
target (``os.replace``, atomic on POSIX). The file gets the permissions of an
ordinary new file (``0o666`` less the umask), not the ``0o600`` of a temporary.
A target that is not a regular file (``/dev/null``, a FIFO) is refused, since
the rename would replace it.
"""

from __future__ import annotations

import io
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Callable

from stagelab.errors import StageConfigError

__all__ = ["check_target", "atomic_write", "atomic_write_bytes", "atomic_write_text", "atomic_save_figure",
           "figure_bytes"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None], suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` to fill a temporary file, then rename it to ``path``.

    Parameters
    ----------
    path : path
        The target file; its folder is created if needed.
    write : callable
        Writes the content to the temporary file name it is given
        (e.g. ``lambda tmp: ds.to_netcdf(tmp)``).
    suffix : str
        Suffix of the temporary file (some writers choose the format by it).
    """
    path = Path(path)
    check_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):  # a full disk, a quota, an I/O error: say which file, and that none changed
            kept = "the file as it was is kept" if path.exists() else "nothing was written"
            raise StageConfigError(f"cannot write {str(path)!r}: {exc.strerror or exc}; {kept}") from None
        raise
    return path


def check_target(path: str | os.PathLike) -> None:
    """Refuse a target that is a directory, a device, a FIFO or a socket: a rename would replace it.

    Raises
    ------
    StageConfigError
        Saying what ``path`` is.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError:
        return  # absent (or unreachable: the write itself will say why)
    if not stat.S_ISREG(mode):
        kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file (a device, FIFO or socket)"
        raise StageConfigError(f"cannot write {str(path)!r}: it is {kind}; expected the path of a file")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; return the path."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_save_figure(fig: Any, path: str | os.PathLike, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure to ``path`` atomically (format from the suffix unless given)."""
    path = Path(path)
    savefig_kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    return atomic_write(path, lambda tmp: fig.savefig(tmp, **savefig_kwargs), suffix=f".tmp{path.suffix}")


def figure_bytes(fig: Any, format: str = "png", **savefig_kwargs: Any) -> bytes:
    """A matplotlib figure saved in memory: the bytes :func:`atomic_save_figure` would write as ``format``."""
    buf = io.BytesIO()
    fig.savefig(buf, format=format, **savefig_kwargs)
    return buf.getvalue()
