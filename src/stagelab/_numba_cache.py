"""Keep numba's on-disk cache honest about the code a kernel compiles in.

numba's ``cache=True`` keys a cached function on its own source file only. A
kernel that calls jitted functions from other files (generated model code,
shared kernels) compiles them into itself, so after those files change the
cache would keep running the old code. :func:`drop_stale_cache` stores a
digest of those dependency files beside the cache and deletes the module's
cached ``.nbi``/``.nbc`` files when the digest differs.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Sequence

__all__ = ["drop_stale_cache"]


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
        stamp.write_text(digest)
        return True
    except OSError:
        return False
