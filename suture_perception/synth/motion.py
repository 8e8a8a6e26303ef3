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

"""Motion sequences for tracking: ``generate_motion(scenario, seed) -> list[MotionFrame]``.

One rig, background and thread (``scene._World``), rendered frame by frame at 15 Hz with the
exact 3D truth of each frame. The thread is inextensible (every 3D step between centreline
samples keeps its length), so the grasp sample ``grasp_index`` and the clicked grasp point
(``grasp_truth`` of the first frame, by arc length from the tip) are the same point of the thread
in every frame. Phases, in order:

* ``slide``: the thread slides across the tissue (translation 2-5 px per frame plus a slow
  rotation); one frame moves four times as far and is rendered with motion blur (the mean of
  five renders over the exposure, the truth at its middle);
* ``swing``: the grasp point is lifted by a tool (2-4 mm over 10 frames) while the part before it
  swings (+-5-10 deg about the grasp); the tip part, nearer the grasp, shortens in the image;
* ``drop``: the lifted thread falls back onto the tissue at once and its tip part bends into a new
  shape: the tip moves 100-150 px in the left image between two frames (paper Fig. 9); two drops;
* ``occluded``: an instrument shaft passes above a short stretch between tip and grasp (2 frames);
* ``far_drop``: a last drop of 230-320 px, beyond the tracker's search region.

``MotionFrame.event`` marks the first frame after each drop; ``tip_step_px`` is the tip's move
in the left image since the previous frame. ``suture-perception synth --motion tracking --bag B``
writes a sequence as a rosbag2 recording (``cli.write_scenes_bag``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import curves
from .scene import Scene, _bend, _rng, _Shape, _World, grasp_truth

RATE_HZ = 15.0
SLIDE, SWING, REST = 15, 15, 8  # frames per phase


@dataclass
class MotionFrame:
    scene: Scene
    phase: str                 # slide, blur, swing, drop, rest, occluded, far_drop
    event: str | None = None   # "drop" / "far_drop" on the first frame after a drop
    tip_step_px: float = 0.0   # the tip's move in the left image since the previous frame


def _keep_lengths(ab: np.ndarray, h: np.ndarray, steps3d: np.ndarray, anchor: int) -> np.ndarray:
    """Plane coordinates with each 3D step ``steps3d`` kept for the heights ``h``, sample ``anchor`` fixed
    (the tool holds it): the footprint of a lifted stretch shortens, the thread does not stretch."""
    d = np.diff(ab, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-15)
    plane_len = np.sqrt(np.maximum(steps3d ** 2 - np.diff(h) ** 2, 1e-18))
    step = d * plane_len[:, None]
    out = np.empty_like(ab)
    out[anchor] = ab[anchor]
    out[:anchor] = ab[anchor] - np.cumsum(step[:anchor][::-1], axis=0)[::-1]
    out[anchor + 1:] = ab[anchor] + np.cumsum(step[anchor:], axis=0)
    return out


def _lift_profile(n: int, g: int, lift: float) -> np.ndarray:
    """Extra height of a thread held at sample ``g`` and lifted by ``lift``: a smooth rise from the tip
    (which stays near the tissue) to the grasp and down again to the entry point, level at the grasp."""
    i = np.arange(n, dtype=float)
    u = np.where(i <= g, i / max(g, 1), (n - 1 - i) / max(n - 1 - g, 1))
    return lift * (0.5 - 0.5 * np.cos(math.pi * np.clip(u, 0.0, 1.0)))


class _Plan:
    """The shapes of one sequence, drawn from ``rng`` (see the module docstring)."""

    def __init__(self, world: _World, rng: np.random.Generator, scale: float):
        self.world, self.rng, self.scale = world, rng, scale
        base = world.shape
        self.base, self.n, self.g = base, len(base.ab), max(base.grasp_index, 1)
        self.steps3d = np.linalg.norm(np.diff(world.rig.plane.to_3d(base.ab, base.h), axis=0), axis=1)
        self.m_per_px = 1e-3 / world.rig.px_per_mm
        heading = rng.uniform(0, 2 * math.pi)
        speed = rng.uniform(2.0, 5.0) * scale * self.m_per_px  # m per frame
        self.velocity = speed * np.array([math.cos(heading), math.sin(heading)])
        self.omega = math.radians(rng.uniform(0.1, 0.3)) * rng.choice([-1, 1])

    def slide(self, shape: _Shape, k: float) -> _Shape:
        pivot = shape.ab[self.g]
        return replace(shape, ab=curves.rigid(shape.ab, self.omega * k, self.velocity * k, pivot))

    def lifted(self, shape: _Shape, lift: float, swing: float) -> _Shape:
        h = self.base.h + _lift_profile(self.n, self.g, lift)
        ab = _bend(shape.ab, self.g, swing, max(self.g // 3, 1))  # the tip part turns about the held grasp
        return replace(shape, ab=_keep_lengths(ab, h, self.steps3d, self.g), h=h)

    def _tip_px(self, shape: _Shape) -> np.ndarray:
        return self.world.rig.calib.project(self.world.rig.plane.to_3d(shape.ab[:1], shape.h[:1]))[0][0]

    def dropped(self, shape: _Shape, lo_px: float, hi_px: float, pivot_frac: tuple[float, float]) -> _Shape:
        """The thread back on the tissue, its tip part bent about a random pivot so that the tip moves a
        random ``lo_px``-``hi_px`` in the left image (the bend angle searched for it, at most 2.5 rad)."""
        flat = replace(shape, ab=_keep_lengths(shape.ab, self.base.h, self.steps3d, self.g), h=self.base.h)
        pivot = int(self.rng.uniform(*pivot_frac) * self.g)
        target, sign = self.rng.uniform(lo_px, hi_px), self.rng.choice([-1, 1])
        before = self._tip_px(shape)
        blend = max(int(0.3 * pivot), 3)
        best, best_err = flat, math.inf
        for angle in np.linspace(0.05, 2.5, 50) * sign:
            cand = replace(flat, ab=_bend(flat.ab, pivot, angle, blend))
            err = abs(float(np.linalg.norm(self._tip_px(cand) - before)) - target)
            if err < best_err:
                best, best_err = cand, err
        return best

    def short(self) -> list[tuple[_Shape, str, str | None]]:
        """A short sequence (13 frames): slide 6, a drop of 100-150 px, rest 3, a far drop, rest 2."""
        out = [(self.slide(self.base, k), "slide", None) for k in range(6)]
        s = self.dropped(out[-1][0], 100, 150, (0.35, 0.7))
        out += [(s, "drop", "drop")] + [(self.slide(s, 0.5 * (k + 1)), "rest", None) for k in range(3)]
        s = self.dropped(out[-1][0], 230, 320, (0.85, 1.0))
        return out + [(s, "far_drop", "far_drop")] + [(s, "rest", None) for _ in range(2)]

    def shapes(self) -> list[tuple[_Shape, str, str | None]]:
        out, s = [], self.base
        for k in range(SLIDE):  # one fast frame (blurred) in the middle
            kk = k + (3 if k >= SLIDE // 2 else 0)
            out.append((self.slide(s, kk), "blur" if k == SLIDE // 2 else "slide", None))
        s = out[-1][0]
        lift, amp = self.rng.uniform(2e-3, 4e-3) * self.scale, math.radians(self.rng.uniform(5, 10))
        for k in range(SWING):
            out.append((self.lifted(s, lift * min(1.0, (k + 1) / 10), amp * math.sin(2 * math.pi * k / 20)),
                        "swing", None))
        s = self.dropped(out[-1][0], 100, 150, (0.35, 0.7))
        out += [(s, "drop", "drop")] + [(self.slide(s, 0.5 * (k + 1)), "rest", None) for k in range(REST)]
        s = out[-1][0]
        out += [(self.slide(s, 0.5 * (k + 1)), "occluded", None) for k in range(2)]
        s = out[-1][0]
        out += [(self.slide(s, 0.5 * (k + 1)), "rest", None) for k in range(REST // 2)]
        s = self.dropped(out[-1][0], 100, 150, (0.35, 0.7))
        out += [(s, "drop", "drop")] + [(s, "rest", None) for _ in range(REST // 2)]
        s = self.dropped(s, 230, 320, (0.85, 1.0))
        out += [(s, "far_drop", "far_drop")] + [(s, "rest", None) for _ in range(3)]
        return out


_DROP_PX = {"drop": (95.0, 160.0), "far_drop": (220.0, 1e9)}  # admissible tip moves of the drawn drops


def _admissible(world: _World, plan: list) -> bool:
    """Every frame inside both images (``_World._fits``), no stretch touching another, and each drop's
    tip move in its range."""
    tips = []
    for shape, _, event in plan:
        X = world.rig.plane.to_3d(shape.ab, shape.h)
        if not world._fits(X) or len(curves.close_pairs(shape.ab, 1.2e-3, 4e-3)):
            return False
        tips.append(world.rig.calib.project(X[:1])[0][0])
        if event is not None:
            step = float(np.linalg.norm(tips[-1] - tips[-2]))
            lo, hi = _DROP_PX[event]
            if not lo <= step <= hi:
                return False
    return True


def _instrument(world: _World, shape: _Shape, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """An instrument shaft (axis end points, m; radius) 4-8 mm above the thread, across it at 35-65 %
    of the way from the tip to the grasp."""
    g = max(shape.grasp_index, 1)
    i = int(rng.uniform(0.35, 0.65) * g)
    t = shape.ab[min(i + 3, g)] - shape.ab[max(i - 3, 0)]
    across = np.array([-t[1], t[0]]) / max(float(np.linalg.norm(t)), 1e-12)
    ends = shape.ab[i] + np.outer([-15e-3, 15e-3], across)
    height = shape.h[i] + rng.uniform(4e-3, 8e-3)
    return world.rig.plane.to_3d(ends, np.full(2, height)), float(rng.uniform(0.8e-3, 1.2e-3))


def _paint_instrument(world: _World, image: np.ndarray, cam: int, axis: np.ndarray, radius: float) -> None:
    """Paint the shaft into ``image`` (BGR uint8) of camera ``cam``: a brushed-steel cylinder, brighter
    along its middle, soft-edged; it hides what lies under it."""
    import cv2
    P = axis[0] + np.linspace(0.0, 1.0, 200)[:, None] * (axis[1] - axis[0])
    Xc = world.rig.to_camera(P, cam)
    uv = world.rig.model(cam).project(Xc)
    f = float(world.rig.model(cam).K[0, 0])
    mask = np.zeros(image.shape[:2], np.uint8)
    for (u, v), z in zip(uv, Xc[:, 2]):
        if np.isfinite(u) and np.isfinite(v) and z > 0:
            cv2.circle(mask, (int(round(u)), int(round(v))), max(int(round(radius * f / z)), 1), 255, -1)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    shade = np.sqrt(dist / max(float(dist.max()), 1.0))
    alpha = cv2.GaussianBlur(mask.astype(np.float32) / 255.0, (5, 5), 1.0)[..., None]
    steel = (0.55 + 0.5 * shade)[..., None] * np.array([150.0, 152.0, 158.0])
    out = image.astype(np.float32) * (1.0 - alpha) + np.clip(steel, 0, 255) * alpha
    image[...] = np.clip(np.round(out), 0, 255).astype(np.uint8)


def _render(world: _World, shapes: list[_Shape], stream: int, occluder=None) -> Scene:
    """The scene of ``shapes[len // 2]``; more than one shape: the mean of their renders (motion blur)."""
    scene = world.scene(shapes[len(shapes) // 2], stream)
    if len(shapes) > 1:
        views = [world.render(s, _rng(world.scenario, world.seed, stream))[0] for s in shapes]
        left, right = (np.mean([v[cam].astype(np.float32) for v in views], axis=0) for cam in (0, 1))
        scene = replace(scene, left=np.round(left).astype(np.uint8), right=np.round(right).astype(np.uint8))
    if occluder is not None:
        for cam, image in enumerate((scene.left, scene.right)):
            _paint_instrument(world, image, cam, *occluder)
    return scene


def generate_motion(scenario: str, seed: int, short: bool = False) -> list[MotionFrame]:
    """The motion sequence ``seed`` of ``scenario`` (deterministic; module docstring); ``short``: 13
    frames (``_Plan.short``: slide, a drop, rest, a far drop) for a node test."""
    world = _World(scenario, seed)
    for attempt in range(40):
        plan_rng = _rng(scenario, seed, 100 + attempt)
        planner = _Plan(world, plan_rng, 0.9 ** attempt)
        plan = planner.short() if short else planner.shapes()
        if _admissible(world, plan):
            break
    else:
        raise RuntimeError(f"{scenario}/{seed}: no admissible motion sequence inside both images")
    occluder = None
    frames, tip_prev = [], None
    for k, (shape, phase, event) in enumerate(plan):
        if phase == "occluded" and occluder is None:
            occluder = _instrument(world, shape, plan_rng)
        shapes = [shape]
        if phase == "blur":  # the exposure spans the fast step from the previous frame
            shapes = [planner.slide(plan[k - 1][0], 4.0 * t) for t in (0.2, 0.4, 0.6, 0.8, 1.0)]
        scene = _render(world, shapes, 10 + k, occluder if phase == "occluded" else None)
        tip = np.asarray(scene.truth["tip_left"])
        step = 0.0 if tip_prev is None else float(np.linalg.norm(tip - tip_prev))
        frames.append(MotionFrame(scene, phase, event, step))
        tip_prev = tip
    return frames


def grasp_at_arc(truth: dict, arc: float) -> dict:
    """The point of the thread ``arc`` metres of 3D arc from the tip in the frame of ``truth``:
    ``point`` (m, left optical frame), ``length`` (= ``arc``), ``left`` (px)."""
    X = np.asarray(truth["centreline"], float)
    uv = np.asarray(truth["centreline_left"], float)
    s = curves.arc_length(X)
    return {"point": [float(np.interp(arc, s, X[:, k])) for k in range(3)], "length": float(arc),
            "left": [float(np.interp(arc, s, uv[:, k])) for k in range(2)]}


def tracked_grasp(frames: list[MotionFrame]) -> list[dict]:
    """Per frame, the truth of the clicked grasp point (``grasp_truth`` of the first frame) by arc
    length from the tip (``grasp_at_arc``): the same point of the (inextensible) thread in every frame."""
    arc = grasp_truth(frames[0].scene.truth)["length"]
    return [grasp_at_arc(f.scene.truth, arc) for f in frames]
