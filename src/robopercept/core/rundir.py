"""Run directories that cannot mix: a run is staged beside ``--out`` and swapped in whole.

A pipeline writes everything into a fresh staging directory next to ``out``; only when it
finishes is the staging directory renamed to ``out`` (the previous run, if any, is removed after
the swap). So an interrupted run leaves the previous run untouched, a re-run with fewer outputs
leaves no stale files, and two runs on one ``out`` are refused (a lock) instead of interleaving.
An existing ``out`` is replaced only if it is an earlier robopercept run (or empty): a folder
of the user's own files is never deleted, and an output directory may not contain an input.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from robopercept.core.errors import InvalidInputError

__all__ = ["MARKER", "check_out_dir", "is_run_directory", "run_directory"]

#: file that marks a directory as a complete robopercept run
MARKER = ".robopercept-run"


def is_run_directory(path: Path) -> bool:
    """True for a directory written by robopercept.

    It has the marker, or (runs before the marker existed) a ``metrics.json`` whose ``meta``
    names the command.
    """
    if (path / MARKER).is_file():
        return True
    try:
        meta = json.loads((path / "metrics.json").read_text(encoding="utf-8")).get("meta", {})
    except (OSError, ValueError, AttributeError):
        return False
    return isinstance(meta, dict) and "command" in meta


def _inside(child: Path, parent: Path) -> bool:
    c, p = os.path.realpath(child), os.path.realpath(parent)
    return c == p or c.startswith(p.rstrip(os.sep) + os.sep)


def check_out_dir(
    out: str | os.PathLike[str], inputs: Sequence[str | os.PathLike[str]] = ()
) -> Path:
    """Refuse an ``out`` that is a file, holds a user's files, contains or is an input, or lies inside an input folder.

    Returns the absolute ``out``; raises :class:`InvalidInputError` naming the problem.
    """
    p = Path(os.path.abspath(out))
    if p.exists() and not p.is_dir():
        raise InvalidInputError(f"--out {p}: exists and is not a directory")
    for q in p.parents:
        if q.exists() and not q.is_dir():
            raise InvalidInputError(f"--out {p}: {q} is a file, not a directory")
    for inp in inputs:
        if _inside(Path(inp), p):
            raise InvalidInputError(
                f"--out {p}: it contains the input {inp}; outputs would overwrite or mix with it, choose another --out"
            )
        if Path(inp).is_dir() and _inside(p, Path(inp)):  # the next run would read it back
            raise InvalidInputError(
                f"--out {p}: it is inside the input folder {inp}; a later run on that folder would mix outputs with inputs, choose another --out"
            )
    if p.is_dir() and any(p.iterdir()) and not is_run_directory(p):
        raise InvalidInputError(
            f"--out {p}: not empty and not a robopercept run directory; refusing to replace its files (choose another --out)"
        )
    return p


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT/SIGTERM (delivered on exit) so that a swap of directories is never cut."""
    import signal

    sigs = {signal.SIGINT, signal.SIGTERM}
    before = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


@contextlib.contextmanager
def run_directory(
    out: str | os.PathLike[str], inputs: Sequence[str | os.PathLike[str]] = ()
) -> Iterator[Path]:
    """Yield a staging directory for a run; on success it replaces ``out`` in one rename."""
    import fcntl

    target = check_out_dir(out, inputs)
    parent = target.parent
    # a stage of a staged run (the demo, a sweep): the outer run holds the lock
    nested = any(p.name.endswith(".partial") for p in target.parents)
    try:
        parent.mkdir(parents=True, exist_ok=True)
        lock = None if nested else open(parent / f".{target.name}.lock", "w")  # noqa: SIM115
    except OSError as exc:
        raise InvalidInputError(f"--out {target}: cannot write there ({exc.strerror})") from None
    try:
        try:
            if lock is not None:
                fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise InvalidInputError(
                    f"--out {target}: another robopercept run is writing it; wait for it or choose another --out"
                ) from None
            raise
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".partial", dir=parent))
        try:
            yield staging
            (staging / MARKER).write_text("complete\n", encoding="utf-8")
            # a Ctrl-C between the two renames would hide the old run, and one delivered when
            # the signals are released (before the old run is removed) would leave it behind
            with _signals_held():
                old = None
                if target.exists():
                    old = Path(
                        tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent)
                    )
                    os.rename(target, old / "run")
                os.rename(staging, target)
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    finally:
        # the (empty, hidden) lock file stays: unlinking it would let a run that opened it
        # before the unlink and one that creates it afresh both hold "the" lock
        if lock is not None:
            lock.close()
