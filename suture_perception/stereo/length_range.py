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

"""How much longer the thread may be than its published length where the images do not measure its depth.

Where the left thread runs within a small angle of its epipolar lines, a depth change moves the right
image along the right thread, hardly across it: an error ``e`` of the thread's centre across the thread
(``reconstruction.across_noise_px``) is ``e / sine`` px along the line, ``Z^2 / (f B)`` times that in depth
(``StereoCalibration.depth_error``). The published curve takes such a stretch's depth from 3D continuity
(interpolated key points, the depth smoothing), so a real dip or lift there (a thread sagging 1-2.5 mm
between two stitches) is smoothed over and the length comes out short (bench_length_loss: vga_thin 11 -11.6 %,
far 38 -9.1 %: the dip moves the right thread 0.03-0.5 px across itself at sines 0.01-0.2, about the
centres' own error).

A stretch is a run of key points whose depth was not measured (``depth_filled``: IPdIC interpolated it, or
``depth_fit`` had no measurement within a key point spacing; without it, those crossing the epipolar lines at a
sine below ``depth_fit_min_sine``). Its ends are the measured key points around it (the thread's end where
there is none). A deviation of the depth there by up to ``outlier_sigma / 2`` of the depth resolution at the
worst key point (the deviation ``interval_depth`` would not insert as disagreeing) is not ruled out by the
images, capped at ``unmeasured_max_slope`` times half the stretch's arc (nearer the lines stereo bounds no dip
at all: the prior is a limp thread's steepest slope). One dip of amplitude ``A`` with its sides at that
slope ``m`` (between two measured ends; a lift at an open end has one side) adds ``2 A (sqrt(1 + 1/m^2) - 1/m)``
to the length (0.83 A at 45 deg); the stretches' sum is ``uncertainty_m``: the length may be that much longer
(a dip or a lift only lengthens the published curve, which takes the chord in depth). More than one dip per
stretch, or steeper ones, would add more: it is the uncertainty of one unresolved dip, not a bound. Off
(zeros) with ``unmeasured_max_slope`` 0.

A measured depth the smoothing overrode counts too (``overridden``): a dip narrower than the key point spacing
is seen by one key point only, and the outlier test (``depth_weights._depth_weights``) cannot tell it from a
mismatch (bench_length_loss noisy_1x 29: -8.7 % with every depth measured, the dip's key points 2.9 and 2.2
sigmas off the published curve). Where the published depth departs from a measured key point's triangulated one
by more than ``outlier_sigma / 2`` of its ``depth_sigmas`` (a disagreement: ``interval_depth`` inserts a sample
that far off the curve), the thread may dip as deep as that measurement allows (the departure plus
``outlier_sigma / 2`` of its sigma), one dip per run of such key points with the same sides and cap. Only up to
where the outlier test's soft band ends (``_SOFT_BAND[1] outlier_sigma``): a depth farther off is set aside
entirely as a mismatch, and mismatches are far more common than single-key-point dips (counting them too,
bench_length_range flagged 47 more of 959 right lengths above 5 %, thick_frayed's rejected mismatches at 13-33
sigmas by 9-30 %; a 2 mm dip 1 mm wide, exactly measured, stays 5.6 % short and uncounted). Except a run of two
or more neighbouring key points set aside alike (``depth_weights._agree``: departing the same way, each within
``outlier_sigma`` of the next): a dip as wide as the key point spacing is measured by each of them, each predicted
from the other looks a mismatch, and the curve takes the chord (a 2 mm dip over two key points: 6 % short with every
depth measured and set aside); such a run counts however far off.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.calibration import StereoCalibration
from ..params import ReconstructionConfig
from .depth_weights import _SOFT_BAND, _agree
from .reconstruction import depth_sigmas, key_sines


@dataclass(frozen=True)
class LengthRange:
    """The published length's one-sided uncertainty from stretches with an unmeasured depth."""

    unmeasured_m: float = 0.0    # 3D arc of the curve inside stretches whose depth is not measured
    uncertainty_m: float = 0.0   # the length may be this much longer (module docstring)
    stretches: int = 0           # how many such stretches
    overridden: int = 0          # runs of measured key points whose depth the smoothing set aside (module docstring)

    def to_json(self) -> dict:
        return {"depth_unmeasured_m": round(self.unmeasured_m, 6), "length_uncertainty_m": round(self.uncertainty_m, 6),
                "unmeasured_stretches": int(self.stretches), "overridden_stretches": int(self.overridden)}


