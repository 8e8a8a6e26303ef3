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

"""The schema's sections of the stereo stages: IPdIC, the reconstruction and the self-check
(``SCHEMA`` in ``schema.py`` assembles every section)."""
from __future__ import annotations

from .spec import Spec

STEREO_SECTIONS: dict[str, dict[str, Spec]] = {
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
        "second_look": Spec(bool, "interpolate_depth: a key point at its interpolated depth (from the measured key "
                                  "points, the far end and the thread past the grasp) takes a centreline crossing "
                                  "of its epipolar line within snap_radius_widths of its right point (the chained "
                                  "prediction drifted over an unmeasured stretch)."),
        "tip_views_widths": Spec(float, "A right tip match farther than this many right thread widths from the right "
                                        "thread's centre: the tip moved back along the left thread to where its "
                                        "match at the first key point's depth lies on the right thread (0 = off).",
                                 0.0, 5.0),
        "pale_core_widths": Spec(float, "Right key points and depth fit: two dark edge runs across the thread, "
                                        "alike (width, peak darkness), each narrower than its width and together "
                                        "at most this many widths wide, are one pale-cored thread (0: off).",
                                 0.0, 10.0),
        "hue_min_separation": Spec(float, "Right key points and depth fit: where the thread's colour (at the left key "
                                          "points) departs from the surface's beside it (the part no multiple of "
                                          "the surface's colour explains, as a shadow's) by at least this many "
                                          "times its spread there, the right image's darkness is scaled by each "
                                          "pixel's share of the thread's colour, so a shadow, a fold or a vessel "
                                          "of the surface's hue is no thread (0: off, grey darkness).", 0.0, 100.0),
        "hue_grey_share": Spec(float, "hue_min_separation: only for a thread whose brightest channel is at least "
                                      "this share of the surface's beside it (a shadow darkening the surface "
                                      "that much is as dark as the thread in grey; a darker thread is told from "
                                      "shadows by the grey darkness itself).", 0.0, 1.0),
        "hue_thread_saturation": Spec(float, "hue_min_separation: only for a thread whose own colour is at least "
                                             "this saturated ((max - min) / max of its channels): a grey thread "
                                             "under haze, smoke or a tinted light takes its colour from that veil, "
                                             "which no shading of the surface explains either.", 0.0, 1.0),
        "hue_full_share": Spec(float, "hue_min_separation: a pixel holding at least this share of the thread's "
                                      "colour keeps its whole darkness, one with less proportionally less (1: "
                                      "the darkness times the share).", 0.05, 1.0),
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
        "refute_min_sine": Spec(
            float, "A depth outlier whose neighbours' depth puts its right image off the right thread is kept, "
            "only where the thread crosses the key point's epipolar line with at least this sine (nearer the lines "
            "the left centring error, not the depth, decides that test); 0 = at every angle.", 0.0, 1.0),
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
        "depth_fit_grasp_min_sine": Spec(
            float, "depth_fit at any disparity for a grasp IPdIC left unmeasured (its depth interpolated): the "
            "dense samples measure the key points from the last measured one to the grasp where the right thread "
            "crosses the epipolar direction at more than this sine, each weighted by it (0: off).", 0.0, 1.0),
        "depth_fit_grasp_max_influence_px": Spec(
            float, "depth_fit_grasp_min_sine: the fit is refused (IPdIC's interpolation kept) when leaving out any "
            "one of its measurements moves the grasp by more than this disparity (px): a single profile, not the "
            "thread's samples together, would decide the grasp's depth.", 0.0, 1000.0),
        "depth_fit_grasp_shallow_sine": Spec(
            float, "depth_fit_grasp_min_sine also for the key points at the grasp end that IPdIC measured where the "
            "thread meets their epipolar lines at less than this sine (an across error e moves such a crossing e / "
            "sine along the line); a measured grasp takes the fit only when no one measurement moves it by more "
            "than across_noise_px / sine of disparity (0: off).", 0.0, 1.0),
        "depth_fit_shallow_samples": Spec(
            int, "depth_fit_grasp_shallow_sine, a measured grasp: the fit's dense samples at most this many (wider "
            "apart on a long thread; its influence test refits the depths once per sample, a cost growing with their "
            "cube).", 4, 1000),
        "depth_fit_gcv_gamma": Spec(float, "depth_fit: cost of each degree of freedom of the depth curve in its "
                                    "cross-validation (1: plain GCV; more: smoother, for the neighbouring samples' "
                                    "correlated errors).", 1.0, 10.0),
        "interval_depth_samples": Spec(int, "Where depth_fit does not run (many pixels of disparity): at most "
                                       "this many samples measured on the right thread inside a key point "
                                       "interval longer than the median one (the last before the grasp), "
                                       "splitting it to about the median (interval_depth.py), so a lift "
                                       "there is not cut off by a chord (0: none).", 0, 8),
        "unmeasured_max_slope": Spec(float, "Steepest depth slope (depth change per arc length) of a dip or lift "
                                     "assumed where the thread runs along the epipolar lines and its depth is "
                                     "unmeasured; bounds the result's length_uncertainty there (length_range.py; "
                                     "0: no length uncertainty).", 0.0, 10.0),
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
        "tip_gap_widths": Spec(float, "Tip free check: the longest gap (an instrument across the thread) past the left "
                               "tip, in thread widths, across which the thread found again makes the tip no free "
                               "end when the tip click points past it; 0 = off.", 0.0, 50.0),
        "tip_gap_contrast": Spec(float, "Tip free check: the thread found again past that gap is at least this share "
                                 "of the thread's darkness at the tip (90th percentiles; a fainter vessel beyond a "
                                 "free end is not the thread going on).", 0.0, 1.0),
        "end_widths": Spec(float, "Grasp end check: the thread goes on when the mask is found between one and "
                           "this many widths beyond the grasp.", 1.5, 20.0),
        "bend_arc_widths": Spec(float, "Bend check: the turn of the 3D curve is measured between chords of this "
                                "many thread diameters of arc (the left width at the curve's median depth; "
                                "any unit of length).", 0.5, 100.0),
        "grasp_tangent_widths": Spec(float, "Grasp depth and patch checks: the left thread's direction at the grasp "
                                     "is the chord of the 3D curve's left image over this many thread widths of arc "
                                     "before it (its local tangent).", 0.5, 20.0),
        "patch_widths": Spec(float, "Grasp patch check: half side of the left darkness patch around the grasp, in "
                             "thread widths (at least 8 px).", 1.0, 50.0),
        "patch_search_px": Spec(float, "Grasp patch check: the patch is searched along the grasp's epipolar curve "
                                "at least this far (px of disparity) on either side of the grasp's depth, and out to "
                                "grasp_patch_fail units (patch_depth_tolerances) and grasp_patch_span_fail "
                                "tolerances of depth (at most 4 times this plus 2 widths).",
                                0.5, 100.0),
        "patch_margin_widths": Spec(float, "Grasp patch check: the correlation weighs the left thread's piece at "
                                    "the grasp and this many thread widths around it only (not the tissue or a "
                                    "shadow at another disparity).", 0.0, 50.0),
        "patch_noise": Spec(float, "Grasp patch check: correlation below the best that still matches as well "
                            "within the image noise (the disparities that score so are the grasp's possible depths).",
                            0.0, 1.0),
        "patch_wide_margin": Spec(float, "Grasp patch check where the thread's centres leave the grasp's depth "
                                  "unmeasured (grasp_resolution without offsets): searched on to its cap, a match "
                                  "better by this correlation than the best near the grasp's depth replaces it.",
                                  0.0, 1.0),
        "patch_depth_tolerances": Spec(float, "Grasp patch check: its disparity change counts in no less than a "
                                       "thread width nor the disparity of this many grasp tolerances of depth at "
                                       "the grasp (0: off).", 0.0, 100.0),
        "patch_across_px": Spec(float, "Grasp patch check: its disparity change counts in no less than this "
                                "offset across the thread between the views' darkness centres (px) divided by the "
                                "sine of the thread's angle to the epipolar line at the grasp (0: off).", 0.0, 10.0),
        "gap_epipolar_deg": Spec(float, "Gap check: a gap bridged in the right thread whose direction is within "
                                 "this angle of the epipolar line hides a possible shift along it.", 0.0, 90.0),
        "gap_max_slope": Spec(float, "Gap check: such a gap fails when the interpolated run around it rises more "
                              "than this depth per lateral distance between its measured ends.", 0.0, 100.0),
        "grasp_tolerance_m": Spec(float, "Grasp resolution check: the grasp error a controller tolerates (m); "
                                  "the larger of this and grasp_tolerance_share of the length counts.", 0.0, 1.0),
        "grasp_tolerance_share": Spec(float, "Grasp resolution check: the same tolerance as a share of the "
                                      "tip-to-grasp length (for a rig in units that are not metric).", 0.0, 1.0),
        "grasp_evidence_widths": Spec(float, "Grasp resolution check: the right thread's centre is measured "
                                      "a thread width apart over this many widths of the left thread on either "
                                      "side of the grasp (a disparity error linear along them is fitted).",
                                      2.0, 100.0),
        "grasp_outlier_sigmas": Spec(float, "Grasp resolution check: an offset whose distance from the others' fit "
                                     "is more than this many robust standard deviations is left out, the worst "
                                     "first (a glint on one centre; 0: none).", 0.0, 100.0),
        "grasp_outlier_share": Spec(float, "Grasp resolution check: at most this share of the offsets is left out "
                                    "that way.", 0.0, 0.5),
        "click_error_px": Spec(float, "Click distance check: the largest error of an operator's click (px of the "
                               "image the detection ran on; the paper's manual clicks were at most 73 px off).",
                               1.0, 10000.0),
        "tip_run_share": Spec(float, "Tip run check: the dark ridge past the left tip is followed while it is at "
                              "least this share of the thread's own darkness near the tip.", 0.05, 1.0),
        "hue_margin_px": Spec(float, "Tissue hue check: the colour deficit is summed over a band this much wider "
                              "than the thread on either side (px; blur and subsampled colour spread it).",
                              0.0, 100.0),
        "hue_span_widths": Spec(float, "Tissue hue check: over the thread's first this many widths from its tip.",
                                1.0, 1000.0),
        "hue_min_saturation": Spec(float, "Tissue hue check: no evidence (passes) when the tissue's brightest "
                                   "channel exceeds a third of the channels' sum by less than this (white or grey "
                                   "ground).", 0.0, 1.0),
        "hue_min_channel": Spec(float, "Tissue hue check: no evidence (passes) when the tissue's darkest channel "
                                "is below this share of its brightest (too little light, or a black level taken "
                                "off).", 0.0, 1.0),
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
        "tip_free_fail": Spec(float, "Left tip at the edge of a gap the thread goes on across towards the tip click "
                              "(value 0) or a free end (1): the value scoring 0.", 0.0, 1.0),
        "tip_free_pass": Spec(float, "The value scoring 1 (a sure pass).", 0.0, 1.0),
        "depth_interpolated_fail": Spec(float, "Share of key points with an interpolated depth scoring 0.",
                                        0.0, 1.0),
        "depth_interpolated_pass": Spec(float, "The same share scoring 1 (a sure pass).", 0.0, 1.0),
        "tip_correlation_fail": Spec(float, "Eq. 9 correlation of the right tip scoring 0.", -1.0, 1.0),
        "tip_correlation_pass": Spec(float, "The same correlation scoring 1 (a sure pass).", -1.0, 1.0),
        "bend_fail": Spec(float, "Sharpest turn of the 3D curve (deg over bend_arc_widths) scoring 0.", 0.0, 180.0),
        "bend_pass": Spec(float, "The same turn scoring 1 (a sure pass).", 0.0, 180.0),
        "grasp_depth_fail": Spec(float, "Disparity uncertainty of the grasp (px; thread along the epipolar line) "
                                 "scoring 0.", 0.0, 1000.0),
        "grasp_depth_pass": Spec(float, "The same uncertainty scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_patch_fail": Spec(float, "Disparity change to the nearest disparity where the grasp patch matches "
                                 "as well as the best within patch_noise (in the larger of a width and "
                                 "patch_depth_tolerances of depth) scoring 0.", 0.0, 1000.0),
        "grasp_patch_pass": Spec(float, "The same disparity change scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_patch_span_fail": Spec(float, "Largest depth change to such a disparity (grasp tolerances) scoring 0.",
                                      0.0, 1000.0),
        "grasp_patch_span_pass": Spec(float, "The same depth change scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_click_fail": Spec(float, "How much farther the left grasp is from the grasp click than the left "
                                 "outline is, less half a width (widths), scoring 0.", 0.0, 1000.0),
        "grasp_click_pass": Spec(float, "The same excess scoring 1 (a sure pass).", 0.0, 1000.0),
        "grasp_resolution_fail": Spec(float, "Depth error of the grasp measured in the right image around it "
                                      "(RMS of the fitted disparity offset at the grasp and its standard error, "
                                      "Z^2 / (f B) times it), in grasp tolerances, scoring 0.", 0.0, 1000.0),
        "grasp_resolution_pass": Spec(float, "The same error scoring 1 (a sure pass).", 0.0, 1000.0),
        "click_distance_fail": Spec(float, "Larger distance of a click from the point it designates (tip, grasp), "
                                    "in click_error_px, scoring 0.", 0.0, 1000.0),
        "click_distance_pass": Spec(float, "The same distance scoring 1 (a sure pass).", 0.0, 1000.0),
        "tip_run_fail": Spec(float, "How far the clicked structure's dark ridge goes on past the left tip "
                             "(widths; a vessel found part-way) scoring 0; the ridge is followed no farther "
                             "than the larger level.", 0.0, 100.0),
        "tip_run_pass": Spec(float, "The same run scoring 1 (a sure pass).", 0.0, 100.0),
        "tissue_hue_fail": Spec(float, "The structure's darkening of the tissue's brightest channel over its largest "
                                "in another (below 1: the tissue's own pigment, a vessel) scoring 0.", 0.0, 10.0),
        "tissue_hue_pass": Spec(float, "The same ratio scoring 1 (a sure pass).", 0.0, 10.0),
    },
}
