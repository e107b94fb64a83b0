"""Small dense linear algebra for the 1 kHz kernels.

Numba lowers ``A @ B`` to a BLAS call (and needs scipy for it); for the 2x2-4x4 matrices
of these plants a call costs more than the arithmetic, so hot paths use these loops.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def mm(A, B, out=None):
    """A @ B."""
    n, k = A.shape
    m = B.shape[1]
    if out is None:
        out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[r, j]
            out[i, j] = acc
    return out


@njit(cache=True)
def mtm(A, B, out=None):
    """Aᵀ @ B."""
    k, n = A.shape
    m = B.shape[1]
    if out is None:
        out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[r, i] * B[r, j]
            out[i, j] = acc
    return out


@njit(cache=True)
def mv(A, x, out=None):
    """A @ x."""
    n, k = A.shape
    if out is None:
        out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for r in range(k):
            acc += A[i, r] * x[r]
        out[i] = acc
    return out


@njit(cache=True)
def mtv(A, x, out=None):
    """Aᵀ @ x."""
    k, n = A.shape
    if out is None:
        out = np.empty(n)
    for i in range(n):
        acc = 0.0
        for r in range(k):
            acc += A[r, i] * x[r]
        out[i] = acc
    return out


@njit(cache=True)
def inv2(M, out=None):
    """Inverse of a 2x2 matrix (inf/NaN if singular: callers check finiteness)."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    if out is None:
        out = np.empty((2, 2))
    out[0, 0] = M[1, 1] / det
    out[0, 1] = -M[0, 1] / det
    out[1, 0] = -M[1, 0] / det
    out[1, 1] = M[0, 0] / det
    return out


@njit(cache=True)
def solve(A, b):
    """Solve A x = b by Gaussian elimination with partial pivoting (small n); A and b are
    left unchanged (:func:`solve_into` on copies: one elimination, written once)."""
    return solve_into(A, b, np.empty(b.shape[0]), False)


@njit(cache=True)
def solve_into(A, b, x, overwrite_a):
    """:func:`solve` into ``x`` (``b`` may be ``x``), the same operations in the same order;
    with ``overwrite_a`` the elimination works in ``A`` itself (a scratch matrix the caller
    built) instead of a copy, so nothing is allocated."""
    n = A.shape[0]
    M = A if overwrite_a else A.copy()
    for i in range(n):
        x[i] = b[i]
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if piv != c:
            for j in range(n):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
            x[c], x[piv] = x[piv], x[c]
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for j in range(c, n):
                M[r, j] -= f * M[c, j]
            x[r] -= f * x[c]
    for c in range(n - 1, -1, -1):
        acc = x[c]
        for j in range(c + 1, n):
            acc -= M[c, j] * x[j]
        x[c] = acc / M[c, c]
    return x


@njit(cache=True)
def solve_t(A, b, x):
    """Solve Aᵀ x = b into ``x`` (``b`` may be ``x``): :func:`solve` of ``A.T`` with the same
    operations in the same order, without its copies for n <= 2 and for A = I (the patient's
    J_h on end-point plants), where it is exactly x = b."""
    n = A.shape[0]
    ident = True
    for i in range(n):
        for j in range(n):
            if A[i, j] != (1.0 if i == j else 0.0):
                ident = False
    if ident:
        for i in range(n):
            x[i] = b[i]
        return x
    if n == 1:
        x[0] = b[0] / A[0, 0]
        return x
    if n == 2:
        # M = Aᵀ: M00 = A00, M01 = A10, M10 = A01, M11 = A11; pivot on column 0
        m00, m01, m10, m11 = A[0, 0], A[1, 0], A[0, 1], A[1, 1]
        b0, b1 = b[0], b[1]
        if abs(m10) > abs(m00):
            m00, m01, m10, m11 = m10, m11, m00, m01
            b0, b1 = b1, b0
        f = m10 / m00
        m11 -= f * m01
        b1 -= f * b0
        x1 = b1 / m11
        x[1] = x1
        x[0] = (b0 - m01 * x1) / m00
        return x
    r = solve(A.T, b)
    for i in range(n):
        x[i] = r[i]
    return x


@njit(cache=True)
def inv(A):
    """Inverse of a small square matrix (columns of solve(A, e_j))."""
    n = A.shape[0]
    out = np.empty((n, n))
    e = np.zeros(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        out[:, j] = solve(A, e)
    return out


@njit(cache=True)
def lambda_max_sym(A):
    """Largest eigenvalue of a small symmetric positive semi-definite matrix.

    Closed form for 2x2 (the planar plants: this runs in the 1 kHz loop); allocation-free
    power iteration otherwise.
    """
    n = A.shape[0]
    if n == 1:
        return A[0, 0]
    if n == 2:
        h = 0.5 * (A[0, 0] - A[1, 1])
        return 0.5 * (A[0, 0] + A[1, 1]) + np.sqrt(h * h + A[0, 1] * A[1, 0])
    v = np.ones(n) / np.sqrt(n)
    w = np.empty(n)
    lam = 0.0
    for _ in range(200):
        nw = 0.0
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * v[j]
            w[i] = acc
            nw += acc * acc
        nw = np.sqrt(nw)
        if nw == 0.0:
            return 0.0
        lam_new = 0.0
        for i in range(n):
            lam_new += v[i] * w[i]
            v[i] = w[i] / nw
        if abs(lam_new - lam) <= 1e-12 * abs(lam_new):
            return lam_new
        lam = lam_new
    return lam
