"""The review page screenshots of docs/outputs.md, taken in headless Chromium (Debian's
`chromium`, driven by Playwright) from a demo's page:

    fuzzyh-batch demo -o demo-out
    python docs/images/screenshots.py demo-out/report/index.html docs/images

writes review-page.png (the top of the page: run, recordings, timeline) and review-cards.png
(the first cards), reduced to 256 colours to stay small.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

from PIL import Image
from playwright.sync_api import sync_playwright

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip


def save(png: bytes, path: Path) -> None:
    Image.open(io.BytesIO(png)).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    print(f"{path}: {path.stat().st_size} bytes")


def main(page_path: str, out_dir: str) -> None:
    out = Path(out_dir)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=FLAGS)
        page = browser.new_page(viewport={"width": 1280, "height": 860})
        page.goto(Path(page_path).resolve().as_uri(), wait_until="load")
        page.wait_for_function("Array.from(document.querySelectorAll('[data-spec]')).every(el => el.querySelector('canvas'))")
        save(page.screenshot(), out / "review-page.png")
        cards = page.locator("article.card")
        first, second = cards.nth(0).bounding_box(), cards.nth(3).bounding_box()
        page.set_viewport_size({"width": 1280, "height": 2000})
        clip = {"x": first["x"] - 8, "y": first["y"] - 8, "width": 1280 - 2 * (first["x"] - 8),
                "height": second["y"] + second["height"] - first["y"] + 16}  # fmt: skip
        save(page.screenshot(clip=clip, full_page=True), out / "review-cards.png")
        browser.close()


if __name__ == "__main__":
    main(*sys.argv[1:3])
