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

"""Public data: the UCSD thread-reconstruction dataset (simulated and real stereo pairs).

    python benchmarks/bench_public.py --ucsd DIR [--set simulated|real|all] [--seed S] [--out DIR]
        [--params P.yaml] [--scenes blend5_1 thread2_59 ...] [--diagnose]

``DIR`` is the dataset's ``data/`` folder (github ucsdarclab/thread-reconstruction); nothing of it is
kept in this repository. Every scene runs through the same ``detect`` as the CLI, with the
calibration read as the CLI reads ``--calibration`` (``StereoCalibration.from_opencv_yaml``, the
image size from the images, ``calibration.translation_unit``) and the images as the CLI reads
them (``detect_cli.read_image``).

Simulated (``simulated/blendN/blendN_k.{jpg,png}``: left | right side by side, 640x480 each; 40
scenes). The truth is the clamped cubic B-spline with uniform knots whose control points
``blendN_k.npy`` holds, in the left camera frame in Blender units (``get_gt.py`` turns Blender's
camera 180 deg about x first, so the frame is already OpenCV's: x right, y down, z forward;
checked by projecting the spline with K1 onto both images: it lies on the thread with no sign
change, see ``--out``). Blender units count as metres (only relative errors are scored). The tip
is the spline's first end (its first control point); the grasp the curve point at a seeded 30-70 %
of the arc length; each click is 8-20 px off its target in a seeded random direction, redrawn
while the nearest centreline point to it lies more than ``WINDOW_PX`` (40 px, twice the largest
click error) of arc from the target (at a sharp bend or a crossing another stretch is nearer: such
a click designates that stretch). Scores: result or the error text; length error (tip-to-grasp 3D
arc length against the truth's up to the grasp the click designates, ``synth.designated_grasp``
within ``WINDOW_PX`` of the target), mean distance of the 3D curve to the true
centreline and the 3D grasp error, all in % of the true tip-to-grasp length.

Real (``real/thread_*_seg/*_{left,right}_*_final.png``: rectified pairs, a red thread segmented
onto white; 10 pairs; no 3D truth). The thread is the largest group of non-white pixels; its
centreline is traced from one end (geodesic distance along the mask, the pixels of each distance
level averaged). The tip is the end farther from the image border (the free end: the other one
leaves the frame), the grasp the centreline point at a seeded 30-70 % of its length, clicks 8-20
px off as above. Score: result, and whether every right key point lies within 2 px of the right
thread's centreline (traced the same way) and within 2 px of its left key point's row.

``--diagnose`` (simulated): per scene, where the length error comes from (``diagnose``): the
detected curve's left-image length and ends against the truth's, the 3D length that curve would
have at the truth's depths, and the share of the depth profile (its RMS error in px of disparity).

Prints a line per scene as it runs (with the error text of each refusal, and of a result whose
self-check, ``verify``, failed: the CLI reports those as not found), then a Markdown table per
set. ``--out`` writes an overlay PNG per scene: truth / traced centreline green, clicks
yellow, the detection's key points red (left) and blue (right).
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from scipy.interpolate import BSpline
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from suture_perception.geometry.calibration import StereoCalibration  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.tools.detect_cli import read_image  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import designated_grasp  # noqa: E402

CLICK_PX = (8.0, 20.0)      # click error range
GRASP_SHARE = (0.3, 0.7)    # grasp target: this share of the arc length from the tip
WITHIN_PCT = 5.0            # "within 5 %" column
WINDOW_PX = 2.0 * CLICK_PX[1]  # a click designates a centreline point within this arc (left px) of its target
RIGHT_PX = 2.0              # real set: a right key point this close to the right centreline (and row)


@dataclass
class Case:
    name: str
    left: np.ndarray
    right: np.ndarray
    calib: StereoCalibration
    truth: dict            # synth-style truth (centreline_left/right; centreline in 3D for simulated)
    right_line: np.ndarray | None = None  # real: traced right centreline (px)


# ------------------------------------------------------------------ truth helpers
def bspline_points(ctrl: np.ndarray, n: int = 3000) -> np.ndarray:
    """Samples of the clamped cubic B-spline with uniform knots over ``ctrl`` (Blender NURBS, weights 1)."""
    k = 3
    m = len(ctrl)
    knots = np.concatenate([np.zeros(k), np.linspace(0.0, 1.0, m - k + 1), np.ones(k)])
    return BSpline(knots, np.asarray(ctrl, float), k)(np.linspace(0.0, 1.0, n))


def _arc(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def _click(rng, target: np.ndarray, uv: np.ndarray, index: int) -> np.ndarray:
    """A click 8-20 px from ``target`` = ``uv[index]``, nearer that stretch of the thread than any other."""
    s = _arc(uv)
    click = target
    for _ in range(200):
        a = rng.uniform(0.0, 2.0 * np.pi)
        click = target + rng.uniform(*CLICK_PX) * np.array([np.cos(a), np.sin(a)])
        nearest = int(np.argmin(np.linalg.norm(uv - click, axis=1)))
        if abs(s[nearest] - s[index]) <= WINDOW_PX and 2 <= click[0] <= 637 and 2 <= click[1] <= 477:
            break
    return click


def _truth(rng, uv_l: np.ndarray, uv_r: np.ndarray, X: np.ndarray | None) -> dict:
    s = _arc(uv_l if X is None else X)
    g = int(np.searchsorted(s, rng.uniform(*GRASP_SHARE) * s[-1]))
    tr = {"centreline_left": uv_l, "centreline_right": uv_r, "grasp_index": g,
          "tip_left": uv_l[0], "tip_right": uv_r[0], "centreline": X if X is not None else np.zeros((len(uv_l), 3))}
    tr["clicks"] = {"tip": _click(rng, uv_l[0], uv_l, 0), "grasp": _click(rng, uv_l[g], uv_l, g)}
    tr["grasp_designated"] = designated_grasp(tr, WINDOW_PX)
    return tr


def _seed(base: int, name: str) -> int:
    return base * 1000003 + sum(ord(c) * (i + 1) for i, c in enumerate(name))


# ------------------------------------------------------------------ simulated set
def simulated_cases(root: Path, seed: int, only: set | None, unit: str):
    sim = root / "simulated"
    for group in sorted((p for p in sim.glob("blend*") if p.is_dir()), key=lambda p: int(p.name[5:])):
        n = int(group.name[5:])
        yaml = sim / ("blend_calibration.yaml" if n <= 4 else "blend_calibration_new.yaml")
        for npy in sorted(group.glob("*.npy"), key=lambda p: int(p.stem.split("_")[1])):
            if only and npy.stem not in only:
                continue
            image = next(p for p in (npy.with_suffix(".png"), npy.with_suffix(".jpg")) if p.is_file())
            pair = read_image(str(image), "pair")
            w = pair.shape[1] // 2
            left, right = np.ascontiguousarray(pair[:, :w]), np.ascontiguousarray(pair[:, w:])
            calib = StereoCalibration.from_opencv_yaml(yaml, image_size=(w, pair.shape[0]), translation_unit=unit)
            X = bspline_points(np.load(npy))
            uv_l, uv_r = calib.project(X)
            yield Case(npy.stem, left, right, calib, _truth(np.random.default_rng(_seed(seed, npy.stem)), uv_l, uv_r,
                                                            X))


# ------------------------------------------------------------------ real set
def thread_mask(image: np.ndarray) -> np.ndarray:
    """The segmented thread: the largest group of non-white pixels (gaps of a few px closed)."""
    mask = (image.min(axis=2) < 240).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return lab == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _geodesic(mask: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """8-connected BFS distance (steps) inside ``mask`` from pixel ``start`` (row, col); -1 outside."""
    from collections import deque

    dist = np.full(mask.shape, -1, int)
    dist[start] = 0
    q = deque([start])
    h, w = mask.shape
    while q:
        r, c = q.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and mask[rr, cc] and dist[rr, cc] < 0:
                    dist[rr, cc] = dist[r, c] + 1
                    q.append((rr, cc))
    return dist


def traced_centreline(mask: np.ndarray) -> np.ndarray:
    """(N, 2) u, v centreline from one end to the other: the farthest pixel (geodesically) of
    the farthest pixel is an end; the pixels at each geodesic distance from it are averaged."""
    rows, cols = np.nonzero(mask)
    d0 = _geodesic(mask, (rows[0], cols[0]))
    end = np.unravel_index(int(np.argmax(d0)), d0.shape)
    d = _geodesic(mask, end)
    rr, cc = np.nonzero(d >= 0)
    lv = d[rr, cc]
    cnt = np.bincount(lv)
    u = np.bincount(lv, weights=cc) / np.maximum(cnt, 1)
    v = np.bincount(lv, weights=rr) / np.maximum(cnt, 1)
    line = np.stack([u, v], axis=1)[cnt > 0]
    return cv2.GaussianBlur(line.reshape(-1, 1, 2), (1, 9), 0).reshape(-1, 2) if len(line) > 9 else line


def _border_distance(p: np.ndarray, shape) -> float:
    h, w = shape[:2]
    return float(min(p[0], p[1], w - 1 - p[0], h - 1 - p[1]))


def real_cases(root: Path, seed: int, only: set | None, unit: str):
    real = root / "real"
    yaml = real / "camera_calibration.yaml"
    for lp in sorted(real.glob("thread_*_seg/*_left_*_final.png")):
        m = re.match(r"(thread\d+)_left_(\d+)_final", lp.stem)
        name = f"{m.group(1)}_{m.group(2)}"
        if only and name not in only:
            continue
        left, right = read_image(str(lp), "left"), read_image(str(lp).replace("_left_", "_right_"), "right")
        calib = StereoCalibration.from_opencv_yaml(yaml, image_size=(left.shape[1], left.shape[0]),
                                                   translation_unit=unit)
        line_l, line_r = traced_centreline(thread_mask(left)), traced_centreline(thread_mask(right))
        if _border_distance(line_l[0], left.shape) < _border_distance(line_l[-1], left.shape):
            line_l = line_l[::-1]  # tip first: the end farther from the border
        tr = _truth(np.random.default_rng(_seed(seed, name)), line_l, line_r, None)
        yield Case(name, left, right, calib, tr, right_line=line_r)


# ------------------------------------------------------------------ scoring
def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, d = line[:-1], np.diff(line, axis=0)
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("kij,ij->ki", points[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - foot, axis=2).min(axis=1)


def score(case: Case, res, simulated: bool) -> dict:
    tr = case.truth
    if not simulated:
        kl, kr = np.asarray(res.left.keypoints, float), np.asarray(res.keypoints_right, float)
        ok = np.all(np.isfinite(kr), axis=1)
        dist = _polyline_distance(kr[ok], case.right_line)
        rows = np.abs(kr[ok, 1] - kl[ok, 1])
        return {"right_max_px": float(dist.max()), "row_max_px": float(rows.max()), "matched": int(ok.sum()),
                "keypoints": len(kr), "right_ok": bool(dist.max() <= RIGHT_PX and rows.max() <= RIGHT_PX)}
    g = tr["grasp_designated"]
    X = np.asarray(tr["centreline"], float)
    true_len = g["length"]
    centre = np.vstack([X[: int(g["index"]) + 1], g["point"]])
    d3, _ = cKDTree(centre).query(np.asarray(res.points))
    return {"len_pct": abs(res.length - true_len) / true_len * 100.0,
            "len_signed_pct": (res.length - true_len) / true_len * 100.0,
            "c3d_pct": float(d3.mean()) / true_len * 100.0,
            "grasp3d_pct": float(np.linalg.norm(res.grasp_pose.position - np.asarray(g["point"]))) / true_len * 100.0,
            "tip_right_px": float(np.linalg.norm(res.tip_right - np.asarray(tr["tip_right"])))}


def _truth_depth_on(case: Case, uv: np.ndarray, upto: float) -> np.ndarray:
    """Truth depth at the left pixels ``uv`` (a detected curve, tip first): each point's foot on the
    true left centreline (its depth interpolated on the segment), searched within ``3 WINDOW_PX`` of
    arc around its expected place (the detected arc scaled to the truth's up to sample ``upto``), so
    a spiral's other turn is never taken."""
    tr = case.truth
    X, tl = np.asarray(tr["centreline"], float), np.asarray(tr["centreline_left"], float)
    s_t, s_d = _arc(tl), _arc(uv)
    scale = s_t[min(len(tl) - 1, int(np.ceil(upto)))] / max(s_d[-1], 1e-9)
    a, d = tl[:-1], np.diff(tl, axis=0)
    z = np.empty(len(uv))
    for i, p in enumerate(uv):
        near = np.flatnonzero(np.abs(s_t[:-1] - s_d[i] * scale) <= 3.0 * WINDOW_PX)
        f = np.clip(np.einsum("ij,ij->i", p - a[near], d[near]) / np.maximum(np.einsum("ij,ij->i", d[near], d[near]),
                                                                             1e-12), 0.0, 1.0)
        k = int(np.argmin(np.linalg.norm(a[near] + f[:, None] * d[near] - p, axis=1)))
        z[i] = (1.0 - f[k]) * X[near[k], 2] + f[k] * X[near[k] + 1, 2]
    return z


def diagnose(case: Case, res) -> dict:
    """Where the length error comes from (``--diagnose``): the left 2D curve, the end points, or the depth.

    ``len2d``: the detected curve's left-image length against the truth's (tip to the designated
    grasp); ``tip_px`` / ``grasp_px``: its ends from the truth's; ``len_zt``: the 3D length of the
    detected left curve at the truth's depths (the error a perfect depth profile would leave);
    ``len_dz``: the detection's length minus that one (the depth profile's share); ``dz_px``: the
    RMS depth error along the curve in pixels of disparity, ``dz_mean_px`` its mean (signed)."""
    tr, g = case.truth, case.truth["grasp_designated"]
    calib = case.calib
    P = np.asarray(res.points, float)
    uv = calib.left.project(P)
    keep = np.unique(np.searchsorted(_arc(uv), np.arange(0.0, _arc(uv)[-1], 2.0)))  # ~2 px apart: no sub-pixel jitter
    P, uv = np.vstack([P[keep], P[-1]]), np.vstack([uv[keep], uv[-1]])
    tl = np.asarray(tr["centreline_left"], float)
    gi = float(g["index"])
    true2d = _arc(np.vstack([tl[: int(gi) + 1], g["left"]]))[-1]
    zt = _truth_depth_on(case, uv, gi)
    xl = calib.left.undistort_normalized(uv)
    Pt = np.column_stack([xl, np.ones(len(xl))]) * zt[:, None]
    fb = calib.focal_baseline
    dpx = fb / P[:, 2] - fb / zt
    L = g["length"]
    return {"len2d": (_arc(uv)[-1] - true2d) / true2d * 100.0,
            "tip_px": float(np.linalg.norm(uv[0] - tl[0])), "grasp_px": float(np.linalg.norm(uv[-1] - g["left"])),
            "len_zt": (_arc(Pt)[-1] - L) / L * 100.0, "len_dz": (_arc(P)[-1] - _arc(Pt)[-1]) / L * 100.0,
            "dz_px": float(np.sqrt(np.mean(dpx**2))), "dz_mean_px": float(np.mean(dpx)),
            "disp_px": float(np.median(fb / zt))}


def overlay(case: Case, res, path: Path) -> None:
    img = np.hstack([case.left, case.right]).copy()
    w = case.left.shape[1]
    tr = case.truth
    for line, dx in ((tr["centreline_left"], 0), (case.right_line if case.right_line is not None
                                                  else tr["centreline_right"], w)):
        pts = np.round(np.asarray(line) + [dx, 0]).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, (0, 200, 0), 1)
    for p in tr["clicks"].values():
        cv2.drawMarker(img, tuple(int(round(c)) for c in p), (0, 220, 255), cv2.MARKER_CROSS, 9, 1)
    if res is not None:
        for p in res.left.keypoints:
            cv2.circle(img, (int(round(p[0])), int(round(p[1]))), 2, (0, 0, 255), -1)
        for p in res.keypoints_right:
            if np.all(np.isfinite(p)):
                cv2.circle(img, (int(round(p[0])) + w, int(round(p[1]))), 2, (255, 0, 0), -1)
    big = cv2.resize(img, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), big)


