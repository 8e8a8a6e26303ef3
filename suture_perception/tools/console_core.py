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

"""The operator console's pure part: no rclpy, no HTTP (``console.py`` is the thin adapter).

* ``console_frames``: the newest-frame store and its JPEG cache.
* ``page_to_pixels``: a click on the page (CSS pixels in the shown image, its shown size, the
  layout) -> pixels of the full-resolution left image; ``ClickSequencer``: tip, then grasp,
  double clicks refused, a lone tip droppable.
* ``node_status``: the perception node's state text from its /diagnostics values;
  ``parse_result``: the node's ``~/result`` JSON read defensively; ``path_summary``.
"""
from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from enum import Enum
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import InputError
from ..ros.operator import State
from .console_frames import FrameMeta, Layout


# ---------------------------------------------------------------------------- clicks
@dataclass(frozen=True)
class PageClick:
    """A click as the page reports it: CSS pixels inside the shown image and its shown size."""

    x: float
    y: float
    shown_w: float
    shown_h: float
    layout: Layout
    frame: FrameMeta
    page_time_s: float | None = None  # when the operator clicked, by the browser's clock (epoch s)


def _number(body: Mapping[str, Any], key: str) -> float:
    value = body.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"click: {key} must be a finite number, got {value!r}")
    return float(value)


def parse_page_click(body: Any) -> PageClick:
    """The JSON a page posts for a click -> ``PageClick``; InputError names what is wrong."""
    if not isinstance(body, Mapping):
        raise InputError("click: expected a JSON object")
    if not isinstance(body.get("frame"), Mapping):
        raise InputError("no camera frame shown yet: wait for the live view, then click")
    f = body["frame"]
    try:
        layout = Layout(body.get("layout", "left"))
    except ValueError:
        raise InputError(f"click: unknown layout {body.get('layout')!r}") from None
    stamp = f.get("stamp_ns")
    if isinstance(stamp, str) and stamp.isdigit():
        stamp = int(stamp)  # JSON numbers lose nanoseconds; the page sends the stamp as text
    if not isinstance(stamp, int) or isinstance(stamp, bool) or stamp < 0:
        raise InputError(f"click: frame stamp_ns must be a non-negative integer, got {stamp!r}")
    if not isinstance(f.get("frame_id"), str):
        raise InputError("click: frame frame_id must be a string")
    size = [_number(f, "width"), _number(f, "height")]
    if min(size) < 1:
        raise InputError(f"click: frame size {size} is empty")
    meta = FrameMeta(int(_number(f, "seq")), stamp, f["frame_id"], int(size[0]), int(size[1]))
    page_time = _number(body, "t_ms") / 1e3 if "t_ms" in body else None
    return PageClick(_number(body, "x"), _number(body, "y"), _number(body, "shown_w"),
                     _number(body, "shown_h"), layout, meta, page_time)


def page_to_pixels(click: PageClick) -> tuple[float, float]:
    """Full-resolution left-image pixels ``(u, v)`` of a page click.

    The shown picture spans ``[0, shown_w] x [0, shown_h]`` CSS px; in ``Layout.PAIR`` its left
    half is the left image. CSS position ``x`` maps to ``x * W / w - 0.5`` (pixel centres at
    integers), clamped to the image within its outer half pixel. A click outside the left
    image raises InputError.
    """
    frame = click.frame
    if click.shown_w <= 0 or click.shown_h <= 0:
        raise InputError("the image is not shown (zero size): make the window larger")
    left_w = click.shown_w / 2 if click.layout is Layout.PAIR else click.shown_w
    if click.layout is Layout.PAIR and left_w <= click.x <= click.shown_w:
        raise InputError("click on the left image: the right image is shown for reference only")
    if not (0 <= click.x <= left_w and 0 <= click.y <= click.shown_h):
        raise InputError(f"click at ({click.x:.0f}, {click.y:.0f}) is outside the image")
    u = click.x * frame.width / left_w - 0.5
    v = click.y * frame.height / click.shown_h - 0.5
    return min(max(u, 0.0), frame.width - 1.0), min(max(v, 0.0), frame.height - 1.0)


