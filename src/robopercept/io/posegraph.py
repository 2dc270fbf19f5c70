"""2-D pose graphs: g2o (``VERTEX_SE2``, ``EDGE_SE2``, ``FIX``) and TORO (``VERTEX2``, ``EDGE2``).

g2o stores an edge's information matrix as the upper triangle ``I11 I12 I13 I22 I23 I33``;
TORO as ``I11 I12 I22 I33 I13 I23`` (its own order). Both are read into one
:class:`PoseGraph`; an unknown tag (e.g. a 3-D ``VERTEX_SE3:QUAT``) raises with file and line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError
from robopercept.io.csvtable import read_text

__all__ = ["PoseGraph", "read_pose_graph", "write_g2o"]


@dataclass
class PoseGraph:
    """Nodes and relative-pose edges.

    Attributes
    ----------
    ids : (N,) int
        Node ids as in the file.
    poses : (N, 3) float
        Initial (or optimised) x, y (m), theta (rad), rows in ``ids`` order.
    edges : (E, 2) int
        Row indices (into ``poses``) of each edge's from / to node.
    measurements : (E, 3) float
        The pose of ``to`` in the frame of ``from``.
    information : (E, 3, 3) float
        Information matrices (symmetric, in (x, y, theta) order).
    fixed : (N,) bool
        Nodes held fixed (g2o ``FIX``; the first node if none is).
    """

    ids: np.ndarray
    poses: np.ndarray
    edges: np.ndarray
    measurements: np.ndarray
    information: np.ndarray
    fixed: np.ndarray
    path: Path | None = None
    meta: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.ids.shape[0])


_G2O_UT = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
_TORO_UT = [(0, 0), (0, 1), (1, 1), (2, 2), (0, 2), (1, 2)]


def read_pose_graph(path: str | os.PathLike[str]) -> PoseGraph:
    """Read a g2o or TORO 2-D pose graph (the format is told by its tags)."""
    p = Path(path)
    verts: dict[int, tuple[float, float, float]] = {}
    edges: list[tuple[int, int]] = []
    meas: list[tuple[float, float, float]] = []
    infos: list[np.ndarray] = []
    fixed: set[int] = set()
    for n, line in enumerate(read_text(p).splitlines(), 1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        tag = f[0]
        try:
            if tag in ("VERTEX_SE2", "VERTEX2"):
                if len(f) < 5:
                    raise DatasetFormatError(
                        f"{tag} needs id x y theta, got {len(f) - 1} values", p, n
                    )
                i = int(f[1])
                if i in verts:
                    raise DatasetFormatError(f"vertex {i} defined twice", p, n)
                verts[i] = (float(f[2]), float(f[3]), float(f[4]))
            elif tag in ("EDGE_SE2", "EDGE2"):
                if len(f) < 12:
                    raise DatasetFormatError(
                        f"{tag} needs i j dx dy dtheta and 6 information values, got {len(f) - 1}",
                        p,
                        n,
                    )
                edges.append((int(f[1]), int(f[2])))
                meas.append((float(f[3]), float(f[4]), float(f[5])))
                ut = _G2O_UT if tag == "EDGE_SE2" else _TORO_UT
                info = np.zeros((3, 3))
                for (a, b), v in zip(ut, f[6:12], strict=True):
                    info[a, b] = info[b, a] = float(v)
                infos.append(info)
            elif tag == "FIX":
                fixed.update(int(v) for v in f[1:])
            else:
                raise DatasetFormatError(
                    f"unknown tag {tag!r} (2-D graphs: VERTEX_SE2, EDGE_SE2, FIX, VERTEX2, EDGE2)",
                    p,
                    n,
                )
        except DatasetFormatError:
            raise
        except ValueError:
            raise DatasetFormatError(f"non-number in {line.strip()[:80]!r}", p, n) from None
    if not edges:
        raise DatasetFormatError("no edges", p)
    m = np.asarray(meas)
    info = np.asarray(infos)
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(info))):
        raise DatasetFormatError("an edge has NaN/Inf", p)
    e_ids = np.asarray(edges)
    ids_all = sorted(set(verts) | set(e_ids.ravel().tolist()))
    missing = [i for i in ids_all if i not in verts]
    ids = np.asarray(ids_all)
    row = {i: k for k, i in enumerate(ids_all)}
    poses = np.array([verts.get(i, (np.nan, np.nan, np.nan)) for i in ids_all], float)
    e = np.vectorize(row.__getitem__)(e_ids)
    eig = np.linalg.eigvalsh(info)
    if np.any(eig[:, 0] <= 0):
        k = int(np.argmax(eig[:, 0] <= 0))
        raise DatasetFormatError(
            f"edge {e_ids[k].tolist()} has an information matrix that is not positive definite", p
        )
    fx = np.isin(ids, list(fixed)) if fixed else np.arange(ids.size) == 0
    g = PoseGraph(ids, poses, e, m, info, fx, p)
    if missing:
        g.meta["vertices_from_odometry"] = str(len(missing))
        _fill_from_chain(g)
    return g


def _fill_from_chain(g: PoseGraph) -> None:
    """Initialise nodes without a vertex line by composing edges from known nodes (BFS)."""
    from collections import deque

    known = np.all(np.isfinite(g.poses), axis=1)
    if not known.any():
        g.poses[0] = 0.0
        known[0] = True
    adj: dict[int, list[tuple[int, int, bool]]] = {}
    for k, (a, b) in enumerate(g.edges):
        adj.setdefault(int(a), []).append((int(b), k, True))
        adj.setdefault(int(b), []).append((int(a), k, False))
    q = deque(np.flatnonzero(known).tolist())
    while q:
        a = q.popleft()
        for b, k, fwd in adj.get(a, []):
            if known[b]:
                continue
            x, y, th = g.poses[a]
            dx, dy, dth = g.measurements[k]
            if fwd:
                c, s = np.cos(th), np.sin(th)
                g.poses[b] = (x + c * dx - s * dy, y + s * dx + c * dy, th + dth)
            else:  # a = b_node * z  =>  b_node = a * inv(z)
                th_b = th - dth
                c, s = np.cos(th_b), np.sin(th_b)
                g.poses[b] = (x - (c * dx - s * dy), y - (s * dx + c * dy), th_b)
            known[b] = True
            q.append(b)
    if not known.all():
        raise DatasetFormatError(
            f"{int((~known).sum())} nodes are not connected to the rest", g.path
        )


def write_g2o(path: str | os.PathLike[str], g: PoseGraph) -> Path:
    """Write ``g`` as g2o (atomically)."""
    from robopercept.core.atomic import atomic_open

    with atomic_open(path) as fh:
        for i, (x, y, th) in zip(g.ids, g.poses, strict=True):
            fh.write(f"VERTEX_SE2 {int(i)} {x:.6f} {y:.6f} {th:.6f}\n")
        for (a, b), z, info in zip(g.edges, g.measurements, g.information, strict=True):
            ut = " ".join(f"{info[r, c]:.6f}" for r, c in _G2O_UT)
            fh.write(
                f"EDGE_SE2 {int(g.ids[a])} {int(g.ids[b])} {z[0]:.6f} {z[1]:.6f} {z[2]:.6f} {ut}\n"
            )
        fixed = " ".join(str(int(i)) for i in g.ids[g.fixed])
        if fixed:
            fh.write(f"FIX {fixed}\n")
    return Path(path)
