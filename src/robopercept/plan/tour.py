"""Order of visits for a shopping list: nearest neighbour, then 2-opt, on a path-length matrix."""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array

__all__ = ["order_visits", "tour_length"]


def tour_length(dist: np.ndarray, order: np.ndarray) -> float:
    """Length of the open tour ``0 -> order[0] -> ... -> order[-1]`` on ``dist (N, N)``."""
    seq = np.concatenate([[0], np.asarray(order, dtype=np.int64)])
    return float(dist[seq[:-1], seq[1:]].sum())


def order_visits(dist: object, *, max_rounds: int = 100) -> np.ndarray:
    """Visit order of places ``1 .. N-1`` starting from place 0 (an open tour).

    ``dist (N, N)`` holds path lengths m (``inf`` where a place cannot be reached; those come
    last, in index order). Nearest neighbour builds the tour, 2-opt (segment reversal) improves
    it until no move shortens it or ``max_rounds`` passes. Returns the order ``(K,)`` of the
    reachable places.
    """
    d = as_array(dist, "dist", finite=False)
    if d.ndim != 2 or d.shape[0] != d.shape[1] or len(d) == 0:
        raise InvalidInputError(f"dist: expected a square (N, N) matrix, got shape {d.shape}")
    if np.any(np.isnan(d)) or np.any(d < 0):
        raise InvalidInputError("dist: lengths must be >= 0 (inf for unreachable), got NaN or < 0")
    n = len(d)
    left = [k for k in range(1, n) if np.isfinite(d[0, k])]
    order: list[int] = []
    cur = 0
    while left:
        k = min(left, key=lambda j: (d[cur, j], j))
        if not np.isfinite(d[cur, k]):
            break
        order.append(k)
        left.remove(k)
        cur = k
    seq = np.array([0, *order], dtype=np.int64)
    for _ in range(max_rounds):
        improved = False
        for i in range(1, len(seq) - 1):
            for j in range(i + 1, len(seq)):
                a, b = seq[i - 1], seq[i]
                c = seq[j]
                nxt = seq[j + 1] if j + 1 < len(seq) else None
                old = d[a, b] + (d[c, nxt] if nxt is not None else 0.0)
                new = d[a, c] + (d[b, nxt] if nxt is not None else 0.0)
                # reversing seq[i..j] also reverses the inner legs: only valid when symmetric
                inner_old = d[seq[i:j], seq[i + 1 : j + 1]].sum()
                inner_new = d[seq[i + 1 : j + 1], seq[i:j]].sum()
                if new + inner_new < old + inner_old - 1e-9:
                    seq[i : j + 1] = seq[i : j + 1][::-1].copy()
                    improved = True
        if not improved:
            break
    return seq[1:]
