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

"""Operator console benchmark: click-to-Path latency through the browser, and keeping up with
the camera.

    .venv/bin/python benchmarks/bench_console.py [--rate 15] [--clicks 5] [--watch 15]

Starts ``suture_perception_node`` and ``suture_perception_console`` as their own processes,
replays a bag of one 1536x1024 synthetic scene in a loop at ``--rate`` Hz and opens the page
in headless Chromium (test/helpers/console_rig.py, the browser test's rig). It measures

* frames shown by the page per second and the console process's CPU time per second of wall
  time, over ``--watch`` s of live view without clicks (one page open);
* ``--clicks`` times: reset (``r``), click the scene's truth tip and grasp on the page; the
  latency from the grasp click's browser event (``performance.timeOrigin + event.timeStamp``)
  to the Path's arrival here, and the node's own share: from the grasp PointStamped's arrival
  here to the Path's. Their difference is the console's overhead (page -> HTTP -> DDS).

Prints a Markdown table with the load average (the machine is shared: numbers are noisy).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import json
import urllib.request
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO), str(REPO / "test"), str(REPO / "test" / "helpers")]

from console_rig import ConsoleRig, browser_missing, cpu_seconds, until  # noqa: E402


def watch(rig: ConsoleRig, seconds: float) -> dict:
    """Frames shown per second and console CPU share over ``seconds`` of live view."""
    pid = rig.console.proc.pid
    shown0, cpu0, t0 = rig.page("S.framesShown"), cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    shown1, cpu1, t1 = rig.page("S.framesShown"), cpu_seconds(pid), time.monotonic()
    with urllib.request.urlopen(rig.console.url + "state") as r:
        camera = json.load(r)["camera"]
    node_hz = [kv.value for d in rig.node.diags[-3:] for st in d.status for kv in st.values
               if kv.key == "input_pair_rate_hz"]
    return {"shown_hz": (shown1 - shown0) / (t1 - t0), "cpu_share": (cpu1 - cpu0) / (t1 - t0),
            "camera_hz": camera.get("rate_hz", 0.0), "node_hz": float(node_hz[-1]) if node_hz else float("nan")}


def click_once(rig: ConsoleRig, truth: dict) -> tuple[float, float]:
    """Reset, click tip and grasp; (browser click -> Path, grasp message -> Path) in s."""
    rig.driver.execute_script("document.getElementById('msg').textContent = ''")
    rig.key("r")
    rig.wait_page("document.getElementById('msg').textContent.startsWith('reset')", "reset answer", 30.0)
    n_paths, n_clicks = len(rig.paths), len(rig.clicks)
    rig.click_pixel(*truth["clicks"]["tip"])
    rig.wait_page("S.tip !== null", "tip acknowledged", 30.0)
    rig.click_pixel(*truth["clicks"]["grasp"])
    until(lambda: len(rig.paths) > n_paths and len(rig.clicks) >= n_clicks + 2, "Path", 60.0, rig.alive)
    clicked = rig.page("S.lastClickEpochMs") / 1e3
    path_t, grasp_t = rig.paths[n_paths][0], rig.clicks[n_clicks + 1][0]
    return path_t - clicked, path_t - grasp_t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=15.0, help="camera pairs per second")
    ap.add_argument("--clicks", type=int, default=5, help="click pairs to time")
    ap.add_argument("--watch", type=float, default=15.0, help="s of live view for frame rate and CPU")
    ap.add_argument("--scenario", default="1x")
    ap.add_argument("--seed", type=int, default=2)
    args = ap.parse_args()
    missing = browser_missing()
    if missing:
        print(f"bench_console: {missing}", file=sys.stderr)
        return 2
    from suture_perception.synth import generate_scene

    scene = generate_scene(args.scenario, args.seed)
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_console_") as tmp:
        rig = ConsoleRig(Path(tmp), scene, rate=args.rate, node_params=("node.pair_buffer_size:=30",))
        try:
            rig.wait_page("S.framesShown >= 3", "live frames", 120.0)
            cpu_start = cpu_seconds(rig.console.proc.pid)
            t_start = time.monotonic()
            view = watch(rig, args.watch)
            lat = np.array([click_once(rig, scene.truth) for _ in range(args.clicks)])
            cpu_all = (cpu_seconds(rig.console.proc.pid) - cpu_start) / (time.monotonic() - t_start)
        finally:
            rig.close()
    load1 = os.getloadavg()
    browser, node = np.median(lat[:, 0]) * 1e3, np.median(lat[:, 1]) * 1e3
    print(f"\nbench_console: scene {args.scenario}/{args.seed} 1536x1024, camera {args.rate:g} Hz, "
          f"{args.clicks} click pairs, load average {load0[0]:.1f} -> {load1[0]:.1f} (2 cores)\n")
    print("| measure | value |\n|---|---|")
    print(f"| stereo pairs per second reaching the node (replay under this load) | {view['node_hz']:.1f} Hz |")
    print(f"| camera rate seen by the console | {view['camera_hz']:.1f} Hz |")
    print(f"| frames shown by the page (live view, {args.watch:g} s) | {view['shown_hz']:.1f} Hz |")
    print(f"| console CPU, live view | {100 * view['cpu_share']:.0f} % of one core |")
    print(f"| console CPU, whole run (view + clicks) | {100 * cpu_all:.0f} % of one core |")
    print(f"| browser click -> Path, median | {browser:.0f} ms |")
    print(f"| grasp click message -> Path (node), median | {node:.0f} ms |")
    print(f"| console overhead (difference of the medians) | {browser - node:.0f} ms |")
    print(f"| overhead per pair, median (min-max) | {np.median(lat[:, 0] - lat[:, 1]) * 1e3:.0f} ms "
          f"({(lat[:, 0] - lat[:, 1]).min() * 1e3:.0f}-{(lat[:, 0] - lat[:, 1]).max() * 1e3:.0f}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
