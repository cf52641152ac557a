"""Compiled matrix exponential of a stack of small matrices (numba).

Used by :func:`stagelab.linear.discretize.zoh` for stacks of systems (the
LM-stage batch discretises thousands of 10x10 block matrices per sweep, where
scipy's ``expm`` costs 30 times as much).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from stagelab import _numba_cache  # noqa: F401  (stagelab's kernel cache location; before the first @njit)

__all__ = ["expm_batch"]


@nb.njit(cache=True)
def expm_batch(mats):
    """Matrix exponentials of a stack of small matrices, shape (n, k, k).

    Scaling and squaring with a degree-16 Taylor polynomial: the scaled matrix
    has a 1-norm <= 0.5, where the truncation error is below 1e-20 (far under
    double precision); then squared back.
    """
    n, k, _ = mats.shape
    out = np.empty_like(mats)
    for j in range(n):
        a = mats[j]
        norm = 0.0
        for c in range(k):
            s = 0.0
            for r in range(k):
                s += abs(a[r, c])
            if s > norm:
                norm = s
        sq = 0
        while norm > 0.5:
            norm *= 0.5
            sq += 1
        scale = 0.5**sq
        term = np.eye(k)
        res = np.eye(k)
        for order in range(1, 17):
            term = (term @ a) * (scale / order)
            res += term
        for _ in range(sq):
            res = res @ res
        out[j] = res
    return out
