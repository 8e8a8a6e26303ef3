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

"""Overlay PNGs of a detection (adapter; OpenCV drawing only).

``left_overlay`` draws on the left image: the CCIC RoI (yellow), the closed thread contour
(green), the holes of a self-crossing loop (dark green), the clicks (red crosses, tip and grasp),
the detected tip and grasp (cyan / magenta circles), the key points (orange dots, second set
blue) and the centreline through them; two zoomed insets (tip and grasp, 4x) sit in the top
corners, or the bottom ones when the thread is near the top.

``stereo_overlay`` puts that next to the annotated right image (``draw_right``: the tip's
epipolar curve and the sliding windows, the matched contour, the right key points, and the
self-check's evidence, ``draw_verdict``) with lines
joining the key point pairs; ``plot_3d`` renders the reconstructed 3D curve (matplotlib).
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError

SHIFT = 4  # subpixel drawing: coordinates in 1/16 px
_ONE = 1 << SHIFT


def _pt(p) -> tuple[int, int]:
    return int(round(p[0] * _ONE)), int(round(p[1] * _ONE))


def _poly(img, pts, colour, closed: bool, thickness: int = 1) -> None:
    if len(pts) >= 2:
        arr = np.round(np.asarray(pts) * _ONE).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [arr], closed, colour, thickness, cv2.LINE_AA, SHIFT)


def _cross(img, p, colour, size: int = 7) -> None:
    x, y = p
    cv2.line(img, _pt((x - size, y - size)), _pt((x + size, y + size)), colour, 2, cv2.LINE_AA, SHIFT)
    cv2.line(img, _pt((x - size, y + size)), _pt((x + size, y - size)), colour, 2, cv2.LINE_AA, SHIFT)


def _to_bgr8(image: np.ndarray) -> np.ndarray:
    img = image
    if img.dtype == np.uint16:
        img = (img / 257.0).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return img.copy()


def draw_left(image: np.ndarray, left, tip_click=None, grasp_click=None) -> np.ndarray:
    """The full-size annotated left image (BGR uint8), without insets."""
    img = _to_bgr8(image)
    x0, y0, x1, y1 = left.roi
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (0, 220, 255), 1)
    for hole in left.holes:
        _poly(img, hole, (0, 120, 0), True)
    _poly(img, left.contour, (0, 255, 0), True)
    _poly(img, left.keypoints, (0, 140, 255), False)
    for p in left.keypoints:
        cv2.circle(img, _pt(p), 2 * _ONE, (0, 140, 255), -1, cv2.LINE_AA, SHIFT)
    for p in left.keypoints_extra:
        cv2.circle(img, _pt(p), 2 * _ONE, (255, 80, 0), -1, cv2.LINE_AA, SHIFT)
    for click in (tip_click, grasp_click):
        if click is not None:
            _cross(img, click, (0, 0, 255))
    cv2.circle(img, _pt(left.tip), 5 * _ONE, (255, 255, 0), 1, cv2.LINE_AA, SHIFT)
    cv2.circle(img, _pt(left.grasp), 5 * _ONE, (255, 0, 255), 1, cv2.LINE_AA, SHIFT)
    return img


def _inset(base: np.ndarray, left, centre, zoom: int, half: int, tip_click, grasp_click) -> np.ndarray:
    """A ``zoom``x crop around ``centre``, re-drawn at the zoomed scale so lines stay thin."""
    h, w = base.shape[:2]
    cx = int(np.clip(round(centre[0]), half, w - half - 1))
    cy = int(np.clip(round(centre[1]), half, h - half - 1))
    crop = base[cy - half:cy + half, cx - half:cx + half]
    big = cv2.resize(crop, None, fx=zoom, fy=zoom, interpolation=cv2.INTER_NEAREST)

    def z(p):
        p = np.asarray(p, float)
        return (p - [cx - half, cy - half] + 0.5) * zoom - 0.5

    _poly(big, z(left.contour), (0, 255, 0), True)
    for hole in left.holes:
        _poly(big, z(hole), (0, 120, 0), True)
    for p in left.keypoints:
        cv2.circle(big, _pt(z(p)), 3 * _ONE, (0, 140, 255), -1, cv2.LINE_AA, SHIFT)
    for click in (tip_click, grasp_click):
        if click is not None:
            _cross(big, z(click), (0, 0, 255), 10)
    cv2.circle(big, _pt(z(left.tip)), 4 * _ONE, (255, 255, 0), 2, cv2.LINE_AA, SHIFT)
    cv2.circle(big, _pt(z(left.grasp)), 4 * _ONE, (255, 0, 255), 2, cv2.LINE_AA, SHIFT)
    cv2.rectangle(big, (0, 0), (big.shape[1] - 1, big.shape[0] - 1), (255, 255, 255), 2)
    return big


def left_overlay(image: np.ndarray, left, tip_click=None, grasp_click=None, zoom: int = 4) -> np.ndarray:
    """Annotated left image with 4x insets of the tip and the grasp (BGR uint8)."""
    base = _to_bgr8(image)
    img = draw_left(base, left, tip_click, grasp_click)
    h, w = img.shape[:2]
    half = max(min(h, w) // (6 * zoom), 8)
    size = 2 * half * zoom
    if size + 8 > h or 2 * size + 16 > w:
        return img
    top = min(left.tip[1], left.grasp[1]) > size + 20
    y = 4 if top else h - size - 4
    for k, centre in enumerate((left.tip, left.grasp)):
        ins = _inset(base, left, centre, zoom, half, tip_click, grasp_click)
        x = 4 if k == 0 else w - size - 4
        img[y:y + size, x:x + size] = ins
        label = "tip" if k == 0 else "grasp"
        cv2.putText(img, label, (x + 6, y + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
    return img


def draw_right(image: np.ndarray, result) -> np.ndarray:
    """The annotated right image (BGR uint8): the tip's epipolar curve over the working depths
    (yellow), the sliding-window positions evaluated (yellow squares), the matched thread's
    contour (green), the matched key points (orange; second set blue), right tip and grasp."""
    img = _to_bgr8(image)
    thread = result.right_thread
    if thread is not None:
        _poly(img, thread.epipolar, (0, 220, 255), False)
        for c in thread.windows:
            cv2.rectangle(img, _pt(np.subtract(c, 4)), _pt(np.add(c, 4)), (0, 220, 255), 1, cv2.LINE_AA, SHIFT)
        for hole in thread.holes:
            _poly(img, hole, (0, 120, 0), True)
        _poly(img, thread.contour, (0, 255, 0), True)
    kr = np.asarray(result.keypoints_right, float)
    ok = np.all(np.isfinite(kr), axis=1)
    _poly(img, kr[ok], (0, 140, 255), False)
    for p in kr[ok]:
        cv2.circle(img, _pt(p), 2 * _ONE, (0, 140, 255), -1, cv2.LINE_AA, SHIFT)
    extra = np.asarray(result.keypoints_extra_right if result.keypoints_extra_right is not None else [], float)
    for p in extra.reshape(-1, 2):
        if np.all(np.isfinite(p)):
            cv2.circle(img, _pt(p), 2 * _ONE, (255, 80, 0), -1, cv2.LINE_AA, SHIFT)
    cv2.circle(img, _pt(result.tip_right), 5 * _ONE, (255, 255, 0), 1, cv2.LINE_AA, SHIFT)
    cv2.circle(img, _pt(result.grasp_right), 5 * _ONE, (255, 0, 255), 1, cv2.LINE_AA, SHIFT)
    draw_verdict(img, getattr(result, "verdict", None))
    return img


def draw_verdict(img: np.ndarray, verdict) -> None:
    """The 3D curve projected into the right image, a piece on the right thread light green, off it
    red (``verify.Verdict``), and the confidence with the failed checks (red) in the top left corner."""
    if verdict is None:
        return
    uv, on = np.asarray(verdict.uv_right, float), np.asarray(verdict.on_thread, bool)
    if len(uv) >= 2:
        cut = np.flatnonzero(np.diff(on.astype(np.int8))) + 1  # runs of equal flags
        for a, b in zip(np.r_[0, cut], np.r_[cut, len(uv)]):
            colour = (120, 255, 120) if on[a] else (0, 0, 255)
            _poly(img, uv[max(a - 1, 0):b], colour, False, 2)
    text = f"confidence {verdict.confidence:.2f}"
    colour = (120, 255, 120) if not verdict.failed else (0, 0, 255)
    cv2.putText(img, text, (10, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, colour, 2, cv2.LINE_AA)
    for k, name in enumerate(verdict.failed):
        cv2.putText(img, f"failed: {name} {verdict.checks[name].value:.3g}", (10, 60 + 28 * k),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2, cv2.LINE_AA)


def stereo_overlay(left_image: np.ndarray, right_image: np.ndarray, result, tip_click=None,
                   grasp_click=None) -> np.ndarray:
    """Left overlay (with insets) and annotated right image side by side; thin lines join
    every matched key point pair, and the lengths/correlation are written on top."""
    left = left_overlay(left_image, result.left, tip_click, grasp_click)
    right = draw_right(right_image, result)
    if right.shape[0] != left.shape[0]:
        right = cv2.resize(right, (int(right.shape[1] * left.shape[0] / right.shape[0]), left.shape[0]))
    img = np.hstack([left, right])
    off = np.array([left.shape[1], 0.0])
    kr = np.asarray(result.keypoints_right, float)
    for pl, pr in zip(np.asarray(result.left.keypoints, float), kr):
        if np.all(np.isfinite(pr)):
            cv2.line(img, _pt(pl), _pt(pr + off), (200, 200, 200), 1, cv2.LINE_AA, SHIFT)
    text = f"length {result.length * 1e3:.2f} mm   reprojection {result.reprojection_error:.2f} px"
    if result.right_thread is not None:
        text += f"   Eq. 9 correlation {result.right_thread.correlation:.3f}"
    cv2.putText(img, text, (left.shape[1] + 10, left.shape[0] - 14), cv2.FONT_HERSHEY_SIMPLEX, 0.8,
                (255, 255, 255), 2, cv2.LINE_AA)
    return img


def plot_3d(result, path: str | Path) -> None:
    """PNG of the 3D curve (matplotlib, Agg): smoothed curve, triangulated key points, tip and
    grasp, in millimetres of the left camera optical frame (equal axis scales)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = np.asarray(result.points, float) * 1e3
    fig = plt.figure(figsize=(7, 6), dpi=110)
    ax = fig.add_subplot(projection="3d")
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="tab:orange", lw=2, label="thread (smoothed)")
    rec = result.reconstruction
    if rec is not None and len(rec.raw_points):
        raw = np.asarray(rec.raw_points) * 1e3
        ax.scatter(raw[:, 0], raw[:, 1], raw[:, 2], s=10, color="tab:blue", label="triangulated key points")
    ax.scatter(*pts[0], s=50, color="cyan", edgecolor="k", label="tip")
    ax.scatter(*pts[-1], s=50, color="magenta", edgecolor="k", label="grasp")
    span = (pts.max(axis=0) - pts.min(axis=0)).max() / 2 + 1e-3
    mid = (pts.max(axis=0) + pts.min(axis=0)) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    ax.invert_yaxis()  # optical frame: y down
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"tip to grasp: {result.length * 1e3:.2f} mm")
    ax.legend(loc="upper left", fontsize=8)
    try:
        fig.savefig(str(path))
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror}") from None
    finally:
        plt.close(fig)


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write a PNG; ``InputError`` when it cannot be written."""
    try:
        ok = cv2.imwrite(str(path), image)
    except cv2.error as exc:
        raise InputError(f"cannot write {path}: {str(exc).splitlines()[0]}") from None
    if not ok:
        raise InputError(f"cannot write {path}")
