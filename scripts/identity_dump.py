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

"""Dump the detect JSON of a fixed set of synthetic scenes, or compare it with an earlier dump.

    python scripts/identity_dump.py OUT_DIR [--seeds 0 1] [--scenarios 1x tilted ...] [--cache DIR]
    python scripts/identity_dump.py OUT_DIR --compare REF_DIR

For every synthetic scenario (``suture_perception.synth.SCENARIOS``) and seed, the scene is generated
(``--cache`` keeps it on disk for the next run), ``detect`` runs on the stereo pair with the scene's
simulated clicks and default parameters, and the result JSON, as ``suture-perception detect`` prints
it, goes to ``OUT_DIR/<scenario>_<seed>.json`` with sorted keys. A scene that fails writes the
``{"ok": false, "error": ...}`` document the CLI would print. Timing values change from run to run: only
their keys are kept. With ``--compare REF_DIR`` every written file is compared with the file of the same
name in REF_DIR; each difference is printed (first differing JSON path) and the exit code is 1 if any.
Use it before and after a change meant to keep the output identical.

The 48 default scenes (seeds 0 and 1) reach only the first and nearer passes; ``EXTRA`` adds scenes that
reach the rarer paths (found by instrumenting ``detect`` on the 480 scenes of ``bench_stereo --count 20``
and on variants): ``strong_8`` the retry pass, then the rescue pass and its ridge check
(``left_pass._ridge_share``); ``frayed_1x_18`` the tip moved back to the stretch both views show
(``tip_views._right_at_depth``); ``cloth_25_0_haze`` (``0.4 I + 90`` on both images, as in
test_detect_stereo's haze test) the runner-up channel, max channel, haze and retry passes;
``dyed_0_heavy_haze`` (``0.2 I + 150``) the haze pass failing on its colour channel, then "haze, max
channel" (it fails too). No scene found reaches "second runner-up channel" (three colour channels of
about equal contrast, the first two failing). ``--no-extra`` leaves ``EXTRA`` out (for a reference
dump made without them); it is left out too when ``--seeds`` or ``--scenarios`` is given.
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402


EXTRA = (("strong", 8, None), ("frayed_1x", 18, None), ("cloth_25", 0, "haze"),  # (scenario, seed, variant)
         ("dyed", 0, "heavy_haze"))


def _hazy(scene, alpha: float, beta: float):
    """``scene`` with both images hazed: ``alpha I + beta``."""
    scene = copy.copy(scene)
    scene.left, scene.right = (cv2.convertScaleAbs(im, alpha=alpha, beta=beta) for im in (scene.left, scene.right))
    return scene


VARIANTS = {None: lambda scene: scene, "haze": lambda scene: _hazy(scene, 0.4, 90),
            "heavy_haze": lambda scene: _hazy(scene, 0.2, 150)}


def _detect():
    try:
        from suture_perception.pipeline.detect import detect
    except ModuleNotFoundError as exc:  # the flat layout before the subpackages
        if exc.name not in ("suture_perception.pipeline", "suture_perception.pipeline.detect"):
            raise
        import importlib
        detect = importlib.import_module("suture_perception.detect").detect
    return detect


def get_scene(scenario: str, seed: int, cache: Path | None):
    """Scene ``seed`` of ``scenario``; one whose calibration files are not in metres is read back from them."""
    from suture_perception.synth import generate_scene, load_scene

    if cache is not None:
        d = cache / f"{scenario}_{seed}"
        if not (d / "truth.json").is_file():
            generate_scene(scenario, seed).save(d)
        return load_scene(d)
    scene = generate_scene(scenario, seed)
    if scene.calibration_unit != "m":
        with tempfile.TemporaryDirectory() as tmp:
            return load_scene(scene.save(Path(tmp) / "scene"))
    return scene


def scene_json(scene, params) -> dict:
    """The CLI's JSON for ``scene`` with its clicks; timing reduced to its keys."""
    from suture_perception.errors import SuturePerceptionError

    clicks = scene.truth["clicks"]
    try:
        doc = _detect()(scene.left, clicks["tip"], clicks["grasp"], params, right=scene.right,
                        calib=scene.calib).to_json()
    except SuturePerceptionError as exc:
        return {"ok": False, "error": str(exc)}
    doc["timing"] = sorted(doc.get("timing", {}))
    return doc


def first_difference(a, b, path: str = "$") -> str | None:
    """The JSON path of the first difference between ``a`` and ``b`` with both values, or None."""
    if type(a) is not type(b):
        return f"{path}: {a!r} != {b!r}"
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                return f"{path}.{k}: only in {'new' if k in a else 'reference'}"
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    return None if a == b else f"{path}: {a!r} != {b!r}"


def main(argv=None) -> int:
    from suture_perception.params import load_params
    from suture_perception.synth import SCENARIOS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Example: identity_dump.py /tmp/ref --cache /tmp/scenes; change the code; "
                                        "identity_dump.py /tmp/new --cache /tmp/scenes --compare /tmp/ref")
    ap.add_argument("out", type=Path, help="folder for the JSON files (created)")
    ap.add_argument("--compare", type=Path, metavar="REF_DIR", help="report every difference from this earlier dump")
    ap.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds per scenario (default 0 1)")
    ap.add_argument("--scenarios", nargs="+", default=None, choices=list(SCENARIOS), metavar="SCENARIO",
                    help="default: every synthetic scenario")
    ap.add_argument("--no-extra", action="store_true", help="without the scenes of EXTRA (docstring)")
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping the generated scenes between runs")
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cv2.setNumThreads(1)
    params = load_params(args.params)
    extra = () if args.no_extra or args.seeds or args.scenarios else EXTRA
    cases = [(sc, seed, None) for sc in args.scenarios or SCENARIOS for seed in args.seeds or (0, 1)] + list(extra)
    n_diff = n = 0
    for scenario, seed, variant in cases:
        name = f"{scenario}_{seed}{'_' + variant if variant else ''}.json"
        doc = scene_json(VARIANTS[variant](get_scene(scenario, seed, args.cache)), params)
        text = json.dumps(doc, sort_keys=True, indent=1) + "\n"
        (args.out / name).write_text(text, encoding="utf-8")
        n += 1
        if args.compare is None:
            continue
        ref = args.compare / name
        diff = ("missing in the reference" if not ref.is_file()
                else first_difference(doc, json.loads(ref.read_text(encoding="utf-8"))))
        if diff:
            n_diff += 1
            print(f"DIFF {name}: {diff}")
    if args.compare is not None:
        print(f"{n} scenes compared with {args.compare}: {n_diff} differ")
    else:
        print(f"{n} scenes written to {args.out}")
    return 1 if n_diff else 0


if __name__ == "__main__":
    sys.exit(main())
