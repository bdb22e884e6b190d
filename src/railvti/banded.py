"""Symmetric banded linear algebra kernels (numba).

The track matrices are symmetric with half-bandwidth 3 (two DOFs per node, an element couples
two neighbouring nodes). They are stored in LAPACK's *lower* band form, ``ab[d, j] = A[j + d, j]``
for ``d = 0 .. b``, which is also what :func:`scipy.linalg.solveh_banded` takes with ``lower=True``.

scipy already solves banded systems; these kernels exist for what it does not offer: the
*selected inverse* (entries of ``A^{-1}`` inside a band) in O(n b B) from an LDL^T factorisation,
which gives the static deflection under a load at every sleeper and the exact Jacobian of the
stiffness initialisation. (The time loop has its own block-tridiagonal solver in
:mod:`railvti.integrator`.)
"""
from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False)


@nb.njit(**_JIT)
def ldl_factor(ab):
    """LDL^T factorisation of a symmetric positive definite banded matrix (lower band form).

    Returns ``(L, D)`` with ``L[d, j] = L_{j+d, j}`` (unit diagonal not stored, ``L[0] = 0``)
    and ``D`` the diagonal. Raises if the matrix is not positive definite.
    """
    b = ab.shape[0] - 1
    n = ab.shape[1]
    L = np.zeros_like(ab)
    D = np.zeros(n)
    for j in range(n):
        # d_j = a_jj - sum_k L_jk^2 d_k  over the band left of j
        dj = ab[0, j]
        for k in range(max(0, j - b), j):
            ljk = L[j - k, k]
            dj -= ljk * ljk * D[k]
        if not dj > 0.0:
            raise ValueError("banded matrix is not positive definite")
        D[j] = dj
        for i in range(j + 1, min(n, j + b + 1)):
            s = ab[i - j, j]
            for k in range(max(0, i - b), j):
                s -= L[i - k, k] * L[j - k, k] * D[k]
            L[i - j, j] = s / dj
    return L, D


@nb.njit(**_JIT)
def selected_inverse(L, D, B):
    """Entries of ``A^{-1}`` within half-bandwidth ``B >= b`` (Takahashi recurrence).

    Returns ``Z`` with ``Z[d, j] = (A^{-1})_{j+d, j}`` for ``d = 0 .. B``. Cost O(n b B): the
    recurrence ``Z_ij = delta_ij / d_i - sum_{k>i} L_ki Z_kj`` only needs entries already in the band.
    """
    b = L.shape[0] - 1
    n = D.shape[0]
    Z = np.zeros((B + 1, n))

    for i in range(n - 1, -1, -1):
        kmax = min(n - 1, i + b)
        # off-diagonal entries Z[j, i] for j = i+1 .. i+B (column i below the diagonal)
        for j in range(min(n - 1, i + B), i, -1):
            s = 0.0
            for k in range(i + 1, kmax + 1):
                # Z_kj with k, j > i: stored at the lower triangle position
                if k >= j:
                    z = Z[k - j, j]
                else:
                    z = Z[j - k, k]
                s -= L[k - i, i] * z
            Z[j - i, i] = s
        s = 1.0 / D[i]
        for k in range(i + 1, kmax + 1):
            s -= L[k - i, i] * Z[k - i, i]
        Z[0, i] = s
    return Z
