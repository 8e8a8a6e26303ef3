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

"""Tip hypotheses of a left pass: the CCIC candidates closed and given a grasp, and the choice of one."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import NotFoundError
from ..geometry.polyline import arc_length, closed_length
from ..geometry.rings import Rings
from ..left import ccic as ccic_mod
from ..left.ccic_tip import body_of, fade_of, tip_of_outline
from ..left.grasp import refine_grasp
from ..params import BinarizeConfig, CcicConfig, IpdicConfig, KeypointsConfig


@dataclass
class _Hypothesis:
    """One tip candidate closed into its outline, with the grasp found on that outline."""

    cand: ccic_mod.Candidate
    closed: np.ndarray
    tip: np.ndarray
    width: float
    holes: list
    grasp: Any  # keypoints.GraspRefinement
    axis: np.ndarray  # thread axis at the tip, pointing out of it
    rings: Rings  # ``closed`` and ``holes``, with the arc length of ``closed``
    faint: bool = False  # the tip was taken off faint fibres (``faint_end``)


@dataclass(frozen=True)
class _Missed:
    """A candidate's outline without a grasp for the grasp click (it misses the click's RoI or has no
    opposite edge there): ``refine_grasp``'s ``error`` and the outline's (centreline tip, width), a
    piece the rescue pass may bridge from (``left_pass._rescue_holds``)."""

    error: NotFoundError
    piece: tuple


def _hypothesis(contours, cand, grasp_click, cp: CcicConfig, kp: KeypointsConfig, ip: IpdicConfig,
                band) -> _Hypothesis | _Missed:
    """Close the candidate's outline from its tip and refine the grasp on it (``_Missed`` when the
    outline does not pass the grasp click's RoI)."""
    closed = ccic_mod.close_from_tip(contours[cand.contour], cand.tip_index)
    holes = ccic_mod.holes_of(contours, cand.contour, closed)
    rings = Rings([closed] + holes)
    tip, width, axis, faint = tip_of_outline(closed, band.scale, cp.tip_offset, cp.fibre_ratio, rings.arc,
                                             body_of(cp), fade_of(cp, band))
    try:
        grasp = refine_grasp(rings, grasp_click, width, kp, ip)
    except NotFoundError as exc:  # no grasp on this outline
        return _Missed(exc, (tip, width))
    return _Hypothesis(cand, closed, tip, width, holes, grasp, axis, rings, faint)


def _far_apart(contour: np.ndarray, i: int, j: int, sep: float) -> bool:
    """Outline elements ``i`` and ``j`` of a closed contour are more than ``sep`` px of arc apart both ways."""
    s = arc_length(contour)
    total = closed_length(contour, s)
    a = abs(s[i] - s[j])
    return min(a, total - a) > sep


