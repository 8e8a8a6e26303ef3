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

"""Left-image benchmark (paper Table I style): tip / grasp / key point accuracy and stage times.

    python benchmarks/bench_left.py --count 20 [--scenarios 1x 2x ...] [--seed 0]
        [--cache DIR] [--failures DIR] [--params P.yaml] [--detail]

For every synthetic scenario, ``count`` scenes (seeds ``seed .. seed+count-1``) are generated
(``suture_perception.synth``), ``detect`` runs on the left image with the scene's simulated clicks,
and the errors against the truth are collected: tip distance (px) to ``tip_left``, grasp
distance to the centreline point the grasp click designates (``synth.grasp_truth``: the click's
foot on the true centreline, since its offset along the thread is unobservable), the clicks' own
errors (to ``tip_left`` / the intended ``grasp_left``) for comparison, the mean distance of the key points to
the true centreline polyline, success (tip and grasp both within 15 px) and the median time of
each stage (wall clock, computation only, image generation excluded; OpenCV on one thread unless
``--threads``) plus the median CPU time of ``detect``. Prints a Markdown table.
``--cache`` keeps the generated left images and truths on disk for re-runs; ``--failures``
writes overlay PNGs of the scenes that failed or missed a target. ``--detail`` adds a table of
the grasp error split along / across the true thread, the error to the generator's intended
grasp point (next to the grasp click's own offset along the thread from it) and the share of
scenes whose tip..grasp key points follow the true centreline in order
(arc length increasing by at most 2 eta_2 + 5 px per key point, through self-crossings; a
failed detection counts as out of order).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

# One core: BLAS sizes its thread pool when numpy loads, so the limit must precede that import
# (an explicit OPENBLAS_NUM_THREADS / OMP_NUM_THREADS in the environment wins).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402

STAGES = ("binarize_s", "contour_s", "ccic_s", "keypoints_s", "total_s", "cpu_s")
TRUTH_KEYS = ("tip_left", "grasp_left", "centreline_left", "thread_width_px", "clicks", "self_crossing",
              "grasp_designated")


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def load_left(scenario: str, seed: int, cache: Path | None) -> tuple[np.ndarray, dict]:
    """Left image and the truth keys used here, generated or from the cache."""
    if cache is not None:
        d = cache / f"{scenario}_{seed}"
        if (d / "truth.json").is_file():
            return cv2.imread(str(d / "left.png"), cv2.IMREAD_UNCHANGED), json.loads((d / "truth.json").read_text())
    from suture_perception.synth import generate_scene

    scene = generate_scene(scenario, seed)
    truth = {k: _jsonable(scene.truth[k]) for k in TRUTH_KEYS if k in scene.truth}
    if cache is not None:
        d.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(d / "left.png"), scene.left)
        (d / "truth.json").write_text(json.dumps(truth))
    return scene.left, truth


def evaluate(image: np.ndarray, truth: dict, params) -> dict:
    """One scene: errors, success and timing (or the failure message)."""
    from suture_perception.synth import grasp_truth

    clicks = truth["clicks"]
    tip_t, intended = np.array(truth["tip_left"]), np.array(truth["grasp_left"])
    grasp_t = np.array(grasp_truth(truth)["left"])
    row = {"tip_click": float(np.linalg.norm(np.array(clicks["tip"]) - tip_t)),
           "grasp_click": float(np.linalg.norm(np.array(clicks["grasp"]) - intended))}
    cpu0 = time.process_time()
    try:
        res = detect(image, clicks["tip"], clicks["grasp"], params)
    except SuturePerceptionError as exc:
        row.update(ok=False, error=str(exc))
        return row
    res.timing["cpu_s"] = time.process_time() - cpu0
    line = np.array(truth["centreline_left"])
    dense = _densify(line)
    kp = np.vstack([res.left.keypoints, res.left.keypoints_extra])
    row.update(ok=True, tip=float(np.linalg.norm(res.left.tip - tip_t)),
               grasp=float(np.linalg.norm(res.left.grasp - grasp_t)),
               grasp_intended=float(np.linalg.norm(res.left.grasp - intended)),
               kp=float(cKDTree(dense).query(kp)[0].mean()), timing=res.timing, result=res)
    row["success"] = row["tip"] <= 15.0 and row["grasp"] <= 15.0
    row.update(_grasp_split(res.left.grasp, grasp_t, intended, line, np.array(clicks["grasp"])))
    row["order_ok"] = _in_thread_order(res.left.keypoints, dense, 2.0 * params.keypoints.eta_2 + 5.0)
    return row


def _grasp_split(grasp, grasp_t, intended, line, click) -> dict:
    """Grasp error along / across the true thread tangent at the designated grasp, and the grasp
    click's own offset along the thread from the intended grasp point."""
    g = int(np.argmin(np.linalg.norm(line - grasp_t, axis=1)))
    tan = line[min(g + 20, len(line) - 1)] - line[max(g - 20, 0)]
    tan /= max(np.linalg.norm(tan), 1e-12)
    nrm = np.array([-tan[1], tan[0]])
    e, c = grasp - grasp_t, click - intended
    return {"grasp_along": float(abs(e @ tan)), "grasp_across": float(abs(e @ nrm)),
            "click_along": float(abs(c @ tan))}


