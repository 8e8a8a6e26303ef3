# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The operator console end to end, for test_console_browser.py and benchmarks/bench_console.py.

``ConsoleRig``: ``suture_perception_node`` (``test_node_bag.NodeProcess``, with its client node
that records Paths and also the clicks), the console as its own process on a free port, a
looping ``suture-perception replay`` process of a bag of one synthetic scene and headless
Chromium (Debian's ``chromium`` + ``chromium-driver``, driven by Selenium; nothing is
downloaded) showing the page. The caller has called ``ros_env.apply()``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

CHROMEDRIVER = Path("/usr/bin/chromedriver")
CHROMIUM = Path("/usr/bin/chromium")
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "test"))

from waiting import DEADLINE_S  # noqa: E402  (the one deadline of every wait)

from suture_perception.tools.processes import stop_process  # noqa: E402


def browser_missing() -> str | None:
    """Why no browser test can run here, or None."""
    if not CHROMEDRIVER.exists() or not CHROMIUM.exists():
        return f"{CHROMIUM} / {CHROMEDRIVER} not installed (Debian packages chromium, chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (requirements.txt)"
    return None


def until(cond, what: str, timeout: float = DEADLINE_S, alive=lambda: None) -> None:
    """Wait for ``cond()`` (polled every 50 ms), at most ``timeout`` s; ``alive()`` may raise."""
    deadline = time.monotonic() + timeout
    while not cond():
        alive()
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)


def write_frames_bag(path: Path, scene, seconds: float, rate: float, t0: int) -> tuple[Path, list[int]]:
    """A bag of ``scene``'s pair repeated at ``rate`` for ``seconds``, without clicks."""
    from suture_perception.ros.bag_write import StereoFrame, write_stereo_bag

    period = int(round(1e9 / rate))
    stamps = [t0 + i * period for i in range(max(2, int(seconds * rate)))]
    frames = [StereoFrame(s, scene.left, scene.right, scene.calib.left, scene.calib.right) for s in stamps]
    return write_stereo_bag(path, frames, []), stamps


class ConsoleProcess:
    """``python -m suture_perception.ros.console`` on a free port; ``url`` once it serves."""

    def __init__(self, log_path: Path, env: dict, *params: str):
        self.log_path = log_path
        self.log = open(log_path, "w")
        args = [a for p in ("console.port:=0",) + params for a in ("-p", p)]
        self.proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.console", "--ros-args", *args],
                                     env=env, stdout=self.log, stderr=subprocess.STDOUT, cwd=REPO)
        self.url = ""
        until(self._serving, "the console's URL", DEADLINE_S, self.alive)

    def _serving(self) -> bool:
        found = re.search(r"serving (http://\S+)", self.log_path.read_text())
        self.url = found.group(1) if found else ""
        return bool(found)

    def alive(self) -> None:
        assert self.proc.poll() is None, f"console died:\n{self.log_path.read_text()[-3000:]}"

    def close(self) -> int | None:
        try:
            return stop_process(self.proc, timeout=15)
        finally:
            self.log.close()


def chrome(width: int = 1400, height: int = 900):
    """Headless Chromium through the system chromedriver."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}", "--disable-background-timer-throttling"):
        opts.add_argument(arg)
    opts.binary_location = str(CHROMIUM)
    return webdriver.Chrome(options=opts, service=Service(str(CHROMEDRIVER)))


class ConsoleRig:
    """Node + console + looping bag + browser on the page."""

    def __init__(self, tmp: Path, scene, rate: float = 15.0, seconds: float = 2.0, t0: int = 1_765_000_000 * 10**9,
                 node_params: tuple[str, ...] = ()):
        from geometry_msgs.msg import PointStamped
        from nav_msgs.msg import Path as PathMsg
        from test_node_bag import ENV, NodeProcess

        self.tmp, self.scene = tmp, scene
        self.bag, self.stamps = write_frames_bag(tmp / "console_bag", scene, seconds, rate, t0)
        self.node = self.console = self.driver = self._player = None
        try:
            self.node = NodeProcess(tmp, *node_params)
            # (arrival time.time(), message): the page's event times are on the same clock
            self.clicks: list[tuple[float, object]] = []
            self.paths: list[tuple[float, object]] = []
            with self.node.spinner.paused():
                self.node.client.create_subscription(
                    PointStamped, "/clicks", lambda m: self.clicks.append((time.time(), m)), 10)
                self.node.client.create_subscription(
                    PathMsg, "/suture_perception/thread_path", lambda m: self.paths.append((time.time(), m)), 10)
            self.console = ConsoleProcess(tmp / "console.log", ENV)
            # the player is a process of its own: in this one it would share the GIL with the
            # client's spinner and Selenium and fall behind the camera rate on a loaded machine
            self._player_log = open(tmp / "replay.log", "w")
            self._player = subprocess.Popen(
                [sys.executable, "-m", "suture_perception.tools.cli", "replay", str(self.bag), "--loop",
                 "--wait-for-subscribers", "1", "--wait-timeout", f"{DEADLINE_S:g}"],
                env=ENV, stdout=self._player_log, stderr=subprocess.STDOUT, cwd=REPO)
            self.driver = chrome()
            self.driver.get(self.console.url)
        except BaseException:
            self.close()
            raise

    def alive(self) -> None:
        self.console.alive()
        assert self.node.proc.poll() is None, f"node died:\n{self.node.log_path.read_text()[-3000:]}"

    def page(self, expr: str):
        """A JavaScript expression evaluated on the page (``S`` is the page's state)."""
        return self.driver.execute_script(f"const S = window.__console; return ({expr});")

    def text(self, element_id: str) -> str:
        return self.page(f"document.getElementById({element_id!r}).textContent")

    def wait_page(self, expr: str, what: str, timeout: float = DEADLINE_S) -> None:
        until(lambda: bool(self.page(expr)), what, timeout, self.alive)

    def click_pixel(self, u: float, v: float) -> tuple[float, float]:
        """Click the live view where the full-resolution left pixel ``(u, v)`` is shown; returns
        the size of one CSS pixel in image pixels (x, y)."""
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By

        canvas = self.driver.find_element(By.ID, "live")
        w, h = self.page("[document.getElementById('live').getBoundingClientRect().width, "
                         "document.getElementById('live').getBoundingClientRect().height]")
        full_w, full_h = self.page("[S.shown.width, S.shown.height]")
        left_w = w / 2 if self.page("S.shownLayout") == "pair" else w
        x, y = (u + 0.5) * left_w / full_w, (v + 0.5) * h / full_h
        ActionChains(self.driver).move_to_element_with_offset(canvas, round(x - w / 2), round(y - h / 2)) \
            .click().perform()
        return full_w / left_w, full_h / h

    def key(self, key: str) -> None:
        from selenium.webdriver.common.action_chains import ActionChains

        ActionChains(self.driver).send_keys(key).perform()

    def close(self) -> dict[str, int | None]:
        codes = {}
        if self.driver is not None:
            self.driver.quit()
        if self._player is not None:
            stop_process(self._player, timeout=15)
            self._player_log.close()
        if self.console is not None:
            codes["console"] = self.console.close()
        if self.node is not None:
            codes["node"] = self.node.close()
        shutil.rmtree(self.bag, ignore_errors=True)
        return codes


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
