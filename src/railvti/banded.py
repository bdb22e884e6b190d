"""Symmetric banded linear algebra kernels (numba).

The track matrices are symmetric with half-bandwidth 3 (two DOFs per node, an element couples
two neighbouring nodes). They are stored in LAPACK's *lower* band form, ``ab[d, j] = A[j + d, j]``
for ``d = 0 .. b``, which is also what :func:`scipy.linalg.solveh_banded` takes with ``lower=True``.

scipy already solves banded systems; these kernels exist for what it does not offer: the
*selected inverse* (entries of ``A^{-1}`` inside a band) in O(n b B) from an LDL^T factorisation,
which gives the static deflection under a load at every sleeper and the exact Jacobian of the
stiffness initialisation.

The second family is a block-tridiagonal solver for the same matrices seen node by node (2x2
blocks: deflection and rotation), used by the time loop (:mod:`railvti.integrator`) and the
static solver of tensionless supports (:mod:`railvti.supports`): a *twisted* factorisation,
eliminated from both ends at once so that the two dependent chains of a substitution run side by
side, and an update that re-factorises only the blocks between a changed node and the middle.
"""
from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False)

#: Fused multiply-add only (no reassociation) for the block-tridiagonal kernels: the solve is a
#: chain of dependent sums, and an FMA halves its latency while keeping results independent of
#: the compiler's vectorisation choices.
FAST = {"contract"}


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


