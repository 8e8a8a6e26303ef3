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

"""The operator console in a real browser: headless Chromium opens the page while a bag of a
synthetic scene replays into ``suture_perception_node``; the test clicks tip and grasp where
the page shows the scene's truth clicks and checks the published clicks (stamp and frame id
of a shown frame, full-resolution pixels) and the node's Path (length within 2 %, grasp
within 1 mm), then the page's result panel, its messages for bad input, the reset key and a second page.

Skipped only when Chromium cannot be installed here; under CI (``CI`` set) a missing
browser fails the test (``.ci/run`` installs it).
"""
from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from console_rig import ConsoleRig, browser_missing, until
from suture_perception.ros.conversions import stamp_to_ns
from suture_perception.synth import generate_scene, grasp_truth

MISSING = browser_missing()
if MISSING and os.environ.get("CI"):
    raise RuntimeError(f"CI must run the browser test: {MISSING}")
pytestmark = pytest.mark.skipif(MISSING is not None, reason=MISSING or "")

from test_node_bag import FRAME, SEED_STATIC, path_points, polyline_length  # noqa: E402

SCREENSHOT = os.environ.get("SUTURE_CONSOLE_SCREENSHOT")  # also save the screenshot there (docs/console.png)


def test_clicks_in_the_browser_give_the_path(tmp_path):
    scene = generate_scene("1x", SEED_STATIC)
    truth = scene.truth
    rig = ConsoleRig(tmp_path, scene, node_params=("node.pair_buffer_size:=30",))
    try:
        rig.wait_page("S.framesShown >= 3", "live frames on the page")
        rig.wait_page("document.getElementById('node').textContent.includes('waiting for the tip')",
                      "the node's state from /diagnostics")
        scale = rig.click_pixel(*truth["clicks"]["tip"])
        rig.wait_page("S.tip !== null", "the tip click acknowledged")
        assert "tip at" in rig.text("msg")
        rig.click_pixel(*truth["clicks"]["grasp"])
        until(lambda: rig.node.paths and len(rig.clicks) >= 2, "a Path", alive=rig.alive)

        # the clicks: full-resolution pixels within a CSS pixel of the truth, on a shown frame
        (_, tip), (_, grasp) = rig.clicks[:2]
        for msg, want in ((tip, truth["clicks"]["tip"]), (grasp, truth["clicks"]["grasp"])):
            assert msg.header.frame_id == FRAME
            assert stamp_to_ns(msg.header.stamp) in rig.stamps
            assert abs(msg.point.x - want[0]) <= scale[0] + 0.5 and abs(msg.point.y - want[1]) <= scale[1] + 0.5, \
                (msg.point.x, msg.point.y, want, scale)
        # the node's result, as test_node_bag checks it
        pts = path_points(rig.node.paths[0])
        designated = grasp_truth(truth)
        assert abs(polyline_length(pts) - designated["length"]) / designated["length"] < 0.02
        assert np.linalg.norm(pts[-1] - np.asarray(designated["point"])) < 1e-3

        # the page shows it: length, grasp, the debug overlay, the 3D view
        rig.wait_page("S.path !== null && S.debugSeq > 0 && document.getElementById('length').textContent !== '-'",
                      "the result on the page")
        shown_mm = float(rig.text("length").split()[0])
        assert abs(shown_mm / 1e3 - designated["length"]) / designated["length"] < 0.02
        # the node's ~/result (transient local): its verdict and confidence on the page
        # (the verdict reads 'ok' from the node's state alone until ~/result arrives: wait for the result's)
        rig.wait_page("document.getElementById('verdict').textContent.startsWith('ok: grasp published')",
                      "the verdict of ~/result")
        assert 0.0 <= float(rig.text("confidence")) <= 1.0
        shot = tmp_path / "console.png"
        rig.driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
        if SCREENSHOT:
            shutil.copy(shot, SCREENSHOT)

        # bad input: a double click is refused, Esc drops its lone tip, r resets the node
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By

        ActionChains(rig.driver).double_click(rig.driver.find_element(By.ID, "live")).perform()
        rig.wait_page("document.getElementById('msg').textContent.includes('double click')", "double click message")
        assert len(rig.clicks) == 2  # the first click of it is a held tip, nothing published
        rig.key("\ue00c")  # Esc
        rig.wait_page("document.getElementById('msg').textContent.includes('tip click dropped')", "Esc message")
        rig.key("p")  # left | right: a click on the right image is refused
        rig.wait_page("S.shownLayout === 'pair'", "the pair layout")
        rig.driver.execute_script("document.getElementById('live').dispatchEvent(new MouseEvent('click', {"
                                  "clientX: document.getElementById('live').getBoundingClientRect().right - 5,"
                                  "clientY: document.getElementById('live').getBoundingClientRect().top + 5}))")
        rig.wait_page("document.getElementById('msg').textContent.includes('right image')", "right-image message")
        rig.key("r")
        rig.wait_page("document.getElementById('msg').textContent"
                      ".includes('reset: clicks, tracking and image queues cleared')", "reset answer")
        assert len(rig.clicks) == 2
        # a second page at the same time: both stream
        first = rig.driver.current_window_handle
        rig.driver.switch_to.new_window("window")
        rig.driver.get(rig.console.url)
        rig.wait_page("S.framesShown >= 3", "frames on the second page")
        rig.driver.switch_to.window(first)
        shown = rig.page("S.framesShown")
        rig.wait_page(f"S.framesShown >= {shown + 3}", "frames on the first page with two open")
        assert not any("internal error" in m for m in rig.node.messages())
    finally:
        codes = rig.close()
    assert codes == {"console": 0, "node": 0}
