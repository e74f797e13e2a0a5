"""Regenerate ``docs/figures/view.png``: ``kinid view`` of the README's demo run, in a browser.

Runs the README's demo (``kinid identify --robot models/hand.urdf --data models/hand_demo.npz
--reg vae``) into a temporary folder unless ``--run`` names one, starts ``kinid view RUN
--no-open``, opens its URL in Debian's headless chromium through selenium (as
``tests/test_view_browser.py`` does; no browser is downloaded), goes to the middle of the
recording, magnifies the uncertainty 10 times and saves the viewer (3D scene, timeline,
layers, legend and angle plot) as a PNG of at most 256 colours, to keep it small.

    python scripts/view_screenshot.py [--run RUN_DIR] [--out docs/figures/view.png]
"""

from __future__ import annotations

import argparse
import io
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO = ["--robot", "models/hand.urdf", "--data", "models/hand_demo.npz", "--reg", "vae"]
VIEW = """
const unc = document.getElementById("kv-unc-scale");
unc.value = "10"; unc.dispatchEvent(new Event("change"));
const canvas = document.getElementById("kv-canvas");
canvas.dispatchEvent(new WheelEvent("wheel", {deltaY: -250, cancelable: true}));
window.kinidView.setFrame(250);
"""
"""The picture: the uncertainty magnified 10 times, zoomed in, 12.5 s into the recording."""


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        sys.exit("no chromium/chromedriver: apt-get install chromium chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1100,1300",
                "--hide-scrollbars"):  # fmt: skip
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(driver), options=options)


def screenshot(run: Path, out: Path) -> int:
    """Save the viewer of ``kinid view run`` as ``out``; returns its size in bytes."""
    from PIL import Image

    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", str(run), "--no-open"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO,
    )  # fmt: skip
    driver = _browser()
    try:
        url = process.stdout.readline().split()[2]
        driver.get(url)
        for _ in range(200):
            if driver.execute_script("return !!(window.kinidView && window.kinidView.drawn)"):
                break
            time.sleep(0.1)
        driver.execute_script(VIEW)
        time.sleep(0.5)
        png = driver.find_element("id", "kv-view").screenshot_as_png
    finally:
        driver.quit()
        process.terminate()
        process.wait(10)
        process.stdout.close()
    image = Image.open(io.BytesIO(png)).convert("RGB")
    image.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    return out.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run of the README's demo (default: make one)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "figures" / "view.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = args.run
        if run is None:
            run = Path(tmp) / "demo"
            command = [sys.executable, "-m", "kinid", "identify", *DEMO, "--out", str(run)]
            subprocess.run([*command, "--quiet"], check=True, cwd=REPO)
        size = screenshot(run.resolve(), args.out)
    print(f"wrote {args.out} ({size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