class ClickRole(Enum):
    TIP = "tip"
    GRASP = "grasp"


@dataclass(frozen=True)
class PixelClick:
    """A click ready to publish: left-image pixels on the frame it was made on."""

    u: float
    v: float
    frame: FrameMeta


class ClickSequencer:
    """Tip, then grasp. The tip is held until the grasp click, so ``cancel`` (Esc) drops it
    without touching the node; both go out together. A click within ``double_click_s`` and
    ``double_click_px`` (page px) of the previous one is refused as a double click. The time
    between them is the page's (when the operator clicked) if both clicks carry it, so a slow
    server does not turn a double click into two clicks; otherwise their arrival times."""

    def __init__(self, double_click_s: float, double_click_px: float):
        self.double_click_s, self.double_click_px = double_click_s, double_click_px
        self.tip: PixelClick | None = None
        self._last: tuple[float, float, float, bool] | None = None  # time, page x, page y, page clock?
        self._lock = threading.Lock()

    def add(self, click: PageClick, now: float) -> tuple[ClickRole, list[PixelClick]]:
        """Role of the click and the clicks to publish now (none for a tip, tip + grasp for a grasp)."""
        u, v = page_to_pixels(click)
        page_clock = click.page_time_s is not None
        when = click.page_time_s if page_clock else now
        with self._lock:
            last = self._last
            if last is not None and last[3] == page_clock and abs(when - last[0]) < self.double_click_s and \
                    math.hypot(click.x - last[1], click.y - last[2]) <= self.double_click_px:
                raise InputError("double click ignored: click the tip once, then the grasp point once")
            self._last = (when, click.x, click.y, page_clock)
            pixel = PixelClick(u, v, click.frame)
            if self.tip is None:
                self.tip = pixel
                return ClickRole.TIP, []
            tip, self.tip = self.tip, None
            return ClickRole.GRASP, [tip, pixel]

    def cancel(self) -> bool:
        """Drop a lone tip click; True if there was one."""
        with self._lock:
            had, self.tip = self.tip is not None, None
            return had


# ---------------------------------------------------------------------------- node state
#: The perception node's ``state`` diagnostics value (``operator.State``), plus UNKNOWN: no /diagnostics
#: from the node (yet, or for too long), what the console can tell alone.
NodeState = Enum("NodeState", [("UNKNOWN", "unknown")] + [(s.name, s.value) for s in State])


STATE_TEXT = {
    NodeState.UNKNOWN: "node not seen on /diagnostics",
    NodeState.WAITING_FOR_TIP: "waiting for the tip click",
    NodeState.WAITING_FOR_GRASP: "waiting for the grasp click",
    NodeState.WAITING_FOR_IMAGES: "waiting for images",
    NodeState.DETECTING: "detecting",
    NodeState.DETECTED: "detected",
    NodeState.TRACKING: "tracking",
    NodeState.LOST: "lost the thread: click tip and grasp again",
    NodeState.FAILED: "detection failed: click tip and grasp again",
}

LEVELS = {0: "ok", 1: "warn", 2: "error", 3: "stale"}


@dataclass(frozen=True)
class NodeStatus:
    state: NodeState
    level: str
    message: str
    last_error: str
    latency_ms: str
    text: str


def node_status(level: int | None, message: str, values: Mapping[str, str], age_s: float | None,
                stale_after: float) -> NodeStatus:
    """The node's status from its newest /diagnostics entry (``age_s`` ago; None: never seen)."""
    if age_s is None or age_s > stale_after:
        seen = "never" if age_s is None else f"{age_s:.0f} s ago"
        return NodeStatus(NodeState.UNKNOWN, "stale", "", "", "",
                          f"{STATE_TEXT[NodeState.UNKNOWN]} (last: {seen}); is suture_perception_node running?")
    try:
        state = NodeState(values.get("state", ""))
    except ValueError:
        state = NodeState.UNKNOWN
    text = STATE_TEXT[state] if state is not NodeState.UNKNOWN else f"state {values.get('state')!r}"
    return NodeStatus(state, LEVELS.get(level if level is not None else 0, "error"), message,
                      values.get("last_error", ""), values.get("latency_ms_last", ""), text)


