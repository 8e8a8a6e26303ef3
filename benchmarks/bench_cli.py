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

"""Offline CLI benchmark: what a user of ``suture-perception detect`` sees, one process per pair.

    python benchmarks/bench_cli.py --cache DIR [--count 5] [--scenarios 1x circle_132 ...]
        [--seed 0] [--cores 0]

For every synthetic scenario, ``count`` scenes are generated into ``--cache`` (or reused from
it: the same folders as ``bench_stereo.py --cache``) and the CLI runs once per scene in a fresh
process on the stereo pair with the scene's clicks and ROS camera_info YAML files, pinned to the
CPU cores ``--cores`` (``taskset``; default one core), with OpenCV and BLAS on one thread.
Reported per scenario: success (exit code 0, length within 5 % of the truth, as in
``bench_stereo.py``), the median of the JSON's ``timing`` entries (computation only: the one-off
virtual point build for the calibration, ``setup``, is part of ``total`` here, since every
process starts without it; a fresh process builds only the part of V^C around the key points,
``ipdic.stereo_geometry``) and the median wall time of the whole process (interpreter start,
imports, file decoding, JSON output). Prints a Markdown table.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_stereo import SUCCESS_LENGTH, get_scene  # noqa: E402

STAGES = ("binarize_s", "contour_s", "ccic_s", "keypoints_s", "setup_s", "right_tip_s", "ipdic_s",
          "reconstruction_s", "total_s")


def run_cli(scene_dir: Path, truth: dict, cores: str | None) -> dict:
    """One CLI process on a saved scene -> {"ok", "timing", "wall_s", "error"}."""
    tip, grasp = truth["clicks"]["tip"], truth["clicks"]["grasp"]
    cmd = [sys.executable, "-m", "suture_perception.tools.cli", "detect",
           "--left", str(scene_dir / "left.png"), "--right", str(scene_dir / "right.png"),
           "--left-info", str(scene_dir / "left.yaml"), "--right-info", str(scene_dir / "right.yaml"),
           "--tip", f"{tip[0]:.3f},{tip[1]:.3f}", "--grasp", f"{grasp[0]:.3f},{grasp[1]:.3f}"]
    if cores is not None:
        cmd = ["taskset", "-c", cores] + cmd
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env,
                          cwd=Path(__file__).resolve().parent.parent, timeout=120)
    wall = time.perf_counter() - t0
    out = {"ok": False, "timing": {}, "wall_s": wall, "error": proc.stderr.strip().splitlines()[-1:] or [""]}
    if proc.returncode != 0:
        return out
    doc = json.loads(proc.stdout)
    from suture_perception.synth import grasp_truth

    true_len = grasp_truth(truth)["length"]
    out.update(timing=doc["timing"], ok=abs(doc["length"] - true_len) / true_len <= SUCCESS_LENGTH, error=[""])
    return out


def main(argv=None) -> int:
    from suture_perception.synth import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, required=True, help="folder keeping generated scenes")
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--cores", default="0", help="CPU list for taskset ('' = no pinning)")
    args = ap.parse_args(argv)
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenarios {unknown}; known: {list(SCENARIOS)}")
    cores = args.cores or None
    if cores is not None and shutil.which("taskset") is None:
        ap.error("taskset not found: pass --cores '' to run without pinning")
    rows: dict[str, list[dict]] = {s: [] for s in args.scenarios}
    jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count)]
    for scen, seed in tqdm(jobs, desc="CLI runs", unit="scene"):
        scene = get_scene(scen, seed, args.cache)  # writes the scene folder if it is new
        rows[scen].append(run_cli(args.cache / f"{scen}_{seed}", scene.truth, cores))
    where = f"pinned to core(s) {cores}" if cores else "not pinned"
    print(f"\n## CLI benchmark: {args.count} scenes per scenario, seeds {args.seed}..{args.seed + args.count - 1}, "
          f"one process per pair, {where}\n")
    print("| scenario | success % | " + " | ".join(s[:-2] for s in STAGES) + " | process wall |")
    print("|" + "---|" * (3 + len(STAGES)))
    everything = [r for per in rows.values() for r in per]
    for name, per in list(rows.items()) + [("**all**", everything)]:
        succ = 100.0 * np.mean([r["ok"] for r in per])
        cells = []
        for st in STAGES:
            v = [r["timing"][st] for r in per if st in r["timing"]]
            cells.append(f"{1e3 * np.median(v):.1f}" if v else "-")
        wall = 1e3 * np.median([r["wall_s"] for r in per])
        print(f"| {name} | {succ:.0f} | " + " | ".join(cells) + f" | {wall:.0f} |")
    failed = [(s, r["error"][0]) for s, per in rows.items() for r in per if not r["ok"]]
    if failed:
        print("\nFailures:")
        for s, msg in failed:
            print(f"- {s}: {msg or 'length off by more than 5 %'}")
    print("\nAll times in ms: medians of the JSON timing (computation) and of the process wall time.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
