"""BLAS thread control for the fits.

The fits do many small matrix operations (3x3 .. 15x15 exponentials) and SVDs
of tall, skinny Jacobians; threaded BLAS only adds overhead there and, on
shared cores, slows them several-fold. :class:`blas_threads` limits the
OpenBLAS threads of numpy/scipy inside a ``with`` block (restored on exit),
best effort through ctypes on the loaded OpenBLAS libraries; a no-op where
none is found.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any, Callable, TypeVar

__all__ = ["blas_threads", "single_threaded"]

F = TypeVar("F", bound=Callable[..., Any])


class blas_threads:
    """Limit the OpenBLAS threads of numpy/scipy inside a ``with`` block (restored on exit).

    Parameters
    ----------
    n : int
        Threads to allow.
    """

    _PREFIXES = ("openblas_", "scipy_openblas_")
    _SUFFIXES = ("", "64_")

    def __init__(self, n: int = 1) -> None:
        self.n = n
        self.saved: list[tuple[Any, int]] = []

    @staticmethod
    def _handles():
        try:
            with open("/proc/self/maps", encoding="utf-8") as fh:
                libs = sorted({line.split()[-1] for line in fh if "openblas" in line.lower() and line.split()[-1].startswith("/")})
        except OSError:
            return []
        out = []
        for lib in libs:
            try:
                h = ctypes.CDLL(lib)
            except OSError:
                continue
            for pre in blas_threads._PREFIXES:
                for suf in blas_threads._SUFFIXES:
                    get = getattr(h, f"{pre}get_num_threads{suf}", None)
                    put = getattr(h, f"{pre}set_num_threads{suf}", None)
                    if get is not None and put is not None:
                        out.append((get, put))
        return out

    def __enter__(self):
        try:
            for get, put in self._handles():
                self.saved.append((put, int(get())))
                put(self.n)
        except Exception:  # pragma: no cover - best effort only
            pass
        return self

    def __exit__(self, *exc) -> None:
        for put, n in self.saved:
            try:
                put(n)
            except Exception:  # pragma: no cover
                pass
        self.saved = []


def single_threaded(func: F) -> F:
    """Run ``func`` with single-threaded BLAS (see :class:`blas_threads`)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with blas_threads(1):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