def run_set(cases, params, simulated: bool, out: Path | None, diag: bool = False) -> list[dict]:
    rows = []
    for case in cases:
        tr = case.truth
        row = {"name": case.name, "ok": False}
        try:
            res = detect(case.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=case.right,
                         calib=case.calib)
            row.update(ok=True, detect_ms=1e3 * float(res.timing.get("total_s", np.nan)), **score(case, res, simulated))
            verdict = getattr(res, "verdict", None)  # the self-check (verify): a failed one is a refusal
            row["checked"] = verdict is None or verdict.ok
            if not row["checked"]:
                row["check_error"] = verdict.reason()
        except SuturePerceptionError as exc:
            res, row["error"] = None, str(exc)
        if out is not None:
            overlay(case, res, out / f"{case.name}.png")
        text = _row_text(row) if row["ok"] else f"REFUSED: {row['error']}"
        if row["ok"] and not row["checked"]:
            text += f"  [self-check failed: {row['check_error']}]"
        if diag and simulated and row["ok"]:
            d = diagnose(case, res)
            text += ("\n      diag: 2D length {len2d:+6.2f} %  tip {tip_px:4.1f} px  grasp {grasp_px:5.1f} px  "
                     "3D length at true depth {len_zt:+6.2f} %  depth share {len_dz:+6.2f} %  depth rms {dz_px:4.2f} px"
                     " (mean {dz_mean_px:+5.2f}) of {disp_px:4.1f} px disparity").format(**d)
        print(f"  {case.name:14s} {text}", flush=True)
        rows.append(row)
    return rows


