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

"""Synthetic stereo scenes with exact ground truth: ``generate_scene``, ``generate_sequence``,
``Scene.save`` / ``load_scene``.

A scene is drawn deterministically from ``(scenario, seed)``: a random rig (``rig.py``), a
procedural background (``texture.py``), a thread shape (``curves.py``) placed so that the
whole thread is inside both images, rendered in both views (``render.py``). The truth
(metres in the left optical frame, pixels of the original images) is the exact geometry the
images were rendered from. The clicks imitate the operator of paper Section IV-A: the tip
click 20-70 px off in a random direction, the grasp click 20-60 px to the side of the thread,
each nearer its target's stretch of thread than any other; ``grasp_designated`` is the
centreline point that grasp click designates (``designated_grasp``).
"""
from __future__ import annotations

import json
import math
import os
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from ..geometry.calibration import StereoCalibration
from ..errors import InputError
from ..pipeline.working_scale import scaled_calibration, to_scaled
from . import curves
from .render import (Photometry, ThreadLook, composite_tube, develop, project_tube, render_tube,
                     shade_surface, shadow_maps, surface_view, texture_extent)
from .rig import make_rig
from .scenarios import SCENARIOS, ScenarioSpec
from .texture import add_lint, add_puncture, make_texture

THREAD_MARGIN_PX = 25.0   # whole thread at least this far inside both images
TIP_MARGIN_PX = 45.0      # the tip at least this far from every border
GRASP_WINDOW_PX = 100.0   # a click designates a centreline point within this arc of the intended one

# BGR reflectance of the threads of each ``ScenarioSpec.thread_colours`` set: dark dyed silk / braided
# polyester; brightly dyed sutures (violet polyglactin, blue polypropylene, green polyester)
THREAD_COLOURS = {
    "dark": {
        "blue_black": (0.13, 0.08, 0.06),
        "green_black": (0.07, 0.11, 0.06),
        "dark_brown": (0.05, 0.08, 0.14),
        "black": (0.065, 0.065, 0.07),
    },
    "dyed": {
        "violet": (0.45, 0.15, 0.35),
        "blue": (0.55, 0.3, 0.1),
        "green": (0.25, 0.4, 0.15),
    },
    "coloured": {  # on a white drape: red (as in the public UCSD recordings) or dyed
        "red": (0.12, 0.1, 0.55),
        "violet": (0.45, 0.15, 0.35),
        "blue": (0.55, 0.3, 0.1),
    },
}


@dataclass
class Scene:
    """One rendered stereo pair with its calibration and ground truth."""

    left: np.ndarray
    right: np.ndarray
    calib: StereoCalibration
    truth: dict
    scenario: str
    seed: int
    calibration_unit: str = "m"   # the translation's unit in the written calibration files (``save``)

    def save(self, directory: str | os.PathLike) -> Path:
        """Write ``left.png``, ``right.png``, ``left.yaml``, ``right.yaml``, ``truth.json``; with
        ``calibration_unit`` "mm" the right camera's projection matrix holds the baseline in
        millimetres and an OpenCV ``stereo.yaml`` (K1, D1, K2, D2, R, T) with T in millimetres is
        added, as many calibration tools write them (``self.calib`` and the truth stay in metres)."""
        d = Path(directory)
        try:
            d.mkdir(parents=True, exist_ok=True)
            for name, img in (("left.png", self.left), ("right.png", self.right)):
                if not cv2.imwrite(str(d / name), img):
                    raise OSError(f"cannot write {d / name}")
            self.calib.left.to_yaml(d / "left.yaml")
            if self.calibration_unit == "mm":
                _write_mm_calibration(self.calib, d)
            else:
                self.calib.right.to_yaml(d / "right.yaml")
            with open(d / "truth.json", "w", encoding="utf-8") as fh:
                json.dump(self.truth, fh)
        except OSError as exc:
            raise InputError(f"cannot write scene to {d}: {exc.strerror or exc}") from None
        return d


