"""Every fuzz target on its seeds and on every kept crash reproducer (``fuzz/crashes/TARGET/``):
only robopercept errors may come out. The reproducers are inputs that crashed a reader before
it was fixed (found by ``make fuzz``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from fuzz.targets import TARGETS, run_one, sim_seeds

CRASHES = Path(__file__).resolve().parent.parent / "fuzz" / "crashes"


def _cases():
    for name, t in TARGETS.items():
        seeds = t.seeds if name != "sim_run" else None
        files = sorted((CRASHES / name).glob("*")) if (CRASHES / name).is_dir() else []
        yield pytest.param(name, seeds, files, id=name)


@pytest.mark.parametrize(("name", "seeds", "files"), list(_cases()))
def test_reader_survives_its_fuzz_inputs(name, seeds, files, tmp_path):
    t = TARGETS[name]
    inputs = [*(seeds if seeds is not None else sim_seeds()), *(f.read_bytes() for f in files)]
    assert inputs
    for k, data in enumerate(inputs):
        run_one(t, data, tmp_path / f"case{k}")


def test_the_seeds_are_valid_files(tmp_path):
    """A seed must load without error (else the fuzzer explores error paths only)."""
    for name, t in TARGETS.items():
        for k, data in enumerate(t.seeds if name != "sim_run" else sim_seeds()):
            d = tmp_path / f"{name}{k}"
            d.mkdir()
            t.base(d)
            fname = t.files[0] if len(t.files) == 1 else t.files[data[0] % len(t.files)]
            body = data if len(t.files) == 1 else data[1:]
            (d / fname).parent.mkdir(parents=True, exist_ok=True)
            (d / fname).write_bytes(body)
            t.read(d)
