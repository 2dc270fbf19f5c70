"""MkDocs hooks that generate the site's pages from the code and from a demo run.

- ``index.md``: the README (its ``docs/`` links rewritten for the site);
- ``pipelines/<name>.md``: per command, its ``--help`` text and options (from the click
  command itself), the figures and the headline metrics of that pipeline's run in the demo
  output named by ``ROBOPERCEPT_DOCS_DEMO`` (``make docs`` runs the demo first);
- ``reference/<package>.md``: one API page per subpackage, every public module in it, rendered
  by mkdocstrings from the docstrings.

A missing or incomplete demo output is an error (the build is strict): a page without its
figures would be a page that says less than the report it documents.
"""

from __future__ import annotations

import ast
import html
import json
import os
import re
from pathlib import Path

import click
from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src" / "robopercept"

# page, title, CLI command, the demo's run directories shown on the page
PIPELINES: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    ("calibrate", "Camera calibration", "calibrate", ("calibration",)),
    ("sim", "Simulated datasets", "sim", ("sim",)),
    ("drone", "Drone vision: windows and people", "drone", ("drone",)),
    ("track", "Multi-object tracking", "track", ("track",)),
    ("range", "Range from a single panorama", "range", ("range",)),
    ("slam", "Landmark SLAM and localization", "slam", ("slam",)),
    ("force", "Force sensing", "force", ("force",)),
    ("map", "Laser mapping and SLAM", "map", ("map",)),
    ("localize", "Localization: laser MCL and visual SLAM", "localize", ("localize", "visual")),
    ("shop", "The grocery-shopper robot", "shop", ("shop",)),
    ("recognize", "Product recognition", "recognize", ("recognize",)),
    ("jenga", "Jenga tower and block tracking", "jenga", ("jenga", "jenga-track")),
)
# commands without a demo run: documented by their help text alone
TOOLS: tuple[tuple[str, str, str], ...] = (
    ("dataset", "Rendered COCO datasets", "dataset"),
    ("train", "Training the instance segmenter", "train"),
    ("convert", "Label conversion", "convert"),
    ("labels", "Looking at label files", "labels"),
    ("sweep", "Sweeps over seeds and datasets", "sweep"),
    ("models", "Bundled models", "models"),
    ("demo", "The demo", "demo"),
)
# metrics shown per pipeline page: at most this many, the run's own metrics.json order
MAX_METRICS = 24
# figures per demo run (the tracker's run has one per tracked frame)
MAX_FIGURES = 8


def _packages() -> list[tuple[str, list[str]]]:
    """``(package, [public module, ...])`` for every subpackage of robopercept, sorted."""
    out = []
    for pkg in sorted(p for p in SRC.iterdir() if (p / "__init__.py").exists()):
        mods = []
        for f in sorted(pkg.rglob("*.py")):
            rel = f.relative_to(SRC.parent).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            if any(p.startswith("_") for p in parts) or "recipes" in parts:
                continue
            mods.append(".".join(parts))
        out.append((pkg.name, mods))
    return out


def _examples() -> list[Path]:
    return sorted((ROOT / "examples").glob("*.py"))


def _examples_page() -> str:
    """Each script of ``examples/``: its docstring (usage lines as code) and its source."""
    body = [
        "# Examples",
        "",
        "Short scripts for common tasks, each on your own data or, with no argument, on embedded"
        " data (`tests/test_examples.py` runs every one, so they do not rot).",
        "",
    ]
    for f in _examples():
        src = f.read_text()
        doc = ast.get_docstring(ast.parse(src)) or ""
        if not doc:
            raise PluginError(f"docs: {f} has no module docstring")
        head, _, rest = doc.partition("\n")
        body += [f"## `{f.name}`", "", head, ""]
        for para in rest.strip().split("\n\n"):
            lines = para.splitlines()
            if lines and all(ln.startswith("    ") for ln in lines):
                body += ["```bash", *(ln[4:] for ln in lines), "```", ""]
            elif para.strip():
                body += [" ".join(ln.strip() for ln in lines), ""]
        body += [
            f'??? note "{f.name}"',
            "    ```python",
            *(f"    {ln}" for ln in src.splitlines()),
            "    ```",
            "",
        ]
    return "\n".join(body)


def on_config(config):  # mkdocs hook
    pipelines = [{title: f"pipelines/{page}.md"} for page, title, _, _ in PIPELINES]
    pipelines += [{title: f"pipelines/{page}.md"} for page, title, _ in TOOLS]
    reference = [{pkg: f"reference/{pkg}.md"} for pkg, _ in _packages()]
    config.nav = [
        {"Home": "index.md"},
        {"Pipelines": pipelines},
        {"Examples": "examples.md"},
        {"Conventions": "conventions.md"},
        {"Measured accuracy": "accuracy.md"},
        {"Bad input": "reliability.md"},
        {"API reference": reference},
    ]
    return config


def _command(name: str) -> click.Command:
    from robopercept.cli.main import cli

    cmd = cli.commands.get(name)
    if cmd is None:
        raise PluginError(f"docs: the CLI has no command {name!r} (have {sorted(cli.commands)})")
    return cmd


def _help_markdown(name: str, cmd: click.Command | None = None, level: int = 2) -> str:
    """The command's usage, help text and an option table, from click itself (a group: each
    subcommand in its own section)."""
    cmd = _command(name) if cmd is None else cmd
    ctx = click.Context(cmd, info_name=f"robopercept {name}")
    usage = " ".join(cmd.collect_usage_pieces(ctx))
    lines = [f"```text\nrobopercept {name} {usage}\n```", "", _escape(cmd.help or ""), ""]
    rows = []
    for p in cmd.get_params(ctx):
        rec = p.get_help_record(ctx)
        if rec is None or "--help" in p.opts:
            continue
        opt, text = rec
        cell = _escape(text).replace("|", r"\|")
        rows.append(f"| `{opt}` | {cell} |")
    if rows:
        lines += ["| option | meaning |", "| --- | --- |", *rows, ""]
    if isinstance(cmd, click.Group):
        for sub_name, sub in sorted(cmd.commands.items()):
            lines += [f"{'#' * level} `robopercept {name} {sub_name}`", ""]
            lines += [_help_markdown(f"{name} {sub_name}", sub, level + 1)]
    return "\n".join(lines)