def _write_mm_calibration(calib: StereoCalibration, d: Path) -> None:
    """``right.yaml`` and an OpenCV ``stereo.yaml`` with the stereo translation in millimetres."""
    P = calib.right.P.copy()
    P[:, 3] *= 1e3
    replace(calib.right, P=P).to_yaml(d / "right.yaml")
    fs = cv2.FileStorage(str(d / "stereo.yaml"), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise OSError(f"cannot write {d / 'stereo.yaml'}")
    try:
        for key, value in (("image_width", calib.left.width), ("image_height", calib.left.height),
                           ("distortion_model", calib.left.distortion_model), ("K1", calib.left.K),
                           ("D1", calib.left.D[None, :]), ("K2", calib.right.K), ("D2", calib.right.D[None, :]),
                           ("R", calib.R), ("T", np.asarray(calib.T, float).reshape(3, 1) * 1e3)):
            fs.write(key, value)
    finally:
        fs.release()


def load_scene(directory: str | os.PathLike) -> Scene:
    """Read a folder written by ``Scene.save`` (calibration through ``calibration.py``)."""
    d = Path(directory)
    imgs = []
    for name in ("left.png", "right.png"):
        img = cv2.imread(str(d / name), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"cannot read image {d / name}")
        imgs.append(img)
    # as the CLI and the node read them (calibration.translation_unit auto): a mm_calib scene's
    # files hold the translation in millimetres
    calib = StereoCalibration.from_yaml_files(d / "left.yaml", d / "right.yaml", translation_unit="auto")
    try:
        with open(d / "truth.json", encoding="utf-8") as fh:
            truth = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read {d / 'truth.json'}: {exc}") from None
    return Scene(imgs[0], imgs[1], calib, truth, str(truth.get("scenario", "")), int(truth.get("seed", 0)),
                 str(truth.get("calibration_unit", "m")))


def enlarged_scene(scene: Scene, factor: float) -> Scene:
    """The scene as a camera with ``factor`` times the resolution sees it: both images resampled
    (cubic), intrinsics and pixel truth scaled (pixel centres: ``u' = (u + 0.5) factor - 0.5``), the
    thread ``factor`` times as wide in pixels, the 3D truth unchanged. The operator's clicks keep
    their pixel offsets from their targets (a GUI click error does not grow with the sensor)."""
    w, h = scene.calib.left.size
    size = (int(round(w * factor)), int(round(h * factor)))
    calib = scaled_calibration(scene.calib, size)
    up = lambda uv: to_scaled(uv, np.array([factor, factor])).tolist()  # noqa: E731
    tr = json.loads(json.dumps(scene.truth))
    for key in ("tip_left", "tip_right", "grasp_left", "grasp_right", "centreline_left", "centreline_right"):
        tr[key] = up(tr[key])
    for key in ("thread_width_px", "thread_width_px_tip", "px_per_mm"):
        tr[key] = tr[key] * factor
    g = grasp_truth(scene.truth)
    tr["grasp_designated"] = dict(g, left=up(g["left"]), right=up(g["right"]), offset_px=g.get("offset_px",
                                                                                               0.0) * factor)
    for name, target in (("tip", scene.truth["tip_left"]), ("grasp", g["left"])):
        tr["clicks"][name] = (np.asarray(up(target)) + np.subtract(scene.truth["clicks"][name], target)).tolist()
    images = [cv2.resize(im, size, interpolation=cv2.INTER_CUBIC) for im in (scene.left, scene.right)]
    return Scene(images[0], images[1], calib, tr, scene.scenario, scene.seed)


_LENGTH_KEYS = ("tip", "grasp", "entry", "centreline", "length_tip_to_grasp", "length_total", "thread_diameter_m",
                "max_height_m")  # truth fields in metres


def scaled_world(scene: Scene, factor: float) -> Scene:
    """The same images as seen by a rig ``factor`` times as large: baseline, working distance and
    thread all ``factor`` times the size (an endoscope's few millimetres of baseline for a small
    factor, a rig a metre away for a large one). The pixels, the intrinsics and the operator's
    clicks are unchanged; the stereo translation and every 3D truth value scale by ``factor``."""
    c = scene.calib
    calib = StereoCalibration.from_extrinsics(c.left.K, c.left.D, c.right.K, c.right.D, c.R, np.asarray(c.T) * factor,
                                              c.left.size, c.left.distortion_model)
    tr = json.loads(json.dumps(scene.truth))
    for key in _LENGTH_KEYS:
        tr[key] = (np.asarray(tr[key], float) * factor).tolist()
    g = grasp_truth(scene.truth)
    tr["grasp_designated"] = dict(g, point=(np.asarray(g["point"]) * factor).tolist(), length=g["length"] * factor)
    return Scene(scene.left, scene.right, calib, tr, scene.scenario, scene.seed)


# ---------------------------------------------------------------------- world
@dataclass
class _Shape:
    ab: np.ndarray          # (n, 2) plane coordinates, tip first
    h: np.ndarray           # (n,) height of the centreline above the plane
    grasp_index: int
    crossing: tuple[int, int] | None = None
    lifts: list = field(default_factory=list)


def _spec(scenario: str) -> ScenarioSpec:
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r} (choose from {', '.join(SCENARIOS)})")
    return SCENARIOS[scenario]


