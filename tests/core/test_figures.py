"""The figure switch: inside ``figures_off`` nothing is rendered or written, outside as before,
and a sweep that keeps only metrics gives the same metrics as one that keeps its runs."""

from pathlib import Path

from robopercept.core.figures import figures_enabled, figures_off
from robopercept.viz.figures import new_figure, save_figure


def test_figures_off_renders_and_writes_nothing(tmp_path: Path) -> None:
    fig, ax = new_figure()
    ax.plot([0, 1], [1, 0])
    with figures_off():
        assert not figures_enabled()
        assert save_figure(fig, tmp_path / "a.png") == b""
    assert figures_enabled() and not (tmp_path / "a.png").exists()
    png = save_figure(fig, tmp_path / "b.png")
    assert png.startswith(b"\x89PNG") and (tmp_path / "b.png").read_bytes() == png


def test_a_sweep_without_its_runs_gives_the_same_metrics(tmp_path: Path) -> None:
    from robopercept.pipelines.sweep import run_sweep

    kw = {"pipeline": "slam", "seeds": "0-1", "scheduler": "serial", "steps": 40}
    kept = run_sweep(out=tmp_path / "kept", keep_runs=True, **kw).result
    thrown = run_sweep(out=tmp_path / "thrown", keep_runs=False, **kw).result
    assert not kept.failed() and len(kept.metrics) > 3
    for name in kept.metrics:
        assert kept.column(name).tolist() == thrown.column(name).tolist(), name
    assert any((tmp_path / "kept").rglob("*.png"))  # the kept runs have their plots
    assert (tmp_path / "thrown" / "report.html").is_file()  # the sweep's own report is drawn
