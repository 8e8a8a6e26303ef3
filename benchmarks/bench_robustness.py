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

"""Image degradation benchmark: the stereo detect on synthetic scenes after camera-like degradations.

    python benchmarks/bench_robustness.py [--scenarios 1x 2x cloth_25 tissue_40] [--count 5] [--seed 0]
        [--cache DIR] [--degradations none jpeg50 ...]

Each scene (``bench_stereo.get_scene``) is degraded in both images (``DEGRADATIONS``: JPEG compression, defocus
blur, a monochrome camera, haze - contrast compressed towards grey -, low light, gamma, the right camera exposed
darker than the left, sensor noise) and detected with the default parameters; success, errors and the rule as in
``bench_stereo.py`` (right tip and grasp within 15 px, length within 5 %). Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_stereo import evaluate, finite_stat, get_scene  # noqa: E402
from suture_perception.params import load_params  # noqa: E402


def _jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    return cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_COLOR)


def _noise(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0.0, sigma, img.shape), 0, 255).astype(np.uint8)


def _both(fn):
    return lambda left, right, seed: (fn(left), fn(right))


# name -> (description, (left, right, seed) -> (left, right))
DEGRADATIONS = {
    "none": ("the rendered pair", lambda left, r, s: (left, r)),
    "jpeg50": ("JPEG quality 50", _both(lambda x: _jpeg(x, 50))),
    "jpeg20": ("JPEG quality 20", _both(lambda x: _jpeg(x, 20))),
    "blur1.5": ("defocus: Gaussian blur, sigma 1.5 px", _both(lambda x: cv2.GaussianBlur(x, (0, 0), 1.5))),
    "mono": ("monochrome camera, luminance", _both(lambda x: cv2.cvtColor(x, cv2.COLOR_BGR2GRAY))),
    "haze0.6": ("haze: 0.6 I + 60", _both(lambda x: cv2.convertScaleAbs(x, alpha=0.6, beta=60))),
    "haze0.5": ("haze: 0.5 I + 75", _both(lambda x: cv2.convertScaleAbs(x, alpha=0.5, beta=75))),
    "haze0.4": ("haze: 0.4 I + 90", _both(lambda x: cv2.convertScaleAbs(x, alpha=0.4, beta=90))),
    "lowlight0.4": ("low light: 0.4 I", _both(lambda x: cv2.convertScaleAbs(x, alpha=0.4, beta=0))),
    "gamma2": ("gamma 2", _both(lambda x: np.clip(255.0 * (x / 255.0) ** 2.0, 0, 255).astype(np.uint8))),
    "right0.6": ("right camera exposed 0.6x", lambda left, r, s: (left, cv2.convertScaleAbs(r, alpha=0.6))),
    "noise12": ("Gaussian sensor noise, sigma 12", lambda left, r, s: (_noise(left, 12.0, s), _noise(r, 12.0, s + 1))),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["1x", "2x", "cloth_25", "tissue_40"])
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--degradations", nargs="+", default=list(DEGRADATIONS), choices=list(DEGRADATIONS))
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    params = load_params()
    rows: dict[str, list] = {d: [] for d in args.degradations}
    jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count)]
    for scen, seed in tqdm(jobs, desc="scenes", unit="scene"):
        scene = get_scene(scen, seed, args.cache)
        for name in args.degradations:
            left, right = DEGRADATIONS[name][1](scene.left, scene.right, 1000 * seed + 7)
            rows[name].append(evaluate(replace(scene, left=left, right=right), params))
    n = len(jobs)
    print(f"\n## Degraded images: {', '.join(args.scenarios)}, seeds {args.seed}..{args.seed + args.count - 1} "
          f"({n} scenes)\n")
    print("| degradation | success % | right tip mean px | right grasp mean px | length error mean % | "
          "length error max % | failures (no detection) |")
    print("|---|---|---|---|---|---|---|")
    for name, res in rows.items():
        def stat(key, fn):
            return finite_stat([r[key] for r in res], fn)
        fails = sum(not np.isfinite(r["tip"]) for r in res)
        print(f"| {name} ({DEGRADATIONS[name][0]}) | {100.0 * np.mean([r['ok'] for r in res]):.0f} | "
              f"{stat('tip', np.mean)} | {stat('grasp', np.mean)} | {stat('len_pct', np.mean)} | "
              f"{stat('len_pct', np.max)} | {fails} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
