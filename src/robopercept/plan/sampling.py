"""Sampling-based planners in any configuration space: RRT, RRT-Connect and RRT*.

Each takes a :class:`~robopercept.plan.checkers.CollisionChecker` (a grid's c-space, a world
of segments and circles, or an arm's joint space), a start and goal ``(D,)`` and an explicit
seed, and returns a :class:`SampledPath`. Edges are checked by sampling at the checker's
``step``. RRT* (Karaman & Frazzoli 2011) keeps improving until ``max_nodes`` and rewires with
radius ``min(gamma (log n / n)^(1/D), step)``; RRT-Connect (Kuffner & LaValle 2000) grows two
trees and connects them greedily. Smooth 2-D results with
:func:`~robopercept.plan.smoothing.shortcut` and :func:`~robopercept.plan.smoothing.smooth_path`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.core.status import Status
from robopercept.core.validate import as_array, check_positive
from robopercept.plan.checkers import CollisionChecker, segments_clearance
from robopercept.plan.smoothing import path_length

__all__ = ["PLANNERS", "SampledPath", "rrt", "rrt_connect", "rrt_star"]


@dataclass
class SampledPath:
    """A sampling planner's result.

    ``path (K, D)`` from start to goal (empty unless ``ok``), its ``length``, the tree(s) grown
    (``nodes (N, D)``, ``parent (N,)``; -1 marks a root), ``iterations`` and ``seconds``.
    """

    status: Status
    path: np.ndarray
    length: float
    nodes: np.ndarray
    parent: np.ndarray
    iterations: int
    seconds: float
    planner: str
    reason: str = ""
    meta: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status == Status.OK


class _Tree:
    def __init__(self, root: np.ndarray, cap: int) -> None:
        self.x = np.empty((cap, len(root)))
        self.x[0] = root
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.cost = np.zeros(cap)
        self.n = 1

    def add(self, q: np.ndarray, parent: int, cost: float) -> int:
        i = self.n
        self.x[i], self.parent[i], self.cost[i] = q, parent, cost
        self.n += 1
        return i

    def d2(self, q: np.ndarray) -> np.ndarray:
        diff = self.x[: self.n] - q
        return np.einsum("nd,nd->n", diff, diff)

    def chain(self, i: int) -> np.ndarray:
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return self.x[out[::-1]]


def _setup(checker: CollisionChecker, start: object, goal: object, step: float | None):
    if not isinstance(checker, CollisionChecker):
        raise InvalidInputError(
            f"checker: expected a CollisionChecker (dim, bounds, step, clearance), got {type(checker).__name__}"
        )
    d = int(checker.dim)
    s = as_array(start, "start", shape=(d,))
    g = as_array(goal, "goal", shape=(d,))
    span = checker.bounds[:, 1] - checker.bounds[:, 0]
    step = 0.05 * float(np.linalg.norm(span)) if step is None else check_positive(step, "step")
    clear = checker.clearance(np.stack([s, g]))
    reason = ""
    for nm, c, q in (("start", clear[0], s), ("goal", clear[1], g)):
        if c < 0:
            reason = f"{nm} {q.tolist()} is in collision or outside the checker's bounds"
            break
    return s, g, step, reason


def _edge_free(checker: CollisionChecker, a: np.ndarray, b: np.ndarray) -> bool:
    return bool(segments_clearance(checker, a[None], b[None])[0] >= 0)


def _steer(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    d = b - a
    n = float(np.sqrt(d @ d))
    return b.copy() if n <= step else a + d * (step / n)


def _samples(rng: np.random.Generator, checker: CollisionChecker, n: int) -> np.ndarray:
    lo, hi = checker.bounds[:, 0], checker.bounds[:, 1]
    return lo + rng.random((n, len(lo))) * (hi - lo)


def _result(status, path, nodes, parent, it, t0, planner, reason="", **meta) -> SampledPath:
    return SampledPath(
        status,
        path,
        path_length(path) if len(path) else math.inf,
        nodes,
        parent,
        it,
        time.perf_counter() - t0,
        planner,
        reason,
        dict(meta),
    )


def _blocked(s, reason, t0, planner) -> SampledPath:
    d = len(s)
    return _result(
        Status.BLOCKED, np.zeros((0, d)), s[None], np.full(1, -1), 0, t0, planner, reason
    )


def rrt(
    checker: CollisionChecker,
    start: object,
    goal: object,
    *,
    step: float | None = None,
    goal_bias: float = 0.05,
    max_nodes: int = 5000,
    max_iterations: int | None = None,
    seed: int | np.random.Generator = 0,
) -> SampledPath:
    """Basic RRT (LaValle 1998).

    Grow one tree from ``start`` in steps of ``step`` (default 5 % of the bounds' diagonal),
    sampling the goal with probability ``goal_bias``; stops when the goal connects.

    Status ``unreachable`` after ``max_nodes`` nodes or ``max_iterations``.
    """
    t0 = time.perf_counter()
    s, g, step, reason = _setup(checker, start, goal, step)
    if reason:
        return _blocked(s, reason, t0, "rrt")
    rng = make_rng(seed)
    max_it = 20 * max_nodes if max_iterations is None else int(max_iterations)
    tree = _Tree(s, max_nodes + 1)
    if _edge_free(checker, s, g):
        tree.add(g, 0, float(np.linalg.norm(g - s)))
        return _result(Status.OK, tree.chain(1), tree.x[:2], tree.parent[:2], 0, t0, "rrt")
    batch = _samples(rng, checker, 256)
    coin = rng.random(256)
    for it in range(max_it):
        if it % 256 == 0 and it:
            batch, coin = _samples(rng, checker, 256), rng.random(256)
        q = g if coin[it % 256] < goal_bias else batch[it % 256]
        i = int(np.argmin(tree.d2(q)))
        new = _steer(tree.x[i], q, step)
        if not _edge_free(checker, tree.x[i], new):
            continue
        j = tree.add(new, i, tree.cost[i] + float(np.linalg.norm(new - tree.x[i])))
        if np.linalg.norm(g - new) <= step and _edge_free(checker, new, g):
            k = tree.add(g, j, tree.cost[j] + float(np.linalg.norm(g - new)))
            n = tree.n
            return _result(Status.OK, tree.chain(k), tree.x[:n], tree.parent[:n], it + 1, t0, "rrt")
        if tree.n >= max_nodes:
            break
    n = tree.n
    return _result(
        Status.UNREACHABLE,
        np.zeros((0, len(s))),
        tree.x[:n],
        tree.parent[:n],
        it + 1,
        t0,
        "rrt",
        f"goal not connected after {n} nodes",
    )


def _extend_along(
    checker: CollisionChecker, tree: _Tree, i: int, target: np.ndarray, step: float
) -> tuple[int, bool]:
    """Grow ``tree`` from node ``i`` straight toward ``target`` in steps of ``step``.

    Stops when it arrives or the next step collides; returns the last node and whether it
    arrived.
    """
    a = tree.x[i]
    d = target - a
    dist = float(np.linalg.norm(d))
    if dist < 1e-12:
        return i, True
    n = int(np.ceil(dist / checker.step)) + 1
    t = np.linspace(0.0, 1.0, n)
    bad = np.flatnonzero(checker.clearance(a + t[:, None] * d) < 0)
    reach = dist if len(bad) == 0 else t[bad[0] - 1] * dist if bad[0] > 0 else 0.0
    k_steps = int(np.floor(reach / step + 1e-9))
    last = i
    for k in range(1, k_steps + 1):
        last = tree.add(a + d * (k * step / dist), last, tree.cost[last] + step)
    arrived = len(bad) == 0
    if arrived and k_steps * step < dist - 1e-12:
        last = tree.add(target, last, tree.cost[i] + dist)
    return last, arrived


def rrt_connect(
    checker: CollisionChecker,
    start: object,
    goal: object,
    *,
    step: float | None = None,
    max_nodes: int = 5000,
    max_iterations: int | None = None,
    seed: int | np.random.Generator = 0,
) -> SampledPath:
    """RRT-Connect: a tree from each end.

    One extends a step toward a random sample, the other then grows straight toward that new
    node until it arrives (connected) or collides.
    """
    t0 = time.perf_counter()
    s, g, step, reason = _setup(checker, start, goal, step)
    if reason:
        return _blocked(s, reason, t0, "rrt-connect")
    rng = make_rng(seed)
    max_it = 20 * max_nodes if max_iterations is None else int(max_iterations)
    cap = (
        max_nodes
        + int(np.ceil(np.linalg.norm(checker.bounds[:, 1] - checker.bounds[:, 0]) / step))
        + 2
    )
    ta, tb = _Tree(s, cap), _Tree(g, cap)
    a_is_start = True
    batch = _samples(rng, checker, 256)
    it = 0
    for it in range(max_it):
        if it % 256 == 0 and it:
            batch = _samples(rng, checker, 256)
        q = batch[it % 256]
        i = int(np.argmin(ta.d2(q)))
        new = _steer(ta.x[i], q, step)
        if _edge_free(checker, ta.x[i], new):
            ja = ta.add(new, i, ta.cost[i] + float(np.linalg.norm(new - ta.x[i])))
            jb = int(np.argmin(tb.d2(new)))
            jb, arrived = _extend_along(checker, tb, jb, new, step)
            if arrived:
                # both chains end at the shared node `new`
                pa, pb = ta.chain(ja), tb.chain(jb)
                if a_is_start:
                    path = np.concatenate([pa, pb[::-1][1:]])
                else:
                    path = np.concatenate([pb, pa[::-1][1:]])
                nodes, parent = _merge(ta, tb) if a_is_start else _merge(tb, ta)
                return _result(Status.OK, path, nodes, parent, it + 1, t0, "rrt-connect")
        if ta.n + tb.n >= max_nodes:
            break
        ta, tb = tb, ta
        a_is_start = not a_is_start
    st, gt = (ta, tb) if a_is_start else (tb, ta)
    nodes, parent = _merge(st, gt)
    return _result(
        Status.UNREACHABLE,
        np.zeros((0, len(s))),
        nodes,
        parent,
        it + 1,
        t0,
        "rrt-connect",
        f"trees not connected after {len(nodes)} nodes",
    )


def _merge(start_tree: _Tree, goal_tree: _Tree) -> tuple[np.ndarray, np.ndarray]:
    n1, n2 = start_tree.n, goal_tree.n
    p2 = goal_tree.parent[:n2].copy()
    p2[p2 >= 0] += n1
    return (
        np.concatenate([start_tree.x[:n1], goal_tree.x[:n2]]),
        np.concatenate([start_tree.parent[:n1], p2]),
    )


def rrt_star(
    checker: CollisionChecker,
    start: object,
    goal: object,
    *,
    step: float | None = None,
    goal_bias: float = 0.05,
    max_nodes: int = 5000,
    max_iterations: int | None = None,
    rewire_factor: float = 1.1,
    seed: int | np.random.Generator = 0,
) -> SampledPath:
    """RRT* (anytime): runs until ``max_nodes`` and returns the best path to the goal found.

    Each new node takes the cheapest collision-free parent among its neighbours and rewires
    them through itself when that is shorter.

    ``meta["first_length"]`` is the first solution's length, ``meta["first_iteration"]`` when it
    was found.
    """
    t0 = time.perf_counter()
    s, g, step, reason = _setup(checker, start, goal, step)
    if reason:
        return _blocked(s, reason, t0, "rrt*")
    rng = make_rng(seed)
    max_it = 20 * max_nodes if max_iterations is None else int(max_iterations)
    dim = len(s)
    span = checker.bounds[:, 1] - checker.bounds[:, 0]
    unit_ball = math.pi ** (dim / 2) / math.gamma(dim / 2 + 1)
    gamma = (
        rewire_factor
        * 2
        * (1 + 1 / dim) ** (1 / dim)
        * (float(np.prod(span)) / unit_ball) ** (1 / dim)
    )
    tree = _Tree(s, max_nodes + 1)
    children: list[list[int]] = [[] for _ in range(max_nodes + 1)]
    at_goal: list[int] = []  # nodes with a free straight edge to the goal
    first_len, first_it = math.inf, -1
    batch = _samples(rng, checker, 256)
    coin = rng.random(256)
    it = 0
    for it in range(max_it):
        if tree.n >= max_nodes:
            break
        if it % 256 == 0 and it:
            batch, coin = _samples(rng, checker, 256), rng.random(256)
        q = g if coin[it % 256] < goal_bias else batch[it % 256]
        d2 = tree.d2(q)
        i = int(np.argmin(d2))
        new = _steer(tree.x[i], q, step)
        if not _edge_free(checker, tree.x[i], new):
            continue
        n = tree.n
        r = min(gamma * (math.log(n + 1) / (n + 1)) ** (1 / dim), step)
        dn = np.sqrt(tree.d2(new))
        near = np.flatnonzero(dn <= max(r, dn[i] + 1e-12))
        free = segments_clearance(checker, tree.x[near], np.repeat(new[None], len(near), 0)) >= 0
        near, dnear = near[free], dn[near[free]]
        if len(near) == 0:
            continue
        via = tree.cost[near] + dnear
        b = int(np.argmin(via))
        j = tree.add(new, int(near[b]), float(via[b]))
        children[int(near[b])].append(j)
        better = tree.cost[j] + dnear < tree.cost[near] - 1e-12
        for m, dm in zip(near[better], dnear[better], strict=True):
            m = int(m)
            delta = tree.cost[m] - (tree.cost[j] + dm)
            children[int(tree.parent[m])].remove(m)
            tree.parent[m] = j
            children[j].append(m)
            stack = [m]
            while stack:  # every descendant gets shorter by the same amount
                k = stack.pop()
                tree.cost[k] -= delta
                stack.extend(children[k])
        dg = float(np.linalg.norm(g - new))
        if dg <= step and _edge_free(checker, new, g):
            at_goal.append(j)
            if first_it < 0:
                first_len, first_it = tree.cost[j] + dg, it + 1
    n = tree.n
    if not at_goal:
        return _result(
            Status.UNREACHABLE,
            np.zeros((0, dim)),
            tree.x[:n],
            tree.parent[:n],
            it + 1,
            t0,
            "rrt*",
            f"goal not connected after {n} nodes",
        )
    ends = np.array(at_goal)
    best = int(ends[np.argmin(tree.cost[ends] + np.linalg.norm(tree.x[ends] - g, axis=1))])
    path = np.concatenate([tree.chain(best), g[None]])
    return _result(
        Status.OK,
        path,
        tree.x[:n],
        tree.parent[:n],
        it + 1,
        t0,
        "rrt*",
        first_length=float(first_len),
        first_iteration=float(first_it),
    )


#: planner name -> function (the CLI's ``--planner`` choices)
PLANNERS = {"rrt": rrt, "rrt-connect": rrt_connect, "rrtstar": rrt_star}
