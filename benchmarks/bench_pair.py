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

"""Paired speed comparison of two checkouts of this package, in one process.

    python benchmarks/bench_pair.py --old DIR [--new DIR] --cache DIR [--count 10] [--reps 2]
        [--scenarios heart_132 1x ...] [--seed 0]

A shared machine's speed drifts by up to 1.5x within minutes, so two runs of ``bench_stereo.py`` at
different times do not compare code. Here both checkouts (``--old``, e.g. a ``git worktree`` of an
earlier commit, and ``--new``, default this one) are imported side by side under different
package names; on every scene their stereo ``detect`` runs back to back, in alternating order,
``--reps`` times (after one warm-up pass), and each stage is compared by the median of the
per-scene differences. The virtual points are built beforehand (``setup`` is not compared).
Scenes come from ``--cache`` (generated there when missing, as in ``bench_stereo.py``; each
checkout loads its own copy); OpenCV and BLAS on one thread. Prints a Markdown table: per scenario and stage the old and
new medians and the median paired difference (ms, wall clock; ``cpu``: process CPU time).
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_stereo import get_scene  # noqa: E402

STAGES = ("binarize_s", "contour_s", "ccic_s", "keypoints_s", "right_tip_s", "ipdic_s", "reconstruction_s",
          "total_s", "cpu")


def load_checkout(root: Path, name: str) -> dict:
    """The ``suture_perception`` package of checkout ``root`` imported as ``name``: its modules
    ``detect``, ``ipdic``, ``params``, ``synth``."""
    pkg = root / "suture_perception"
    if not (pkg / "__init__.py").is_file():
        raise SystemExit(f"bench_pair: {root} is not a checkout of this package")
    spec = importlib.util.spec_from_file_location(name, pkg / "__init__.py", submodule_search_locations=[str(pkg)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    # each module at its place in the subpackages (``pipeline/``, ``stereo/``), else in a flat older checkout
    places = {"detect": ("pipeline.detect", "detect"), "ipdic": ("stereo.rig_geometry", "ipdic"),
              "params": ("params",), "synth": ("synth",)}
    return {m: _first_module(name, paths) for m, paths in places.items()}


def _first_module(package: str, paths: tuple):
    """The first of ``package``'s modules ``paths`` that exists."""
    for i, path in enumerate(paths):
        try:
            return importlib.import_module(f"{package}.{path}")
        except ModuleNotFoundError:
            if i == len(paths) - 1:
                raise


def timed_detect(code: dict, params, scene) -> dict:
    """Stage times (s) of one stereo detect, plus its process CPU time as ``cpu``."""
    tr = scene.truth
    cpu = time.process_time()
    result = code["detect"].detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params,
                                   right=scene.right, calib=scene.calib)
    return dict(result.timing, cpu=time.process_time() - cpu)


def main(argv=None) -> int:
    from suture_perception.synth import SCENARIOS

    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True, help="checkout to compare against")
    ap.add_argument("--new", type=Path, default=here, help="checkout compared (default: this one)")
    ap.add_argument("--cache", type=Path, required=True, help="folder of generated scenes")
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--scenarios", nargs="+", default=["heart_132", "circle_132", "crossing", "1x", "2x"])
    args = ap.parse_args(argv)
    unknown = [s for s in args.scenarios if s not in SCENARIOS]
    if unknown:
        ap.error(f"unknown scenarios {unknown}; known: {list(SCENARIOS)}")
    cv2.setNumThreads(1)
    code = {"old": load_checkout(args.old.resolve(), "_sp_old"), "new": load_checkout(args.new.resolve(), "_sp_new")}
    params = {k: c["params"].load_params(None) for k, c in code.items()}
    print(f"## Paired speed: old = {args.old}, new = {args.new}; {args.count} scenes x {args.reps} repetitions\n")
    print("median old -> new (median paired difference), ms\n")
    print("| scenario | " + " | ".join(s.removesuffix("_s") for s in STAGES) + " |")
    print("|---|" + "---|" * len(STAGES))
    for scenario in args.scenarios:
        dirs = [args.cache / f"{scenario}_{args.seed + i}" for i in range(args.count)]
        for i in range(args.count):
            get_scene(scenario, args.seed + i, args.cache)  # generated into the cache when missing
        # each checkout loads its own copy of a scene (``detect`` checks the calibration's class)
        mine = {k: [c["synth"].load_scene(d) for d in dirs] for k, c in code.items()}
        for k, c in code.items():
            for s in mine[k]:
                c["ipdic"].stereo_geometry(s.calib, params[k].ipdic)
        rows = {"old": [], "new": []}
        for rep in tqdm(range(args.reps + 1), desc=scenario, file=sys.stderr, leave=False):
            for j in range(args.count):
                for k in ("old", "new") if (rep + j) % 2 == 0 else ("new", "old"):
                    t = timed_detect(code[k], params[k], mine[k][j])
                    if rep:  # the first pass warms up
                        rows[k].append(t)
        cells = []
        for stage in STAGES:
            old = np.array([r.get(stage, 0.0) for r in rows["old"]]) * 1e3
            new = np.array([r.get(stage, 0.0) for r in rows["new"]]) * 1e3
            cells.append(f"{np.median(old):.1f} -> {np.median(new):.1f} ({np.median(new - old):+.1f})")
        print(f"| {scenario} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
