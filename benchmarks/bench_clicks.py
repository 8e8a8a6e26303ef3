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

"""Click placement: clicks on or right next to the thread, as an operator may place them.

    python benchmarks/bench_clicks.py [--scenarios ...] [--count 5] [--seed 0] [--cache DIR]
        [--tip-offsets 0 5] [--grasp-offsets 0 1 2 3 5 10] [--params P.yaml]

The scenes' simulated operator clicks 20-70 px off the tip and 20-60 px beside the thread
(``synth``); this benchmark moves the clicks close instead: the tip click ``e`` px from the true
tip (``tip_left``) in a random direction, the grasp click ``d`` px across the thread from the
intended grasp sample (``grasp_index``; ``d = 0``: on the centreline, ``d`` about half the width:
on its edge), on each side in turn (one run per side). The grasp is scored against the point the click designates
(``synth.designated_grasp``), and every run through ``bench_stereo.evaluate`` (success: right tip
and grasp within 15 px, length within 5 %). The tip click's random direction depends on the
scene only, so every offset pair moves it the same way. Prints a Markdown table, a row per offset pair.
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
from suture_perception.synth import SCENARIOS, designated_grasp  # noqa: E402


def near_clicks(truth: dict, tip_offset: float, grasp_offset: float, side: float, rng_seed: int) -> dict:
    """``truth`` with clicks ``tip_offset`` px from the tip and ``grasp_offset`` px across the thread
    (to the left of it for ``side`` +1, to the right for -1) from the intended grasp sample, and the
    grasp those clicks designate."""
    a = np.random.default_rng(rng_seed).uniform(0.0, 2.0 * np.pi)
    uv = np.asarray(truth["centreline_left"], float)
    g = int(truth["grasp_index"])
    tangent = uv[min(g + 3, len(uv) - 1)] - uv[max(g - 3, 0)]
    tangent /= np.linalg.norm(tangent)
    tip = np.asarray(truth["tip_left"], float) + tip_offset * np.array([np.cos(a), np.sin(a)])
    grasp = uv[g] + side * grasp_offset * np.array([-tangent[1], tangent[0]])
    out = dict(truth, clicks={"tip": tip.tolist(), "grasp": grasp.tolist()})
    out.pop("grasp_designated", None)
    out["grasp_designated"] = designated_grasp(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=[s for s in SCENARIOS if s != "dyed"])
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--tip-offsets", nargs="+", type=float, default=[0.0, 10.0])
    ap.add_argument("--grasp-offsets", nargs="+", type=float, default=[0.0, 1.0, 2.0, 3.0, 5.0, 10.0])
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    args = ap.parse_args(argv)
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenarios {unknown}; known: {list(SCENARIOS)}")
    cv2.setNumThreads(1)
    params = load_params(args.params)
    pairs = [(e, d) for e in args.tip_offsets for d in args.grasp_offsets]
    runs = [(e, d, side) for e, d in pairs for side in ((1.0,) if d == 0 else (1.0, -1.0))]
    rows: dict[tuple[float, float], list] = {p: [] for p in pairs}
    failures: dict[tuple[float, float], list] = {p: [] for p in pairs}
    jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count)]
    for k, (scen, seed) in enumerate(tqdm(jobs, desc="scenes", unit="scene")):
        scene = get_scene(scen, seed, args.cache)
        for e, d, side in runs:
            res = evaluate(replace(scene, truth=near_clicks(scene.truth, e, d, side, 1000 + k)), params)
            rows[(e, d)].append(res)
            if not res["ok"]:
                why = res.get("error", "length error %.1f %%" % res["len_pct"])
                failures[(e, d)].append(f"{scen} {seed} (side {side:+.0f}): {why}")
    print(f"\n## Clicks on or next to the thread: {', '.join(args.scenarios)}, seeds {args.seed}.."
          f"{args.seed + args.count - 1} ({len(jobs)} scenes)\n")
    print("| tip click offset (px) | grasp click offset (px) | runs | success % | right tip mean px "
          "| right grasp mean px | length error mean % | failures (no detection) |")
    print("|---|---|---|---|---|---|---|---|")
    for (e, d), res in rows.items():
        def stat(key):
            return finite_stat([r[key] for r in res], np.mean)
        none = sum(not np.isfinite(r["tip"]) for r in res)
        print(f"| {e:g} | {d:g} | {len(res)} | {100.0 * np.mean([r['ok'] for r in res]):.0f} | {stat('tip')} "
              f"| {stat('grasp')} | {stat('len_pct')} | {none} |")
    print("\nFailures:")
    for (e, d), fl in failures.items():
        for f in fl:
            print(f"- tip {e:g} px, grasp {d:g} px: {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
