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

"""Benchmark of the 3D stage alone: calibration geometry and ``reconstruction.reconstruct``.

Key point pairs are taken from the *ground truth* of synthetic scenes (no image processing):
points of the true centreline between tip and grasp, spaced ``--spacing`` px along the left
image, projected into both images with the scene's calibration, plus Gaussian pixel noise
(``sigma`` in the right image, ``sigma / 2`` in the left). It measures what triangulation and
smoothing contribute to the length / shape error, separately from the matchers.

    .venv/bin/python benchmarks/bench_reconstruction.py --count 2 --noise 0 0.3 0.6

Prints Markdown tables: length error, mean distance of the 3D curve to the true centreline,
tip/grasp position error and the time per call, for ``smoothing`` = depth_spline and none;
plus triangulation / undistortion accuracy and speed on the scene rigs.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from suture_perception.params import load_params
from suture_perception.stereo.reconstruction import reconstruct
from suture_perception.synth import SCENARIOS, generate_scene

DEFAULT_SCENARIOS = ["1x", "2x", "tilted", "cloth_40", "circle_132", "heart_132", "crossing"]


def keypoints_from_truth(scene, spacing_px: float) -> tuple[np.ndarray, np.ndarray]:
    """True 3D centreline points tip..grasp, about ``spacing_px`` apart in the left image."""
    C = np.asarray(scene.truth["centreline"], dtype=float)[: int(scene.truth["grasp_index"]) + 1]
    ul, _ = scene.calib.project(C)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    n = max(2, int(round(s[-1] / spacing_px)) + 1)
    idx = np.unique(np.searchsorted(s, np.linspace(0.0, s[-1], n)).clip(0, len(C) - 1))
    idx[-1] = len(C) - 1
    return C[idx], C


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=DEFAULT_SCENARIOS, choices=sorted(SCENARIOS))
    ap.add_argument("--count", type=int, default=2, help="seeds per scenario")
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.3, 0.6], help="right pixel noise sigmas")
    ap.add_argument("--trials", type=int, default=10, help="noise draws per scene and sigma")
    ap.add_argument("--spacing", type=float, default=25.0, help="key point spacing in the left image (px)")
    args = ap.parse_args()

    base = load_params()
    modes = {m: base.replace(reconstruction__smoothing=m).reconstruction for m in ("depth_spline", "none")}
    rows: dict[tuple[str, float, str], list[tuple[float, ...]]] = {}
    geo: list[tuple[float, ...]] = []
    jobs = [(sc, seed) for sc in args.scenarios for seed in range(args.count)]
    skipped: list[str] = []
    for sc, seed in tqdm(jobs, desc="scenes", unit="scene"):
        try:
            scene = generate_scene(sc, seed)
        except Exception as exc:  # noqa: BLE001 - a generator failure is reported, not fatal
            skipped.append(f"{sc}/{seed}: {type(exc).__name__}: {exc}")
            continue
        cal = scene.calib
        X, C = keypoints_from_truth(scene, args.spacing)
        tree = cKDTree(C)
        L = float(scene.truth["length_tip_to_grasp"])
        ul, ur = cal.project(X)
        # geometry accuracy on the dense centreline
        cl, cr = cal.project(C)
        t0 = time.perf_counter()
        Xt, _ = cal.triangulate(cl, cr)
        t_tri = (time.perf_counter() - t0) / len(C)
        ideal = (C[:, :2] / C[:, 2:]) @ cal.left.K[:2, :2].T + cal.left.K[:2, 2]
        geo.append((np.abs(Xt - C).max(), np.abs(cal.left.undistort(cl) - ideal).max(), t_tri))
        rng = np.random.default_rng(seed)
        for sigma in args.noise:
            for _ in range(args.trials if sigma > 0 else 1):
                uln = ul + rng.normal(0.0, sigma / 2.0, ul.shape)
                urn = ur + rng.normal(0.0, sigma, ur.shape)
                for mode, p in modes.items():
                    t0 = time.perf_counter()
                    rec = reconstruct(cal, uln, urn, p)
                    dt = time.perf_counter() - t0
                    dist = tree.query(rec.points)[0].mean()
                    tip = np.linalg.norm(rec.points[0] - C[0])
                    grasp = np.linalg.norm(rec.points[-1] - C[-1])
                    rows.setdefault((sc, sigma, mode), []).append(
                        ((rec.length - L) / L * 100.0, (rec.length - L) * 1e3, dist * 1e3, tip * 1e3, grasp * 1e3,
                         dt * 1e3))

    print(f"\n### Reconstruction from true key points (spacing {args.spacing:g} px, {args.count} seeds x "
          f"{args.trials} noise draws)\n")
    print("| scenario | noise px | smoothing | length err % (mean +- sd) | mean abs length err mm | "
          "curve dist mm | tip err mm | grasp err mm | time ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for (sc, sigma, mode), r in rows.items():
        a = np.asarray(r)
        print(f"| {sc} | {sigma:g} | {mode} | {a[:, 0].mean():+.2f} +- {a[:, 0].std():.2f} | "
              f"{np.abs(a[:, 1]).mean():.2f} | {a[:, 2].mean():.3f} | {a[:, 3].mean():.3f} | {a[:, 4].mean():.3f} | "
              f"{np.median(a[:, 5]):.1f} |")
    if skipped:
        print("\nScenes that could not be generated: " + "; ".join(skipped))
    g = np.asarray(geo)
    print("\n### Calibration geometry on the scene rigs (exact projections of the dense centrelines)\n")
    print("| rigs | max triangulation error um | max undistortion error px | triangulation us/point |")
    print("|---|---|---|---|")
    print(f"| {len(g)} | {g[:, 0].max() * 1e6:.2e} | {g[:, 1].max():.2e} | {np.median(g[:, 2]) * 1e6:.1f} |")


if __name__ == "__main__":
    main()
