"""Numba kernels of the chunked overlapping ADEV (:mod:`.stream`): the long factors' sums from
three windows held side by side, and the block sums of R(n) one window at a time.

Each repeats, on windows, the arithmetic of the batch kernel it stands for (``_nb_diff._sq2``,
``noise_id.rn_ratio``): the same differences of first differences, the same sequential block
sums, so that only the order in which partial sums are added differs.
"""

from __future__ import annotations

import numpy as np

from imunoise.analysis._jit import njit
from imunoise.analysis.deviation._nb_phase import _integrate_blocks

_FM = {"reassoc", "contract"}


@njit(cache=True, nogil=True, fastmath=_FM, aot=("float64[::1], float64[::1], float64[::1]",))
def sq2_three(x0, x1, x2):
    """sum_i ((x2[i] - x1[i]) - (x1[i] - x0[i]))^2 for windows x0 = x[a:b], x1 = x[a+m:b+m],
    x2 = x[a+2m:b+2m] of the phase (``_nb_diff._sq2`` on three arrays)."""
    s = 0.0
    for i in range(x0.shape[0]):
        d = (x2[i] - x1[i]) - (x1[i] - x0[i])
        s += d * d
    return s


@njit(cache=True, nogil=True,
      aot=("float64[::1], int64, int64, int64, int64, int64[::1], float64, float64[::1], float64[:, ::1]",))
def rn_blocks(w, a, b, N, nb, offs, x0, P, R):
    """rn_ratio's block sums for the blocks k whose points lie in this window ``w = x[a:a+len]``
    (``a`` a multiple of ``b``): ``P[k + 1]`` the sum of block k's (x_i - x0) (made cumulative by
    the caller), ``R[o, k]`` the sum of its first ``offs[o]`` points (k <= nb, clipped at N), each
    summed in order as rn_ratio does."""
    k0 = a // b
    for k in range(k0, nb + 1):
        base = k * b
        if base >= a + w.shape[0]:
            break
        full = min(N, base + b) <= a + w.shape[0]
        if k < nb and not full:
            break
        for o in range(3):
            s = 0.0
            for i in range(base, min(N, base + offs[o])):
                s += w[i - a] - x0
            R[o, k] = s
        if k < nb:
            s = 0.0
            for i in range(base, base + b):
                s += w[i - a] - x0
            P[k + 1] = s
    return 0


@njit(cache=True, nogil=True, aot=("float64[::1], float64, float64[::1], float64, float64[::1]",
                                   "float64[:], float64, float64[::1], float64, float64[::1]"))
def integrate_carry(y, sh, hl, dt, x):
    """The batch engine's phase integration of one chunk (``_nb_phase._integrate_blocks``):
    x[r + 1] for the chunk's rows r, with the double-double running sum ``hl = [hi, lo]`` carried
    in place from the chunk before, exactly as one uninterrupted integration advances it."""
    _integrate_blocks(y, 0, y.shape[0], sh, hl, dt, x)
    return 0
