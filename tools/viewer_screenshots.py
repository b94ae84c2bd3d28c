"""The screenshots of docs/viewer.md: the Rerun web viewer on a recording, and the live page.

    python -m tools.viewer_screenshots               # writes docs/figures/viewer_rerun.png, viewer_live.png

Needs the extras ``viewer`` and ``test`` (selenium) and Debian's ``chromium`` and
``chromium-driver``. The recording is ``--policy trim_lqr --policy mpc --task push --first-episode E
--episodes 1 --rerun`` of test episode ``--episode`` E (3: the trim LQR falls, the planner
rides on); the web viewer (``unirider-view --web``, on 127.0.0.1) shows it in headless Chromium
as it opens: at the recording's end, each rider as it ended. The live page (``unirider-live
--policy trim_lqr``, on 127.0.0.1) is shot paused, 4 control steps into a 5 N·s push backward from
its episode's start. Both use software WebGL (SwiftShader): minutes on a busy 2-core machine,
the web viewer's first load above all.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from unirider.evaluation import cli
from unirider.viewer import live, view

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"


def browser(width: int, height: int):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.page_load_strategy = "none"  # the web viewer's bundle is large: poll instead
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", f"--window-size={width},{height}",
                "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars"):  # fmt: skip
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)


def shoot(driver, path: Path, settle: float, tries: int = 40) -> None:
    """A screenshot once the page has drawn for ``settle`` seconds (a busy renderer is retried)."""
    from selenium.common.exceptions import TimeoutException

    time.sleep(settle)
    for _ in range(tries):
        try:
            path.write_bytes(driver.get_screenshot_as_png())
            return
        except TimeoutException:
            time.sleep(3)
    raise TimeoutError(f"the browser never answered for {path}")


def rerun_shot(out: Path, episode: int, wait: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "rides.rrd"
        args = ["--policy", "trim_lqr", "--policy", "mpc", "--task", "push", "--first-episode", str(episode),
                "--episodes", "1", "--rerun", str(rrd), "--out", str(Path(tmp) / "out"), "--no-progress"]  # fmt: skip
        if cli.main(args) != 0:
            raise SystemExit("the evaluation failed")
        command = view.viewer_command(rrd, web=True, port=19876, web_port=19090)
        server = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        driver = browser(1600, 1000)
        try:
            for _ in range(120):  # the viewer's web server up
                try:
                    urllib.request.urlopen("http://127.0.0.1:19090", timeout=1).close()
                    break
                except OSError:
                    time.sleep(0.5)
            url = "http://127.0.0.1:19090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A19876%2Fproxy&renderer=webgl"
            driver.get(url)
            shoot(driver, out, wait)
        finally:
            driver.quit()
            server.terminate()
            server.wait(10)


def live_shot(out: Path, wait: float) -> None:
    from selenium.webdriver.common.by import By

    page, stop, thread = live.serve("trim_lqr", host="127.0.0.1", port=0)
    driver = browser(1280, 760)
    try:
        driver.get(page.url)
        time.sleep(wait)
        for close in driver.find_elements(
            By.CSS_SELECTOR, "button.mantine-Notification-closeButton, .mantine-CloseButton-root"
        ):
            close.click()  # the notice that WebGL runs in software

        def button(label: str) -> Any:
            return driver.find_element(By.XPATH, f"//button[normalize-space()='{label}']")

        button("Pause").click()
        button("Replay start").click()  # a start that has not ended
        time.sleep(1.0)
        button("Push").click()
        for _ in range(4):  # into the push, which lasts 10 steps: its arrow on the body
            button("Step").click()
        shoot(driver, out, 3.0)
    finally:
        driver.quit()
        stop.set()
        thread.join(5)
        page.stop()


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.viewer_screenshots", description=__doc__.split("\n\n")[0])
    ap.add_argument("--episode", type=int, default=3, help="the push task's test episode recorded (default 3)")
    ap.add_argument("--wait", type=float, default=150.0, help="seconds the web viewer is given to load")
    ap.add_argument("--only", choices=("rerun", "live"), help="one of the two screenshots")
    args = ap.parse_args(argv)
    if shutil.which("chromium") is None or shutil.which("chromedriver") is None:
        print("needs chromium and chromium-driver (apt-get install chromium chromium-driver)", file=sys.stderr)
        return 2
    FIGURES.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "live"):
        live_shot(FIGURES / "viewer_live.png", 30.0)
    if args.only in (None, "rerun"):
        rerun_shot(FIGURES / "viewer_rerun.png", args.episode, args.wait)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