def _rng(scenario: str, seed: int, stream: int = 0) -> np.random.Generator:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng([zlib.crc32(scenario.encode()), int(seed), stream])


def _thread_look(rng: np.random.Generator, colours: str, diameter: tuple[float, float]) -> ThreadLook:
    """A random thread of the colour set ``colours`` (``THREAD_COLOURS``), ``diameter`` range in metres."""
    palette = THREAD_COLOURS[colours]
    name = list(palette)[int(rng.integers(len(palette)))]
    return ThreadLook(
        colour=np.clip(np.array(palette[name]) * rng.uniform(0.8, 1.25, 3), 0, 1),
        diameter=rng.uniform(*diameter), braid_pitch=rng.uniform(0.25e-3, 0.5e-3),
        braid_amp=rng.uniform(0.12, 0.3), braid_slant=rng.uniform(-0.6, 0.6), hl_amp=rng.uniform(0.06, 0.2),
        hl_offset=rng.uniform(-0.35, 0.35), hl_width=rng.uniform(0.25, 0.45),
        tone_period=rng.uniform(3e-3, 10e-3), tone_phase=rng.uniform(0, 2 * math.pi),
        cap="round" if rng.random() < 0.5 else "flat", cap_offset=rng.uniform(0.6, 1.0),
        cap_angle=math.radians(rng.uniform(-35.0, 35.0)),
    )


def _photometry(rng: np.random.Generator, spec: ScenarioSpec) -> tuple[Photometry, Photometry]:
    w, h = spec.image_size
    base = Photometry(
        exposure=rng.uniform(*spec.exposure), white_balance=rng.uniform(0.95, 1.05, 3), ambient=rng.uniform(0.3, 0.45),
        direct=1.0, specular_scale=rng.uniform(*spec.specular), vignette=rng.uniform(0.08, 0.22),
        vignette_centre=np.array([w / 2, h / 2]) + rng.uniform(-60, 60, 2),
        blur_sigma=rng.uniform(0.5, 0.9), shot_noise=rng.uniform(*spec.shot_noise),
        read_noise=rng.uniform(*spec.read_noise), gain=rng.uniform(*spec.gain),
    )
    base.direct = 1.0 - base.ambient
    right = replace(base, exposure=base.exposure * rng.uniform(0.95, 1.05),
                    white_balance=base.white_balance * rng.uniform(0.97, 1.03, 3),
                    vignette_centre=np.array([w / 2, h / 2]) + rng.uniform(-60, 60, 2),
                    blur_sigma=base.blur_sigma * rng.uniform(0.85, 1.15))
    return base, right


