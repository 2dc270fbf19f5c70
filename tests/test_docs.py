"""The docs site (`make docs`): built strictly (a warning fails it) from the docstrings, docs/ and
the figures of a demo run; every pipeline page shows its figures, every package has an API page,
Sphinx roles in docstrings become links, and a missing demo output is refused by name."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("docs_pages", ROOT / "docs" / "_hooks" / "pages.py")
_site_hooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_site_hooks)

pytestmark = pytest.mark.xdist_group("demo")  # reuses the demo run of tests/pipelines/test_demo.py


def _build(site_dir: Path, demo: Path | None) -> subprocess.CompletedProcess:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    env.pop("ROBOPERCEPT_DOCS_DEMO", None)
    if demo is not None:
        env["ROBOPERCEPT_DOCS_DEMO"] = str(demo)
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site_dir)]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


def test_site_builds_without_warnings_from_the_demo(demo_run, tmp_path: Path) -> None:
    site = tmp_path / "site"
    r = _build(site, demo_run.report_path.parent)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "WARNING" not in r.stderr, r.stderr[-3000:]
    for page, title, _cmd, runs in _site_hooks.PIPELINES:
        text = (site / "pipelines" / page / "index.html").read_text()
        assert title in text and f"robopercept {_cmd}" in text
        imgs = re.findall(r'<img alt="[^"]+" src="\.\./figures/([\w-]+)/(\w+\.png)"', text)
        assert {run for run, _ in imgs} == set(runs), (page, imgs)
        for run, png in imgs:  # the figure files are in the site, and are PNGs
            assert (site / "pipelines" / "figures" / run / png).read_bytes()[:4] == b"\x89PNG"
    for page, title, _cmd in _site_hooks.TOOLS:
        text = (site / "pipelines" / page / "index.html").read_text()
        assert title in text and f"robopercept {_cmd}" in text and "<table>" in text, page
    labels = (site / "pipelines" / "labels" / "index.html").read_text()
    assert "robopercept labels show" in labels  # a group's subcommands have their sections
    for pkg, mods in _site_hooks._packages():
        text = (site / "reference" / pkg / "index.html").read_text()
        for m in mods:  # every public module has its section (mkdocstrings anchors by path)
            assert f'id="{m}"' in text, (pkg, m)
    api = (site / "reference" / "pipelines" / "index.html").read_text()
    assert 'id="robopercept.pipelines.jenga_track.run_jenga_track"' in api
    assert ":func:<code>" not in api and 'href="../io/#robopercept.io.video.open_source"' in api
    examples = (site / "examples" / "index.html").read_text()
    for f in _site_hooks._examples():  # every script: a section and its collapsed source
        assert examples.count(f.name) >= 2, f.name
    assert examples.count("<details") == len(_site_hooks._examples())
    home = (site / "index.html").read_text()
    assert "make demo" in home and 'href="accuracy/"' in home
    assert (site / "accuracy" / "index.html").is_file() and (site / "search").is_dir()


def test_a_missing_demo_output_is_refused_by_name(tmp_path: Path) -> None:
    r = _build(tmp_path / "site", None)
    assert r.returncode != 0 and "ROBOPERCEPT_DOCS_DEMO" in r.stderr
    r = _build(tmp_path / "site", tmp_path / "nowhere")
    assert r.returncode != 0 and "nowhere is not a demo output" in r.stderr
    assert not (tmp_path / "site").exists()