def is_node_status(name: str, hardware_id: str, node: str) -> bool:
    """Whether a DiagnosticStatus (``name``, ``hardware_id``) is the pipeline status of ``node``
    (fully qualified name, e.g. ``/suture_perception``)."""
    base = node.rstrip("/").rsplit("/", 1)[-1]
    return hardware_id == node or name == f"{base}: pipeline"


# ---------------------------------------------------------------------------- results
def _float_or_none(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _point(value: Any) -> list[float] | None:
    """[x, y, z] of a point or pose: a list, {x, y, z} or {"position": either}."""
    if isinstance(value, Mapping) and "position" in value:
        value = value["position"]
    if isinstance(value, Mapping):
        value = [value.get(k) for k in ("x", "y", "z")]
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 3:
        xyz = [_float_or_none(c) for c in value]
        return None if None in xyz else xyz
    return None


def _failed_checks(doc: Mapping[str, Any]) -> list[str]:
    for key in ("failed_checks", "failed", "failures"):
        value = doc.get(key)
        if isinstance(value, Mapping):
            return [str(k) if not v else f"{k}: {v}" for k, v in value.items()]
        if isinstance(value, Sequence) and not isinstance(value, str):
            return [v if isinstance(v, str) else json.dumps(v) for v in value]
        if isinstance(value, str) and value:
            return [value]
    checks = doc.get("checks")
    if isinstance(checks, Mapping):  # {name: passed (bool) or {ok: bool, ...}}
        return [str(k) for k, v in checks.items()
                if v is False or (isinstance(v, Mapping) and v.get("ok") is False)]
    return []


def _stamp_ns(value: Any) -> int | None:
    """Nanoseconds of a ``{sec, nanosec}`` stamp (``verify.status_document``) or of a number."""
    if isinstance(value, Mapping):
        sec, nsec = value.get("sec"), value.get("nanosec", 0)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in (sec, nsec)):
            return sec * 1_000_000_000 + nsec
        return None
    return int(value) if isinstance(value, int) and not isinstance(value, bool) else None


def parse_result(text: str) -> dict[str, Any]:
    """The node's ``~/result`` JSON (``verify.status_document``) -> ``{ok, confidence, failed,
    length, grasp, stamp_ns, error}``; anything missing or malformed becomes None / [] and a
    document that cannot be read says why in ``error`` (never raises)."""
    out: dict[str, Any] = {"ok": None, "confidence": None, "failed": [], "length": None, "grasp": None,
                           "stamp_ns": None, "error": ""}
    try:
        doc = json.loads(text)
    except (ValueError, TypeError) as exc:
        out["error"] = f"result is not JSON: {str(exc)[:80]}"
        return out
    if not isinstance(doc, Mapping):
        out["error"] = f"result is JSON {type(doc).__name__}, not an object"
        return out
    ok = doc.get("ok")
    out["ok"] = ok if isinstance(ok, bool) else None
    out["confidence"] = _float_or_none(doc.get("confidence"))
    out["failed"] = _failed_checks(doc)
    out["length"] = _float_or_none(doc.get("length", doc.get("length_m")))
    out["grasp"] = _point(doc.get("grasp", doc.get("grasp_point")))
    stamp = _stamp_ns(doc.get("stamp"))
    out["stamp_ns"] = None if stamp is None else str(stamp)  # text: JSON numbers lose nanoseconds
    error = doc.get("error")
    out["error"] = error if isinstance(error, str) else ""
    return out


def path_summary(points: np.ndarray) -> dict[str, Any]:
    """A Path's points (N, 3) for the page: the points (mm, rounded), the length (m), the grasp
    (its last point) and the tip (its first)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return {"points_mm": [], "length": None, "grasp": None, "tip": None}
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    return {"points_mm": np.round(pts * 1e3, 3).tolist(), "length": length,
            "grasp": pts[-1].tolist(), "tip": pts[0].tolist()}
