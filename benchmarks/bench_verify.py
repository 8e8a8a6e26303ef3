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

"""Self-check benchmark: is a result that passes verification right, and is a right one passed?

    python benchmarks/bench_verify.py [--count 10] [--seed 0] [--scenarios ...] [--variants ...]
        [--cache DIR] [--records OUT.json] [--from-records IN.json ...] [--params P.yaml]
        [--ucsd DIR [--ucsd-seeds 5] [--no-synthetic]] [--store DIR]

Every synthetic scenario (``bench_stereo.get_scene``, seeds ``seed..seed+count-1``) is detected in
variants (``VARIANTS``) of its pair: as rendered, with a glint (a bright stripe) or a cut painted across
the right thread only (the left image untouched: the right match may stop at the break), after image
degradations of ``bench_robustness``, with clicks on or next to the thread (``bench_clicks.near_clicks``)
and with clicks on no thread (``bench_false_clicks.off_thread_clicks``: any detection is wrong).
Against the truth (``synth.grasp_truth``): a detection is *wrong* when its 3D grasp is more than 2 mm from
the true one (or it came from off-thread clicks), *correct* when within 1 mm with the tip-to-grasp
length within 3 %. For each ``verify.min_confidence`` of ``THRESHOLDS`` the check values stored per
detection are judged again (``verify.judge``): passed results, silent wrong ones (passed and wrong),
false alarms (correct and rejected). ``--records`` keeps the per-detection values so that
``--from-records`` can rescore other levels (``--params``) without detecting again; ``--store DIR``
keeps what each detection passed to ``verify`` (pickles, the images only where they are not the
variant's own), and ``--from-records ... --store DIR`` runs the current checks on them again (a
changed check, not only its levels, without detecting again; the synthetic variants are rebuilt from
the scene cache). Timing: median of ``verify_s`` and of ``total_s`` over the detections of the
rendered pairs.

``--ucsd DIR`` adds the public UCSD sets (``bench_public``: its scenes, calibration, clicks and scores;
``--ucsd-seeds`` click draws per scene), scored by the same verdict: on the simulated set, in units
that are not metric, wrong is a 3D grasp more than 2 % of the true tip-to-grasp length from the truth
and correct within 1 % with the length within 3 %; the real set has no 3D truth: wrong is a right
key point more than 2 px from the right thread's centreline or its left point's row; correct only
when 2 px of disparity move the grasp at most 1 mm (``real_correct``), which the real rig's 5.9 mm
baseline never allows (2 px is 8-12 mm of depth there): its results within 2 px are counted apart
("right in 2D"), not as correct.
Nothing of the dataset is written unless ``--records``/``--store`` name a place for it (keep those
out of the repository).
"""
from __future__ import annotations

import argparse
import copy
import json
import pickle
import time
import os
import sys
from dataclasses import replace
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench_clicks import near_clicks  # noqa: E402
from bench_false_clicks import off_thread_clicks  # noqa: E402
from bench_robustness import DEGRADATIONS  # noqa: E402
from bench_stereo import get_scene, reference_ms  # noqa: E402
import suture_perception.pipeline.detect as detect_mod  # noqa: E402
from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.errors import SuturePerceptionError  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.synth import SCENARIOS, grasp_truth  # noqa: E402
from suture_perception.params import VerifyConfig  # noqa: E402
from suture_perception.stereo.verify import judge  # noqa: E402

WRONG_MM, CORRECT_MM, CORRECT_LENGTH = 2.0, 1.0, 0.03
WRONG_PCT, CORRECT_PCT = 2.0, 1.0  # the same for data without a metric unit, in % of the thread's length
THRESHOLDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def _stretch(truth: dict, rng: np.random.Generator, length_widths: tuple[float, float]):
    """A random stretch of the right centreline between 25 % and 75 % of the tip-to-grasp part:
    (centre, unit tangent, length along the thread in px, thread width in px)."""
    uv = np.asarray(truth["centreline_right"], float)[: int(truth["grasp_index"]) + 1]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    at = rng.uniform(0.25, 0.75) * s[-1]
    i = int(np.clip(np.searchsorted(s, at), 1, len(uv) - 2))
    t = uv[i + 1] - uv[i - 1]
    w = float(truth["thread_width_px"])
    return uv[i], t / np.linalg.norm(t), rng.uniform(*length_widths) * w, w