def _runs(weak: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``weak``."""
    edges = np.diff(np.concatenate([[0], weak.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _arc(p: np.ndarray) -> np.ndarray:
    """Cumulative arc length of the polyline ``p`` from its first point."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def _along(uv: np.ndarray, kl: np.ndarray) -> np.ndarray:
    """Index of each key point's sample on the curve whose left image is ``uv`` (tip to grasp, as ``kl``): at
    the same share of the left arc (a nearest point would jump to the other strand where the thread crosses
    itself)."""
    share, key_share = _arc(uv), _arc(kl)
    at = np.searchsorted(share / max(share[-1], 1e-12), key_share / max(key_share[-1], 1e-12))
    return np.clip(at, 0, len(uv) - 1)


def _dip_extra(amp: float, span: float, slope: float, sides: float) -> float:
    """The length one dip of amplitude ``amp`` adds over ``span`` of arc, its ``sides`` (1 or 2) at ``slope``
    and its amplitude capped at half the span's rise at that slope (module docstring)."""
    amp = min(amp, 0.5 * slope * span)
    return sides * float(np.hypot(amp / slope, amp) - amp / slope)


def _agreeing_runs(beyond: np.ndarray, dev: np.ndarray, sigma: np.ndarray, outlier_sigma: float) -> np.ndarray:
    """The runs of two or more neighbouring key points in ``beyond`` whose departures ``dev`` from the
    published depth (sigmas ``sigma``) agree (``depth_weights._agree``: one direction, each within
    ``outlier_sigma`` of the next): a dip measured by each of them (module docstring)."""
    out = np.zeros(len(beyond), bool)
    for a, b in _runs(beyond):
        if b > a and _agree(dev[a:b + 1], sigma[a:b + 1], outlier_sigma):
            out[a:b + 1] = True
    return out


def _overridden(calib: StereoCalibration, P: np.ndarray, smoothed: tuple[np.ndarray, np.ndarray],
                keys: tuple[np.ndarray, np.ndarray, np.ndarray | None], rec: ReconstructionConfig
                ) -> tuple[float, int]:
    """(extra length, runs) of the measured key points whose triangulated depth the smoothing overrode
    (module docstring); ``smoothed`` (triangulated points, published nodes), (G', 3) each; ``keys`` the left
    key points, their ``key_sines`` and ``filled`` (used when G' = G: one node per key point)."""
    raw, nodes = (np.asarray(a, float) for a in smoothed)
    if len(raw) != len(nodes) or len(raw) < 3:
        return 0.0, 0
    kl, sine, filled = keys
    uv, sine = (kl, sine) if len(kl) == len(raw) else (calib.left.project(raw), None)
    sigma = depth_sigmas(calib, uv, raw[:, 2], rec, sine)
    dev = raw[:, 2] - nodes[:, 2]
    off = np.abs(dev)
    half = 0.5 * float(rec.outlier_sigma) * sigma
    beyond = off > _SOFT_BAND[1] * float(rec.outlier_sigma) * sigma  # alone: a mismatch
    over = (off > half) & ~beyond
    if filled is not None and len(filled) == len(raw):
        measured = ~np.asarray(filled, bool)  # an interpolated depth is no measurement (the stretches above)
        over, beyond = over & measured, beyond & measured
    over |= _agreeing_runs(beyond, dev, sigma, float(rec.outlier_sigma))
    if not over.any():
        return 0.0, 0
    arc = _arc(P)[_along(calib.left.project(P), uv)]  # only here: most results override nothing
    slope, last, runs, extra = float(rec.unmeasured_max_slope), len(raw) - 1, _runs(over), 0.0
    for a, b in runs:
        amp = float(np.max(off[a:b + 1] + half[a:b + 1]))
        sides = 2.0 if 0 < a and b < last else 1.0
        extra += _dip_extra(amp, float(arc[min(b + 1, last)] - arc[max(a - 1, 0)]), slope, sides)
    return extra, len(runs)


def length_range(calib: StereoCalibration, points: np.ndarray, keypoints_left: np.ndarray,
                 filled: np.ndarray | None, rec: ReconstructionConfig,
                 smoothed: tuple[np.ndarray, np.ndarray] | None = None) -> LengthRange:
    """The ``LengthRange`` (module docstring) of the published curve ``points`` (N, 3, tip first) through the
    left key points ``keypoints_left`` (G, 2, original pixels); ``filled`` IPdIC's interpolated key points
    (G,) or None; ``smoothed`` (optional): the reconstruction's (``raw_points``, ``keypoints_3d``), for the
    measured depths it overrode."""
    slope, kl, P = float(rec.unmeasured_max_slope), np.asarray(keypoints_left, float), np.asarray(points, float)
    if slope <= 0.0 or len(kl) < 3 or len(P) < 2:
        return LengthRange()
    sine = key_sines(calib, kl)
    if filled is not None and len(filled) == len(kl):
        weak = np.asarray(filled, bool).copy()
    else:
        weak = sine < float(rec.depth_fit_min_sine)
    weak[0] = False  # the tip: an end, matched along the epipolar line itself (``right_tip``)
    at = _along(calib.left.project(P), kl)
    arc = _arc(P)[at]
    noise = float(rec.across_noise_px) or float(rec.disparity_noise_px)
    unmeasured = extra = 0.0
    runs = _runs(weak)
    for a, b in runs:
        hi = min(b + 1, len(kl) - 1)
        span = float(arc[hi] - arc[a - 1])
        worst = float(np.max(calib.depth_error(P[at[a:b + 1], 2], noise / np.maximum(sine[a:b + 1], 1e-6))))
        sides = 2.0 if b + 1 < len(kl) else 1.0  # a dip between measured ends, a lift at the grasp
        extra += _dip_extra(0.5 * float(rec.outlier_sigma) * worst, span, slope, sides)
        unmeasured += span
    more, over = (0.0, 0) if smoothed is None else _overridden(calib, P, smoothed, (kl, sine, filled), rec)
    return LengthRange(unmeasured, extra + more, len(runs), over)
