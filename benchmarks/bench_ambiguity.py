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

"""Why a synthetic scene fails: how well the published 3D curve explains both images, and the verdict.

    .venv/bin/python benchmarks/bench_ambiguity.py --cache /tmp/synth98_fresh far:38 cloth_15:27 ...
    .venv/bin/python benchmarks/bench_ambiguity.py --cache /tmp/thick2_cache --count 20 --scenarios far strong

For every scene (``scenario:seed``, or the ``--count`` seeds from ``--seed`` of ``--scenarios``) ``detect`` runs
as in ``bench_stereo.py`` (IPdIC). Printed per scene: the bench's success and signed length error, the 3D grasp
error (mm), whether the self-check passes (``ok``) and the checks it failed, and the distance (px, max and mean)
of the published 3D curve's projections to the true centrelines in the left and the right image, with its 3D
distance to the true centreline (mm, max). A curve far off in 3D that projects within a fraction of a pixel onto
the thread in both images is as consistent with the images as the truth: the stereo pair cannot tell them
apart (e.g. a lift of the thread where it runs along the epipolar lines). A row with ``ok`` and a 3D grasp
error over 2 mm is a silent wrong grasp (issue #16). ``--failing``: print only scenes that fail the bench's
success or have a 3D grasp error over 2 mm.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import bench_stereo as bs  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.synth import grasp_truth  # noqa: E402

WRONG_GRASP_MM = 2.0


def explained(scene, res) -> dict:
    """Distances of the result's 3D curve to the truth: its projections (px) and itself (mm)."""
    tr, calib = scene.truth, scene.calib
    k = int(grasp_truth(tr)["index"]) + 1
    pts = np.asarray(res.points, float)
    left = cKDTree(np.asarray(tr["centreline_left"], float)[:k]).query(calib.left.project(pts))[0]
    right = cKDTree(np.asarray(tr["centreline_right"], float)[:k]).query(calib.right.project(calib.to_right(pts)))[0]
    d3 = cKDTree(np.asarray(tr["centreline"], float)[:k]).query(pts)[0] * 1e3
    return {"left_max": left.max(), "left_mean": left.mean(), "right_max": right.max(), "right_mean": right.mean(),
            "mm_max": d3.max()}


def row(scenario: str, seed: int, cache: Path | None, params) -> tuple[str, bool]:
    """One scene's Markdown row and whether it fails the bench or grasps over 2 mm off."""
    scene = bs.get_scene(scenario, seed, cache)
    m = bs.evaluate(scene, params)
    if "error" in m:
        return f"| {scenario} | {seed} | no | - | - | - | {m['error']} | - | - | - |", True
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    e = explained(scene, res)
    ok = res.verdict is None or not res.verdict.failed
    failed = ", ".join(res.verdict.failed) if res.verdict is not None and res.verdict.failed else "-"
    text = (f"| {scenario} | {seed} | {'yes' if m['ok'] else 'no'} | {m['len_signed_pct']:+.2f} | "
            f"{m['grasp3d_mm']:.2f} | {'yes' if ok else 'no'} | {failed} | "
            f"{e['left_max']:.2f} / {e['left_mean']:.2f} | {e['right_max']:.2f} / {e['right_mean']:.2f} | "
            f"{e['mm_max']:.2f} |")
    return text, (not m["ok"]) or m["grasp3d_mm"] > WRONG_GRASP_MM


def scenes(args) -> list[tuple[str, int]]:
    """The ``scenario:seed`` items, then the ``--scenarios`` x seeds."""
    out = []
    for item in args.scenes:
        name, _, seed = item.rpartition(":")
        out.append((name, int(seed)))
    for name in args.scenarios or ():
        out += [(name, s) for s in range(args.seed, args.seed + args.count)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenes", nargs="*", help="scenario:seed")
    ap.add_argument("--scenarios", nargs="+")
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--params", help="parameter overrides (YAML)")
    ap.add_argument("--failing", action="store_true", help="only scenes failing the bench or > 2 mm off")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    print("| scenario | seed | success | length (%) | 3D grasp (mm) | ok | failed checks | left px max / mean "
          "| right px max / mean | 3D max (mm) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, seed in scenes(args):
        try:
            text, bad = row(name, seed, args.cache, params)
        except SuturePerceptionError as exc:
            text, bad = f"| {name} | {seed} | no | - | - | - | {exc} | - | - | - |", True
        if bad or not args.failing:
            print(text, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
