"""report.html renders in a real headless browser (Debian's chromium) and every figure loads."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fipp_cli.pipeline import RunResult

CHECK = """<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  document.body.setAttribute("data-fipp-check", JSON.stringify({
    images: imgs.length, loaded: imgs.length - bad.length,
    bad: bad.map(function (i) { return i.alt; }),
    width: document.documentElement.scrollWidth, sections: document.querySelectorAll("section").length}));
});
</script>"""


def chromium() -> str:
    """The chromium binary; installed with apt-get when missing and running as root, else skip."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe:
        return exe
    if os.name != "posix" or os.geteuid() != 0 or not shutil.which("apt-get"):
        pytest.skip("chromium is not installed and cannot be installed here (needs root and apt-get): "
                    "apt-get install -y chromium")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    r = subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], env=env, capture_output=True, timeout=900)
    if r.returncode != 0:
        subprocess.run(["apt-get", "update", "-qq"], env=env, capture_output=True, timeout=600)
        r = subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], env=env, capture_output=True, timeout=900)
    exe = shutil.which("chromium")
    if r.returncode != 0 or not exe:
        pytest.skip(f"could not install chromium with apt-get: {r.stderr.decode(errors='replace')[-300:]}")
    return exe


def test_every_figure_loads_in_chromium(sample_run: RunResult, tmp_path: Path) -> None:
    exe = chromium()
    page = tmp_path / "report.html"
    html = sample_run.session.file("report.html").read_text()
    page.write_text(html.replace("</body>", CHECK + "</body>"))
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1366,900", "--virtual-time-budget=10000",
           "--dump-dom", page.as_uri()]
    r = subprocess.run(cmd, capture_output=True, timeout=180)
    assert r.returncode == 0, r.stderr.decode(errors="replace")[-2000:]
    dom = r.stdout.decode(errors="replace")
    m = re.search(r'data-fipp-check="([^"]*)"', dom)
    assert m, "the check script did not run: " + dom[:500]
    result = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    n_img = len(re.findall(r"<img\s", html))
    assert result["images"] == n_img >= 8
    assert result["loaded"] == result["images"], result["bad"]
    # summary, recording, people (tracks scored against the ground truth), flow, validation, planning, configuration
    assert result["sections"] == 7
    assert result["width"] <= 1366 + 20  # readable on a laptop screen: no page-wide horizontal scroll
