"""The campaign report: self-contained HTML, rendered in headless Chromium."""
import itertools
import re
import shutil
import subprocess

import numpy as np
import pytest

from mastsway.campaign.maps import FittedPoint, build_map, leave_one_out
from mastsway.campaign.report import (CampaignRow, Characteristics, FitTraces, ReportData, render_html,
                                      write_report)

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NAMES = ("kappa1", "kappa3", "c3")


def law(h, m):
    return {"kappa1": 4e9 * (1 + m / 4000), "kappa3": 8e9 * (7000 / h) ** 3, "c3": 1e11 * (7000 / h) ** 8}


def report_data() -> ReportData:
    configs = list(itertools.product((7000.0, 9500.0, 11000.0), (500.0, 1000.0)))
    pts = [FittedPoint(h, m, law(h, m)) for h, m in configs]
    maps = {f: build_map(pts, f, NAMES) for f in ("interpolation", "polynomial")}
    loo = {f: leave_one_out(pts, lambda r, f=f: build_map(r, f, NAMES), f) for f in maps}
    t = np.arange(0, 6, 1 / 60)
    traces = [FitTraces(f"h{h:g}_m{m:g}", f"h = {h / 1000:g} m, m = {m:g} kg", t,
                        {k: 20 * np.exp(-0.2 * t) * np.cos(7 * t) for k in ("mast_frame", "inner_guide")}, t,
                        {k: 20 * np.exp(-0.21 * t) * np.cos(7.1 * t) for k in ("mast_frame", "inner_guide")})
              for h, m in configs]
    chars = [Characteristics(f"h{h:g}_m{m:g}", h, m, "mast_frame", (1.3 - m / 5e3, 0.05, h / 500),
                             (1.3 - m / 5.2e3, 0.048, h / 510)) for h, m in configs]
    rows = [CampaignRow(f"h{h:g}_m{m:g}", h, m, {**law(h, m), "c1": 1.0},
                        {n: (v / 1.2, v * 1.2) for n, v in law(h, m).items()}, 12.5, 0.4) for h, m in configs]
    loo_sway = {"interpolation": {(h, m): 1.0 + h / 1e4 for h, m in configs},
                "polynomial": {**{(h, m): 0.5 + m / 1e4 for h, m in configs}, configs[0]: "no equilibrium"}}
    return ReportData("test campaign", rows, traces, maps, loo, chars, ["map LOO sway error: 1.0 mm"], loo_sway)


def test_report_is_self_contained(tmp_path):
    text = render_html(report_data())
    n_plots = 6 + 2 * len(NAMES) + 1
    assert len(re.findall(r'<img class="plot"[^>]*src="data:image/png;base64,', text)) == n_plots
    assert not re.search(r'(src|href)="(https?:)?//', text)      # nothing to fetch from the network
    assert "map LOO sway error: 1.0 mm" in text and "J [mm²]" in text
    assert text.count("<tr>") == 1 + 6 + 1 + 6 + 1 + 1 + 2      # campaign table, LOO sway table, LOO table


def test_report_says_which_map_predicts_the_sway_best():
    """The leave-one-out sway table: one row per configuration, a failed simulation marked (and
    left out of the mean), the mean per map, the lowest named."""
    data = report_data()
    text = render_html(data)
    table = text[text.index("Which map to trust"):text.index("</table>", text.index("Which map to trust"))]
    assert table.count("<tr>") == 1 + len(data.rows) + 1
    assert table.count(">failed</td>") == 1 and 'title="no equilibrium"' in table
    means = {f: np.mean([e for e in errs.values() if not isinstance(e, str)]) for f, errs in data.loo_sway.items()}
    foot = re.findall(r"<th>([0-9.]+)</th>", table.split('<th colspan="2">mean</th>')[1])
    assert [float(x) for x in foot] == pytest.approx(list(means.values()), rel=5e-3)   # 3 digits
    assert f"lowest on average: <b>{min(means, key=means.get)}</b>" in table


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_report_renders_in_headless_chromium(tmp_path):
    page = write_report(report_data(), tmp_path / "report.html")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'prof'}",
           "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000", "--dump-dom", page.as_uri()]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert run.returncode == 0, run.stderr[-2000:]
    n = run.stdout.count('class="plot"')
    assert n == 6 + 2 * len(NAMES) + 1
    assert f"images {n}/{n} rendered" in run.stdout
    assert 'data-errors="yes"' not in run.stdout
    console = [line for line in run.stderr.splitlines() if "CONSOLE" in line]
    assert not console, console


def test_report_figures_are_large_enough_to_read():
    """A fit figure of three markers is at least 800 px wide at the report's resolution."""
    import base64
    import io

    from PIL import Image

    from mastsway.campaign.report import fit_figure, png_base64

    t = np.linspace(0, 10, 601)
    sway = {m: np.sin(3 * t) for m in ("mast_frame", "middle_guide", "inner_guide")}
    png = png_base64(fit_figure(FitTraces("k", "title", t, sway, t, sway)))
    width, height = Image.open(io.BytesIO(base64.b64decode(png))).size
    assert width >= 800 and height >= 600
