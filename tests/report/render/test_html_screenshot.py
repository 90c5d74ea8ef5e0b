"""The self-contained HTML report, rendered by headless Chromium: the screenshot shows the
tables (header shading, text) and the inlined plots (matplotlib's line colours).

Needs `chromium` (Debian: `apt-get install -y chromium`); skipped without it, failed in CI."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from evo0_eval.report.render.html import render_html
from evo0_eval.report.render.plots import figures
from tests.conftest import requires
from tests.report.render.test_render import fixed_report

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
    None,
)
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
]


def _near(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 12) -> int:
    return int((np.abs(img[..., :3].astype(int) - rgb) <= tol).all(axis=-1).sum())


@pytest.mark.slow
@requires(CHROMIUM is not None, "chromium", "apt-get install chromium")
def test_screenshot_shows_tables_and_plots(tmp_path):
    from matplotlib.image import imread

    report = fixed_report({"pi0": "scripted:noisy"})
    html = tmp_path / "report.html"
    html.write_text(render_html(report, figures(report)))
    assert not re.search(r"""(src|href)=["']?(https?:|//)""", html.read_text())
    shot = tmp_path / "shot.png"
    res = subprocess.run(
        [
            CHROMIUM,
            *FLAGS,
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--screenshot={shot}",
            "--window-size=1400,6000",
            html.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert shot.is_file(), res.stderr[-2000:]
    img = (imread(shot) * 255).round().astype(np.uint8)
    assert img.shape[0] == 6000 and img.shape[1] == 1400
    header_shading = _near(img, (243, 243, 243), tol=2)  # th background of every table
    text = _near(img, (34, 34, 34), tol=40)
    blue, orange = _near(img, (31, 119, 180)), _near(img, (255, 127, 14))
    assert header_shading > 20_000, "no table headers rendered"
    assert text > 5_000, "no table text rendered"
    assert blue > 2_000 and orange > 2_000, "plots not rendered"
