"""Memory estimates: refuse a problem the machine cannot hold before allocating it.

A sweep grid, a long simulation or a fine time grid is checked with
:func:`check_allocation` before its arrays exist: the estimate (cells x bytes
per cell) is compared with the memory available to this process (the
``MemAvailable`` of ``/proc/meminfo``, lowered to the cgroup limit of a
container; psutil where there is no ``/proc``). Above it, a
:class:`~stagelab.errors.StageConfigError` names the option, the cell count and
both sizes, instead of a ``MemoryError`` (or the kernel's OOM killer) later.
"""

from __future__ import annotations

from pathlib import Path

from stagelab.errors import StageConfigError

__all__ = ["available_memory", "check_allocation", "format_bytes"]

_CGROUP_FILES = (
    ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),  # cgroup v2
    ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),  # v1
)


def _read_int(path: str) -> int | None:
    try:
        text = Path(path).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return None
    return int(text) if text.isdigit() else None  # "max": no limit


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text(encoding="ascii").splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, UnicodeDecodeError, ValueError, IndexError):
        return None
    return None


def _psutil_available() -> int | None:
    try:
        import psutil  # optional: only where /proc/meminfo is missing (macOS, Windows)
    except ImportError:
        return None
    return int(psutil.virtual_memory().available)


def available_memory() -> int | None:
    """Bytes of memory this process can still allocate, or None if unknown.

    Returns
    -------
    int or None
        The smaller of the system's available memory and the room left under
        the cgroup limit [bytes].
    """
    system = _meminfo_available()
    if system is None:
        system = _psutil_available()
    found = [] if system is None else [system]
    for limit_file, usage_file in _CGROUP_FILES:
        limit, usage = _read_int(limit_file), _read_int(usage_file)
        if limit is not None and usage is not None and limit < 1 << 60:
            found.append(max(limit - usage, 0))
    return min(found) if found else None


def format_bytes(n: float) -> str:
    """``1.5 GB``-style size of ``n`` bytes (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover - the loop returns


def check_allocation(cells: float, bytes_per_cell: float, what: str, key: str | None = None, *,
                     available: int | None = None, noun: str = "cells") -> float:
    """Refuse ``cells`` x ``bytes_per_cell`` bytes if it is more than the memory available.

    Parameters
    ----------
    cells : float
        Number of cells (grid points, samples x channels, ...).
    bytes_per_cell : float
        Memory per cell of every array the problem holds at once [bytes].
    what : str
        What is being sized, for the message (``"the sweep grid 1000 x 1000"``).
    key : str, optional
        The option or key that set the size (``"--grid"``).
    available : int, optional
        Bytes available; default :func:`available_memory`.
    noun : str
        What a cell is, for the message (``"samples"``).

    Returns
    -------
    float
        The estimate [bytes].

    Raises
    ------
    StageConfigError
        Naming ``what``, the cell count, the estimate and the memory available.
    """
    need = float(cells) * float(bytes_per_cell)
    room = available_memory() if available is None else available
    if room is not None and need > room:
        raise StageConfigError(
            f"{what} has {cells:,.0f} {noun} and needs about {format_bytes(need)} of memory, more than the "
            f"{format_bytes(room)} available; make it smaller", key)
    return need
