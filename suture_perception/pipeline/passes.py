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

"""The passes of ``detect``, declared in one place (``PASSES``) and walked by one driver (``walk``).

Two levels: a detection (``Level.DETECTION``) runs the left half, the stereo half and the self-check on one
pair of images with one parameter set (``detect._detect_pair``); its left half (``Level.LEFT``) is a walk of
left passes (binarize -> three-layer contour -> CCIC -> key points, ``left_pass._left_pass``). A level's passes
run in their order: a pass runs when its ``when`` holds of the walk so far, with the walk's parameters changed
as its ``values`` say; the first pass's result is the walk's answer, and a later one's replaces it when its
``stands`` holds. Passes end in a ``PassResult`` (``Outcome``), never in an exception: ``NotFoundError`` from
``left/`` and ``stereo/`` ends the pass it was raised in (``_left``, ``detect._detect_pair``); ``detect`` and
``detect_left`` raise the error of an answer that found nothing.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable, Mapping

import numpy as np

from ..errors import NotFoundError
from ..left.binarize import TextureError, darkness_image
from ..left.channel import noise_contrast, remove_black_level
from ..params import Params, ThreadConfigs
from .left_pass import RETRY, _broken_at_grasp, _can_retry, _left_pass, _rescue_holds, _tick, changed_values
from .nearest_thread import _carries_on, _faint_nearer
from .results import LeftDetection, Outcome, PassResult


class Level(Enum):
    """Where a pass runs: a whole detection, or the left half within one."""

    DETECTION = "detection"
    LEFT = "left"


@dataclass(kw_only=True)
class Walk:
    """A walk of one level's passes: the parameters it starts from, the result of every pass that ran
    (by name), the result that stands (``answer``) and its pass (``kept``)."""

    params: Params
    results: dict[str, PassResult] = field(default_factory=dict)
    answer: PassResult | None = None
    kept: str = ""
    runs: dict = field(default_factory=dict)  # (run, changed values) -> result: a repeated pass is not rerun


@dataclass(kw_only=True)
class LeftWalk(Walk):
    """The left passes' inputs: the (working-scale) left image, its darkness ``r``, the clicks."""

    left: np.ndarray
    r: Any  # binarize.darkness_image
    tip_click: np.ndarray
    grasp_click: np.ndarray
    timing: dict


@dataclass(kw_only=True)
class DetectionWalk(Walk):
    """The detection passes' inputs: the (working-scale) images, the tip click, ``attempt`` (one detection on
    a pair of images with a parameter set: ``detect._detect_pair``), whether the max channel follows the one
    chosen (``binarize.channel: auto``), and the images with their black level removed once the haze pass
    asks for them (``_dehazed``)."""

    left: np.ndarray
    right: np.ndarray | None
    tip_click: np.ndarray
    timing: dict
    attempt: Callable[[np.ndarray, np.ndarray | None, Params], PassResult]
    other_channel: bool
    runners_up: tuple[str, ...] = ()  # colour channels of about the chosen one's contrast, best first
    dehazed: tuple | None = None


@dataclass(frozen=True)
class Pass:
    """One pass: its ``name``, ``level``, the parameters it changes (``"section.name"`` -> its value from
    the walk's parameters), when it runs (of the walk so far), what it runs (with the changed parameters)
    and when its result replaces the walk's answer. ``values``: the changed values on a walk (of ``changes``,
    or of the walk: ``RunnerUpPass``)."""

    name: str
    level: Level
    changes: Mapping[str, Callable[[Params], Any]]
    when: Callable[[Walk], bool]
    run: Callable[[Walk, Params], PassResult]
    stands: Callable[[Walk, PassResult], bool]

    def values(self, w: Walk) -> dict:
        """The ``params.replace`` keywords of the changed values on the walk ``w``."""
        return changed_values(w.params, self.changes)


def _always(*_) -> bool:
    return True


def _found(_walk, result: PassResult) -> bool:
    return result.outcome is Outcome.FOUND


def _on_images(w: DetectionWalk, params) -> PassResult:
    return w.attempt(w.left, w.right, params)


def _on_dehazed(w: DetectionWalk, params) -> PassResult:
    return w.attempt(*w.dehazed, params)


_OWN_CHANNEL = {"binarize.channel": lambda p: p.binarize.channel}


@dataclass(frozen=True)
class RunnerUpPass(Pass):
    """A pass on the walk's ``k``-th runner-up colour channel (``choose_channel``'s ranking at the tip
    click): it changes ``binarize.channel`` (of the parameters alone, their own) to that of the walk."""

    k: int = 0

    def values(self, w: DetectionWalk) -> dict:
        return {"binarize__channel": w.runners_up[self.k]}


def _runner_up(k: int) -> Callable[[DetectionWalk], bool]:
    def when(w: DetectionWalk) -> bool:
        """Nothing found yet, and the chosen channel has a ``k``-th runner-up."""
        return w.answer.found is None and len(w.runners_up) > k
    return when


