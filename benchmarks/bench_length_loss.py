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

"""Where along the thread a synthetic scene's length is lost: the left image, the depth or the ends.

    .venv/bin/python benchmarks/bench_length_loss.py --cache /tmp/synth98_fresh glints:35 far:38 ...

For every scene (``scenario:seed``) ``detect`` runs as in ``bench_stereo.py`` (IPdIC) and the published
curve is compared with the truth:

- the whole length: the estimate, the truth, and the estimate's left projection put at the true depth
  (``at true depth``: equal to the truth when the left image is right and only the depth is wrong);
- the ends: the true arc before the first key point's foot (the tip end) and after the last one's (the grasp
  end) on the true centreline, the foot found through the left image;
- per key point interval whose 3D length differs from the truth's by more than ``--piece-mm``: the true and
  estimated 3D length, the estimate at true depth, the left-image arc (px) of both, the true depth change
  over the interval and the range of the estimate's depth error (mm) inside it;
- per key point: the true depth at its foot, the triangulated and the published (smoothed) depth, whether
  IPdIC interpolated it (``filled``), how far the left and right key points lie across the true centreline's
  images (``centred``, px: a noise outlier of either decides a single key point's depth), the sine at which the
  left thread crosses its epipolar line (below ``reconstruction.depth_fit_min_sine`` a depth change hardly moves
  the right image across the thread) and
  ``across``, how far the published depth's error moves the right image across the right thread (px: its
  disparity error times the sine; the thread's centre is found to about ``across_noise_px``, so an error
  whose ``across`` is within that is not measurable from the images);
- the result's ``length_range`` (``stereo/length_range.py``): how much longer the thread may be where the
  depth is unmeasured, and over how much of it, and how many runs of measured depths the smoothing overrode;
- ``centres``: how far the thread's centre, found as the pipeline finds it (``across_offsets`` on each image's
  darkness), lies across the thread from the true centreline's image (px, every 2 px of the left arc; the
  scatter and the largest): a depth error is measurable where its ``across`` clearly exceeds both images'.

The interval values are read off the published curve's samples (``reconstruction.sample_spacing_m`` apart):
a single interval is that coarse, their sum is not.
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
from suture_perception.left.darkness import ImageDarkness  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.stereo.depth_fit import _right_darkness  # noqa: E402
from suture_perception.stereo.reconstruction import key_sines  # noqa: E402
from suture_perception.stereo.thread_trace import across_offsets, curve_tangents, unit_normals  # noqa: E402
from suture_perception.synth import grasp_truth  # noqa: E402


def _arc(p: np.ndarray) -> np.ndarray:
    """Cumulative arc length of the polyline ``p`` from its first point."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def _truth(scene) -> tuple[np.ndarray, np.ndarray]:
    """The true 3D centreline and its left image, tip to the designated grasp."""
    tr = scene.truth
    g = grasp_truth(tr)
    k = int(g["index"]) + 1
    return (np.vstack([np.asarray(tr["centreline"], float)[:k], g["point"]]),
            np.vstack([np.asarray(tr["centreline_left"], float)[:k], g["left"]]))


def compare(scene, res, piece_mm: float) -> list[str]:
    """The report lines of one scene (module docstring)."""
    calib = scene.calib
    X, UL = _truth(scene)
    sX, sL = _arc(X), _arc(UL)
    P = np.asarray(res.points, float)
    nodes = np.asarray(res.reconstruction.keypoints_3d, float)
    iP = cKDTree(P).query(nodes)[1]                        # the key points along the estimate
    iT = cKDTree(UL).query(calib.left.project(nodes))[1]   # their feet on the truth, through the left image
    pl = calib.left.project(P)
    foot = cKDTree(UL).query(pl)[1]
    ray = calib.left.undistort_normalized(pl)
    sTD = _arc(np.column_stack([ray, np.ones(len(ray))]) * X[foot, 2][:, None])  # the estimate at true depth
    sP, sPL = _arc(P), _arc(pl)
    true_len = float(sX[-1])
    error = (res.length - true_len) / true_len * 100
    out = [f"{res.length * 1e3:.2f} mm, truth {true_len * 1e3:.2f} ({error:+.1f} %), at true depth "
           f"{sTD[-1] * 1e3:.2f}; left arc {sPL[-1]:.1f} px, truth {sL[-1]:.1f}; tip end lost "
           f"{sX[iT[0]] * 1e3:.2f} mm, grasp end lost {(sX[-1] - sX[iT[-1]]) * 1e3:.2f} mm"]
    lr = res.length_range
    if lr is not None:
        share = lr.uncertainty_m / res.length * 100
        out.append(f"  length range: up to +{lr.uncertainty_m * 1e3:.2f} mm ({share:.1f} %; "
                   f"truth {(true_len - res.length) * 1e3:+.2f}), depth unmeasured over {lr.unmeasured_m * 1e3:.2f} mm "
                   f"in {lr.stretches} stretches, {lr.overridden} runs of measured depths overridden")
    for a in range(len(nodes) - 1):
        t3, e3 = (sX[iT[a + 1]] - sX[iT[a]]) * 1e3, (sP[iP[a + 1]] - sP[iP[a]]) * 1e3
        if abs(e3 - t3) <= piece_mm:
            continue
        seg = slice(iP[a], iP[a + 1] + 1)
        dz = (P[seg, 2] - X[foot[seg], 2]) * 1e3
        td = (sTD[iP[a + 1]] - sTD[iP[a]]) * 1e3
        out.append(f"  interval {a:2d}: 3D {t3:5.2f} -> {e3:5.2f} mm (at true depth {td:5.2f}), left "
                   f"{sL[iT[a + 1]] - sL[iT[a]]:5.1f} -> {sPL[iP[a + 1]] - sPL[iP[a]]:5.1f} px, true depth change "
                   f"{(X[iT[a + 1], 2] - X[iT[a], 2]) * 1e3:+.2f} mm, depth error {dz.min():+.2f} .. "
                   f"{dz.max():+.2f} mm")
    return out + _key_lines(calib, res, X, UL, nodes)


