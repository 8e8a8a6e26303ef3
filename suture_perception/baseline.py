"""Baseline stereo matcher: epipolar line x right-thread centreline (comparison for IPdIC).

The classic approach the paper improves on: every left key point's epipolar line (Eq. 8,
in undistorted right pixels) is intersected with the right thread; where the line crosses
the thread it enters and leaves the thread's closed contour, and the midpoint of that
chord lies on the centreline. When the line crosses the thread several times, the
crossing nearest to the previous key point's disparity wins, if it is within
``max_chord_widths`` thread widths of it (disparity continuity); otherwise the key point
stays unmatched. Starts from the matched tip.

Also hosts the small epipolar helpers IPdIC reuses (``centre_crossings``,
``distort_right``), so the two matchers share one implementation of that geometry.
"""
from __future__ import annotations

import numpy as np

from .calibration import CameraModel, StereoCalibration
from .errors import NotFoundError


def distort(camera: CameraModel, uv_ideal: np.ndarray) -> np.ndarray:
    """Inverse of ``CameraModel.undistort``: ideal pixels (same K) -> original pixels."""
    uv = np.atleast_2d(np.asarray(uv_ideal, dtype=float))
    xy = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(camera.K).T
    return camera.distorted_pixels(xy[:, :2] / xy[:, 2:])


def distort_right(calib: StereoCalibration, uv_ideal: np.ndarray) -> np.ndarray:
    """Undistorted right pixels -> original right pixels."""
    return distort(calib.right, uv_ideal)


def centre_crossings(contour: np.ndarray, line: np.ndarray, max_chord: float,
                     edges: np.ndarray | None = None) -> np.ndarray:
    """Centreline points where ``line`` (a, b, c; a^2+b^2 = 1) crosses a closed contour.

    The signed distances of the contour vertices change sign on every contour edge the
    line crosses; the crossings, sorted along the line, alternate entering and leaving
    the thread (Jordan curve), so consecutive pairs are chords through the thread and
    their midpoints lie on its centreline. Chords longer than ``max_chord`` (the line runs
    along the thread, or spans a loop's hole) are dropped. ``edges`` may list the indices
    ``i`` of the edges ``i -> i + 1`` known to be crossed (all edges are tested otherwise).
    Returns ``(M, 2)`` sorted along the line direction ``(-b, a)``.
    """
    p = np.asarray(contour, dtype=float)
    if edges is None:
        s = p @ line[:2] + line[2]
        s = np.where(s == 0.0, 1e-12, s)
        edges = np.flatnonzero(s * np.roll(s, -1) < 0.0)
    if len(edges) < 2:
        return np.zeros((0, 2))
    a, b = p[edges], p[(edges + 1) % len(p)]
    sa = a @ line[:2] + line[2]
    sb = b @ line[:2] + line[2]
    return _chord_midpoints(a + (b - a) * (sa / (sa - sb))[:, None], line, max_chord)


def crossings_of_lines(rings: list[np.ndarray], lines: np.ndarray, max_chord: float) -> list[np.ndarray]:
    """Centreline crossings of each of ``lines`` (G, 3) with a thread bounded by closed ``rings``.

    ``rings[0]`` is the outer outline, the others its holes (loops of a self-crossing
    thread): with the holes included the sorted crossings still alternate entering and
    leaving the thread, so no chord spans a hole. Sign tests are vectorised over all lines.
    Returns one ``(M, 2)`` array per line (midpoints of the chords, sorted along the line).
    """
    per_ring = []
    for ring in rings:
        p = np.asarray(ring, dtype=float)
        s = p @ lines[:, :2].T + lines[:, 2]          # (E, G) signed distances
        s = np.where(s == 0.0, 1e-12, s)
        per_ring.append((p, (s * np.roll(s, -1, axis=0)) < 0.0))
    counts = sum(hit.sum(axis=0) for _, hit in per_ring)
    out = [np.zeros((0, 2)) for _ in range(len(lines))]
    for k in np.flatnonzero(counts >= 2):
        line = lines[k]
        xs = []
        for p, hit in per_ring:
            edges = np.flatnonzero(hit[:, k])
            if len(edges):
                a, b = p[edges], p[(edges + 1) % len(p)]
                sa, sb = a @ line[:2] + line[2], b @ line[:2] + line[2]
                xs.append(a + (b - a) * (sa / (sa - sb))[:, None])
        out[k] = _chord_midpoints(np.concatenate(xs), line, max_chord)
    return out


def _chord_midpoints(x: np.ndarray, line: np.ndarray, max_chord: float) -> np.ndarray:
    t = x @ np.array([-line[1], line[0]])
    order = np.argsort(t)
    x, t = x[order], t[order]
    n = (len(t) // 2) * 2
    keep = (t[1:n:2] - t[0:n:2]) <= max_chord
    return 0.5 * (x[0:n:2][keep] + x[1:n:2][keep])


def match_baseline(
    calib: StereoCalibration,
    keypoints_left: np.ndarray,
    right_rings: list[np.ndarray],
    tip_right: np.ndarray,
    thread_width: float,
    max_chord_widths: float = 6.0,
) -> np.ndarray:
    """Right key points ``(G, 2)`` (original pixels) for ``keypoints_left`` (tip first).

    ``right_rings`` are the right thread's closed outline and its holes (original pixels),
    ``tip_right`` its matched tip. Key points whose epipolar line misses the thread are
    NaN. Raises ``NotFoundError`` when the last (grasp) key point cannot be matched.
    """
    kl = np.asarray(keypoints_left, dtype=float)
    lines = np.atleast_2d(calib.epipolar_line(kl))
    rings_u = [calib.right.undistort(np.asarray(q, dtype=float)) for q in right_rings]
    kl_u = calib.left.undistort(kl)
    out_u = np.full_like(kl_u, np.nan)
    out_u[0] = calib.right.undistort(np.asarray(tip_right, dtype=float).reshape(1, 2))[0]
    disparity = out_u[0] - kl_u[0]
    max_chord = max_chord_widths * max(float(thread_width), 1.0)
    all_crossings = crossings_of_lines(rings_u, lines, max_chord)
    for k in range(1, len(kl)):
        crossings = all_crossings[k]
        if not len(crossings):
            continue
        predicted = kl_u[k] + disparity
        jump = np.linalg.norm(crossings - predicted, axis=1)
        if jump.min() > max_chord:  # disparity continuity: no crossing near the previous disparity
            continue
        best = crossings[np.argmin(jump)]
        out_u[k] = best
        disparity = best - kl_u[k]
    if not np.all(np.isfinite(out_u[-1])):
        raise NotFoundError("baseline matcher: the grasp point's epipolar line misses the right thread")
    out = np.full_like(out_u, np.nan)
    ok = np.all(np.isfinite(out_u), axis=1)
    out[ok] = distort_right(calib, out_u[ok])
    out[0] = np.asarray(tip_right, dtype=float)
    return out
