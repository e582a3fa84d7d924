"""The HTML report renders in a real browser: headless Chromium draws the Plotly plots offline."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from tests.tools.analyze_fixtures import analyze, sim_run, write_tlog

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--virtual-time-budget=20000")


@pytest.fixture(scope="session")
def chromium() -> str:
    """Path of the Chromium binary; the Debian package is installed when missing."""
    found = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists(
        "/usr/bin/chromium") else None)
    if found is None:
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        subprocess.run(["apt-get", "update", "-qq"], check=True, env=env, timeout=600)
        subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], check=True, env=env,
                       timeout=1200, stdout=subprocess.DEVNULL)
        found = shutil.which("chromium")
    assert found, "chromium is not installed"
    return found


def _browser(chromium: str, tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'profile'}",
                           *args], capture_output=True, text=True, timeout=180, check=False)


def test_report_plots_are_drawn_in_headless_chromium(chromium: str, tmp_path: Path) -> None:
    run = sim_run(tmp_path, seed=5)
    report = tmp_path / "report.html"
    proc = analyze(str(run["log"]), "--report", str(report))
    assert proc.returncode == 0, proc.stderr
    html = report.read_text()
    assert "<script src=" not in html  # self-contained: plotly.js is inlined, opens offline
    dom = _browser(chromium, tmp_path, "--dump-dom", report.as_uri()).stdout
    # Plotly's rendered SVG: one .main-svg per figure (trajectory, time panels, histogram)...
    assert len(re.findall(r'class="main-svg"', dom)) >= 3
    # ...and the traces drawn as SVG paths with real geometry (not just present in the source)
    lines = re.findall(r'class="js-line"[^>]*d="(M[^"]{200,})"', dom)
    lines += re.findall(r'd="(M[^"]{200,})"[^>]*class="js-line"', dom)
    assert len(lines) >= 6
    assert "FINAL_APPROACH" in dom and "phase timeline" in dom
    shot = tmp_path / "shot.png"
    _browser(chromium, tmp_path, "--window-size=1280,2400", f"--screenshot={shot}",
             report.as_uri())
    img = mpimg.imread(shot)[..., :3]
    coloured = np.mean(np.ptp(img, axis=2) > 0.15)  # saturated pixels: lines, bars, markers
    assert coloured > 0.01
    if os.environ.get("DOCKPILOT_SCREENSHOT"):
        shutil.copy(shot, os.environ["DOCKPILOT_SCREENSHOT"])


def test_report_of_a_tlog_renders(chromium: str, tmp_path: Path) -> None:
    tlog = write_tlog(tmp_path / "rover.tlog")
    report = tmp_path / "tlog.html"
    assert analyze(str(tlog), "--report", str(report)).returncode == 0
    dom = _browser(chromium, tmp_path, "--dump-dom", report.as_uri()).stdout
    assert len(re.findall(r'class="main-svg"', dom)) >= 2 and "GUIDED" in dom