def _row_text(row: dict) -> str:
    if "len_pct" in row:
        return (f"length {row['len_signed_pct']:+6.2f} %  3D centreline {row['c3d_pct']:5.2f} %  "
                f"grasp {row['grasp3d_pct']:5.2f} %  right tip {row['tip_right_px']:6.1f} px")
    return (f"right key points {row['matched']}/{row['keypoints']}: max {row['right_max_px']:.2f} px from the "
            f"right centreline, rows within {row['row_max_px']:.2f} px -> {'ok' if row['right_ok'] else 'OFF'}")


def _stat(rows, key, fn) -> str:
    v = np.array([r[key] for r in rows if r["ok"]], float)
    return f"{fn(v):.2f}" if len(v) else "-"


def report(title: str, rows: list[dict], simulated: bool) -> str:
    n, ok = len(rows), [r for r in rows if r["ok"]]
    checked = [r for r in ok if r["checked"]]
    lines = [f"### {title}", "", f"result: {len(ok)} of {n} (passing the self-check: {len(checked)}; the "
             "metrics below are over every result)",
             f"detect time of the results: median {_stat(rows, 'detect_ms', np.median)} ms, "
             f"max {_stat(rows, 'detect_ms', np.max)} ms"]
    if simulated:
        lines.append(f"length error over the self-checked results: median {_stat(checked, 'len_pct', np.median)} %, "
                     f"mean {_stat(checked, 'len_pct', np.mean)} %, max {_stat(checked, 'len_pct', np.max)} %")
        lines += ["", "| metric (% of the true tip-to-grasp length) | median | mean | max | within 5 % |",
                  "|---|---|---|---|---|"]
        for key, label in (("len_pct", "length error"), ("c3d_pct", "3D centreline mean distance"),
                           ("grasp3d_pct", "3D grasp error")):
            within = sum(r["ok"] and r[key] <= WITHIN_PCT for r in rows)
            lines.append(f"| {label} | {_stat(rows, key, np.median)} | {_stat(rows, key, np.mean)} | "
                         f"{_stat(rows, key, np.max)} | {within} of {n} |")
    else:
        lines.append(f"every right key point within {RIGHT_PX:g} px of the right centreline (and row): "
                     f"{sum(r.get('right_ok', False) for r in rows)} of {n} "
                     f"(of those passing the self-check: {sum(r.get('right_ok', False) for r in checked)})")
    errors: dict[str, int] = {}
    for r in rows:
        if not r["ok"]:
            errors[r["error"]] = errors.get(r["error"], 0) + 1
    lines += ["", "refusals:"] + [f"- {k} x {v}" for k, v in sorted(errors.items(), key=lambda kv: -kv[1])]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ucsd", type=Path, required=True, help="the dataset's data/ folder")
    ap.add_argument("--set", choices=("simulated", "real", "all"), default="all")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="folder for overlay PNGs")
    ap.add_argument("--params", default=None)
    ap.add_argument("--diagnose", action="store_true",
                    help="simulated: per scene, the length error split into the left 2D curve, ends and depth")
    ap.add_argument("--scenes", nargs="+", default=None, help="only these (blendN_k, threadN_F)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    params = load_params(args.params)
    only = set(args.scenes) if args.scenes else None
    out = []
    for name, simulated, cases in (("simulated", True, simulated_cases), ("real", False, real_cases)):
        if args.set in (name, "all"):
            print(f"{name}:", flush=True)
            rows = run_set(cases(args.ucsd, args.seed, only, params.calibration.translation_unit), params, simulated,
                           None if args.out is None else args.out / name, args.diagnose)
            out.append(report(f"UCSD {name} (seed {args.seed})", rows, simulated))
    print("\n\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
