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
``SCHEMA``. The sections live by layer: the left image's in ``schema_left.py``, the stereo stages' in
``schema_stereo.py``, the calibration input's and the node's here. To add a parameter: add a ``Spec`` to its
section and its value to ``config/params.yaml``. ``docs/parameters.md`` is generated from the table
(``make docs``).
"""
from __future__ import annotations

from .schema_left import LEFT_SECTIONS
from .schema_stereo import STEREO_SECTIONS
from .spec import Spec

NODE_NAME = "suture_perception"
CONSOLE_NODE_NAME = "suture_perception_console"

__all__ = ["CONSOLE_NODE_NAME", "CONSOLE_SCHEMA", "NODE_NAME", "SCHEMA", "Spec"]

# the sections in the order docs/parameters.md and the node list them
_ORDER = ("binarize", "contour", "ccic", "keypoints", "ipdic", "scale", "reconstruction", "verify", "calibration",
          "node")
_RUN: dict[str, dict[str, Spec]] = {  # the calibration input and the node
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
        "track_depth_noise_m": Spec(float, "Tracking: the scatter (m, 1 sigma) of a tracked grasp's reconstructed "
                                           "depth between frames; the grasp's depth is filtered over frames with it "
                                           "and the grasp takes the depth nearest the filtered one where the grasp "
                                           "patch matches (ros.track_depth). 0 = off.", 0.0, 1.0),
        "track_depth_motion_m": Spec(float, "Tracking: how fast (m per frame, 1 sigma) the grasp's depth may "
                                            "move, and how much that speed may change per frame (the filter's "
                                            "process noise; constant velocity).", 0.0, 1.0),
        "track_depth_gate": Spec(float, "Tracking: a grasp depth more than this many sigmas from the filtered "
                                        "one restarts the filter (a drop); so does a filtered depth as far from "
                                        "every depth the grasp patch supports.", 0.0, 100.0),
        "track_depth_margin": Spec(float, "Tracking: the grasp patch's correlation within this of its best along "
                                          "the epipolar line marks the depths the images support: the filtered "
                                          "depth is chosen among them and the self-check's grasp_patch counts them "
                                          "all as matches (verify.patch_noise).", 0.0, 2.0),
        "track_depth_ramp_m": Spec(float, "Tracking: a depth change at the grasp fades out over this arc (m) "
                                          "towards the tip; each point moves along its ray.", 0.0, 1.0),
        "track_length_frames": Spec(int, "Tracking: the thread's arc from the tip to the grasp is the median of "
                                         "this many frames' measured arcs; a frame's Path longer than it has its "
                                         "depth detail reduced to it, no further than the smoothed depth "
                                         "(node.track_arc_smooth_m). 1 = each frame's own arc.", 1, 1000),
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
# Section -> name -> Spec. Paper symbols keep their paper names (eta_1, p_1, ...).
SCHEMA: dict[str, dict[str, Spec]] = {name: {**LEFT_SECTIONS, **STEREO_SECTIONS, **_RUN}[name] for name in _ORDER}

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
