import base64

import numpy as np

from robopercept.viz import Report, new_figure, save_figure


def test_report_escapes_and_embeds(tmp_path):
    fig, ax = new_figure()
    ax.plot(np.arange(5), np.arange(5) ** 2)
    png = save_figure(fig, tmp_path / "fig.png")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and (tmp_path / "fig.png").read_bytes() == png
    r = Report("Run <1>", meta={"seed": 0})
    s = r.section("Metrics & more")
    s.table({"rms_px": 0.123456789, "views": 3, "name": "<script>"})
    s.figure(png, "a plot")
    s.status(False, "bad")
    out = r.write(tmp_path / "report.html")
    html = out.read_text()
    assert "Run &lt;1&gt;" in html and "&lt;script&gt;" in html and "<script>" not in html
    assert "0.123457" in html and "Metrics &amp; more" in html
    assert base64.b64encode(png).decode()[:40] in html
    # the figure is also a PNG file beside the page (DESIGN section 6: plots as PNG)
    assert (tmp_path / "plots" / "01_a_plot.png").read_bytes() == png
    r.write(tmp_path / "other" / "report.html", plots=False)
    assert not (tmp_path / "other" / "plots").exists()
