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

"""The schema's sections of the left image: binarisation, contours, CCIC, key points and the working
scale (``SCHEMA`` in ``schema.py`` assembles every section)."""
from __future__ import annotations

from .spec import Spec

LEFT_SECTIONS: dict[str, dict[str, Spec]] = {
    "binarize": {
        "channel": Spec(str, "Grey channel: max (of B, G, R; keeps red vessels bright), gray (luminance), one "
                        "colour channel (b, g, r) or auto (per detection, of b, g, r and max the one where the "
                        "thread at the tip click has the highest contrast, max unless beaten by auto_margin: a "
                        "brightly dyed thread).", choices=("max", "gray", "b", "g", "r", "auto")),
        "auto_margin": Spec(float, "channel auto: another channel replaces max only when its contrast is this "
                            "many times that of max.", 1.0, 10.0),
        "auto_clip_gap": Spec(float, "channel auto: a colour channel clipped at its top level on a share of the "
                              "tip click's box more than this below max's is left out (over-exposure).", 0.0, 1.0),
        "polarity": Spec(str, "Thread darker (dark: dyed threads) or lighter (bright: undyed/white threads) than "
                         "its surroundings.", choices=("dark", "bright")),
        "kernel_px": Spec(int, "Side of the closing kernel of the relative black-hat; > thread width (px).", 3, 101),
        "eps": Spec(float, "Added to the closing in the black-hat ratio; damps dark-pixel noise (grey levels).", 0.0,
                    255.0),
        "threshold_frac": Spec(float, "Mask threshold as a fraction of the local thread contrast.", 0.05, 0.95),
        "peak_pixels": Spec(int, "Thread contrast = this-th largest black-hat ratio in the tip RoI (pixel count).", 1,
                            100000),
        "min_contrast": Spec(float, "Lowest allowed threshold of the black-hat ratio.", 0.0, 1.0),
        "floor_frac": Spec(float, "Lowest local threshold as a fraction of the thread contrast near the tip click.",
                           0.0, 1.0),
        "retry_floor_frac": Spec(float, "Floor of a second pass when the thread found misses the grasp click.", 0.0,
                                 1.0),
        "local_px": Spec(int, "Window of the local contrast peak the threshold follows (px).", 3, 301),
        "min_peak": Spec(float, "Thread contrast (black-hat ratio) below this near the tip click: no thread.", 0.0,
                         1.0),
        "band_margin": Spec(int, "Margin around the thread pieces of the processed band (px).", 0, 500),
        "outline_density": Spec(float, "Band selection: a coarse (half-resolution) mask denser than this share is "
                                       "labelled, a sparser one outlined (speed only: the same band).", 0.0, 1.0),
        "max_hole_area": Spec(float, "Holes in the mask smaller than this are filled (px^2).", 0.0, 1e6),
        "max_hole_width": Spec(float, "Holes thinner on average (2 area / perimeter) are filled too (px).", 0.0, 100.0),
        "min_blob_area": Spec(float, "Mask pieces smaller than this are removed (px^2).", 0.0, 1e6),
        "max_mask_share": Spec(float, "A mask covering more than this share of its band (fine stage) or of the "
                               "tip click's box (coarse stage) is texture, not a thread: no thread there.", 0.01, 1.0),
        "hysteresis": Spec(float, "Mask pixels down to this fraction of the local threshold are kept when joined "
                           "to pixels above it (1 = no hysteresis).", 0.1, 1.0),
        "plain_hysteresis": Spec(float, "Hysteresis of a band on a plain background (1 = never; also lets min_peak "
                                        "drop, binarize.plain_min_peak): a faint stretch of a thin thread on flat "
                                        "grey or white stays joined.", 0.1, 1.0),
        "plain_level": Spec(float, "plain_hysteresis: a background is plain when the plain_quantile of the darkness "
                                   "of the band's pixels under the threshold is below this share of it.", 0.0, 1.0),
        "plain_margin": Spec(float, "plain_min_peak: on a plain background a thread needs this many times the tip "
                                    "box's plain_quantile of darkness (at least min_contrast).", 1.0, 100.0),
        "plain_quantile": Spec(float, "plain_hysteresis / plain_min_peak: the quantile of the darkness taken as the "
                                      "background's level.", 0.5, 1.0),
        "retry_hysteresis": Spec(float, "hysteresis of the second pass (thread found misses the grasp click).",
                                 0.1, 1.0),
        "rescue_hysteresis": Spec(float, "hysteresis of a third pass when neither pass reaches the grasp click "
                                         "(a long faded stretch; >= retry_hysteresis = no third pass).", 0.1, 1.0),
        "rescue_min_ridge": Spec(float, "The third pass stands only when this share of its key point chain runs "
                                        "on a thread-wide darkness ridge.", 0.0, 1.0),
        "haze_percentile": Spec(float, "A detection that finds no thread is repeated with a hazy image's black level "
                                       "(this percentile of its grey channel) subtracted (0 = no repeat).",
                                0.0, 50.0),
        "haze_max_range": Spec(float, "That repeat takes off an image's black level L only when its grey range "
                                      "(W - L) / W, W its white level (the same percentile from above), is at most "
                                      "this: a hazy, compressed range, not a clear scene with a high black level.",
                               0.0, 1.0),
        "haze_min_peak": Spec(float, "min_peak of that repeat: the removal also lifts the contrast of textures "
                                     "near a stray click (to about 0.4-0.55), a hazy thread's comes back near its "
                                     "clear value.", 0.0, 1.0),
        "haze_min_snr": Spec(float, "That repeat runs only when the thread's contrast at the tip click in grey "
                                    "levels (closing - grey) is at least this many times the grey channel's noise "
                                    "there: the removal lifts the relative darkness of sensor noise too.", 0.0, 1000.0),
    },
    "contour": {
        "max_iterations": Spec(int, "Layer 3: cap on layer-2 repetitions (Alg. 2 step 3).", 1, 1000),
        "upsample": Spec(int, "Band upsampling before thresholding (1 = none); contours map back subpixel.", 1, 4),
        "min_outline": Spec(int, "Traced outlines of fewer contour pixels (of the upsampled band) are dropped "
                                 "(specks).", 1, 10000),
    },
    "ccic": {
        "eta_1": Spec(int, "Eq. 5: arc length between the three points of the angle change (px, paper: 8).", 2, 64),
        "p_1": Spec(float, "Eq. 6: scale of the end-to-end width d_1 in exp(d_1/p_1 - 1) (px).", 1e-3, 1e4),
        "p_2": Spec(float, "Eq. 6: weight of the tip-to-click distance d_2 (1/px).", 0.0, 1e3),
        "p_3": Spec(float, "Eq. 6: weight of 1/n, n = piece length in contour elements (original px).", 0.0, 1e6),
        "p_4": Spec(float, "Added to Eq. 6: weight of a candidate's contrast deficit 1 - c/peak (darkness on its "
                           "mid-line near the tip over the thread contrast at the tip click; 0 = off).", 0.0, 1e3),
        "roi_size": Spec(int, "Side of the square RoI around the tip click (px).", 16, 2048),
        "retry_roi_size": Spec(int, "Side of the larger RoI of a second pass when the first finds no tip (px).", 16,
                               4096),
        "max_hypotheses": Spec(int, "Tip hypotheses per RoI: this many valid candidates (least Eq. 6 penalty first) "
                                    "are closed and given a grasp, for both clicks to choose from.", 1, 64),
        "max_d1": Spec(float, "Property 2: candidates with end-to-end distance d_1 above this are rejected (px).", 1.0,
                       1e4),
        "min_tip_angle": Spec(float, "Candidates whose largest angle change (Eq. 5) is below this are rejected (deg).",
                              0.0, 180.0),
        "piece_tips": Spec(int, "Eq. 5 tips per candidate piece: its largest angle change and further local "
                                "maxima above min_tip_angle, up to this many in all.", 1, 64),
        "tip_offset": Spec(float, "Centreline end = contour tip moved back by this many thread widths.", 0.0, 2.0),
        "fibre_ratio": Spec(float, "A tip protrusion narrower than this many thread widths for more than one width "
                                   "of arc is a frayed fibre: the tip is taken where the full-width thread ends "
                                   "(0 = off).",
                            0.0, 1.0),
        "body_width_px": Spec(float, "The thread body's width (px) the frayed-fibre test compares with; 0 = the "
                                     "working scale's estimate of the body (a thread wider than "
                                     "scale.max_width_px), else the width at the tip.", 0.0, 1e4),
        "fibre_reach": Spec(float, "With the body's width known, the fibre test follows the tip's outline this many "
                                   "body widths: fibres laid side by side can stick out that far.", 0.0, 100.0),
        "fibre_body_share": Spec(float, "Past a frayed fibre, the full-width thread (the tip's reference) starts "
                                        "where the outline is this share of the body's width wide: fibres fanning "
                                        "out of the end widen it gradually (0 = where the fibre ends).", 0.0, 1.0),
        "fibre_turn_deg": Spec(float, "A tip protrusion narrower than fibre_body_share of the body that runs off the "
                                      "body's axis by more than this angle is a loose fibre too: the tip is taken "
                                      "where it leaves the body (0 = off).", 0.0, 90.0),
        "fibre_fade_share": Spec(float, "Fainter fibres as wide as the thread and in line with it: along the tip's "
                                        "outline, the body starts where the darkness across it first peaks at this "
                                        "share of the body's peak (the median over fibre_reach / 2 to 3 fibre_reach "
                                        "/ 2 widths of arc; 0 = off).", 0.0, 1.0),
        "fibre_fade_peak": Spec(float, "The faint protrusion before the body's start is loose fibres only when its "
                                       "median peak darkness is below this share of the body's (a thread paling "
                                       "towards its end rises to the body's darkness gradually).", 0.0, 1.0),
        "fibre_fade_widths": Spec(float, "... and when it is longer than this many body widths of arc (a thread's "
                                         "own blurred end fades over less than a width).", 0.0, 100.0),
        "fibre_fade_width": Spec(float, "... and when its median width is below this share of the thread's (fibres "
                                        "are thinner than the thread; its own pale or blurred end is not).", 0.0,
                                 1.0),
        "exit_widths": Spec(float, "Two ends of one thread in the tip RoI: a grasp within this many widths of the "
                                   "other end is at the exit point; one short of an end by more (within 2 eta_2) "
                                   "marks that end as the cut tip (0 = off).", 0.0, 20.0),
    },
    "keypoints": {
        "eta_2": Spec(int, "Key point spacing, in original pixels of contour length (paper: 25 elements).", 2, 500),
        "roi_size": Spec(int, "RoI of Algorithm 3: contour points within half of this of the grasp click (px).", 8,
                         1024),
        "max_width_ratio": Spec(float, "Alg. 3/4 pairs farther apart than this many thread widths are rejected.", 1.0,
                                20.0),
        "on_edge_direction": Spec(str, "Alg. 4 line: from the last key point (paper) or the local contour tangent.",
                                  choices=("paper", "tangent")),
        "profile_refine": Spec(bool, "Move each key point to the darkness centroid across the thread (subpixel)."),
        "body_width_walk": Spec(bool, "The key points' profiles scale with the median Alg. 4 pair distance along the "
                                      "walk when narrower than the width at the tip (fibres widen a frayed tip)."),
        "frayed_body_width": Spec(bool, "As body_width_walk, only when the tip was taken off a frayed fibre (the "
                                        "outline's apex over 1.5 widths from the centreline's end)."),
        "lit_side_level": Spec(float, "Centring across a thread lit on one side: its edges are where the darkness "
                                      "crosses this share of the binarisation threshold (0 = off).", 0.0, 0.5),
        "lit_side_min_offset": Spec(float, "The edges' mid-point replaces the darkness centroid when more than this "
                                           "many thread widths from it.", 0.0, 0.5),
        "nearer_ratio": Spec(float, "A thread piece not connected to the tip's outline and nearer the grasp click "
                                    "than this share of the grasp's distance (and by over two widths) is the "
                                    "thread the click designates: retry, else refuse (0 = off).", 0.0, 1.0),
        "bridge_widths": Spec(float, "Follow the thread across a gap of its mask (glint, lint, occlusion): two "
                                     "piece ends facing each other at most this many thread widths apart are "
                                     "joined (0 = off).",
                              0.0, 20.0),
        "bridge_angle": Spec(float, "Gap bridging: each end's axis within this of the direction to the other (deg).",
                             0.0, 90.0),
        "bridge_end_angle": Spec(float, "Gap bridging: a piece ends where its outline turns by at least this over "
                                        "two ccic.eta_1 chords (deg; an end cap turns ~180, a bend far less).",
                                 60.0, 180.0),
        "bridge_width_ratio": Spec(float, "Gap bridging: the two ends' widths within this factor of each other "
                                          "(ends side by side near the tip click excepted).", 1.0, 100.0),
        "bridge_max_ends": Spec(int, "Gap bridging: ends looked for per outline (a thread piece has two; more is "
                                     "clutter, no piece to follow).", 1, 64),
        "bridge_tip_pieces": Spec(int, "Short pieces (a run of glints at the thread's end) the tip is followed across "
                                       "beyond its outline, at most.", 0, 64),
        "trace_bridge_widths": Spec(float, "Loop tracing (Fig. 14): the centreline tracer crosses at most this many "
                                           "thread widths without a single-thread section (a shallow crossing with a "
                                           "wider, lifted strand); farther on, the thread has ended.", 0.0, 100.0),
        "spur_turn_deg": Spec(float, "Outline walk: key points turning back by more than this (deg) and retracing "
                                     "their own path went out along a side branch (a vessel or fibre joined to "
                                     "the thread's outline) and back; they are dropped (180 = off).", 90.0, 180.0),
        "spur_retrace_widths": Spec(float, "Outline walk: a key point within this many thread widths of the path "
                                           "walked out (or back) retraces it (the side branch's ends of a spur).",
                                    0.0, 2.0),
        "bend_widths": Spec(float, "Outline walk: where the chord between two consecutive key points strays more "
                                   "than this many thread widths from the thread's centreline (a tight bend cut "
                                   "across), the centreline point farthest from the chord becomes a key point, "
                                   "recursively; its right match is optional (stereo.bend_match). 1.75: the chord "
                                   "leaves what verify's left_on_thread counts as on the thread, w + "
                                   "verify.tolerance_px from the centreline, for a 2 px thread (0 = off).",
                            0.0, 10.0),
    },
    "scale": {
        "max_width_px": Spec(
            float, "Working scale: a thread estimated wider than this near the tip click (px) is detected in "
            "images reduced by an integer factor (the paper's pixel sizes assume 2-9 px threads).", 1.0, 1e4),
        "target_width_px": Spec(float, "Working scale: the reduction brings the thread's width to about this (px).",
                                1.0, 1e4),
        "wide_kernels": Spec(int, "Working scale: the width estimate's closing is this many times binarize.kernel_px "
                                  "(plus one), so it also fills a thread too wide for that kernel.", 1, 32),
        "body_min_widths": Spec(float, "Working scale: a thick body holding less than half of the dark area near the "
                                       "tip click (thin lint or vessels hold the rest) still gives the width when its "
                                       "bounding rectangle is this many times as long as wide (a thread piece, "
                                       "not a round speck; 0 = never).", 0.0, 100.0),
    },
}
