"""The replay covers the whole probe: every case of the report's summary table (127, by area)
has a test named ``test_<area><NN>_...`` in this folder (issue 21's acceptance: re-running the
probe's reproductions gives OK or a documented degradation for every case)."""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path

import pytest
from tests.conftest import data_root

AREAS = {  # the report's area -> test prefix, and its number of cases
    "Calibration / images": ("cal", 18),
    "Video": ("vid", 3),
    "Output dir": ("out", 11),
    "MOT / track": ("mot", 24),
    "Drone": ("drn", 9),
    "Sim / YAML": ("sim", 10),
    "MRCLAM": ("mrc", 15),
    "Victoria Park": ("vp", 6),
    "Sim runs as input": ("run", 8),
    "Filters": ("fil", 14),
    "GP": ("gp", 5),
    "Camera": ("cam", 4),
}
CASE = re.compile(r"^def test_((?:[a-z]+\d\d_)+)", re.MULTILINE)


def _covered() -> dict[str, set[int]]:
    got: dict[str, set[int]] = defaultdict(set)
    for f in Path(__file__).parent.glob("test_probe_*.py"):
        for m in CASE.finditer(f.read_text()):
            for area, num in re.findall(r"([a-z]+)(\d\d)_", m.group(1)):
                got[area].add(int(num))
    return got


def test_every_case_of_the_report_is_replayed() -> None:
    got = _covered()
    for prefix, n in AREAS.values():
        assert got[prefix] == set(range(1, n + 1)), (prefix, sorted(got[prefix]))
    assert sum(n for _, n in AREAS.values()) == 127


def test_the_area_counts_match_the_report() -> None:
    report = data_root().parent / "reliability" / "bad-inputs-2026-12.md"
    if not report.is_file():
        pytest.skip(f"{report} not present")
    counts = {}
    for line in report.read_text().splitlines():
        if line.startswith("| ") and not line.startswith("| Area") and "→" in line:
            area, cases = line.strip("| ").split("|", 1)
            counts[area.strip()] = len(cases.strip(" |").split(" · "))
    assert counts == {a: n for a, (_, n) in AREAS.items()}
