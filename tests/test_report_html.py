"""``index.html`` of a report: every table and figure on one page, nothing from the network, and a real
browser (headless Chromium, the Debian ``chromium`` package) renders it.

The browser test skips when ``/usr/bin/chromium`` (or ``$CHROMIUM``) is absent, unless ``CI`` is set: CI
installs the package, so there a missing browser is a failure.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from morlbench.reports.build import build_report

from test_report import toy_store

REPS = 200
#: The flags of an isolated, offline headless Chromium.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)


class _Page(HTMLParser):
    """Collects what the tests check: table titles, image sources, links, and any script or style sheet."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[str] = []
        self.images: list[str] = []
        self.links: list[str] = []
        self.external: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table" and "report-table" in (a.get("class") or ""):
            self.tables.append(a.get("data-title") or "")
        if tag == "img":
            self.images.append(a.get("src") or "")
        if tag == "a" and a.get("href") and not a["href"].startswith("#"):
            self.links.append(a["href"])
        if tag in ("script", "link", "iframe", "object", "embed"):
            self.external.append(tag)


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = toy_store(tmp_path_factory.mktemp("store"))
    out = tmp_path_factory.mktemp("report")
    build_report(root, out, reps=REPS, seed=0)
    return out


def _readme_tables(out: Path) -> list[str]:
    readme = (out / "README.md").read_text()
    return re.findall(r"^### (.+)$", readme, flags=re.MULTILINE)


def test_index_lists_every_table_and_figure_and_needs_no_network(report):
    text = (report / "index.html").read_text()
    page = _parse(text)
    titles = _readme_tables(report)
    assert len(titles) >= 8 and sorted(page.tables) == sorted(titles)  # every README table, once
    pngs = sorted(p.relative_to(report).as_posix() for p in (report / "plots").glob("*.png"))
    assert sorted(page.images) == pngs and len(pngs) == 7
    for ref in page.images + page.links:
        assert not re.match(r"^[a-z]+:|^//", ref), ref  # relative: no scheme, no host
        assert (report / ref).is_file(), ref
    assert page.external == []  # no script, style sheet, frame or plugin to fetch
    assert "http://" not in text and "https://" not in text
    assert "index.html" in (report / "README.md").read_text()
    # The POI and aggregate tables carry their cells, not only their titles.
    assert "0.20 [" in text and "40.00 [" in text


def test_index_is_written_for_an_empty_store_too(tmp_path):
    (tmp_path / "empty").mkdir()
    build_report(tmp_path / "empty", tmp_path / "out", reps=REPS)
    text = (tmp_path / "out" / "index.html").read_text()
    assert "No complete runs were found" in text and _parse(text).tables == []


def _chromium() -> str | None:
    found = os.environ.get("CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    return found if Path(found).is_file() else None


def _run_chromium(binary: str, *args: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="morlbench-chromium-") as profile:
        return subprocess.run(
            [binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args],
            capture_output=True,
            text=True,
            timeout=180,
            env={**os.environ, "HOME": profile},
        )


def test_index_renders_in_headless_chromium(report, tmp_path):
    binary = _chromium()
    if binary is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but chromium is not installed (apt-get install -y chromium)")
        pytest.skip("chromium not installed (apt-get install -y chromium)")
    url = (report / "index.html").resolve().as_uri()
    dom = _run_chromium(binary, "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    rendered = _parse(dom.stdout)
    assert sorted(rendered.tables) == sorted(_readme_tables(report))
    assert len(rendered.images) == 7
    shot = tmp_path / "index.png"
    res = _run_chromium(binary, f"--screenshot={shot}", "--window-size=1280,2600", url)
    assert res.returncode == 0 and shot.is_file(), res.stderr[-2000:]
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB"), dtype=np.int16)
    assert pixels.shape[:2] == (2600, 1280)
    ink = np.any(pixels < 200, axis=2).mean()
    assert ink > 0.01, f"the screenshot is almost blank ({ink:.4f} of pixels inked)"
    # The first env's front plot shows capql in tab10 blue (31, 119, 180): the relative image loaded.
    blue = np.all(np.abs(pixels - np.array([31, 119, 180])) <= 12, axis=2).sum()
    assert blue > 200, f"no figure pixels in the screenshot ({blue} tab10-blue pixels)"
    keep = os.environ.get("MORLBENCH_KEEP_SCREENSHOT")
    if keep:
        shutil.copy(shot, keep)
