"""The layer contract of DESIGN.md section 1 (import-linter, run by `make lint`) holds, and it
fails on an upward import."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(src: Path, tmp: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    return subprocess.run(
        [str(LINT), "--config", str(ROOT / "pyproject.toml"), "--no-cache"],
        cwd=tmp,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_layers_are_kept_and_an_upward_import_breaks_them(tmp_path: Path) -> None:
    ok = _lint(ROOT / "src", tmp_path)
    assert ok.returncode == 0, ok.stdout[-2000:]
    assert "BROKEN" not in ok.stdout
    bad = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "robopercept", bad / "robopercept")
    with open(bad / "robopercept" / "filters" / "gaussian.py", "a") as fh:
        fh.write("\nfrom robopercept.slam import fastslam  # noqa: E402, F401  upward\n")
    broken = _lint(bad, tmp_path)
    assert broken.returncode != 0
    assert "robopercept.filters is not allowed to import robopercept.slam" in broken.stdout