# --------------------------------------------------------------------------- block tridiagonal
@nb.njit(cache=True, nogil=True, fastmath=FAST)
def twisted_factor(a00, a01, a11, B, sinv, qr):
    """Twisted (two-sided) block LDL^T factorisation of a symmetric block-tridiagonal matrix.

    The matrix has 2x2 diagonal blocks ``[[a00[j], a01], [a01, a11]]`` and the same coupling
    block ``B`` from every node to the next (``A[j, j+1] = B``, ``A[j+1, j] = B^T``). Nodes
    ``0 .. m-1`` are eliminated from the top, ``n-1 .. m+1`` from the bottom, and the two meet
    at ``m = n // 2``. The point is speed: a tridiagonal substitution is a chain of dependent
    operations, and two chains of half the length run side by side (:func:`twisted_solve`).

    Fills ``sinv[:, j]`` with the inverse Schur block ``(s00, s01, s11)`` of node ``j`` (the
    middle node's is the inverse of the whole reduced block) and ``qr[:, j]`` with
    ``S_j^{-1} B`` (top) or ``T_j^{-1} B^T`` (bottom), row-major. Node index last, so that the
    solve reads each coefficient from a contiguous row.
    """
    n = a00.shape[0]
    m = n // 2
    # ``sinv``, ``qr`` may have more columns than ``n``; only the first ``n`` are used.
    # From the top: S_j = A_j - B^T S_{j-1}^{-1} B, Q_j = S_j^{-1} B. From the bottom the same
    # with B^T for B: T_j = A_j - B T_{j+1}^{-1} B^T, R_j = T_j^{-1} B^T.
    r00, r01, r11 = _eliminate(a00, a01, a11, B[0, 0], B[0, 1], B[1, 0], B[1, 1], 0, m, 1, sinv, qr,
                               0.0, 0.0, 0.0)
    t00, t01, t11 = _eliminate(a00, a01, a11, B[0, 0], B[1, 0], B[0, 1], B[1, 1], n - 1, m, -1, sinv, qr,
                               0.0, 0.0, 0.0)
    _middle(a00, a01, a11, m, r00, r01, r11, t00, t01, t11, sinv)


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _middle(a00, a01, a11, m, r00, r01, r11, t00, t01, t11, sinv):
    """The middle node of the twisted factorisation: its whole reduced block, inverted."""
    s00 = a00[m] - r00 - t00
    s01 = a01 - r01 - t01
    s11 = a11 - r11 - t11
    det = s00 * s11 - s01 * s01
    sinv[0, m], sinv[1, m], sinv[2, m] = s11 / det, -s01 / det, s00 / det


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def _contribution(qr, j, c00, c01, c10, c11):
    """``C^T S_j^{-1} C`` (00, 01, 11) of an eliminated node from its stored ``S_j^{-1} C``: the
    same products :func:`_eliminate` forms, so an update reproduces a full factorisation exactly."""
    q00, q01, q10, q11 = qr[0, j], qr[1, j], qr[2, j], qr[3, j]
    return c00 * q00 + c10 * q10, c00 * q01 + c10 * q11, c01 * q01 + c11 * q11


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def twisted_update(a00, a01, a11, B, sinv, qr, lo, hi):
    """Re-factorise after the diagonal entries ``a00[lo .. hi]`` changed (:func:`twisted_factor`).

    Only the blocks between a changed node and the middle depend on it: from the top side the
    nodes ``lo .. m-1``, from the bottom side ``hi .. m+1``, and the middle node. The others keep
    their factors, and the result equals a full factorisation bit for bit.
    """
    n = a00.shape[0]
    m = n // 2
    if lo < m:
        r00, r01, r11 = 0.0, 0.0, 0.0
        if lo > 0:
            r00, r01, r11 = _contribution(qr, lo - 1, B[0, 0], B[0, 1], B[1, 0], B[1, 1])
        r00, r01, r11 = _eliminate(a00, a01, a11, B[0, 0], B[0, 1], B[1, 0], B[1, 1], lo, m, 1, sinv, qr,
                                   r00, r01, r11)
    elif m > 0:
        r00, r01, r11 = _contribution(qr, m - 1, B[0, 0], B[0, 1], B[1, 0], B[1, 1])
    else:
        r00, r01, r11 = 0.0, 0.0, 0.0
    if hi > m:
        t00, t01, t11 = 0.0, 0.0, 0.0
        if hi < n - 1:
            t00, t01, t11 = _contribution(qr, hi + 1, B[0, 0], B[1, 0], B[0, 1], B[1, 1])
        t00, t01, t11 = _eliminate(a00, a01, a11, B[0, 0], B[1, 0], B[0, 1], B[1, 1], hi, m, -1, sinv, qr,
                                   t00, t01, t11)
    elif m + 1 < n:
        t00, t01, t11 = _contribution(qr, m + 1, B[0, 0], B[1, 0], B[0, 1], B[1, 1])
    else:
        t00, t01, t11 = 0.0, 0.0, 0.0
    _middle(a00, a01, a11, m, r00, r01, r11, t00, t01, t11, sinv)


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def _eliminate(a00, a01, a11, c00, c01, c10, c11, start, stop, step, sinv, qr, r00, r01, r11):
    """One side of :func:`twisted_factor`: eliminate nodes ``start, start + step, ...`` (up to
    ``stop``, excluded) with coupling ``C`` to the next node, ``S_j = A_j - C^T S_prev^{-1} C``,
    ``r = C^T S_prev^{-1} C`` of the node before ``start`` given (zero at the matrix's end).
    Stores ``S_j^{-1}`` and ``S_j^{-1} C``; returns ``C^T S_last^{-1} C`` (00, 01, 11), the last
    node's contribution to the middle one."""
    for j in range(start, stop, step):
        s00 = a00[j] - r00
        s01 = a01 - r01
        s11 = a11 - r11
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        sinv[0, j], sinv[1, j], sinv[2, j] = i00, i01, i11
        q00 = i00 * c00 + i01 * c10
        q01 = i00 * c01 + i01 * c11
        q10 = i01 * c00 + i11 * c10
        q11 = i01 * c01 + i11 * c11
        qr[0, j], qr[1, j], qr[2, j], qr[3, j] = q00, q01, q10, q11
        r00 = c00 * q00 + c10 * q10
        r01 = c00 * q01 + c10 * q11
        r11 = c01 * q01 + c11 * q11
    return r00, r01, r11