def _at_clicks(_walk, result: PassResult) -> bool:
    """A runner-up channel's result stands when it finds the thread where the clicks designate it: its
    self-check does not fail ``click_distance`` (another channel may show another structure)."""
    verdict = None if result.found is None else result.found.verdict
    return result.outcome is Outcome.FOUND and (verdict is None or "click_distance" not in verdict.failed)


def _other_channel(w: DetectionWalk) -> bool:
    """The chosen channel found nothing and the max channel is another."""
    return w.other_channel and w.answer.found is None


def _hazy(w: DetectionWalk) -> bool:
    """Nothing found, and an image is hazy with a thread's contrast at the tip click (``_dehazed``)."""
    if w.answer.found is not None:
        return False
    w.dehazed = _dehazed(w.left, w.right, w.tip_click, w.params, w.timing)
    return w.dehazed is not None


def _hazy_other_channel(w: DetectionWalk) -> bool:
    return "haze" in w.results and _other_channel(w)


def _dehazed(left, right, tip_click, params, timing: dict):
    """The images with the black level removed (``remove_black_level``), or None when neither is hazy
    or the contrast at the tip click is sensor noise (below ``binarize.haze_min_snr``)."""
    t = time.perf_counter()
    clear = [None if im is None else remove_black_level(im, params.binarize) for im in (left, right)]
    if all(im is None for im in clear):
        return None
    left, right = (im if c is None else c for im, c in zip((left, right), clear))
    if noise_contrast(left, tip_click, params.binarize, params.ccic) < params.binarize.haze_min_snr:  # sensor noise
        return None
    _tick(timing, "binarize_s", t)
    return left, right


def _left(w: LeftWalk, params) -> PassResult:
    try:
        return _left_pass(w.left, w.r, w.tip_click, w.grasp_click, ThreadConfigs.of(params), w.timing)
    except NotFoundError as exc:  # from left/: nothing dark (or texture) at the clicks, no key points
        return PassResult(Outcome.NOT_FOUND, error=exc)


def _faint_thread_nearer(w: LeftWalk) -> bool:
    """The first pass found the thread, a retry pass is possible, and faint pixels lie much nearer the
    grasp click than its grasp (``_faint_nearer``)."""
    b, kp, first = w.params.binarize, w.params.keypoints, w.results["first"]
    return (_can_retry(b) and first.outcome is Outcome.FOUND and kp.nearer_ratio > 0.0
            and _faint_nearer(first.found, w.r, w.grasp_click, b, kp))


def _nearer_stands(w: LeftWalk, result: PassResult) -> bool:
    """The retry pass carries the first pass's thread on to the nearer thread (``_carries_on``), or
    finds that nearer thread unconnected to the tip (the click designates it: no first result)."""
    if result.outcome is Outcome.NEARER_THREAD:
        return True
    first = w.results["first"].found
    return result.outcome is Outcome.FOUND and _carries_on(first, result.found, w.grasp_click, w.params.keypoints)


def _retry_needed(w: LeftWalk) -> bool:
    """A retry pass is possible and the first pass (not the nearer pass) found no thread, or one whose
    grasp is no foot of the grasp click, or one whose outline ends at the grasp short of the click."""
    if not _can_retry(w.params.binarize):
        return False
    if w.answer.outcome is Outcome.FOUND:
        return w.kept == "first" and _broken_at_grasp(w.answer.found, w.grasp_click)
    return True


def _retry_stands(w: LeftWalk, result: PassResult) -> bool:
    """No earlier result, or the retry finds the thread with its outline not broken at the grasp. A retry
    refused as texture (its lower floor lets the texture in) does not replace a first pass whose thread
    missed the grasp click (a faded stretch: that is the reason)."""
    if w.answer.outcome is Outcome.MISSED_GRASP and isinstance(result.error, TextureError):
        return False
    return w.answer.found is None or (result.outcome is Outcome.FOUND
                                      and not _broken_at_grasp(result.found, w.grasp_click))


def _grasp_missed(w: LeftWalk) -> bool:
    """The retry pass's outlines stand and miss the grasp click, and the rescue hysteresis is lower."""
    b = w.params.binarize
    return w.kept == "retry" and w.answer.missed and b.rescue_hysteresis < min(b.retry_hysteresis, b.hysteresis)


def _rescue_stands(w: LeftWalk, result: PassResult) -> bool:
    return result.outcome is Outcome.FOUND and _rescue_holds(result.found, w.results["retry"].pieces, w.grasp_click,
                                                             w.params.binarize, w.params.keypoints)


_MAX = {"binarize.channel": lambda p: "max"}
_HAZE = {"binarize.min_peak": lambda p: p.binarize.haze_min_peak}
_RESCUE = {**RETRY, "binarize.hysteresis": lambda p: p.binarize.rescue_hysteresis}

