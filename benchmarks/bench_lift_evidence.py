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

"""Per-stage values of synthetic scenes, and whether the right image can tell a depth error near the epipolar lines.

    python benchmarks/bench_lift_evidence.py strong/10 cloth_15/17 ... [--cache DIR] [--params P.yaml]
        [--overlays DIR]

For each scene (``scenario/seed``, ``bench_stereo.get_scene``): the detection's length and 3D grasp error, the
self-check's verdict, then a row per key point: its left offset from the true left centreline (px), its right
point's error along the epipolar direction and across it (px), the true right thread's angle to the epipolar
direction (deg), whether IPdIC interpolated its depth, and its depth error (mm).

The evidence: the published 3D curve's points and the true centreline's points on the same left viewing rays
(the curve's left projections within 2 px of the true left centreline) both project into the right image; a
depth error there is visible only as far as it moves the projection off the true right thread. ``across at
published`` is the distance (px) of the published curve's right projection from the true right centreline,
``across at true`` that of the true depth on the same ray (what the left sample's own error leaves); where the
two differ by less than the right thread's centring noise (``reconstruction.disparity_noise_px``), no image
evidence fixes that depth. Printed per stretch: the depth error (mm), both distances (px) and the angle.
``--overlays``: a crop of both images per scene with the true centrelines (green) and the key points (red).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_stereo import get_scene  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import grasp_truth  # noqa: E402


def epipolar_directions(calib, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right pixels of the 3D points ``X`` (left frame) and the unit direction their image moves with depth."""
    q = calib.right.project(calib.to_right(X))
    d = calib.right.project(calib.to_right(X * 1.001)) - q
    return q, d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def angles_deg(right_centre: np.ndarray, idx: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Angle (deg) between the true right thread at ``idx`` and the epipolar directions ``J``."""
    tan = np.gradient(right_centre, axis=0)[idx]
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    return np.degrees(np.arcsin(np.clip(np.abs(tan[:, 0] * J[:, 1] - tan[:, 1] * J[:, 0]), 0.0, 1.0)))


def keypoint_rows(scene, res) -> list[str]:
    """A Markdown row per key point (module docstring)."""
    tr, calib = scene.truth, scene.calib
    cl, cr, c3 = (np.asarray(tr[k], float) for k in ("centreline_left", "centreline_right", "centreline"))
    kl, kr = np.asarray(res.left.keypoints, float), np.asarray(res.keypoints_right, float)
    dl, idx = cKDTree(cl).query(kl)
    q, J = epipolar_directions(calib, c3[idx])
    ang = angles_deg(cr, idx, J)
    filled = np.zeros(len(kl), bool) if res.depth_filled is None else np.asarray(res.depth_filled, bool)
    z = calib.triangulate(kl, kr)[0][:, 2]
    rows = []
    for i in range(len(kl)):
        e = kr[i] - cr[idx[i]]
        across = abs(e[0] * J[i, 1] - e[1] * J[i, 0])
        mark = "yes" if filled[i] else ""
        rows.append(f"| {i} | {dl[i]:.2f} | {e @ J[i]:+.2f} | {across:.2f} | {ang[i]:.1f} | {mark} "
                    f"| {(z[i] - c3[idx[i], 2]) * 1e3:+.2f} |")
    return rows


def evidence_rows(scene, res, step: int = 3) -> list[str]:
    """Rows of the published curve's depth error and its right-image evidence (module docstring)."""
    tr, calib = scene.truth, scene.calib
    cl, cr, c3 = (np.asarray(tr[k], float) for k in ("centreline_left", "centreline_right", "centreline"))
    pts = np.asarray(res.points, float)
    ql = calib.left.project(pts)
    dl, idx = cKDTree(cl).query(ql)
    on = dl <= 2.0
    rays = pts / pts[:, 2:3]
    true_pts = rays * c3[idx, 2:3]  # the true depth on the published point's own left ray
    q_pub, J = epipolar_directions(calib, pts)
    q_true = calib.right.project(calib.to_right(true_pts))
    right_tree = cKDTree(cr)
    a_pub, a_true = right_tree.query(q_pub)[0], right_tree.query(q_true)[0]
    ang = angles_deg(cr, idx, J)
    rows = []
    for i in np.flatnonzero(on)[::step]:
        rows.append(f"| {i} | {(pts[i, 2] - c3[idx[i], 2]) * 1e3:+.2f} | {a_pub[i]:.2f} | {a_true[i]:.2f} "
                    f"| {a_pub[i] - a_true[i]:+.2f} | {ang[i]:.1f} |")
    return rows


def overlay(scene, res, path: Path, zoom: int = 5) -> None:
    """Both images cropped round the true thread up to the grasp, the true centrelines and the key points."""
    tr = scene.truth
    g = int(grasp_truth(tr)["index"]) + 1
    crops = []
    for img, centre, kp in ((scene.left, tr["centreline_left"], res.left.keypoints),
                            (scene.right, tr["centreline_right"], res.keypoints_right)):
        c = np.asarray(centre, float)[:g]
        lo = np.maximum(np.floor(c.min(axis=0) - 15).astype(int), 0)
        hi = np.ceil(c.max(axis=0) + 15).astype(int)
        crop = img[lo[1]:hi[1], lo[0]:hi[0]]
        crop = cv2.cvtColor(crop, cv2.COLOR_GRAY2BGR) if crop.ndim == 2 else crop.copy()
        crop = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)
        cv2.polylines(crop, [np.round((c - lo + 0.5) * zoom).astype(np.int32)], False, (0, 255, 0), 1)
        for p in np.asarray(kp, float):
            if np.all(np.isfinite(p)):
                cv2.circle(crop, tuple(int(v) for v in np.round((p - lo + 0.5) * zoom)), 3, (0, 0, 255), -1)
        crops.append(crop)
    h = max(c.shape[0] for c in crops)
    crops = [cv2.copyMakeBorder(c, 0, h - c.shape[0], 0, 8, cv2.BORDER_CONSTANT) for c in crops]
    cv2.imwrite(str(path), np.hstack(crops))


def report(name: str, cache: Path | None, params, overlays: Path | None) -> list[str]:
    scenario, seed = name.split("/")
    scene = get_scene(scenario, int(seed), cache)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    g = grasp_truth(tr)
    grasp_mm = np.linalg.norm(res.grasp_pose.position - np.asarray(g["point"])) * 1e3
    verdict = "none" if res.verdict is None else (res.verdict.reason() if res.verdict.failed else
                                                  f"passes (confidence {res.verdict.confidence:.2f})")
    out = [f"## {name}", "", f"length error {(res.length - g['length']) / g['length'] * 100:+.2f} %, 3D grasp "
           f"{grasp_mm:.2f} mm, depth interpolated {res.depth_interpolated:.2f}, self-check: {verdict}", "",
           "| key point | left offset (px) | right along (px) | right across (px) | angle (deg) | interpolated "
           "| depth error (mm) |", "|---|---|---|---|---|---|---|"]
    out += keypoint_rows(scene, res)
    out += ["", "| curve sample | depth error (mm) | across at published (px) | across at true (px) | difference "
            "(px) | angle (deg) |", "|---|---|---|---|---|---|"]
    out += evidence_rows(scene, res) + [""]
    if overlays is not None:
        overlays.mkdir(parents=True, exist_ok=True)
        overlay(scene, res, overlays / f"{scenario}_{seed}.png")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help="scenario/seed")
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    ap.add_argument("--overlays", type=Path, default=None, help="folder for the crops with the truth")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    for name in args.scenes:
        print("\n".join(report(name, args.cache, params, args.overlays)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
