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

"""The node's click and tracking state machine, pure (no rclpy): ``Operator``.

The caller (the node, a benchmark, a test) owns the clock and the images: it feeds clicks
(``add_click``), asks what to detect next (``target_job`` for a click pair, ``track_job`` for
a tracked frame) with the stamps and monotonic times it has, and reports how each detection
ended (``accept`` then ``succeeded``, or ``failed``). The operator answers with jobs, states
(``State``) and ``Note``s (what to log or report).

Click protocol: the first click is the tip, the second the grasp (paper Section II-B); a lone
tip expires after ``node.click_timeout`` by the clock or by a later stamp (``ClickPairer``). A
complete pair waits for the buffered image pair nearest its stamp (``choose_frame``) and
expires when that pair will not come (``target_expiry``).

Tracking (``node.tracking``, paper Fig. 9): each frame is seeded with the tip and grasp
predicted from the last result and the image velocity of each, and searched in a region that
grows with the expected motion: the first pass's side is ``ccic.roi_size`` plus twice the
predicted travel, the retry pass's side twice ``node.track_drop_px`` plus twice the travel, so a
sudden drop within the paper's range (~100-150 px) is still inside it. The grasp is the same
point of the thread by 3D arc length from the tip, not the nearest pixel to the old one (the arc
measured with the depth noise smoothed out, ``node.track_arc_smooth_m``, ``depth_smoothed``): its seed
lies ``node.track_grasp_lead_px`` further along the thread (``grasp_seed``) and the result is cut
back to the clicked arc (``keep_arc``) and checked again there. Its depth is filtered over the frames
(``node.track_depth_noise_m``, ``ros.track_depth``: the depth nearest the filtered one among those the grasp
patch supports; ``depth_prior``, the filter's state kept by ``accept`` and ``succeeded``), and so is its length
(``tracked_length``: the median of ``node.track_length_frames`` frames' arcs; ``tracking.length_filtered`` reduces a
longer Path's depth detail to it). A frame whose result jumps implausibly (``track_jump``) or fails its
self-check is not published and counts as a failure; ``node.lost_after`` failures in a row end in ``State.LOST``.
A frame that fails runs once more across a stretch an instrument may hide (``node.track_hidden_widths``):
published only if its 3D curve keeps to the previous frame's (``curve_deviation``), which saw that stretch, and
the rest passes the self-check.
The tracking geometry (``track_jump``, ``keep_arc``, ``grasp_seed``, ``curve_deviation``) is ``ros.tracking``; a
job is run by ``ros.operator_job.detect_job``.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any, Sequence

import numpy as np

from ..errors import NotFoundError
from .track_depth import DepthTrack, predict
from .tracking import _along, grasp_seed, left_arc, smooth_length, track_jump


class ImplausibleStepError(NotFoundError):
    """A tracking result that is no plausible successor of the previous one (``track_jump``); ``result`` keeps
    it for inspection (as ``LowConfidenceError`` does a refused self-check's)."""

    def __init__(self, result, reason: str):
        super().__init__(f"implausible tracking step: {reason}")
        self.result = result


_MAX_ROI = 2048  # the largest ``ccic.roi_size`` the schema allows (px)


class State(Enum):
    """What the operator waits for or does: the node's ``state`` on /diagnostics."""

    WAITING_FOR_TIP = "waiting_for_tip_click"
    WAITING_FOR_GRASP = "waiting_for_grasp_click"
    WAITING_FOR_IMAGES = "waiting_for_images"
    DETECTING = "detecting"
    DETECTED = "detected"
    TRACKING = "tracking"
    LOST = "lost"
    FAILED = "failed"


@dataclass
class Click:
    u: float
    v: float
    stamp_ns: int | None  # None: unstamped (use the newest pair)
    received: float       # monotonic time of arrival, the caller's clock


@dataclass
class Target:
    """A complete click pair waiting for an image pair."""

    tip: np.ndarray
    grasp: np.ndarray
    stamp_ns: int | None
    generation: int
    created: float  # caller's monotonic time of the grasp click


@dataclass
class Track:
    """State of ``node.tracking`` after a successful detection."""

    result: Any                 # the last published DetectionResult
    last_stamp_ns: int          # the last frame tried (success or failure)
    success_stamp_ns: int = 0   # the frame of ``result``
    failures: int = 0
    tip_velocity: np.ndarray | None = None    # px/s in the left image
    grasp_velocity: np.ndarray | None = None  # px/s
    grasp_arc: float | None = None  # m of 3D arc from the tip to the grasp, set by the clicked detection
    grasp_arc_px: float | None = None  # the same along the left image in the clicked frame (``left_arc``)
    depth: DepthTrack | None = None  # the grasp's filtered depth (``track_depth``), None before the first tracked frame
    lengths: tuple = ()  # m, each published frame's arc from the tip to the grasp before ``length_filtered``


@dataclass(frozen=True)
class Job:
    """One detection to run: on ``frame``, from these seeds; tracking: ``roi_sizes`` (first, retry), where
    the grasp is expected (``expected_grasp``, px) and how far it may be predicted to travel (px)."""

    frame: Any
    tip: np.ndarray
    grasp: np.ndarray
    prior: Any
    generation: int
    roi_sizes: tuple[int, int] | None = None
    expected_grasp: np.ndarray | None = None
    grasp_travel: float = 0.0


@dataclass(frozen=True)
class Note:
    """A line for the caller: ``level`` info / warn / error; ``report`` also sets /diagnostics."""

    level: str
    text: str
    report: bool = False


class ClickPairer:
    """Click protocol: first click = tip, second = grasp; a lone tip expires after ``timeout`` s,
    by the clock or by stamps (a later stamp, of a click or an image, ``timeout`` past its own)."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.tip: Click | None = None

    def expire(self, now: float, stamp_ns: int | None = None) -> bool:
        """Drop a tip click received more than the timeout before ``now``, or stamped more than the
        timeout before ``stamp_ns`` (a stamp seen since); True if one was dropped."""
        tip = self.tip
        if tip is None:
            return False
        later = stamp_ns is not None and tip.stamp_ns is not None and stamp_ns - tip.stamp_ns > self.timeout * 1e9
        if later or now - tip.received > self.timeout:
            self.tip = None
            return True
        return False

    def add(self, click: Click) -> tuple[Click, Click] | None:
        """Feed one click; returns ``(tip, grasp)`` when it completes a pair. Clicks stamped more than
        the timeout apart (either way) are not a pair: the new one is the tip."""
        self.expire(click.received, click.stamp_ns)
        if self.tip is not None and click.stamp_ns is not None and self.tip.stamp_ns is not None \
                and self.tip.stamp_ns - click.stamp_ns > self.timeout * 1e9:
            self.tip = None
        if self.tip is None:
            self.tip = click
            return None
        tip, self.tip = self.tip, None
        return tip, click

    def clear(self) -> None:
        self.tip = None


def choose_frame(frames: Sequence, stamp_ns: int | None, tolerance_s: float, waited_s: float):
    """The pair a click pair is processed on: the buffered pair nearest the click stamp if it
    is within ``tolerance_s``, never one farther (a stale pair); the newest for an unstamped click.
    None means not now (``target_expiry`` says whether to wait): no pair within the tolerance,
    or every buffered pair is older than the click and the clicked pair may still be on its way
    (for at most ``tolerance_s`` after the click pair). Frames have ``stamp_ns``."""
    if not frames:
        return None
    newest = max(frames, key=lambda f: f.stamp_ns)
    if stamp_ns is None:
        return newest
    if newest.stamp_ns < stamp_ns and waited_s < tolerance_s:
        return None
    best = min(reversed(frames), key=lambda f: abs(f.stamp_ns - stamp_ns))  # a tie: the newest arrival
    return best if abs(best.stamp_ns - stamp_ns) <= tolerance_s * 1e9 else None


def target_expiry(stamp_ns: int | None, left_stamp_ns: int | None, waited_s: float, tolerance_s: float,
                  timeout_s: float) -> str | None:
    """Why a click pair that ``choose_frame`` has no pair for is dropped, or None (it waits): the left
    images (``left_stamp_ns``, the last one's stamp) are past its stamp by more than the tolerance, so
    its pair will not come; or it waited ``timeout_s`` (``node.click_timeout``) for one."""
    if stamp_ns is not None and left_stamp_ns is not None and left_stamp_ns - stamp_ns > tolerance_s * 1e9:
        return (f"no image pair within {tolerance_s:g} s of its stamp, and the left images are "
                f"{(left_stamp_ns - stamp_ns) / 1e9:.1f} s past it")
    if stamp_ns is None and waited_s > tolerance_s:
        return f"unstamped, and no image pair had arrived within {tolerance_s:g} s of it"
    if waited_s > timeout_s:
        return f"no image pair within {tolerance_s:g} s of its stamp arrived in {timeout_s:g} s"
    return None


def _inside(point: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``point`` clipped into an image of ``shape`` (h, w, ...): a predicted seed may run off it."""
    return np.clip(np.asarray(point, float), 0.0, [shape[1] - 1, shape[0] - 1])


class Operator:
    """Clicks, the waiting click pair, tracking and lost, for one stream (module docstring).

    ``configure(params)`` takes the node's parameters (``node.*``, ``ccic.roi_size``). Not thread
    safe: the node calls it under its lock. ``generation`` counts click pairs and resets; a job of an
    older generation is stale."""

    def __init__(self, params):
        self.params = params
        self.pairer = ClickPairer(params.node.click_timeout)
        self.target: Target | None = None
        self.track: Track | None = None
        self.generation = 0
        self.state = State.WAITING_FOR_TIP
        self._depth: tuple | None = None  # the last accepted job, its filtered grasp depth and measured arc

    def configure(self, params) -> None:
        self.params = params
        self.pairer.timeout = params.node.click_timeout
        if not params.node.tracking:
            self.track = None

    # ------------------------------------------------------------ clicks
    def add_click(self, click: Click) -> list[Note]:
        """Feed one click (after ``expire_tip`` at its arrival and stamp); a completed pair becomes the
        target and ends any tracking."""
        notes = self.expire_tip(click.received, click.stamp_ns)
        pair = self.pairer.add(click)
        if pair is None:
            return notes + [Note("info", f"tip click ({click.u:.1f}, {click.v:.1f}); waiting for the grasp click")]
        tip, grasp = pair
        self.generation += 1  # a new click pair takes over from tracking / older clicks
        self.track = None
        self.target = Target(np.array([tip.u, tip.v]), np.array([grasp.u, grasp.v]), grasp.stamp_ns,
                             self.generation, grasp.received)
        return notes + [Note("info", f"grasp click ({grasp.u:.1f}, {grasp.v:.1f}): detecting")]

    def expire_tip(self, now: float, stamp_ns: int | None = None) -> list[Note]:
        if self.pairer.expire(now, stamp_ns):
            return [Note("warn", "tip click timed out without a grasp click; dropped")]
        return []

    def update_idle_state(self) -> None:
        """The state shown while no detection runs."""
        if self.target is not None:
            self.state = State.WAITING_FOR_IMAGES
        elif self.pairer.tip is not None and self.track is None:
            self.state = State.WAITING_FOR_GRASP
        elif self.state is State.WAITING_FOR_GRASP:
            self.state = State.WAITING_FOR_TIP

    @property
    def wants_frames(self) -> bool:
        """New pairs go to ``track_job``: tracking, or a detection that may start tracking runs."""
        return self.track is not None or (self.state is State.DETECTING and self.params.node.tracking)

    def reset(self) -> None:
        self.generation += 1
        self.pairer.clear()
        self.target, self.track = None, None
        self.state = State.WAITING_FOR_TIP

    def forget_track(self) -> None:
        """Image stamps went back (a bag looped): tracking ends, clicks stay."""
        if self.track is not None:
            self.track, self.state = None, State.WAITING_FOR_TIP

    # ------------------------------------------------------------ jobs
    def target_job(self, now: float, frames: Sequence, left_stamp_ns: int | None) -> tuple[Job | None, list[Note]]:
        """The detection of the waiting click pair: on the pair ``choose_frame`` picks among ``frames``
        (buffered pairs with ``stamp_ns`` and ``arrival``), or None; a pair that will not come drops the
        click pair with a note (``target_expiry``)."""
        target, p = self.target, self.params.node
        waited = now - target.created
        if target.stamp_ns is None:  # unstamped: the pairs that had arrived by the click (+ tolerance)
            frames = [f for f in frames if f.arrival <= target.created + p.click_stamp_tolerance]
        frame = choose_frame(list(frames), target.stamp_ns, p.click_stamp_tolerance, waited)
        if frame is not None:
            self.target, self.state = None, State.DETECTING
            return Job(frame, target.tip, target.grasp, None, target.generation), []
        reason = target_expiry(target.stamp_ns, left_stamp_ns, waited, p.click_stamp_tolerance, p.click_timeout)
        if not reason:
            return None, []
        self.target = None
        if self.track is None:
            self.state = State.WAITING_FOR_TIP
        stamp = "unstamped" if target.stamp_ns is None else f"stamped {target.stamp_ns / 1e9:.3f}"
        return None, [Note("warn", f"click pair ({stamp}) expired: {reason}; click tip and grasp again", True)]

    def track_job(self, frame) -> Job | None:
        """The tracking detection on ``frame`` (the newest pair): seeds predicted from the last result
        and the velocities, search regions grown by the predicted travel and the frames since the last
        success (``roi_sizes``); None for a frame not newer than the last one tried."""
        track = self.track
        if track is None or frame.stamp_ns <= track.last_stamp_ns:
            return None
        dt = (frame.stamp_ns - track.success_stamp_ns) / 1e9
        prior = track.result
        p, travel, grasp_travel = self.params, 0.0, 0.0
        tip, grasp = np.asarray(prior.left.tip, float), grasp_seed(prior, track.grasp_arc, track.lengths[-1])
        if track.tip_velocity is not None:
            tip, grasp = tip + track.tip_velocity * dt, grasp + track.grasp_velocity * dt
            travel = float(np.linalg.norm(track.tip_velocity)) * dt
            grasp_travel = float(np.linalg.norm(track.grasp_velocity)) * dt
        shape = np.shape(frame.left)
        first = min(int(round(p.ccic.roi_size + 2 * travel)), _MAX_ROI)
        retry = min(int(round(max(p.ccic.retry_roi_size, 2 * (p.node.track_drop_px + travel)))), _MAX_ROI)
        seed = grasp + _along(prior, p.node.track_grasp_lead_px)
        return Job(frame, _inside(tip, shape), _inside(seed, shape), prior, self.generation, (first, retry),
                   grasp, grasp_travel)

    # ------------------------------------------------------------ outcomes
    def tracked_arc(self, job: Job) -> float | None:
        """The 3D arc (m) from the tip at which a tracking ``job``'s grasp is kept; None for a clicked job."""
        track = self.track
        if job.prior is None or track is None or job.generation != self.generation:
            return None
        return track.grasp_arc

    def depth_prior(self, job: Job) -> DepthTrack | None:
        """The tracked grasp's filtered depth predicted to ``job``'s frame (``track_depth.predict``); None for a
        clicked or stale job and before the first tracked frame."""
        track = self.track
        if job.prior is None or track is None or track.depth is None or job.generation != self.generation:
            return None
        return predict(track.depth, track.failures + 1, self.params.node.track_depth_motion_m)

    def tracked_length(self, job: Job, measured: float) -> float | None:
        """The thread's arc from the tip to the grasp (m) for ``job``'s result: the median of the last
        ``node.track_length_frames`` frames' measured arcs with ``measured`` (this frame's); None for a clicked job."""
        n = self.params.node.track_length_frames
        return None if self.tracked_arc(job) is None else \
            float(np.median(list(self.track.lengths[-(n - 1):] if n > 1 else []) + [measured]))

    def accept(self, job: Job, result, depth: DepthTrack | None = None, measured: float | None = None):
        """``result`` of a tracking ``job`` checked against the previous result (``track_jump``:
        ``ImplausibleStepError``); a clicked job's result as it is. ``depth``: the filter's state after this
        frame (``track_depth.filtered_grasp``), ``measured`` its arc before ``length_filtered``, kept when the job
        succeeds."""
        if job.prior is None or self.track is None or job.generation != self.generation:
            return result
        p, recent = self.params.node, self.track.lengths[-self.params.node.track_length_frames:]
        lengths = None if measured is None or not recent else (float(np.median(recent)), measured)  # measured arcs
        reason = track_jump(job.prior, result, p.track_max_jump_px + job.grasp_travel, p.track_max_length_change,
                            job.expected_grasp, self.track.grasp_arc_px, lengths)
        if reason:
            raise ImplausibleStepError(result, reason)
        self._depth = (job, depth, measured)
        return result

    def succeeded(self, job: Job, result) -> bool:
        """A published result (False: stale, publish nothing): tracking goes on from it, with the
        image velocities of tip and grasp since the last success."""
        if job.generation != self.generation:
            return False
        if not self.params.node.tracking:
            self.track, self.state = None, State.DETECTED
            return True
        stamp, old = job.frame.stamp_ns, self.track if job.prior is not None else None
        arc = smooth_length(result, self.params.node.track_arc_smooth_m) if old is None else old.grasp_arc
        mine = self._depth if self._depth is not None and self._depth[0] is job else (job, None, None)
        measured = float(result.length) if mine[2] is None else mine[2]
        track = Track(result, stamp, stamp, grasp_arc=arc,
                      grasp_arc_px=left_arc(result) if old is None else old.grasp_arc_px, depth=mine[1],
                      lengths=(() if old is None else old.lengths) + (measured,))
        self._depth = None
        if old is not None and stamp > old.success_stamp_ns:
            dt, drop = (stamp - old.success_stamp_ns) / 1e9, self.params.node.track_drop_px
            track.tip_velocity = _velocity(old.result.left.tip, result.left.tip, dt, drop, old.tip_velocity)
            track.grasp_velocity = _velocity(old.result.left.grasp, result.left.grasp, dt, drop, old.grasp_velocity)
        self.track, self.state = track, State.TRACKING
        return True

    def failed(self, job: Job, stamp_ns: int, kind: str, error: Exception) -> str | None:
        """A detection of ``job`` that failed (``kind``: not found, bad input, internal error); the line to
        report, or None for a stale job. In tracking it is a failed frame; ``lost_after`` in a row: lost."""
        if job.generation != self.generation:
            return None
        if job.prior is None:
            self.state = State.FAILED
            return f"detection failed ({kind}): {error}; click tip and grasp again"
        track = self.track
        if track is None:
            return None
        track.failures += 1
        track.last_stamp_ns = stamp_ns
        lost_after = self.params.node.lost_after
        if track.failures >= lost_after:
            self.track, self.state = None, State.LOST
            return f"lost: {track.failures} consecutive frames failed, last: {error}"
        return f"tracking frame failed ({track.failures}/{lost_after}, {kind}): {error}"


def _velocity(before, after, dt: float, drop_px: float, previous: np.ndarray | None = None) -> np.ndarray:
    """Image velocity (px/s) from two positions ``dt`` s apart, averaged with the ``previous`` estimate
    (half each: a detection's jitter is not a motion); a step of half a drop or more is a drop, not a
    motion that goes on (zero)."""
    step = np.asarray(after, float) - np.asarray(before, float)
    if float(np.linalg.norm(step)) >= 0.5 * drop_px:
        return np.zeros(2)
    return step / dt if previous is None else 0.5 * (step / dt + previous)
