#!/usr/bin/env python3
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

"""Draw docs/pose_axes.png: the grasp pose's axes under both ``reconstruction.pose_z`` settings.

    python scripts/pose_axes_figure.py [--out docs/pose_axes.png]

The thread is a synthetic arc 0.25 m in front of the left camera; the poses come from
``reconstruction.orientations``, the function the node and the CLI use.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from suture_perception.stereo.reconstruction import POSE_Z_AXES, orientations  # noqa: E402

AXIS_COLOURS = ("tab:red", "tab:green", "tab:blue")  # x, y, z as RViz draws them


def thread() -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, 60)
    pts = np.stack([-0.02 + 0.04 * t, 0.006 * np.sin(3.0 * t), 0.25 + 0.01 * t], axis=1)
    return pts, np.gradient(pts, axis=0)


def draw(ax, z_axis: str) -> None:
    pts, tangents = thread()
    R = Rotation.from_quat(orientations(pts, tangents, z_axis)[-1]).as_matrix()
    ax.plot(*pts.T, color="k", lw=2, label="thread (tip -> grasp)")
    ax.scatter(*pts[0], color="k", s=20)
    for k, (name, colour) in enumerate(zip("xyz", AXIS_COLOURS)):
        ax.quiver(*pts[-1], *(0.012 * R[:, k]), color=colour, lw=2)
        ax.text(*(pts[-1] + 0.014 * R[:, k]), name, color=colour)
    ax.quiver(-0.02, 0.0, 0.225, 0, 0, 0.02, color="grey", lw=1)
    ax.text(-0.02, 0.0, 0.222, "viewing direction", color="grey", fontsize=7)
    centre = pts.mean(axis=0)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - 0.025, c + 0.025)  # equal scales: the axes look orthogonal
    ax.set_box_aspect((1, 1, 1))
    ax.set_title(f"pose_z: {z_axis}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m, depth)")
    ax.view_init(elev=-150, azim=-60)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "pose_axes.png"))
    args = parser.parse_args()
    fig = plt.figure(figsize=(9, 4.2))
    for i, z_axis in enumerate(POSE_Z_AXES):
        draw(fig.add_subplot(1, 2, i + 1, projection="3d"), z_axis)
    fig.suptitle("Grasp pose in the left camera's optical frame (x right, y down, z forward)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