@nb.njit(cache=True, nogil=True, fastmath=FAST, inline="always")
def twisted_solve(sinv, qr, rd, rr, xd, xr, n):
    """Solve with the factors of :func:`twisted_factor` of an ``n``-node matrix (``sinv``, ``qr``
    may have more columns): ``rd, rr`` -> ``xd, xr`` (node-wise displacement and rotation parts;
    ``xd, xr`` hold the intermediate vectors too).

    The top and bottom eliminations are independent loops without branches: the processor
    runs them at the same time (out of order), which halves the latency of the solve.
    """
    m = n // 2
    s0, s1, s2 = sinv[0], sinv[1], sinv[2]
    q0, q1, q2, q3 = qr[0], qr[1], qr[2], qr[3]
    # forward: y_j = r_j - Q_{j-1}^T y_{j-1} (top), z_j = r_j - R_{j+1}^T z_{j+1} (bottom)
    yd, yr = rd[0], rr[0]
    xd[0], xr[0] = yd, yr
    for j in range(1, m):
        yd, yr = rd[j] - q0[j - 1] * yd - q2[j - 1] * yr, rr[j] - q1[j - 1] * yd - q3[j - 1] * yr
        xd[j], xr[j] = yd, yr
    zd, zr = rd[n - 1], rr[n - 1]
    if n - 1 > m:
        xd[n - 1], xr[n - 1] = zd, zr
    for j in range(n - 2, m, -1):
        zd, zr = rd[j] - q0[j + 1] * zd - q2[j + 1] * zr, rr[j] - q1[j + 1] * zd - q3[j + 1] * zr
        xd[j], xr[j] = zd, zr
    # the middle node
    cd, cr = rd[m], rr[m]
    if m > 0:
        cd -= q0[m - 1] * yd + q2[m - 1] * yr
        cr -= q1[m - 1] * yd + q3[m - 1] * yr
    if n - 1 > m:
        cd -= q0[m + 1] * zd + q2[m + 1] * zr
        cr -= q1[m + 1] * zd + q3[m + 1] * zr
    ud = s0[m] * cd + s1[m] * cr
    ur = s1[m] * cd + s2[m] * cr
    xd[m], xr[m] = ud, ur
    # backward: x_j = S_j^-1 y_j - Q_j x_{j+1} (top), x_j = T_j^-1 z_j - R_j x_{j-1} (bottom)
    wd, wr = ud, ur
    for j in range(m - 1, -1, -1):
        yd, yr = xd[j], xr[j]
        ud, ur = (s0[j] * yd + s1[j] * yr - q0[j] * ud - q1[j] * ur,
                  s1[j] * yd + s2[j] * yr - q2[j] * ud - q3[j] * ur)
        xd[j], xr[j] = ud, ur
    for j in range(m + 1, n):
        zd, zr = xd[j], xr[j]
        wd, wr = (s0[j] * zd + s1[j] * zr - q0[j] * wd - q1[j] * wr,
                  s1[j] * zd + s2[j] * zr - q2[j] * wd - q3[j] * wr)
        xd[j], xr[j] = wd, wr


@nb.njit(cache=True, nogil=True, fastmath=FAST)
def block_matvec(a00, a01, a11, B, xd, xr, yd, yr):
    """``y = A x`` for the block-tridiagonal ``A`` of :func:`twisted_factor` (node-wise parts)."""
    n = a00.shape[0]
    for j in range(n):
        sd = a00[j] * xd[j] + a01 * xr[j]
        sr = a01 * xd[j] + a11 * xr[j]
        if j + 1 < n:  # A[j, j+1] = B
            sd += B[0, 0] * xd[j + 1] + B[0, 1] * xr[j + 1]
            sr += B[1, 0] * xd[j + 1] + B[1, 1] * xr[j + 1]
        if j > 0:  # A[j, j-1] = B^T
            sd += B[0, 0] * xd[j - 1] + B[1, 0] * xr[j - 1]
            sr += B[0, 1] * xd[j - 1] + B[1, 1] * xr[j - 1]
        yd[j] = sd
        yr[j] = sr
