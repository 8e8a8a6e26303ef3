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

"""The parameter schema: every parameter's type, valid range and one-line meaning, by section.

The default *values* live only in ``config/params.yaml``; ``params.load_params()`` checks them against
``SCHEMA``. To add a parameter: add a ``Spec`` to the right section of ``SCHEMA`` and its value to
``config/params.yaml``. ``docs/parameters.md`` is generated from this table (``make docs``).
"""
from __future__ import annotations

from dataclasses import dataclass

NODE_NAME = "suture_perception"
CONSOLE_NODE_NAME = "suture_perception_console"


@dataclass(frozen=True)
class Spec:
    """One parameter: python type (int, float, bool, str), inclusive range, description."""

    type: type
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] | None = None


# Section -> name -> Spec. Paper symbols keep their paper names (eta_1, p_1, ...).
SCHEMA: dict[str, dict[str, Spec]] = {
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
    },
    "ipdic": {
        # vp_*: the virtual point set V^C of Section III-C (virtual_points.py)
        "vp_depth_min": Spec(float, "Virtual points: nearest depth layer, Z in the left frame (m); 0: the nearest "
                             "depth at which the two views overlap.", 0.0, 100.0),
        "vp_depth_max": Spec(float, "Virtual points: farthest depth layer, Z in the left frame (m); 0: the farthest "
                             "depth with 1 px of parallax.", 0.0, 100.0),
        "vp_refit_factor": Spec(float, "Virtual points: a right tip found outside vp_depth_min..max gets a V^C from "
                                       "about its depth / this factor to its depth x this factor (bounds are "
                                       "powers of it, so nearby depths share one V^C).", 1.05, 10.0),
        "vp_depth_layers": Spec(int, "Virtual points: number of depth layers between min and max.", 1, 200),
        "vp_grid_step_px": Spec(float, "Virtual points: spacing of the left-image grid of each layer (px).", 2.0,
                                1024.0),
        "vp_margin_px": Spec(float, "Virtual points: keep points at least this far inside both images (px).", 0.0,
                             256.0),
        "vp_max_grid_points": Spec(int, "Virtual points: at most about this many grid points over all layers; a "
                                   "larger image widens the grid step (bounds V^C's build time and memory).", 1000,
                                   10_000_000),
        # matcher (ipdic.py, baseline.py): Sections III-B (right tip) and III-C (key points)
        "matcher": Spec(str, "Right key point matcher: ipdic (Sec. III-C) or baseline (epipolar x centreline).",
                        choices=("ipdic", "baseline")),
        "variant": Spec(str, "IPdIC flavour: paper (affine prediction + Update 2 only) or epipolar (prediction "
                             "on the key point's epipolar line, the nearest centreline crossing of that line).",
                        choices=("paper", "epipolar")),
        "triangle_k": Spec(int, "Update 1: number of nearest virtual points searched for the max triangle (Eq. 13).",
                           3, 500),
        "triangle_plane": Spec(str, "Update 1: virtual points nearest in 3D used as they are (virtual, paper) or "
                                    "nearest in the left image slid to the key point's depth (anchor).",
                               choices=("virtual", "anchor")),
        "interpolate_depth": Spec(bool, "epipolar variant: key points without an epipolar crossing get the depth "
                                        "interpolated from matched neighbours and the thread's far end."),
        "min_triangle_shape": Spec(float, "Update 1: reject triangles with 2*area/longest_edge^2 below this "
                                          "(near-collinear).", 0.0, 0.8),
        "update_distance_px": Spec(float, "Update 2: prediction farther than this from the right contour -> "
                                          "Alg. 3, else Alg. 4 (paper: 1 px).", 0.0, 100.0),
        "max_epipolar_px": Spec(float, "epipolar variant: drop a right key point farther than this from its "
                                       "epipolar line (px).", 0.1, 100.0),
        "snap_radius_widths": Spec(float, "epipolar variant: use a centreline crossing of the epipolar line only "
                                          "within this many thread widths of the prediction.", 0.1, 50.0),
        "tip_views_widths": Spec(float, "A right tip match farther than this many right thread widths from the right "
                                        "thread's centre: the tip moved back along the left thread to where its "
                                        "match at the first key point's depth lies on the right thread (0 = off).",
                                 0.0, 5.0),
        "pale_core_widths": Spec(float, "Right key points and depth fit: two dark edge runs across the thread, "
                                        "alike, each narrower than its width and together at most this many "
                                        "widths wide, are one pale-cored thread (0: off).", 0.0, 10.0),
        "max_chord_widths": Spec(float, "Epipolar chord through the thread longer than this many widths is not "
                                        "a crossing (line along the thread, loop hole).", 1.0, 100.0),
        "retry_outline_ratio": Spec(float, "Right tip: search again with the retry threshold "
                                           "(binarize.retry_*) when the right outline is shorter than this "
                                           "fraction of the left one (the right mask broke).", 0.0, 1.0),
        "past_grasp_widths": Spec(float, "epipolar variant: a grasp without a crossing takes depths measured on the "
                                         "thread traced past it, up to this many widths (0: off).", 0.0, 200.0),
        "subpixel_min_sine": Spec(float, "epipolar variant: a right key point on a crossing is refined to the local "
                                         "centreline's intersection with its epipolar line only where the sine of "
                                         "their angle is at least this (0.15: ~9 deg).", 0.0, 1.0),
        "far_end_share": Spec(float, "interpolate_depth: the thread's far end (an anchor beyond the grasp) is the "
                                     "sharpest convex turn of an outline between this share of its arc from the "
                                     "tip and 1 - this share (both sides of a thread are about equally long).",
                              0.05, 0.45),
        "min_crossing_angle": Spec(float, "epipolar variant: no centreline crossing is taken where the left thread "
                                          "meets its key point's epipolar line at less than this angle (deg): an "
                                          "error across the thread moves the crossing 1/sin(angle) times as far "
                                          "along the line; the depth is interpolated there.", 0.0, 60.0),
        "search_window_px": Spec(int, "Right tip: side of the sliding window moved along the epipolar curve (px).",
                                 16, 2048),
        "search_step_px": Spec(float, "Right tip: step of the sliding window along the epipolar curve (px).",
                               1.0, 2048.0),
        "max_windows": Spec(int, "Right tip: at most this many sliding windows, in order along the epipolar "
                            "curve (a thread gives 1-6; texture crossing it dozens).", 1, 1000),
        "window_level_frac": Spec(float, "Right tip, when nothing matches at the left threshold: a sliding window "
                                         "goes where the epipolar curve passes darkness of this share of it (a "
                                         "thin thread's peak "
                                         "darkness depends on its sub-pixel phase and fades at its end; the right "
                                         "view may be fainter). Each window is binarised on its own.", 0.05, 2.0),
        "tip_epipolar_px": Spec(float, "Right tip: candidate tips farther than this from the epipolar curve are "
                                       "rejected (px).", 0.5, 500.0),
        "image_edge_px": Spec(float, "Right tip: a sliding window's band edge this near the image edge counts as "
                                     "the image edge, so a thread reaching it leaves the image and is not taken "
                                     "for cut off by the band (px).", 0.0, 50.0),
        "corr_arc_px": Spec(float, "Eq. 9: contour arc length on each side of the tip compared (left px).",
                            10.0, 5000.0),
        "corr_min_arc_share": Spec(float, "Eq. 9: a right outline shorter than the left one is compared over the arc "
                                          "both have, but over at least this share of the left's arc.", 0.05, 1.0),
        "corr_samples": Spec(int, "Eq. 9: points per side of the arc-length-resampled contour signature.", 4, 2000),
        "min_correlation": Spec(float, "Eq. 9: reject the best right candidate below this correlation.", -1.0, 1.0),
        "min_correlation_beyond": Spec(float, "Eq. 9: the same beyond the working volume (vp_depth_min..max), "
                                       "searched when nothing within it matches.", -1.0, 1.0),
        "snap_tip": Spec(bool, "Right tip: move the detected tip onto the left tip's epipolar curve."),
        "tip_crossing_angle": Spec(float, "Right tip: where the left tip's epipolar line crosses the right centreline "
                                   "within three widths of its end at least this steeply (deg), the crossing is the "
                                   "tip, else the foot of the end on the line.", 0.0, 90.0),
    },
    "scale": {
        "max_width_px": Spec(
            float, "Working scale: a thread estimated wider than this near the tip click (px) is detected in "
            "images reduced by an integer factor (the paper's pixel sizes assume 2-9 px threads).", 1.0, 1e4),
        "target_width_px": Spec(float, "Working scale: the reduction brings the thread's width to about this (px).",
                                1.0, 1e4),
        "wide_kernels": Spec(int, "Working scale: the width estimate's closing is this many times binarize.kernel_px "
                                  "(plus one), so it also fills a thread too wide for that kernel.", 1, 32),
    },
    "reconstruction": {
        "max_reprojection_error_px": Spec(
            float, "Reject the 3D result when the mean key-point reprojection error exceeds this (px).", 0.01, 100.0),
        "smoothing": Spec(str, "Curve smoothing: depth_spline (smooth depths along the left rays) or none.",
                          choices=("depth_spline", "none")),
        "disparity_noise_px": Spec(
            float, "Expected right key point error along the epipolar line (px): caps the depth smoothing "
            "and scales the outlier test.", 1e-3, 20.0),
        "across_noise_px": Spec(
            float, "Expected key point error across the thread (px): where the thread crosses its epipolar line "
            "at an angle, a pair's error along the line is at most this / sin(angle) (below disparity_noise_px: the "
            "depth smoothing's weights and outlier test); 0 = disparity_noise_px at every angle.", 0.0, 20.0),
        "outlier_sigma": Spec(float, "Depth residual (in sigmas) beyond which a key point's depth is refitted.", 1.0,
                              100.0),
        "min_keypoint_spacing_px": Spec(float, "Merge consecutive key points closer than this in the left image (px).",
                                        0.0, 100.0),
        "sample_spacing_m": Spec(float, "Spacing of the published 3D curve samples (m).", 1e-5, 0.05),
        "depth_fit": Spec(bool, "Refit the depth along the thread so the 3D curve reprojects onto the right thread "
                          "everywhere (depth_fit.py) before the reconstruction, at small disparities."),
        "depth_fit_max_disparity_px": Spec(
            float, "depth_fit: only where the thread's median disparity is below this (px): with few pixels "
            "of disparity a subpixel error is a large share of the depth and every sample along the thread "
            "counts; with many, IPdIC's key points are already precise.", 0.0, 1e6),
        "depth_fit_iterations": Spec(int, "depth_fit: re-projection passes.", 1, 20),
        "depth_fit_spacing_widths": Spec(float, "depth_fit: left samples this many thread widths apart "
                                         "(at least 2 px).", 0.25, 20.0),
        "depth_fit_max_samples": Spec(int, "depth_fit: at most about this many left samples from tip to grasp "
                                      "(a longer thread spaces them wider; the fit's cost grows with their cube).",
                                      8, 2000),
        "depth_fit_beyond_widths": Spec(float, "depth_fit: the left thread is followed this many widths past the "
                                        "grasp and measured there too (0: not).", 0.0, 1000.0),
        "depth_fit_max_turn_deg": Spec(float, "depth_fit: no right-image measurement at a left sample where the "
                                       "thread turns by more than this (deg): a kink has no across direction.",
                                       1.0, 180.0),
        "depth_fit_min_sine": Spec(float, "depth_fit: a sample measures depth only where the right thread crosses "
                                   "the epipolar direction at more than this sine of the angle.", 0.0, 1.0),
        "depth_fit_gcv_gamma": Spec(float, "depth_fit: cost of each degree of freedom of the depth curve in its "
                                    "cross-validation (1: plain GCV; more: smoother, for the neighbouring samples' "
                                    "correlated errors).", 1.0, 10.0),
        "pose_z": Spec(str, "z axis of the tip, grasp and path poses (x is along the thread, tip to grasp): "
                       "towards_camera (the reversed viewing ray) or into_scene (along the viewing ray, a "
                       "gripper's approach axis; y reversed too).", choices=("towards_camera", "into_scene")),
    },
    "verify": {
        # the self-check of a stereo result (verify.py): every check's value maps to a score, 0 at
        # its *_fail level and 1 at its *_pass level (equal levels: the check is off); confidence =
        # the product of the scores; levels chosen with benchmarks/bench_verify.py (docs/verification.md)
        "min_confidence": Spec(float, "A stereo result is published only when the product of its checks' scores is "
                               "at least this (else: ok false, 'low confidence', no grasp pose); 0 = publish "
                               "everything.",
                               0.0, 1.0),
        "mask_level": Spec(float, "Independent thread mask of each image: relative darkness above this fraction "
                           "of the left thread's contrast at the tip click.", 0.01, 1.0),
        "tolerance_px": Spec(float, "A projected curve sample is on the thread when the mask is within half a "
                             "thread width plus this (px).", 0.0, 20.0),
        "end_widths": Spec(float, "Grasp end check: the thread goes on when the mask is found between one and "
                           "this many widths beyond the grasp.", 1.5, 20.0),
        "bend_arc_mm": Spec(float, "Bend check: the turn of the 3D curve is measured between chords of this "
                            "arc length (mm).", 0.1, 50.0),
        "patch_widths": Spec(float, "Grasp patch check: half side of the left darkness patch around the grasp, in "
                             "thread widths (at least 8 px).", 1.0, 50.0),
        "patch_search_px": Spec(float, "Grasp patch check: the patch is searched along the grasp's epipolar curve "
                                "at least this far (px of disparity) on either side of the grasp's depth, and out to "
                                "grasp_patch_fail widths and grasp_patch_span_fail tolerances of depth (at most 4 "
                                "times this plus 2 widths).",
                                0.5, 100.0),
        "patch_noise": Spec(float, "Grasp patch check: correlation below the best that still matches as well "
                            "within the image noise (the disparities that score so are the grasp's possible depths).",
                            0.0, 1.0),
        "gap_epipolar_deg": Spec(float, "Gap check: a gap bridged in the right thread whose direction is within "
                                 "this angle of the epipolar line hides a possible shift along it.", 0.0, 90.0),
        "gap_max_slope": Spec(float, "Gap check: such a gap fails when the interpolated run around it rises more "
                              "than this depth per lateral distance between its measured ends.", 0.0, 100.0),
        "grasp_tolerance_m": Spec(float, "Grasp resolution check: the grasp error a controller tolerates (m); "
                                  "the larger of this and grasp_tolerance_share of the length counts.", 0.0, 1.0),
        "grasp_tolerance_share": Spec(float, "Grasp resolution check: the same tolerance as a share of the "
                                      "tip-to-grasp length (for a rig in units that are not metric).", 0.0, 1.0),
        "click_error_px": Spec(float, "Click distance check: the largest error of an operator's click (px of the "
                               "image the detection ran on; the paper's manual clicks were at most 73 px off).",
                               1.0, 10000.0),
        "right_on_thread_fail": Spec(float, "Share of the curve projected into the right image on the right "
                                     "thread scoring 0.", 0.0, 1.0),
        "right_on_thread_pass": Spec(float, "The same share scoring 1 (a sure pass).", 0.0, 1.0),
        "right_distance_fail": Spec(float, "Mean distance of that projection to the right thread (widths) "
                                    "scoring 0.", 0.0, 100.0),
        "right_distance_pass": Spec(float, "The same distance scoring 1 (a sure pass).", 0.0, 100.0),
        "left_on_thread_fail": Spec(float, "Share of the curve projected into the left image on the left thread "
                                    "scoring 0.", 0.0, 1.0),
        "left_on_thread_pass": Spec(float, "The same share scoring 1 (a sure pass).", 0.0, 1.0),
        "grasp_end_fail": Spec(float, "Right grasp at a broken end of the right thread (value 0) or not (1): "
                               "the value scoring 0.", 0.0, 1.0),
        "grasp_end_pass": Spec(float, "The value scoring 1 (a sure pass).", 0.0, 1.0),
        "gap_measured_fail": Spec(float, "A gap bridged in the right thread next to a key point of interpolated "
                                  "depth (value 0) or none (1): the value scoring 0.", 0.0, 1.0),
        "gap_measured_pass": Spec(float, "The value scoring 1 (a sure pass).", 0.0, 1.0),
        "depth_interpolated_fail": Spec(float, "Share of key points with an interpolated depth scoring 0.",
                                        0.0, 1.0),
        "depth_interpolated_pass": Spec(float, "The same share scoring 1 (a sure pass).", 0.0, 1.0),
        "tip_correlation_fail": Spec(float, "Eq. 9 correlation of the right tip scoring 0.", -1.0, 1.0),
        "tip_correlation_pass": Spec(float, "The same correlation scoring 1 (a sure pass).", -1.0, 1.0),
        "bend_fail": Spec(float, "Sharpest turn of the 3D curve (deg over bend_arc_mm) scoring 0.", 0.0, 180.0),
        "bend_pass": Spec(float, "The same turn scoring 1 (a sure pass).", 0.0, 180.0),
        "grasp_depth_fail": Spec(float, "Disparity uncertainty of the grasp (px; thread along the epipolar line) "
                                 "scoring 0.", 0.0, 1000.0),
        "grasp_depth_pass": Spec(float, "The same uncertainty scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_patch_fail": Spec(float, "Disparity change to the nearest disparity where the grasp patch matches "
                                 "as well as the best within patch_noise (thread widths) scoring 0.", 0.0, 1000.0),
        "grasp_patch_pass": Spec(float, "The same disparity change scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_patch_span_fail": Spec(float, "Largest depth change to such a disparity (grasp tolerances) scoring 0.",
                                      0.0, 1000.0),
        "grasp_patch_span_pass": Spec(float, "The same depth change scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_click_fail": Spec(float, "How much farther the left grasp is from the grasp click than the left "
                                 "outline is, less half a width (widths), scoring 0.", 0.0, 1000.0),
        "grasp_click_pass": Spec(float, "The same excess scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_resolution_fail": Spec(float, "Depth error of the grasp from reconstruction.disparity_noise_px "
                                      "(Z^2 / (f B) times it), in grasp tolerances, scoring 0.", 0.0, 1000.0),
        "grasp_resolution_pass": Spec(float, "The same error scoring 1 (a sure pass).", 0.0, 1000.0),
        "click_distance_fail": Spec(float, "Larger distance of a click from the point it designates (tip, grasp), "
                                    "in click_error_px, scoring 0.", 0.0, 1000.0),
        "click_distance_pass": Spec(float, "The same distance scoring 1 (a sure pass).", 0.0, 1000.0),
    },
    "calibration": {
        "translation_unit": Spec(str, "Unit of the stereo translation T (OpenCV files, camera_info P[0,3]): m, mm, "
                                      "or auto (millimetres when |T| > 1). 3D output is in metres either way.",
                                 choices=("auto", "m", "mm")),
    },
    "node": {
        "sync_slop": Spec(float, "Approximate-time sync: max stamp difference of a left/right pair (s).", 0.0, 1.0),
        "sync_queue_size": Spec(int, "Approximate-time sync: images kept per camera while waiting for a partner.",
                                1, 100),
        "work_queue_size": Spec(int, "Pairs waiting for the worker (drop-oldest when full).", 1, 100),
        "pair_buffer_size": Spec(int, "Recent pairs kept to find the one nearest a click's stamp.", 1, 100),
        "click_timeout": Spec(float, "A tip click without a grasp click is dropped after this time (s).",
                              0.1, 3600.0),
        "click_stamp_tolerance": Spec(float, "Use the pair nearest the click stamp if within this (s), "
                                             "else the newest pair.", 0.0, 3600.0),
        "tracking": Spec(bool, "Keep detecting on every new pair, seeded with the previous result."),
        "lost_after": Spec(int, "Tracking: consecutive failed frames before the state becomes lost.", 1, 1000),
        "track_max_jump_px": Spec(float, "Tracking: a grasp point more than this (px) plus its predicted travel "
                                         "from where it was predicted is a failure.", 1.0, 10000.0),
        "track_max_length_change": Spec(float, "Tracking: a relative length change above this between frames "
                                               "is a failure.", 0.001, 10.0),
        "track_grasp_lead_px": Spec(float, "Tracking: the grasp seed lies this far (px) along the thread past the "
                                           "tracked grasp; the result is cut back to the clicked arc length.",
                                    0.0, 1000.0),
        "track_arc_smooth_m": Spec(float, "Tracking: the grasp's 3D arc from the tip is measured along the curve "
                                          "with its depth smoothed over this lateral arc (m; a local linear fit): "
                                          "depth noise lengthens the raw arc. 0 = the raw curve.", 0.0, 1.0),
        "track_hidden_widths": Spec(float, "Tracking: a stretch hidden (an instrument over it) up to this many "
                                           "thread widths is bridged and left out of the self-check, when the 3D "
                                           "curve keeps to the previous frame's (node.track_prior_tolerance_m).",
                                    0.0, 1000.0),
        "track_prior_tolerance_m": Spec(float, "Tracking: largest distance (m) of a tracked 3D curve from the previous "
                                               "frame's, moved with its tip and grasp, that vouches for a hidden "
                                               "stretch.", 0.0, 1.0),
        "track_drop_px": Spec(float, "Tracking: a sudden drop of the tip (px, paper Fig. 9: ~100-150) that the "
                                     "search region covers, on top of the predicted motion.", 0.0, 1000.0),
        "mouse_click_topic": Spec(str, "Extra unstamped geometry_msgs/Point click topic (rqt_image_view "
                                       "'<image>_mouse_left'); empty = off."),
        "left_camera_info_url": Spec(str, "file:// camera_calibration YAML used while no left/camera_info "
                                          "was received; empty = none."),
        "right_camera_info_url": Spec(str, "file:// camera_calibration YAML used while no right/camera_info "
                                           "was received; empty = none."),
        "diagnostics_period": Spec(float, "Period of the /diagnostics status (s).", 0.05, 60.0),
        "input_rectified": Spec(bool, "The images are rectified (image_proc's image_rect) with the CameraInfo's "
                                "R and P: detection works on rectified pixels (clicks too), the 3D output is "
                                "turned back into the left optical frame."),
        "image_transport": Spec(str, "Image input: raw (sensor_msgs/Image on left|right/image_raw) or compressed "
                                "(sensor_msgs/CompressedImage, JPEG or PNG, on <image topic>/compressed; the "
                                "image topic's remapping applies). Read at start-up.", choices=("raw", "compressed")),
        "output_durability": Spec(str, "Durability of the Path, pose and marker outputs: volatile, or "
                                  "transient_local (a subscriber that starts later gets the last result). "
                                  "Read at start-up.", choices=("volatile", "transient_local")),
        "stream_timeout": Spec(float, "One camera's images stopped (none for this long while the other's "
                                      "arrive) is a WARN on /diagnostics (s).", 0.05, 3600.0),
        "max_future_stamp": Spec(float, "Images and clicks stamped more than this ahead of the node's clock are "
                                        "refused as bad input (s).", 0.0, 1e9),
        "malloc_mmap_threshold": Spec(int, "glibc only: heap blocks of at least this many bytes (images) go back "
                                           "to the system when freed, so images of changing sizes do not stay in "
                                           "the node's memory, at a CPU cost per image (page faults); 0 = glibc's "
                                           "own rule. Read at start-up.", 0, 33554432),
    },
}

# The operator console (``suture_perception_console``, its own node and ROS parameters): values
# under its own node name in ``config/params.yaml``; ``load_console_params`` reads them.
CONSOLE_SCHEMA: dict[str, dict[str, Spec]] = {
    "console": {
        "host": Spec(str, "Address the console's web server binds to (127.0.0.1: this machine only)."),
        "port": Spec(int, "TCP port of the console's web server (0: any free port, printed at start).", 0, 65535),
        "node": Spec(str, "Fully qualified name of the perception node whose outputs are shown and whose "
                          "~/reset the r key calls."),
        "max_rate": Spec(float, "On average at most this many frames per second go to each page; a page that "
                                "cannot keep up skips frames, never queues them.", 0.5, 120.0),
        "max_width": Spec(int, "Frames are scaled down by an integer factor to about the page's width, and "
                               "to at most this many pixels across, before JPEG encoding.", 64, 8192),
        "jpeg_quality": Spec(int, "JPEG quality of the streamed frames (OpenCV, 1-100).", 1, 100),
        "double_click_s": Spec(float, "A click this soon after the previous one and near it is a double click "
                                      "and ignored (s).", 0.0, 5.0),
        "double_click_px": Spec(float, "Near for double_click_s: within this distance on the page (CSS px).",
                                0.0, 100.0),
        "camera_timeout": Spec(float, "No left image for this long: the page says the camera is not running (s).",
                               0.1, 3600.0),
        "node_timeout": Spec(float, "No /diagnostics from the node for this long: the page says the node is not "
                                    "running (s).", 0.1, 3600.0),
    },
}
