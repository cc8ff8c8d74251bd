"""The demo's review page in a real browser: headless Chromium (Debian's ``chromium``) driven
by Playwright, opening index.html from the file system as a reviewer would."""

from __future__ import annotations

import csv
import importlib.util
import shutil
from pathlib import Path

import pytest

CHROMIUM = next((p for p in ("/usr/bin/chromium", shutil.which("chromium")) if p and Path(p).exists()), None)
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(
        CHROMIUM is None or importlib.util.find_spec("playwright") is None,
        reason="the browser test needs Debian's chromium (apt-get install chromium) and Playwright for Python "
        "(pip install playwright; never `playwright install`); CI installs both",
    ),
]


def tracks_in_tables(run_dir: Path) -> int:
    total = 0
    for path in run_dir.glob("*.tracks.csv"):
        with open(path, newline="") as f:
            total += sum(1 for _ in csv.DictReader(f))
    return total


def test_the_demo_page_loads_with_every_crop_and_a_card_per_track(demo_run, tmp_path):
    from playwright.sync_api import sync_playwright

    assert demo_run.exit_code == 0, demo_run.output
    page_path = demo_run.folder / "report" / "index.html"
    tracks = tracks_in_tables(demo_run.folder / "run")
    assert tracks > 0, "the demo run has no tracks table (the demo pipeline needs its tracker)"

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1300, "height": 1000})
            console, requests = [], []
            page.on("console", lambda m: console.append((m.type, m.text)))
            page.on("pageerror", lambda e: console.append(("pageerror", str(e))))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(page_path.as_uri(), wait_until="load")
            # every chart drawn (vega-embed puts a canvas into each chart's element)
            page.wait_for_function(
                "Array.from(document.querySelectorAll('[data-spec]')).every(el => el.querySelector('canvas'))", timeout=20_000
            )
            cards = page.locator("article.card").count()
            images = page.evaluate(
                "Array.from(document.querySelectorAll('article.card img')).map(i => [i.complete, i.naturalWidth])"
            )
            charts = page.locator("[data-spec]").count()
            page.screenshot(path=str(tmp_path / "review-page.png"))
            page.screenshot(path=str(tmp_path / "review-page-full.png"), full_page=True)
        finally:
            browser.close()

    problems = [(kind, text) for kind, text in console if kind in ("error", "warning", "pageerror")]
    assert not problems, problems
    assert all(u.startswith(("file:", "data:")) for u in requests), [u for u in requests if not u.startswith(("file:", "data:"))]
    assert cards == tracks
    assert len(images) >= 2 * cards and all(done and width > 0 for done, width in images), images
    assert charts >= 2  # the timeline and the distance chart of the recording
    assert (tmp_path / "review-page.png").stat().st_size > 10_000
