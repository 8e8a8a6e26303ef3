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

"""Tracking benchmark: the node's tracking (``ros.operator.Operator`` + ``detect``) over rendered motion.

    python benchmarks/bench_tracking.py [--count 5] [--seed 0] [--scenarios 1x] [--cache DIR] [--reference]
        [--params P.yaml] [--why]

Each sequence is ``synth.motion.generate_motion(scenario, seed)`` (15 Hz: slide with a motion-blurred
frame, lift and swing, two drops of 100-150 px, an instrument over a stretch, a far drop of 230-320 px).
It runs in this process, as the node runs it with ``node.tracking`` on (``ros.operator_job.detect_job``: the same
seeds, search regions, grasp by arc length, gates and self-check), without DDS: deterministic. The
operator clicks the first frame's truth clicks; after ``lost`` it clicks again on the next frame (that
frame's truth clicks: the grasp click designates about the same point of the thread).

Truth per frame (``synth.motion.grasp_at_arc``): the clicked grasp point (``synth.grasp_truth`` of the
clicked frame) by 3D arc length from the tip.
A published Path is *false* when its grasp or its tip is more than ``FALSE_MM`` from the truth (wrong
thread or wrong stretch), *good* when the grasp is within 1 mm and the length within 3 %. Smooth frames:
slide, blur, swing, rest and occluded frames before the far drop, less the two frames that start at each
drop. A drop is re-acquired within 2 frames when the drop frame or the next one has a good Path; it
counts only when tracking was on when it happened. ``--reference``: every frame is also detected from its
own truth clicks (no tracking), the share a fresh click on each frame would give. ``--why``: one line per
smooth frame without a good Path and per drop (``why_lines``: what was published or why nothing was, and
for a result its self-check or a tracking gate (``ImplausibleStepError``) refused, how far off its grasp and
length were and, for a ``grasp_patch`` refusal, that check's value at the true grasp: ``truth_patch``, with a
tracked frame's check, ``track_depth.tracked_check``).
Progress on stderr, the table on stdout.
"""
from __future__ import annotations

import argparse
import os
import pickle
import sys
from dataclasses import dataclass
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from suture_perception.pipeline.detect import detect  # noqa: E402
from suture_perception.errors import InputError, NotFoundError  # noqa: E402
from suture_perception.ros.operator import Click, ImplausibleStepError, Operator  # noqa: E402
from suture_perception.ros.operator_job import detect_job  # noqa: E402
from suture_perception.ros.track_depth import tracked_check  # noqa: E402
from suture_perception.params import load_params  # noqa: E402
from suture_perception.stereo.verify import LowConfidenceError, check_levels  # noqa: E402
from suture_perception.stereo.verify_grasp import grasp_patch_interval, grasp_sine, grasp_tolerance  # noqa: E402
from suture_perception.synth import grasp_truth  # noqa: E402
from suture_perception.synth.motion import RATE_HZ, generate_motion, grasp_at_arc  # noqa: E402

FALSE_MM, GOOD_MM, GOOD_LENGTH = 3.0, 1.0, 0.03
PERIOD_NS = int(round(1e9 / RATE_HZ))
SMOOTH = ("slide", "blur", "swing", "rest", "occluded")


@dataclass
class TrackFrame:
    """What the node's worker has of one synchronised pair."""

    stamp_ns: int
    arrival: float
    left: np.ndarray
    right: np.ndarray
    calib: object


@dataclass
class Record:
    phase: str
    event: str | None
    tracking: bool          # tracking was on when this frame came (not lost, not clicked on it)
    clicked: bool = False   # the operator clicked on this frame
    published: bool = False
    length_err: float = float("nan")  # relative
    grasp_mm: float = float("nan")
    tip_mm: float = float("nan")
    error: str = ""
    clicked_good: bool | None = None  # reference: a detection from this frame's own clicks is verified and good
    refused_mm: float = float("nan")  # grasp error of a result the self-check or a tracking gate refused
    refused_length: float = float("nan")  # its length error (relative)
    refused_patch: bool = False       # that refusal failed grasp_patch
    truth_patch: float = float("nan")  # grasp_patch's value at the true grasp (pixel and depth) of that frame
    truth_refused: bool = False       # that value fails the check

    @property
    def false(self) -> bool:
        return self.published and (self.grasp_mm > FALSE_MM or self.tip_mm > FALSE_MM)

    @property
    def good(self) -> bool:
        return self.published and self.grasp_mm <= GOOD_MM and self.length_err <= GOOD_LENGTH