def centre_errors(scene, res, params) -> str:
    """The ``centres`` line (module docstring): the measured centres' offsets from the true ones in both images."""
    X, UL = _truth(scene)
    s = _arc(UL)
    at = np.linspace(0.0, s[-1], max(int(s[-1] / 2.0), 3))
    X = np.column_stack([np.interp(at, s, X[:, k]) for k in range(3)])
    out, offs = [], []
    for side, image, band in (("left", scene.left, res.left.band), ("right", scene.right, res.right_thread.band)):
        uv = scene.calib.left.project(X) if side == "left" else scene.calib.right.project(scene.calib.to_right(X))
        box = _right_darkness(ImageDarkness(image, params.binarize), uv, 20.0, float(band.threshold))
        width = float(res.right_thread.width)
        off, ok = across_offsets(uv, unit_normals(curve_tangents(uv)), box, width, max(2.0 * width, 3.0), unique=True)
        offs.append(np.where(ok, off, np.nan))
    for side, off in zip(("left", "right", "right - left"), offs + [offs[1] - offs[0]]):
        ok = np.isfinite(off)
        out.append(f"{side} std {np.std(off[ok]):.2f}, max {np.max(np.abs(off[ok])):.2f} px" if ok.any() else
                   f"{side} none found")
    # both views see the same thread: a shared offset (its shading) cancels in the disparity, ``right - left``
    # is what a depth measurement sees (the two normals agree where the views do)
    return "  centres across the thread from the truth: " + "; ".join(out)


def _key_offsets(calib, res, X: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray] | None:
    """How far each matched key point lies across the true centreline's image, in the left and the right image
    (px, signed along the true curve's normal; their difference along the epipolar line is the disparity
    error); None when the reconstruction merged key points (not one row per matched pair)."""
    kr = np.asarray(res.keypoints_right, float)
    ok = np.all(np.isfinite(kr), axis=1)
    if int(ok.sum()) != count:
        return None
    s = _arc(X)
    at = np.linspace(0.0, s[-1], max(int(s[-1] / 2e-5), 3))  # the truth every 0.02 mm
    dense = np.column_stack([np.interp(at, s, X[:, k]) for k in range(3)])
    out = []
    for uv, key in ((calib.left.project(dense), np.asarray(res.left.keypoints, float)[ok]),
                    (calib.right.project(calib.to_right(dense)), kr[ok])):
        i = cKDTree(uv).query(key)[1]
        out.append(np.einsum("ij,ij->i", key - uv[i], unit_normals(curve_tangents(uv))[i]))
    return out[0], out[1]


def _key_lines(calib, res, X: np.ndarray, UL: np.ndarray, nodes: np.ndarray) -> list[str]:
    """One line per published key point (nodes inserted between key points included)."""
    raw = np.asarray(res.reconstruction.raw_points, float)
    filled = np.asarray(res.depth_filled, bool) if res.depth_filled is not None else np.zeros(len(raw), bool)
    offs = _key_offsets(calib, res, X, len(raw))
    foot = cKDTree(UL).query(calib.left.project(nodes))[1]
    sine = key_sines(calib, calib.left.project(nodes))
    keys = cKDTree(nodes).query(raw)[1] if len(raw) else np.zeros(0, int)
    out = []
    for i in range(len(nodes)):
        j = np.flatnonzero(keys == i)
        tag = (f"key {int(j[0]):2d} raw {raw[j[0], 2] * 1e3:7.2f}" + (" filled" if len(filled) == len(raw) and
                                                                      filled[j[0]] else "")
               + ("" if offs is None else f", centred left {offs[0][j[0]]:+.2f} right {offs[1][j[0]]:+.2f} px")
               ) if len(j) else "inserted"
        err = nodes[i, 2] - X[foot[i], 2]
        across = sine[i] * err / calib.depth_error(X[foot[i], 2], 1.0)  # px across the right thread
        out.append(f"    node {i:2d}: true {X[foot[i], 2] * 1e3:7.2f} mm, published {nodes[i, 2] * 1e3:7.2f} "
                   f"({err * 1e3:+.2f}, across {across:+.2f} px), sine {sine[i]:.2f}, {tag}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenes", nargs="+", help="scenario:seed")
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--params", help="parameter overrides (YAML)")
    ap.add_argument("--piece-mm", type=float, default=0.15, help="print the intervals off by more (mm)")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    for item in args.scenes:
        name, _, seed = item.rpartition(":")
        scene = bs.get_scene(name, int(seed), args.cache)
        tr = scene.truth
        try:
            res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                         calib=scene.calib)
        except SuturePerceptionError as exc:
            print(f"{item}: {exc}")
            continue
        lines = compare(scene, res, args.piece_mm)
        lines.insert(2 if res.length_range is not None else 1, centre_errors(scene, res, params))
        print(f"{item}: " + lines[0])
        print("\n".join(lines[1:]), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
