"""The live page (issue 32, item 2): a rider of the Rust batch ridden in real time, pushed,
slowed, switched, paused, stepped and reset, first through ``unirider.viewer.session`` and
then as a person uses it: headless Chromium opens the page, presses its buttons, moves its
slider with the keyboard, reads the state the page shows, and takes a screenshot.

The browser test needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs
them) and skips, naming them, where they are absent. It binds 127.0.0.1 only."""

from __future__ import annotations

import math
import re
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("viser", reason="the extra viewer (viser) is not installed")

from unirider.evaluation.policies import Policy  # noqa: E402
from unirider.viewer import live  # noqa: E402
from unirider.viewer.session import LiveRider, RealTimeLoop  # noqa: E402

CHROMIUM = shutil.which("chromium")
#: Control steps the browser test takes by the Step button, with and without a push.
STEPS = 5
CHROMEDRIVER = shutil.which("chromedriver")


def ride(rider: LiveRider, steps: int) -> None:
    for _ in range(steps):
        rider.step()


def test_a_push_changes_the_ride_from_the_same_start():
    rider = LiveRider("lqr")
    ride(rider, 30)
    plain = rider.snapshot()
    rider.reset(replay=True)
    assert rider.snapshot().time == 0.0 and rider.episode == 0
    rider.push(5.0, "backward")
    ride(rider, 30)
    pushed = rider.snapshot()
    assert pushed.time == plain.time
    assert abs(pushed.theta_b - plain.theta_b) > 0.01, (plain, pushed)
    for bad in (-1.0, math.nan, 2000.0):
        with pytest.raises(ValueError):
            rider.push(bad)
    with pytest.raises(ValueError, match="forward or backward"):
        rider.push(5.0, "up")


def test_a_speed_change_moves_the_cores_reference_and_the_policy_switches_on_the_same_state():
    rider = LiveRider("lqr")
    ride(rider, 10)
    assert rider.snapshot().reference == pytest.approx(0.75)  # the start's grid speed (seed 0)
    rider.set_speed(1.2)
    assert rider.snapshot().reference == pytest.approx(1.2)
    with pytest.raises(ValueError, match="speed grid"):
        rider.set_speed(1.234)
    before = rider.batch.states()[0].copy()
    rider.switch("mpc")  # the planner: its own batch, the same rider
    assert rider.policy.name == "mpc" and rider.policy.controller == "mpc"
    np.testing.assert_array_equal(rider.batch.states()[0], before)
    assert rider.snapshot().time == pytest.approx(0.1) and rider.snapshot().reference == pytest.approx(1.2)
    ride(rider, 5)
    assert rider.snapshot().time == pytest.approx(0.15)
    rider.reset()
    assert rider.episode == 1 and rider.snapshot().time == 0.0 and len(rider.history) == 1


def test_the_loop_rides_in_real_time_and_says_when_a_policy_cannot():
    rider = LiveRider("lqr")
    loop = RealTimeLoop(rider, fps=50)
    stop = threading.Event()
    thread = threading.Thread(target=loop.run, args=(stop,))
    thread.start()
    time.sleep(0.8)
    stop.set()
    thread.join()
    assert 0.5 < rider.snapshot().time < 1.1 and not loop.behind
    # A policy that takes 25 ms to act at a 10 ms control period rides at 0.4× real time at most.
    slow = Policy("slow", "trim_lqr", lambda obs: (time.sleep(0.025), np.zeros((len(obs), 3)))[1])
    rider.switch(slow)
    loop.factor = 1.0
    stop.clear()
    thread = threading.Thread(target=loop.run, args=(stop,))
    thread.start()
    time.sleep(1.5)
    stop.set()
    thread.join()
    assert loop.behind and loop.factor < 0.5, loop.factor
    assert "slow cannot hold real time here" in live.state_text(rider, loop)
    loop.play(False)
    t = rider.snapshot().time
    loop.request_step()
    loop.frame()
    assert rider.snapshot().time == pytest.approx(t + 0.01) and "paused" in live.state_text(rider, loop)


