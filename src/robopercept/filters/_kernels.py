"""numba kernels behind :mod:`robopercept.filters.compiled` (imported only when numba is).

Module-level functions so numba's on-disk cache finds them again in the next process. Shapes
are checked by the callers: the kernels do no bounds checking.
"""

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _cholesky(A, L):
    """Lower Cholesky factor of ``A`` into ``L``; False if ``A`` is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@_jit
def _ab(A, B):
    """``A @ B`` for small matrices."""
    n, k = A.shape
    m = B.shape[1]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for t in range(k):
                s += A[i, t] * B[t, j]
            out[i, j] = s
    return out


@_jit
def _abt(A, B):
    """``A @ B.T`` for small matrices (a transposed view: no copy)."""
    return _ab(A, B.T)


@_jit
def _av(A, v):
    """``A @ v`` for a small matrix and vector."""
    n, k = A.shape
    out = np.empty(n)
    for i in range(n):
        s = 0.0
        for t in range(k):
            s += A[i, t] * v[t]
        out[i] = s
    return out


@_jit
def _symmetrize(M):
    """``M = (M + M.T) / 2`` in place; returns the largest diagonal entry."""
    n = M.shape[0]
    dmax = -np.inf
    for i in range(n):
        for j in range(i + 1, n):
            v = (M[i, j] + M[j, i]) * 0.5
            M[i, j] = v
            M[j, i] = v
        dmax = max(dmax, M[i, i])
    return dmax


@_jit
def predict_cov(P, F, Q):
    Pn = _abt(_ab(F, P), F) + Q
    _symmetrize(Pn)
    return Pn


@_jit
def update(x, P, y, H, R, gate, floor):
    n, m = x.shape[0], y.shape[0]
    for i in range(m):
        if not np.isfinite(y[i]):  # h(x) or z gave NaN/Inf
            return x, P, x, np.full((m, m), np.nan), np.nan, 4
    PHt = _abt(P, H)
    S = _ab(H, PHt) + R
    _symmetrize(S)
    L = np.zeros((m, m))
    if not _cholesky(S, L):
        return x, P, x, S, np.nan, 1
    # S^-1 = L^-T L^-1 from the inverse of the triangle
    Li = np.zeros((m, m))
    for j in range(m):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, m):
            t = 0.0
            for k in range(j, i):
                t -= L[i, k] * Li[k, j]
            Li[i, j] = t / L[i, i]
    Si = np.empty((m, m))
    for i in range(m):
        for j in range(i, m):
            s = 0.0
            for k in range(j, m):
                s += Li[k, i] * Li[k, j]
            Si[i, j] = s
            Si[j, i] = s
    Sy = _av(Si, y)
    nis = 0.0
    for i in range(m):
        nis += y[i] * Sy[i]
    if nis > gate:
        return x, P, x, S, nis, 2
    K = _ab(PHt, Si)
    dx = _av(PHt, Sy)
    # Joseph form: (I - K H) P (I - K H)^T + K R K^T
    A = -_ab(K, H)
    for i in range(n):
        A[i, i] += 1.0
    Pn = _abt(_ab(A, P), A) + _abt(_ab(K, R), K)
    dmax = _symmetrize(Pn)
    xn = x + dx
    Lp = np.zeros((n, n))
    status = 0
    if not _cholesky(Pn, Lp):
        status = 3
    else:
        dmin = Lp[0, 0]
        for i in range(1, n):
            dmin = min(dmin, Lp[i, i])
        if not dmin * dmin > floor * dmax:
            status = 3
    return xn, Pn, dx, S, nis, status


@_jit
def predict_cov_checked(x, P, F, Q):
    """``predict_cov`` and ``prediction_ok`` in one call (one dispatch per filter step)."""
    Pn = predict_cov(P, F, Q)
    return Pn, prediction_ok(x, Pn, Q)


@_jit
def prediction_ok(x, P, Q):
    """True when ``x`` and ``P`` are finite and ``Q`` has no negative variance."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    for i in range(P.shape[0]):
        if Q[i, i] < 0.0:
            return False
        for j in range(P.shape[1]):
            if not np.isfinite(P[i, j]):
                return False
    return True


@_jit
def kf_predict(x, P, F, Q):
    return _av(F, x), predict_cov(P, F, Q)


@_jit
def kf_update(x, P, z, H, R, gate, floor):
    m = H.shape[0]
    y = z - _av(H, x)
    if not np.all(np.isfinite(z)):
        return x, P, y, np.full((m, m), np.nan), np.nan, 4
    xn, Pn, _, S, nis, status = update(x, P, y, H, R, gate, floor)
    return xn, Pn, y, S, nis, status