def sequence(scenario: str, seed: int, cache: Path | None) -> list:
    """``generate_motion(scenario, seed)``, kept in ``cache`` (pickle) when given; a cached file this checkout
    cannot read (its classes moved) is rendered again."""
    path = cache / f"motion_{scenario}_{seed}.pkl" if cache is not None else None
    if path is not None and path.exists():
        try:
            with open(path, "rb") as fh:
                return pickle.load(fh)
        except (pickle.UnpicklingError, EOFError, ImportError, AttributeError):  # another checkout's: render again
            pass
    frames = generate_motion(scenario, seed)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            pickle.dump(frames, fh)
    return frames


def _click(op: Operator, frame: TrackFrame, tip, grasp):
    op.add_click(Click(float(tip[0]), float(tip[1]), frame.stamp_ns, frame.arrival))
    op.add_click(Click(float(grasp[0]), float(grasp[1]), frame.stamp_ns, frame.arrival))
    job, _ = op.target_job(frame.arrival, [frame], frame.stamp_ns)
    return job


def _score(rec: Record, result, truth: dict, grasp: dict) -> None:
    rec.published = True
    rec.length_err = abs(float(result.length) - grasp["length"]) / grasp["length"]
    rec.grasp_mm = 1e3 * float(np.linalg.norm(np.asarray(result.grasp_pose.position) - grasp["point"]))
    rec.tip_mm = 1e3 * float(np.linalg.norm(np.asarray(result.points[0]) - truth["tip"]))


def clicked_reference(frames: list, params, records: list[Record]) -> None:
    """``Record.clicked_good`` of every frame: the static detector with that frame's own truth clicks (what
    clicking each frame anew would give, the bound for tracking on these images)."""
    for k, (mf, rec) in enumerate(zip(frames, records)):
        sc = mf.scene
        op = Operator(params.replace(node__tracking=False))
        frame = TrackFrame(k * PERIOD_NS + 1, k / RATE_HZ, sc.left, sc.right, sc.calib)
        job = _click(op, frame, sc.truth["clicks"]["tip"], sc.truth["clicks"]["grasp"])
        ref = Record(mf.phase, mf.event, tracking=False)
        try:
            _score(ref, detect_job(op, job, detect, params), sc.truth, grasp_truth(sc.truth))
        except (InputError, NotFoundError):
            pass
        rec.clicked_good = ref.good


def run_sequence(frames: list, params) -> list[Record]:
    """Track one motion sequence; one ``Record`` per frame."""
    op, arc, records = Operator(params), None, []
    for k, mf in enumerate(frames):
        sc = mf.scene
        frame = TrackFrame(k * PERIOD_NS + 1, k / RATE_HZ, sc.left, sc.right, sc.calib)
        rec = Record(mf.phase, mf.event, tracking=op.track is not None)
        if op.track is None:  # first frame, or lost: the operator clicks
            job, rec.clicked = _click(op, frame, sc.truth["clicks"]["tip"], sc.truth["clicks"]["grasp"]), True
            arc = grasp_truth(sc.truth)["length"]  # the point these clicks designate
        else:
            job = op.track_job(frame)
        try:
            result = detect_job(op, job, detect, params)
            op.succeeded(job, result)
            _score(rec, result, sc.truth, grasp_at_arc(sc.truth, arc))
        except (InputError, NotFoundError) as exc:
            kind = "not found" if isinstance(exc, NotFoundError) else "bad input"
            rec.error = op.failed(job, frame.stamp_ns, kind, exc) or str(exc)
            if isinstance(exc, (LowConfidenceError, ImplausibleStepError)):
                refused = Record(mf.phase, mf.event, rec.tracking)
                _score(refused, exc.result, sc.truth, grasp_at_arc(sc.truth, arc))
                rec.refused_mm, rec.refused_length = refused.grasp_mm, refused.length_err
            if isinstance(exc, LowConfidenceError):
                check = tracked_check(params) if rec.tracking and params.node.track_depth_noise_m > 0 else params
                rec.refused_patch = "grasp_patch" in exc.result.verdict.failed
                rec.truth_patch = truth_patch(exc.result, sc, grasp_at_arc(sc.truth, arc), check)
                rec.truth_refused = rec.truth_patch > patch_limit(check)
        records.append(rec)
    return records


