"""Modes of a second-order model ``M q'' + D q' + K q = W u``.

The undamped modes solve the generalised symmetric eigenvalue problem
``K u = lambda M u`` ([Pechgraber2025] Eq. (26)); the mode shapes are mass
normalised (``U^T M U = I``, ``U^T K U = diag(lambda)``). The damping is not
diagonalised in general: ``D' = U^T D U`` (Eq. (27)) keeps the modal coupling
off its diagonal, and the modal damping ratios are ``D'_ii / (2 omega_i)``.

:func:`undamped_modes` keeps each solution it computes (scipy's ``eigh``)
beside the compiled kernels (``stagelab._numba_cache.cache_dir()/modes``),
keyed by the bytes of M and K, so a command that decouples the same stage
again reads the same numbers back without importing scipy.linalg (~0.3 s).
The folder holds at most :data:`MAX_STORED_MODES` solutions: past that (a
loop over many designs), new solutions are computed and not stored.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_write_bytes

__all__ = ["undamped_modes", "undamped_eigenvalues", "natural_frequencies", "modal_damping", "MAX_STORED_MODES"]

#: The most solutions :func:`undamped_modes` keeps on disk (a few kB each).
MAX_STORED_MODES = 256


def undamped_modes(M: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and mass-normalised shapes of ``K u = lambda M u``, ascending ([Pechgraber2025] Eq. (26)).

    Parameters
    ----------
    M : ndarray, shape (n, n)
        Symmetric positive definite mass matrix [kg, kg m, kg m^2].
    K : ndarray, shape (n, n)
        Symmetric stiffness matrix [N/m, N m/rad].

    Returns
    -------
    lam : ndarray, shape (n,)
        ``omega^2`` of each mode [1/s^2], ascending (negative: negative stiffness).
    U : ndarray, shape (n, n)
        Mode shapes (columns), ``U^T M U = I``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If M is not positive definite.
    """
    M = np.ascontiguousarray(M, dtype=float)
    K = np.ascontiguousarray(K, dtype=float)
    stored = _stored_modes(M, K)
    try:
        lam_U = np.load(stored) if stored is not None and stored.is_file() else None
    except (OSError, ValueError):  # unreadable or cut short: solve again
        lam_U = None
    if lam_U is not None and lam_U.shape == (M.shape[0] + 1, M.shape[0]):
        return lam_U[0], lam_U[1:]
    import scipy.linalg  # scipy.linalg takes ~0.3 s to import: loaded when a new problem is solved

    lam, U = scipy.linalg.eigh(K, M)
    order = np.argsort(lam)
    lam, U = lam[order], U[:, order]
    if stored is not None and _has_room(stored.parent):
        buf = io.BytesIO()
        np.save(buf, np.vstack([lam, U]))
        try:
            atomic_write_bytes(stored, buf.getvalue())
        except (OSError, StageConfigError):  # a read-only or full cache (fileio names the file): solve each time
            pass
    return lam, U


def _stored_modes(M: np.ndarray, K: np.ndarray) -> Path | None:
    """Where :func:`undamped_modes` keeps the solution for (M, K); None without a usable cache directory."""
    from stagelab._numba_cache import cache_dir  # imports numba: the kernels' cache location, read when modes are solved

    key = hashlib.sha256(b"%r\0%r\0" % (M.shape, K.shape) + M.tobytes() + K.tobytes()).hexdigest()[:32]
    folder = cache_dir() / "modes"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder / f"{key}.npy"


def _has_room(folder: Path) -> bool:
    """Whether ``folder`` holds fewer than :data:`MAX_STORED_MODES` stored solutions."""
    try:
        with os.scandir(folder) as entries:
            return sum(1 for e in entries if e.name.endswith(".npy")) < MAX_STORED_MODES
    except OSError:
        return False


def undamped_eigenvalues(M: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Eigenvalues ``omega^2`` [1/s^2] of ``K u = lambda M u`` only, ascending (no shapes computed)."""
    import scipy.linalg  # scipy.linalg takes ~0.3 s to import: loaded when eigenvalues are solved

    return np.sort(scipy.linalg.eigh(K, M, eigvals_only=True))


def natural_frequencies(lam: np.ndarray, rigid_rtol: float = 1e-9) -> np.ndarray:
    """Signed angular frequencies ``sign(lambda) sqrt(|lambda|)`` [rad/s] of the eigenvalues ``lam`` [1/s^2].

    A negative eigenvalue (negative stiffness, a statically divergent mode)
    gives a negative value; eigenvalues below ``rigid_rtol`` of the largest
    (rigid-body modes, round-off) give 0.
    """
    lam = np.asarray(lam, dtype=float)
    w = np.sign(lam) * np.sqrt(np.abs(lam))
    rigid = np.abs(lam) < rigid_rtol * max(abs(lam).max(), 1.0)
    w[rigid] = 0.0
    return w


def modal_damping(U: np.ndarray, D: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``D' = U^T D U`` ([Pechgraber2025] Eq. (27)) and the modal damping ratios ``D'_ii / (2 omega_i)``.

    Parameters
    ----------
    U : ndarray, shape (n, n)
        Mass-normalised mode shapes.
    D : ndarray, shape (n, n)
        Damping matrix [N s/m, N m s/rad].
    omega : ndarray, shape (n,)
        Natural frequencies [rad/s] (:func:`natural_frequencies`).

    Returns
    -------
    D_modal : ndarray, shape (n, n)
        Modal damping matrix [1/s].
    zeta : ndarray, shape (n,)
        Damping ratios [-]; NaN where ``omega <= 0`` (rigid-body, negative-stiffness modes).
    """
    Dm = U.T @ D @ U
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(omega > 0, np.diag(Dm) / (2 * np.where(omega > 0, omega, 1.0)), np.nan)
    return Dm, zeta
