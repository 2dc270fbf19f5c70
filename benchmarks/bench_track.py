"""Tracker update time per frame with 10 / 50 / 200 detections, ours vs the ``trackers``
package's ByteTrack and norfair on identical synthetic input, with the accuracy (MOTA, IDF1,
ID switches) of all three. Target: <= 5 ms per frame at 200 detections, IDF1 >= ByteTrack's."""

from __future__ import annotations

import time

import numpy as np

from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import MotTable
from robopercept.testing.peers import run_bytetrack, run_norfair, table_from_rows
from robopercept.track import MultiObjectTracker, TrackerConfig
from robopercept.types import Detections


def synthetic(n_obj: int, frames: int, seed: int = 0) -> tuple[MotTable, list[Detections]]:
    """Objects bouncing in a 1920 x 1080 image; detections with 2 px jitter, 5 % misses and 2
    false positives per frame."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0, 0], [1880, 1000], (n_obj, 2))
    vel = rng.normal(0, 4, (n_obj, 2))
    wh = np.column_stack([rng.uniform(25, 45, n_obj), rng.uniform(60, 90, n_obj)])
    rows, dets = [], []
    for f in range(1, frames + 1):
        pos += vel
        for d in (0, 1):
            out = (pos[:, d] < 0) | (pos[:, d] > [1920, 1080][d] - wh[:, d])
            vel[out, d] *= -1
            pos[:, d] = np.clip(pos[:, d], 0, [1920, 1080][d] - wh[:, d])
        box = np.column_stack([pos, pos + wh])
        rows += [(f, k + 1, *box[k]) for k in range(n_obj)]
        keep = rng.random(n_obj) > 0.05
        b = box[keep] + rng.normal(0, 2, (keep.sum(), 4))
        fp = rng.uniform([0, 0], [1880, 1000], (2, 2))
        b = np.vstack([b, np.column_stack([fp, fp + np.array([35.0, 75.0])])])
        b[:, 2:] = np.maximum(b[:, 2:], b[:, :2] + 1)
        dets.append(
            Detections(b, score=np.r_[rng.uniform(0.5, 1, keep.sum()), rng.uniform(0.1, 0.7, 2)])
        )
    return table_from_rows(rows), dets


def run_ours(dets: list[Detections], score_scale: str = "quantile") -> tuple[MotTable, float]:
    trk = MultiObjectTracker(TrackerConfig(score_scale=score_scale), frame_rate=25.0)
    rows = []
    t = time.perf_counter()
    for f, d in enumerate(dets, 1):
        o = trk.update(d)
        rows += [(f, int(o.track_id[k]), *o.xyxy[k]) for k in range(len(o))]
    return table_from_rows(rows), time.perf_counter() - t


def timed(fn, *args):
    t = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t


def main() -> None:
    print(
        f"{'dets':>5} {'tracker':<10}{'ms/frame':>10}{'ratio':>8}{'MOTA':>8}{'IDF1':>8}{'IDSW':>6}"
    )
    for n in (10, 50, 200):
        frames = 200 if n <= 50 else 100
        gt, dets = synthetic(n, frames)
        ours, t_ours = run_ours(dets)
        prob, t_prob = run_ours(dets, "probability")  # these scores are calibrated
        bt, t_bt = timed(run_bytetrack, dets, 25.0)
        nf_frames = frames if n <= 50 else 10
        nf, t_nf = timed(run_norfair, dets[:nf_frames])
        results = [
            ("ours", ours, t_ours / frames, frames),
            ("ours prob", prob, t_prob / frames, frames),
            ("bytetrack", bt, t_bt / frames, frames),
            ("norfair", nf, t_nf / nf_frames, nf_frames),
        ]
        for name, table, per, nfr in results:
            m = evaluate_mot(
                MotTable(
                    gt.frame[gt.frame <= nfr],
                    gt.id[gt.frame <= nfr],
                    gt.xyxy[gt.frame <= nfr],
                    gt.conf[gt.frame <= nfr],
                    gt.cls[gt.frame <= nfr],
                    gt.visibility[gt.frame <= nfr],
                ),
                table,
                nfr,
            )
            print(
                f"{n:>5} {name:<10}{per * 1e3:>10.2f}{per / (t_ours / frames):>8.2f}{m['mota']:>8.3f}{m['idf1']:>8.3f}{m['id_switches']:>6d}"
            )


if __name__ == "__main__":
    main()
