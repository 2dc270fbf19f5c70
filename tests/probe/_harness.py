"""Helpers for replaying the December 2026 bad-input probe: run the CLI as a user would
(in-process, or in a subprocess where a crash, a signal or another uid is part of the case) and
check the verdicts the probe used: refused with one clear line, or a documented degradation."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

from robopercept.cli.main import main
from robopercept.errors import RoboperceptError


@dataclass
class Result:
    """One CLI run: exit code, stdout and stderr."""

    rc: int
    out: str
    err: str


def strict_json(path: Path) -> object:
    """Parse ``path`` as strict JSON (NaN / Infinity are errors, as DESIGN section 8 asks)."""

    def bad(token: str) -> object:
        raise AssertionError(f"{path}: non-strict JSON token {token}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=bad)


class Probe:
    """A case's workspace ``tmp`` with the probe's verdict checks."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp

    def path(self, name: str) -> Path:
        return self.tmp / name

    def run(self, *args: object) -> Result:
        """The CLI in-process; an exception other than exit codes is a defect (a traceback)."""
        o, e = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            try:
                rc = main([str(a) for a in args])
            except Exception as exc:  # the probe's "traceback" verdict
                raise AssertionError(
                    f"robopercept {' '.join(map(str, args))}: raised {type(exc).__name__}: {exc}"
                ) from exc
        return Result(rc, o.getvalue(), e.getvalue())

    def sub(
        self,
        *args: object,
        timeout: float = 120,
        preexec: Callable[[], None] | None = None,
        env: dict[str, str] | None = None,
    ) -> Result:
        """The CLI in a subprocess (a segfault is rc < 0; a hang is a timeout)."""
        cmd = [sys.executable, "-m", "robopercept.cli", *[os.fsdecode(a) for a in args]]
        p = subprocess.run(
            cmd,
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=preexec,
            env={**os.environ, **(env or {})},
            cwd=self.tmp,
        )
        return Result(p.returncode, p.stdout, p.stderr)

    def refused(self, *args: object, names: Iterable[str] = (), sub: bool = False) -> str:
        """The probe's OK: exit 2, one line on stderr naming the problem, no traceback, and no
        ``--out`` left behind. Returns the line."""
        out = _out_of(args)
        existed = out is not None and out.exists()
        r = self.sub(*args) if sub else self.run(*args)
        cmd = " ".join(map(str, args))
        assert r.rc == 2, f"robopercept {cmd}: exit {r.rc}, expected 2; stderr: {r.err[-800:]}"
        lines = [x for x in r.err.splitlines() if x.strip()]
        if lines and lines[0].startswith("Usage:"):  # click's usage error: the last line says it
            assert lines[-1].startswith("Error: "), f"{cmd}: {r.err[-800:]}"
            lines = lines[-1:]
        assert len(lines) == 1 and "Traceback" not in r.err, f"{cmd}: {r.err[-800:]}"
        for n in names:
            assert n.lower() in lines[0].lower(), f"{cmd}: {lines[0]!r} does not name {n!r}"
        if out is not None and not existed:
            assert not out.exists(), f"{cmd}: a refused run left {out}"
        return lines[0]

    def runs(self, *args: object, sub: bool = False) -> dict:
        """A run that must succeed; returns its strict ``metrics.json``."""
        r = self.sub(*args) if sub else self.run(*args)
        cmd = " ".join(map(str, args))
        assert r.rc == 0, f"robopercept {cmd}: exit {r.rc}; stderr: {r.err[-1500:]}"
        out = _out_of(args)
        assert out is not None, cmd
        m = strict_json(out / "metrics.json")
        assert isinstance(m, dict)
        return m


def _out_of(args: tuple[object, ...]) -> Path | None:
    a = [str(x) for x in args]
    return Path(a[a.index("--out") + 1]) if "--out" in a else None


def api_error(fn: Callable[[], object], *names: str) -> str:
    """The API's OK: a ``robopercept.errors`` exception whose message names ``names``."""
    with pytest.raises(RoboperceptError) as ei:
        fn()
    msg = str(ei.value)
    for n in names:
        assert n.lower() in msg.lower(), f"{msg!r} does not name {n!r}"
    return msg


def api_clean(fn: Callable[[], object]) -> object:
    """Either works or raises a ``robopercept.errors`` exception: nothing else may escape."""
    try:
        return fn()
    except RoboperceptError:
        return None


def copy_tree(src: Path, dst: Path) -> Path:
    """A writable copy of a read-only dataset folder."""
    shutil.copytree(src, dst)
    for p in dst.rglob("*"):
        os.chmod(p, 0o755 if p.is_dir() else 0o644)
    os.chmod(dst, 0o755)
    return dst
