"""Detect and track objects in a video or a folder of frames; write MOTChallenge tracks.

    python examples/track_objects_in_my_video.py clip.mp4 --detector hog --out tracks.txt

Without a source it tracks the simulated crossing sequence (coloured objects that occlude each
other) with the colour-blob detector and scores the tracks against its truth.
"""

from __future__ import annotations

import argparse

from robopercept.detect.factory import make_detector
from robopercept.io.motchallenge import MotTable, write_mot
from robopercept.io.video import open_source
from robopercept.track.mot import MultiObjectTracker


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source", nargs="?", help="video, image folder or MOTChallenge sequence")
    ap.add_argument("--detector", default="blobs", help="blobs, hog, haar or onnx:MODEL.onnx")
    ap.add_argument("--frames", type=int, default=0, help="stop after N frames (0: all)")
    ap.add_argument("--out", default="tracks.txt")
    args = ap.parse_args()
    if args.source is None:
        from robopercept.pipelines.tracking import crossing_source  # the embedded sequence

        src = crossing_source(seed=0)
    else:
        src = open_source(args.source)
    detector = make_detector(args.detector)
    tracker = MultiObjectTracker(frame_rate=src.frame_rate)
    frames, tracks = [], []
    for fr in src:
        tr = tracker.update(detector.detect(fr.image), fr.image)
        frames.append(fr.index)
        tracks.append(tr)
        if args.frames and len(frames) >= args.frames:
            break
    write_mot(args.out, frames, tracks)
    result = MotTable.from_tracks(frames, tracks)
    print(f"{len(frames)} frames, {len(set(result.id.tolist()))} tracks -> {args.out}")
    if src.gt is not None:
        from robopercept.eval.mot import evaluate_mot

        m = evaluate_mot(src.gt, result, max(frames))
        print(
            f"MOTA {m['mota']:.3f}  IDF1 {m['idf1']:.3f}  HOTA {m['hota']:.3f}  ID switches {m['id_switches']}"
        )


if __name__ == "__main__":
    main()