class _World:
    """Everything static of a scene or a sequence: rig, background, thread look, shape."""

    def __init__(self, scenario: str, seed: int):
        self.spec = spec = _spec(scenario)
        self.scenario, self.seed = scenario, int(seed)
        rng = _rng(scenario, seed)
        self.rig = make_rig(rng, spec.magnification, spec.surface_tilt_deg, spec.image_size, spec.depth_baselines)
        self.look = _thread_look(rng, spec.thread_colours, spec.thread_diameter_m)
        self.radius = self.look.diameter / 2
        self.background = str(spec.backgrounds[int(rng.integers(len(spec.backgrounds)))])
        self.photo = _photometry(rng, spec)
        self.shape = self._place(rng, self._draw_shape(rng))
        extent = texture_extent(self.rig)
        self.texture = make_texture(rng, self.background, extent, 1e-3 / (1.1 * self.rig.px_per_mm))
        add_puncture(self.texture, self.shape.ab[-1], 1.3 * self.radius)
        self.lint = []
        self.fibres = []
        if spec.frayed:
            self.lint = add_lint(rng, self.texture, self.shape.ab[0], 4e-3, self.look.colour)
            self.fibres = self._fibres(rng)
        self.views = [surface_view(self.rig, self.texture, cam, self.photo[cam]) for cam in (0, 1)]
        self.glints = self._glints(_rng(scenario, seed, 3)) if spec.glints_per_view[1] > 0 else ((), ())

    # -- shape ---------------------------------------------------------------------------
    def _draw_shape(self, rng: np.random.Generator) -> _Shape:
        spec, r = self.spec, self.radius
        L_g = rng.uniform(*spec.tip_to_grasp_mm) * 1e-3
        L_e = rng.uniform(*spec.grasp_to_entry_mm) * 1e-3
        kappa = spec.kappa_max_per_mm * 1e3
        crossing = None
        if spec.shape in ("circle", "heart"):
            ab = curves.closed_shape(rng, spec.shape, L_g)
            grasp = len(ab) - 1
        elif spec.shape == "crossing":
            ab, grasp, crossing = curves.crossing_thread(rng, L_g, L_e, kappa)
        else:
            ab, grasp = curves.random_thread(rng, L_g, L_e, kappa)
        n = len(ab)
        h, lifts = curves.height_profile(rng, n, r, spec.lift_prob, spec.max_lift_mm * 1e-3,
                                         protect=(0, int(3e-3 / curves.DS)))
        if crossing is not None:
            h = h + curves.crossing_lift(n, crossing, r, int(rng.integers(2)))
        if grasp == n - 1:  # closed shapes: the whole 3D length is the nominal one
            for _ in range(4):
                length = np.sum(np.sqrt(np.sum(np.diff(ab, axis=0) ** 2, axis=1) + np.diff(h) ** 2))
                ab = ab * (L_g / length)
        ab, h, index_map = curves.resample_3d(ab, h, L_g)
        grasp = len(ab) - 1 if grasp == n - 1 else max(1, round(L_g / curves.DS))
        remap = lambda i: int(round(index_map[i]))  # noqa: E731
        if crossing is not None:
            crossing = (remap(crossing[0]), remap(crossing[1]))
        for lift in lifts:
            lift["centre_index"] = remap(lift["centre_index"])
        return _Shape(ab - ab.mean(axis=0), h, grasp, crossing, lifts)

    def _fits(self, X: np.ndarray) -> bool:
        for cam in (0, 1):
            uv = self.rig.model(cam).project(self.rig.to_camera(X, cam))
            if not np.all(self.rig.model(cam).inside(uv, THREAD_MARGIN_PX)):
                return False
            if not self.rig.model(cam).inside(uv[:1], TIP_MARGIN_PX)[0]:
                return False
        return True

    def _place(self, rng: np.random.Generator, shape: _Shape) -> _Shape:
        """Random rotation and position on the plane with the whole thread inside both views."""
        plane = self.rig.plane
        slope = None
        if self.spec.shape == "straight":  # along the tilt, for a height difference tip-grasp
            z_dir = np.array([0.0, 0.0, 1.0])
            g = np.array([z_dir @ plane.e1, z_dir @ plane.e2])
            slope = math.atan2(g[1], g[0]) if np.linalg.norm(g) > 1e-6 else None
        chord = shape.ab[shape.grasp_index] - shape.ab[0]
        chord_angle = math.atan2(chord[1], chord[0])
        w, h = self.rig.size
        for _ in range(400):
            if slope is not None:
                angle = slope - chord_angle + rng.choice([0.0, math.pi]) + math.radians(rng.uniform(-35, 35))
            elif self.spec.epipolar_deg is None:
                angle = rng.uniform(0, 2 * math.pi)
            uv = rng.uniform([0.3 * w, 0.3 * h], [0.7 * w, 0.7 * h])[None]
            origin, d = self.rig.centres[0], self.rig.model(0).ray(uv)
            centre = plane.to_plane(origin + plane.intersect(origin, d)[:, None] * d)[0][0]
            if self.spec.epipolar_deg is not None:  # the chord tip-grasp along the epipolar lines there
                angle = (self._epipolar_angle(centre) - chord_angle + rng.choice([0.0, math.pi])
                         + math.radians(rng.uniform(-1.0, 1.0) * self.spec.epipolar_deg))
            ab = curves.rigid(shape.ab, angle, centre, np.zeros(2))
            if self._fits(plane.to_3d(ab, shape.h)):
                return replace(shape, ab=ab)
        raise RuntimeError(f"{self.scenario}/{self.seed}: no placement inside both images")

    def _epipolar_angle(self, centre: np.ndarray) -> float:
        """Direction (plane angle) of the epipolar plane's trace on the tissue plane at ``centre``."""
        plane = self.rig.plane
        X = plane.to_3d(centre[None])[0]
        c_l, c_r = self.rig.centres
        trace = np.cross(np.cross(c_r - c_l, X - c_l), plane.normal)
        return math.atan2(float(trace @ plane.e2), float(trace @ plane.e1))

    def _glints(self, rng: np.random.Generator) -> tuple[tuple, tuple]:
        """Specular glints across the thread in each view, independently (a glint moves with the
        viewpoint): ``ScenarioSpec.glints_per_view`` (at most two) of them between 2 mm from the tip and
        1 mm before the grasp, at least 2 mm apart, each ``glint_px`` long in the image (``ThreadLook.glints``)."""
        X = self.rig.plane.to_3d(self.shape.ab, self.shape.h)
        s = curves.arc_length(X)
        lo, hi = 2e-3, max(s[self.shape.grasp_index] - 1e-3, 2.5e-3)
        px_per_m = self.rig.px_per_mm * 1e3
        counts = rng.integers(self.spec.glints_per_view[0], self.spec.glints_per_view[1] + 1, 2)
        if counts.sum() == 0:
            counts[rng.integers(2)] = 1
        out = []
        for n in counts:
            at = [float(rng.uniform(lo, hi))]
            before, after = max(at[0] - 2e-3 - lo, 0.0), max(hi - at[0] - 2e-3, 0.0)
            if n > 1 and before + after > 0:  # each gap stays one glint long: the next one 2 mm or more away
                u = rng.uniform(0.0, before + after)
                at.append(float(lo + u if u < before else at[0] + 2e-3 + (u - before)))
            out.append(tuple((c, 0.5 * rng.uniform(*self.spec.glint_px) / px_per_m + 0.5 * self.look.diameter,
                              float(rng.uniform(1.2, 2.5))) for c in at[:n]))
        return out[0], out[1]

    def _fibres(self, rng: np.random.Generator) -> list[dict]:
        """A few thin fibres splaying from the last millimetre of a frayed tip, described
        relative to the tip so that they follow it in sequences (see ``_fibre_polylines``)."""
        spec, out = self.spec, []
        for _ in range(int(rng.integers(*spec.fibre_count))):
            length = rng.uniform(*spec.fibre_length_mm) * 1e-3
            m = max(4, int(length / 2e-5))
            out.append({
                "index": int(rng.uniform(0, spec.fray_mm * 1e-3) / curves.DS),
                "offset": rng.choice([-1, 1]) * rng.uniform(0.2, 0.9) * self.radius,
                "heading": math.radians(rng.uniform(-55, 55)),
                "bend": np.cumsum(np.full(m, rng.normal(0, 0.6e3) * 2e-5)),
                "h0": rng.uniform(0.6, 1.4), "h1": rng.uniform(0.01e-3, 0.05e-3),
                "radius": rng.uniform(*spec.fibre_radius_mm) * 1e-3,
            })
        return out

    def _fibre_polylines(self, shape: _Shape) -> list[tuple[np.ndarray, float]]:
        ab, h = shape.ab, shape.h
        out_dir = ab[0] - ab[10]
        out_dir /= np.linalg.norm(out_dir)
        normal = np.array([-out_dir[1], out_dir[0]])
        polys = []
        for f in self.fibres:
            i0 = f["index"]
            theta = math.atan2(out_dir[1], out_dir[0]) + f["heading"] + f["bend"]
            pts = ab[i0] + normal * f["offset"] + curves.integrate_heading(theta, 2e-5)
            fh = np.linspace(h[i0] * f["h0"], f["h1"], len(theta))
            polys.append((self.rig.plane.to_3d(pts, fh), f["radius"]))
        return polys

    # -- rendering -----------------------------------------------------------------------
    def render(self, shape: _Shape, rng: np.random.Generator) -> tuple[list[np.ndarray], np.ndarray]:
        X = self.rig.plane.to_3d(shape.ab, shape.h)
        s_arc = curves.arc_length(X)
        images = []
        for cam in (0, 1):
            view = self.views[cam]
            shadow, occl = shadow_maps(self.rig, cam, view, self.texture, X, self.radius)
            radiance = shade_surface(view, shadow, occl)
            uv, r_px, depth = project_tube(self.rig, cam, X, self.radius)
            look = replace(self.look, hl_amp=self.look.hl_amp * math.sqrt(self.photo[cam].specular_scale),
                           glints=self.glints[cam])
            layers = render_tube(uv, r_px, depth, s_arc, look, layer_gap=0.5 * self.look.diameter,
                                 shape=self.rig.size[::-1])
            composite_tube(radiance, view.flat, layers)
            for Xf, rf in self._fibre_polylines(shape):
                uvf, rpf, df = project_tube(self.rig, cam, Xf, rf)
                flook = replace(self.look, colour=self.look.colour * 1.3, braid_amp=0.0, hl_amp=0.03, cap="round")
                composite_tube(radiance, view.flat, render_tube(uvf, rpf, df, curves.arc_length(Xf), flook,
                                                                layer_gap=1.0, open_last=False,
                                                                shape=self.rig.size[::-1]))
            images.append(develop(radiance, self.photo[cam], rng))
        return images, X

    def truth(self, shape: _Shape, X: np.ndarray, rng: np.random.Generator) -> dict:
        calib = self.rig.calib
        uv_l, uv_r = calib.project(X)
        g = shape.grasp_index
        seg = np.linalg.norm(np.diff(X, axis=0), axis=1)
        _, r_px, _ = project_tube(self.rig, 0, X, self.radius)
        clicks = _clicks(rng, uv_l, g, self.rig.size)
        extra = {} if self.spec.calibration_unit == "m" else {"calibration_unit": self.spec.calibration_unit}
        if any(self.glints):
            extra["glints_m"] = [list(map(list, g_cam)) for g_cam in self.glints]
        return extra | {
            "scenario": self.scenario, "seed": self.seed, "magnification": self.rig.magnification,
            "px_per_mm": self.rig.px_per_mm,
            "centreline": X.tolist(), "grasp_index": int(g),
            "tip": X[0].tolist(), "grasp": X[g].tolist(), "entry": X[-1].tolist(),
            "tip_left": uv_l[0].tolist(), "tip_right": uv_r[0].tolist(),
            "grasp_left": uv_l[g].tolist(), "grasp_right": uv_r[g].tolist(),
            "centreline_left": uv_l.tolist(), "centreline_right": uv_r.tolist(),
            "length_tip_to_grasp": float(seg[:g].sum()), "length_total": float(seg.sum()),
            "thread_width_px": float(2 * r_px.mean()), "thread_width_px_tip": float(2 * r_px[0]),
            "thread_diameter_m": float(self.look.diameter),
            "clicks": clicks,
            "click_error_px": {k: float(np.linalg.norm(np.subtract(clicks[k], uv_l[0 if k == "tip" else g])))
                               for k in clicks},
            "grasp_designated": designated_grasp({"centreline": X, "centreline_left": uv_l, "centreline_right": uv_r,
                                                  "grasp_index": g, "clicks": clicks}),
            "self_crossing": shape.crossing is not None,
            "crossing_indices": list(shape.crossing) if shape.crossing is not None else None,
            "lifted_sections": shape.lifts,
            "max_height_m": float(shape.h.max()),
            "background": self.background, "thread_colour": self.look.colour.tolist(), "tip_cut": self.look.cap,
            "frayed_fibres": len(self.fibres), "lint_items": len(self.lint),
            "rig": {"baseline_m": self.rig.baseline, "working_distance_m": self.rig.working_distance,
                    "mount_tilt_deg": self.rig.mount_tilt_deg, "surface_tilt_deg": self.rig.surface_tilt_deg,
                    "plane_point": self.rig.plane.point.tolist(), "plane_normal": self.rig.plane.normal.tolist(),
                    "light_position": self.rig.light_pos.tolist()},
        }

    def scene(self, shape: _Shape, stream: int) -> Scene:
        rng = _rng(self.scenario, self.seed, stream)
        (left, right), X = self.render(shape, rng)
        return Scene(left, right, self.rig.calib, self.truth(shape, X, rng), self.scenario, self.seed,
                     self.spec.calibration_unit)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def designated_grasp(truth: dict, window_px: float = GRASP_WINDOW_PX) -> dict:
    """The grasp point the grasp click designates: the foot of the click on the true left
    centreline, searched within ``window_px`` of arc (left pixels) around the intended grasp
    sample ``grasp_index`` (so another pass of a looped thread is never taken).

    The click's offset along the thread is not observable in the image (Algorithm 3 moves a
    click across the thread, onto the centreline), so the grasp accuracy, the right-image grasp
    and the tip-to-grasp length are scored against this point. Returns ``index`` (fractional
    centreline sample), ``left`` / ``right`` (px), ``point`` (m, left optical frame), ``length``
    (m of 3D arc from the tip) and ``offset_px`` (left-image arc from the intended sample, signed).
    Works on a ``truth.json`` dict written before this field existed.
    """
    X = np.asarray(truth["centreline"], dtype=float)
    uv = np.asarray(truth["centreline_left"], dtype=float)
    g = int(truth["grasp_index"])
    click = np.asarray(truth["clicks"]["grasp"], dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    seg = np.flatnonzero(np.abs(s[:-1] - s[g]) <= window_px)
    seg = seg[seg < len(uv) - 1]
    a, d = uv[seg], uv[seg + 1] - uv[seg]
    t = np.clip(np.einsum("ij,ij->i", click - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * d - click, axis=1)))
    i, f = int(seg[k]), float(t[k])

    def at(arr) -> list[float]:
        arr = np.asarray(arr, dtype=float)
        return ((1.0 - f) * arr[i] + f * arr[i + 1]).tolist()

    steps = np.linalg.norm(np.diff(X[: i + 2], axis=0), axis=1)
    return {"index": i + f, "left": at(uv), "right": at(truth["centreline_right"]), "point": at(X),
            "length": float(steps[:i].sum() + f * steps[i]), "offset_px": float(s[i] + f * (s[i + 1] - s[i]) - s[g])}


