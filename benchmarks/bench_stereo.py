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

"""Stereo benchmark (paper Tables II-V style): right tip / grasp, length, 3D centreline, speed.

    python benchmarks/bench_stereo.py --count 20 [--scenarios 1x tilted ...] [--seed 0]
        [--cache DIR] [--params P.yaml] [--threads 1] [--per-scene]

For every synthetic scenario, ``count`` scenes (seeds ``seed .. seed+count-1``) are generated
(``suture_perception.synth``; ``--cache`` keeps them on disk for re-runs) and the full ``detect``
runs on the stereo pair with the scene's simulated clicks, once with ``ipdic.matcher = ipdic``
and once with ``baseline``. Against the truth: right tip distance (px) to ``tip_right``; the
grasp is the centreline point the grasp click designates (``synth.grasp_truth``: the click's
foot on the true left centreline, since its offset along the thread is unobservable): right
grasp distance (px) to its right image, tip-to-grasp length error (mm and % of the true 3D
arc length from the tip to it); mean distance (mm) of the published 3D curve samples to the
true 3D centreline between tip and that grasp; 3D grasp error (mm): the published grasp pose's position to that
point, and the share of scenes with it within 1 mm; success = detection returned, right tip and grasp within 15 px and
length within 5 %. A scene whose calibration is written in millimetres (``mm_calib``) is read back from its files, as a
user's would be.
Timing: median per stage of the IPdIC run (wall clock, computation only, image generation
and file decoding excluded), OpenCV and BLAS limited to ``--threads`` threads (default 1: one
core); ``cpu`` is the process CPU time of the whole ``detect`` call, which stays meaningful on a
loaded machine where the wall-clock stage times include waiting for a core; ``setup`` is the
one-off build of the whole virtual point set for the scene's calibration, as the node makes it
while idle (not part of ``total``; the CLI's smaller one around the key points: ``bench_cli.py``);
``page faults`` the median of the process's minor page faults during ``detect``. Prints
Markdown tables (``--per-scene``: also a row per scene of the IPdIC run, the length error signed).
The run starts and ends with a fixed reference workload (``reference_ms``): this VM's speed drifts
by up to 2x within an hour, and the reference tells a slow machine from slow code.
"""
from __future__ import annotations

import argparse
import os
import resource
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

MATCHERS = ("ipdic", "baseline")
STAGES = ("binarize_s", "contour_s", "ccic_s", "keypoints_s", "right_tip_s", "ipdic_s", "reconstruction_s",
          "total_s", "cpu_s", "setup_s")
SUCCESS_PX = 15.0
SUCCESS_LENGTH = 0.05
GRASP_3D_MM = 1.0  # the 3D grasp target: within this of the designated point (issue #15)


def get_scene(scenario: str, seed: int, cache: Path | None):
    """Scene ``seed`` of ``scenario``; one whose calibration files are not in metres is read back from them."""
    import tempfile

    from suture_perception.synth import generate_scene, load_scene

    if cache is not None:
        d = cache / f"{scenario}_{seed}"
        if (d / "truth.json").is_file():
            return load_scene(d)
    scene = generate_scene(scenario, seed)
    if cache is not None:
        scene.save(cache / f"{scenario}_{seed}")
        return load_scene(cache / f"{scenario}_{seed}") if scene.calibration_unit != "m" else scene
    if scene.calibration_unit != "m":
        with tempfile.TemporaryDirectory() as tmp:
            return load_scene(scene.save(Path(tmp) / "scene"))
    return scene


def failed(error: str | None = None) -> dict:
    """The metrics of a scene without a result (NaN)."""
    out = {"ok": False, "tip": np.nan, "grasp": np.nan, "len_mm": np.nan, "len_pct": np.nan, "c3d_mm": np.nan,
           "grasp3d_mm": np.nan, "timing": {}}
    return out if error is None else dict(out, error=error)


