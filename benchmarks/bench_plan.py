"""Planning speed against the best pip-installable peers, same process, same machine:
A* on 1000 x 1000 grids vs ``pyastar2d`` (C++; its diagonal steps cost 1 and it cuts corners,
so the path lengths are printed too), RRT-Connect on the store map vs OMPL's RRTConnect
(C++, same validity-check resolution), RRT* to 5000 nodes, and arm kinematics (batched IK
and FK) vs a per-joint Python loop implementation of the same damped least squares."""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from robopercept.geometry import SE2
from robopercept.plan import PlanningGrid, astar
from robopercept.plan.arm import panda_arm
from robopercept.plan.sampling import rrt_connect, rrt_star
from robopercept.plan.smoothing import path_length, shortcut
from robopercept.sim.world import load_scenario


def _maps() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    rand = rng.random((1000, 1000)) < 0.2
    rooms = np.zeros((1000, 1000), bool)
    for k in range(100, 1000, 100):  # walls every 5 m with two doors each
        rooms[k : k + 4, :] = True
        rooms[:, k : k + 4] = True
    for k in range(50, 1000, 100):
        rooms[k - 10 : k + 10, :] = rooms[k - 10 : k + 10, :] & ~np.isin(
            np.arange(1000) % 100, [0, 1, 2, 3]
        )
        rooms[:, k - 10 : k + 10] = (
            rooms[:, k - 10 : k + 10] & ~np.isin(np.arange(1000) % 100, [0, 1, 2, 3])[:, None]
        )
    for m in (rand, rooms):
        m[:5, :5] = m[-5:, -5:] = False
    return {"random 20 %": rand, "rooms": rooms}


def bench_astar() -> None:
    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None
        print("pyastar2d not installed: pip install pyastar2d")
    print("A* 1000 x 1000, corner to corner (median of 5)")
    for name, occ in _maps().items():
        grid = PlanningGrid(occ, 0.05, SE2())
        s, g = grid.cell_to_world(np.array([[0, 0], [999, 999]]))
        astar(grid, s, g)  # compile / load the cached kernel
        runs = {}
        for cut in (False, True):
            ps = [astar(grid, s, g, corner_cutting=cut) for _ in range(5)]
            runs[cut] = (float(np.median([p.seconds for p in ps])), ps[0])
        (t_safe, p_safe), (t_cut, p_cut) = runs[False], runs[True]
        print(
            f"  {name:12s} ours, no corner cutting {t_safe * 1e3:6.1f} ms ({p_safe.expanded} expanded, "
            f"{p_safe.length:.2f} m) | corner cutting {t_cut * 1e3:6.1f} ms ({p_cut.expanded} expanded, "
            f"{p_cut.length:.2f} m)"
        )
        if pyastar2d is not None:
            w = np.where(occ, np.inf, 1.0).astype(np.float32)
            tp = []
            for _ in range(5):
                t = time.perf_counter()
                path = pyastar2d.astar_path(w, (0, 0), (999, 999), allow_diagonal=True)
                tp.append(time.perf_counter() - t)
            peer = float(np.median(tp))
            plen = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) * 0.05
            print(
                f"  {'':12s} pyastar2d (cuts corners, diagonal cost 1) {peer * 1e3:6.1f} ms ({plen:.2f} m) "
                f"| ratio on the same graph {t_cut / peer:4.2f}x"
            )


def _store() -> PlanningGrid:
    return PlanningGrid.from_gridmap(load_scenario("store").occupancy(0.05), robot_radius=0.25)


def bench_rrt_connect() -> None:
    grid = _store()
    s, g = (1.0, 1.0), (10.5, 8.5)
    ours, ours_sc, lens = [], [], []
    for seed in range(20):
        r = rrt_connect(grid, s, g, seed=seed)
        t = time.perf_counter()
        sc = shortcut(grid, r.path)
        ours.append(r.seconds)
        ours_sc.append(r.seconds + time.perf_counter() - t)
        lens.append(path_length(sc))
    line = (
        f"RRT-Connect store (1,1)->(10.5,8.5), median of 20: ours {np.median(ours) * 1e3:6.1f} ms, "
        f"+ shortcut {np.median(ours_sc) * 1e3:6.1f} ms, length {np.median(lens):.2f} m"
    )
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError:
        print(line + " | ompl not installed: pip install ompl")
        return
    ou.setLogLevel(ou.LOG_NONE)
    space = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    for i in range(2):
        b.setLow(i, float(grid.bounds[i, 0]))
        b.setHigh(i, float(grid.bounds[i, 1]))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    dist, rad, res = grid.distance, grid.robot_radius, grid.resolution

    def valid(state) -> bool:
        c, r = int(state[0] / res), int(state[1] / res)
        return bool(0 <= r < dist.shape[0] and 0 <= c < dist.shape[1] and dist[r, c] >= rad)

    ss.setStateValidityChecker(valid)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(
        grid.step / float(np.linalg.norm(np.diff(grid.bounds, axis=1)))
    )
    st, gl = space.allocState(), space.allocState()
    st[0], st[1], gl[0], gl[1] = *s, *g
    ss.setStartAndGoalStates(st, gl)
    planner = og.RRTConnect(si)
    planner.setRange(0.05 * float(np.linalg.norm(np.diff(grid.bounds, axis=1))))
    ss.setPlanner(planner)
    peer, peer_sc, plens = [], [], []
    for _ in range(20):
        ss.clear()
        t = time.perf_counter()
        ss.solve(1.0)
        peer.append(time.perf_counter() - t)
        ss.simplifySolution()
        peer_sc.append(time.perf_counter() - t)
        plens.append(ss.getSolutionPath().length())
    print(
        line
        + f" | ompl {np.median(peer) * 1e3:6.1f} ms, + simplify {np.median(peer_sc) * 1e3:6.1f} ms, "
        f"length {np.median(plens):.2f} m | ratio {np.median(ours) / np.median(peer):4.2f}x "
        f"(with smoothing {np.median(ours_sc) / np.median(peer_sc):4.2f}x)"
    )


