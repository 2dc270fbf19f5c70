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
def predict_cov(P, F, Q):
    n = P.shape[0]
    FP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += F[i, k] * P[k, j]
            FP[i, j] = s
    Pn = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += FP[i, k] * F[j, k]
            Pn[i, j] = s + Q[i, j]
    for i in range(n):
        for j in range(i + 1, n):
            v = (Pn[i, j] + Pn[j, i]) * 0.5
            Pn[i, j] = v
            Pn[j, i] = v
    return Pn


@_jit
def update(x, P, y, H, R, gate, floor):
    n, m = x.shape[0], y.shape[0]
    PHt = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += P[i, k] * H[j, k]
            PHt[i, j] = s
    S = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(n):
                s += H[i, k] * PHt[k, j]
            S[i, j] = s + R[i, j]
    for i in range(m):
        for j in range(i + 1, m):
            v = (S[i, j] + S[j, i]) * 0.5
            S[i, j] = v
            S[j, i] = v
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
    nis = 0.0
    Sy = np.empty(m)
    for i in range(m):
        s = 0.0
        for k in range(m):
            s += Si[i, k] * y[k]
        Sy[i] = s
        nis += y[i] * s
    if nis > gate:
        return x, P, x, S, nis, 2
    K = np.empty((n, m))
    dx = np.empty(n)
    for i in range(n):
        s = 0.0
        for j in range(m):
            t = 0.0
            for k in range(m):
                t += PHt[i, k] * Si[k, j]
            K[i, j] = t
            s += PHt[i, j] * Sy[j]
        dx[i] = s
    # Joseph form: (I - K H) P (I - K H)^T + K R K^T
    A = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(m):
                s += K[i, k] * H[k, j]
            A[i, j] = (1.0 if i == j else 0.0) - s
    AP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += A[i, k] * P[k, j]
            AP[i, j] = s
    KR = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += K[i, k] * R[k, j]
            KR[i, j] = s
    Pn = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += AP[i, k] * A[j, k]
            for k in range(m):
                s += KR[i, k] * K[j, k]
            Pn[i, j] = s
    dmax = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            v = (Pn[i, j] + Pn[j, i]) * 0.5
            Pn[i, j] = v
            Pn[j, i] = v
        dmax = max(dmax, Pn[i, i])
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
def kf_predict(x, P, F, Q):
    n = x.shape[0]
    xn = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(n):
            s += F[i, k] * x[k]
        xn[i] = s
    return xn, predict_cov(P, F, Q)


@_jit
def kf_update(x, P, z, H, R, gate, floor):
    m, n = H.shape
    y = np.empty(m)
    finite = True
    for i in range(m):
        s = z[i]
        for k in range(n):
            s -= H[i, k] * x[k]
        y[i] = s
        if not np.isfinite(z[i]):
            finite = False
    if not finite:
        return x, P, y, np.full((m, m), np.nan), np.nan, 4
    xn, Pn, _, S, nis, status = update(x, P, y, H, R, gate, floor)
    return xn, Pn, y, S, nis, status
