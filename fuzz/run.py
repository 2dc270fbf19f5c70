"""Coverage-guided fuzzing of one reader with atheris (libFuzzer).

    python fuzz/run.py TARGET [--seconds 600] [--out fuzz/out]

Seeds come from ``fuzz/targets.py``; the growing corpus lives in ``OUT/corpus/TARGET`` and
crash reproducers in ``OUT/crashes/TARGET`` (copy a reproducer to
``fuzz/crashes/TARGET/`` to keep it as a regression test). Prints one JSON line at the end:
executions, coverage (libFuzzer's ``cov``/``ft`` counters) and crashes.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _child(target: str, corpus: Path, crashes: Path, seconds: int) -> None:
    import atheris

    sys.path.insert(0, str(ROOT))
    with atheris.instrument_imports(include=["robopercept"]):
        import robopercept.camera.yaml_io
        import robopercept.eval.mot
        import robopercept.eval.relations
        import robopercept.io.carmen
        import robopercept.io.csvtable
        import robopercept.io.datasets.mit_push
        import robopercept.io.datasets.mrclam
        import robopercept.io.datasets.simulated
        import robopercept.io.datasets.victoria_park
        import robopercept.io.labels
        import robopercept.io.motchallenge
        import robopercept.io.posegraph
        import robopercept.io.relations
        import robopercept.io.tum
        import robopercept.io.video
        import robopercept.sensors.stream
        import robopercept.sim.world  # noqa: F401
    from fuzz.targets import TARGETS, run_one, sim_seeds

    t = TARGETS[target]
    # every input is written to files: on a disk that makes fuzzing I/O-bound (58-78 % CPU)
    shm = Path("/dev/shm")
    tmp = Path(os.environ.get("TMPDIR") or (shm if shm.is_dir() else "/tmp"))
    work = tmp / f"rp-fuzz-{target}-{os.getpid()}"
    seeds = t.seeds or (sim_seeds() if target == "sim_run" else [])
    corpus.mkdir(parents=True, exist_ok=True)
    for k, s in enumerate(seeds):
        p = corpus / f"seed-{k}"
        if not p.exists():
            p.write_bytes(s)

    def one(data: bytes) -> None:
        run_one(t, data, work)

    crashes.mkdir(parents=True, exist_ok=True)
    atheris.Setup(
        [
            sys.argv[0],
            str(corpus),
            f"-max_total_time={seconds}",
            f"-artifact_prefix={crashes}/",
            "-timeout=20",
            "-rss_limit_mb=4096",
            "-max_len=65536",
            "-print_final_stats=1",
        ],
        one,
    )
    atheris.Fuzz()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("target")
    ap.add_argument("--seconds", type=int, default=600)
    ap.add_argument("--out", type=Path, default=ROOT / "fuzz" / "out")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    corpus, crashes = a.out / "corpus" / a.target, a.out / "crashes" / a.target
    if a.child:
        _child(a.target, corpus, crashes, a.seconds)
        return 0
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, __file__, a.target, "--seconds", str(a.seconds), "--out", str(a.out)]
    import resource
    import time

    started = time.time()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([*cmd, "--child"], env=env, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    log = p.stdout + p.stderr
    (a.out / "logs").mkdir(parents=True, exist_ok=True)
    (a.out / "logs" / f"{a.target}.log").write_text(log)

    def stat(name: str) -> int:
        m = re.findall(rf"stat::{name}:\s+(\d+)", log)
        return int(m[-1]) if m else -1

    cov = re.findall(r"cov: (\d+) ft: (\d+)", log)
    # this run's artifacts only (earlier runs' stay in the folder until copied or removed)
    art = (
        sorted(f.name for f in crashes.glob("*") if f.stat().st_mtime >= started - 1)
        if crashes.exists()
        else []
    )
    found = [f for f in art if f.startswith(("crash-", "timeout-", "oom-", "leak-"))]
    slow = [f for f in art if f.startswith("slow-unit-")]
    print(
        json.dumps(
            {
                "target": a.target,
                "seconds": a.seconds,
                "cpu_s": round(cpu, 1),
                "executions": stat("number_of_executed_units"),
                "cov": int(cov[-1][0]) if cov else -1,
                "ft": int(cov[-1][1]) if cov else -1,
                "corpus": len(list(corpus.glob("*"))),
                "crashes": len(found),
                "slow_units": len(slow),
                "exit": p.returncode,
            }
        )
    )
    if found:
        tail = "\n".join(log.splitlines()[-40:])
        print(tail, file=sys.stderr)
    return 1 if found or p.returncode not in (0,) else 0


if __name__ == "__main__":
    sys.exit(main())