def grasp_truth(truth: dict) -> dict:
    """``truth["grasp_designated"]``, computed by ``designated_grasp`` for older truth files."""
    return truth.get("grasp_designated") or designated_grasp(truth)


def _clicks(rng: np.random.Generator, uv: np.ndarray, g: int, size: tuple[int, int]) -> dict:
    """Operator clicks: tip 20-70 px off in a random direction; grasp 20-60 px to the side of
    the thread (perpendicular to its image tangent) with a small tangential error. Each click is
    nearer the intended stretch of the thread (within ``GRASP_WINDOW_PX`` of arc of its target)
    than any other: an operator does not click closer to another strand of a looped or closed
    thread, or to its other end, than to the point meant - such a click designates that other
    point (Algorithm 3 refines a click onto the nearest contour)."""
    inside = lambda p: 5 <= p[0] <= size[0] - 6 and 5 <= p[1] <= size[1] - 6  # noqa: E731
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])

    def designates(click: np.ndarray, target: int) -> bool:  # no other stretch nearer the click
        return abs(s[int(np.argmin(np.linalg.norm(uv - click, axis=1)))] - s[target]) <= GRASP_WINDOW_PX

    for _ in range(1000):
        a = rng.uniform(0, 2 * math.pi)
        tip = uv[0] + rng.uniform(20, 70) * np.array([math.cos(a), math.sin(a)])
        if inside(tip) and designates(tip, 0):
            break
    k = 20
    tangent = _unit(uv[min(g + k, len(uv) - 1)] - uv[max(g - k, 0)])
    normal = np.array([-tangent[1], tangent[0]])
    for _ in range(1000):
        grasp = uv[g] + rng.choice([-1, 1]) * rng.uniform(20, 60) * normal + rng.uniform(-6, 6) * tangent
        if inside(grasp) and designates(grasp, g):
            break
    return {"tip": tip.tolist(), "grasp": grasp.tolist()}