def _escape(text: str) -> str:
    """Click help as Markdown: one paragraph per blank-line block, no stray HTML."""
    text = text.replace("\b\n", "").replace("<", "&lt;").replace(">", "&gt;")
    return re.sub(r"[ \t]*\n(?!\n)[ \t]*", " ", text.strip())


def _demo_dir() -> Path:
    raw = os.environ.get("ROBOPERCEPT_DOCS_DEMO")
    if not raw:
        raise PluginError(
            "docs: set ROBOPERCEPT_DOCS_DEMO to a `robopercept demo --out DIR` output "
            "(`make docs` does this)"
        )
    demo = Path(raw)
    if not (demo / "metrics.json").is_file():
        raise PluginError(
            f"docs: {demo} is not a demo output (no metrics.json); run `robopercept demo --out {demo}`"
        )
    return demo


def _metric_table(run_dir: Path) -> list[str]:
    f = run_dir / "metrics.json"
    if not f.is_file():
        raise PluginError(f"docs: {f} is missing (an incomplete demo run?)")
    m = json.loads(f.read_text())
    rows = [
        f"| `{k}` | {v:.4g} |" if isinstance(v, float) else f"| `{k}` | {v} |"
        for k, v in m.items()
        if isinstance(v, (int, float)) and not isinstance(v, bool)
    ][:MAX_METRICS]
    return ["| metric | value |", "| --- | --- |", *rows, ""] if rows else []


def _figures(run_dir: Path) -> list[tuple[Path, str]]:
    """The run's report figures (``plots/NN_*.png``) with their captions from ``report.html``
    (the figures' ``alt`` text, in page order), at most :data:`MAX_FIGURES`."""
    pngs = sorted(run_dir.glob("plots/[0-9][0-9]_*.png"))
    page = run_dir / "report.html"
    if not pngs or not page.is_file():
        raise PluginError(f"docs: the demo run {run_dir} has no report.html or plots/*.png")
    alts = [
        html.unescape(a)
        for a in re.findall(
            r'<img src="data:image/png;base64,[^"]*" alt="([^"]*)"', page.read_text()
        )
    ]
    if len(alts) != len(pngs):
        raise PluginError(f"docs: {page} has {len(alts)} figures but plots/ has {len(pngs)}")
    return [(p, a or p.stem[3:].replace("_", " ")) for p, a in zip(pngs, alts, strict=True)][
        :MAX_FIGURES
    ]


def _pipeline_page(config, files: Files, demo: Path, page: str, title: str, cmd: str, runs) -> str:
    body = [f"# {title}", "", _help_markdown(cmd)]
    for run in runs:
        run_dir = demo / run
        figures = _figures(run_dir)
        body += [
            f"## In the demo: `{run}`",
            "",
            f"Figures and headline metrics of the demo's `{run}` run (`robopercept demo`, seed 0;"
            " embedded data). The accuracy over seeds and real datasets is on the"
            " [measured accuracy](../accuracy.md) page.",
            "",
        ]
        body += _metric_table(run_dir)
        for png, caption in figures:
            uri = f"pipelines/figures/{run}/{png.name}"
            files.append(File.generated(config, uri, content=png.read_bytes()))
            body += [f"![{caption}](figures/{run}/{png.name})", f"*{caption}*", ""]
    return "\n".join(body)


def _readme() -> str:
    text = (ROOT / "README.md").read_text()
    # links into docs/ become site links; links to code stay plain text
    return re.sub(r"\]\(docs/([\w.-]+\.md)\)", r"](\1)", text)


# Sphinx roles in our docstrings (``:func:`~robopercept.io.video.open_source` ``) arrive in the
# rendered HTML as ":func:<code>...</code>"; they become mkdocs-autorefs cross-references
# (optional: a name the reference does not hold stays plain code, without a warning)
_ROLE = re.compile(r":(?:func|class|meth|mod|attr|data|exc|obj):<code>(~?)([\w.]+)</code>")


def _role(m: re.Match) -> str:
    short, ident = m.group(1), m.group(2)
    text = ident.rsplit(".", 1)[-1] if short else ident
    return f'<autoref identifier="{ident}" optional><code>{text}</code></autoref>'


def on_page_content(html_text: str, page, config, files) -> str:  # mkdocs hook
    return _ROLE.sub(_role, html_text)


def on_files(files: Files, config) -> Files:  # mkdocs hook
    demo = _demo_dir()
    files.append(File.generated(config, "index.md", content=_readme()))
    files.append(File.generated(config, "examples.md", content=_examples_page()))
    for page, title, cmd, runs in PIPELINES:
        text = _pipeline_page(config, files, demo, page, title, cmd, runs)
        files.append(File.generated(config, f"pipelines/{page}.md", content=text))
    for page, title, cmd in TOOLS:
        text = f"# {title}\n\n{_help_markdown(cmd)}"
        files.append(File.generated(config, f"pipelines/{page}.md", content=text))
    for pkg, mods in _packages():
        text = [f"# `robopercept.{pkg}`", ""]
        text += [f"::: {m}\n" for m in mods]
        files.append(File.generated(config, f"reference/{pkg}.md", content="\n".join(text)))
    return files
