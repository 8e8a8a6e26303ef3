#!/usr/bin/env python3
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

"""Clicks on no thread: how often the stereo detect returns something anyway (it should fail).

    python benchmarks/bench_false_clicks.py [--scenarios 1x cloth_25 tissue_40 dark strong] [--count 6]
        [--pairs 3] [--degradations none haze0.4] [--cache DIR]

On each scene (``bench_stereo.get_scene``, seeds 0..count-1), ``pairs`` random click pairs are drawn
(a tip click uniform over the image 50 px from its border, a grasp click within 80 px of it in u and
v), both at least 60 px from the true left centreline; the pair is run through ``detect`` on the
scene's images after each degradation (``bench_robustness.DEGRADATIONS``), with the default
parameters and with the haze repeat off (``binarize.haze_percentile: 0``). The same clicks are used
for every degradation (one random stream per degradation, seed 5). Prints a Markdown table of the
detections returned (every one is a false detection) and of the wall time of each ``detect`` call,
median and maximum: a stray click must fail fast, not stall the node.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_robustness import DEGRADATIONS  # noqa: E402
from bench_stereo import get_scene  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402


def off_thread_clicks(rng: np.random.Generator, centreline: np.ndarray, shape: tuple[int, int]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """A (tip, grasp) click pair both at least 60 px from ``centreline`` (N, 2)."""
    h, w = shape
    while True:
        tip = rng.uniform([50, 50], [w - 50, h - 50])
        grasp = tip + rng.uniform(-80, 80, 2)
        if min(np.min(np.linalg.norm(centreline - tip, axis=1)), np.min(np.linalg.norm(centreline - grasp,
                                                                                       axis=1))) > 60:
            return tip, grasp


def detects(left, right, calib, tip, grasp, params) -> tuple[bool, float]:
    """(whether ``detect`` returned a result, its wall time in seconds)."""
    t = time.perf_counter()
    try:
        detect(left, tip, grasp, params, right=right, calib=calib)
        return True, time.perf_counter() - t
    except SuturePerceptionError:
        return False, time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["1x", "cloth_25", "tissue_40", "dark", "strong"])
    ap.add_argument("--count", type=int, default=6)
    ap.add_argument("--pairs", type=int, default=3, help="click pairs per scene")
    ap.add_argument("--degradations", nargs="+", default=["none", "haze0.4"], choices=list(DEGRADATIONS))
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    params = load_params(None)
    settings = {"default": params, "no haze repeat": params.replace(binarize__haze_percentile=0.0)}
    jobs = [(s, i) for s in args.scenarios for i in range(args.count)]
    rows = []
    for deg in args.degradations:
        rng = np.random.default_rng(5)
        hits = dict.fromkeys(settings, 0)
        times: dict[str, list[float]] = {k: [] for k in settings}
        for scen, seed in tqdm(jobs, desc=deg, unit="scene"):
            scene = get_scene(scen, seed, args.cache)
            left, right = DEGRADATIONS[deg][1](scene.left, scene.right, seed)
            centreline = np.asarray(scene.truth["centreline_left"])
            for _ in range(args.pairs):
                tip, grasp = off_thread_clicks(rng, centreline, scene.left.shape[:2])
                for name, p in settings.items():
                    hit, seconds = detects(left, right, scene.calib, tip, grasp, p)
                    hits[name] += hit
                    times[name].append(seconds)
        rows.append((deg, hits, times))
    n = len(jobs) * args.pairs
    print(f"\n## Clicks on no thread: {n} click pairs per degradation ({', '.join(args.scenarios)}, "
          f"seeds 0..{args.count - 1}, {args.pairs} per scene)\n")
    print("| degradation | " + " | ".join(f"detections, {k} | time median / max (s)" for k in settings) + " |")
    print("|---|" + "---|---|" * len(settings))
    for deg, hits, times in rows:
        print(f"| {deg} ({DEGRADATIONS[deg][0]}) | " + " | ".join(
            f"{hits[k]} of {n} | {np.median(times[k]):.2f} / {max(times[k]):.2f}" for k in settings) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
