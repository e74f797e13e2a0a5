"""report.html and kinid view in a real browser: Debian's headless chromium through selenium.

Slow group. Skipped, with the reason, where chromium, its driver or selenium is missing
(``apt-get install chromium chromium-driver``; ``pip install -e ".[view]"``); no browser is
ever downloaded.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from kinid.cli.main import cli

from .conftest import REPO
from .test_view import EVIL, EVIL_MJCF

pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("no chromium/chromedriver (apt-get install chromium chromium-driver)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1200,900"):  # fmt: skip
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    yield driver
    driver.quit()


def _pixels(driver) -> np.ndarray:
    from PIL import Image

    canvas = driver.find_element("id", "kv-canvas")
    return np.asarray(Image.open(io.BytesIO(canvas.screenshot_as_png)).convert("RGB"), float)


def _check_page(driver, url: str, joints: list[str]) -> None:
    driver.get(url)
    for _ in range(100):
        if driver.execute_script("return !!(window.kinidView && window.kinidView.drawn)"):
            break
        time.sleep(0.1)
    errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    first = _pixels(driver)
    background = np.array([0.97, 0.97, 0.98]) * 255
    drawn = np.abs(first - background).sum(-1) > 30
    assert drawn.mean() > 0.002, "the 3D canvas is blank"
    frames = driver.execute_script("return window.kinidView.setFrame(1e9), window.kinidView.frame")
    time.sleep(0.3)
    if frames > 0:
        assert np.abs(_pixels(driver) - first).sum() > 0, "scrubbing did not move the model"
    text = driver.find_element("tag name", "body").text
    for joint in joints:
        assert joint in text


def _run(tmp, robot, data_args):
    out = tmp / "run"
    result = CliRunner().invoke(
        cli, ["identify", "--robot", str(robot), *data_args, "--out", str(out), "--quiet"]
    )
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("demo")
    return _run(tmp, REPO / "models" / "hand.urdf", ["--data", str(REPO / "models/hand_demo.npz"),
                                                      "--epochs", "5"])  # fmt: skip


@pytest.fixture(scope="module")
def calibration_run(tmp_path_factory):
    import kinid
    from kinid.recording.io import write_recording
    from kinid.tools.calibration_sim import simulate_calibration
    from kinid.tools.simulate import perturb

    tmp = tmp_path_factory.mktemp("cal")
    arm = REPO / "models" / "arm_6dof.urdf"
    recording, _ = simulate_calibration(perturb(kinid.load_robot(arm), 0.5, 2.0), "flange", 80)
    write_recording(recording, tmp / "cal.npz")
    return _run(tmp, arm, ["--data", str(tmp / "cal.npz"), "--refine-iterations", "20"])


@pytest.mark.parametrize("which", ["demo_run", "calibration_run"])
def test_report_html_opens_from_disk_and_draws(browser, which, request) -> None:
    import json

    run = request.getfixturevalue(which)
    joints = list(json.loads((run / "report.json").read_text())["joints"])
    _check_page(browser, (run / "report.html").as_uri(), joints)


@pytest.mark.parametrize("which", ["demo_run", "calibration_run"])
def test_the_live_view_draws(browser, which, request) -> None:
    import json

    run = request.getfixturevalue(which)
    joints = list(json.loads((run / "report.json").read_text())["joints"])
    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", str(run), "--no-open"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        url = line.split()[2]
        assert url.startswith("http://127.0.0.1:"), line
        _check_page(browser, url, joints)
    finally:
        process.terminate()
        process.wait(10)
        process.stdout.close()


def test_the_live_view_of_a_model_and_a_recording_draws_a_labelled_prediction(browser) -> None:
    import kinid

    model, data = REPO / "models" / "hand.urdf", REPO / "models" / "hand_demo.npz"
    process = subprocess.Popen(
        [sys.executable, "-m", "kinid", "view", str(model), "--data", str(data), "--no-open"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        url = process.stdout.readline().split()[2]
        _check_page(browser, url, list(kinid.load_robot(model).joint_names))
        text = browser.find_element("tag name", "body").text
        assert "no run: the prediction is kinid's initial guess" in text
        assert "initial guess's line (no run" in text  # the legend says what the lines are
    finally:
        process.terminate()
        process.wait(10)
        process.stdout.close()


def test_hostile_names_render_as_text(browser, tmp_path) -> None:
    from kinid.view.report import model_page

    path = tmp_path / "evil.xml"
    path.write_text(EVIL_MJCF)
    page = tmp_path / "evil.html"
    page.write_text(model_page(path), encoding="utf-8")
    browser.get(page.as_uri())
    time.sleep(0.5)
    assert browser.execute_script("return window.kinidView.drawn")  # no alert() stopped it
    assert not browser.find_elements("css selector", "img[src=x]")
    text = browser.find_element("tag name", "body").text
    assert "meshes not found" in text and EVIL in text  # the name shows, as text
    assert EVIL not in browser.page_source.split("kinid-scene")[0]
