"""Where stagelab's compiled kernels are cached, and what a first run says while it compiles them.

numba compiles a ``cache=True`` kernel once and stores the machine code on
disk. Importing this module (every kernel module does, before its first
``@njit``) makes three changes for stagelab's own kernels:

* **Location.** The cache lives in ``ROOT/stagelab-VERSION-DIGEST/``, where
  ROOT is ``$NUMBA_CACHE_DIR`` if set, else ``$STAGELAB_CACHE_DIR``, else
  ``$XDG_CACHE_HOME/stagelab`` (``~/.cache/stagelab``), and DIGEST hashes the
  source of every module that can hold compiled code (all of the package
  except the command line, the web app, plots, reports and reproductions). A
  reinstall of the same version finds its kernels again (the directory does
  not depend on where the package is installed nor on file times), and any
  change of compiled-in code, in whichever file, selects a new directory. An
  unwritable ROOT leaves numba's own locations in charge.
* **Notice.** When a kernel is about to be compiled (never when it is loaded
  from the cache), one line goes to stderr, once per process:
  ``stagelab: compiling kernels, first run only (~N s)``, N from
  :func:`compile_estimate` of the module being compiled.
* **Loading.** numba refreshes its typing and target registries before it
  loads a cached function (importing every numba extension, numba's
  ``numpy.linalg`` support and with it scipy.linalg: about 0.4 s of CPU);
  a cached stagelab kernel needs none of them to run, only numba's runtime,
  so its cache is loaded without the refresh. A compile refreshes them as
  before (numba's compiler does so itself).
* **Concurrent saves.** Processes compiling into one cache (pytest-xdist's
  workers, a Dask cluster's) save a kernel's index one at a time: numba reads
  the index, picks the next free data file and writes both, and two processes
  saving two signatures of one kernel at once could otherwise both pick the
  same data file, leaving the index of one signature pointing to the code of
  the other. A lock file beside the index (``flock``, POSIX) serialises that
  read-modify-write; loading takes no lock (numba writes files whole, by rename).
* :func:`drop_stale_cache` deletes cached files of a module whose
  compiled-in dependencies changed (for caches in numba's own locations).

The colouring of numba's error messages is turned off by ``import stagelab``
itself (see :mod:`stagelab`), before any module imports numba.
"""

from __future__ import annotations

import hashlib
import os
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Sequence

from numba.core import caching, event
from numba.core.runtime import rtsys

from stagelab.errors import StagelabError
from stagelab.fileio import atomic_write_text

try:
    import fcntl
except ImportError:  # not POSIX: numba saves as it does on its own
    fcntl = None

__all__ = ["drop_stale_cache", "cache_root", "cache_dir", "compile_estimate", "NOTICE"]

#: The line printed before the first compile of a process ({seconds} filled in).
NOTICE = "stagelab: compiling kernels, first run only (~{seconds:.0f} s)"

_PACKAGE = Path(__file__).resolve().parent
#: Subpackages that hold no compiled code (left out of the digest, so editing them keeps the cache).
_NO_KERNELS = ("cli", "app", "plots", "report", "reproduce")


def cache_root() -> Path:
    """The directory under which stagelab's kernel caches live (module docstring)."""
    for var in ("NUMBA_CACHE_DIR", "STAGELAB_CACHE_DIR"):
        if os.environ.get(var):
            return Path(os.environ[var])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "stagelab"