# --- in the browser -----------------------------------------------------------------------


def _number(text: str, label: str) -> float:
    m = re.search(rf"{re.escape(label)} ([+-]?\d+(?:\.\d+)?)", text)
    assert m, f"no {label!r} in the page's state: {text!r}"
    return float(m.group(1))


@pytest.fixture
def browser():
    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip(
            "the browser test needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)"
        )
    webdriver = pytest.importorskip("selenium.webdriver", reason="the test extra's selenium is not installed")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,800",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run"):  # fmt: skip
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture
def page():
    page, stop, thread = live.serve("lqr", host="127.0.0.1", port=0, fps=20)
    try:
        yield page
    finally:
        stop.set()
        thread.join(5)
        page.stop()


def test_a_person_pushes_the_rider_changes_its_speed_and_resets_it(browser, page, tmp_path: Path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    assert page.server.get_host() == "127.0.0.1"
    browser.get(page.url)
    wait = WebDriverWait(browser, 60, poll_frequency=0.1)

    def state() -> str:
        return browser.find_element(By.XPATH, "//*[contains(., 'θ̇b') and not(.//*[contains(., 'θ̇b')])]/..").text

    def button(label: str):
        return wait.until(lambda d: d.find_element(By.XPATH, f"//button[normalize-space()='{label}']"))

    def shows(pattern: str) -> str:
        return wait.until(lambda d: (lambda text: text if re.search(pattern, text) else None)(state()))

    button("Pause").click()
    episode = int(_number(shows(r"paused"), "episode"))
    button("Replay start").click()
    shows(r"t = 0\.00 s")
    step = button("Step")
    for _ in range(STEPS):
        step.click()
    plain = shows(rf"t = 0\.{STEPS:02d} s")
    # The same start again, pushed (the page's 5 N·s, backward) before the first step.
    button("Replay start").click()
    shows(r"t = 0\.00 s")
    button("Push").click()
    step.click()
    assert _number(shows(r"t = 0\.01 s"), "push") == pytest.approx(-50.0)
    for _ in range(STEPS - 1):
        step.click()
    pushed = shows(rf"t = 0\.{STEPS:02d} s")
    assert abs(_number(pushed, "θ̇b") - _number(plain, "θ̇b")) > 0.1, (plain, pushed)

    # The reference speed: three steps of the slider (0.05 m/s each) by the keyboard.
    # Focused as the Tab key would (a click may land on the page's notice of software WebGL,
    # which overlays the controls on a slow machine); each key waits for the slider to move.
    thumb = browser.find_element(By.CSS_SELECTOR, "[role=slider]")
    browser.execute_script("arguments[0].focus()", thumb)
    wait.until(lambda d: d.switch_to.active_element == thumb)
    value = float(thumb.get_attribute("aria-valuenow"))
    assert _number(state(), "reference") == pytest.approx(value)
    for _ in range(3):
        if value >= 1.5:
            break
        thumb.send_keys(Keys.ARROW_RIGHT)
        value = round(value + 0.05, 6)
        wait.until(lambda d, v=value: float(thumb.get_attribute("aria-valuenow")) == pytest.approx(v))
    assert _number(shows(rf"reference {value:.3f}"), "reference") == pytest.approx(value)

    # Reset: the next start, at t = 0.
    button("Reset").click()
    assert "paused" in shows(rf"episode {episode + 1} · t = 0\.00 s")
    button("Play").click()
    shows(rf"episode {episode + 1} · t = (0\.[1-9]|[1-9])")

    shot = tmp_path / "live.png"
    assert browser.save_screenshot(str(shot))
    from PIL import Image

    image = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    scene = image[:, : image.shape[1] * 2 // 3]  # the scene, left of the controls
    drawn = (np.abs(scene - scene[-1, 0]).sum(axis=2) > 60).mean()
    leg = (np.abs(scene - [30, 140, 90]).sum(axis=2) < 120).sum()
    assert drawn > 0.005 and leg > 50, f"a blank scene: {drawn:.4f} of it drawn, {leg} pixels of the left leg"
