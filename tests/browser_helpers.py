"""Headless Chromium for the report tests: a screenshot and the DOM of a page."""

from __future__ import annotations

import html
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

#: The summary box's background (#f2f6fa) in the reports' style sheet.
SUMMARY_BACKGROUND = np.array([0xF2, 0xF6, 0xFA]) / 255.0


def render(html_path: Path, work: Path) -> tuple[np.ndarray, str]:
    """The first 1280 x 800 screen of ``html_path`` (RGB pixels in 0..1) and its DOM text, unescaped.

    Skips the test where Chromium is not installed (CI installs it).
    """
    import matplotlib.image

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed here (CI installs it): the browser check did not run")
    shot = work / "shot.png"
    flags = [
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={work / 'profile'}", "--window-size=1280,800",
    ]  # fmt: skip
    done = subprocess.run(
        [browser, *flags, f"--screenshot={shot}", html_path.as_uri()], capture_output=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-500:]
    dom = subprocess.run(
        [browser, *flags, "--dump-dom", html_path.as_uri()], capture_output=True, timeout=120, text=True
    )
    return matplotlib.image.imread(shot)[:, :, :3], html.unescape(dom.stdout)


def summary_rows(pixels: np.ndarray) -> np.ndarray:
    """Rows of the screen where the summary box's background fills over 30 % of the width."""
    summary = np.all(np.abs(pixels - SUMMARY_BACKGROUND) < 0.01, axis=2)
    return np.flatnonzero(summary.mean(axis=1) > 0.3)


def overflow_at(html_path: Path, work: Path, *, width: int = 1400, height: int = 900) -> tuple[np.ndarray, int]:
    """A screenshot of ``html_path`` in a ``width`` x ``height`` window (RGB pixels in 0..1) and the page's
    scroll width [px] there, measured by Chromium (a copy of the page writes it into its DOM).

    Skips the test where Chromium is not installed (CI installs it).
    """
    import matplotlib.image

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed here (CI installs it): the browser check did not run")
    flags = [
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--hide-scrollbars", f"--user-data-dir={work / 'profile'}", f"--window-size={width},{height}",
    ]  # fmt: skip
    shot = work / "overflow.png"
    command = [browser, *flags, f"--screenshot={shot}", html_path.as_uri()]
    done = subprocess.run(command, capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr[-500:]
    probe = work / f"{html_path.stem}.probe.html"
    measure = (
        "<script>window.addEventListener('load', function () { var p = document.createElement('pre');"
        " p.id = 'scroll-width'; p.textContent = document.documentElement.scrollWidth;"
        " document.body.appendChild(p); });</script></body>"
    )
    probe.write_text(html_path.read_text(encoding="utf-8").replace("</body>", measure), encoding="utf-8")
    dom = subprocess.run([browser, *flags, "--dump-dom", probe.as_uri()], capture_output=True, timeout=120, text=True)
    assert dom.returncode == 0, dom.stderr[-500:]
    scroll = int(dom.stdout.split('<pre id="scroll-width">')[1].split("</pre>")[0])
    return matplotlib.image.imread(shot)[:, :, :3], scroll


#: Run in the page once laid out: the document's width against the window's, and every image's and table's
#: right edge (what overflows at this width), written into the DOM for --dump-dom to return.
_LAYOUT_SCRIPT = """<script>
window.addEventListener("load", () => {
  const boxes = [...document.querySelectorAll("img, table")].map(e => {
    const r = e.getBoundingClientRect();
    return {tag: e.tagName.toLowerCase(), left: r.left, right: r.right, top: r.top, bottom: r.bottom};
  });
  const out = document.createElement("pre");
  out.id = "lsss-layout";
  out.textContent = JSON.stringify({window: window.innerWidth, document: document.documentElement.scrollWidth,
                                    boxes: boxes});
  document.body.appendChild(out);
});
</script>"""


def layout(html_path: Path, work: Path, *, width: int = 1400) -> dict:
    """The page laid out by Chromium at ``width`` px: ``window`` and ``document`` widths [px] and the boxes of
    its images and tables (``left``, ``right``, ``top``, ``bottom``). Skips where Chromium is missing."""
    import json

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed here (CI installs it): the browser check did not run")
    page = work / f"layout-{html_path.name}"
    page.write_text(html_path.read_text(encoding="utf-8").replace("</body>", _LAYOUT_SCRIPT + "</body>"), "utf-8")
    flags = [
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--user-data-dir={work / 'profile'}", f"--window-size={width},900", "--virtual-time-budget=5000",
    ]  # fmt: skip
    dom = subprocess.run([browser, *flags, "--dump-dom", page.as_uri()], capture_output=True, timeout=120, text=True)
    text = html.unescape(dom.stdout)
    start = text.index('<pre id="lsss-layout">') + len('<pre id="lsss-layout">')
    return json.loads(text[start : text.index("</pre>", start)])


def overlaps(boxes: list[dict]) -> list[tuple[int, int]]:
    """Pairs of boxes (indices) that overlap by more than a pixel."""
    found = []
    for i, a in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            b = boxes[j]
            if min(a["right"], b["right"]) - max(a["left"], b["left"]) > 1 and (
                min(a["bottom"], b["bottom"]) - max(a["top"], b["top"]) > 1
            ):
                found.append((i, j))
    return found
