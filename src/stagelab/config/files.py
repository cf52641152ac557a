"""Reading the files stagelab reads, each failure one clear :class:`~stagelab.errors.StageConfigError`.

- :func:`read_text_file`: UTF-8 text (stage files, CSV records, FRD data),
  with a byte-order mark accepted (UTF-8, or UTF-16 as Windows editors save);
  a directory, a file without read permission, a binary file or another
  encoding is named as such;
- :func:`read_toml`: a TOML document (the line and column of a syntax error);
- :func:`open_netcdf`: a netCDF-4 file through xarray (empty, truncated or
  not netCDF at all, said in words rather than HDF5's).
"""

from __future__ import annotations

import errno
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from stagelab.errors import StageConfigError

__all__ = ["read_text_file", "read_toml", "open_netcdf", "missing_file"]

#: Byte-order marks of the text files stagelab reads, and their encodings.
_BOMS = ((b"\xef\xbb\xbf", "utf-8"), (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))


def missing_file(path: str | Path, what: str) -> str:
    """Why a named file cannot be opened: ``"<what> 'p' does not exist"``, or the broken symbolic link it is.

    Parameters
    ----------
    path : str or Path
        The path given.
    what : str
        What the file is, for the message (``"stage file"``).
    """
    path = Path(path)
    if path.is_symlink():
        try:
            path.resolve(strict=True)
        except (RuntimeError, OSError) as exc:  # Python 3.11-3.12 report a loop as RuntimeError, later as ELOOP
            if isinstance(exc, RuntimeError) or exc.errno == errno.ELOOP:
                return f"{what} {str(path)!r} is a symbolic link in a loop (it leads back to itself); expected a file"
            return f"{what} {str(path)!r} is a symbolic link to {os.readlink(path)!r}, which does not exist"
    return f"{what} {str(path)!r} does not exist"


def _unreadable(path: Path, what: str) -> str:
    """The message for a ``what`` file this user may not read: its mode, and what reading it needs."""
    try:
        mode = f" (mode {stat.filemode(path.stat().st_mode)})"
    except OSError:
        mode = ""
    return (f"cannot read {what} {str(path)!r}: permission denied{mode}; expected a file this user may read "
            f"(chmod u+r, or run as its owner)")


def _check_regular(path: Path, what: str) -> None:
    """Refuse a directory, and a FIFO, device or socket (reading one would wait for a writer or never end)."""
    if path.is_dir():
        raise StageConfigError(f"{str(path)!r} is a directory; expected a {what}")
    if path.exists() and not path.is_file():
        raise StageConfigError(f"{str(path)!r} is not a regular file (a FIFO, device or socket); expected a {what}")


def read_text_file(path: str | Path, what: str = "file") -> str:
    """The text of ``path``: UTF-8, with a byte-order mark (UTF-8 or UTF-16, as Windows editors save) accepted.

    Parameters
    ----------
    path : str or Path
        The file to read.
    what : str
        What the file is, for messages (``"stage file"``, ``"CSV record"``).

    Raises
    ------
    StageConfigError
        The path is a directory, cannot be read, is binary or is not UTF-8
        text (naming the line and byte).
    """
    path = Path(path)
    _check_regular(path, what)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        text = missing_file(path, what) if path.is_symlink() else f"cannot read {what} {str(path)!r}: it does not exist"
        raise StageConfigError(text) from None
    except PermissionError:
        raise StageConfigError(_unreadable(path, what)) from None
    except OSError as exc:
        raise StageConfigError(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    encoding = "utf-8"
    for bom, name in _BOMS:
        if raw.startswith(bom):
            raw, encoding = raw[len(bom):], name
            break
    if encoding == "utf-8" and b"\x00" in raw:
        line = raw[: raw.index(b"\x00")].count(b"\n") + 1
        raise StageConfigError(f"{str(path)!r} is a binary file (a NUL byte on line {line}); expected a {what} (text)")
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise StageConfigError(
            f"{str(path)!r} is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}); save the {what} as UTF-8"
        ) from None
    return text


def read_toml(path: str | Path, what: str = "stage file") -> dict:
    """Parse the TOML file ``path`` (see :func:`read_text_file` for the text accepted).

    Raises
    ------
    StageConfigError
        As :func:`read_text_file`, or the text is not valid TOML (naming the
        line and column).
    """
    text = read_text_file(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        hint = next((h for phrase, h in _TOML_HINTS if phrase in str(exc)), "")
        raise StageConfigError(f"{path} is not valid TOML: {exc}{hint}") from None


#: Phrases of tomllib's errors -> what the user probably wrote.
_TOML_HINTS = (
    ("Cannot overwrite a value", "; a key is given twice"),
    ("twice", "; a table is declared twice"),
    ("Unterminated string", "; a quote is missing (or the file was cut short)"),
)



#: Phrases of HDF5's errors -> what they mean for a netCDF file.
_NETCDF_PROBLEMS = (
    ("file signature not found", "it is not a netCDF-4 file"),
    ("truncated file", "it is truncated (cut short while being written or copied)"),
)


def open_netcdf(path: str | Path, what: str = "netCDF file", **kwargs: Any):
    """Open ``path`` as an xarray Dataset (engine h5netcdf); close it with ``with``.

    Raises
    ------
    StageConfigError
        The path is missing, a directory, not readable by this user, empty,
        truncated or not netCDF.
    """
    import xarray as xr  # xarray: heavy, only for netCDF files

    path = Path(path)
    _check_regular(path, what)
    if path.is_file() and path.stat().st_size == 0:
        raise StageConfigError(f"cannot read {str(path)!r} as netCDF: the file is empty")
    try:
        return xr.open_dataset(path, engine="h5netcdf", **kwargs)
    except FileNotFoundError:
        raise StageConfigError(missing_file(path, what)) from None
    except PermissionError:  # HDF5 reports the errno of its open as the matching OSError
        raise StageConfigError(_unreadable(path, what)) from None
    except (OSError, ValueError) as exc:
        text = str(exc)
        reason = next((why for phrase, why in _NETCDF_PROBLEMS if phrase in text), text)
        raise StageConfigError(f"cannot read {str(path)!r} as netCDF: {reason}") from None