def truth_patch(result, scene, grasp: dict, params) -> float:
    """The self-check's ``grasp_patch`` value (``verify_grasp.patch_unit``s) at the true grasp of ``scene``: its
    left pixel and depth, with ``result``'s thread width, darkness bands and angle to the epipolar line. Above the
    check's pass range the verifier would refuse the true grasp too."""
    cfg = params.verify
    value, _ = grasp_patch_interval(scene.left, scene.right, scene.calib, np.asarray(grasp["left"], float),
                                    float(grasp["point"][2]), result.left.thread_width,
                                    grasp_tolerance(float(result.length), cfg), params.binarize, cfg,
                                    (result.left.band, result.right_thread.band),
                                    grasp_sine(scene.calib, result.left.keypoints, params.reconstruction))
    return float(value)


def why_lines(name: str, records: list[Record]) -> list[str]:
    """Per smooth frame without a good Path and per drop: frame, phase, what was published (grasp and
    length errors) or the failure, with the refused grasp's error for a failed self-check."""
    smooth, out = {id(r) for r in smooth_records(records)}, []
    for k, rec in enumerate(records):
        if not ((id(rec) in smooth and not rec.good) or rec.event == "drop"):
            continue
        if rec.published:
            what = (f"{'good' if rec.good else 'published'}: grasp {rec.grasp_mm:.2f} mm, "
                    f"length {100 * rec.length_err:.1f} %")
        else:
            refused = f" [refused grasp {rec.refused_mm:.2f} mm, length {100 * rec.refused_length:.1f} %" \
                if np.isfinite(rec.refused_mm) else ""
            refused += f", grasp_patch at the true grasp {rec.truth_patch:.2f}]" if rec.refused_patch else \
                "]" if refused else ""
            what = f"{rec.error}{refused}"
        out.append(f"{name} {k:2d} {rec.phase:8s}{' clicked' if rec.clicked else ''} {what}")
    return out


def _share(flags) -> str:
    flags = list(flags)
    return f"{100 * np.mean(flags):.1f} % ({sum(flags)}/{len(flags)})" if flags else "-"


def smooth_records(records: list[Record]) -> list[Record]:
    out, since_drop = [], 99
    for rec in records:
        since_drop = 0 if rec.event else since_drop + 1
        if rec.event == "far_drop":
            break
        if rec.phase in SMOOTH and since_drop >= 2 and not rec.clicked:
            out.append(rec)
    return out


def drop_outcomes(records: list[Record], event: str, detectable: bool = False) -> list[tuple[int | None, bool]]:
    """Per ``event`` frame with tracking on: (frames until a good Path, None if never before the next
    click; a false Path among them). ``detectable``: only drops after which a click on the drop frame or
    the next would give a good result (``Record.clicked_good``)."""
    out = []
    for d, rec in enumerate(records):
        if rec.event != event or not rec.tracking:
            continue
        if detectable and not any(r.clicked_good for r in records[d:d + 2]):
            continue
        delay, false = None, False
        for j, later in enumerate(records[d:]):
            if j > 0 and later.clicked:
                break
            false |= later.false
            if later.good:
                delay = j
                break
        out.append((delay, false))
    return out


def _errors(pub: list[Record]) -> list[str]:
    if not pub:
        return []
    lengths, grasps = [100 * r.length_err for r in pub], [r.grasp_mm for r in pub]
    return [f"  length error median / max            {np.median(lengths):.2f} / {max(lengths):.2f} %",
            f"  grasp error median / max             {np.median(grasps):.2f} / {max(grasps):.2f} mm"]


