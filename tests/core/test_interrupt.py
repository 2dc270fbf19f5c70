"""Ctrl-C at random points of a run, 20 times: ``--out`` is always either the previous complete
run, untouched, or the new complete run — never a mix, never missing, no staging left behind
(reliability D5/D6/D33, issue acceptance)."""

from __future__ import annotations

import hashlib
import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from robopercept.core.rundir import MARKER


def _fingerprint(d: Path) -> dict[str, str]:
    return {
        p.relative_to(d).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def _seeds(d: Path) -> tuple[int, int]:
    meta = json.loads((d / "meta.json").read_text())
    metrics = json.loads((d / "metrics.json").read_text())
    return int(meta["seed"]), int(metrics["meta"]["seed"])


def test_sigint_at_random_points_never_leaves_a_mixed_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "robopercept.cli", "sim", "--steps", "8", "--image-every", "0"]
    cmd += ["--no-pinhole", "--quiet", "--out", str(out)]
    t = time.perf_counter()
    subprocess.run([*cmd, "--seed", "0"], check=True, capture_output=True)
    full = time.perf_counter() - t
    prev, prev_seed = _fingerprint(out), 0
    names = set(prev)
    rng = random.Random(0)
    outcomes = {"old": 0, "new": 0}
    for k in range(1, 21):
        p = subprocess.Popen(
            [*cmd, "--seed", str(k)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        time.sleep(rng.uniform(0.1, 1.1 * full))
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=120)
        assert (out / MARKER).is_file(), k
        now = _fingerprint(out)
        seeds = _seeds(out)
        if seeds == (prev_seed, prev_seed):
            assert now == prev, f"interrupt {k}: the previous run was changed"
            outcomes["old"] += 1
        else:
            assert seeds == (k, k), f"interrupt {k}: files of different runs: seeds {seeds}"
            assert set(now) == names, f"interrupt {k}: {sorted(set(now) ^ names)}"
            prev, prev_seed = now, k
            outcomes["new"] += 1
        left = [q.name for q in tmp_path.iterdir() if q.name.endswith((".partial", ".old"))]
        assert not left, f"interrupt {k}: left behind {left}"
    print(outcomes)
    assert outcomes["old"] >= 3  # the interrupts did land inside runs