def _choose_hypothesis(hyps: list[_Hypothesis], tip_click, grasp_click, cp: CcicConfig,
                       kp: KeypointsConfig) -> _Hypothesis:
    """Both clicks decide jointly which candidate is the tip (extends Eq. 7).

    0. A candidate whose grasp is no foot of the grasp click (``GraspRefinement.foot``: the
       click's only feet on that outline lie within the tip zone, i.e. the grasp click points at
       that very end) is dropped while others remain.
    1. The thread: the candidate of least Eq. 6 penalty plus ``p_2`` times the distance from the
       grasp click to the grasp found on that candidate's outline (a candidate whose outline
       misses the grasp click's RoI has no hypothesis at all).
    2. Its ends: when the same outline holds another candidate more than ``4 eta_2`` of outline
       away on both sides and as narrow as a thread end (``d_1`` at most two widths), the two
       are the thread's two ends (a long thread laid in a closed shape, with the grasp at its exit
       point near the cut tip, paper Sec. IV-D).
    3. Exit point (addition to the paper, from that protocol: the grasp is set at the exit point,
       where the thread leaves the tissue, and no grasp is planned within a cut tip's zone of
       ``2 eta_2`` of arc): an assignment whose grasp lies in that zone of the thread's other end
       but more than ``ccic.exit_widths`` of its widths short of it is dropped while another
       assignment has its grasp at its other end (within ``exit_widths``) - that end is the exit
       point, and the end the grasp falls just short of is the cut tip.
    4. Each click is 20-70 px off, so the tip click alone can be nearer the wrong end; of the
       remaining assignments the one with the smaller sum of click distances, |tip click - tip| +
       |grasp click - grasp|, wins. Eq. 6's ``n`` and ``d_1`` terms are left out here: for two
       ends of one thread they measure where the RoI cuts the outline, not which end was clicked.
    """
    if any(h.grasp.foot for h in hyps):  # a grasp click aimed at a candidate's own tip rules it out
        hyps = [h for h in hyps if h.grasp.foot]
    score = [h.cand.penalty + cp.p_2 * float(np.linalg.norm(grasp_click - h.grasp.point)) for h in hyps]
    best = hyps[int(np.argmin(score))]
    ring = best.closed
    s, total = best.rings.arc, best.rings.closed_length  # ``arc_length`` and ``closed_length`` of ``ring``
    sep = 4.0 * kp.eta_2
    n = len(ring)
    ends = [best]
    for h in hyps:
        if h is best or h.cand.contour != best.cand.contour:
            continue
        a = s[(h.cand.tip_index - best.cand.tip_index) % n]  # arc from best's tip to h's tip
        if min(a, total - a) > sep and h.cand.d1 <= 2.0 * best.width:  # a thread end: d_1 ~ one width
            ends.append(h)
    if len(ends) > 1:
        zone = 2.0 * kp.eta_2
        # distance from each assignment's grasp to the thread's other end, px and in that end's widths
        far = [min((float(np.linalg.norm(h.grasp.point - e.tip)), e.width) for e in ends if e is not h)
               for h in ends]
        at_exit = [d <= cp.exit_widths * w for d, w in far]
        short = [not a and d < zone for a, (d, _) in zip(at_exit, far)]
        if any(at_exit) and any(short):
            ends = [h for h, sh in zip(ends, short) if not sh]
    cost = [float(np.linalg.norm(tip_click - h.tip) + np.linalg.norm(grasp_click - h.grasp.point)) for h in ends]
    return ends[int(np.argmin(cost))]


def _candidates(contours, roi, tip_click, cp: CcicConfig, b: BinarizeConfig, band) -> list:
    """The valid CCIC candidates in ``roi``, least penalty first, at most ``ccic.max_hypotheses``."""
    cands = [c for c in ccic_mod.roi_candidates(contours, roi, tip_click, cp, band.scale) if c.valid]
    if cp.p_4 > 0:  # the thread contrast near the tip click, as binarize measured it
        cands = ccic_mod.with_contrast(cands, contours, band.darkness, (band.x0, band.y0),
                                       band.threshold / b.threshold_frac, cp)
    cands = sorted(cands, key=lambda c: c.penalty)[:cp.max_hypotheses]
    return cands


def _add_hypotheses(cands, contours, grasp_click, cp: CcicConfig, kp: KeypointsConfig, ip: IpdicConfig, band,
                    hyps: list, missed: list):
    """Append to ``hyps`` a hypothesis per candidate that can still win and to ``missed`` the piece of
    each candidate without a grasp (``_Missed``); returns the last such candidate's ``NotFoundError``, else None."""
    failure = None
    bound = np.inf  # best stage-1 score among hypotheses with a foot
    for cand in cands:
        # a candidate of penalty >= bound cannot win stage 1 of _choose_hypothesis; it is
        # needed only as the possible other end of an outline already holding a hypothesis
        if cand.penalty >= bound and not any(
                h.cand.contour == cand.contour and _far_apart(contours[cand.contour], h.cand.tip_index,
                                                              cand.tip_index, 4.0 * kp.eta_2)
                for h in hyps):
            continue
        h = _hypothesis(contours, cand, grasp_click, cp, kp, ip, band)
        if isinstance(h, _Missed):
            failure = h.error
            missed.append(h.piece)
            continue
        hyps.append(h)
        if h.grasp.foot:
            bound = min(bound, cand.penalty + cp.p_2 * float(np.linalg.norm(grasp_click - h.grasp.point)))
    return failure