def evaluate(scene, params) -> dict:
    """One detect run -> metrics (NaN where it failed)."""
    tr = scene.truth
    out = failed()
    from suture_perception.stereo.rig_geometry import stereo_geometry

    # V^C is built once per calibration (offline in the paper; at start-up in the node): keep it
    # out of the per-frame timing, report it separately
    t0 = time.perf_counter()
    try:
        stereo_geometry(scene.calib, params.ipdic)
    except SuturePerceptionError:  # no virtual points for this rig: ``detect`` fails the same way below
        pass
    out["timing"]["setup_s"] = time.perf_counter() - t0
    cpu0, faults0 = time.process_time(), resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    try:
        res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                     calib=scene.calib)
    except SuturePerceptionError as exc:
        out["error"] = str(exc)
        return out
    from suture_perception.synth import grasp_truth

    g = grasp_truth(tr)
    true_len = g["length"]
    centre = np.vstack([np.asarray(tr["centreline"], float)[: int(g["index"]) + 1], g["point"]])
    d3, _ = cKDTree(centre).query(np.asarray(res.points))
    out.update(
        tip=float(np.linalg.norm(res.tip_right - np.asarray(tr["tip_right"]))),
        grasp=float(np.linalg.norm(res.grasp_right - np.asarray(g["right"]))),
        len_mm=abs(res.length - true_len) * 1e3,
        len_pct=abs(res.length - true_len) / true_len * 100.0,
        len_signed_pct=(res.length - true_len) / true_len * 100.0,
        c3d_mm=float(d3.mean() * 1e3),
        grasp3d_mm=float(np.linalg.norm(res.grasp_pose.position - np.asarray(g["point"])) * 1e3),
        scale=res.working_scale,
        interp=np.nan if res.depth_interpolated is None else res.depth_interpolated,
        timing=dict(res.timing, cpu_s=time.process_time() - cpu0, setup_s=out["timing"]["setup_s"]),
        faults=resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0,
    )
    out["ok"] = bool(out["tip"] <= SUCCESS_PX and out["grasp"] <= SUCCESS_PX and out["len_pct"] <= SUCCESS_LENGTH * 100)
    return out