@lru_cache(maxsize=1)
def _source_digest() -> str:
    """sha256 of the source files that can hold compiled code, in a fixed order (first 16 hex digits)."""
    h = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        rel = path.relative_to(_PACKAGE)
        if rel.parts[0] in _NO_KERNELS:
            continue
        h.update(str(rel.as_posix()).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def _version() -> str:
    """The installed stagelab version (read once: each lookup scans every distribution on the path)."""
    try:
        return metadata.version("stagelab")
    except metadata.PackageNotFoundError:  # a source tree: the digest alone tells the sources apart
        return "src"


def cache_dir() -> Path:
    """This version's and this source's kernel cache directory (``ROOT/stagelab-VERSION-DIGEST``)."""
    return cache_root() / f"stagelab-{_version()}-{_source_digest()}"


class _StagelabLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba cache locator of stagelab's own kernels: :func:`cache_dir` / the module's package path."""

    def __init__(self, py_func, py_file) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        rel = Path(py_file).resolve().parent.relative_to(_PACKAGE)
        self._cache_path = str(cache_dir().joinpath(*rel.parts))

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_PACKAGE)
        except ValueError:
            return None  # not stagelab's: numba's own locators
        return super().from_function(py_func, py_file)


_ESTIMATES: dict[str, float] = {}


def compile_estimate(module: str, seconds: float) -> None:
    """Register how long a first run compiles the kernels of ``module`` (the ``~N s`` of :data:`NOTICE`) [s].

    Parameters
    ----------
    module : str
        Dotted module name holding the kernels (``"stagelab.lmstage.kernels"``).
    seconds : float
        CPU seconds a typical command spends compiling them on a 2-core machine.
    """
    _ESTIMATES[module] = float(seconds)


class _CompileNotice(event.Listener):
    """Prints :data:`NOTICE` at the start of the first compile of a stagelab kernel in this process."""

    def __init__(self) -> None:
        self.done = False

    def on_start(self, ev) -> None:
        if self.done:
            return
        py_func = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        module = getattr(py_func, "__module__", "") or ""
        if module.startswith("stagelab."):
            self.done = True
            seconds = _ESTIMATES.get(module, max(_ESTIMATES.values(), default=10.0))
            print(NOTICE.format(seconds=seconds), file=sys.stderr, flush=True)

    def on_end(self, ev) -> None:
        pass


_numba_load_overload = caching.Cache.load_overload


def _load_overload(self, sig, target_context):
    """``Cache.load_overload`` without the registry refresh for stagelab's kernels (module docstring)."""
    if not isinstance(self._impl.locator, _StagelabLocator):
        return _numba_load_overload(self, sig, target_context)
    rtsys.initialize(target_context)  # the runtime (NRT) a loaded kernel calls into; all the refresh must do
    with self._guard_against_spurious_io_errors():
        return self._load_overload(sig, target_context)


def _one_saver_at_a_time(save):
    """numba's ``IndexDataCacheFile.save`` under an exclusive lock of the kernel's index (module docstring)."""

    def save_locked(self, key, data) -> None:
        if fcntl is None or not Path(self._cache_path).is_relative_to(cache_root()):  # no flock; not stagelab's
            return save(self, key, data)
        try:
            lock = open(self._index_path + ".lock", "ab")
        except OSError:  # a folder it cannot write: numba's own save
            return save(self, key, data)
        with lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
            return save(self, key, data)

    return save_locked


def _install() -> None:
    """Put :class:`_StagelabLocator` first in numba's locators, lock saves and listen for compiles (once per process)."""
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.61
    if _StagelabLocator not in impl._locator_classes:
        impl._locator_classes.insert(0, _StagelabLocator)
        event.register("numba:compile", _CompileNotice())
        caching.Cache.load_overload = _load_overload
        caching.IndexDataCacheFile.save = _one_saver_at_a_time(caching.IndexDataCacheFile.save)


_install()


def drop_stale_cache(module: str, deps: Sequence[str], here: str | os.PathLike) -> bool:
    """Delete the cached numba files of ``module`` when its dependencies changed.

    Parameters
    ----------
    module : str
        Stem of the module whose cache is checked (``"_kernel"``).
    deps : sequence of str
        File names, in ``here``, compiled into that module's kernels.
    here : path
        The package directory holding ``module`` and ``deps`` (tests pass a
        temporary one).

    Returns
    -------
    bool
        True if stale cache files were deleted (or no stamp existed yet).

    Notes
    -----
    The stamp is ``here/__pycache__/MODULE.deps``. Cache files under
    ``NUMBA_CACHE_DIR`` (when set) are deleted too. A read-only install is
    left alone: numba then falls back to its own cache location.
    """
    here = Path(here)
    try:
        digest = hashlib.sha256(b"".join((here / name).read_bytes() for name in deps)).hexdigest()
        cache = here / "__pycache__"
        stamp = cache / f"{module}.deps"
        if stamp.is_file() and stamp.read_text() == digest:
            return False
        pattern = f"{module}.*.nb[ic]"
        stale = list(cache.glob(pattern))
        alt = os.environ.get("NUMBA_CACHE_DIR")
        if alt and Path(alt).is_dir():
            stale += [f for f in Path(alt).rglob(pattern) if here.name in str(f.parent)]
        for f in stale:
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        atomic_write_text(stamp, digest)  # whole or absent: a process starting beside this one never reads half a stamp
        return True
    except (OSError, StagelabError):  # a read-only install
        return False