# ---------------------------------------------------------------------- motion
def _bend(ab: np.ndarray, pivot: int, angle: float, blend: int) -> np.ndarray:
    """Rotate the part of the thread before sample ``pivot`` (tip side) by ``angle``, keeping
    the rest fixed and every segment length (the thread is inextensible): a heading change
    that fades in over ``blend`` samples before the pivot."""
    step = np.diff(ab, axis=0)
    i = np.arange(len(step))
    w = np.clip((pivot - i) / max(blend, 1), 0.0, 1.0)
    w = 0.5 - 0.5 * np.cos(math.pi * w)
    c, s = np.cos(angle * w), np.sin(angle * w)
    rot = np.stack([c * step[:, 0] - s * step[:, 1], s * step[:, 0] + c * step[:, 1]], axis=1)
    out = np.empty_like(ab)
    out[-1] = ab[-1]
    out[:-1] = ab[-1] - np.cumsum(rot[::-1], axis=0)[::-1]
    return out


def generate_scene(scenario: str, seed: int) -> Scene:
    """Render scene ``seed`` of ``scenario`` (deterministic)."""
    world = _World(scenario, seed)
    return world.scene(world.shape, 1)


def generate_sequence(scenario: str, seed: int, n_frames: int, motion: str = "move") -> list[Scene]:
    """``n_frames`` scenes of one rig and background. ``move``: the thread is dragged smoothly
    (rotation about the entry point by 0.15-0.4 deg per frame plus a slow swing of the tip
    part, 20-60 px, 30-90 frames per period); ``drop``: it rests,
    then at the middle frame the part near the tip suddenly falls into a new shape (the tip
    moves 60-130 px in the left image, paper Fig. 9) and rests again."""
    if motion not in ("move", "drop"):
        raise InputError(f"motion must be 'move' or 'drop', got {motion!r}")
    if not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise InputError(f"n_frames must be a positive integer, got {n_frames!r}")
    world = _World(scenario, seed)
    base = world.shape
    rng = _rng(scenario, seed, 2)
    n = len(base.ab)
    ds_px = world.rig.px_per_mm * 1e3
    tip_grasp = max(base.grasp_index, 1)
    shapes: list[_Shape] | None = None
    for attempt in range(40):
        scale = 0.8 ** attempt
        if motion == "move":
            omega = rng.uniform(0.15, 0.4) * math.pi / 180 * rng.choice([-1, 1]) * scale
            pivot = int(rng.uniform(0.4, 0.8) * tip_grasp)
            reach_px = max(float(np.linalg.norm(base.ab[0] - base.ab[pivot])) * ds_px, 1.0)
            amp = min(rng.uniform(20, 60) / reach_px, 0.3) * scale   # tip swings by 20-60 px
            period = rng.uniform(30, 90)                              # frames per swing
            frames = []
            for k in range(n_frames):
                ab = _bend(base.ab, n - 1, omega * k, 1)
                ab = _bend(ab, pivot, amp * math.sin(2 * math.pi * k / period), pivot // 2 + 1)
                frames.append(replace(base, ab=ab))
        else:
            pivot = int(rng.uniform(0.35, 0.7) * tip_grasp)
            reach_px = np.linalg.norm(base.ab[0] - base.ab[pivot]) * ds_px
            target = rng.uniform(60, 130) * max(0.5, 0.95 ** attempt)
            angle = rng.choice([-1, 1]) * min(2 * math.asin(min(target / max(2 * reach_px, 1e-9), 1.0)), 1.2)
            dropped = replace(base, ab=_bend(base.ab, pivot, angle, max(int(0.4 * pivot), int(3e-3 / curves.DS))))
            k_drop = max(1, n_frames // 2)
            frames = [base if k < k_drop else dropped for k in range(n_frames)]
        ok = all(world._fits(world.rig.plane.to_3d(f.ab, f.h)) for f in frames)
        if ok and base.crossing is None:
            ok = all(len(curves.close_pairs(f.ab, 1.2e-3, 4e-3)) == 0 for f in frames)
        if ok:
            shapes = frames
            break
    if shapes is None:
        raise RuntimeError(f"{scenario}/{seed}: no admissible {motion} motion inside both images")
    return [world.scene(shape, 10 + k) for k, shape in enumerate(shapes)]
