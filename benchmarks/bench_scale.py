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

"""Image resolution benchmark: the stereo detect on scenes seen at other resolutions, working scale on/off.

    python benchmarks/bench_scale.py [--scenarios 1x 2x] [--factors 0.5 1 1.5 2 3] [--count 10] [--seed 0]
        [--cache DIR]

Each synthetic scene (``bench_stereo.get_scene``) is enlarged by each factor (``synth.enlarged_scene``: a camera
with that many times the pixels, the thread as many times as wide; the clicks keep their 20-70 px offsets) and
detected twice: with the default parameters (``working_scale``: a thread wider than ``scale.max_width_px`` is
detected in reduced copies) and with the working scale off (``scale.max_width_px`` = 1e4). Success as in
``bench_stereo.py`` with the pixel limit scaled by the factor (15 px at factor 1). Prints a Markdown table:
success %, mean / max length error (%), the working scales used, median total time (ms, one core).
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

from bench_stereo import SUCCESS_LENGTH, SUCCESS_PX, evaluate, get_scene  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import enlarged_scene  # noqa: E402

MODES = ("on", "off")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["1x", "2x"])
    ap.add_argument("--factors", nargs="+", type=float, default=[0.5, 1.0, 1.5, 2.0, 3.0])
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    base = load_params()
    params = {"on": base, "off": base.replace(scale__max_width_px=1e4)}
    rows = {}
    jobs = [(s, args.seed + i, f) for s in args.scenarios for i in range(args.count) for f in args.factors]
    for scen, seed, f in tqdm(jobs, desc="scenes", unit="scene"):
        scene = get_scene(scen, seed, args.cache)
        big = scene if f == 1.0 else enlarged_scene(scene, f)
        for mode in MODES:
            out = evaluate(big, params[mode])
            ok = bool(np.isfinite(out["tip"]) and out["tip"] <= SUCCESS_PX * f and out["grasp"] <= SUCCESS_PX * f
                      and out["len_pct"] <= SUCCESS_LENGTH * 100)
            rows.setdefault((scen, f, mode), []).append((ok, out["len_pct"], out.get("scale", 1),
                                                         out["timing"].get("total_s", np.nan),
                                                         big.truth["thread_width_px"]))
    print(f"\n## Resolution benchmark: {args.count} scenes per scenario, "
          f"seeds {args.seed}..{args.seed + args.count - 1}\n")
    print("| scenario | factor | thread width px | working scale | success % on / off | length error mean % on / off "
          "| length error max % on / off | total ms on / off |")
    print("|---|---|---|---|---|---|---|---|")
    for scen in args.scenarios:
        for f in args.factors:
            cells = []
            for metric in ("ok", "mean", "max", "ms"):
                vals = []
                for mode in MODES:
                    r = rows[(scen, f, mode)]
                    e = np.array([x[1] for x in r], float)
                    e = e[np.isfinite(e)]
                    if metric == "ok":
                        vals.append(f"{100.0 * np.mean([x[0] for x in r]):.0f}")
                    elif metric == "mean":
                        vals.append(f"{e.mean():.2f}" if len(e) else "-")
                    elif metric == "max":
                        vals.append(f"{e.max():.2f}" if len(e) else "-")
                    else:
                        t = np.array([x[3] for x in r], float)
                        vals.append(f"{1e3 * np.nanmedian(t):.0f}" if np.isfinite(t).any() else "-")
                cells.append(" / ".join(vals))
            scales = sorted({int(x[2]) for x in rows[(scen, f, "on")]})
            w = [x[4] for x in rows[(scen, f, "on")]]
            head = f"| {scen} | {f:g} | {min(w):.1f}-{max(w):.1f} | {', '.join(map(str, scales))} | "
            print(head + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