def _smooth_lines(smooth: list[Record], what: str) -> list[str]:
    pub = [r for r in smooth if r.published]
    reference = [r.clicked_good for r in smooth if r.clicked_good is not None]
    return [f"smooth frames{what} with a verified Path {_share(r.published for r in smooth)}",
            f"  reference: clicked on each frame, verified and good {_share(reference)}",
            f"  of them length within 3 %             {_share(r.length_err <= GOOD_LENGTH for r in pub)}",
            f"  of them grasp within 1 mm             {_share(r.grasp_mm <= GOOD_MM for r in pub)}"] + _errors(pub)


def patch_limit(params) -> float:
    """The largest ``grasp_patch`` value that passes (``verify.min_confidence`` between its fail and pass levels)."""
    cfg = params.verify
    fail, ok = check_levels(cfg)["grasp_patch"]
    return fail + cfg.min_confidence * (ok - fail)


def report(all_records: list[list[Record]]) -> str:
    flat = [r for recs in all_records for r in recs]
    smooth = [r for recs in all_records for r in smooth_records(recs)]
    drops = [o for recs in all_records for o in drop_outcomes(recs, "drop")]
    far = [o for recs in all_records for o in drop_outcomes(recs, "far_drop")]
    resolvable = [o for recs in all_records for o in drop_outcomes(recs, "drop", detectable=True)]
    lines = [f"sequences {len(all_records)}, frames {len(flat)}"]
    lines += _smooth_lines(smooth, "")
    lines += _smooth_lines([r for r in smooth if r.phase != "occluded"], " but occluded")
    patch = [r for r in smooth if r.refused_patch]
    lines += [f"smooth frames refused by grasp_patch {len(patch)}: at the true grasp it fails too on "
              f"{sum(r.truth_refused for r in patch)}"]
    lines += [f"drops of 100-150 px re-acquired within 2 frames {_share(d is not None and d <= 1 for d, _ in drops)}",
              f"  delays (frames; None: not before lost) {[d for d, _ in drops]}",
              f"  of the drops a click would resolve    {_share(d is not None and d <= 1 for d, _ in resolvable)}"
              if any(r.clicked_good is not None for r in flat) else "",
              f"far drops (230-320 px): lost {sum(d is None and not f for d, f in far)}, followed "
              f"{sum(d is not None for d, _ in far)}, false {sum(f for _, f in far)} of {len(far)}",
              f"false tracks (tracked Paths)           {sum(r.false and not r.clicked for r in flat)} of "
              f"{sum(r.published and not r.clicked for r in flat)}",
              f"false Paths of (re-)clicked frames     {sum(r.false and r.clicked for r in flat)} of "
              f"{sum(r.published and r.clicked for r in flat)}",
              f"re-clicks after lost                   {sum(r.clicked for r in flat) - len(all_records)}"]
    for phase in ("slide", "blur", "swing", "drop", "rest", "occluded", "far_drop"):
        recs = [r for r in flat if r.phase == phase and not r.clicked]
        lines.append(f"  {phase:9s} Path {_share(r.published for r in recs):22s} good {_share(r.good for r in recs)}")
    return "\n".join(line for line in lines if line)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=5, help="sequences per scenario")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--scenarios", nargs="+", default=["1x"])
    ap.add_argument("--cache", type=Path, default=None, help="keep the rendered sequences here")
    ap.add_argument("--reference", action="store_true",
                    help="also detect every frame from its own clicks (the static detector's share, for comparison)")
    ap.add_argument("--params", type=Path, default=None, help="parameter YAML (default config/params.yaml)")
    ap.add_argument("--why", action="store_true", help="one line per smooth frame without a good Path and per drop")
    args = ap.parse_args(argv)
    params = load_params(args.params) if args.params else load_params()
    params = params.replace(node__tracking=True)
    all_records, why = [], []
    for scenario in args.scenarios:
        for seed in range(args.seed, args.seed + args.count):
            print(f"{scenario}/{seed}: rendering", file=sys.stderr, flush=True)
            frames = sequence(scenario, seed, args.cache)
            records = run_sequence(frames, params)
            if args.reference:
                clicked_reference(frames, params, records)
            all_records.append(records)
            why += why_lines(f"{scenario}/{seed}", records) if args.why else []
            print(f"{scenario}/{seed}: " + "".join("F" if r.false else "+" if r.good else "p" if r.published
                                                   else "C" if r.clicked else "." for r in records),
                  file=sys.stderr, flush=True)
    print("\n".join(why + [report(all_records)]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