def _box_mask(shape, centre, tangent, length, across) -> np.ndarray:
    normal = np.array([-tangent[1], tangent[0]])
    corners = [centre + a * 0.5 * length * tangent + b * 0.5 * across * normal for a, b in
               ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    mask = np.zeros(shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.round(np.array(corners) * 16).astype(np.int32), 1, cv2.LINE_AA, 4)
    return mask


def glint(right: np.ndarray, truth: dict, rng: np.random.Generator) -> np.ndarray:
    """A specular glint across the right thread: a near-white stripe 1.5-4 widths long, on the thread only."""
    c, t, length, w = _stretch(truth, rng, (1.5, 4.0))
    mask = _box_mask(right.shape, c, t, length, 1.3 * w).astype(bool)
    out = right.copy()
    out[mask] = (0.15 * out[mask] + 0.85 * 245).astype(np.uint8)
    return out


def cut(right: np.ndarray, truth: dict, rng: np.random.Generator) -> np.ndarray:
    """The right thread cut: a stretch 1-3 widths long replaced by the surrounding background."""
    c, t, length, w = _stretch(truth, rng, (1.0, 3.0))
    return cv2.inpaint(right, _box_mask(right.shape, c, t, length, 3.0 * w), 3, cv2.INPAINT_TELEA)


def _degraded(name):
    fn = DEGRADATIONS[name][1]
    return lambda scene, rng: (*fn(scene.left, scene.right, scene.seed), scene.truth)


def _near(tip_px, grasp_px):
    return lambda scene, rng: (scene.left, scene.right,
                               near_clicks(scene.truth, tip_px, grasp_px, rng.choice([-1, 1]), scene.seed))


def _off_thread(scene, rng):
    tip, grasp = off_thread_clicks(rng, np.asarray(scene.truth["centreline_left"]), scene.left.shape[:2])
    return scene.left, scene.right, dict(scene.truth, clicks={"tip": tip.tolist(), "grasp": grasp.tolist()},
                                         off_thread=True)


# name -> (scene, rng) -> (left, right, truth with the clicks)
VARIANTS = {
    "none": lambda scene, rng: (scene.left, scene.right, scene.truth),
    "glint": lambda scene, rng: (scene.left, glint(scene.right, scene.truth, rng), scene.truth),
    "cut": lambda scene, rng: (scene.left, cut(scene.right, scene.truth, rng), scene.truth),
    **{d: _degraded(d) for d in ("jpeg20", "blur1.5", "haze0.4", "right0.6", "noise12")},
    "clicks_near": _near(5.0, 3.0),
    "off_thread": _off_thread,
}


class VerifyInputs:
    """Keeps what ``detect`` passed to ``verify`` in its last call (the result as it was then, the
    images, calibration, parameters, grasp click and tip click), so that ``--reverify`` can run the current
    checks on a stored detection without detecting again."""

    def __init__(self):
        self.args = None
        self._verify = detect_mod.verify

    def __enter__(self):
        def wrapped(result, left, right, calib, params, grasp_click=None, tip_click=None):
            self.args = (copy.deepcopy(result), left, right, calib, params, grasp_click, tip_click)
            return self._verify(result, left, right, calib, params, grasp_click, tip_click)

        detect_mod.verify = wrapped
        return self

    def __exit__(self, *exc):
        detect_mod.verify = self._verify

    def save(self, path: Path, left: np.ndarray | None = None, right: np.ndarray | None = None) -> None:
        """Pickle the inputs to ``path``; the images only where they are not ``left``/``right``
        (reduced by the working scale, or with the black level removed; always without them)."""
        res, lv, rv, calib, params, click, tip_click = self.args
        same = [b is not None and a.shape == b.shape and np.array_equal(a, b) for a, b in ((lv, left), (rv, right))]
        images = [None if s else im for s, im in zip(same, (lv, rv))]
        chosen = {"binarize__channel": params.binarize.channel, "binarize__min_peak": params.binarize.min_peak}
        path.write_bytes(pickle.dumps((res, images, calib, chosen, click, tip_click),
                                      protocol=pickle.HIGHEST_PROTOCOL))


def record(scene, variant: str, params, rng, store: Path | None = None) -> dict:
    """One detection of a variant of ``scene``: check values, grasp error (mm), length error, timing;
    with ``store`` the verification inputs go to ``store/<scenario>_<seed>_<variant>.pkl``."""
    left, right, truth = VARIANTS[variant](scene, rng)
    out = {"scenario": scene.scenario, "seed": scene.seed, "variant": variant, "detected": False}
    try:
        with VerifyInputs() as inputs:
            res = detect(left, truth["clicks"]["tip"], truth["clicks"]["grasp"], params, right=right,
                         calib=scene.calib)
    except SuturePerceptionError as exc:
        out["error"] = str(exc)
        return out
    if store is not None:
        inputs.save(store / f"{scene.scenario}_{scene.seed}_{variant}.pkl", left, right)
    out.update(detected=True, values={n: c.value for n, c in res.verdict.checks.items()},
               verify_s=res.timing.get("verify_s"), total_s=res.timing["total_s"])
    if truth.get("off_thread"):
        out.update(grasp_mm=float("inf"), len_pct=float("inf"))
        return out
    g = grasp_truth(truth)
    out["grasp_mm"] = float(np.linalg.norm(res.grasp_pose.position - np.asarray(g["point"]))) * 1e3
    out["len_pct"] = abs(res.length - g["length"]) / g["length"] * 100.0
    return out


def reverify(records: list[dict], store: Path, cache: Path | None, params) -> None:
    """The check values of the stored detections (``--store``) again, with the current ``verify`` and
    its levels in ``params``: the variant's images rebuilt from the scene (same seeds), the
    detection's own binarize channel and peak kept."""
    from suture_perception.stereo.verify import verify

    scenes: dict = {}
    for r in tqdm([r for r in records if r["detected"]], desc="reverify", unit="result"):
        res, images, calib, stored, click, *tip_click = pickle.loads(
            (store / f"{r['scenario']}_{r['seed']}_{r['variant']}.pkl").read_bytes())
        if any(im is None for im in images):  # a synthetic scene's variant: rebuilt
            key = (r["scenario"], r["seed"])
            if key not in scenes:
                scenes = {key: get_scene(r["scenario"], r["seed"], cache)}
            rng = np.random.default_rng([r["seed"], list(VARIANTS).index(r["variant"]), 16])
            images = [im if im is not None else base for im, base
                      in zip(images, VARIANTS[r["variant"]](scenes[key], rng)[:2])]
        left, right = images
        p = params.replace(**stored)
        t = time.perf_counter()
        verdict = verify(res, left, right, calib, p, click, *tip_click)
        r["reverify_s"] = time.perf_counter() - t
        r["values"] = {n: c.value for n, c in verdict.checks.items()}


def depth_per_px(res, calib) -> float:
    """Depth change of the grasp per pixel of disparity, Z^2 / (f B), in the calibration's unit."""
    return float(res.points[-1, 2]) ** 2 / calib.focal_baseline


def real_correct(right_ok: bool, per_px: float) -> bool:
    """A real-set result (2D truth only, metres) is correct when its right key points are within
    ``bench_public.RIGHT_PX`` of the right thread and that many pixels of disparity move the grasp
    at most ``CORRECT_MM``: only then does the 2D truth show the 3D grasp within the correct tolerance."""
    from bench_public import RIGHT_PX

    return bool(right_ok) and RIGHT_PX * per_px <= CORRECT_MM * 1e-3


def public_records(root: Path, seeds: list[int], params, store: Path | None) -> list[dict]:
    """Detections of the UCSD sets (``bench_public``: its scenes, clicks and scores; ``seeds`` vary the
    clicks and grasp targets), labelled as the module docstring says: scenario ``ucsd_simulated`` or
    ``ucsd_real``, variant the scene's name."""
    from bench_public import real_cases, score as public_score, simulated_cases

    out = []
    for seed in seeds:
        for name, simulated, cases in (("simulated", True, simulated_cases), ("real", False, real_cases)):
            for case in cases(root, seed, None, params.calibration.translation_unit):
                r = {"scenario": f"ucsd_{name}", "seed": seed, "variant": case.name, "detected": False}
                tr = case.truth
                try:
                    with VerifyInputs() as inputs:
                        res = detect(case.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params,
                                     right=case.right, calib=case.calib)
                except SuturePerceptionError as exc:
                    out.append(dict(r, error=str(exc)))
                    continue
                if store is not None:
                    inputs.save(store / f"{r['scenario']}_{seed}_{case.name}.pkl")
                s = public_score(case, res, simulated)
                if simulated:  # no metric unit: per cent of the true tip-to-grasp length
                    wrong = s["grasp3d_pct"] > WRONG_PCT
                    correct = s["grasp3d_pct"] <= CORRECT_PCT and s["len_pct"] <= CORRECT_LENGTH * 100
                else:  # no 3D truth: the right key points on the right thread, in its rows
                    r["depth_per_px"] = depth_per_px(res, case.calib)
                    wrong, correct = not s["right_ok"], real_correct(s["right_ok"], r["depth_per_px"])
                    r["right_2d"] = bool(s["right_ok"])
                r.update(detected=True, values={n: c.value for n, c in res.verdict.checks.items()},
                         verify_s=res.timing.get("verify_s"), total_s=res.timing["total_s"],
                         wrong=bool(wrong), correct=bool(correct), **{k: s[k] for k in s if k != "right_ok"})
                out.append(r)
    return out


def labels(r: dict) -> tuple[bool, bool]:
    """(wrong, correct) of a detection record against the truth (module docstring)."""
    if "wrong" in r:  # public data: labelled when it ran
        return r["wrong"], r["correct"]
    return (r["grasp_mm"] > WRONG_MM,
            r["grasp_mm"] <= CORRECT_MM and r["len_pct"] <= CORRECT_LENGTH * 100)


def score(records: list[dict], cfg: VerifyConfig) -> dict:
    """Counts at ``cfg``: detections, wrong, correct, passed, silent wrong, false alarms."""
    n = dict.fromkeys(("detected", "wrong", "correct", "passed", "silent_wrong", "silent_off_thread",
                       "false_alarms"), 0)
    for r in records:
        if not r["detected"]:
            continue
        ok = judge(r["values"], cfg).ok
        wrong, correct = labels(r)
        n["detected"] += 1
        n["wrong"] += wrong
        n["correct"] += correct
        n["passed"] += ok
        n["silent_wrong"] += ok and wrong
        n["silent_off_thread"] += ok and r["variant"] == "off_thread"
        n["false_alarms"] += correct and not ok
    return n


def roc_table(records: list[dict], cfg: VerifyConfig) -> str:
    lines = ["| min_confidence | passed | silent wrong | of which off-thread clicks | silent wrong per 500 passed "
             "| the same without off-thread clicks | false alarms | false alarms (% of correct) |",
             "|---|---|---|---|---|---|---|---|"]
    for thr in THRESHOLDS:
        n = score(records, replace(cfg, min_confidence=thr))
        per500 = 500.0 * n["silent_wrong"] / max(n["passed"], 1)
        stereo = n["silent_wrong"] - n["silent_off_thread"]
        per500_stereo = 500.0 * stereo / max(n["passed"] - n["silent_off_thread"], 1)
        fa = 100.0 * n["false_alarms"] / max(n["correct"], 1)
        lines.append(f"| {thr:.1f} | {n['passed']} | {n['silent_wrong']} | {n['silent_off_thread']} | {per500:.2f} | "
                     f"{per500_stereo:.2f} | {n['false_alarms']} | {fa:.1f} |")
    return "\n".join(lines)


def group_table(records: list[dict], cfg: VerifyConfig, key: str) -> str:
    lines = [f"| {key} | detected | wrong | correct | passed | silent wrong | false alarms |",
             "|---|---|---|---|---|---|---|"]
    for k in dict.fromkeys(r[key] for r in records):
        n = score([r for r in records if r[key] == k], cfg)
        lines.append(f"| {k} | {n['detected']} | {n['wrong']} | {n['correct']} | {n['passed']} | "
                     f"{n['silent_wrong']} | {n['false_alarms']} |")
    return "\n".join(lines)


def failed_checks_table(records: list[dict], cfg: VerifyConfig) -> str:
    """How often each check fails on wrong and on correct detections."""
    lines = ["| check | fails on wrong | fails on correct |", "|---|---|---|"]
    counts: dict = {}
    for r in records:
        if not r["detected"]:
            continue
        wrong, correct = labels(r)
        for name in judge(r["values"], cfg).failed:
            c = counts.setdefault(name, [0, 0])
            c[0] += wrong
            c[1] += correct
    for name, (w, c) in counts.items():
        lines.append(f"| {name} | {w} | {c} |")
    return "\n".join(lines)


def data_set(r: dict) -> str:
    """``synthetic`` or the public set (``ucsd_simulated``, ``ucsd_real``) of a record."""
    return "synthetic" if r["scenario"] in SCENARIOS else r["scenario"]


def set_table(records: list[dict], cfg: VerifyConfig) -> str:
    """Per data set: passed, silent wrong (per 500 passed), false alarms (% of correct)."""
    lines = ["| set | detected | wrong | correct | passed | silent wrong | per 500 passed | the same without "
             "off-thread clicks | false alarms | % of correct |", "|---|---|---|---|---|---|---|---|---|---|"]
    for k in dict.fromkeys(data_set(r) for r in records):
        n = score([r for r in records if data_set(r) == k], cfg)
        stereo = 500.0 * (n["silent_wrong"] - n["silent_off_thread"]) / max(n["passed"] - n["silent_off_thread"], 1)
        lines.append(f"| {k} | {n['detected']} | {n['wrong']} | {n['correct']} | {n['passed']} | "
                     f"{n['silent_wrong']} | {500.0 * n['silent_wrong'] / max(n['passed'], 1):.2f} | {stereo:.2f} | "
                     f"{n['false_alarms']} | {100.0 * n['false_alarms'] / max(n['correct'], 1):.1f} |")
    return "\n".join(lines)


def false_alarm_table(records: list[dict], cfg: VerifyConfig) -> str:
    """The false alarms by the set of checks that refused them, per data set."""
    sets = list(dict.fromkeys(data_set(r) for r in records))
    counts: dict = {}
    for r in records:
        if r["detected"] and labels(r)[1]:
            failed = judge(r["values"], cfg).failed
            if failed:
                row = counts.setdefault(", ".join(failed), dict.fromkeys(sets, 0))
                row[data_set(r)] += 1
    lines = ["| failed checks | " + " | ".join(sets) + " |", "|---" * (len(sets) + 1) + "|"]
    for name, row in sorted(counts.items(), key=lambda kv: -sum(kv[1].values())):
        lines.append(f"| {name} | " + " | ".join(str(row[k]) for k in sets) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="folder keeping generated scenes")
    ap.add_argument("--params", type=Path, default=None, help="parameter overrides (YAML)")
    ap.add_argument("--records", type=Path, default=None, help="write the per-detection records (JSON)")
    ap.add_argument("--from-records", type=Path, nargs="+", default=None, help="rescore stored records")
    ap.add_argument("--ucsd", type=Path, default=None, help="the UCSD dataset's data/ folder: its sets too")
    ap.add_argument("--ucsd-seeds", type=int, default=5, help="click draws per UCSD scene (bench_public --seed)")
    ap.add_argument("--synthetic", action=argparse.BooleanOptionalAction, default=True,
                    help="the synthetic scenarios (--no-synthetic: only the public sets)")
    ap.add_argument("--store", type=Path, default=None,
                    help="folder for each detection's verification inputs (pickles; with --from-records: "
                         "run the current checks on them again)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    params = load_params(args.params)
    cfg = params.verify
    if args.store:
        args.store.mkdir(parents=True, exist_ok=True)
    refs = ()
    if args.from_records:
        records = [r for p in args.from_records for r in json.loads(p.read_text())]
        if args.store:
            reverify(records, args.store, args.cache, params)
            if args.records:
                args.records.write_text(json.dumps(records))
    else:
        refs = (reference_ms(),)
        records = []
        jobs = [(s, args.seed + i) for s in args.scenarios for i in range(args.count) if args.synthetic]
        for scen, seed in tqdm(jobs, desc="scenes", unit="scene"):
            scene = get_scene(scen, seed, args.cache)
            for variant in args.variants:
                rng = np.random.default_rng([seed, list(VARIANTS).index(variant), 16])
                records.append(record(scene, variant, params, rng, args.store))
        if args.ucsd is not None:
            records += public_records(args.ucsd, list(range(args.seed, args.seed + args.ucsd_seeds)), params,
                                      args.store)
        refs += (reference_ms(),)
        if args.records:
            args.records.write_text(json.dumps(records))
    print(f"\n## Verification: {len(records)} runs, {sum(r['detected'] for r in records)} detections\n")
    if refs:
        print(f"Machine reference workload (``bench_stereo.reference_ms``): {refs[0]:.1f} ms before, "
              f"{refs[1]:.1f} ms after.\n")
    print(f"Wrong: 3D grasp > {WRONG_MM:g} mm from the truth (or off-thread clicks); correct: within "
          f"{CORRECT_MM:g} mm and length within {CORRECT_LENGTH:.0%}.\n")
    print(roc_table(records, cfg) + "\n")
    print(f"### At min_confidence {cfg.min_confidence:g}, per data set\n")
    print(set_table(records, cfg) + "\n")
    print(f"### At min_confidence {cfg.min_confidence:g}, per scenario\n")
    print(group_table(records, cfg, "scenario") + "\n")
    print(f"### At min_confidence {cfg.min_confidence:g}, per variant\n")
    print(group_table([r for r in records if r["scenario"] in SCENARIOS], cfg, "variant") + "\n")
    flat = [r for r in records if r.get("right_2d")]
    if flat:
        print(f"UCSD real set: {len(flat)} results right in 2D (every right key point within 2 px), "
              f"{sum(not judge(r['values'], cfg).ok for r in flat)} of them rejected; not counted as correct: "
              f"2 px of disparity move their grasps {1e3 * min(r['depth_per_px'] for r in flat) * 2:.0f}-"
              f"{1e3 * max(r['depth_per_px'] for r in flat) * 2:.0f} mm.\n")
    print(f"### Failed checks at min_confidence {cfg.min_confidence:g}\n")
    print(failed_checks_table(records, cfg) + "\n")
    print(f"### False alarms by the checks that refused them (min_confidence {cfg.min_confidence:g})\n")
    print(false_alarm_table(records, cfg) + "\n")
    base = [r for r in records if r["detected"] and r["variant"] == "none" and r.get("verify_s") is not None]
    if base:
        v = 1e3 * np.array([r["verify_s"] for r in base])
        print(f"Verification time on the rendered pairs ({len(base)} detections): median {np.median(v):.2f} ms, "
              f"90th percentile {np.percentile(v, 90):.2f} ms; median detect (verification included) "
              f"{1e3 * np.median([r['total_s'] for r in base]):.1f} ms.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