def bench_rrt_star() -> None:
    grid = _store()
    r = rrt_star(grid, (1.0, 1.0), (10.5, 8.5), max_nodes=5000, seed=0)
    print(
        f"RRT* store to 5000 nodes: {r.seconds:.2f} s ({r.seconds / 5000 * 1e6:.0f} us/node), "
        f"length {r.length:.2f} m (first solution {r.meta['first_length']:.2f} m)"
    )


def _loop_fk(arm, q):
    t = arm.base.copy()
    frames = []
    for i in range(arm.n_joints):
        a = arm.axes[i]
        k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        ang = q[i] + arm.offsets[i]
        rot = np.eye(4)
        rot[:3, :3] = np.eye(3) + np.sin(ang) * k + (1 - np.cos(ang)) * (k @ k)
        t = t @ arm.origins[i] @ rot
        frames.append(t)
    return frames, t @ arm.tool


def _loop_ik(arm, target, q, iters=150, lam=0.05):
    """Reference: one target at a time, per-joint loops for FK and the Jacobian."""
    for _ in range(iters):
        frames, tip = _loop_fk(arm, q)
        jac = np.zeros((6, arm.n_joints))
        for i, f in enumerate(frames):
            z = f[:3, :3] @ arm.axes[i]
            jac[:3, i] = np.cross(z, tip[:3, 3] - f[:3, 3])
            jac[3:, i] = z
        r = target[:3, :3] @ tip[:3, :3].T
        ang = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
        w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        w = w * (ang / (2 * np.sin(ang)) if ang > 1e-6 else 0.5)
        e = np.concatenate([target[:3, 3] - tip[:3, 3], w])
        if np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3:
            break
        q = np.clip(
            q + jac.T @ np.linalg.solve(jac @ jac.T + lam**2 * np.eye(6), e),
            arm.limits[:, 0],
            arm.limits[:, 1],
        )
    return q


def bench_arm() -> None:
    arm = panda_arm()
    rng = np.random.default_rng(0)
    q = arm.limits[:, 0] + rng.random((10_000, 7)) * np.diff(arm.limits, axis=1)[:, 0]
    t = time.perf_counter()
    arm.fk(q)
    ours = time.perf_counter() - t
    t = time.perf_counter()
    for qq in q[:1000]:
        _loop_fk(arm, qq)
    loop = (time.perf_counter() - t) * 10
    print(
        f"FK batch of 10^4 (Panda): ours {ours * 1e3:.1f} ms | per-config loop {loop * 1e3:.0f} ms | {loop / ours:.0f}x faster"
    )
    targets = arm.fk(q[:1000])
    res = arm.ik(targets, seed=0)
    per = res.seconds / 1000
    t = time.perf_counter()
    ok = 0
    for tg in targets[:100]:
        qq = _loop_ik(arm, tg, arm.limits.mean(1))
        _, tip = _loop_fk(arm, qq)
        ok += np.linalg.norm(tip[:3, 3] - tg[:3, 3]) < 1e-3
    loop = (time.perf_counter() - t) / 100
    print(
        f"IK per solve (1000 random reachable poses, batched): ours {per * 1e3:.2f} ms "
        f"({res.ok.mean() * 100:.1f} % solved) | loop DLS {loop * 1e3:.2f} ms ({ok} % solved, no restarts) | "
        f"{loop / per:.1f}x faster"
    )


def main() -> None:
    bench_astar()
    bench_rrt_connect()
    bench_rrt_star()
    bench_arm()
    sys.stdout.flush()
    os._exit(0)  # skip nanobind's leak report from OMPL's bindings at interpreter exit


if __name__ == "__main__":
    main()
