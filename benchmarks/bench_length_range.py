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

"""Whether the result's length uncertainty (``stereo/length_range.py``) covers the lengths that come out short.

    .venv/bin/python benchmarks/bench_length_range.py --count 20 --cache /tmp/thick2_cache [--seed 0]

``detect`` runs (IPdIC) on every cached scene as in ``bench_stereo.py``. Per scenario: the scenes, the median
and largest ``length_uncertainty`` (% of the length), how many say more than 5 %, the scenes whose length is
short by more than 5 % (a bench_stereo failure of the length) and how many of those the uncertainty covers
(published length plus uncertainty within 5 % of the truth), and the scenes that are right (within 5 %) though
their uncertainty says more than 5 % (the price of the honesty: the images cannot tell them from a dip).
``--per-scene`` prints every short scene's row.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import bench_stereo as bs  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.synth import grasp_truth  # noqa: E402


def scene_row(scene, params) -> tuple[float, float] | None:
    """(signed length error %, length uncertainty % of the length) of one scene, None without a result."""
    tr = scene.truth
    try:
        res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                     calib=scene.calib)
    except SuturePerceptionError:
        return None
    true_len = float(grasp_truth(tr)["length"])
    return (res.length - true_len) / true_len * 100.0, res.length_range.uncertainty_m / res.length * 100.0


def main(argv=None) -> int:
    from suture_perception.synth import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--params", help="parameter overrides (YAML)")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--per-scene", action="store_true")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    print("| scenario | scenes | uncertainty median % | max % | above 5 % | short > 5 % | covered | right, above 5 % |")
    print("|---|---|---|---|---|---|---|---|")
    total = np.zeros(5, int)
    rows = []
    for name in args.scenarios:
        got = []
        for seed in range(args.seed, args.seed + args.count):
            r = scene_row(bs.get_scene(name, seed, args.cache), params)
            if r is not None:
                got.append(r)
                rows.append((name, seed) + r)
        err, unc = (np.array([g[i] for g in got]) for i in (0, 1))
        short = err < -100.0 * bs.SUCCESS_LENGTH
        covered = short & (err + unc >= -100.0 * bs.SUCCESS_LENGTH)
        flagged_right = (np.abs(err) <= 100.0 * bs.SUCCESS_LENGTH) & (unc > 100.0 * bs.SUCCESS_LENGTH)
        counts = np.array([len(got), (unc > 5.0).sum(), short.sum(), covered.sum(), flagged_right.sum()])
        total += counts
        print(f"| {name} | {counts[0]} | {np.median(unc):.2f} | {unc.max():.2f} | {counts[1]} | {counts[2]} | "
              f"{counts[3]} | {counts[4]} |", flush=True)
    print(f"| all | {total[0]} | | | {total[1]} | {total[2]} | {total[3]} | {total[4]} |")
    if args.per_scene:
        print("\n| scenario | seed | length error % | uncertainty % |\n|---|---|---|---|")
        for name, seed, e, u in rows:
            if e < -100.0 * bs.SUCCESS_LENGTH:
                print(f"| {name} | {seed} | {e:+.2f} | {u:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