def _in_thread_order(keypoints, dense, max_step: float, tol: float = 3.0) -> bool:
    """Key points tip..grasp lie on the true centreline (within ``tol`` px) at increasing arc
    length, consecutive ones at most ``max_step`` px of arc apart (no stretch such as a loop
    skipped): each is matched to the first centreline pass after the previous one's (so a point
    at a self-crossing is not mistaken for the other pass). ``dense``: 0.05 px samples."""
    tree, prev = cKDTree(dense), None
    for q in keypoints:
        near = np.array(tree.query_ball_point(q, tol), dtype=np.int64)
        later = near[near > (-1 if prev is None else prev)]
        if len(later) == 0:
            return False
        k = int(later.min())
        if prev is not None and (k - prev) * 0.05 > max_step:
            return False
        prev = k
    return True


def _densify(line: np.ndarray, step: float = 0.05) -> np.ndarray:
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    t = np.arange(0, s[-1], step)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], 1)


def _stats(v: list[float]) -> str:
    if not v:
        return "- | - | -"
    return f"{np.mean(v):.2f} | {np.max(v):.2f} | {np.min(v):.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenarios", nargs="*")
    ap.add_argument("--params")
    ap.add_argument("--cache", type=Path, help="keep generated left images + truth here")
    ap.add_argument("--failures", type=Path, help="write overlays of failed / off-target scenes here")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: one core)")
    ap.add_argument("--detail", action="store_true",
                    help="also print grasp error along / across the thread and key point order per scenario")
    args = ap.parse_args(argv)
    cv2.setNumThreads(args.threads)
    from suture_perception.synth import SCENARIOS

    params = load_params(args.params)
    names = args.scenarios or list(SCENARIOS)
    rows: dict[str, list[dict]] = {n: [] for n in names}
    jobs = [(n, args.seed + i) for n in names for i in range(args.count)]
    for name, seed in tqdm(jobs, desc="scenes", unit="scene"):
        try:
            image, truth = load_left(name, seed, args.cache)
        except Exception as exc:  # noqa: BLE001 - a generator failure is reported, not fatal
            tqdm.write(f"{name} seed {seed}: scene generation failed: {exc!r}")
            continue
        row = evaluate(image, truth, params)
        rows[name].append(row)
        bad = not row["ok"] or row["tip"] > 8 or row["grasp"] > 7 or row["kp"] > 1.5
        if args.failures is not None and bad:
            _write_failure(args.failures, name, seed, image, truth, row)
        row.pop("result", None)
        if bad:
            tqdm.write(f"{name} seed {seed}: " + (row.get("error") or
                       f"tip {row['tip']:.1f} grasp {row['grasp']:.1f} kp {row['kp']:.2f}"))
    print()
    print("| scenario | n | tip mean | tip max | tip min | grasp mean | grasp max | grasp min |"
          " tip click mean | tip click max | tip click min | grasp click mean | grasp click max | grasp click min |"
          " key points to centreline | success % | binarize / contour / ccic / keypoints / total / CPU median (ms) |")
    print("|---" * 17 + "|")
    all_rows = []
    for name in names:
        rs = rows[name]
        all_rows += rs
        print(_line(name, rs))
    print(_line("**all**", all_rows))
    if args.detail:
        print()
        print("| scenario | grasp along mean | grasp along max | grasp across mean | grasp across max |"
              " grasp to intended mean | grasp to intended max |"
              " grasp click along mean | grasp click along max | key points in thread order % |")
        print("|---" * 10 + "|")
        for name, rs in list(rows.items()) + [("**all**", all_rows)]:
            ok = [r for r in rs if r["ok"]]

            def f(k):
                return f"{np.mean([r[k] for r in ok]):.2f} | {np.max([r[k] for r in ok]):.2f}" if ok else "- | -"
            order = 100.0 * sum(r.get("order_ok", False) for r in rs) / max(len(rs), 1)
            print(f"| {name} | {f('grasp_along')} | {f('grasp_across')} | {f('grasp_intended')} | "
                  f"{f('click_along')} | {order:.0f} |")
    return 0


def _line(name: str, rs: list[dict]) -> str:
    ok = [r for r in rs if r["ok"]]
    succ = 100.0 * sum(r.get("success", False) for r in rs) / max(len(rs), 1)
    times = " / ".join(f"{1000 * np.median([r['timing'][s] for r in ok]):.1f}" if ok else "-" for s in STAGES)
    kp = f"{np.mean([r['kp'] for r in ok]):.2f}" if ok else "-"
    return (f"| {name} | {len(rs)} | {_stats([r['tip'] for r in ok])} | {_stats([r['grasp'] for r in ok])} | "
            f"{_stats([r['tip_click'] for r in rs])} | {_stats([r['grasp_click'] for r in rs])} | {kp} | "
            f"{succ:.0f} | {times} |")


def _write_failure(folder: Path, name: str, seed: int, image, truth, row) -> None:
    from suture_perception.tools.overlay import left_overlay

    folder.mkdir(parents=True, exist_ok=True)
    clicks = truth["clicks"]
    if row["ok"]:
        img = left_overlay(image, row["result"].left, clicks["tip"], clicks["grasp"])
    else:
        img = image.copy()
    line = np.round(np.array(truth["centreline_left"]) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [line], False, (255, 255, 255), 1, cv2.LINE_AA, 4)
    for key in ("tip_left", "grasp_left"):
        p = np.round(np.array(truth[key])).astype(int)
        cv2.drawMarker(img, (int(p[0]), int(p[1])), (255, 255, 255), cv2.MARKER_TILTED_CROSS, 9, 1)
    cv2.imwrite(str(folder / f"{name}_{seed}.png"), img)


if __name__ == "__main__":
    sys.exit(main())
