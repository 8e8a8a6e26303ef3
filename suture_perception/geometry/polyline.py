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

"""Polyline arc length, closed length, point distance and end chord (shared by the left and stereo stages)."""
from __future__ import annotations

import numpy as np


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (px) along a polyline, starting at 0."""
    d = points[1:] - points[:-1]  # ``np.diff``, squared in place below
    d *= d
    s = np.zeros(max(len(points), 1))
    s[1:] = np.cumsum(np.sqrt(d[:, 0] + d[:, 1]))
    return s


def closed_length(points: np.ndarray, s: np.ndarray | None = None) -> float:
    """Perimeter (px) of a closed outline: its ``arc_length`` (``s``, when already computed) plus the
    segment from its last point back to its first."""
    s = arc_length(points) if s is None else s
    return float(s[-1] + np.linalg.norm(points[-1] - points[0]))


def distance_to_polyline(point: np.ndarray, points: np.ndarray) -> float:
    """Distance (px) from ``point`` to the open polyline ``points`` (N, 2): to its nearest segment."""
    q = np.asarray(point, float)
    a, b = points[:-1], points[1:]
    if len(a) == 0:
        return float(np.linalg.norm(points[0] - q)) if len(points) else float("inf")
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - q, axis=1)))


def end_chord(points: np.ndarray, reach: float) -> np.ndarray:
    """The polyline's direction at its last point as a chord ((2, 2), the last point last): from its point
    ``reach`` px of arc before it; its last segment when ``reach`` ends within it (the same direction)."""
    uv = np.asarray(points, float)
    if len(uv) < 3:
        return uv[-2:]
    s = arc_length(uv)
    at = s[-1] - min(max(reach, 0.0), s[-1])
    if at >= s[-2]:
        return uv[-2:]
    return np.vstack([[np.interp(at, s, uv[:, k]) for k in range(2)], uv[-1]])