def finite_stat(values: list[float], fn) -> str:
    """``fn`` of the finite ``values`` (NaN marks a failed scene), two decimals; "-" when none is finite."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return f"{fn(v):.2f}" if len(v) else "-"


def table(title: str, rows: dict, key: str, stats=(("mean", np.mean), ("max", np.max), ("min", np.min))) -> str:
    head = "| scenario | " + " | ".join(f"{m} {s}" for s, _ in stats for m in MATCHERS) + " |"
    lines = [f"### {title}", "", head, "|" + "---|" * (1 + len(stats) * len(MATCHERS))]
    for scen, per in rows.items():
        cells = [finite_stat([r[key] for r in per[m]], fn) for _, fn in stats for m in MATCHERS]
        lines.append(f"| {scen} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reference_ms(reps: int = 7) -> float:
    """Median wall time (ms) of a fixed workload in the proportions ``detect`` spends its time on:
    a 15x15 closing of a 1536x1024 grey image (OpenCV, memory-bound) and 3,000 numpy calls on
    small arrays (interpreter-bound). It does not depend on this package's code."""
    gray = np.random.default_rng(0).integers(0, 256, (1024, 1536), dtype=np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (15, 15))
    small = np.linspace(0.0, 1.0, 64)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        cv2.morphologyEx(gray, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
        a = small
        for _ in range(1000):
            a = np.sqrt(a * a + 1.0) - 1.0
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main(argv=None) -> int:
    from suture_perception.synth import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    ap.add_argument("--threads", type=int, default=1,
                    help="OpenCV threads (1 = one core; BLAS always 1 unless set in the environment)")
    ap.add_argument("--per-scene", action="store_true", help="also print every IPdIC scene's errors (a row per seed)")
    args = ap.parse_args(argv)
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenarios {unknown}; known: {list(SCENARIOS)}")
    cv2.setNumThreads(args.threads)
    base = load_params(args.params)
    params = {m: base.replace(ipdic__matcher=m) for m in MATCHERS}
    rows: dict[str, dict[str, list]] = {s: {m: [] for m in MATCHERS} for s in args.scenarios}
    jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count)]
    ref_before = reference_ms()
    for scen, seed in tqdm(jobs, desc="scenes", unit="scene"):
        try:
            scene = get_scene(scen, seed, args.cache)
        except SuturePerceptionError as exc:  # e.g. calibration files the reader refuses
            for m in MATCHERS:
                rows[scen][m].append(failed(str(exc)))
            continue
        for m in MATCHERS:
            rows[scen][m].append(evaluate(scene, params[m]))
    ref_after = reference_ms()
    print(f"\n## Stereo benchmark: {args.count} scenes per scenario, seeds {args.seed}..{args.seed + args.count - 1}\n")
    print(f"Machine reference workload (``reference_ms``): {ref_before:.1f} ms before, {ref_after:.1f} ms after.\n")
    print(table("Right tip error (px) - Table II", rows, "tip") + "\n")
    print(table("Right grasp error (px) - Table III", rows, "grasp") + "\n")
    print(table("Length tip->grasp error (mm) - Table IV", rows, "len_mm", (("mean", np.mean), ("max", np.max)))
          + "\n")
    print(table("Length tip->grasp error (%)", rows, "len_pct", (("mean", np.mean), ("max", np.max))) + "\n")
    print(table("3D centreline mean distance (mm)", rows, "c3d_mm", (("mean", np.mean), ("max", np.max))) + "\n")
    print(table("3D grasp error (mm)", rows, "grasp3d_mm", (("mean", np.mean), ("max", np.max))) + "\n")
    lines = ["### Success (%) and median stage times of the IPdIC run (ms)", "",
             "| scenario | success ipdic | success baseline | 3D grasp <= 1 mm ipdic (%) | "
             + " | ".join(s[:-2] for s in STAGES) + " | page faults |",
             "|" + "---|" * (5 + len(STAGES))]
    for scen, per in rows.items():
        succ = [100.0 * np.mean([r["ok"] for r in per[m]]) for m in MATCHERS]
        succ.append(100.0 * np.mean([r["grasp3d_mm"] <= GRASP_3D_MM for r in per["ipdic"]]))
        times = []
        for st in STAGES:
            v = [r["timing"][st] for r in per["ipdic"] if st in r["timing"]]
            times.append(f"{1e3 * np.median(v):.1f}" if v else "-")
        faults = [r["faults"] for r in per["ipdic"] if "faults" in r]
        times.append(f"{np.median(faults):.0f}" if faults else "-")
        lines.append(f"| {scen} | {succ[0]:.0f} | {succ[1]:.0f} | {succ[2]:.0f} | " + " | ".join(times) + " |")
    print("\n".join(lines))
    if args.per_scene:
        print("\n### Per scene, IPdIC\n")
        print("| scenario | seed | right tip (px) | right grasp (px) | length error (%) | 3D centreline (mm) "
              "| 3D grasp (mm) | depth interpolated | success |")
        print("|---|---|---|---|---|---|---|---|---|")
        for scen, per in rows.items():
            for i, r in enumerate(per["ipdic"]):
                signed = r.get("len_signed_pct", np.nan)
                print(f"| {scen} | {args.seed + i} | {r['tip']:.2f} | {r['grasp']:.2f} | {signed:+.2f} | "
                      f"{r['c3d_mm']:.2f} | {r['grasp3d_mm']:.2f} | {r.get('interp', np.nan):.2f} | "
                      f"{'yes' if r['ok'] else r.get('error', 'no')} |")
    errors = {}
    for scen, per in rows.items():
        for m in MATCHERS:
            for r in per[m]:
                if "error" in r:
                    errors.setdefault((scen, m), []).append(r["error"])
    if errors:
        print("\nFailures:")
        for (scen, m), msgs in errors.items():
            print(f"- {scen} / {m}: {len(msgs)}x, e.g. {msgs[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