PASSES: tuple[Pass, ...] = (  # Pass(name, level, changes, when, run, stands), in the order they run
    # a detection on the images (reduced to the working scale): the parameters as given, the channel of
    # ``binarize.channel: auto`` chosen at the tip click (``choose_channel``)
    Pass("detection", Level.DETECTION, {}, _always, _on_images, _always),
    # a red thread is about as dark in B as in G; which one shows its pale or glinting stretches whole
    # is not told by the contrast at the tip click
    RunnerUpPass("runner-up channel", Level.DETECTION, _OWN_CHANNEL, _runner_up(0), _on_images, _at_clicks, 0),
    RunnerUpPass("second runner-up channel", Level.DETECTION, _OWN_CHANNEL, _runner_up(1), _on_images,
                 _at_clicks, 1),
    Pass("max channel", Level.DETECTION, _MAX, _other_channel, _on_images, _found),
    # haze lifts the grey levels and the thread's relative darkness drops under the thresholds; the
    # removal of the black level lifts the contrast of textures too: a thread must stand out more
    Pass("haze", Level.DETECTION, _HAZE, _hazy, _on_dehazed, _always),
    Pass("haze, max channel", Level.DETECTION, {**_MAX, **_HAZE}, _hazy_other_channel, _on_dehazed, _found),
    # the left half of a detection (``detect_left``)
    Pass("first", Level.LEFT, {}, _always, _left, _always),
    Pass("nearer", Level.LEFT, RETRY, _faint_thread_nearer, _left, _nearer_stands),
    Pass("retry", Level.LEFT, RETRY, _retry_needed, _left, _retry_stands),
    Pass("rescue", Level.LEFT, _RESCUE, _grasp_missed, _left, _rescue_stands),
)


def walk(level: Level, w: Walk, passes: tuple[Pass, ...] = PASSES) -> PassResult:
    """Walk the passes of ``level`` (module docstring); a pass with the run and the changed values of
    one that ran before takes its result. Returns the answer."""
    for p in passes:
        if p.level is not level or not p.when(w):
            continue
        values = p.values(w)
        key = (p.run, tuple(sorted(values.items())))
        if key not in w.runs:
            w.runs[key] = p.run(w, w.params.replace(**values) if values else w.params)
        result = w.results[p.name] = w.runs[key]
        if p.stands(w, result):
            w.answer, w.kept = result, p.name
    return w.answer


def walk_left(left: np.ndarray, tip_click, grasp_click, params, timing: dict) -> PassResult:
    """The left passes on validated inputs (``detect_left``)."""
    t = time.perf_counter()
    r = darkness_image(left, params.binarize)
    _tick(timing, "binarize_s", t)
    return walk(Level.LEFT, LeftWalk(params=params, left=left, r=r, tip_click=tip_click, grasp_click=grasp_click,
                                     timing=timing))


def detect_left(left: np.ndarray, tip_click, grasp_click, params, timing: dict | None = None) -> LeftDetection:
    """Left-image half: binarise -> three-layer contour -> CCIC -> centreline tip -> key points.

    ``tip_click``/``grasp_click`` must already be validated (u, v) arrays. Within a pass, a second
    RoI of side ``ccic.retry_roi_size`` is tried when the first holds no tip (sudden drop, Fig. 9).
    The left passes (``PASSES``, level LEFT): the first; the retry pass with the lower threshold floor
    ``binarize.retry_floor_frac`` and the hysteresis ``binarize.retry_hysteresis`` when the thread's
    contrast may have faded (e.g. in over-exposed light) so that its mask broke: the thread found does
    not reach the grasp click, or its only grasp is no foot of the grasp click (the click points at the
    end found as the tip), or its outline ends at the grasp short of the grasp click (``_broken_at_grasp``).
    The first pass's result stands when the retry finds nothing better (no result, no foot, or again an
    outline broken there). When neither pass has any result and the retry's outlines miss the grasp
    click, the rescue pass with a lower hysteresis may bridge a long faded stretch (``_rescue_holds``: it
    stands only when it verifiably follows the thread). The grasp is on the thread nearest the grasp
    click: a pass whose chosen outline has a thread piece much nearer the click beside it fails
    (``_check_nearest_thread``: retry, rescue, else refuse), and a first result with faint thin pixels much
    nearer the click (``_faint_nearer``) gives way to the retry pass when that pass carries the same
    thread on to them (the nearer pass, ``_carries_on``). Stage times are added to ``timing``
    (``binarize_s``, ``contour_s``, ``ccic_s``, ``keypoints_s``). Raises the ``NotFoundError`` of the
    answer when it holds no thread.
    """
    result = walk_left(left, tip_click, grasp_click, params, {} if timing is None else timing)
    if result.found is None:
        raise result.error
    return result.found
