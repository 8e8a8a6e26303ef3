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

"""Rig size benchmark: the stereo detect on the same images seen by smaller and larger rigs.

    python benchmarks/bench_rig.py [--scenarios 1x 2x cloth_25 tissue_40] [--factors 0.1 0.25 0.5 1 2 4 8]
        [--count 5] [--seed 0] [--cache DIR] [--params P.yaml]

Each synthetic scene (``bench_stereo.get_scene``: baselines of 20-40 mm, working distances of
0.15-0.3 m) is seen by a rig ``factor`` times as large (``synth.scaled_world``: baseline, working
distance and thread scaled, images and intrinsics unchanged): a factor of 0.1 is a stereo endoscope
with a 2-4 mm baseline working 2-3 cm away, 8 a rig 1.2-2.4 m away. The pixels are the same at every
factor, so every difference comes from the depths alone (the working volume searched, the virtual
points). Success as in ``bench_stereo.py``. Prints a Markdown table: success %, right tip mean px,
length error mean / max %, median total time (ms, one core), failures.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_stereo import evaluate, finite_stat, get_scene  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import scaled_world  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["1x", "2x", "cloth_25", "tissue_40"])
    ap.add_argument("--factors", nargs="+", type=float, default=[0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0])
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    params = load_params(args.params)
    rows: dict[float, list] = {f: [] for f in args.factors}
    fails: dict[float, list] = {f: [] for f in args.factors}
    depths: dict[float, list] = {f: [] for f in args.factors}
    jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count)]
    for scen, seed in tqdm(jobs, desc="scenes", unit="scene"):
        scene = get_scene(scen, seed, args.cache)
        for f in args.factors:
            seen = scaled_world(scene, f)
            out = evaluate(seen, params)
            rows[f].append(out)
            depths[f].append(seen.truth["tip"][2])
            if not out["ok"]:
                fails[f].append(f"{scen} {seed}: {out.get('error', 'length error %.1f %%' % out['len_pct'])}")
    print(f"\n## Rig size: {', '.join(args.scenarios)}, seeds {args.seed}..{args.seed + args.count - 1} "
          f"({len(jobs)} scenes per factor)\n")
    print("| factor | tip depth m | success % | right tip mean px | length error mean % | length error max % "
          "| total ms (median) |")
    print("|---|---|---|---|---|---|---|")
    for f, res in rows.items():
        tip, length = [r["tip"] for r in res], [r["len_pct"] for r in res]
        ms = finite_stat([1e3 * r["timing"].get("total_s", np.nan) for r in res], np.median)
        print(f"| {f:g} | {min(depths[f]):.3f}-{max(depths[f]):.3f} | {100.0 * np.mean([r['ok'] for r in res]):.0f} "
              f"| {finite_stat(tip, np.mean)} | {finite_stat(length, np.mean)} | {finite_stat(length, np.max)} "
              f"| {ms} |")
    print("\nFailures:")
    for f, fl in fails.items():
        for x in fl:
            print(f"- factor {f:g}: {x}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
