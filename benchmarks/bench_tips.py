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

"""Which way the left tip is off: along the true thread beyond its end (a loose fibre taken for the thread) or
short of it, and across it; with the right tip's error.

    python benchmarks/bench_tips.py [--scenarios frayed_1x thick_frayed] [--count 20] [--seed 0] [--cache DIR]
        [--params P.yaml] [--per-scene]

For each synthetic scene (``bench_stereo.get_scene``) the stereo ``detect`` runs with the scene's clicks; the
published left tip's offset from the true left tip is split along the true centreline's direction at the tip
(from three true widths inside the thread to its end: positive = beyond the end) and across it (px). Prints per
scenario the mean signed and absolute along offset, the mean across offset, the share beyond 3 px along either
way, and the mean right tip error (px); ``--per-scene`` adds a row per scene.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_stereo import get_scene  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402


def tip_offsets(scene, res) -> tuple[float, float, float]:
    """(along, across, right tip error) px: the left tip's offset along the true thread's direction out of its
    end and across it, and the right tip's distance from the true right tip."""
    tr = scene.truth
    cl, tip = np.asarray(tr["centreline_left"], float), np.asarray(tr["tip_left"], float)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cl, axis=0), axis=1))])
    i0 = int(np.argmin(np.linalg.norm(cl - tip, axis=1)))
    inward = 1 if tr["grasp_index"] > i0 else -1
    k = int(np.argmin(np.abs(arc - (arc[i0] + inward * 3.0 * float(tr["thread_width_px"])))))
    axis = tip - cl[k]
    axis /= max(float(np.linalg.norm(axis)), 1e-12)
    e = np.asarray(res.left.keypoints[0], float) - tip
    right = float(np.linalg.norm(np.asarray(res.keypoints_right[0], float) - np.asarray(tr["tip_right"], float)))
    return float(e @ axis), float(e[1] * axis[0] - e[0] * axis[1]), right


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["frayed_1x", "thick_frayed"])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--params", default=None, help="parameter overrides (YAML)")
    ap.add_argument("--per-scene", action="store_true")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    rows, summary = [], []
    for name in args.scenarios:
        vals = []
        for seed in range(args.seed, args.seed + args.count):
            scene = get_scene(name, seed, args.cache)
            clicks = scene.truth["clicks"]
            try:
                res = detect(scene.left, clicks["tip"], clicks["grasp"], params, right=scene.right,
                             calib=scene.calib)
            except SuturePerceptionError as exc:
                rows.append(f"| {name} | {seed} | - | - | - | {exc} |")
                continue
            along, across, right = tip_offsets(scene, res)
            vals.append((along, across, right))
            rows.append(f"| {name} | {seed} | {along:+.2f} | {across:+.2f} | {right:.2f} | |")
        v = np.asarray(vals, float).reshape(-1, 3)
        summary.append(f"| {name} | {len(v)} | {v[:, 0].mean():+.2f} | {np.abs(v[:, 0]).mean():.2f} | "
                       f"{np.abs(v[:, 1]).mean():.2f} | {np.mean(v[:, 0] > 3.0) * 100:.0f} | "
                       f"{np.mean(v[:, 0] < -3.0) * 100:.0f} | {v[:, 2].mean():.2f} |")
    print(f"## Left tip offsets, seeds {args.seed}..{args.seed + args.count - 1}\n")
    print("| scenario | scenes | along mean (px) | along mean abs | across mean abs | beyond 3 px (%) | "
          "short 3 px (%) | right tip error mean |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(summary))
    if args.per_scene:
        print("\n| scenario | seed | along (px) | across (px) | right tip error (px) | error |")
        print("|---|---|---|---|---|---|")
        print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
